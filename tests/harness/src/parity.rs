//! GPU against CPU traversal, ray for ray.

use bevy_traced_gi::{
    ray_query::{GpuRayQuery, Ray, RayHit},
    scene::SceneBvh,
};

use crate::edge_distance;

/// Disagreements that are ties: a ray through a shared edge or vertex may report either
/// triangle (or, in the last ulp, one of them may just miss where the other just hits).
#[derive(Default, Debug)]
pub struct Parity {
    pub hits: usize,
    pub misses: usize,
    pub edge_ties: usize,
    /// Another triangle at the same distance and in the same place (coincident copies).
    pub coincident_ties: usize,
}

fn is_on_edge(hit: &RayHit) -> bool {
    edge_distance(hit.barycentrics) < 1e-5
}

/// Traces `rays` on the GPU and the CPU and checks that they agree ray for ray, closest hit
/// and any hit (tmax 0.5), up to ties; returns the counts.
pub fn compare(bvh: &SceneBvh, gpu: &GpuRayQuery, rays: &[Ray]) -> Parity {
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
                if (c.instance, c.triangle) == (g.instance, g.triangle) {
                    assert!(rel <= 1e-5, "ray {i}: t {} (CPU) vs {} (GPU)", c.t, g.t);
                    let db = (c.barycentrics - g.barycentrics).abs().max_element();
                    assert!(
                        db < 1e-4,
                        "ray {i}: barycentrics {} vs {}",
                        c.barycentrics,
                        g.barycentrics
                    );
                } else if rel <= 1e-5 && bvh.hit_triangle(&c) == bvh.hit_triangle(&g) {
                    p.coincident_ties += 1;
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
