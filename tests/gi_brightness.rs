//! Traced bounces are as bright as Bevy's own lighting: the light leaving a white diffuse floor,
//! as the far trace's hit shading computes it, matches what Bevy renders for that floor within
//! 3%, for a directional, a point and a spot light.
//!
//! How it is seen: a tiny probe patch hangs 5 cm above the floor, facing down, and a camera under
//! the floor (whose back face Bevy culls) looks up at it. The probe's rays all hit the floor, so
//! its raw far irradiance / π is the floor's exposed radiance just below it. A plain Bevy camera
//! straight above renders the same floor point (without the probe). Light and view directions
//! are normal to the floor there, where Bevy's Burley diffuse equals Lambert.

use bevy::{camera::RenderTarget, light::GlobalAmbientLight, prelude::*};
use bevy_traced_gi::{Bounces, DebugView, NearFieldSettings, TracedGi};
use harness::*;

const PROBE_HEIGHT: f32 = 0.05;
const PROBE_SIZE: f32 = 0.0025;

/// A 400 m white floor at y = 0 that reflects no specular light (reflectance 0, rough), so
/// Bevy's shading of it is its diffuse term alone; returns its material.
fn spawn_white_floor(world: &mut World) -> Handle<StandardMaterial> {
    spawn_white_floor_at(world, Vec3::ZERO)
}

/// [`spawn_white_floor`] centred at `at`.
fn spawn_white_floor_at(world: &mut World, at: Vec3) -> Handle<StandardMaterial> {
    let floor = world
        .resource_mut::<Assets<Mesh>>()
        .add(Plane3d::default().mesh().size(400.0, 400.0));
    let white = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            base_color: Color::WHITE,
            perceptual_roughness: 1.0,
            reflectance: 0.0,
            ..default()
        });
    world.spawn((
        Mesh3d(floor),
        MeshMaterial3d(white.clone()),
        Transform::from_translation(at),
    ));
    white
}

fn floor_radiance(light: impl Bundle + Clone, traced: bool) -> Option<f32> {
    let mut app = headless_app(None)?;
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, UVec2::new(32, 32));
    let world = app.world_mut();
    let white = spawn_white_floor(world);
    world.spawn(light);
    let camera = if traced {
        let probe = world
            .resource_mut::<Assets<Mesh>>()
            .add(Rectangle::new(PROBE_SIZE, PROBE_SIZE));
        // Rectangle faces +z: point its -z up, so its front faces the floor.
        world.spawn((
            Mesh3d(probe),
            MeshMaterial3d(white),
            Transform::from_xyz(0.0, PROBE_HEIGHT, 0.0).looking_to(Vec3::Y, Vec3::Z),
        ));
        (
            Transform::from_xyz(0.0, -1.0, 0.0).looking_at(Vec3::ZERO, Vec3::Z),
            TracedGi {
                rays_per_pixel: 64,
                debug_view: DebugView::RawFarIrradiance,
                near_field: NearFieldSettings {
                    strength: 0.0,
                    ..default()
                },
                trace_resolution: bevy_traced_gi::TraceResolution::Full,
                ..default()
            },
        )
    } else {
        (
            Transform::from_xyz(0.0, 1.0, 0.0).looking_at(Vec3::ZERO, Vec3::Z),
            TracedGi {
                enabled: false,
                ..default()
            },
        )
    };
    // An orthographic view a little wider than the probe (a perspective one this narrow
    // breaks Bevy's light clustering).
    world.spawn((
        linear_hdr_camera(),
        Projection::Orthographic(OrthographicProjection {
            scaling_mode: bevy::camera::ScalingMode::FixedVertical {
                viewport_height: 1.6 * PROBE_SIZE,
            },
            near: 0.0,
            far: 10.0,
            ..OrthographicProjection::default_3d()
        }),
        RenderTarget::Image(target.clone().into()),
        camera,
    ));
    for _ in 0..10 {
        app.update();
    }
    let image = capture(&mut app, &target);
    let bad = image
        .pixels
        .iter()
        .filter(|p| !p.iter().all(|v| v.is_finite()))
        .count();
    assert_eq!(bad, 0, "non-finite pixels (traced: {traced})");
    // The centre 8×8 pixels: on the probe for the traced view, on the floor for Bevy's.
    let rgb = image.mean_rgb(16, 16, 4);
    Some((rgb[0] + rgb[1] + rgb[2]) / 3.0)
}

fn check(name: &str, light: impl Bundle + Clone) {
    let Some(bevy) = floor_radiance(light.clone(), false) else {
        return;
    };
    let Some(traced) = floor_radiance(light, true) else {
        return;
    };
    let error = (traced - bevy).abs() / bevy;
    eprintln!("{name}: Bevy {bevy:.5}, traced {traced:.5}, relative difference {error:.4}");
    assert!(bevy > 1e-3, "{name}: the floor is not lit ({bevy})");
    assert!(error < 0.03, "{name}: traced {traced} vs Bevy {bevy}");
}

#[test]
fn directional_light() {
    check(
        "directional",
        (
            DirectionalLight {
                illuminance: 10_000.0,
                shadow_maps_enabled: true,
                ..default()
            },
            Transform::from_xyz(0.0, 10.0, 0.0).looking_at(Vec3::ZERO, Vec3::Z),
        ),
    );
}

#[test]
fn point_light() {
    check(
        "point",
        (
            PointLight {
                intensity: 1_000_000.0,
                range: 50.0,
                shadow_maps_enabled: true,
                ..default()
            },
            Transform::from_xyz(0.0, 5.0, 0.0),
        ),
    );
}

#[test]
fn spot_light() {
    check(
        "spot",
        (
            SpotLight {
                intensity: 1_000_000.0,
                range: 50.0,
                inner_angle: 0.6,
                outer_angle: 0.8,
                shadow_maps_enabled: true,
                ..default()
            },
            Transform::from_xyz(0.0, 5.0, 0.0).looking_at(Vec3::ZERO, Vec3::Z),
        ),
    );
}

/// A uniform environment map of radiance `value` (0 or 1; as Bevy reads `EnvironmentMapLight`s: the
/// diffuse map times intensity), with a black specular map so Bevy adds no reflection.
fn uniform_cubemap(images: &mut Assets<Image>, value: f32) -> Handle<Image> {
    use bevy::{
        asset::RenderAssetUsages,
        render::render_resource::{
            Extent3d, TextureDimension, TextureFormat, TextureViewDescriptor, TextureViewDimension,
        },
    };
    // Half floats (filterable everywhere): 1.0 is 0x3c00.
    let half = |v: f32| -> [u8; 2] {
        if v == 1.0 {
            0x3c00u16
        } else {
            assert_eq!(v, 0.0);
            0
        }
        .to_le_bytes()
    };
    let data = (0..6 * 4)
        .flat_map(|i| half(if i % 4 == 3 { 1.0 } else { value }))
        .collect();
    let mut image = Image::new(
        Extent3d {
            width: 1,
            height: 1,
            depth_or_array_layers: 6,
        },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba16Float,
        RenderAssetUsages::all(),
    );
    image.texture_view_descriptor = Some(TextureViewDescriptor {
        dimension: Some(TextureViewDimension::Cube),
        ..default()
    });
    images.add(image)
}

/// Exposed radiance of a white floor under a uniform environment map: as Bevy renders it
/// (`traced = false`), and as the traced sky gives it (raw far irradiance / π) or, in the final
/// image, Bevy's image plus the traced indirect term.
fn floor_under_environment(traced: bool, debug_view: DebugView) -> Option<f32> {
    floor_under_environment_at(traced, debug_view, Vec3::ZERO)
}

/// [`floor_under_environment`] with the floor and camera moved to `at`.
fn floor_under_environment_at(traced: bool, debug_view: DebugView, at: Vec3) -> Option<f32> {
    let mut app = headless_app(None)?;
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, UVec2::new(32, 32));
    let world = app.world_mut();
    spawn_white_floor_at(world, at);
    let mut images = world.resource_mut::<Assets<Image>>();
    let diffuse = uniform_cubemap(&mut images, 1.0);
    let specular = uniform_cubemap(&mut images, 0.0);
    world.spawn((
        linear_hdr_camera(),
        EnvironmentMapLight {
            diffuse_map: diffuse,
            specular_map: specular,
            intensity: 1000.0,
            ..default()
        },
        RenderTarget::Image(target.clone().into()),
        Transform::from_translation(at + Vec3::Y).looking_at(at, Vec3::Z),
        TracedGi {
            enabled: traced,
            debug_view,
            near_field: NearFieldSettings {
                strength: 0.0,
                ..default()
            },
            ..default()
        },
    ));
    for _ in 0..10 {
        app.update();
    }
    let image = capture(&mut app, &target);
    assert!(image.all_finite());
    let rgb = image.mean_rgb(16, 16, 4);
    Some((rgb[0] + rgb[1] + rgb[2]) / 3.0)
}

#[test]
fn environment_map_sky() {
    let Some(bevy) = floor_under_environment(false, DebugView::Final) else {
        return;
    };
    let Some(traced) = floor_under_environment(true, DebugView::RawFarIrradiance) else {
        return;
    };
    let error = (traced - bevy).abs() / bevy;
    eprintln!(
        "environment map: Bevy {bevy:.5}, traced {traced:.5}, relative difference {error:.4}"
    );
    assert!(
        bevy > 0.1,
        "the environment does not light the floor ({bevy})"
    );
    assert!(error < 0.03, "traced {traced} vs Bevy {bevy}");
    // No double counting: with GI on, Bevy's environment diffuse is replaced by the traced sky,
    // so an open floor looks the same as without GI (twice as bright if both were added).
    let Some(with_gi) = floor_under_environment(true, DebugView::Final) else {
        return;
    };
    let error = (with_gi - bevy).abs() / bevy;
    eprintln!("environment map: final image with GI {with_gi:.5}, without {bevy:.5}");
    assert!(
        error < 0.03,
        "GI on {with_gi} vs off {bevy}: sky counted twice or not at all"
    );
}

/// Analytic: a plane under a uniform sky of radiance L gets irradiance π·L (shown as E/π = L,
/// exposed: 1 × intensity 1000 × exposure 0.001), raw and filtered alike (the filter keeps a
/// constant input constant), and the same 1e4 from the origin.
#[test]
fn plane_under_a_uniform_sky_gets_pi_l() {
    let exposure = 2f32.powf(-9.7) / 1.2; // Bevy's default camera exposure (EV100 9.7)
    let expected = 1000.0 * exposure;
    for at in [Vec3::ZERO, Vec3::new(1e4, 0.0, -1e4)] {
        for view in [
            DebugView::RawFarIrradiance,
            DebugView::FilteredFarIrradiance,
        ] {
            let Some(got) = floor_under_environment_at(true, view, at) else {
                return;
            };
            let error = (got - expected).abs() / expected;
            eprintln!("plane at {at}, {view:?}: E/π = {got:.5}, expected {expected:.5}");
            assert!(error < 0.01, "{view:?} at {at}: {got} vs {expected}");
        }
    }
}

/// Analytic (the "white furnace", one bounce): inside a closed sphere whose inside emits L,
/// every far ray returns L, so E = π·L at every pixel, for any albedo. Cosine rays alone are
/// exact here in every frame (`sample_emitters: false`: area samples of the sphere are not, only
/// in expectation); with the defaults, emitter sampling and the spatiotemporal filter, the
/// filtered irradiance's mean is within 0.6% after 40 frames and every pixel within 1%.
fn white_furnace_at(at: Vec3) {
    let furnace = |gi: TracedGi, frames: usize| {
        let mut app = headless_app(None)?;
        app.insert_resource(GlobalAmbientLight::NONE);
        let target = hdr_target(&mut app, UVec2::new(32, 32));
        let world = app.world_mut();
        spawn_furnace(world, at);
        world.spawn((
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            Transform::from_translation(at + Vec3::new(0.0, 0.0, 2.0)).looking_at(at, Vec3::Y),
            TracedGi {
                near_field: NearFieldSettings {
                    strength: 0.0,
                    ..default()
                },
                // One bounce: what this furnace checks (all of them: tests/multi_bounce.rs).
                bounces: Bounces::One,
                ..gi
            },
        ));
        for _ in 0..frames {
            app.update();
        }
        let image = capture(&mut app, &target);
        let mean = image.pixels.iter().map(|p| p[0]).sum::<f32>() / image.pixels.len() as f32;
        let (lo, hi) = image
            .pixels
            .iter()
            .fold((f32::MAX, f32::MIN), |(lo, hi), p| {
                (lo.min(p[0]), hi.max(p[0]))
            });
        Some((lo, hi, mean))
    };
    let Some((lo, hi, _)) = furnace(
        TracedGi {
            debug_view: DebugView::RawFarIrradiance,
            sample_emitters: false,
            ..default()
        },
        10,
    ) else {
        return;
    };
    eprintln!("white furnace at {at}: E/π in [{lo}, {hi}], expected 0.5");
    assert!(
        (lo - 0.5).abs() < 0.005 && (hi - 0.5).abs() < 0.005,
        "E/π in [{lo}, {hi}]"
    );
    let (lo, hi, mean) = furnace(
        TracedGi {
            debug_view: DebugView::FilteredFarIrradiance,
            ..default()
        },
        40,
    )
    .unwrap();
    // Measured: mean 0.4987, pixels within [0.4968, 0.5005] (1e4 from the origin: 0.4981 in
    // [0.4963, 0.4998]). With the irradiance history in
    // fp16 the mean sat at 0.4959 (0.4941 after 240 frames): lavapipe converts to fp16 rounding
    // toward zero, and the moving average turned each frame's half ulp into 16 (the history is
    // 32-bit now, `FAR_HISTORY_FORMAT`). What is left, −0.25%, is the fp16 of the single writes
    // (trace, à-trous levels, output), −0.12% even for a noiseless input.
    eprintln!("white furnace at {at}, defaults, filtered: E/π mean {mean}, in [{lo}, {hi}]");
    assert!((mean - 0.5).abs() < 0.003, "filtered E/π mean {mean}");
    assert!(
        (lo - 0.5).abs() < 0.005 && (hi - 0.5).abs() < 0.005,
        "filtered E/π in [{lo}, {hi}]"
    );
}

#[test]
fn white_furnace_one_bounce() {
    white_furnace_at(Vec3::ZERO);
}

#[test]
fn white_furnace_one_bounce_1e4_from_the_origin() {
    white_furnace_at(Vec3::new(1e4, 1e4, -1e4));
}
