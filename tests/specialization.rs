//! Scene-driven specialisation (src/render/specialization.rs): for each feature, a scene without it has the
//! feature absent from the view's active set and from what its trace pass was specialised on,
//! and renders the same image as the general pipeline (within 1/255 after tonemapping); where
//! nothing contributes, nothing runs; and the stats count what the GPU did.

use bevy::{
    camera::RenderTarget,
    prelude::*,
    render::{RenderApp, camera::ExtractedCamera},
};
use bevy_traced_gi::{
    Bounces, FarFilter, NearFieldSettings, TracedGi,
    metrics::tonemap,
    render::{
        specialization::SceneFeatures,
        stats::{FrameStats, TracedGiStats},
        textures::TracedGiViewTextures,
    },
};
use harness::{
    feature_scene::{ALL, Has, NOTHING, spawn_scene},
    *,
};

const SIZE: UVec2 = UVec2::new(96, 64);

/// A GI camera over the scene rendering into its own target.
fn spawn_camera(app: &mut App, gi: TracedGi, at: Transform) -> (Entity, Handle<Image>) {
    let target = hdr_target(app, SIZE);
    let camera = app
        .world_mut()
        .spawn((
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            at,
            gi,
        ))
        .id();
    (camera, target)
}

fn overview() -> Transform {
    Transform::from_xyz(0.0, 3.0, 6.0).looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::Y)
}

fn stats(app: &App) -> FrameStats {
    app.world().resource::<TracedGiStats>().last_frame()
}

/// The scene `has`, seen by a specialised camera and a general one from the same place: their
/// stats and their final images (taken in the same frame, so with the same rays).
fn specialised_and_general(has: Has, gi: TracedGi) -> Option<(FrameStats, Entity, Entity, f32)> {
    let mut app = headless_app(None)?;
    spawn_scene(app.world_mut(), has);
    // One bounce: the images must be equal bit for bit, and the world cache is not from one
    // view to another (which of a frame's lookups creates a cell decides where its rays start).
    let gi = TracedGi {
        bounces: Bounces::One,
        ..gi
    };
    let (special, special_target) = spawn_camera(&mut app, gi.clone(), overview());
    let general_gi = TracedGi {
        specialize: false,
        ..gi
    };
    let (general, general_target) = spawn_camera(&mut app, general_gi, overview());
    for _ in 0..12 {
        app.update();
    }
    let images = capture_all(&mut app, &[special_target, general_target]);
    let difference = images[0]
        .pixels
        .iter()
        .zip(&images[1].pixels)
        .flat_map(|(a, b)| {
            let (a, b) = (
                tonemap(Vec3::new(a[0], a[1], a[2])),
                tonemap(Vec3::new(b[0], b[1], b[2])),
            );
            (a - b).abs().to_array()
        })
        .fold(0.0, f32::max);
    assert!(images[0].all_finite());
    if has.directional || has.point || has.spot || has.emissive || has.sky {
        assert!(images[0].brightest() > 0.0);
    }
    Some((stats(&app), special, general, difference))
}

/// Removes one feature from the full scene and checks it is gone from the specialised view's
/// active set and pipeline, kept in the general one's, and the images agree.
fn without(feature: &str, has: Has, absent: impl Fn(&SceneFeatures) -> bool) {
    // A filter without history: the two pipelines may start tracing a frame apart, which a
    // temporal filter would show as a difference that is not the specialisation's.
    let frame_by_frame = TracedGi {
        filter: FarFilter::MipBlur,
        ..default()
    };
    let Some((stats, special, general, difference)) = specialised_and_general(has, frame_by_frame)
    else {
        return;
    };
    let view = stats.view(special).expect("the specialised view's stats");
    let trace = view
        .passes
        .iter()
        .find(|p| p.pass == "far_trace")
        .expect("the far field is traced");
    let on = trace.specialized_on.unwrap();
    eprintln!(
        "without {feature}: active {:?}, far_trace on {:?}, passes {:?}; max difference to the \
         general pipeline {difference:.5} (1/255 = {:.5})",
        view.features.names(),
        on.names(),
        stats.passes_run(special),
        1.0 / 255.0
    );
    assert!(absent(&view.features), "{feature} in the active set");
    assert!(absent(&on), "{feature} in the far trace's specialisation");
    let general_trace = stats
        .view(general)
        .unwrap()
        .passes
        .iter()
        .find(|p| p.pass == "far_trace");
    assert_eq!(
        general_trace.unwrap().specialized_on,
        Some(SceneFeatures::GENERAL)
    );
    assert!(difference <= 1.0 / 255.0, "{difference}");
}

#[test]
fn without_directional_lights() {
    without(
        "directional lights",
        Has {
            directional: false,
            ..ALL
        },
        |f| !f.directional_lights,
    );
}

#[test]
fn without_point_lights() {
    without(
        "point lights",
        Has {
            point: false,
            ..ALL
        },
        |f| !f.point_lights,
    );
}

#[test]
fn without_spot_lights() {
    without("spot lights", Has { spot: false, ..ALL }, |f| {
        !f.spot_lights
    });
}

#[test]
fn without_shadows() {
    without(
        "shadows",
        Has {
            shadows: false,
            ..ALL
        },
        |f| !f.shadows,
    );
}

#[test]
fn without_emission() {
    without(
        "emission",
        Has {
            emissive: false,
            ..ALL
        },
        |f| !f.emissive,
    );
}

#[test]
fn without_textures() {
    without(
        "textures",
        Has {
            textured: false,
            ..ALL
        },
        |f| !f.textures && f.alpha_masks,
    );
}

#[test]
fn without_alpha_masks() {
    without(
        "alpha masks",
        Has {
            masked: false,
            ..ALL
        },
        |f| !f.alpha_masks && f.textures,
    );
}

#[test]
fn without_sky() {
    without("sky", Has { sky: false, ..ALL }, |f| !f.environment);
}

/// Sun only: everything but the sun and its shadows is left out, and the image is the same.
#[test]
fn sun_only() {
    without(
        "all but the sun",
        Has {
            directional: true,
            shadows: true,
            ..NOTHING
        },
        |f| {
            *f == SceneFeatures {
                directional_lights: true,
                shadows: true,
                ..default()
            }
        },
    );
}

/// No lights, no emission, a black sky: no near field, no far trace, no filter, no composite
/// (the indirect term is 0), no rays; the same image as the general pipeline, which traces all of it.
#[test]
fn nothing_to_trace_runs_nothing() {
    let Some((stats2, special, general, difference)) =
        specialised_and_general(NOTHING, TracedGi::default())
    else {
        return;
    };
    eprintln!(
        "nothing to trace: specialised passes {:?}, general {:?}, max difference {difference}",
        stats2.passes_run(special),
        stats2.passes_run(general)
    );
    assert!(stats2.passes_run(special).is_empty());
    assert!(stats2.passes_run(general).contains(&"far_trace"));
    assert!(difference <= 1.0 / 255.0);
    // Alone (the counters are per frame, for all views): no rays at all.
    let mut app = headless_app(None).unwrap();
    spawn_scene(app.world_mut(), NOTHING);
    let (camera, _) = spawn_camera(&mut app, TracedGi::default(), overview());
    for _ in 0..12 {
        app.update();
    }
    let s = stats(&app);
    eprintln!(
        "nothing to trace: passes {:?}, rays {}",
        s.passes_run(camera),
        s.rays
    );
    assert!(s.passes_run(camera).is_empty());
    assert!(!s.view(camera).unwrap().far_field_traced);
    assert_eq!((s.rays, s.shadow_rays), (0, 0));
}

/// AO strength 0: no HBAO pass (the general pipeline still runs it), the same image.
#[test]
fn no_hbao_at_strength_zero() {
    let gi = TracedGi {
        near_field: NearFieldSettings {
            strength: 0.0,
            ..default()
        },
        ..default()
    };
    let Some((stats, special, general, difference)) = specialised_and_general(ALL, gi) else {
        return;
    };
    eprintln!(
        "AO strength 0: specialised passes {:?}, general {:?}, max difference {difference:.5}",
        stats.passes_run(special),
        stats.passes_run(general)
    );
    assert!(!stats.passes_run(special).contains(&"hbao"));
    assert!(stats.passes_run(general).contains(&"hbao"));
    assert!(difference <= 1.0 / 255.0, "{difference}");
}

/// A static scene: no BVH build and no scene upload per frame; a moved one: one of each.
#[test]
fn static_scene_uploads_nothing() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    spawn_scene(app.world_mut(), ALL);
    let (camera, _) = spawn_camera(&mut app, TracedGi::default(), overview());
    for _ in 0..20 {
        app.update();
    }
    let builds = stats(&app).bvh_builds;
    for _ in 0..30 {
        app.update();
        let s = stats(&app);
        assert_eq!(
            s.scene_bytes_uploaded, 0,
            "scene data uploaded on a static frame"
        );
        assert_eq!(s.bvh_builds, builds);
        assert!(!s.view(camera).unwrap().features.moved);
        // The per-view uniform is all that is written.
        assert!(
            s.bytes_uploaded > 0 && s.bytes_uploaded < 1024,
            "{}",
            s.bytes_uploaded
        );
    }
    // Move the cube: one build, one upload.
    let mut cubes = app
        .world_mut()
        .query_filtered::<&mut Transform, (With<Mesh3d>, Without<Camera>)>();
    for mut t in cubes.iter_mut(app.world_mut()) {
        t.translation.x += 0.1;
    }
    let mut uploaded = 0;
    let mut moved = false;
    for _ in 0..20 {
        app.update();
        let s = stats(&app);
        uploaded += s.scene_bytes_uploaded;
        moved |= s.view(camera).unwrap().features.moved;
    }
    eprintln!(
        "static: {builds} build(s), 0 scene bytes a frame; after a move: {} build(s), {uploaded} bytes",
        stats(&app).bvh_builds
    );
    assert_eq!(stats(&app).bvh_builds, builds + 1);
    assert!(uploaded > 0 && moved);
}

/// Rays are counted exactly: a view filled by the floor traces trace pixels × rays per pixel
/// far rays; a view of nothing but sky traces none (sky pixels get no rays).
#[test]
fn rays_counted_and_none_for_sky() {
    for (name, at, expect_all) in [
        (
            "floor",
            Transform::from_xyz(0.0, 2.0, 0.0).looking_at(Vec3::ZERO, Vec3::Z),
            true,
        ),
        (
            "sky",
            Transform::from_xyz(0.0, 2.0, 0.0).looking_at(Vec3::new(0.0, 10.0, 0.0), Vec3::Z),
            false,
        ),
    ] {
        let Some(mut app) = headless_app(None) else {
            return;
        };
        // Only the sky lights the far field: no shadow rays, one closest-hit ray per far ray.
        spawn_scene(
            app.world_mut(),
            Has {
                sky: true,
                ..NOTHING
            },
        );
        let gi = TracedGi::default();
        let (camera, _) = spawn_camera(&mut app, gi.clone(), at);
        for _ in 0..16 {
            app.update();
        }
        let s = stats(&app);
        let size = app
            .sub_app(RenderApp)
            .world()
            .iter_entities()
            .find_map(|e| e.get::<TracedGiViewTextures>().map(|t| t.trace_size))
            .unwrap();
        let expected = if expect_all {
            (size.x * size.y * gi.rays_per_pixel) as u64
        } else {
            0
        };
        eprintln!(
            "{name}: {} rays, {} shadow rays; expected {expected}",
            s.rays, s.shadow_rays
        );
        assert_eq!((s.rays, s.shadow_rays), (expected, 0));
        assert!(s.view(camera).unwrap().far_field_traced);
    }
}

/// A camera without GI gets no GI textures and runs no GI pass.
#[test]
fn camera_without_gi_has_no_textures() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    spawn_scene(app.world_mut(), ALL);
    let (with, _) = spawn_camera(&mut app, TracedGi::default(), overview());
    let (without, _) = spawn_camera(
        &mut app,
        TracedGi {
            enabled: false,
            ..default()
        },
        overview(),
    );
    for _ in 0..10 {
        app.update();
    }
    let render = app.sub_app(RenderApp).world();
    let cameras = render
        .iter_entities()
        .filter(|e| e.contains::<ExtractedCamera>())
        .count();
    let textured = render
        .iter_entities()
        .filter(|e| e.contains::<TracedGiViewTextures>())
        .count();
    let s = stats(&app);
    assert_eq!((cameras, textured), (2, 1));
    assert!(s.view(without).is_none() && s.view(with).is_some());
    assert!(!s.view(with).unwrap().passes.is_empty());
}
