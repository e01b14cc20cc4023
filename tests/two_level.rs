//! The two-level scene (a BLAS per mesh in object space, placed by instances under a TLAS)
//! finds the hits the same scene flattened into one world-space BVH finds: unique and instanced
//! meshes, rotated, mirrored, non-uniformly scaled, scaled by 10⁻³ and translated by 10⁴, on
//! the CPU and on the GPU.

use std::sync::Arc;

use bevy::math::{Affine3A, EulerRot, Quat, Vec3};
use bevy_traced_gi::{
    ray_query::{Ray, RayHit},
    scene::{Blas, SceneBvh, SceneGeometry, SceneInstance},
};
use harness::{parity::compare, *};

/// The meshes, in object space: a closed sphere, a terrain patch, and a closed box whose
/// vertices lie on a grid of quarters (exact in f32 at 10⁴ from the origin, so the flattened
/// copy there is the same geometry and not rounded to millimetres).
fn meshes() -> Vec<Vec<[Vec3; 3]>> {
    vec![cube_sphere(20), terrain(36, 7), sliver_box(8)]
}

/// (mesh, world from object) of every instance.
fn placements() -> Vec<(usize, Affine3A)> {
    let mut rng = Pcg::new(21);
    let mut placed = vec![
        // Scaled by 10⁻³ at the origin, where f32 keeps its detail.
        (0, Affine3A::from_scale(Vec3::splat(1e-3))),
        // Translated by 10⁴, and mirrored there too.
        (2, Affine3A::from_translation(Vec3::new(1e4, 0.0, 1e4))),
        (
            2,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(-1.0, 1.0, 1.0),
                Quat::IDENTITY,
                Vec3::new(1e4, 0.0, 1e4 + 4.0),
            ),
        ),
        // The terrain once, tilted and stretched.
        (
            1,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(3.0, 0.5, 2.0),
                Quat::from_euler(EulerRot::XYZ, 0.2, 0.9, -0.1),
                Vec3::new(0.0, -3.0, 8.0),
            ),
        ),
    ];
    // A grid of spheres and boxes: rotated, non-uniformly scaled, every third mirrored.
    for i in 0..24 {
        let at = Vec3::new((i % 6) as f32 * 3.0 - 7.5, 0.0, (i / 6) as f32 * 3.0 + 3.0);
        let mut scale = Vec3::new(
            rng.range(0.4, 1.2),
            rng.range(0.4, 1.2),
            rng.range(0.4, 1.2),
        );
        if i % 3 == 0 {
            scale.x = -scale.x;
        }
        let rotation = Quat::from_euler(
            EulerRot::XYZ,
            rng.range(-3.0, 3.0),
            rng.range(-3.0, 3.0),
            rng.range(-3.0, 3.0),
        );
        placed.push((
            if i % 4 == 3 { 2 } else { 0 },
            Affine3A::from_scale_rotation_translation(scale, rotation, at),
        ));
    }
    placed
}

struct Scenes {
    two_level: SceneBvh,
    flat: SceneBvh,
    /// For each triangle of the flattened geometry: (instance, triangle in its mesh).
    flat_source: Vec<(u32, u32)>,
}

fn scenes() -> Scenes {
    let meshes = meshes();
    let placed = placements();
    let blases: Vec<Arc<Blas>> = meshes
        .iter()
        .map(|m| Arc::new(Blas::build(&SceneGeometry::from_triangles(m)).unwrap()))
        .collect();
    let instances: Vec<SceneInstance> = placed
        .iter()
        .map(|&(mesh, t)| SceneInstance::new(mesh as u32, t, 0).unwrap())
        .collect();
    let two_level = SceneBvh::from_instances(blases, instances, vec![]).unwrap();
    let mut world = Vec::new();
    let mut flat_source = Vec::new();
    for (instance, &(mesh, t)) in placed.iter().enumerate() {
        for (i, tri) in meshes[mesh].iter().enumerate() {
            world.push(tri.map(|v| t.transform_point3(v)));
            flat_source.push((instance as u32, i as u32));
        }
    }
    let flat = SceneBvh::build(&SceneGeometry::from_triangles(&world)).unwrap();
    Scenes {
        two_level,
        flat,
        flat_source,
    }
}

/// Rays at each instance from around it (most of them hit it), and rays across the scene.
fn rays(scene: &SceneBvh, per_instance: usize) -> Vec<Ray> {
    let mut rng = Pcg::new(4);
    let mut rays = Vec::new();
    for i in 0..scene.instances.len() {
        let (min, max) = scene.instance_bounds(i);
        let (centre, radius) = ((min + max) / 2.0, (max - min).length());
        for _ in 0..per_instance {
            let origin = centre + rng.unit_vector() * radius * rng.range(0.6, 1.5);
            rays.push(Ray::new(origin, rng.point_in_box(min, max) - origin));
        }
    }
    let (min, max) = scene.bounds();
    for _ in 0..20_000 {
        rays.push(Ray::new(rng.point_in_box(min, max), rng.unit_vector()));
    }
    rays
}

#[test]
fn two_level_and_flat_scenes_find_the_same_hits() {
    let scenes = scenes();
    let bvh = &scenes.two_level;
    assert!(
        bvh.stored_triangle_count() * 8 < bvh.triangle_count(),
        "instances share their mesh's triangles: {} stored for {}",
        bvh.stored_triangle_count(),
        bvh.triangle_count()
    );
    assert_eq!(scenes.flat.triangle_count(), bvh.triangle_count());
    let rays = rays(bvh, 7_000);
    assert!(rays.len() >= 200_000);

    let source = |h: &RayHit| scenes.flat_source[h.triangle as usize];
    let (mut hits, mut misses, mut edge_ties, mut any_mismatches) = (0, 0, 0, 0);
    let on_edge = |h: &RayHit| edge_distance(h.barycentrics) < 1e-4;
    for (i, ray) in rays.iter().enumerate() {
        match (scenes.flat.closest_hit(ray), bvh.closest_hit(ray)) {
            (None, None) => misses += 1,
            (Some(f), Some(t)) => {
                hits += 1;
                let rel = (f.t - t.t).abs() / f.t.abs().max(1e-30);
                // Hits near the ray's origin, or grazing: the flattened vertices' rounding (about
                // 10⁻⁷ of the instance's size, across the surface) is then all there is, however
                // large relative to t: compare the distance across the surface.
                let (lo, hi) = bvh.instance_bounds(t.instance as usize);
                let across = ray.direction.dot(bvh.hit_geometric_normal(&t)).abs();
                let close = (f.t - t.t).abs() * across <= 1e-6 * (hi - lo).length();
                if source(&f) == (t.instance, t.triangle) {
                    assert!(
                        rel <= 1e-5 || close,
                        "ray {i}: t {} (flat) vs {} (two-level)",
                        f.t,
                        t.t
                    );
                } else {
                    assert!(
                        (rel <= 1e-5 || close) && (on_edge(&f) || on_edge(&t)),
                        "ray {i} {ray:?}: flat {f:?} ({:?}), two-level {t:?}",
                        source(&f)
                    );
                    edge_ties += 1;
                }
            }
            (Some(h), None) | (None, Some(h)) => {
                assert!(on_edge(&h), "ray {i} {ray:?}: only one scene hits: {h:?}");
                edge_ties += 1;
            }
        }
        let shadow = Ray { tmax: 1.0, ..*ray };
        any_mismatches += (scenes.flat.any_hit(&shadow) != bvh.any_hit(&shadow)) as usize;
    }
    eprintln!(
        "{} rays: {hits} hits, {misses} misses, {edge_ties} edge ties, {any_mismatches} shadow \
         rays that disagree; {} instances of {} BLASes, TLAS depth {}",
        rays.len(),
        bvh.instances.len(),
        bvh.blases.len(),
        bvh.tlas_depth
    );
    assert!(hits > rays.len() / 2, "{hits} hits");
    assert!(edge_ties * 1000 <= rays.len(), "{edge_ties} edge ties");
    // Shadow rays disagree only where closest hits tie at an edge (ending at a target point on
    // an edge, or grazing one).
    assert!(
        any_mismatches <= edge_ties.max(2),
        "{any_mismatches} shadow rays disagree"
    );

    let Some(gpu) = gpu() else { return };
    let p = compare(bvh, &gpu, &rays);
    eprintln!("two-level, GPU vs CPU: {p:?}");
    assert!(p.edge_ties * 1000 <= rays.len(), "{p:?}");
    let p = compare(&scenes.flat, &gpu, &rays);
    eprintln!("flat, GPU vs CPU: {p:?}");
}

#[test]
fn thousands_of_coincident_instances_stay_within_the_stack() {
    // 5,000 instances of one closed sphere at one spot, and 100 nested ones (each 5% larger):
    // the TLAS stays within its depth bound and rays from the centre hit the innermost.
    let sphere = Arc::new(Blas::build(&SceneGeometry::from_triangles(&cube_sphere(8))).unwrap());
    let mut instances: Vec<SceneInstance> = (0..5_000)
        .map(|_| SceneInstance::new(0, Affine3A::from_translation(Vec3::X * 10.0), 0).unwrap())
        .collect();
    instances.extend((0..100).map(|i| {
        SceneInstance::new(0, Affine3A::from_scale(Vec3::splat(1.05f32.powi(i))), 0).unwrap()
    }));
    let bvh = SceneBvh::from_instances(vec![sphere], instances, vec![]).unwrap();
    assert!(
        bvh.depth() <= bevy_traced_gi::scene::bvh::TRAVERSAL_STACK_SIZE as u32,
        "depth {}",
        bvh.depth()
    );
    let rays = rays_from(Vec3::ZERO, 20_000, 9);
    for ray in &rays {
        let hit = bvh
            .closest_hit(ray)
            .expect("no ray escapes the nested spheres");
        assert_eq!(hit.instance, 5_000, "the innermost sphere is the closest");
    }
    let from_inside_copies = rays_from(Vec3::X * 10.0, 20_000, 10);
    assert!(from_inside_copies.iter().all(|r| bvh.any_hit(r)));
    let Some(gpu) = gpu() else { return };
    let scene = gpu.upload(&bvh).unwrap();
    let gpu_hits = gpu.closest_hits(&scene, &rays);
    assert!(
        gpu_hits
            .iter()
            .all(|h| h.is_some_and(|h| h.instance == 5_000))
    );
    assert!(gpu.any_hits(&scene, &from_inside_copies).iter().all(|h| *h));
}
