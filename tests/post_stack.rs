//! Bevy's own post stack over GI, on the Cornell box. TAA, whose sub-pixel jitter GI's histories
//! must see through, leaves GI's flicker on a static view within 1.5× of the flicker without it.
//! And in one app, TAA, FXAA, SMAA, bloom, every tonemapper, auto exposure, a skybox and distance
//! fog in turn each leave the image finite and GI in it (the floor by the red wall redder with
//! GI than without, in the same configuration, in two consecutive frames), each on a camera
//! spawned with its effect.

use bevy::{
    anti_alias::{fxaa::Fxaa, smaa::Smaa, taa::TemporalAntiAliasing},
    asset::RenderAssetUsages,
    camera::RenderTarget,
    core_pipeline::tonemapping::Tonemapping,
    light::Skybox,
    pbr::{DistanceFog, FogFalloff},
    post_process::{
        auto_exposure::{AutoExposure, AutoExposurePlugin},
        bloom::Bloom,
    },
    prelude::*,
    render::{
        camera::{MipBias, TemporalJitter},
        render_resource::{
            Extent3d, TextureDimension, TextureFormat, TextureViewDescriptor, TextureViewDimension,
        },
    },
};
use bevy_traced_gi::{
    DebugView, TracedGi,
    metrics::{LinearImage, tonemapped},
};
use harness::{
    cornell::{FLOOR_BY_RED_WALL, redness},
    *,
};

const SIZE: UVec2 = UVec2::new(160, 90);

/// Frames each configuration renders before it is captured: TAA's and GI's histories fill, and
/// auto exposure (made fast below) settles.
const SETTLE_FRAMES: usize = 24;

/// The Cornell box with a GI camera rendering into a readable HDR target; Bevy's auto exposure
/// plugin added (it is not among the default plugins).
fn post_stack_app() -> Option<(App, Entity, Handle<Image>)> {
    let mut app = headless_gi_app_with(|app| {
        app.add_plugins(AutoExposurePlugin);
        // A frame on lavapipe takes about 0.1 s: effects that adapt over time (auto exposure)
        // would step six times as far each frame as in a game at 60 fps and swing past their
        // target (auto exposure at 60 EV/s alternated between exposures from frame to frame,
        // without the plugin too). Each frame advances time by 1/60 s instead.
        app.insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(
            std::time::Duration::from_secs_f64(1.0 / 60.0),
        ));
    })?;
    let target = hdr_target(&mut app, SIZE);
    let camera = harness::cornell::spawn_cornell_view(app.world_mut(), gi_camera(&target));
    Some((app, camera, target))
}

/// The GI camera of [`post_stack_app`], without its place.
fn gi_camera(target: &Handle<Image>) -> impl Bundle {
    (
        linear_hdr_camera(),
        RenderTarget::Image(target.clone().into()),
        TracedGi::default(),
    )
}

/// Despawns `camera` and spawns a plain GI camera at its place, as a game configures a camera:
/// with its post effects when it spawns. (Removing some of Bevy 0.19.1's effects from a live
/// camera does not stop them: `AutoExposure`'s render-world state is keyed by the render entity
/// but removed by the main-world one, so its pass goes on metering and exposing the view after
/// the component is gone, and the next configuration's image flickers between exposures, with
/// GI or without.)
fn respawn_camera(app: &mut App, camera: Entity, target: &Handle<Image>) -> Entity {
    let world = app.world_mut();
    let place = (
        *world.get::<Transform>(camera).expect("camera transform"),
        world
            .get::<Projection>(camera)
            .expect("camera projection")
            .clone(),
    );
    world.despawn(camera);
    world.spawn((place, gi_camera(target))).id()
}

/// A 1×1 cube map of a sky blue, for [`Skybox`].
fn sky_cube(app: &mut App) -> Handle<Image> {
    let mut image = Image::new_fill(
        Extent3d {
            width: 1,
            height: 1,
            depth_or_array_layers: 6,
        },
        TextureDimension::D2,
        &[90, 140, 220, 255],
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::RENDER_WORLD,
    );
    image.texture_view_descriptor = Some(TextureViewDescriptor {
        dimension: Some(TextureViewDimension::Cube),
        ..default()
    });
    app.world_mut().resource_mut::<Assets<Image>>().add(image)
}

/// Takes every post effect off the camera (and TAA's jitter with it), back to linear output.
fn plain(app: &mut App, camera: Entity) {
    app.world_mut()
        .entity_mut(camera)
        .remove::<(
            TemporalAntiAliasing,
            TemporalJitter,
            MipBias,
            Fxaa,
            Smaa,
            Bloom,
            AutoExposure,
            Skybox,
            DistanceFog,
        )>()
        .insert(Tonemapping::None);
}

fn frames(app: &mut App, n: usize) {
    for _ in 0..n {
        app.update();
    }
}

fn set_enabled(app: &mut App, camera: Entity, enabled: bool) {
    app.world_mut()
        .get_mut::<TracedGi>(camera)
        .expect("GI camera")
        .enabled = enabled;
}

/// Where the floor by the red wall is in `camera`'s image.
fn floor_pixel(app: &mut App, camera: Entity) -> UVec2 {
    let world = app.world_mut();
    let mut q = world.query::<(&Camera, &GlobalTransform)>();
    let (cam, transform) = q.get(world, camera).unwrap();
    cam.world_to_viewport(transform, FLOOR_BY_RED_WALL)
        .unwrap()
        .as_uvec2()
}

/// The GI passes that ran for `camera` in the last frame the render world finished.
fn passes_ran(app: &App, camera: Entity) -> Vec<&'static str> {
    let stats = app
        .world()
        .resource::<bevy_traced_gi::render::stats::TracedGiStats>()
        .last_frame();
    stats
        .views
        .iter()
        .filter(|v| v.camera == Some(camera))
        .flat_map(|v| v.passes.iter().map(|p| p.pass))
        .collect()
}

/// Redness of the floor by the red wall, with GI (the lower of two consecutive frames) and
/// without (GI off on the same camera), and
/// the GI passes that ran in the frame before the capture with GI.
fn redness_on_off(
    app: &mut App,
    camera: Entity,
    target: &Handle<Image>,
) -> (f32, f32, Vec<&'static str>) {
    set_enabled(app, camera, true);
    frames(app, SETTLE_FRAMES);
    let ran = passes_ran(app, camera);
    // Two consecutive frames: an image that alternates (as one under an exposure that swings
    // from frame to frame) shows in one of them.
    let on = capture(app, target);
    let next = capture(app, target);
    set_enabled(app, camera, false);
    frames(app, SETTLE_FRAMES);
    let off = capture(app, target);
    set_enabled(app, camera, true);
    assert!(
        on.all_finite() && next.all_finite(),
        "NaN or Inf in the image with GI"
    );
    assert!(off.all_finite(), "NaN or Inf in the image without GI");
    let p = floor_pixel(app, camera);
    (
        redness(on.mean_rgb(p.x, p.y, 2)).min(redness(next.mean_rgb(p.x, p.y, 2))),
        redness(off.mean_rgb(p.x, p.y, 2)),
        ran,
    )
}

/// Mean |Iₜ − Iₜ₋₁| / mean I of the tonemapped image over 16 captures of a static view (the
/// accuracy benchmark's flicker measure), after the view settles.
fn flicker(app: &mut App, target: &Handle<Image>) -> f64 {
    frames(app, 2 * SETTLE_FRAMES);
    let image = |app: &mut App| {
        let c = capture(app, target);
        tonemapped(&LinearImage::from_rgba(c.width, c.height, &c.pixels))
    };
    let mut previous = image(app);
    let mut sum = 0.0;
    const CAPTURES: usize = 16;
    for _ in 0..CAPTURES {
        let next = image(app);
        let (mut difference, mut mean) = (0.0f64, 0.0f64);
        for (a, b) in next.pixels.iter().zip(&previous.pixels) {
            difference += f64::from((*a - *b).abs().element_sum()) / 3.0;
            mean += f64::from(a.element_sum()) / 3.0;
        }
        sum += difference / mean.max(1e-9);
        previous = next;
    }
    sum / CAPTURES as f64
}

#[test]
fn bevy_post_stack_over_gi() {
    let Some((mut app, camera, target)) = post_stack_app() else {
        return;
    };
    let sky = sky_cube(&mut app);
    type Apply = Box<dyn Fn(&mut EntityWorldMut)>;
    // Auto exposure adapts within the settling frames (0.2 EV a frame at 1/60 s a frame).
    let fast_exposure = || AutoExposure {
        speed_brighten: 12.0,
        speed_darken: 12.0,
        ..default()
    };
    let mut cases: Vec<(String, Apply)> = vec![
        (
            "TemporalAntiAliasing".into(),
            Box::new(|e| {
                e.insert(TemporalAntiAliasing::default());
            }),
        ),
        (
            "Fxaa".into(),
            Box::new(|e| {
                e.insert(Fxaa::default());
            }),
        ),
        (
            "Smaa".into(),
            Box::new(|e| {
                e.insert(Smaa::default());
            }),
        ),
        (
            "Bloom".into(),
            Box::new(|e| {
                e.insert(Bloom::NATURAL);
            }),
        ),
        // Auto exposure acts through the tonemapping pass (under `Tonemapping::None` it has
        // nothing to act on): with Bevy's default tonemapper.
        (
            "AutoExposure + TonyMcMapface".into(),
            Box::new(move |e| {
                e.insert((fast_exposure(), Tonemapping::TonyMcMapface));
            }),
        ),
        (
            "Skybox".into(),
            Box::new(move |e| {
                e.insert(Skybox {
                    image: Some(sky.clone()),
                    brightness: 1000.0,
                    ..default()
                });
            }),
        ),
        (
            "DistanceFog".into(),
            Box::new(|e| {
                e.insert(DistanceFog {
                    color: Color::srgb(0.5, 0.5, 0.55),
                    falloff: FogFalloff::Linear {
                        start: 4.0,
                        end: 40.0,
                    },
                    ..default()
                });
            }),
        ),
    ];
    for tonemapping in [
        Tonemapping::Reinhard,
        Tonemapping::ReinhardLuminance,
        Tonemapping::AcesFitted,
        Tonemapping::AgX,
        Tonemapping::SomewhatBoringDisplayTransform,
        Tonemapping::TonyMcMapface,
        Tonemapping::BlenderFilmic,
    ] {
        cases.push((
            format!("Tonemapping::{tonemapping:?}"),
            Box::new(move |e| {
                e.insert(tonemapping);
            }),
        ));
    }
    // And all of it at once, as a game might: TAA, bloom, auto exposure, a tonemapper, fog.
    cases.push((
        "TAA + Bloom + AutoExposure + TonyMcMapface + DistanceFog".into(),
        Box::new(move |e| {
            e.insert((
                TemporalAntiAliasing::default(),
                Bloom::NATURAL,
                fast_exposure(),
                Tonemapping::TonyMcMapface,
                DistanceFog {
                    falloff: FogFalloff::Linear {
                        start: 4.0,
                        end: 40.0,
                    },
                    ..default()
                },
            ));
        }),
    ));

    let mut failures = Vec::new();
    let mut camera = camera;
    for (name, apply) in &cases {
        camera = respawn_camera(&mut app, camera, &target);
        apply(&mut app.world_mut().entity_mut(camera));
        let (on, off, ran) = redness_on_off(&mut app, camera, &target);
        let ratio = on / off;
        eprintln!(
            "{name}: floor redness {off:.3} without GI, {on:.3} with GI (ratio {ratio:.3}); \
             GI passes before the capture: {ran:?}"
        );
        if ratio <= 1.05 {
            // Where the light went: the filtered far irradiance at the same spot, through the
            // same camera (a debug view the composite writes in place of the image).
            app.world_mut()
                .get_mut::<TracedGi>(camera)
                .unwrap()
                .debug_view = DebugView::FilteredFarIrradiance;
            frames(&mut app, 4);
            let far = capture(&mut app, &target);
            app.world_mut()
                .get_mut::<TracedGi>(camera)
                .unwrap()
                .debug_view = DebugView::Final;
            let p = floor_pixel(&mut app, camera);
            failures.push(format!(
                "{name}: ratio {ratio:.3}, GI passes {ran:?}, filtered far irradiance there \
                 (4 frames later) {:?}",
                far.mean_rgb(p.x, p.y, 2)
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "GI should redden the floor by the red wall under each post effect: {failures:?}"
    );
}

#[test]
fn taa_keeps_gi_flicker_down() {
    let Some((mut app, camera, target)) = post_stack_app() else {
        return;
    };
    // GI's flicker with TAA against without, same app, same static view: of the indirect light
    // alone (the IndirectOnly view: what GI adds), and of the final image (the accuracy
    // benchmark's measure, which holds TAA's own resolve too). TAA's jitter moves every pixel's
    // sample each frame: GI's histories must follow it, not restart.
    let mut measured = Vec::new();
    for view in [DebugView::IndirectOnly, DebugView::Final] {
        plain(&mut app, camera);
        app.world_mut()
            .get_mut::<TracedGi>(camera)
            .unwrap()
            .debug_view = view;
        let without_taa = flicker(&mut app, &target);
        app.world_mut()
            .entity_mut(camera)
            .insert(TemporalAntiAliasing::default());
        let with_taa = flicker(&mut app, &target);
        measured.push((view, without_taa, with_taa));
    }
    // Bevy's own image (GI off) with and without TAA: TAA's share of the final image's flicker.
    app.world_mut()
        .get_mut::<TracedGi>(camera)
        .unwrap()
        .debug_view = DebugView::Final;
    set_enabled(&mut app, camera, false);
    let plain_with_taa = flicker(&mut app, &target);
    plain(&mut app, camera);
    let plain_without_taa = flicker(&mut app, &target);
    for (view, without_taa, with_taa) in &measured {
        eprintln!(
            "flicker of {view:?} (mean |I_t - I_t-1| / mean I, 16 captures): {without_taa:.5} \
             without TAA, {with_taa:.5} with TAA (ratio {:.3})",
            with_taa / without_taa.max(1e-12)
        );
    }
    eprintln!(
        "flicker without GI: {plain_without_taa:.5} without TAA, {plain_with_taa:.5} with TAA"
    );
    for (view, without_taa, with_taa) in measured {
        let ratio = with_taa / without_taa.max(1e-12);
        assert!(
            ratio <= 1.5,
            "{view:?} flickers {ratio:.2}× as much under TAA as without it"
        );
    }
}
