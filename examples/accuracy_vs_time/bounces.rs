//! One bounce against all of them (`--bounces`): the default settings with
//! [`Bounces::One`] and [`Bounces::Multi`] (the world cache), each against the converged
//! multi-bounce reference of the view (full diffuse GI), and one bounce against its own
//! one-bounce reference beside them; then what the cache costs, interleaved in rounds.
//!
//! Cost ([`time_rounds`]: on a CPU adapter, whose timestamps land where it synchronises,
//! drained frame times minus GI off in the same round; elsewhere the passes' timestamps): one
//! bounce at 4 and 8 rays per pixel, multi-bounce at 4, and multi-bounce with no update budget,
//! interleaved in rounds. The far trace's 4 rays per pixel cost what 8 rays add over 4 (the
//! rest of the frame is the same); the cache's cost is what multi-bounce adds over one bounce at
//! 4 rays (its update and blend passes and the far trace's lookups), split into the lookups (no
//! updates) and the rest. A share is printed only where the far trace's cost is above the
//! rounds' noise in every round. The passes' own timestamps are printed beside it.
//! `--costs-only`: the cost alone, without references or errors.

use std::fmt::Write as _;

use bevy::prelude::*;
use bevy_traced_gi::{
    Bounces, DebugView,
    metrics::{LinearImage, relative_rmse},
    render::stats::TracedGiStats,
};

use crate::{
    bench::{Bench, Config, Truth},
    timing::{PASSES, Spread, credible_readings, time_rounds},
};

/// Frames after a reset at which the errors are measured: the cache's history ramps to 32
/// samples over its first 78 frames where the update budget covers every live cell, but the
/// atrium's cells take 18 frames each to be updated once, and albedo 0.7 light takes some 10
/// bounces to add up (measured there: 0.233 after 64 frames from an empty cache, 0.188 after
/// 192, 0.187 after 576); the last is the table's.
const CHECKPOINTS: [u32; 2] = [64, 192];
/// Frames whose errors are averaged at each checkpoint.
const ERROR_FRAMES: u32 = 4;

fn mean(image: &LinearImage) -> f64 {
    image
        .pixels
        .iter()
        .map(|p| f64::from(bevy_traced_gi::metrics::luminance(*p)))
        .sum::<f64>()
        / image.pixels.len().max(1) as f64
}

/// Relative RMSE and mean ratio (energy) of the current settings against `truth` at each of
/// [`CHECKPOINTS`] frames after a reset, each averaged over [`ERROR_FRAMES`] frames.
fn errors(bench: &mut Bench, config: &Config, truth: &Truth) -> Vec<(u32, f64, f64)> {
    bench.apply(config);
    bench.reset_history();
    let mut frame = 0;
    let mut curve = Vec::new();
    for checkpoint in CHECKPOINTS {
        while frame < checkpoint {
            bench.app.update();
            frame += 1;
        }
        let (mut rmse, mut ratio) = (0.0, 0.0);
        for _ in 0..ERROR_FRAMES {
            let image = bench.capture(DebugView::IndirectIrradiance);
            rmse += relative_rmse(&image, &truth.irradiance) / f64::from(ERROR_FRAMES);
            ratio += mean(&image) / mean(&truth.irradiance) / f64::from(ERROR_FRAMES);
        }
        frame += ERROR_FRAMES;
        eprintln!("  {checkpoint} frames: relative RMSE {rmse:.4}, mean {ratio:.4}");
        curve.push((checkpoint, rmse, ratio));
    }
    curve
}

/// Runs the comparison and writes `<out>/<scene>_bounces.md`, with the references converged to
/// `--reference-samples` and the timing's `--rounds`, `--warmup` and `--frames`.
pub fn run(bench: &mut Bench, args: &crate::Args) {
    let (samples, rounds, warmup, frames) = (
        args.reference_samples,
        args.rounds,
        args.warmup,
        args.frames,
    );
    let (out, name) = (args.out.as_path(), args.scene_name());
    let multi = Config {
        bounces: Bounces::Multi,
        ..Config::default_settings()
    };
    let one = Config {
        bounces: Bounces::One,
        ..multi
    };
    let mut md = String::new();
    if args.costs_only {
        let _ = writeln!(
            md,
            "# {name}: what one bounce and multi-bounce cost\n\nView {}×{}, adapter {}; \
             `--costs-only`: the cost alone, no references or errors.\n",
            bench.size.x, bench.size.y, bench.adapter
        );
    } else {
        let _ = writeln!(
            md,
            "# {name}: one bounce and multi-bounce against the converged multi-bounce reference\n"
        );
        errors_section(bench, &multi, &one, samples, &name, &mut md);
    }
    // Timed on the view the errors are measured on.
    bench.gi().debug_view = DebugView::IndirectIrradiance;
    // Cost, interleaved: one bounce at 4 and 8 rays, multi-bounce at 4, each round against GI
    // off. At least 16 frames before each is timed: the cache (re)starts when multi-bounce
    // comes back and fills in its first frames.
    // The last: multi-bounce with no update budget, the far trace's lookups (and the blend's
    // carrying of the list) alone, which splits the cache's cost in two.
    let lookups_only = Config {
        cache_updates: 0,
        settling_updates: 0,
        ..multi
    };
    let configs = [one, Config { rays: 8, ..one }, multi, lookups_only];
    let timings = time_rounds(bench, &configs, rounds, warmup.max(16), frames);
    let times: Vec<Vec<f64>> = timings.iter().map(|t| t.rounds.clone()).collect();
    let spread = |v: &[f64]| Spread::of(v).expect("timed rounds");
    let per_round = |f: &dyn Fn(usize) -> f64| (0..rounds as usize).map(f).collect::<Vec<_>>();
    let far_trace = per_round(&|r| times[1][r] - times[0][r]);
    let cache = per_round(&|r| times[2][r] - times[0][r]);
    let share = per_round(&|r| (times[2][r] - times[0][r]) / (times[1][r] - times[0][r]));
    let lookups = per_round(&|r| (times[3][r] - times[0][r]) / (times[1][r] - times[0][r]));
    let updates = per_round(&|r| (times[2][r] - times[3][r]) / (times[1][r] - times[0][r]));
    let (far_trace, cache, share) = (spread(&far_trace), spread(&cache), spread(&share));
    let (lookups, updates) = (spread(&lookups), spread(&updates));
    // The far trace's cost must show above the noise before a share is printed from it.
    let measurable = far_trace.min > 0.0;

    let _ = writeln!(
        md,
        "Cost ({rounds} interleaved rounds, GI's share of a frame, median (min–max)): \
         one bounce at 4 rays {}, at 8 rays {}, multi-bounce at 4 rays {}, multi-bounce with no \
         updates (lookups alone) {} ms.\n",
        spread(&times[0]),
        spread(&times[1]),
        spread(&times[2]),
        spread(&times[3])
    );
    if measurable {
        let _ = writeln!(
            md,
            "The far trace's 4 rays per pixel cost {far_trace} ms; the cache (its passes and the \
             far trace's lookups) {cache} ms: {:.0}% ({:.0}–{:.0}%) of the far trace's time.",
            100.0 * share.median,
            100.0 * share.min,
            100.0 * share.max
        );
        let _ = writeln!(
            md,
            "Of which the far trace's lookups (multi-bounce with no updates) {:.0}% ({:.0}–{:.0}%), \
             the update and its rays {:.0}% ({:.0}–{:.0}%).",
            100.0 * lookups.median,
            100.0 * lookups.min,
            100.0 * lookups.max,
            100.0 * updates.median,
            100.0 * updates.min,
            100.0 * updates.max
        );
    } else {
        let _ = writeln!(
            md,
            "The far trace's cost ({far_trace} ms) does not rise above the rounds' noise here: \
             no share is printed."
        );
    }
    // The passes' own timestamps, a second opinion ([`credible_readings`]).
    let _ = writeln!(
        md,
        "\nPasses' timestamps, median (min–max) ms of {} (readings kept / all), one bounce at 4 \
         rays | at 8 rays | multi-bounce at 4 rays | no updates:\n",
        if bench.cpu_adapter {
            "the readings over 1 ms (this CPU adapter writes many where it synchronises)"
        } else {
            "every reading"
        }
    );
    for (p, pass) in PASSES.iter().enumerate() {
        let cells: Vec<String> = timings
            .iter()
            .map(|t| {
                let all = &t.pass_readings[p];
                let kept = credible_readings(all, bench.cpu_adapter);
                let n = kept.len();
                Spread::of(&kept).map_or("–".into(), |s| format!("{s:.1} ({n}/{})", all.len()))
            })
            .collect();
        let _ = writeln!(md, "- {pass}: {}", cells.join(" | "));
    }
    let path = out.join(if args.costs_only {
        format!("{name}_bounces_costs.md")
    } else {
        format!("{name}_bounces.md")
    });
    std::fs::write(&path, &md).expect("write the bounces table");
    eprintln!("{md}\nwrote {}", path.display());
}

/// The errors against the references, into `md`: multi-bounce and one bounce against the
/// multi-bounce reference, one bounce against its own.
fn errors_section(
    bench: &mut Bench,
    multi: &Config,
    one: &Config,
    samples: u32,
    name: &str,
    md: &mut String,
) {
    bench.apply(multi);
    let multi_truth = bench.reference("multi-bounce reference", samples);
    bench.apply(one);
    let one_truth = bench.reference("one-bounce reference", samples);
    let multi_curve = errors(bench, multi, &multi_truth);
    let stats = bench.app.world().resource::<TracedGiStats>().last_frame();
    let cache_bytes = stats.view(bench.camera).map_or(0, |v| v.world_cache_bytes);
    let (cells, updates) = (stats.world_cache_cells, stats.world_cache_updates);
    // Without the near field (AO off), beside each: what the near field adds to the error.
    let no_ao = |config: &Config| Config {
        ao: false,
        ..*config
    };
    let rows = [
        ("multi-bounce (world cache)", "multi-bounce", multi_curve),
        (
            "multi-bounce, no near field",
            "multi-bounce",
            errors(bench, &no_ao(multi), &multi_truth),
        ),
        (
            "one bounce",
            "multi-bounce",
            errors(bench, one, &multi_truth),
        ),
        ("one bounce", "one-bounce", errors(bench, one, &one_truth)),
        (
            "one bounce, no near field",
            "one-bounce",
            errors(bench, &no_ao(one), &one_truth),
        ),
    ];
    let last = |row: usize| {
        let &(_, rmse, ratio) = rows[row].2.last().expect("checkpoints");
        (rmse, ratio)
    };
    let (multi_rmse, multi_ratio) = last(0);
    let (one_rmse, one_ratio) = last(2);
    let (own_rmse, own_ratio) = last(3);
    let missing = 1.0 - mean(&one_truth.irradiance) / mean(&multi_truth.irradiance);
    eprintln!(
        "{name}: against the multi-bounce reference, multi-bounce {multi_rmse:.3} (mean \
         {multi_ratio:.3}), one bounce {one_rmse:.3} (mean {one_ratio:.3}); one bounce against \
         its own reference {own_rmse:.3} (mean {own_ratio:.3}); one bounce misses {:.1}% of the \
         light; the references' own noise {:.3} (multi-bounce), {:.3} (one bounce)",
        100.0 * missing,
        multi_truth.noise_floor(),
        one_truth.noise_floor()
    );
    let _ = writeln!(
        md,
        "View {}×{}, adapter {}; references {samples} paths per pixel; the default settings \
         (4 rays, half resolution, spatiotemporal filter, HBAO) {} frames after a reset, \
         errors of the linear indirect irradiance averaged over {ERROR_FRAMES} frames.\n",
        bench.size.x,
        bench.size.y,
        bench.adapter,
        CHECKPOINTS[CHECKPOINTS.len() - 1]
    );
    let _ = writeln!(
        md,
        "| method | reference | relative RMSE | mean / reference's |"
    );
    let _ = writeln!(md, "|---|---|---:|---:|");
    for (row, (method, reference, _)) in rows.iter().enumerate() {
        let (rmse, ratio) = last(row);
        let _ = writeln!(md, "| {method} | {reference} | {rmse:.3} | {ratio:.3} |");
    }
    let _ = writeln!(
        md,
        "\nRelative RMSE (mean / reference's) at {} frames after a reset:\n",
        CHECKPOINTS.map(|c| c.to_string()).join(", ")
    );
    for (method, reference, curve) in &rows {
        let points: Vec<String> = curve
            .iter()
            .map(|(_, rmse, ratio)| format!("{rmse:.3} ({ratio:.3})"))
            .collect();
        let _ = writeln!(
            md,
            "- {method} against the {reference} reference: {}",
            points.join(", ")
        );
    }
    let _ = writeln!(
        md,
        "\nThe references' own noise (their standard error as a relative RMSE: what an exact \
         method would show against them): multi-bounce {:.3}, one bounce {:.3}.\n",
        multi_truth.noise_floor(),
        one_truth.noise_floor()
    );
    let _ = writeln!(
        md,
        "One bounce leaves out {:.1}% of the light (the references' means). The cache held \
         {cells} live cells, updated {updates} a frame, in {:.1} MiB.\n",
        100.0 * missing,
        cache_bytes as f64 / (1024.0 * 1024.0)
    );
}
