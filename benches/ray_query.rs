//! BVH build time, GPU vs CPU ray throughput on the same rays in the same run, and GPU memory
//! per triangle. `cargo bench --bench ray_query` (add `-- --quick` for a short run). Prints a
//! Markdown table; the README keeps one with the machine it ran on.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use bevy::math::Vec3;
use bevy_traced_gi::{
    ray_query::GpuRayQuery,
    scene::{SceneBvh, SceneGeometry, bvh::default_build_params},
};
use common::*;
use obvhs::{BvhBuildParams, cwbvh::builder::build_cwbvh_from_tris, triangle::Triangle};

/// Best of `runs` timings: the least disturbed by the rest of the machine.
fn best<T>(runs: usize, mut f: impl FnMut() -> T) -> (Duration, T) {
    let mut best = Duration::MAX;
    let mut out = None;
    for _ in 0..runs {
        let start = Instant::now();
        let r = f();
        best = best.min(start.elapsed());
        out = Some(r);
    }
    (best, out.unwrap())
}

fn mrays(rays: usize, d: Duration) -> f64 {
    rays as f64 / d.as_secs_f64() / 1e6
}

fn obvhs_tris(tris: &[[Vec3; 3]]) -> Vec<Triangle> {
    tris.iter()
        .map(|[a, b, c]| Triangle {
            v0: From::from(a.to_array()),
            v1: From::from(b.to_array()),
            v2: From::from(c.to_array()),
        })
        .collect()
}

/// Closest hits with obvhs's own CwBvh traversal and triangle test; returns the hit count.
fn trace_cwbvh(
    cwbvh: &obvhs::cwbvh::CwBvh,
    tris: &[Triangle],
    rays: &[bevy_traced_gi::ray_query::Ray],
) -> usize {
    rays.iter()
        .filter(|r| {
            let ray = obvhs::ray::Ray::new_inf(
                From::from(r.origin.to_array()),
                From::from(r.direction.to_array()),
            );
            let mut hit = obvhs::ray::RayHit::none();
            cwbvh.ray_traverse(ray, &mut hit, |ray, id| {
                tris[cwbvh.primitive_indices[id] as usize].intersect(ray)
            })
        })
        .count()
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let sizes: &[u32] = if quick {
        &[10_000, 100_000]
    } else {
        &[10_000, 100_000, 1_000_000]
    };
    let ray_count = if quick { 100_000 } else { 1_000_000 };
    let gpu = GpuRayQuery::new().ok();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    match &gpu {
        Some(g) => println!(
            "adapter: {} ({:?}, {})",
            g.adapter_info().name,
            g.adapter_info().backend,
            g.adapter_info().driver_info
        ),
        None => println!("adapter: none (GPU columns empty)"),
    }
    println!("CPU threads: {threads}; rays: {ray_count} random (incoherent), closest hit\n");
    println!(
        "| triangles | Bvh2 build (ours, fast) ms | CwBvh build (obvhs, fast) ms | GPU Mrays/s | CPU Mrays/s 1 thread | CPU Mrays/s {threads} threads | GPU / CPU all threads | CwBvh CPU Mrays/s 1 thread (obvhs, not watertight) | GPU bytes/triangle |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for &n in sizes {
        let side = ((n / 2) as f32).sqrt().round() as u32;
        let tris = terrain(side, 9);
        let geometry = SceneGeometry::from_triangles(&tris);
        let (build, bvh) = best(3, || SceneBvh::build(&geometry).unwrap());
        let otris = obvhs_tris(&tris);
        let (cw_build, cwbvh) = best(3, || {
            build_cwbvh_from_tris(&otris, default_build_params(), &mut Duration::default())
        });
        let rays = random_rays(&tris, ray_count, 4);

        let (cpu1, cpu_hits) = best(2, || {
            rays.iter().filter(|r| bvh.closest_hit(r).is_some()).count()
        });
        let (cpu_n, _) = best(2, || {
            std::thread::scope(|s| {
                rays.chunks(rays.len().div_ceil(threads))
                    .map(|chunk| {
                        s.spawn(|| {
                            chunk
                                .iter()
                                .filter(|r| bvh.closest_hit(r).is_some())
                                .count()
                        })
                    })
                    .collect::<Vec<_>>()
                    .into_iter()
                    .map(|h| h.join().unwrap())
                    .sum::<usize>()
            })
        });
        let (cw, _) = best(2, || trace_cwbvh(&cwbvh, &otris, &rays));
        let gpu_col = gpu.as_ref().map(|g| {
            let scene = g.upload(&bvh).unwrap();
            g.closest_hits(&scene, &rays[..rays.len().min(1000)]); // warm-up
            let (d, hits) = best(3, || g.closest_hits(&scene, &rays));
            let gpu_hits = hits.iter().filter(|h| h.is_some()).count();
            assert!(
                gpu_hits.abs_diff(cpu_hits) <= rays.len() / 1000,
                "GPU and CPU disagree"
            );
            mrays(rays.len(), d)
        });
        let fmt = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
        println!(
            "| {} | {:.1} | {:.1} | {} | {:.2} | {:.2} | {} | {:.2} | {:.1} |",
            bvh.triangle_count(),
            build.as_secs_f64() * 1e3,
            cw_build.as_secs_f64() * 1e3,
            fmt(gpu_col),
            mrays(rays.len(), cpu1),
            mrays(rays.len(), cpu_n),
            fmt(gpu_col.map(|g| g / mrays(rays.len(), cpu_n))),
            mrays(rays.len(), cw),
            bvh.gpu_bytes().total() as f64 / bvh.triangle_count() as f64,
        );
    }
    println!(
        "\nGPU times include uploading rays and reading hits back (what the API user waits for)."
    );

    // Which obvhs preset, and Bvh2 or CwBvh: build time against trace speed on the largest scene.
    let n = *sizes.last().unwrap();
    let side = ((n / 2) as f32).sqrt().round() as u32;
    let tris = terrain(side, 9);
    let geometry = SceneGeometry::from_triangles(&tris);
    let otris = obvhs_tris(&tris);
    let rays = random_rays(&tris, ray_count / 4, 5);
    println!(
        "\nPresets on {} triangles ({} rays):\n",
        tris.len(),
        rays.len()
    );
    println!(
        "| obvhs preset | Bvh2 build ms (ours, incl. reorder) | Bvh2 CPU Mrays/s 1 thread (ours) | Bvh2 GPU Mrays/s (ours) | Bvh2 bytes/triangle | CwBvh build ms (obvhs) | CwBvh CPU Mrays/s 1 thread (obvhs) | CwBvh bytes/triangle (80 B nodes + 36 B triangles + 16 B shading) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (name, params) in [
        ("fastest", BvhBuildParams::fastest_build()),
        ("very_fast", BvhBuildParams::very_fast_build()),
        ("fast (default)", BvhBuildParams::fast_build()),
        ("medium", BvhBuildParams::medium_build()),
    ] {
        let (build, bvh) = best(2, || SceneBvh::build_with(&geometry, params).unwrap());
        let (cpu, _) = best(2, || {
            rays.iter().filter(|r| bvh.closest_hit(r).is_some()).count()
        });
        let gpu_col = gpu.as_ref().map(|g| {
            let scene = g.upload(&bvh).unwrap();
            g.closest_hits(&scene, &rays[..1000]);
            mrays(rays.len(), best(2, || g.closest_hits(&scene, &rays)).0)
        });
        let (cw_build, cwbvh) = best(2, || {
            build_cwbvh_from_tris(&otris, params, &mut Duration::default())
        });
        let (cw, _) = best(2, || trace_cwbvh(&cwbvh, &otris, &rays));
        let cw_bytes = cwbvh.nodes.len() * 80 + cwbvh.primitive_indices.len() * (36 + 16);
        println!(
            "| {name} | {:.1} | {:.2} | {} | {:.1} | {:.1} | {:.2} | {:.1} |",
            build.as_secs_f64() * 1e3,
            mrays(rays.len(), cpu),
            gpu_col.map_or("–".into(), |v| format!("{v:.2}")),
            bvh.gpu_bytes().total() as f64 / tris.len() as f64,
            cw_build.as_secs_f64() * 1e3,
            mrays(rays.len(), cw),
            cw_bytes as f64 / tris.len() as f64,
        );
    }
}
