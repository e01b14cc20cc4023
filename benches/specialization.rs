//! What scene-driven specialisation saves: GPU time of the general (unspecialised) GI pipeline vs
//! the specialised one on scenes lacking features, in one run, as ratios. `cargo bench --bench
//! specialization` (add `-- --quick` for fewer frames). Prints a Markdown table.
//!
//! Each scene gets one GI camera that cycles between blocks of frames with GI off, the general
//! pipeline and the specialised one, so slow drifts of the machine hit all alike; per setting,
//! the median of each pass's GPU time (timestamps) and of the wall time of a frame with the GPU
//! drained (minus GI off: what GI adds), the robust measure on a CPU adapter.

use std::time::Instant;

use bevy::{
    camera::RenderTarget,
    diagnostic::{DiagnosticPath, DiagnosticsStore},
    prelude::*,
    render::RenderApp,
    render::renderer::RenderAdapterInfo,
};
use bevy_traced_gi::{TracedGi, render::stats::TracedGiStats};
use harness::{
    feature_scene::{ALL, Has, NOTHING, spawn_scene},
    *,
};

const PASSES: [&str; 4] = ["hbao", "far_trace", "far_filter", "composite"];

/// Median GPU ms of each pass over `frames` frames (0 for a pass that did not run), and the
/// median wall time of a frame with the GPU drained.
fn measure(app: &mut App, frames: usize) -> ([f64; 4], f64) {
    let start = Instant::now();
    let mut samples: [Vec<f64>; 4] = Default::default();
    let mut frame_ms = Vec::new();
    for _ in 0..frames {
        frame_ms.push(drained_frame_ms(app));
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
    let median = |s: Vec<f64>| median(s).unwrap_or(0.0);
    (samples.map(median), median(frame_ms))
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
        "| scene | GI ms per drained frame, general | specialised | general / specialised | GI pass timestamps ms, general | specialised | general / specialised | rays/frame | shadow rays/frame |\n|---|---|---|---|---|---|---|---|---|\n",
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
        // Blocks of GI off (the baseline a frame costs without GI), general, specialised.
        let mut totals = [[0.0; 4]; 3];
        let mut frame = [0.0; 3];
        let mut rays = (0, 0);
        for block in 0..blocks * 3 {
            let setting = block % 3;
            let specialize = setting == 2;
            let mut gi = app.world_mut().get_mut::<TracedGi>(camera).unwrap();
            gi.enabled = setting != 0;
            gi.specialize = specialize;
            // Warm-up: the variant compiles, timings of the other setting drain.
            for _ in 0..4 {
                app.update();
            }
            let (ms, frame_ms) = measure(&mut app, frames);
            for (t, m) in totals[setting].iter_mut().zip(ms) {
                *t += m / blocks as f64;
            }
            frame[setting] += frame_ms / blocks as f64;
            if specialize {
                let s = app.world().resource::<TracedGiStats>().last_frame();
                rays = (s.rays, s.shadow_rays);
            }
        }
        let [_, general, special] = totals;
        let (g_all, s_all) = (general.iter().sum::<f64>(), special.iter().sum::<f64>());
        let (g_frame, s_frame) = (frame[1] - frame[0], frame[2] - frame[0]);
        let ratio = |a: f64, b: f64| {
            if b > 0.0 {
                format!("{:.2}", a / b)
            } else {
                "∞ (not run)".into()
            }
        };
        table += &format!(
            "| {name} | {g_frame:.2} | {s_frame:.2} | {} | {g_all:.2} | {s_all:.2} | {} | {} | {} |\n",
            ratio(g_frame, s_frame),
            ratio(g_all, s_all),
            rays.0,
            rays.1
        );
        eprintln!(
            "{name}: drained frame ms off/general/specialised {frame:?}; pass ms general \
             {general:?}, specialised {special:?}"
        );
    }
    println!(
        "adapter: {adapter}; 320×180, TracedGi::default(); medians over {frames} frames × {blocks} blocks per setting; GI ms per drained frame = wall time of a frame with the GPU drained minus the same with GI off\n\n{table}"
    );
}
