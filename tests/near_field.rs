//! The near field traced against the scene (`NearFieldOcclusion::RayTraced`) where the answer is
//! known: a flat floor is unoccluded, the inside of a box smaller than the radius is fully
//! occluded, and beside a wall (two perpendicular planes) the cosine-weighted visibility within
//! the radius has a closed form; HBAO's value in the same corner is printed beside it (and held
//! within 5%).

use bevy::{mesh::VertexAttributeValues, prelude::*};
use bevy_traced_gi::{
    DebugView, NearFieldOcclusion, NearFieldSettings, TracedGi, render::stats::TracedGiStats,
};
use harness::*;

const SIZE: UVec2 = UVec2::new(160, 90);
const RADIUS: f32 = 0.5;

fn near_field(occlusion: NearFieldOcclusion) -> TracedGi {
    TracedGi {
        near_field: NearFieldSettings {
            occlusion,
            radius: RADIUS,
            ..default()
        },
        debug_view: DebugView::AmbientOcclusion,
        ..default()
    }
}

const TRACED: NearFieldOcclusion = NearFieldOcclusion::RayTraced { rays_per_pixel: 64 };

fn white(world: &mut World) -> Handle<StandardMaterial> {
    world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::from_color(Color::WHITE))
}

fn add_mesh(world: &mut World, mesh: impl Into<Mesh>, transform: Transform) {
    let mesh = world.resource_mut::<Assets<Mesh>>().add(mesh.into());
    let material = white(world);
    world.spawn((Mesh3d(mesh), MeshMaterial3d(material), transform));
}

/// A headless app with a white floor (y = 0, 40 m across, far past the radius), what `add`
/// puts beside it, and an AO-view camera at `at` with `occlusion`.
fn floor_scene(
    occlusion: NearFieldOcclusion,
    at: Transform,
    add: impl FnOnce(&mut World),
) -> Option<(App, Entity, Handle<Image>)> {
    let mut app = headless_app(None)?;
    let target = hdr_target(&mut app, SIZE);
    let world = app.world_mut();
    add_mesh(
        world,
        Plane3d::new(Vec3::Y, Vec2::splat(20.0)),
        Transform::default(),
    );
    add(world);
    let camera = spawn_gi_camera(world, &target, near_field(occlusion), at);
    Some((app, camera, target))
}

/// Renders until the camera's near-field pass has run on the uploaded scene, then returns
/// `frames` AO images averaged (each frame traces new rays), and the passes that ran.
fn ao_image(
    app: &mut App,
    camera: Entity,
    target: &Handle<Image>,
    frames: usize,
) -> (Vec<f32>, Vec<&'static str>) {
    let passes_run = |app: &App| {
        app.world()
            .resource::<TracedGiStats>()
            .last_frame()
            .passes_run(camera)
    };
    // Settings changed since the last frame take effect in the next.
    app.update();
    update_until(app, 400, |app| {
        let passes = passes_run(app);
        passes.contains(&"ray_traced_ao") || passes.contains(&"hbao")
    });
    let passes = passes_run(app);
    let mut sum = vec![0.0f32; (SIZE.x * SIZE.y) as usize];
    for _ in 0..frames {
        let image = capture(app, target);
        for (s, p) in sum.iter_mut().zip(&image.pixels) {
            assert!(p[0] == p[1] && p[1] == p[2], "AO is grey: {p:?}");
            *s += p[0] / frames as f32;
        }
    }
    (sum, passes)
}

#[test]
fn a_flat_floor_is_unoccluded_and_a_box_smaller_than_the_radius_is_closed() {
    let at = Transform::from_xyz(0.0, 1.5, 3.0).looking_at(Vec3::ZERO, Vec3::Y);
    let Some((mut app, camera, target)) = floor_scene(TRACED, at, |_| {}) else {
        return;
    };
    let (floor, passes) = ao_image(&mut app, camera, &target, 2);
    assert_eq!(
        passes,
        ["ray_traced_ao", "composite"],
        "the AO view traces the near field alone"
    );
    let lowest = floor.iter().copied().fold(f32::MAX, f32::min);
    eprintln!("flat floor: lowest visibility {lowest}");
    assert_eq!(lowest, 1.0, "a flat floor is unoccluded");
    // HBAO too: depth reconstruction must not darken it.
    app.world_mut()
        .get_mut::<TracedGi>(camera)
        .unwrap()
        .near_field
        .occlusion = NearFieldOcclusion::default();
    let (floor, passes) = ao_image(&mut app, camera, &target, 1);
    assert_eq!(passes, ["hbao", "composite"]);
    let lowest = floor.iter().copied().fold(f32::MAX, f32::min);
    eprintln!("flat floor, HBAO: lowest visibility {lowest}");
    assert!(lowest >= 0.99, "HBAO darkens a flat floor: {lowest}");
    app.world_mut()
        .get_mut::<TracedGi>(camera)
        .unwrap()
        .near_field
        .occlusion = TRACED;

    // A closed box of side 0.2 (its farthest corner 0.35 away), turned inside out around a
    // camera at its centre: every ray meets a wall within the radius.
    let world = app.world_mut();
    let mut inside_out = Mesh::from(Cuboid::new(0.2, 0.2, 0.2))
        .with_inverted_winding()
        .unwrap();
    if let Some(VertexAttributeValues::Float32x3(n)) =
        inside_out.attribute_mut(Mesh::ATTRIBUTE_NORMAL)
    {
        n.iter_mut().for_each(|v| *v = v.map(|c| -c));
    }
    let at = Vec3::new(0.0, 5.0, 0.0);
    add_mesh(world, inside_out, Transform::from_translation(at));
    world.entity_mut(camera).insert((
        Transform::from_translation(at).looking_at(at + Vec3::new(1.0, -0.3, 0.4), Vec3::Y),
        Projection::Perspective(PerspectiveProjection {
            near: 0.01,
            ..default()
        }),
    ));
    // The box's BLAS arrives a few frames after it is added (its rays escape until then): once
    // the traced scene has it, the history starts over (it averages 16 frames, and a
    // pixel whose depth did not change keeps it).
    update_until(&mut app, 400, |app| {
        app.world()
            .resource::<bevy_traced_gi::scene::TracedGiScene>()
            .bvh
            .as_ref()
            .is_some_and(|b| b.triangle_count() >= 2 + 12)
    });
    app.world_mut()
        .entity_mut(camera)
        .insert(bevy_traced_gi::ResetGiHistory);
    let (inside, _) = ao_image(&mut app, camera, &target, 2);
    let highest = inside.iter().copied().fold(0.0, f32::max);
    eprintln!("inside a closed box: highest visibility {highest}");
    assert_eq!(
        highest, 0.0,
        "inside a box smaller than the radius all is occluded"
    );
}

/// Cosine-weighted share of the hemisphere not blocked within `r` at distance `d` from an
/// infinite wall perpendicular to the floor: the directions blocked are those whose horizontal
/// component towards the wall exceeds c = d/r, and the cosine-weighted hemisphere projects to
/// the uniform unit disc (Malley), so the blocked share is the disc's segment beyond c over π.
fn corner_visibility(d: f32, r: f32) -> f32 {
    let c = (d / r).min(1.0);
    1.0 - (c.acos() - c * (1.0 - c * c).sqrt()) / std::f32::consts::PI
}

/// The floor beside a wall (x = 0, facing −x, reaching 20 m as the floor does), looked at from
/// above and in front of it so that HBAO sees the wall, with `occlusion`.
fn wall_scene(occlusion: NearFieldOcclusion) -> Option<(App, Entity, Handle<Image>)> {
    let at = Transform::from_xyz(-1.6, 1.2, 0.0).looking_at(Vec3::new(-0.3, 0.0, 0.0), Vec3::Y);
    floor_scene(occlusion, at, |world| {
        add_mesh(
            world,
            Plane3d::new(Vec3::NEG_X, Vec2::splat(20.0)),
            Transform::default(),
        )
    })
}

/// Visibility along the floor beside a wall, in bins of distance from it: per bin the mean of
/// the pixels (`measured`) and of the closed form at each pixel's floor point (`expected`).
fn corner(occlusion: NearFieldOcclusion, frames: usize) -> Option<Vec<(f32, f32, f32)>> {
    let (mut app, camera, target) = wall_scene(occlusion)?;
    let (ao, _) = ao_image(&mut app, camera, &target, frames);
    let world = app.world_mut();
    let (view, transform) = world
        .query::<(&Camera, &GlobalTransform)>()
        .get(world, camera)
        .unwrap();
    let bins = [(0.05, 0.15), (0.15, 0.3), (0.3, 0.45)];
    let mut sums = vec![(0.0f64, 0.0f64, 0usize); bins.len()];
    for y in 0..SIZE.y {
        for x in 0..SIZE.x {
            let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let Ok(ray) = view.viewport_to_world(transform, centre) else {
                continue;
            };
            // The floor point this pixel sees (in front of the wall, away from the view's edges
            // where HBAO's search leaves the screen).
            let t = -ray.origin.y / ray.direction.y;
            let p = ray.origin + t * *ray.direction;
            if !(t > 0.0 && p.x < 0.0 && p.z.abs() < 0.6) || x < 8 || x + 8 > SIZE.x {
                continue;
            }
            let d = -p.x;
            if let Some(bin) = bins.iter().position(|&(lo, hi)| d >= lo && d < hi) {
                let s = &mut sums[bin];
                s.0 += ao[(y * SIZE.x + x) as usize] as f64;
                s.1 += corner_visibility(d, RADIUS) as f64;
                s.2 += 1;
            }
        }
    }
    Some(
        bins.iter()
            .zip(sums)
            .map(|(&(lo, hi), (measured, expected, n))| {
                assert!(n >= 20, "bin {lo}–{hi} m: only {n} pixels");
                (
                    (lo + hi) / 2.0,
                    (measured / n as f64) as f32,
                    (expected / n as f64) as f32,
                )
            })
            .collect(),
    )
}

#[test]
fn beside_a_wall_the_traced_near_field_matches_the_closed_form() {
    // 64 rays × 8 frames per pixel, averaged over each bin's pixels.
    let Some(traced) = corner(TRACED, 8) else {
        return;
    };
    // HBAO's history averages 16 frames: 16 captures of it, at one slice a frame and at the
    // default (two slices a frame).
    let one_slice = NearFieldOcclusion::Hbao {
        directions: 2,
        steps: 6,
    };
    let hbao = corner(one_slice, 16).unwrap();
    let two_slices = NearFieldOcclusion::default();
    assert_eq!(
        two_slices,
        NearFieldOcclusion::Hbao {
            directions: 4,
            steps: 6
        },
        "the default is two slices a frame"
    );
    let hbao_two_slices = corner(two_slices, 16).unwrap();
    for ((&(d, measured, expected), &(_, horizon, _)), &(_, horizon_two, _)) in
        traced.iter().zip(&hbao).zip(&hbao_two_slices)
    {
        let error = measured / expected - 1.0;
        eprintln!(
            "{d:.3} m from the wall: closed form {expected:.4}, traced {measured:.4} \
             ({:+.2}%), HBAO with one slice a frame {horizon:.4} ({:+.2}%), HBAO at the \
             default two {horizon_two:.4} ({:+.2}%)",
            100.0 * error,
            100.0 * (horizon / expected - 1.0),
            100.0 * (horizon_two / expected - 1.0)
        );
        assert!(error.abs() <= 0.02, "traced {measured} vs {expected}");
        // HBAO integrates the same quantity over the depth buffer's horizons: with two slices a
        // frame measured +1.6 to +2.5% (its bias above the tangent plane and 6 steps per side
        // miss a little of the wall; before the exact arc integral and the hard radius it was
        // +5 to +27%). One slice a frame averages each slice's visibility where two (the
        // default) divide their sums: up to +10%, nearest the wall.
        assert!(
            (horizon_two / expected - 1.0).abs() <= 0.05,
            "HBAO at the default two slices {horizon_two} vs {expected}"
        );
        assert!(
            (horizon / expected - 1.0).abs() <= 0.12,
            "HBAO with one slice {horizon} vs {expected}"
        );
    }
}

/// A wall just outside the view: the depth buffer never sees it, so HBAO leaves the floor beside
/// it unoccluded, while rays find it (the near field the screen cannot give).
#[test]
fn the_traced_near_field_sees_an_occluder_off_screen() {
    let visibility_at_the_edge = |occlusion: NearFieldOcclusion| -> Option<f32> {
        // The view, 2 m over the floor looking down, reaches x = ±1.47 m; the wall stands at
        // x = 1.6 m, 1 m high: off screen, 0.13 m from the floor at the view's right edge.
        let at = Transform::from_xyz(0.0, 2.0, 0.0).looking_at(Vec3::ZERO, Vec3::NEG_Z);
        let (mut app, camera, target) = floor_scene(occlusion, at, |world| {
            add_mesh(
                world,
                Cuboid::new(0.05, 1.0, 4.0),
                Transform::from_xyz(1.625, 0.5, 0.0),
            )
        })?;
        let (ao, _) = ao_image(&mut app, camera, &target, 4);
        // The two rightmost columns, away from the top and bottom edges.
        let edge: Vec<f32> = (SIZE.y / 4..SIZE.y * 3 / 4)
            .flat_map(|y| [SIZE.x - 2, SIZE.x - 1].map(|x| ao[(y * SIZE.x + x) as usize]))
            .collect();
        Some(edge.iter().sum::<f32>() / edge.len() as f32)
    };
    let Some(traced) = visibility_at_the_edge(TRACED) else {
        return;
    };
    let hbao = visibility_at_the_edge(NearFieldOcclusion::default()).unwrap();
    // Closed form at 0.13 m from the wall (radius 0.5 m): 0.66.
    eprintln!(
        "floor at the view's edge, 0.13 m from an unseen wall: traced {traced:.3}, HBAO {hbao:.3}"
    );
    assert!(
        traced < 0.8,
        "the traced near field misses the wall: {traced}"
    );
    assert!(hbao > 0.99, "HBAO cannot see the wall: {hbao}");
}

/// Mean change of the AO image between two captures (a frame or two apart) over the pixels
/// occluded in either: what the final image flickers with where the near field sees occluders.
fn ao_change(app: &mut App, target: &Handle<Image>) -> f64 {
    let (a, b) = (capture(app, target), capture(app, target));
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        if p[0] < 0.999 || q[0] < 0.999 {
            sum += f64::from((p[0] - q[0]).abs());
            n += 1;
        }
    }
    assert!(n > 500, "only {n} occluded pixels");
    sum / n as f64
}

/// The default's two slices a frame flicker less than one slice a frame once the history is
/// full: beside a wall, where the occlusion depends on the slice's direction.
#[test]
fn two_slices_a_frame_flicker_less_than_one() {
    let steady_change = |occlusion: NearFieldOcclusion| -> Option<f64> {
        let (mut app, camera, target) = wall_scene(occlusion)?;
        ao_image(&mut app, camera, &target, 1);
        for _ in 0..40 {
            app.update();
        }
        // Several pairs: one pair's change depends on where the slices turned to.
        Some((0..4).map(|_| ao_change(&mut app, &target)).sum::<f64>() / 4.0)
    };
    let Some(two) = steady_change(NearFieldOcclusion::default()) else {
        return;
    };
    let one = steady_change(NearFieldOcclusion::Hbao {
        directions: 2,
        steps: 6,
    })
    .unwrap();
    eprintln!(
        "AO change between captures, history full: default (two slices) {two:.5}, one slice {one:.5}"
    );
    assert!(
        two < 0.7 * one,
        "two slices a frame change {two} between captures, one slice {one}"
    );
}

/// Each frame turns HBAO's slices and the history averages them: beside a wall (where the
/// slices see different horizons) the AO changes from frame to frame far less once the history
/// is long than just after it starts over, and `ResetGiHistory` starts it over.
#[test]
fn the_near_field_history_averages_its_frames_and_starts_over_on_a_reset() {
    let Some((mut app, camera, target)) = wall_scene(NearFieldOcclusion::default()) else {
        return;
    };
    ao_image(&mut app, camera, &target, 1);
    let change = |app: &mut App| ao_change(app, &target);
    for _ in 0..40 {
        app.update();
    }
    let steady = change(&mut app);
    app.world_mut()
        .entity_mut(camera)
        .insert(bevy_traced_gi::ResetGiHistory);
    let fresh = change(&mut app);
    for _ in 0..40 {
        app.update();
    }
    let again = change(&mut app);
    eprintln!(
        "AO change between captures: long history {steady:.5}, just reset {fresh:.5}, long again {again:.5}"
    );
    assert!(
        steady < 0.5 * fresh && again < 0.5 * fresh,
        "the history does not average: {steady} and {again} against {fresh} after a reset"
    );
}
