//! The GPU traversal (shaders/scene.wgsl on whatever adapter wgpu finds, lavapipe in CI) against
//! the CPU one, ray for ray, over two meshes of more than 100,000 triangles.

mod common;

use bevy::math::Vec3;
use bevy_traced_gi::{
    ray_query::{GpuRayQuery, Ray, RayHit},
    scene::{SceneBvh, SceneGeometry},
};
use common::*;

const RAYS_PER_MESH: usize = 200_000;

/// Disagreements that are ties: a ray through a shared edge or vertex may report either
/// triangle (or, in the last ulp, one of them may just miss where the other just hits).
#[derive(Default, Debug)]
struct Parity {
    hits: usize,
    misses: usize,
    edge_ties: usize,
}

fn is_on_edge(hit: &RayHit) -> bool {
    edge_distance(hit.barycentrics) < 1e-5
}

fn compare(bvh: &SceneBvh, gpu: &GpuRayQuery, rays: &[Ray]) -> Parity {
    let scene = gpu.upload(bvh).unwrap();
    let gpu_hits = gpu.closest_hits(&scene, rays);
    let mut p = Parity::default();
    for (i, (ray, g)) in rays.iter().zip(&gpu_hits).enumerate() {
        let c = bvh.closest_hit(ray);
        match (c, *g) {
            (None, None) => p.misses += 1,
            (Some(c), Some(g)) => {
                p.hits += 1;
                let rel = (c.t - g.t).abs() / c.t.abs().max(1e-30);
                if c.triangle == g.triangle {
                    assert!(rel <= 1e-5, "ray {i}: t {} (CPU) vs {} (GPU)", c.t, g.t);
                    let db = (c.barycentrics - g.barycentrics).abs().max_element();
                    assert!(
                        db < 1e-4,
                        "ray {i}: barycentrics {} vs {}",
                        c.barycentrics,
                        g.barycentrics
                    );
                } else {
                    // Another triangle at the same distance, where the two meet.
                    assert!(
                        rel <= 1e-5 && (is_on_edge(&c) || is_on_edge(&g)),
                        "ray {i} {ray:?}: CPU hit {c:?}, GPU hit {g:?}"
                    );
                    p.edge_ties += 1;
                }
            }
            (Some(h), None) | (None, Some(h)) => {
                assert!(is_on_edge(&h), "ray {i} {ray:?}: CPU {c:?}, GPU {g:?}");
                p.edge_ties += 1;
            }
        }
    }

    // Shadow queries with a finite tmax agree exactly except at the same ties.
    let shadow: Vec<Ray> = rays.iter().map(|r| Ray { tmax: 0.5, ..*r }).collect();
    let gpu_any = gpu.any_hits(&scene, &shadow);
    let any_mismatch = shadow
        .iter()
        .zip(&gpu_any)
        .filter(|(r, g)| bvh.any_hit(r) != **g)
        .count();
    assert!(
        any_mismatch <= p.edge_ties.max(2),
        "{any_mismatch} any-hit mismatches"
    );
    p
}

fn check_mesh(name: &str, tris: Vec<[Vec3; 3]>, seed: u64) {
    assert!(tris.len() >= 100_000, "{name}: {} triangles", tris.len());
    let Some(gpu) = gpu() else { return };
    let bvh = SceneBvh::build(&SceneGeometry::from_triangles(&tris)).unwrap();
    let rays = random_rays(&tris, RAYS_PER_MESH, seed);
    let p = compare(&bvh, &gpu, &rays);
    eprintln!("{name}: {} triangles, {p:?}", tris.len());
    // Both outcomes are common, so the comparison says something about each.
    assert!(
        p.hits > RAYS_PER_MESH / 10 && p.misses > RAYS_PER_MESH / 10,
        "{p:?}"
    );
    // Ties need a ray to pass within an ulp of an edge: rare for random rays.
    assert!(p.edge_ties <= RAYS_PER_MESH / 10_000, "{p:?}");
}

#[test]
fn gpu_matches_cpu_on_a_terrain() {
    check_mesh("terrain", terrain(230, 7), 1);
}

#[test]
fn gpu_matches_cpu_on_a_closed_sphere_with_bumps() {
    // A sphere with a displaced surface: closed, curved, with many grazing angles.
    let tris: Vec<[Vec3; 3]> = cube_sphere(100)
        .into_iter()
        .map(|t| t.map(|p| p * (1.0 + 0.05 * (9.0 * p.x).sin() * (7.0 * p.y).cos())))
        .collect();
    check_mesh("bumpy sphere", tris, 2);
}
