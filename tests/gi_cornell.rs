//! The whole method in a headless Bevy app on the Cornell box: colour bleeding, finite images,
//! every debug view, GI off equal to plain Bevy, and toggling, resizing and a second camera
//! without trouble.

use bevy::{
    camera::RenderTarget,
    core_pipeline::prepass::{DeferredPrepass, DepthPrepass, MotionVectorPrepass, NormalPrepass},
    pbr::DefaultOpaqueRendererMethod,
    prelude::*,
};
use bevy_traced_gi::{DebugView, TracedGi};
use harness::{
    cornell::{FLOOR_BY_RED_WALL, redness},
    *,
};

const SIZE: UVec2 = UVec2::new(160, 90);

/// The Cornell box and a linear HDR camera (no tonemapping) rendering into a readable target.
fn cornell_app(with_gi: bool) -> Option<(App, Entity, Handle<Image>)> {
    let mut app = headless_app_with(None, with_gi)?;
    if !with_gi {
        app.insert_resource(DefaultOpaqueRendererMethod::deferred());
    }
    let target = hdr_target(&mut app, SIZE);
    let world = app.world_mut();
    let camera = harness::cornell::spawn_cornell_view(
        world,
        (
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            DepthPrepass,
            NormalPrepass,
            DeferredPrepass,
            MotionVectorPrepass,
        ),
    );
    if with_gi {
        world.entity_mut(camera).insert(TracedGi {
            rays_per_pixel: 8,
            ..default()
        });
    }
    // Let the BVH build and pipelines compile.
    for _ in 0..10 {
        app.update();
    }
    Some((app, camera, target))
}

fn set_gi(app: &mut App, camera: Entity, f: impl FnOnce(&mut TracedGi)) {
    f(&mut app.world_mut().get_mut::<TracedGi>(camera).unwrap());
    for _ in 0..3 {
        app.update();
    }
}

/// Pixel of a world point in the target.
fn pixel_of(app: &mut App, camera: Entity, point: Vec3) -> UVec2 {
    let world = app.world_mut();
    let mut q = world.query::<(&Camera, &GlobalTransform)>();
    let (cam, transform) = q.get(world, camera).unwrap();
    cam.world_to_viewport(transform, point).unwrap().as_uvec2()
}

#[test]
fn cornell_box_with_and_without_gi() {
    let Some((mut app, camera, target)) = cornell_app(true) else {
        return;
    };
    let on = capture(&mut app, &target);
    // Each pass's GPU time reaches the DiagnosticsStore (lavapipe has timestamp queries).
    for _ in 0..5 {
        app.update();
    }
    let diagnostics = app.world().resource::<bevy::diagnostic::DiagnosticsStore>();
    for pass in ["hbao", "far_trace", "far_filter", "composite"] {
        let path =
            bevy::diagnostic::DiagnosticPath::new(format!("render/traced_gi/{pass}/elapsed_gpu"));
        let ms = diagnostics.get(&path).and_then(|d| d.smoothed());
        eprintln!("{pass}: {ms:?} ms GPU");
        assert!(ms.is_some_and(|ms| ms >= 0.0), "no GPU timing for {pass}");
    }
    set_gi(&mut app, camera, |gi| gi.enabled = false);
    let off = capture(&mut app, &target);
    assert!(
        on.all_finite() && off.all_finite(),
        "NaN or Inf in the image"
    );

    let p = pixel_of(&mut app, camera, FLOOR_BY_RED_WALL);
    let (red_on, red_off) = (
        redness(on.mean_rgb(p.x, p.y, 2)),
        redness(off.mean_rgb(p.x, p.y, 2)),
    );
    let ratio = red_on / red_off;
    eprintln!(
        "floor by the red wall at {p}: redness R/(G+B) {red_off:.3} without GI, {red_on:.3} with GI: ratio {ratio:.3}"
    );
    assert!(
        ratio > 1.05,
        "GI should redden the floor by the red wall: ratio {ratio}"
    );
    // GI only adds light.
    assert!(on.mean_luminance() > off.mean_luminance() * 1.05);

    // Every debug view renders something finite, and they differ; the standard error is the
    // reference's alone, black for the method.
    let mut means = Vec::new();
    for view in DebugView::ALL
        .into_iter()
        .filter(|v| *v != DebugView::StandardError)
    {
        set_gi(&mut app, camera, |gi| {
            gi.enabled = true;
            gi.debug_view = view;
        });
        let image = capture(&mut app, &target);
        assert!(image.all_finite(), "{view:?}: NaN or Inf");
        let mean = image.mean_luminance();
        assert!(mean > 0.0, "{view:?} is black");
        eprintln!("{view:?}: mean luminance {mean:.4}");
        if view == DebugView::AmbientOcclusion {
            let p = image.at(SIZE.x / 2, SIZE.y / 2);
            assert!(
                p[0] == p[1] && p[1] == p[2] && p[0] <= 1.0,
                "AO is grey in [0, 1]: {p:?}"
            );
        }
        means.push(mean);
    }
    set_gi(&mut app, camera, |gi| {
        gi.debug_view = DebugView::StandardError
    });
    assert_eq!(capture(&mut app, &target).brightest(), 0.0);
    for i in 0..means.len() {
        for j in 0..i {
            assert!(
                (means[i] - means[j]).abs() > 1e-5,
                "views {i} and {j} look the same"
            );
        }
    }
}

#[test]
fn with_gi_off_the_image_is_plain_bevys() {
    let Some((mut app, camera, target)) = cornell_app(true) else {
        return;
    };
    set_gi(&mut app, camera, |gi| gi.enabled = false);
    let off = capture(&mut app, &target);
    drop(app);
    let Some((mut plain, _, plain_target)) = cornell_app(false) else {
        return;
    };
    let bevy = capture(&mut plain, &plain_target);
    let diff = off.max_difference(&bevy);
    eprintln!("GI off vs plain Bevy: max difference {diff}");
    assert!(diff < 1e-3, "GI off differs from plain Bevy by {diff}");
}

#[test]
fn toggling_resizing_and_a_second_camera_are_harmless() {
    let Some((mut app, camera, target)) = cornell_app(true) else {
        return;
    };
    let run = |app: &mut App, frames: usize, toggling: bool| {
        let before = resident_bytes();
        for i in 0..frames {
            app.world_mut().get_mut::<TracedGi>(camera).unwrap().enabled = toggling && i % 2 == 1;
            app.update();
        }
        resident_bytes().saturating_sub(before)
    };
    // On lavapipe GPU textures and buffers are host memory, so leaks show in resident memory.
    // Bevy's deferred prepass itself grows it on lavapipe (about 3 MB a frame, with or without
    // this plugin), so compare 100 toggling frames with 100 frames of GI off, after a warm-up,
    // at 480×270, where one set of GI textures is about 1.9 MB: a leak of one set per toggle
    // would add about 95 MB over 50 switches on.
    let big = hdr_target(&mut app, UVec2::new(480, 270));
    app.world_mut()
        .entity_mut(camera)
        .insert(RenderTarget::Image(big.into()));
    run(&mut app, 20, true);
    // The prepass's own growth varies from run to run (278–430 MB seen): take the larger of a
    // GI-off run before and one after.
    let before = run(&mut app, 100, false);
    let toggling = run(&mut app, 100, true);
    let baseline = before.max(run(&mut app, 100, false));
    eprintln!(
        "resident memory growth over 100 frames: {} KiB with GI off, {} KiB toggling GI",
        baseline / 1024,
        toggling / 1024
    );
    // Allow 10% of the baseline's own drift plus 16 MB (about eight sets of textures).
    assert!(
        toggling < baseline + baseline / 10 + (16 << 20),
        "toggling GI grew memory by {toggling} bytes (GI off: {baseline})"
    );
    // Removing the component turns GI off as well; adding it back turns it on.
    app.world_mut().entity_mut(camera).remove::<TracedGi>();
    app.update();
    app.world_mut()
        .entity_mut(camera)
        .insert(TracedGi::default());
    app.update();
    // Resize: a new, odd-sized target.
    let bigger = hdr_target(&mut app, UVec2::new(217, 131));
    app.world_mut()
        .entity_mut(camera)
        .insert(RenderTarget::Image(bigger.clone().into()));
    for _ in 0..3 {
        app.update();
    }
    let resized = capture(&mut app, &bigger);
    assert_eq!((resized.width, resized.height), (217, 131));
    assert!(resized.all_finite());
    // A second camera without GI beside the first.
    let second = hdr_target(&mut app, SIZE);
    let transform = *app.world().get::<Transform>(camera).unwrap();
    app.world_mut().spawn((
        linear_hdr_camera(),
        Camera {
            order: 1,
            ..default()
        },
        transform,
        RenderTarget::Image(second.clone().into()),
    ));
    for _ in 0..3 {
        app.update();
    }
    let a = capture(&mut app, &bigger);
    let b = capture(&mut app, &second);
    assert!(a.all_finite() && b.all_finite());
    let _ = target;
}
