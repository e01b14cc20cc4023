//! BVH build time, GPU vs CPU ray throughput on the same rays in the same run, and GPU memory
//! per triangle. `cargo bench --bench ray_query` (add `-- --quick` for a short run,
//! `-- --hard-geometry` for the hard-geometry tables only, `-- --obvhs-pre-split` for obvhs's
//! pre-split presets only). Prints Markdown tables; docs/results/bvh.md keeps them with the machine
//! they ran on.

use std::time::{Duration, Instant};

use bevy::{math::Vec3, prelude::Meshable};
use bevy_traced_gi::{
    ray_query::GpuRayQuery,
    scene::{
        SceneBvh, SceneGeometry,
        bvh::{BvhBuildSettings, SliverSplitting},
    },
};
use harness::*;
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

/// One scene of the hard-geometry table.
struct HardScene {
    name: &'static str,
    tris: Vec<[Vec3; 3]>,
    /// Rays from the mesh's inside instead of random rays around it.
    from_inside: Option<Vec3>,
}

/// Longest edge over shortest altitude, the usual aspect ratio of a triangle.
fn aspect([a, b, c]: [Vec3; 3]) -> f32 {
    let longest = (b - a).length().max((c - b).length()).max((a - c).length());
    let area2 = (b - a).cross(c - a).length();
    longest * longest / area2
}

/// Fans, slivers, coincident and nested copies against ordinary meshes: the tree as obvhs builds
/// it ("before": no sliver splitting, no rebuilt subtrees; trees past the stack rebuilt whole so
/// they can be traced at all), slivers split into pieces only ("split only": the default before
/// oriented parts) and the default build ("after"), in interleaved rounds.
fn hard_geometry(quick: bool, gpu: Option<&GpuRayQuery>) {
    let rounds = if quick { 3 } else { 5 };
    let rays_per_scene = if quick { 5_000 } else { 20_000 };
    let sliver_k = if quick { 1000 } else { 4708 };
    let scenes = [
        HardScene {
            name: "sliver box",
            tris: sliver_box(sliver_k),
            from_inside: None,
        },
        HardScene {
            name: "fan cone (1,500-triangle fans)",
            tris: fan_cone(1500),
            from_inside: None,
        },
        HardScene {
            name: "Bevy `Cylinder`, resolution 4,096",
            tris: mesh_triangles(&bevy::prelude::Mesh::from(
                bevy::prelude::Cylinder::new(0.5, 1.0)
                    .mesh()
                    .resolution(4096),
            )),
            from_inside: None,
        },
        HardScene {
            name: "centre fan, 10,000 triangles",
            tris: centre_fan(10_000),
            from_inside: None,
        },
        HardScene {
            name: "10,000 coincident triangles",
            tris: vec![[Vec3::ZERO, Vec3::X, Vec3::Y]; 10_000],
            from_inside: None,
        },
        HardScene {
            name: "100 nested spheres (768 triangles each)",
            tris: nested(&cube_sphere(8), 100, 1.05),
            from_inside: Some(Vec3::new(0.01, 0.02, 0.03)),
        },
        HardScene {
            name: "two layers of 5,000 long boards (floor and ceiling)",
            tris: layered_boards(5000),
            from_inside: None,
        },
        HardScene {
            name: "height field 100k",
            tris: terrain(224, 9),
            from_inside: None,
        },
        HardScene {
            name: "height field 1M",
            tris: terrain(if quick { 224 } else { 707 }, 9),
            from_inside: None,
        },
    ];
    println!(
        "\nHard geometry: {rays_per_scene} rays per scene (closest hit, CPU 1 thread; GPU where an adapter is), {rounds} interleaved rounds; ratios are medians (range)\n"
    );
    println!(
        "| scene | triangles | aspect ratio median (max) | depth obvhs → after | parts after | boxes per triangle after | build ms before | build ms after | build after / before | CPU krays/s before | CPU krays/s split only | CPU krays/s after | after / before | sphere of as many triangles, CPU krays/s | sphere / split only | sphere / after | GPU krays/s before | GPU krays/s after |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let before_settings = BvhBuildSettings {
        slivers: SliverSplitting::OFF,
        rebuild_degenerate: false,
        ..Default::default()
    };
    // The default before oriented parts: slivers split into pieces only.
    let split_only_settings = BvhBuildSettings {
        slivers: SliverSplitting {
            oriented_parts: false,
            ..Default::default()
        },
        ..Default::default()
    };
    for scene in &scenes {
        let geometry = SceneGeometry::from_triangles(&scene.tris);
        let rays = match scene.from_inside {
            Some(origin) => rays_from(origin, rays_per_scene, 11),
            None => random_rays(&scene.tris, rays_per_scene, 11),
        };
        let mut aspects: Vec<f32> = scene.tris.iter().map(|&t| aspect(t)).collect();
        aspects.sort_by(f32::total_cmp);
        let (mut build_b, mut build_a, mut trace_b, mut trace_a) = (vec![], vec![], vec![], vec![]);
        let (mut build_ratio, mut trace_ratio, mut sphere_ratio) = (vec![], vec![], vec![]);
        let (mut trace_split, mut sphere_split_ratio) = (vec![], vec![]);
        let mut sphere_time = vec![];
        // A closed sphere of about as many triangles (12·n²), traced with rays made the same way.
        let sphere_tris =
            cube_sphere(((scene.tris.len() as f32 / 12.0).sqrt().round() as u32).max(1));
        let sphere = SceneBvh::build(&SceneGeometry::from_triangles(&sphere_tris)).unwrap();
        let sphere_rays = match scene.from_inside {
            Some(_) => rays_from(Vec3::new(0.01, 0.02, 0.03), rays_per_scene, 11),
            None => random_rays(&sphere_tris, rays_per_scene, 11),
        };
        let mut bvhs = None;
        for round in 0..rounds {
            let (bb, before) = best(1, || {
                SceneBvh::build_with(&geometry, before_settings).unwrap()
            });
            let (ba, after) = best(1, || SceneBvh::build(&geometry).unwrap());
            let split_only = SceneBvh::build_with(&geometry, split_only_settings).unwrap();
            let trace = |bvh: &SceneBvh, rays: &[bevy_traced_gi::ray_query::Ray]| {
                best(1, || {
                    rays.iter().filter(|r| bvh.closest_hit(r).is_some()).count()
                })
            };
            // The sphere first (the last tree built is still in the caches), then the three
            // trees in an order that turns each round: none is always traced first.
            let (ts, _) = trace(&sphere, &sphere_rays);
            let trees = [&before, &split_only, &after];
            let mut times = [(Duration::ZERO, 0usize); 3];
            for k in 0..3 {
                let i = (round + k) % 3;
                times[i] = trace(trees[i], &rays);
            }
            let [(tb, hits_b), (tso, hits_so), (ta, hits_a)] = times;
            assert!(
                hits_b == hits_a && hits_b == hits_so,
                "{}: the split tree finds other hits",
                scene.name
            );
            sphere_time.push(ts.as_secs_f64());
            sphere_ratio.push(ta.as_secs_f64() / ts.as_secs_f64());
            sphere_split_ratio.push(tso.as_secs_f64() / ts.as_secs_f64());
            trace_split.push(tso.as_secs_f64());
            build_b.push(bb.as_secs_f64());
            build_a.push(ba.as_secs_f64());
            trace_b.push(tb.as_secs_f64());
            trace_a.push(ta.as_secs_f64());
            build_ratio.push(ba.as_secs_f64() / bb.as_secs_f64());
            trace_ratio.push(tb.as_secs_f64() / ta.as_secs_f64());
            bvhs = Some((before, after));
        }
        let (before, after) = bvhs.unwrap();
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let gpu_krays = |bvh: &SceneBvh| {
            gpu.map_or("–".to_string(), |g| {
                let scene = g.upload(bvh).unwrap();
                g.closest_hits(&scene, &rays[..rays.len().min(1000)]);
                let (d, _) = best(3, || g.closest_hits(&scene, &rays));
                format!("{:.1}", rays.len() as f64 / d.as_secs_f64() / 1e3)
            })
        };
        println!(
            "| {} | {} | {:.0} ({:.0}) | {} → {} | {} | {:.2} | {:.1} | {:.1} | {} | {:.1} | {:.1} | {:.1} | {} | {:.1} | {} | {} | {} | {} |",
            scene.name,
            scene.tris.len(),
            aspects[aspects.len() / 2],
            aspects[aspects.len() - 1],
            before.blases[0].depth_repair.depth_before,
            after.blases.iter().map(|b| b.depth).max().unwrap_or(0),
            after.blases.len(),
            after.reference_count() as f64 / after.triangle_count() as f64,
            med(&mut build_b) * 1e3,
            med(&mut build_a) * 1e3,
            median_and_range(&mut build_ratio),
            rays.len() as f64 / med(&mut trace_b) / 1e3,
            rays.len() as f64 / med(&mut trace_split) / 1e3,
            rays.len() as f64 / med(&mut trace_a) / 1e3,
            median_and_range(&mut trace_ratio),
            rays.len() as f64 / med(&mut sphere_time) / 1e3,
            median_and_range(&mut sphere_split_ratio),
            median_and_range(&mut sphere_ratio),
            gpu_krays(&before),
            gpu_krays(&after),
        );
    }
}

/// obvhs's own remedy for slivers, measured on the same scenes: its presets with pre-splitting
/// (`slow_build`, which splits boxes large against the scene's average) against `fast_build`,
/// both as obvhs's CwBvh traced by obvhs's own traversal (not watertight), beside a sphere of as
/// many triangles built the same way.
fn obvhs_pre_split(quick: bool) {
    let rays_per_scene = if quick { 5_000 } else { 20_000 };
    let scenes = [
        ("sliver box", sliver_box(if quick { 1000 } else { 4708 })),
        ("fan cone (1,500-triangle fans)", fan_cone(1500)),
        ("height field 100k", terrain(224, 9)),
    ];
    println!(
        "\nobvhs's pre-split presets (CwBvh, obvhs's traversal, 1 thread): {rays_per_scene} rays, best of 3\n"
    );
    println!(
        "| scene | preset | pre-split | build ms | CPU krays/s | sphere of as many triangles (fast), krays/s | sphere / scene |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (name, tris) in scenes {
        let rays = random_rays(&tris, rays_per_scene, 11);
        let sphere_tris = cube_sphere(((tris.len() as f32 / 12.0).sqrt().round() as u32).max(1));
        let sphere_rays = random_rays(&sphere_tris, rays_per_scene, 11);
        let sphere_otris = obvhs_tris(&sphere_tris);
        let sphere = build_cwbvh_from_tris(
            &sphere_otris,
            BvhBuildParams::fast_build(),
            &mut Duration::default(),
        );
        let (ts, _) = best(3, || trace_cwbvh(&sphere, &sphere_otris, &sphere_rays));
        let otris = obvhs_tris(&tris);
        for (preset, params) in [
            ("fast_build", BvhBuildParams::fast_build()),
            ("slow_build", BvhBuildParams::slow_build()),
        ] {
            let (build, cwbvh) = best(1, || {
                build_cwbvh_from_tris(&otris, params, &mut Duration::default())
            });
            let (t, _) = best(3, || trace_cwbvh(&cwbvh, &otris, &rays));
            println!(
                "| {name} | `{preset}` | {} | {:.1} | {:.1} | {:.1} | {:.2} |",
                params.pre_split,
                build.as_secs_f64() * 1e3,
                rays.len() as f64 / t.as_secs_f64() / 1e3,
                sphere_rays.len() as f64 / ts.as_secs_f64() / 1e3,
                t.as_secs_f64() / ts.as_secs_f64(),
            );
        }
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let hard_only = std::env::args().any(|a| a == "--hard-geometry");
    let sizes: &[u32] = if quick {
        &[10_000, 100_000]
    } else {
        &[10_000, 100_000, 1_000_000]
    };
    let ray_count = if quick { 100_000 } else { 1_000_000 };
    let gpu = bench_gpu();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    if std::env::args().any(|a| a == "--obvhs-pre-split") {
        return obvhs_pre_split(quick);
    }
    hard_geometry(quick, gpu.as_ref());
    obvhs_pre_split(quick);
    if hard_only {
        return;
    }
    println!("\nCPU threads: {threads}; rays: {ray_count} random (incoherent), closest hit\n");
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
            build_cwbvh_from_tris(
                &otris,
                BvhBuildSettings::default().params,
                &mut Duration::default(),
            )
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
        let (build, bvh) = best(2, || {
            SceneBvh::build_with(&geometry, BvhBuildSettings::with_params(params)).unwrap()
        });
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
