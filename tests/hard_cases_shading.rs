//! Hard shading cases in a headless Bevy app: odd and tiny views, extreme lights and materials,
//! extreme near planes, sky pixels. Each must render finite, non-negative values where stated.

use bevy::{camera::RenderTarget, light::GlobalAmbientLight, prelude::*};
use bevy_traced_gi::{DebugView, TraceResolution, TracedGi};
use harness::*;

/// Renders the Cornell box through a GI camera, after `edit` changes the world (it gets the
/// camera entity too); returns the images of each requested debug view.
fn render(
    size: UVec2,
    gi: TracedGi,
    views: &[DebugView],
    edit: impl FnOnce(&mut World, Entity),
) -> Option<Vec<Captured>> {
    let mut app = headless_app(None)?;
    let target = hdr_target(&mut app, size);
    let world = app.world_mut();
    let camera = harness::cornell::spawn_cornell_view(
        world,
        (
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            gi,
        ),
    );
    edit(world, camera);
    for _ in 0..8 {
        app.update();
    }
    let mut out = Vec::new();
    for &view in views {
        app.world_mut()
            .get_mut::<TracedGi>(camera)
            .unwrap()
            .debug_view = view;
        for _ in 0..3 {
            app.update();
        }
        out.push(capture(&mut app, &target));
    }
    Some(out)
}

fn assert_finite_non_negative(name: &str, images: &[Captured]) {
    for (i, image) in images.iter().enumerate() {
        assert!(image.all_finite(), "{name}, image {i}: NaN or Inf");
        let min = image
            .pixels
            .iter()
            .flatten()
            .fold(f32::INFINITY, |m, &v| m.min(v));
        assert!(min >= 0.0, "{name}, image {i}: negative value {min}");
    }
}

const STAGES: [DebugView; 4] = [
    DebugView::Final,
    DebugView::RawFarIrradiance,
    DebugView::FilteredFarIrradiance,
    DebugView::IndirectOnly,
];

#[test]
fn tiny_and_odd_sized_views_at_every_trace_resolution() {
    for size in [UVec2::new(1, 1), UVec2::new(317, 211), UVec2::new(2, 3)] {
        for res in [
            TraceResolution::Full,
            TraceResolution::Half,
            TraceResolution::Quarter,
        ] {
            let gi = TracedGi {
                trace_resolution: res,
                ..default()
            };
            let Some(images) = render(size, gi, &STAGES, |_, _| {}) else {
                return;
            };
            assert_finite_non_negative(&format!("{size} at {res:?}"), &images);
            assert_eq!((images[0].width, images[0].height), (size.x, size.y));
        }
    }
}

/// What a shading hard case must show.
#[derive(Clone, Copy, Debug)]
enum Expect {
    /// Every image finite and non-negative.
    FiniteNonNegative,
    /// That, and no light at all: every colour exactly 0.
    Zero,
}

/// One hard case: the Cornell box, changed by `edit`, rendered at 64 × 48 through the default
/// GI camera, each of `views` captured.
struct Case {
    name: &'static str,
    views: &'static [DebugView],
    edit: fn(&mut World, Entity),
    expect: Expect,
}

const CASES: &[Case] = &[
    Case {
        // 1e6 lux: exposed irradiance would pass fp16's 65504; the trace clamps what it stores
        // at 60,000 (exposed units) and the image stays finite.
        name: "very bright lights (1e6 lux sun, 1e12 lm point light)",
        views: &STAGES,
        edit: |world, _| {
            world.spawn((
                DirectionalLight {
                    illuminance: 1e6,
                    shadow_maps_enabled: true,
                    ..default()
                },
                Transform::from_xyz(0.0, 10.0, 3.0).looking_at(Vec3::new(0.0, 0.0, -2.0), Vec3::Y),
            ));
            world.spawn((
                PointLight {
                    intensity: 1e12,
                    range: 20.0,
                    ..default()
                },
                Transform::from_xyz(0.0, 3.0, -2.0),
            ));
        },
        expect: Expect::FiniteNonNegative,
    },
    Case {
        name: "zero-intensity lights, no emission, no sky",
        views: &[DebugView::RawFarIrradiance],
        edit: |world, _| {
            world.insert_resource(GlobalAmbientLight::NONE);
            // Switch every light off and every emitter dark.
            for mut light in world.query::<&mut PointLight>().iter_mut(world) {
                light.intensity = 0.0;
            }
            for (_, material) in world.resource_mut::<Assets<StandardMaterial>>().iter_mut() {
                material.emissive = LinearRgba::BLACK;
            }
        },
        expect: Expect::Zero,
    },
    Case {
        // The light sits on the floor (distance → 0 for nearby hits): Bevy's falloff clamps d²
        // at 1e-4, so irradiance stays finite.
        name: "a point light touching a surface",
        views: &STAGES,
        edit: |world, _| {
            world.spawn((
                PointLight {
                    intensity: 100_000.0,
                    range: 10.0,
                    shadow_maps_enabled: true,
                    ..default()
                },
                Transform::from_xyz(0.5, 0.0, -2.0),
            ));
        },
        expect: Expect::FiniteNonNegative,
    },
    Case {
        name: "albedo-1 materials",
        views: &STAGES,
        edit: |world, _| {
            for (_, material) in world.resource_mut::<Assets<StandardMaterial>>().iter_mut() {
                material.base_color = Color::WHITE;
            }
        },
        expect: Expect::FiniteNonNegative,
    },
    Case {
        // Bevy's perspective is reverse-Z with an infinite far plane; push the near plane to 1e-5.
        name: "near plane 1e-5",
        views: &STAGES,
        edit: |world, camera| {
            world
                .entity_mut(camera)
                .insert(Projection::Perspective(PerspectiveProjection {
                    near: 1e-5,
                    ..default()
                }));
        },
        expect: Expect::FiniteNonNegative,
    },
    Case {
        // Looking out of the open box: sky pixels keep zero far irradiance.
        name: "sky pixels (the box moved out of view)",
        views: &[DebugView::RawFarIrradiance],
        edit: |world, _| {
            for mut t in world
                .query_filtered::<&mut Transform, With<Mesh3d>>()
                .iter_mut(world)
            {
                t.translation.x += 100.0;
            }
        },
        expect: Expect::Zero,
    },
    Case {
        // Every surface black and dark (lights on): far rays find only black surfaces.
        name: "black materials (lights on)",
        views: &[DebugView::RawFarIrradiance],
        edit: |world, _| {
            world.insert_resource(GlobalAmbientLight::NONE);
            for (_, material) in world.resource_mut::<Assets<StandardMaterial>>().iter_mut() {
                material.base_color = Color::BLACK;
                material.emissive = LinearRgba::BLACK;
            }
        },
        expect: Expect::Zero,
    },
];

/// The table of shading hard cases (`docs/HARD_CASES.md` names each row).
#[test]
fn shading_cases() {
    for case in CASES {
        let Some(images) = render(
            UVec2::new(64, 48),
            TracedGi::default(),
            case.views,
            case.edit,
        ) else {
            return;
        };
        assert_finite_non_negative(case.name, &images);
        if let Expect::Zero = case.expect {
            // Colour only: alpha carries depth in some views.
            for image in &images {
                let brightest = image.brightest();
                assert_eq!(brightest, 0.0, "{}: light from nowhere", case.name);
            }
        }
    }
}

/// A flat floor and an open sky: nothing occludes, nothing lights from below.
fn open_floor(world: &mut World, double_sided: bool) -> Entity {
    world.insert_resource(GlobalAmbientLight::NONE);
    let mesh = world
        .resource_mut::<Assets<Mesh>>()
        .add(Plane3d::default().mesh().size(200.0, 200.0));
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            double_sided,
            cull_mode: (!double_sided).then_some(bevy::render::render_resource::Face::Back),
            ..default()
        });
    world.spawn((
        DirectionalLight {
            illuminance: 20_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(0.0, 10.0, 0.0).looking_at(Vec3::new(0.2, 0.0, 0.1), Vec3::Z),
    ));
    world.spawn((Mesh3d(mesh), MeshMaterial3d(material))).id()
}

fn render_open(camera: Transform, gi: TracedGi, double_sided: bool) -> Option<Captured> {
    let mut app = headless_app(None)?;
    let target = hdr_target(&mut app, UVec2::new(48, 32));
    let world = app.world_mut();
    open_floor(world, double_sided);
    world.spawn((
        linear_hdr_camera(),
        RenderTarget::Image(target.clone().into()),
        camera,
        gi,
    ));
    for _ in 0..8 {
        app.update();
    }
    Some(capture(&mut app, &target))
}

#[test]
fn constant_input_ao_stays_one_on_a_flat_floor() {
    // No occluder anywhere: HBAO must leave a flat floor fully visible (its horizon bias keeps
    // depth-buffer noise on a plane from reading as occlusion).
    let camera = Transform::from_xyz(0.0, 2.0, 6.0).looking_at(Vec3::new(0.0, 0.0, -4.0), Vec3::Y);
    let gi = TracedGi {
        debug_view: DebugView::AmbientOcclusion,
        ..default()
    };
    let Some(image) = render_open(camera, gi, false) else {
        return;
    };
    let floor: Vec<f32> = image
        .pixels
        .iter()
        .map(|p| p[0])
        .filter(|&v| v > 0.0)
        .collect();
    assert!(floor.len() > 100, "the floor is not in view");
    let min = floor.iter().cloned().fold(f32::INFINITY, f32::min);
    assert!(min > 0.999, "flat floor occluded: AO down to {min}");
}

#[test]
fn a_surface_seen_from_behind_gets_no_light_from_its_front() {
    // A double-sided floor lit from above, seen from below: its back face (normal flipped
    // towards the camera) looks down into empty, unlit space, so it must get no far light:
    // none leaks from the sunlit side.
    let camera = Transform::from_xyz(0.0, -3.0, 0.0).looking_at(Vec3::new(0.5, 0.0, 0.3), Vec3::Z);
    let gi = TracedGi {
        debug_view: DebugView::RawFarIrradiance,
        rays_per_pixel: 16,
        ..default()
    };
    let Some(image) = render_open(camera, gi.clone(), true) else {
        return;
    };
    // The back face is in view: the AO view is non-zero exactly where there is a surface.
    let ao = TracedGi {
        debug_view: DebugView::AmbientOcclusion,
        ..gi
    };
    let Some(coverage) = render_open(camera, ao, true) else {
        return;
    };
    let covered = coverage.pixels.iter().filter(|p| p[0] > 0.0).count();
    assert!(
        covered * 2 > coverage.pixels.len(),
        "the back face is not in view ({covered} pixels)"
    );
    assert!(image.all_finite());
    let brightest = image.brightest();
    assert_eq!(
        brightest, 0.0,
        "light leaks through to the back face: {brightest}"
    );
}

/// Mean of `image` (channel average) over the pixels `keep` selects.
fn mean_where(image: &Captured, keep: impl Fn(u32, u32) -> bool) -> f32 {
    let (mut sum, mut n) = (0.0, 0.0);
    for y in 0..image.height {
        for x in 0..image.width {
            if keep(x, y) {
                let p = image.at(x, y);
                sum += (p[0] + p[1] + p[2]) / 3.0;
                n += 1.0;
            }
        }
    }
    assert!(n > 0.0, "no pixels selected");
    sum / n
}

#[test]
fn depth_discontinuities_do_not_bleed_in_the_filter_or_hbao() {
    // A panel facing a bright emitter behind the camera floats in front of a floor that sees
    // that emitter only at grazing angles: the panel's irradiance is several times the floor's.
    // Along the panel's left and right edges, the filtered irradiance on each side must stay
    // close to that side's own (converged) raw irradiance, not be pulled towards the other.
    let size = UVec2::new(128, 96);
    let Some(mut app) = headless_app(None) else {
        return;
    };
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, size);
    let world = app.world_mut();
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let floor = meshes.add(Plane3d::default().mesh().size(200.0, 200.0));
    let panel = meshes.add(Rectangle::new(2.0, 1.5));
    let emitter = meshes.add(Rectangle::new(30.0, 6.0));
    let mut materials = world.resource_mut::<Assets<StandardMaterial>>();
    let white = materials.add(StandardMaterial::default());
    let glow = materials.add(StandardMaterial {
        base_color: Color::BLACK,
        emissive: LinearRgba::rgb(2.0, 2.0, 2.0),
        ..default()
    });
    world.spawn((Mesh3d(floor), MeshMaterial3d(white.clone())));
    let panel_at = Vec3::new(0.0, 1.5, -4.0);
    world.spawn((
        Mesh3d(panel),
        MeshMaterial3d(white),
        Transform::from_translation(panel_at),
    ));
    // Behind the camera, facing the scene (-z).
    world.spawn((
        Mesh3d(emitter),
        MeshMaterial3d(glow),
        Transform::from_xyz(0.0, 3.0, 8.0).looking_to(Vec3::Z, Vec3::Y),
    ));
    let camera = world
        .spawn((
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            Transform::from_xyz(0.0, 2.0, 2.0).looking_at(panel_at, Vec3::Y),
            TracedGi {
                debug_view: DebugView::RawFarIrradiance,
                rays_per_pixel: 64,
                trace_resolution: TraceResolution::Full,
                ..default()
            },
        ))
        .id();
    for _ in 0..8 {
        app.update();
    }
    let raw = capture(&mut app, &target);
    app.world_mut()
        .get_mut::<TracedGi>(camera)
        .unwrap()
        .debug_view = DebugView::FilteredFarIrradiance;
    for _ in 0..3 {
        app.update();
    }
    let filtered = capture(&mut app, &target);
    app.world_mut()
        .get_mut::<TracedGi>(camera)
        .unwrap()
        .debug_view = DebugView::AmbientOcclusion;
    for _ in 0..3 {
        app.update();
    }
    let ao = capture(&mut app, &target);
    // The panel's rectangle on screen.
    let world = app.world_mut();
    let mut q = world.query::<(&Camera, &GlobalTransform)>();
    let (cam, transform) = q.get(world, camera).unwrap();
    let corners = [(-1.0, -0.75), (1.0, -0.75), (1.0, 0.75), (-1.0, 0.75)].map(|(x, y)| {
        cam.world_to_viewport(transform, panel_at + Vec3::new(x, y, 0.0))
            .unwrap()
    });
    let (x0, x1) = (
        corners.iter().map(|c| c.x).fold(f32::MAX, f32::min),
        corners.iter().map(|c| c.x).fold(0.0, f32::max),
    );
    let (y0, y1) = (
        corners.iter().map(|c| c.y).fold(f32::MAX, f32::min),
        corners.iter().map(|c| c.y).fold(0.0, f32::max),
    );
    // Rows beside the panel; only pixels with a surface (the AO view is 0 on the sky).
    let rows = |y: u32| (y as f32) > y0 + 3.0 && (y as f32) < y1 - 3.0;
    let surface = |x: u32, y: u32| ao.at(x, y)[0] > 0.0;
    let inside_band = |x: u32, y: u32| {
        let xf = x as f32 + 0.5;
        rows(y)
            && surface(x, y)
            && ((xf > x0 + 1.0 && xf < x0 + 6.0) || (xf < x1 - 1.0 && xf > x1 - 6.0))
    };
    let outside_band = |x: u32, y: u32| {
        let xf = x as f32 + 0.5;
        rows(y)
            && surface(x, y)
            && ((xf < x0 - 1.0 && xf > x0 - 6.0) || (xf > x1 + 1.0 && xf < x1 + 6.0))
    };
    let (panel_raw, panel_filtered) = (
        mean_where(&raw, inside_band),
        mean_where(&filtered, inside_band),
    );
    let (floor_raw, floor_filtered) = (
        mean_where(&raw, outside_band),
        mean_where(&filtered, outside_band),
    );
    eprintln!(
        "panel edge: raw {panel_raw:.4}, filtered {panel_filtered:.4}; floor edge: raw {floor_raw:.4}, filtered {floor_filtered:.4}"
    );
    // HBAO: the panel is metres in front of the floor, far beyond the AO radius, so neither side
    // of the edge may darken the other (both are flat: visibility 1).
    let (panel_ao, floor_ao) = (mean_where(&ao, inside_band), mean_where(&ao, outside_band));
    eprintln!("AO along the edge: panel {panel_ao:.4}, floor {floor_ao:.4}");
    assert!(
        panel_ao > 0.99 && floor_ao > 0.99,
        "HBAO darkens across a depth edge: panel {panel_ao}, floor {floor_ao}"
    );
    assert!(
        panel_raw > 2.0 * floor_raw,
        "the scene does not set up a contrast"
    );
    // A plain blur would carry about half of the contrast across the edge; edge-aware filtering
    // must carry less than 10% (before depth-aware downsampling it carried 15% onto the floor).
    let contrast = panel_raw - floor_raw;
    assert!(
        panel_raw - panel_filtered < 0.1 * contrast,
        "the floor's light bleeds onto the panel"
    );
    assert!(
        floor_filtered - floor_raw < 0.1 * contrast,
        "the panel's light bleeds onto the floor"
    );
}

#[test]
fn disoccluded_pixels_are_right_on_the_first_frame() {
    // A box in front of a sunlit floor moves out of view: the floor it uncovers must show its
    // own light at once (no stale history), matching the same view a second later.
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let target = hdr_target(&mut app, UVec2::new(64, 48));
    let world = app.world_mut();
    open_floor(world, false);
    // A uniform sky, so the uncovered floor has far light of its own to show.
    world.insert_resource(GlobalAmbientLight {
        brightness: 300.0,
        ..default()
    });
    let mesh = world
        .resource_mut::<Assets<Mesh>>()
        .add(Cuboid::new(1.0, 1.0, 1.0));
    let red = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::from_color(Color::srgb(0.9, 0.1, 0.1)));
    let cube = world
        .spawn((
            Mesh3d(mesh),
            MeshMaterial3d(red),
            Transform::from_xyz(0.0, 0.5, 0.0),
        ))
        .id();
    world.spawn((
        linear_hdr_camera(),
        RenderTarget::Image(target.clone().into()),
        Transform::from_xyz(0.0, 3.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
        TracedGi {
            debug_view: DebugView::FilteredFarIrradiance,
            rays_per_pixel: 16,
            ..default()
        },
    ));
    for _ in 0..8 {
        app.update();
    }
    let before = capture(&mut app, &target);
    app.world_mut()
        .get_mut::<Transform>(cube)
        .unwrap()
        .translation
        .x = 1000.0;
    // The BVH rebuild finishes within a frame or two; capture as soon as the move shows.
    update_until(&mut app, 100, |app| {
        app.world()
            .resource::<bevy_traced_gi::scene::TracedGiSceneStats>()
            .bvh_builds
            >= 2
    });
    let first = capture(&mut app, &target);
    for _ in 0..20 {
        app.update();
    }
    let later = capture(&mut app, &target);
    // The centre, where the cube was.
    let centre = |img: &Captured| img.mean_rgb(32, 24, 4);
    let (b, f, l) = (centre(&before), centre(&first), centre(&later));
    eprintln!("uncovered floor: before {b:?}, first frame {f:?}, a second later {l:?}");
    assert!(first.all_finite() && later.all_finite());
    for c in 0..3 {
        assert!(
            (f[c] - l[c]).abs() <= 0.1 * l[c].max(1e-3),
            "channel {c}: first {} vs later {}",
            f[c],
            l[c]
        );
    }
    assert!(
        (b[0] - l[0]).abs() > 0.1 * l[0].max(1e-3),
        "the cube did not change the view"
    );
}
