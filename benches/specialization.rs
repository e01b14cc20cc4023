//! What scene-driven specialisation saves: GPU time of the general (unspecialised) GI pipeline vs
//! the specialised one on scenes lacking features, in one run, as ratios. `cargo bench --bench
//! specialization` (add `-- --quick` for fewer frames). Prints a Markdown table.
//!
//! Each scene gets one GI camera whose `TracedGi::specialize` flips between blocks of frames
//! (general, specialised, general, …), so slow drifts of the machine hit both alike; per setting,
//! the median of each pass's GPU time over its frames.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use bevy::{
    camera::RenderTarget,
    diagnostic::{DiagnosticPath, DiagnosticsStore},
    prelude::*,
    render::RenderApp,
    render::renderer::RenderAdapterInfo,
};
use bevy_traced_gi::{TracedGi, stats::TracedGiStats};
use common::{
    feature_scene::{ALL, Has, NOTHING, spawn_scene},
    *,
};

const PASSES: [&str; 4] = ["hbao", "far_trace", "far_filter", "composite"];

/// Median GPU ms of each pass over `frames` frames (0 for a pass that did not run).
fn measure(app: &mut App, frames: usize) -> [f64; 4] {
    let start = Instant::now();
    let mut samples: [Vec<f64>; 4] = Default::default();
    for _ in 0..frames {
        app.update();
        let store = app.world().resource::<DiagnosticsStore>();
        for (i, pass) in PASSES.iter().enumerate() {
            let path = DiagnosticPath::new(format!("render/traced_gi/{pass}/elapsed_gpu"));
            let fresh = store
                .get(&path)
                .and_then(|d| d.measurement())
                .filter(|m| m.time > start);
            samples[i].push(fresh.map_or(0.0, |m| m.value));
        }
    }
    samples.map(|mut s| {
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    })
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let (blocks, frames) = if quick { (2, 8) } else { (4, 24) };
    let scenes: [(&str, Has); 5] = [
        ("everything", ALL),
        (
            "sun only",
            Has {
                directional: true,
                shadows: true,
                ..NOTHING
            },
        ),
        (
            "emissive only",
            Has {
                emissive: true,
                ..NOTHING
            },
        ),
        (
            "sky only",
            Has {
                sky: true,
                ..NOTHING
            },
        ),
        ("nothing (no light)", NOTHING),
    ];
    let mut adapter = String::new();
    let mut table = String::from(
        "| scene | far_trace ms general | far_trace ms specialised | far_trace general / specialised | all GI passes ms general | all GI passes ms specialised | all passes general / specialised | rays/frame | shadow rays/frame |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for (name, has) in scenes {
        let Some(mut app) = headless_app(None) else {
            return;
        };
        adapter = app
            .sub_app(RenderApp)
            .world()
            .resource::<RenderAdapterInfo>()
            .name
            .clone();
        spawn_scene(app.world_mut(), has);
        let target = hdr_target(&mut app, UVec2::new(320, 180));
        let camera = app
            .world_mut()
            .spawn((
                linear_hdr_camera(),
                RenderTarget::Image(target.into()),
                Transform::from_xyz(0.0, 3.0, 6.0).looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::Y),
                TracedGi::default(),
            ))
            .id();
        let mut totals = [[0.0; 4]; 2];
        let mut rays = (0, 0);
        for block in 0..blocks * 2 {
            let specialize = block % 2 == 1;
            app.world_mut()
                .get_mut::<TracedGi>(camera)
                .unwrap()
                .specialize = specialize;
            // Warm-up: the variant compiles, timings of the other setting drain.
            for _ in 0..4 {
                app.update();
            }
            let ms = measure(&mut app, frames);
            for (t, m) in totals[specialize as usize].iter_mut().zip(ms) {
                *t += m / blocks as f64;
            }
            if specialize {
                let s = app.world().resource::<TracedGiStats>().last_frame();
                rays = (s.rays, s.shadow_rays);
            }
        }
        let [general, special] = totals;
        let (g_all, s_all) = (general.iter().sum::<f64>(), special.iter().sum::<f64>());
        let ratio = |a: f64, b: f64| {
            if b > 0.0 {
                format!("{:.2}", a / b)
            } else {
                "∞ (not run)".into()
            }
        };
        table += &format!(
            "| {name} | {:.3} | {:.3} | {} | {g_all:.3} | {s_all:.3} | {} | {} | {} |\n",
            general[1],
            special[1],
            ratio(general[1], special[1]),
            ratio(g_all, s_all),
            rays.0,
            rays.1
        );
        eprintln!("{name}: general {general:?}, specialised {special:?}");
    }
    println!(
        "adapter: {adapter}; 320×180, TracedGi::default(); medians over {frames} frames × {blocks} blocks per setting\n\n{table}"
    );
}
