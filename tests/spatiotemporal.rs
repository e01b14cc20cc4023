//! The spatiotemporal filter's mechanics: a static view converges, its history follows a moved
//! light, two cameras keep their own histories, a resize or a change of settings starts the
//! history over.

use bevy::{camera::RenderTarget, prelude::*};
use bevy_traced_gi::{
    Bounces, DebugView, FarFilter, SpatiotemporalSettings, TraceResolution, TracedGi,
    gi::filter::spatiotemporal::FarHistory,
    metrics::{LinearImage, relative_rmse},
};
use harness::*;

const SIZE: UVec2 = UVec2::new(96, 54);

/// A Cornell box app with one camera showing the filtered far irradiance with `gi`.
fn cornell(gi: TracedGi) -> Option<(App, Handle<Image>, Entity)> {
    cornell_at(gi, SIZE)
}

/// The same at view size `size`.
fn cornell_at(gi: TracedGi, size: UVec2) -> Option<(App, Handle<Image>, Entity)> {
    let mut app = headless_app(None)?;
    let target = hdr_target(&mut app, size);
    let camera = harness::cornell::spawn_cornell_view(
        app.world_mut(),
        (
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            gi,
        ),
    );
    Some((app, target, camera))
}

/// The far irradiance of the filter, traced at full resolution (the upsample is then a copy),
/// the temporal accumulation only, one bounce: the world cache's own noise is correlated from
/// frame to frame (a cell averages up to 32 frames), so with it the temporal filter would be
/// measured against how far the cache had converged in each run, not against its own mechanics.
fn temporal_only(max_history: u32) -> TracedGi {
    TracedGi {
        bounces: Bounces::One,
        trace_resolution: TraceResolution::Full,
        filter: FarFilter::Spatiotemporal,
        spatiotemporal: SpatiotemporalSettings {
            max_history,
            atrous_levels: 0,
            ..default()
        },
        debug_view: DebugView::FilteredFarIrradiance,
        ..default()
    }
}

fn linear(image: &Captured) -> LinearImage {
    LinearImage::from_rgba(image.width, image.height, &image.pixels)
}

/// The expectation of the far irradiance: the unfiltered trace at 64 rays, averaged over 16
/// frames (1,024 rays per pixel), of the Cornell box as `change` leaves it.
fn expected_far_irradiance(change: fn(&mut App)) -> Option<LinearImage> {
    let (mut app, target, _) = cornell(TracedGi {
        bounces: Bounces::One,
        trace_resolution: TraceResolution::Full,
        filter: FarFilter::None,
        rays_per_pixel: 64,
        debug_view: DebugView::RawFarIrradiance,
        ..default()
    })?;
    change(&mut app);
    for _ in 0..10 {
        app.update();
    }
    let frames = 16;
    let mut mean = linear(&capture(&mut app, &target));
    mean.pixels.iter_mut().for_each(|p| *p /= frames as f32);
    for _ in 1..frames {
        let image = linear(&capture(&mut app, &target));
        for (m, p) in mean.pixels.iter_mut().zip(image.pixels) {
            *m += p / frames as f32;
        }
    }
    Some(mean)
}

#[test]
fn a_static_view_converges() {
    let Some(expected) = expected_far_irradiance(|_| {}) else {
        return;
    };
    let error_after = |max_history: u32, frames: usize| {
        let (mut app, target, _) = cornell(temporal_only(max_history)).unwrap();
        for _ in 0..frames {
            app.update();
        }
        let image = capture(&mut app, &target);
        assert!(image.all_finite());
        relative_rmse(&linear(&image), &expected)
    };
    // One frame of history is the raw 4-ray estimate (clamped); 64 frames average up to 32.
    // Measured: 0.98 and 0.17 (without the firefly clamp 1.72 and 0.14).
    let one = error_after(1, 64);
    let many = error_after(32, 64);
    eprintln!("relative RMSE of the temporal accumulation: 1 frame {one:.3}, 64 frames {many:.3}");
    assert!(many < one / 4.0, "1 frame {one}, 64 frames {many}");
}

/// Moves the Cornell box's point light 1.5 m sideways (the emissive panel stays).
fn move_the_light(app: &mut App) {
    let world = app.world_mut();
    let mut lights = world.query_filtered::<&mut Transform, With<PointLight>>();
    for mut t in lights.iter_mut(world) {
        t.translation.x += 1.5;
    }
}

/// The light moves under a settled history: each pixel's samples shift by less than their own
/// noise, but the blocks' test sees it, and the history follows about as fast as one started
/// over at the move, instead of keeping 31/32 of the old light a frame. A static view's history
/// is not shortened (no false alarms).
#[test]
fn a_moved_light_shortens_the_history_where_the_light_changed() {
    let Some(expected) = expected_far_irradiance(move_the_light) else {
        return;
    };
    let gi = TracedGi {
        rays_per_pixel: 16,
        ..temporal_only(32)
    };
    // Settled, then the light moved (and the history started over, or not), then 16 frames.
    let run = |start_over: bool| {
        let (mut app, target, camera) = cornell(gi.clone()).unwrap();
        for _ in 0..64 {
            app.update();
        }
        let view = |app: &mut App, view: DebugView| {
            app.world_mut()
                .get_mut::<TracedGi>(camera)
                .unwrap()
                .debug_view = view;
        };
        view(&mut app, DebugView::HistoryLength);
        let settled = capture(&mut app, &target);
        move_the_light(&mut app);
        if start_over {
            app.world_mut()
                .entity_mut(camera)
                .insert(bevy_traced_gi::ResetGiHistory);
        }
        app.update();
        app.update();
        let after_move = capture(&mut app, &target);
        view(&mut app, DebugView::FilteredFarIrradiance);
        for _ in 0..13 {
            app.update();
        }
        let image = capture(&mut app, &target);
        assert!(image.all_finite());
        // Over the room (the sky has no history).
        let full_share = |c: &Captured| {
            let room = c.pixels.iter().filter(|p| p[0] > 0.0).count();
            let full = c.pixels.iter().filter(|p| p[0] >= 0.999).count();
            full as f64 / room.max(1) as f64
        };
        (
            full_share(&settled),
            full_share(&after_move),
            relative_rmse(&linear(&image), &expected),
        )
    };
    let (settled, after_move, followed) = run(false);
    let (_, _, started_over) = run(true);
    eprintln!(
        "share of the room's pixels with a full history: settled {settled:.3}, 3 frames after \
         the light moved {after_move:.3}; relative RMSE 16 frames after the move: followed {followed:.3}, \
         started over {started_over:.3}"
    );
    assert!(
        settled > 0.99,
        "a static view's history was shortened: {settled}"
    );
    // Measured: 0.44 (0.95 without the blocks' test, the neighbourhood clip alone).
    assert!(
        after_move < 0.75,
        "the history kept its length: {after_move}"
    );
    // Measured: 0.185 against 0.190 (0.271 against 0.179 without the blocks' test).
    assert!(
        followed < 1.3 * started_over,
        "the history lags the moved light: {followed} against {started_over} started over"
    );
}

#[test]
fn two_cameras_keep_their_own_histories() {
    // Camera A alone, and camera A beside a camera B of the same size looking elsewhere: A's
    // image must be the same (a shared history would mix B's light into A's). A short history
    // (4 frames) forgets within the 40 frames how many frames apart the two apps started GI.
    // One bounce (temporal_only): the comparison is exact, and the world cache is not bit for bit
    // the same from run to run (which of a frame's lookups creates a cell decides where its rays
    // start).
    let short = || temporal_only(4);
    let render_a = |with_b: bool| {
        let (mut app, target, _) = cornell(short())?;
        if with_b {
            let other = hdr_target(&mut app, SIZE);
            app.world_mut().spawn((
                linear_hdr_camera(),
                RenderTarget::Image(other.into()),
                Transform::from_xyz(0.0, 1.0, -2.0).looking_at(Vec3::new(2.0, 0.5, -4.0), Vec3::Y),
                short(),
            ));
        }
        // The same number of frames in both apps (the rays' random numbers follow the frame
        // count), at least 40 of them after the BVH is there.
        let waited = update_until(&mut app, 200, |app| {
            app.world()
                .resource::<bevy_traced_gi::scene::TracedGiScene>()
                .bvh
                .is_some()
        });
        assert!(waited < 200);
        for _ in waited..240 {
            app.update();
        }
        Some(capture(&mut app, &target))
    };
    let Some(alone) = render_a(false) else {
        return;
    };
    let beside = render_a(true).unwrap();
    let difference = alone.max_difference(&beside) / alone.brightest();
    assert!(
        difference < 1e-3,
        "camera A changed with camera B: {difference} of its brightest"
    );
}

/// The traced size of `camera`'s history in the render world, if it has one.
fn history_size(app: &mut App, camera: Entity) -> Option<UVec2> {
    let render = app.sub_app_mut(bevy::render::RenderApp).world_mut();
    let mut query = render.query::<(&bevy::render::sync_world::MainEntity, &FarHistory)>();
    query
        .iter(render)
        .find(|(main, _)| main.id() == camera)
        .map(|(_, history)| history.trace_size())
}

#[test]
fn resize_and_settings_changes_start_the_history_over() {
    let Some((mut app, target, camera)) = cornell(TracedGi {
        filter: FarFilter::Spatiotemporal,
        ..default()
    }) else {
        return;
    };
    for _ in 0..10 {
        app.update();
    }
    assert_eq!(history_size(&mut app, camera), Some(SIZE / 2));
    let generation = |app: &mut App| {
        let render = app.sub_app_mut(bevy::render::RenderApp).world_mut();
        let mut query = render.query::<&FarHistory>();
        query.single(render).unwrap().generation()
    };
    let first = generation(&mut app);
    app.update();
    assert_eq!(generation(&mut app), first, "kept while nothing changes");

    // A resize: new textures of the new size.
    app.world_mut()
        .resource_mut::<Assets<Image>>()
        .get_mut(&target)
        .unwrap()
        .resize(bevy::render::render_resource::Extent3d {
            width: 64,
            height: 40,
            depth_or_array_layers: 1,
        });
    for _ in 0..3 {
        app.update();
    }
    assert_eq!(history_size(&mut app, camera), Some(UVec2::new(32, 20)));
    let resized = generation(&mut app);
    assert_ne!(resized, first, "a resize starts over");

    // More rays: the history starts over too.
    app.world_mut()
        .get_mut::<TracedGi>(camera)
        .unwrap()
        .rays_per_pixel = 8;
    for _ in 0..3 {
        app.update();
    }
    assert_ne!(
        generation(&mut app),
        resized,
        "a change of rays starts over"
    );

    // Another filter: the history goes.
    app.world_mut().get_mut::<TracedGi>(camera).unwrap().filter = FarFilter::MipBlur;
    for _ in 0..3 {
        app.update();
    }
    assert_eq!(
        history_size(&mut app, camera),
        None,
        "freed with the filter"
    );
}

#[test]
fn a_nan_emitter_leaves_nothing_behind() {
    // A box whose material emits NaN, and a point light of NaN intensity beside it, are in the
    // scene for a few frames: neither the trace nor the filtered irradiance holds a NaN, then or
    // after they go. (The material is replaced by 0 at upload; the light reaches the trace.)
    let Some((mut app, target, _)) = cornell(TracedGi {
        debug_view: DebugView::FilteredFarIrradiance,
        ..default()
    }) else {
        return;
    };
    for _ in 0..10 {
        app.update();
    }
    let world = app.world_mut();
    let mesh = world
        .resource_mut::<Assets<Mesh>>()
        .add(Cuboid::new(1.0, 1.0, 1.0));
    let poison = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            emissive: LinearRgba::rgb(f32::NAN, 1.0, 1.0),
            ..default()
        });
    let cube = world
        .spawn((
            Mesh3d(mesh),
            MeshMaterial3d(poison),
            Transform::from_xyz(0.0, 2.5, -2.8),
        ))
        .id();
    let nan_light = world
        .spawn((
            PointLight {
                intensity: f32::NAN,
                ..default()
            },
            Transform::from_xyz(0.5, 2.5, -2.8),
        ))
        .id();
    let builds = |app: &App| {
        app.world()
            .resource::<bevy_traced_gi::scene::TracedGiSceneStats>()
            .bvh_builds
    };
    let before = builds(&app);
    update_until(&mut app, 200, |app| builds(app) > before);
    let during = capture(&mut app, &target);
    assert!(
        during.all_finite(),
        "NaN in the filtered irradiance while the box is there"
    );
    // The trace keeps what it stores finite itself (NaN radiance is clamped to its fp16
    // ceiling): a NaN cannot be made to reach the filter from the scene.
    let camera = {
        let world = app.world_mut();
        world
            .query_filtered::<Entity, With<TracedGi>>()
            .single(world)
            .unwrap()
    };
    app.world_mut()
        .get_mut::<TracedGi>(camera)
        .unwrap()
        .debug_view = DebugView::RawFarIrradiance;
    assert!(
        capture(&mut app, &target).all_finite(),
        "NaN stored by the trace"
    );
    app.world_mut()
        .get_mut::<TracedGi>(camera)
        .unwrap()
        .debug_view = DebugView::FilteredFarIrradiance;
    app.world_mut().despawn(cube);
    app.world_mut().despawn(nan_light);
    let before = builds(&app);
    update_until(&mut app, 200, |app| builds(app) > before);
    for _ in 0..5 {
        app.update();
    }
    let after = capture(&mut app, &target);
    assert!(after.all_finite(), "NaN left in the history");
    assert!(after.mean_luminance() > 0.0);
}

#[test]
fn reset_gi_history_starts_the_history_over_once() {
    let Some((mut app, target, camera)) = cornell(TracedGi {
        debug_view: DebugView::HistoryLength,
        ..default()
    }) else {
        return;
    };
    // While the world cache's bounces arrive (its first ~48 frames) the light changes, and the
    // blocks' test shortens the histories that follow it.
    for _ in 0..64 {
        app.update();
    }
    // History length over max_history, at the view's centre.
    let length = |app: &mut App| capture(app, &target).mean_rgb(SIZE.x / 2, SIZE.y / 2, 4)[0];
    let settled = length(&mut app);
    assert!(settled > 0.9, "history of {settled} × 32 frames after 64");
    app.world_mut()
        .entity_mut(camera)
        .insert(bevy_traced_gi::ResetGiHistory);
    app.update();
    // The reset frame and the capture's own: 2 frames of 32.
    let reset = length(&mut app);
    assert!(reset < 0.1, "history of {reset} × 32 frames after a reset");
    assert!(
        !app.world()
            .entity(camera)
            .contains::<bevy_traced_gi::ResetGiHistory>(),
        "the request is removed after one frame"
    );
    for _ in 0..5 {
        app.update();
    }
    let growing = length(&mut app);
    assert!(
        growing > reset,
        "the history grows again: {reset} → {growing}"
    );
}

/// A slab that comes toward the camera (and sideways) by 1.4–2.2% of its distance each frame:
/// the previous view alone puts last frame's slab that far behind this frame's plane (the
/// static test's tolerance is 1%), so without the motion vectors every frame would start its
/// history over.
#[test]
fn a_moving_object_keeps_its_history_through_motion_vectors() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let target = hdr_target(&mut app, SIZE);
    let world = app.world_mut();
    let white = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            base_color: Color::WHITE,
            ..default()
        });
    // A floor and a back wall, static.
    for (normal, at) in [
        (Vec3::Y, Vec3::new(0.0, -2.0, -15.0)),
        (Vec3::Z, Vec3::new(0.0, 5.0, -30.0)),
    ] {
        let plane = world
            .resource_mut::<Assets<Mesh>>()
            .add(Plane3d::new(normal, Vec2::splat(20.0)));
        world.spawn((
            Mesh3d(plane),
            MeshMaterial3d(white.clone()),
            Transform::from_translation(at),
        ));
    }
    let slab = world
        .resource_mut::<Assets<Mesh>>()
        .add(Cuboid::new(3.0, 3.0, 0.2));
    let start = Vec3::new(-3.5, 0.0, -14.0);
    let slab = world
        .spawn((
            Mesh3d(slab),
            MeshMaterial3d(white),
            Transform::from_translation(start),
        ))
        .id();
    world.spawn((
        PointLight {
            intensity: 4.0e7,
            range: 100.0,
            ..default()
        },
        Transform::from_xyz(0.0, 8.0, -4.0),
    ));
    let gi = TracedGi {
        trace_resolution: TraceResolution::Full,
        debug_view: DebugView::HistoryLength,
        ..default()
    };
    let camera = spawn_gi_camera(world, &target, gi, Transform::default());
    // Until the world cache has settled (its first ~48 frames) its arriving bounces change the
    // light, which the blocks' test follows.
    for _ in 0..64 {
        app.update();
    }
    // Each frame 0.2 m nearer the camera (at the origin) and 0.1 m to the right: 14 → 9 m.
    let approach = |app: &mut App| {
        let mut t = app.world_mut().get_mut::<Transform>(slab).unwrap();
        t.translation += Vec3::new(0.1, 0.0, 0.2);
    };
    for _ in 0..24 {
        approach(&mut app);
        app.update();
    }
    approach(&mut app);
    let image = capture(&mut app, &target);
    // The slab's centre on screen (its front face).
    let position = app.world().get::<Transform>(slab).unwrap().translation;
    let UVec2 { x, y } = viewport_pixel(&mut app, camera, position + Vec3::Z * 0.1).unwrap();
    // History length over max_history (32): 25 frames of motion at most 25/32. The slab's
    // indirect light grows as it nears the light, which the blocks' test may follow (a history
    // cut to 4 frames, growing from there): measured 0.27, 0.31 and 0.56; a history lost
    // to the motion would hold 1 or 2 frames (0.03–0.06).
    let length = image.mean_rgb(x, y, 1)[0];
    // Behind the slab, the static room keeps the history it had all along.
    let room = image.mean_rgb(SIZE.x * 7 / 8, SIZE.y / 2, 1)[0];
    eprintln!("history on the approaching slab at ({x}, {y}): {length}; on the room: {room}");
    assert!(room > 0.9, "the static room's history: {room}");
    assert!(
        length > 0.1,
        "the moving slab's history starts over: {length} × 32 frames"
    );
}

/// Light that no traced pixel sees: the Cornell box's ceiling light is a 1 cm thick emissive
/// panel, and from the accuracy benchmark's first camera pose (320×180) the ceiling beside its
/// rim glows in a row of single pixels at 90× the view's mean (the rim's light falls off within
/// a pixel), which the half-resolution trace steps over: its upsample gave them the ceiling's
/// 2× from the traced pixels around. The upsample now lists pixels beside an emitter (and those
/// on surfaces no traced pixel is on), and the far trace traces them on its own. Against the
/// far field traced at full resolution (every pixel its own, with its history), no more than 2
/// pixels the full trace finds bright may be dark at half resolution (measured: 1, a pixel of
/// the rim; before, 4).
#[test]
fn pixels_no_traced_pixel_sees_are_traced_on_their_own() {
    let size = UVec2::new(320, 180);
    let settled = |trace_resolution: TraceResolution| -> Option<LinearImage> {
        let (mut app, target, camera) = cornell_at(
            TracedGi {
                bounces: Bounces::One,
                trace_resolution,
                debug_view: DebugView::FilteredFarIrradiance,
                ..default()
            },
            size,
        )?;
        // The benchmark's first pose: 8 steps of 0.25% of the room's extent sideways and 0.25°
        // of turn (examples/accuracy_vs_time/scenarios.rs).
        let mut transform = app.world_mut().get_mut::<Transform>(camera).unwrap();
        let right = transform.right();
        transform.translation += right * (8.0 * 0.0025 * 5.6);
        transform.rotate_y(-2f32.to_radians());
        for _ in 0..64 {
            app.update();
        }
        let image = capture(&mut app, &target);
        assert!(image.all_finite());
        Some(linear(&image))
    };
    let Some(half) = settled(TraceResolution::Half) else {
        return;
    };
    let full = settled(TraceResolution::Full).unwrap();
    let lum = |p: Vec3| bevy_traced_gi::metrics::luminance(p);
    let mean = full.pixels.iter().map(|p| lum(*p)).sum::<f32>() / full.pixels.len() as f32;
    // Bright at full resolution (3× the mean: the rim is tens of times it), under a fifth of
    // that at half resolution.
    let dark: Vec<(usize, f32, f32)> = full
        .pixels
        .iter()
        .zip(&half.pixels)
        .enumerate()
        .filter(|(_, (f, h))| lum(**f) > 3.0 * mean && lum(**h) < 0.2 * lum(**f))
        .map(|(i, (f, h))| (i, lum(*f) / mean, lum(*h) / mean))
        .collect();
    eprintln!(
        "pixels bright at full resolution and dark at half: {} (index, full / mean, half / mean): \
         {dark:?}",
        dark.len()
    );
    assert!(dark.len() <= 2, "{} pixels: {dark:?}", dark.len());
}

/// An unresolved pixel keeps its own history (in the filtered irradiance, where the upsample
/// leaves it) and then traces the view's rays, not 4× them: with a static camera the frame's
/// rays fall by 12 per unresolved pixel once the history is there, and rise again for the frame
/// a reset empties it. (Without the history the count never changes.)
#[test]
fn unresolved_pixels_keep_their_own_history() {
    let Some((mut app, _target, camera)) = cornell_at(
        TracedGi {
            bounces: Bounces::One,
            ..default()
        },
        UVec2::new(320, 180),
    ) else {
        return;
    };
    let rays = |app: &mut App, frames: usize| -> Vec<u64> {
        (0..frames)
            .map(|_| {
                app.update();
                app.world()
                    .resource::<bevy_traced_gi::render::stats::TracedGiStats>()
                    .last_frame()
                    .rays
            })
            .collect()
    };
    let settling = rays(&mut app, 24);
    let settled = rays(&mut app, 4);
    app.world_mut()
        .entity_mut(camera)
        .insert(bevy_traced_gi::ResetGiHistory);
    let after_reset = rays(&mut app, 6);
    eprintln!(
        "rays while settling {settling:?}, settled {settled:?}, after a reset {after_reset:?}"
    );
    let steady = *settled.iter().min().unwrap();
    assert!(
        settled.iter().all(|&r| r == steady),
        "a static view traces the same rays each frame once settled: {settled:?}"
    );
    let reset_peak = *after_reset.iter().max().unwrap();
    // 12 rays per unresolved pixel (4 rays a pixel: 16 without a history, 4 with): the Cornell
    // box at 320×180 has some hundred (the lamp's rim and the ceiling around it).
    assert!(
        reset_peak >= steady + 12 * 50,
        "the reset frame traces 12 more rays per unresolved pixel: {steady} → {reset_peak}"
    );
    assert_eq!(
        *after_reset.last().unwrap(),
        steady,
        "and then the history is back"
    );
}

/// A capture of the filter's output for comparing two builds bit for bit (not a check: run it
/// with `cargo test --test spatiotemporal filter_capture -- --ignored --nocapture` before and
/// after a change that should not move a bit, e.g. a reorganisation of the filter's shaders, and
/// compare the hashes it prints). The Cornell box (an emitter: every `EMISSIVE` variant and the
/// unresolved pixels run) at the defaults but one bounce, the filtered far irradiance and the
/// history-length debug view (`upsample_debug`), 40 frames after the history restarts at frame
/// 30. Deterministic: the ray sequences follow the frame count, the history starts at a fixed
/// frame whenever the scene arrived, and one bounce leaves out the world cache, whose update
/// order follows its lookups' atomics.
#[test]
#[ignore = "a probe that prints hashes to compare across builds"]
fn filter_capture() {
    use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};
    use std::sync::{Arc, Mutex};
    for view in [DebugView::FilteredFarIrradiance, DebugView::HistoryLength] {
        let Some((app, target, camera)) = cornell_at(
            TracedGi {
                debug_view: view,
                bounces: Bounces::One,
                ..default()
            },
            UVec2::new(320, 180),
        ) else {
            return;
        };
        let (mut app, camera) = (app, camera);
        update_until(&mut app, 40, |app| {
            app.world().resource::<bevy::diagnostic::FrameCount>().0 >= 30
        });
        assert!(
            app.world()
                .resource::<bevy_traced_gi::scene::TracedGiSceneStats>()
                .bvh_builds
                > 0,
            "the scene arrived by frame 30"
        );
        app.world_mut()
            .entity_mut(camera)
            .insert(bevy_traced_gi::ResetGiHistory);
        for _ in 0..40 {
            app.update();
        }
        let slot: Arc<Mutex<Option<Vec<u8>>>> = Arc::default();
        let write = slot.clone();
        app.world_mut()
            .spawn(Screenshot::image(target.clone()))
            .observe(move |shot: bevy::ecs::observer::On<ScreenshotCaptured>| {
                *write.lock().unwrap() = shot.image.data.clone();
            });
        update_until(&mut app, 100, |_| slot.lock().unwrap().is_some());
        let bytes = slot.lock().unwrap().take().unwrap();
        // FNV-1a, 64 bits.
        let hash = bytes.iter().fold(0xcbf29ce484222325u64, |h, &b| {
            (h ^ b as u64).wrapping_mul(0x100000001b3)
        });
        println!(
            "FILTER_CAPTURE {view:?} {} bytes fnv1a {hash:016x}",
            bytes.len()
        );
    }
}
