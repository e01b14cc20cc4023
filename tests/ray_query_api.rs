//! The headless ray-query API on small cases with known answers, on the CPU and the GPU alike.

use bevy::math::Vec3;
use bevy_traced_gi::{
    ray_query::{GpuRayQuery, Ray},
    scene::{SceneBvh, SceneGeometry, gpu::SceneTooLarge},
};
use harness::*;

fn one_triangle() -> SceneBvh {
    let tri = [
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    SceneBvh::build(&SceneGeometry::from_triangles(&[tri])).unwrap()
}

/// Runs the same rays through both paths and checks they agree, returning the CPU's answers.
fn both(bvh: &SceneBvh, gpu: Option<&GpuRayQuery>, rays: &[Ray]) -> Vec<Option<f32>> {
    let cpu: Vec<Option<f32>> = rays
        .iter()
        .map(|r| bvh.closest_hit(r).map(|h| h.t))
        .collect();
    let cpu_any: Vec<bool> = rays.iter().map(|r| bvh.any_hit(r)).collect();
    if let Some(gpu) = gpu {
        let scene = gpu.upload(bvh).unwrap();
        let g: Vec<Option<f32>> = gpu
            .closest_hits(&scene, rays)
            .iter()
            .map(|h| h.map(|h| h.t))
            .collect();
        assert_eq!(cpu, g);
        assert_eq!(cpu_any, gpu.any_hits(&scene, rays));
    }
    cpu
}

#[test]
fn tmin_and_tmax_bound_hits_on_cpu_and_gpu() {
    let gpu = gpu();
    let bvh = one_triangle();
    let down = |tmin, tmax| Ray {
        tmin,
        tmax,
        ..Ray::new(Vec3::new(0.0, 0.0, 2.0), Vec3::NEG_Z)
    };
    let answers = both(
        &bvh,
        gpu.as_ref(),
        &[
            down(0.0, f32::INFINITY),
            down(0.0, 2.0), // open interval: the hit at exactly tmax does not count
            down(0.0, 2.001),
            down(2.0, 10.0), // nor at exactly tmin
            down(1.999, 10.0),
            // Starting 9.9e-5 above the plane (obvhs's own CwBvh test would lose this hit).
            Ray::new(Vec3::new(0.0, 0.0, 9.9e-5), Vec3::NEG_Z),
            // Direction not normalised: t is in units of its length.
            Ray::new(Vec3::new(0.0, 0.0, 2.0), Vec3::new(0.0, 0.0, -4.0)),
            Ray::new(Vec3::new(0.0, 0.0, 2.0), Vec3::Z),
            Ray::new(Vec3::new(5.0, 0.0, 2.0), Vec3::NEG_Z),
            Ray::new(Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO),
        ],
    );
    assert_eq!(
        answers,
        vec![
            Some(2.0),
            None,
            Some(2.0),
            None,
            Some(2.0),
            Some(9.9e-5),
            Some(0.5),
            None,
            None,
            None
        ]
    );
}

#[test]
fn back_faces_are_hit_and_barycentrics_locate_the_hit() {
    let bvh = one_triangle();
    let up = Ray::new(Vec3::new(0.5, -0.5, -1.0), Vec3::Z);
    let hit = bvh.closest_hit(&up).unwrap();
    assert_eq!(hit.triangle, 0);
    assert!((bvh.hit_position(&hit) - Vec3::new(0.5, -0.5, 0.0)).length() < 1e-6);
    if let Some(gpu) = gpu() {
        let scene = gpu.upload(&bvh).unwrap();
        let g = gpu.closest_hits(&scene, &[up])[0].unwrap();
        assert!((g.barycentrics - hit.barycentrics).length() < 1e-6);
    }
}

#[test]
fn an_empty_scene_hits_nothing() {
    let bvh = SceneBvh::build(&SceneGeometry::default()).unwrap();
    let mut rng = Pcg::new(3);
    let rays: Vec<Ray> = (0..1000)
        .map(|_| Ray::new(rng.unit_vector() * 0.1, rng.unit_vector()))
        .collect();
    assert!(
        both(&bvh, gpu().as_ref(), &rays)
            .iter()
            .all(Option::is_none)
    );
}

#[test]
fn a_scene_over_the_devices_limits_is_refused_with_a_clear_error() {
    let limits = wgpu::Limits {
        max_storage_buffer_binding_size: 1 << 16,
        ..wgpu::Limits::default()
    };
    let gpu = match GpuRayQuery::with_limits(limits) {
        Ok(g) => g,
        Err(e) if std::env::var("CI").as_deref() != Ok("true") => return eprintln!("SKIPPED: {e}"),
        Err(e) => panic!("{e}"),
    };
    let bvh = SceneBvh::build(&SceneGeometry::from_triangles(&terrain(60, 1))).unwrap();
    match gpu.upload(&bvh) {
        Err(SceneTooLarge::Buffer {
            name: "triangle",
            bytes,
            limit: 65536,
        }) => {
            assert_eq!(bytes, 60 * 60 * 2 * 36)
        }
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!(
            "a {}-byte triangle buffer was accepted",
            bvh.gpu_bytes().triangles
        ),
    }
}
