//! The GPU traversal (shaders/scene/traversal.wgsl on whatever adapter wgpu finds, lavapipe in CI) against
//! the CPU one, ray for ray, over two meshes of more than 100,000 triangles.

use bevy::math::Vec3;
use bevy_traced_gi::scene::{SceneBvh, SceneGeometry};
use harness::{parity::compare, *};

const RAYS_PER_MESH: usize = 200_000;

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
