//! Secondary rays leaving hit points (origins moved with the Wächter–Binder offset, tmin = 0)
//! never hit the triangle they leave, for tiny and far-from-the-origin scenes, on GPU and CPU.

use std::sync::Arc;

use bevy::math::{Affine3A, EulerRot, Quat, Vec3};
use bevy_traced_gi::{
    ray_query::Ray,
    scene::{Blas, SceneBvh, SceneGeometry, SceneInstance},
};
use harness::*;

const RAYS: usize = 100_000;

/// Rays at a terrain and a sphere above it, then from each hit a ray into the hemisphere the
/// first ray came from (half of them grazing, within 1° of the surface).
fn scene_and_rays(scale: f32, offset: Vec3) -> (SceneBvh, Vec<Ray>, Vec<Ray>) {
    let mut tris = terrain(120, 3);
    tris.extend(scaled(&cube_sphere(40), 0.4, Vec3::new(0.0, 0.6, 0.0)));
    let tris = scaled(&tris, scale, offset);
    let bvh = SceneBvh::build(&SceneGeometry::from_triangles(&tris)).unwrap();
    assert_eq!(
        bvh.triangle_count(),
        tris.len(),
        "no triangle may degenerate at this scale"
    );
    let rays = rays_at(&bvh, scale, offset);
    (bvh, rays.0, rays.1)
}

/// The same scene as two instances (the terrain, the sphere) of unit meshes, placed by
/// transforms that scale (non-uniformly: ×0.8 and ×1.25 across), tilt and move them.
fn instanced_scene_and_rays(scale: f32, offset: Vec3) -> (SceneBvh, Vec<Ray>, Vec<Ray>) {
    let blas =
        |tris: &[[Vec3; 3]]| Arc::new(Blas::build(&SceneGeometry::from_triangles(tris)).unwrap());
    let blases = vec![blas(&terrain(120, 3)), blas(&cube_sphere(40))];
    let tilt = Quat::from_euler(EulerRot::XYZ, 0.05, 0.6, -0.04);
    let place = |s: Vec3, at: Vec3| {
        Affine3A::from_scale_rotation_translation(s * scale, tilt, offset + tilt * (at * scale))
    };
    let stretch = Vec3::new(0.8, 1.0, 1.25);
    let instances = vec![
        SceneInstance::new(0, place(stretch, Vec3::ZERO), 0).unwrap(),
        SceneInstance::new(1, place(stretch * 0.4, Vec3::new(0.0, 0.6, 0.0)), 0).unwrap(),
    ];
    let bvh = SceneBvh::from_instances(blases, instances, vec![]).unwrap();
    let rays = rays_at(&bvh, scale, offset);
    (bvh, rays.0, rays.1)
}

/// Rays down at the terrain around `offset` (size `scale`), and for each a direction to leave
/// its hit by.
fn rays_at(bvh: &SceneBvh, scale: f32, offset: Vec3) -> (Vec<Ray>, Vec<Ray>) {
    let mut rng = Pcg::new(5);
    let (mut first, mut next) = (Vec::new(), Vec::new());
    while first.len() < RAYS {
        let target = offset + scale * Vec3::new(rng.range(-1.0, 1.0), 0.0, rng.range(-1.0, 1.0));
        let origin = offset + scale * (Vec3::new(0.0, 2.0, 0.0) + rng.unit_vector());
        let ray = Ray::new(origin, target - origin);
        let Some(hit) = bvh.closest_hit(&ray) else {
            continue;
        };
        let n = bvh.hit_geometric_normal(&hit);
        let n = if n.dot(ray.direction) > 0.0 { -n } else { n };
        let mut d = rng.unit_vector();
        if d.dot(n) < 0.0 {
            d = -d;
        }
        if first.len() % 2 == 0 {
            // Grazing: within 1° above the tangent plane.
            let tangent = (d - d.dot(n) * n).normalize();
            d = tangent + n * rng.range(1e-4, 0.017);
        }
        first.push(ray);
        next.push(Ray::new(Vec3::ZERO, d));
    }
    (first, next)
}

fn check(scale: f32, offset: Vec3) {
    check_scene(scene_and_rays(scale, offset));
    check_scene(instanced_scene_and_rays(scale, offset));
}

fn check_scene((bvh, first, next): (SceneBvh, Vec<Ray>, Vec<Ray>)) {
    let cpu_self_hits = first
        .iter()
        .zip(&next)
        .filter(|(r, n)| match bvh.bounce_hit(r, n) {
            (Some(a), Some(b)) => (a.instance, a.triangle) == (b.instance, b.triangle),
            _ => false,
        })
        .count();
    assert_eq!(
        cpu_self_hits, 0,
        "CPU: secondary rays hitting their own triangle"
    );

    let Some(gpu) = gpu() else { return };
    let scene = gpu.upload(&bvh).unwrap();
    let pairs = gpu.bounce_hits(&scene, &first, &next);
    let primary_hits = pairs.iter().filter(|(a, _)| a.is_some()).count();
    assert!(
        primary_hits >= RAYS * 99 / 100,
        "GPU primary hits {primary_hits}"
    );
    let gpu_self_hits = pairs
        .iter()
        .filter(|(a, b)| {
            matches!((a, b), (Some(a), Some(b)) if (a.instance, a.triangle) == (b.instance, b.triangle))
        })
        .count();
    assert_eq!(
        gpu_self_hits, 0,
        "GPU: secondary rays hitting their own triangle"
    );
}

#[test]
fn unit_scene_at_the_origin() {
    check(1.0, Vec3::ZERO);
}

#[test]
fn scene_scaled_by_1e_minus_3() {
    check(1e-3, Vec3::ZERO);
}

#[test]
fn scene_translated_1e4_from_the_origin() {
    check(1.0, Vec3::new(1e4, -1e4, 1e4));
}

/// Without the offset, the same rays do hit their own triangle: the test can fail.
#[test]
fn without_the_offset_rays_do_hit_themselves() {
    let (bvh, first, next) = scene_and_rays(1.0, Vec3::new(1e4, -1e4, 1e4));
    let self_hits = first
        .iter()
        .zip(&next)
        .filter(|(r, n)| {
            let Some(a) = bvh.closest_hit(r) else {
                return false;
            };
            let naive = Ray::new(bvh.hit_position(&a), n.direction);
            bvh.closest_hit(&naive)
                .is_some_and(|b| b.triangle == a.triangle)
        })
        .count();
    assert!(
        self_hits > 100,
        "only {self_hits} self hits without the offset"
    );
}
