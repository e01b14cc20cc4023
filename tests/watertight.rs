//! No ray escapes a closed mesh: random rays, and rays aimed exactly at shared edges and vertices,
//! from inside a closed sphere of more than 300,000 triangles, on the GPU and on the CPU; the
//! same inside an instance of it that rotates, stretches and moves it (the watertight test runs
//! in object space there).

use std::sync::Arc;

use bevy::math::{Affine3A, EulerRot, Quat, Vec3};
use bevy_traced_gi::{
    ray_query::Ray,
    scene::{Blas, SceneBvh, SceneGeometry, SceneInstance},
};
use harness::*;

#[test]
fn no_ray_escapes_a_closed_sphere() {
    let tris = cube_sphere(160);
    assert!(tris.len() >= 300_000);
    let bvh = SceneBvh::build(&SceneGeometry::from_triangles(&tris)).unwrap();
    let rays = rays_inside(&tris);
    assert_no_escapes(&bvh, &rays);
}

#[test]
fn no_ray_escapes_a_rotated_scaled_instance_of_it() {
    let tris = cube_sphere(160);
    let blas = Arc::new(Blas::build(&SceneGeometry::from_triangles(&tris)).unwrap());
    let transform = Affine3A::from_scale_rotation_translation(
        Vec3::new(2.5, 0.7, 1.3),
        Quat::from_euler(EulerRot::XYZ, 0.4, -1.1, 2.3),
        Vec3::new(-40.0, 15.0, 120.0),
    );
    // The sphere once more, elsewhere, so the TLAS has more than the one leaf.
    let other = Affine3A::from_translation(Vec3::new(100.0, 0.0, 0.0));
    let instances = [transform, other].map(|t| SceneInstance::new(0, t, 0).unwrap());
    let bvh = SceneBvh::from_instances(vec![blas], instances.to_vec(), vec![]).unwrap();
    // The same rays, placed in the world by the instance's transform: exactly at vertices and
    // edges as far as f32 can place them.
    let rays: Vec<Ray> = rays_inside(&tris)
        .iter()
        .map(|r| Ray {
            origin: transform.transform_point3(r.origin),
            direction: transform.transform_vector3(r.direction),
            ..*r
        })
        .collect();
    assert_no_escapes(&bvh, &rays);
}

/// Random rays from inside, axis-aligned ones, and rays through vertices and along edges.
fn rays_inside(tris: &[[Vec3; 3]]) -> Vec<Ray> {
    let mut rng = Pcg::new(11);
    let mut rays = Vec::with_capacity(1_050_000);
    // Random directions from random points well inside.
    for _ in 0..400_000 {
        let o = rng.unit_vector() * rng.range(0.0, 0.9);
        rays.push(Ray::new(o, rng.unit_vector()));
    }
    // Axis-aligned with ±0.0 components: straight at the cube's seams and corners.
    for _ in 0..50_000 {
        let o = rng.unit_vector() * rng.range(0.0, 0.5);
        rays.push(Ray::new(o, rng.axis_direction()));
    }
    // Exactly at vertices: from the centre the direction *is* the vertex, so the ray passes
    // through it exactly; from other points it passes within rounding of it.
    for i in 0..300_000 {
        let v = tris[rng.below(tris.len())][rng.below(3)];
        let o = if i % 2 == 0 {
            Vec3::ZERO
        } else {
            rng.unit_vector() * rng.range(0.0, 0.5)
        };
        rays.push(Ray::new(o, v - o));
    }
    // At shared edges: their midpoints, and points along them.
    for _ in 0..300_000 {
        let t = tris[rng.below(tris.len())];
        let e = rng.below(3);
        let s = if rng.f32() < 0.5 { 0.5 } else { rng.f32() };
        let p = t[e] + s * (t[(e + 1) % 3] - t[e]);
        let o = if rng.f32() < 0.5 {
            Vec3::ZERO
        } else {
            rng.unit_vector() * rng.range(0.0, 0.5)
        };
        rays.push(Ray::new(o, p - o));
    }
    assert!(rays.len() >= 1_000_000);
    rays
}

fn assert_no_escapes(bvh: &SceneBvh, rays: &[Ray]) {
    let cpu_escapes = rays.iter().filter(|r| bvh.closest_hit(r).is_none()).count();
    let cpu_any_escapes = rays.iter().filter(|r| !bvh.any_hit(r)).count();
    assert_eq!(
        (cpu_escapes, cpu_any_escapes),
        (0, 0),
        "CPU escapes (closest, any)"
    );

    let Some(gpu) = gpu() else { return };
    let scene = gpu.upload(bvh).unwrap();
    let gpu_escapes = gpu
        .closest_hits(&scene, rays)
        .iter()
        .filter(|h| h.is_none())
        .count();
    let gpu_any_escapes = gpu.any_hits(&scene, rays).iter().filter(|h| !**h).count();
    assert_eq!(
        (gpu_escapes, gpu_any_escapes),
        (0, 0),
        "GPU escapes (closest, any) of {}",
        rays.len()
    );
}
