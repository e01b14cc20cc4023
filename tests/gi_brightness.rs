//! Traced bounces are as bright as Bevy's own lighting: the light leaving a white diffuse floor,
//! as the far trace's hit shading computes it, matches what Bevy renders for that floor within
//! 3%, for a directional, a point and a spot light.
//!
//! How it is seen: a tiny probe patch hangs 5 cm above the floor, facing down, and a camera under
//! the floor (whose back face Bevy culls) looks up at it. The probe's rays all hit the floor, so
//! its raw far irradiance / π is the floor's exposed radiance just below it. A plain Bevy camera
//! straight above renders the same floor point (without the probe). Light and view directions
//! are normal to the floor there, where Bevy's Burley diffuse equals Lambert.

mod common;

use bevy::{
    camera::{Hdr, RenderTarget},
    core_pipeline::tonemapping::Tonemapping,
    light::GlobalAmbientLight,
    prelude::*,
};
use bevy_traced_gi::{DebugView, HbaoSettings, TracedGi};
use common::*;

const PROBE_HEIGHT: f32 = 0.05;
const PROBE_SIZE: f32 = 0.0025;

fn floor_radiance(light: impl Bundle + Clone, traced: bool) -> Option<f32> {
    let mut app = headless_app(None)?;
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, UVec2::new(32, 32));
    let world = app.world_mut();
    let floor_mesh = world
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
    world.spawn((Mesh3d(floor_mesh), MeshMaterial3d(white.clone())));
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
                hbao: HbaoSettings {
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
        Camera3d::default(),
        Hdr,
        Msaa::Off,
        Tonemapping::None,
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
