//! What an animated character costs GI, in one run: posing and refitting a 25,600-triangle
//! skinned, morphed arm against posing it and rebuilding its BLAS (interleaved rounds); the
//! speed of its rays after 660 frames of a wave animation, refit with the rebuild rule
//! (`DEFORM_REBUILD_COST_GROWTH`) and without it, against a fresh build of the same pose; and
//! frame times of a headless app with GI while the arm waves and while it stands still
//! (interleaved blocks of frames).
//!
//! `cargo bench --bench deform` (add `-- --quick` for a short run). Prints Markdown tables;
//! docs/results/deform.md keeps them with the machine they ran on.

use std::time::Instant;

use bevy::{
    math::{Affine3A, Mat4, Quat, Vec3},
    prelude::*,
};
use bevy_traced_gi::{
    TracedGi,
    ray_query::Ray,
    scene::{
        SceneBvh, SceneGeometry, TracedGiScene, TracedGiSceneStats,
        deform::{DeformSource, Pose, PosedVertices},
        tracking::DEFORM_REBUILD_COST_GROWTH,
    },
};
use harness::{skinned::*, *};

/// The wave: both joints turn about +Z and the forearm flexes, a 2 s loop at 60 frames a second.
fn wave(frame: u32) -> (f32, f32, f32) {
    let t = frame as f32 / 60.0;
    let s = 0.5 - 0.5 * (std::f32::consts::PI * t).cos();
    (-40f32.to_radians() * s, -70f32.to_radians() * s, s)
}

/// The joint matrices of the arm of `spawn_arm` at the origin in the wave's `frame`.
fn wave_pose(frame: u32) -> Pose {
    let (upper, fore, flex) = wave(frame);
    let upper = Mat4::from_quat(Quat::from_rotation_z(upper));
    let fore = upper
        * Mat4::from_translation(Vec3::Y * ELBOW)
        * Mat4::from_quat(Quat::from_rotation_z(fore));
    Pose {
        joints: vec![
            Affine3A::from_mat4(upper),
            Affine3A::from_mat4(fore * Mat4::from_translation(-Vec3::Y * ELBOW)),
        ],
        weights: vec![flex],
    }
}

fn ms(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1000.0
}

/// Nanoseconds per ray of `bvh` over `rays`.
fn ns_per_ray(bvh: &SceneBvh, rays: &[Ray]) -> f64 {
    let start = Instant::now();
    let hits = rays.iter().filter(|r| bvh.closest_hit(r).is_some()).count();
    std::hint::black_box(hits);
    start.elapsed().as_secs_f64() * 1e9 / rays.len() as f64
}

fn percentile(values: &[f64], p: f64) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let mesh = arm_mesh(64, 200);
    let (source, _) = DeformSource::from_mesh(&mesh).unwrap();
    println!(
        "arm: {} triangles, {} vertices, {} morph target\n",
        source.triangle_count(),
        source.vertex_count(),
        source.morph_targets()
    );

    // 1. A frame's update: pose + refit, against pose + rebuild.
    let capacity = source.blas_capacity();
    let mut posed = PosedVertices::default();
    let mut geometry = SceneGeometry::default();
    source.pose_vertices(&wave_pose(0), &mut posed);
    source.geometry(&posed, &mut geometry);
    let blas = DeformSource::build(&geometry, capacity).unwrap();
    let rounds = if quick { 5 } else { 15 };
    let (mut refit_ms, mut rebuild_ms) = (Vec::new(), Vec::new());
    for round in 0..rounds {
        let pose = wave_pose(7 * round + 3);
        let mut refit = || {
            let start = Instant::now();
            source.pose_vertices(&pose, &mut posed);
            std::hint::black_box(source.refit(&blas, &posed));
            ms(start)
        };
        let r = if round % 2 == 0 { refit() } else { 0.0 };
        let start = Instant::now();
        let (mut p, mut g) = (PosedVertices::default(), SceneGeometry::default());
        source.pose_vertices(&pose, &mut p);
        source.geometry(&p, &mut g);
        std::hint::black_box(DeformSource::build(&g, capacity).unwrap());
        rebuild_ms.push(ms(start));
        refit_ms.push(if round % 2 == 0 { r } else { refit() });
    }
    let ratios: Vec<f64> = rebuild_ms
        .iter()
        .zip(&refit_ms)
        .map(|(b, r)| b / r)
        .collect();
    println!("| per frame (CPU, {rounds} interleaved rounds) | ms: median (min–max) |");
    println!("|---|---|");
    println!("| pose + refit | {} |", median_and_range(&mut refit_ms));
    println!("| pose + rebuild | {} |", median_and_range(&mut rebuild_ms));
    println!(
        "| rebuild ÷ refit, per round | {} |\n",
        median_and_range(&mut ratios.clone())
    );

    // 2. Rays after 660 frames of waving (the pose of the last frame is the wave's extreme):
    // refit with the rebuild rule (rebuilt in the frame here; the app rebuilds beside the
    // frames and refits meanwhile), refit only, and a fresh build of the same pose.
    let frames = 660;
    let mut ruled = blas.clone();
    let mut ruled_cost = ruled.sah_cost();
    let mut refit_only = blas.clone();
    let mut rebuilds = 0;
    for frame in 1..=frames {
        source.pose_vertices(&wave_pose(frame), &mut posed);
        ruled = source.refit(&ruled, &posed);
        refit_only = source.refit(&refit_only, &posed);
        if ruled.sah_cost() > DEFORM_REBUILD_COST_GROWTH * ruled_cost {
            source.geometry(&posed, &mut geometry);
            ruled = DeformSource::build(&geometry, capacity).unwrap();
            ruled_cost = ruled.sah_cost();
            rebuilds += 1;
        }
    }
    source.geometry(&posed, &mut geometry);
    let fresh = DeformSource::build(&geometry, capacity).unwrap();
    let triangles = geometry.positions.clone();
    let rays = random_rays(&triangles, if quick { 50_000 } else { 200_000 }, 11);
    let scenes = [
        ("refit, rebuild rule", SceneBvh::flat(ruled, vec![])),
        ("refit only", SceneBvh::flat(refit_only, vec![])),
        ("fresh build", SceneBvh::flat(fresh, vec![])),
    ];
    let mut times = vec![Vec::new(); 3];
    for round in 0..if quick { 3 } else { 7 } {
        for k in 0..3 {
            let k = (k + round) % 3;
            times[k].push(ns_per_ray(&scenes[k].1, &rays));
        }
    }
    println!(
        "| after {frames} frames ({rebuilds} rebuilds by the rule; {} rays, CPU) | SAH cost | ns per ray: median (min–max) | ÷ fresh build (median of rounds) |",
        rays.len()
    );
    println!("|---|---|---|---|");
    for (k, (name, bvh)) in scenes.iter().enumerate() {
        let ratio: Vec<f64> = times[k].iter().zip(&times[2]).map(|(a, b)| a / b).collect();
        println!(
            "| {name} | {:.2} | {} | {:.3} |",
            bvh.blases[0].sah_cost(),
            median_and_range(&mut times[k].clone()),
            median(ratio).unwrap()
        );
    }
    println!();

    // 3. Frame times with the arm waving and standing still, in interleaved blocks.
    let Some(mut app) = headless_gi_app_with(|_| {}) else {
        return;
    };
    let target = hdr_target(&mut app, UVec2::new(320, 180));
    let white = arm_stage(&mut app, &target, TracedGi::default(), 300.0);
    let world = app.world_mut();
    let arm = world.resource_mut::<Assets<Mesh>>().add(mesh);
    let (joints, arm) = spawn_arm(
        world,
        arm,
        white,
        Transform::from_translation(Vec3::new(0.0, 0.0, 0.35)),
    );
    update_until(&mut app, 500, |app| {
        app.world().resource::<TracedGiScene>().bvh.is_some()
            && app.world().resource::<TracedGiSceneStats>().deformed_meshes == 1
    });
    for _ in 0..20 {
        app.update();
    }
    let block = if quick { 10 } else { 20 };
    let (mut still, mut waving) = (Vec::new(), Vec::new());
    let mut frame = 0;
    let mut deform_ms = Vec::new();
    for round in 0..if quick { 2 } else { 6 } {
        for animate in [round % 2 == 0, round % 2 != 0] {
            for _ in 0..block {
                if animate {
                    frame += 1;
                    let (upper, fore, flex) = wave(frame);
                    let world = app.world_mut();
                    world.get_mut::<Transform>(joints[0]).unwrap().rotation =
                        Quat::from_rotation_z(upper);
                    world.get_mut::<Transform>(joints[1]).unwrap().rotation =
                        Quat::from_rotation_z(fore);
                    *world
                        .get_mut::<bevy::mesh::morph::MeshMorphWeights>(arm)
                        .unwrap() = bevy::mesh::morph::MeshMorphWeights::Value {
                        weights: vec![flex],
                    };
                }
                let t = drained_frame_ms(&mut app);
                if animate {
                    waving.push(t);
                    deform_ms
                        .push(app.world().resource::<TracedGiSceneStats>().last_deform_ms as f64);
                } else {
                    still.push(t);
                }
            }
        }
    }
    let stats = app.world().resource::<TracedGiSceneStats>().clone();
    println!(
        "| headless app, 320×180, TracedGi::default() ({} frames each, interleaved blocks of {block}) | frame ms: median | p99 | posing + refit ms: median |",
        still.len()
    );
    println!("|---|---|---|---|");
    println!(
        "| arm still | {:.1} | {:.1} | 0 |",
        percentile(&still, 0.5),
        percentile(&still, 0.99)
    );
    println!(
        "| arm waving | {:.1} | {:.1} | {:.2} |",
        percentile(&waving, 0.5),
        percentile(&waving, 0.99),
        percentile(&deform_ms, 0.5)
    );
    println!(
        "\np99 waving ÷ still: {:.3}; refits {}, rebuilds {} (beside the frames)",
        percentile(&waving, 0.99) / percentile(&still, 0.99),
        stats.deform_refits,
        stats.deform_rebuilds
    );
}
