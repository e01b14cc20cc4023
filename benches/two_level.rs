//! What the two-level scene costs and saves, in one run: trace speed two-level ÷ flat on the
//! same rays (CPU and GPU, interleaved rounds), TLAS build time for 100 / 1,000 / 10,000
//! instances, and frame times of a headless app while 100 objects move in a 1M-triangle scene
//! and while a new 1M-triangle mesh builds its BLAS, with the bytes each frame uploads.
//! `cargo bench --bench two_level` (add `-- --quick` for a short run, `-- --frame-times` for the
//! frame times alone). Prints Markdown tables;
//! docs/results/two_level.md keeps them with the machine they ran on.

use std::{sync::Arc, time::Instant};

use bevy::{
    asset::RenderAssetUsages,
    math::{Affine3A, EulerRot, Quat, Vec3},
    mesh::{Mesh, PrimitiveTopology},
    prelude::*,
    render::RenderApp,
};
use bevy_traced_gi::{
    ray_query::{GpuRayQuery, Ray},
    scene::{
        Blas, GpuScene, SceneBvh, SceneGeometry, SceneInstance, TracedGiScene, TracedGiSceneStats,
    },
};
use harness::*;

fn percentile(values: &[f64], p: f64) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// A scene both ways: the two-level one and the same triangles flattened into world space.
struct Pair {
    name: &'static str,
    two_level: SceneBvh,
    flat: SceneBvh,
}

fn pair(name: &'static str, meshes: &[Vec<[Vec3; 3]>], placed: &[(usize, Affine3A)]) -> Pair {
    let blases: Vec<Arc<Blas>> = meshes
        .iter()
        .map(|m| Arc::new(Blas::build(&SceneGeometry::from_triangles(m)).unwrap()))
        .collect();
    let instances = placed
        .iter()
        .map(|&(m, t)| SceneInstance::new(m as u32, t, 0).unwrap())
        .collect();
    let two_level = SceneBvh::from_instances(blases, instances, vec![]).unwrap();
    let world: Vec<[Vec3; 3]> = placed
        .iter()
        .flat_map(|&(m, t)| {
            meshes[m]
                .iter()
                .map(move |tri| tri.map(|v| t.transform_point3(v)))
        })
        .collect();
    let flat = SceneBvh::build(&SceneGeometry::from_triangles(&world)).unwrap();
    Pair {
        name,
        two_level,
        flat,
    }
}

/// `count` meshes on a grid of `side`², rotated and scaled at random.
fn grid(count: usize, side: usize, meshes: usize, seed: u64) -> Vec<(usize, Affine3A)> {
    let mut rng = Pcg::new(seed);
    (0..count)
        .map(|i| {
            let at = Vec3::new((i % side) as f32 * 2.5, 0.0, (i / side) as f32 * 2.5);
            let rotation = Quat::from_euler(
                EulerRot::XYZ,
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            );
            let scale = Vec3::splat(rng.range(0.6, 1.1));
            (
                i % meshes,
                Affine3A::from_scale_rotation_translation(scale, rotation, at),
            )
        })
        .collect()
}

/// Rays from random points of the scene's box towards random instances.
fn scene_rays(bvh: &SceneBvh, count: usize) -> Vec<Ray> {
    let mut rng = Pcg::new(77);
    let (min, max) = bvh.bounds();
    let (min, max) = (min - Vec3::Y * 2.0, max + Vec3::Y * 2.0);
    (0..count)
        .map(|_| {
            let (lo, hi) = bvh.instance_bounds(rng.below(bvh.instances.len()));
            let origin = rng.point_in_box(min, max);
            Ray::new(origin, rng.point_in_box(lo, hi) - origin)
        })
        .collect()
}

fn time<T>(f: impl FnOnce() -> T) -> (f64, T) {
    let start = Instant::now();
    let r = f();
    (start.elapsed().as_secs_f64(), r)
}

fn trace_speed(quick: bool, gpu: Option<&GpuRayQuery>) {
    let rounds = if quick { 3 } else { 5 };
    let ray_count = if quick { 50_000 } else { 200_000 };
    let unique_meshes: Vec<Vec<[Vec3; 3]>> = (0..64)
        .map(|i| {
            if i % 2 == 0 {
                scaled(&terrain(40, i), 1.0, Vec3::ZERO)
            } else {
                cube_sphere(16 + (i as u32 % 5))
            }
        })
        .collect();
    let instanced_meshes: Vec<Vec<[Vec3; 3]>> = vec![
        cube_sphere(18),
        terrain(36, 3),
        sliver_box(12),
        cube_sphere(10),
    ];
    let pairs = [
        pair("64 unique meshes", &unique_meshes, &grid(64, 8, 64, 1)),
        pair(
            "400 instances of 4 meshes",
            &instanced_meshes,
            &grid(400, 20, 4, 2),
        ),
    ];
    println!(
        "\n## Trace speed, two-level ÷ flat (same rays; median (range) of {rounds} interleaved rounds)\n"
    );
    println!(
        "| scene | triangles traced | stored two-level / flat | CPU two-level ÷ flat | CPU flat krays/s | GPU two-level ÷ flat | GPU flat Mrays/s | GPU time at 2× rays |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for p in &pairs {
        let rays = scene_rays(&p.two_level, ray_count);
        let (mut cpu, mut cpu_flat) = (Vec::new(), Vec::new());
        for _ in 0..rounds {
            let (flat_s, a) = time(|| {
                rays.iter()
                    .filter(|r| p.flat.closest_hit(r).is_some())
                    .count()
            });
            let (two_s, b) = time(|| {
                rays.iter()
                    .filter(|r| p.two_level.closest_hit(r).is_some())
                    .count()
            });
            assert!(
                a.abs_diff(b) <= rays.len() / 1000,
                "{}: {a} vs {b} hits",
                p.name
            );
            cpu.push(flat_s / two_s);
            cpu_flat.push(rays.len() as f64 / flat_s / 1e3);
        }
        let (mut gpu_ratio, mut gpu_flat, mut scaling) =
            (Vec::new(), Vec::new(), String::from("–"));
        if let Some(g) = gpu {
            let flat = g.upload(&p.flat).unwrap();
            let two = g.upload(&p.two_level).unwrap();
            g.closest_hits(&flat, &rays[..1000]);
            g.closest_hits(&two, &rays[..1000]);
            for _ in 0..rounds {
                let (flat_s, _) = time(|| g.closest_hits(&flat, &rays));
                let (two_s, _) = time(|| g.closest_hits(&two, &rays));
                gpu_ratio.push(flat_s / two_s);
                gpu_flat.push(rays.len() as f64 / flat_s / 1e6);
            }
            // Does the time grow with the work? (On lavapipe every ray is CPU work.)
            let doubled: Vec<Ray> = rays.iter().chain(&rays).copied().collect();
            let (one, _) = time(|| g.closest_hits(&two, &rays));
            let (two_x, _) = time(|| g.closest_hits(&two, &doubled));
            scaling = format!("{:.2}×", two_x / one);
        }
        let fmt = |v: &mut Vec<f64>| {
            if v.is_empty() {
                "–".to_string()
            } else {
                median_and_range(v)
            }
        };
        println!(
            "| {} | {} | {} / {} | {} | {} | {} | {} | {scaling} |",
            p.name,
            p.two_level.triangle_count(),
            p.two_level.stored_triangle_count(),
            p.flat.stored_triangle_count(),
            median_and_range(&mut cpu),
            median_and_range(&mut cpu_flat),
            fmt(&mut gpu_ratio),
            fmt(&mut gpu_flat),
        );
    }
}

fn tlas_build(quick: bool) {
    let runs = if quick { 5 } else { 11 };
    println!("\n## TLAS build (one thread, median (range) of {runs} builds)\n");
    println!("| instances | TLAS ms | depth | table bytes |");
    println!("|---|---|---|---|");
    let blas = Arc::new(Blas::build(&SceneGeometry::from_triangles(&cube_sphere(8))).unwrap());
    for n in [100usize, 1_000, 10_000] {
        let side = (n as f32).sqrt().ceil() as usize;
        let instances: Vec<SceneInstance> = grid(n, side, 1, 5)
            .into_iter()
            .map(|(_, t)| SceneInstance::new(0, t, 0).unwrap())
            .collect();
        let mut ms = Vec::new();
        let mut last = None;
        for _ in 0..runs {
            let (s, bvh) = time(|| {
                SceneBvh::from_instances(vec![blas.clone()], instances.clone(), vec![]).unwrap()
            });
            ms.push(s * 1000.0);
            last = Some(bvh);
        }
        let bvh = last.unwrap();
        println!(
            "| {n} | {} | {} | {} |",
            median_and_range(&mut ms),
            bvh.tlas_depth,
            bvh.gpu_bytes().tables
        );
    }
}

/// A mesh of `tris` with only main-world data: Bevy itself does not upload or draw it, so the
/// frame times below are GI's scene work and not Bevy's own mesh upload.
fn main_world_mesh(tris: &[[Vec3; 3]]) -> Mesh {
    let positions: Vec<[f32; 3]> = tris.iter().flatten().map(|v| v.to_array()).collect();
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::MAIN_WORLD,
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
}

#[derive(Component)]
struct Mover(Vec3);

/// Whether the movers move this frame.
#[derive(Resource)]
struct Moving(bool);

fn move_all(
    mut movers: Query<(&mut Transform, &Mover)>,
    moving: Res<Moving>,
    mut frame: Local<u32>,
) {
    if !moving.0 {
        return;
    }
    *frame += 1;
    let t = *frame as f32 * 0.05;
    for (mut transform, mover) in &mut movers {
        transform.translation = mover.0 + Vec3::new(t.sin(), 0.5 * (1.3 * t).cos(), t.cos());
    }
}

fn frame_times(quick: bool) {
    let Some(mut app) = headless_app(None) else {
        println!("\n(frame times: no adapter)");
        return;
    };
    app.insert_resource(Moving(true))
        .add_systems(Update, move_all);
    let side = if quick { 400 } else { 708 }; // 2·side² triangles: 1.0M at 708
    let level = main_world_mesh(&scaled(&terrain(side, 4), 40.0, Vec3::ZERO));
    let world = app.world_mut();
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    let level = world.resource_mut::<Assets<Mesh>>().add(level);
    world.spawn((Mesh3d(level), MeshMaterial3d(material.clone())));
    let ball = world
        .resource_mut::<Assets<Mesh>>()
        .add(Sphere::new(0.5).mesh().ico(2).unwrap());
    for i in 0..100 {
        let at = Vec3::new(
            (i % 10) as f32 * 6.0 - 27.0,
            8.0,
            (i / 10) as f32 * 6.0 - 27.0,
        );
        world.spawn((
            Mesh3d(ball.clone()),
            MeshMaterial3d(material.clone()),
            Transform::from_translation(at),
            Mover(at),
        ));
    }
    update_until(&mut app, 20_000, |app| {
        app.world().resource::<TracedGiSceneStats>().blas_builds >= 2
    });
    for _ in 0..30 {
        app.update();
    }
    let uploaded = |app: &App| {
        app.sub_app(RenderApp)
            .world()
            .resource::<GpuScene>()
            .uploaded_bytes
    };
    let measure = |app: &mut App, frames: usize| {
        let mut ms = Vec::new();
        let mut bytes = Vec::new();
        for _ in 0..frames {
            let before = uploaded(app);
            ms.push(drained_frame_ms(app));
            bytes.push((uploaded(app) - before) as f64);
        }
        (ms, bytes)
    };
    // Moving and still frames in interleaved rounds (the still ones are the control: the same
    // app and machine without GI's per-frame work), enough that the p99 is not one frame: the
    // 10th slowest of 1,000.
    let (rounds, per_round) = if quick { (2, 50) } else { (5, 200) };
    let (mut moving, mut moving_bytes, mut still, mut still_bytes) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds {
        for (on, ms, bytes) in [
            (true, &mut moving, &mut moving_bytes),
            (false, &mut still, &mut still_bytes),
        ] {
            app.world_mut().resource_mut::<Moving>().0 = on;
            app.update();
            let (m, b) = measure(&mut app, per_round);
            ms.extend(m);
            bytes.extend(b);
        }
    }
    app.world_mut().resource_mut::<Moving>().0 = true;
    let triangles = app.world().resource::<TracedGiSceneStats>().triangles;
    let tlas_ms = app.world().resource::<TracedGiSceneStats>().last_tlas_ms;

    // Control: the same kind of mesh spawned hidden. GI leaves hidden entities out (no copy, no
    // BLAS), so what these frames cost is Bevy's own handling of a new 36 MB asset.
    let hidden = main_world_mesh(&scaled(&terrain(side, 9), 40.0, Vec3::new(0.0, -40.0, 0.0)));
    let aabb = bevy::camera::primitives::MeshAabb::compute_aabb(&hidden).unwrap();
    let world = app.world_mut();
    let hidden = world.resource_mut::<Assets<Mesh>>().add(hidden);
    world.spawn((
        Mesh3d(hidden),
        MeshMaterial3d(material.clone()),
        aabb,
        Visibility::Hidden,
    ));
    let (control, control_bytes) = measure(&mut app, 40);

    // A new mesh as large as the level, while the 100 objects keep moving.
    let big = main_world_mesh(&scaled(&terrain(side, 8), 40.0, Vec3::new(0.0, -20.0, 0.0)));
    // Its box given, as Bevy's own bounds computation would walk 3M vertices in the frame.
    let aabb = bevy::camera::primitives::MeshAabb::compute_aabb(&big).unwrap();
    let world = app.world_mut();
    let big = world.resource_mut::<Assets<Mesh>>().add(big);
    world.spawn((Mesh3d(big), MeshMaterial3d(material), aabb));
    let uploads_before = app
        .sub_app(RenderApp)
        .world()
        .resource::<GpuScene>()
        .uploads;
    let mut building = Vec::new();
    let mut building_bytes = Vec::new();
    let mut frames_to_arrive = 0;
    // What each frame of the arrival saw: BLAS builds finished, BLASes on their way.
    let mut events = Vec::new();
    while app
        .sub_app(RenderApp)
        .world()
        .resource::<GpuScene>()
        .uploads
        == uploads_before
    {
        let before = uploaded(&app);
        building.push(drained_frame_ms(&mut app));
        building_bytes.push((uploaded(&app) - before) as f64);
        events.push((
            app.world().resource::<TracedGiSceneStats>().blas_builds,
            app.sub_app(RenderApp)
                .world()
                .resource::<GpuScene>()
                .uploading(),
        ));
        frames_to_arrive += 1;
        assert!(frames_to_arrive < 20_000, "the new mesh never arrived");
    }
    // Where the slowest frames of the arrival fall.
    let mut slowest: Vec<usize> = (0..building.len()).collect();
    slowest.sort_by(|&a, &b| building[b].total_cmp(&building[a]));
    for &i in slowest.iter().take(6) {
        println!(
            "slow frame {i}: {:.2} ms, BLAS builds {}, uploading {}, {} bytes uploaded",
            building[i], events[i].0, events[i].1, building_bytes[i]
        );
    }
    let arrived = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
    let median = percentile(&moving, 0.5);
    println!(
        "\n## Frame times of a headless app (no camera: the scene's CPU and upload work), {} triangles, 100 moving\n",
        triangles
    );
    println!(
        "| phase | frames | median ms | p99 / median | max / median of the moving frames | bytes uploaded per frame (median, max) |"
    );
    println!("|---|---|---|---|---|---|");
    let row = |name: &str, ms: &[f64], bytes: &[f64]| {
        let own = percentile(ms, 0.5);
        println!(
            "| {name} | {} | {own:.2} | {:.2} | {:.2} | {:.0}, {:.0} |",
            ms.len(),
            percentile(ms, 0.99) / own,
            percentile(ms, 1.0) / median,
            percentile(bytes, 0.5),
            percentile(bytes, 1.0)
        )
    };
    row("100 objects move every frame", &moving, &moving_bytes);
    row(
        "control: the same, nothing moving (interleaved rounds)",
        &still,
        &still_bytes,
    );
    row(
        "control: a 1M-triangle mesh spawned hidden (Bevy's work, not GI's)",
        &control,
        &control_bytes,
    );
    row(
        "… while a new 1M-triangle mesh builds its BLAS and uploads",
        &building,
        &building_bytes,
    );
    println!(
        "\nTLAS of the moving scene: {tlas_ms:.3} ms a frame; the new mesh was traced {frames_to_arrive} frames after it was spawned ({} triangles then).",
        arrived.triangle_count()
    );
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let gpu = bench_gpu();
    if !std::env::args().any(|a| a == "--frame-times") {
        trace_speed(quick, gpu.as_ref());
        tlas_build(quick);
    }
    frame_times(quick);
}
