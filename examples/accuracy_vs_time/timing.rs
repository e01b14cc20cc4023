//! Timing that holds on a noisy adapter: configurations interleaved in repeated rounds (each
//! round in the opposite order of the last, so a drift of the machine's speed falls on all alike),
//! a spread per configuration, and checks that the costs grow with the work before a ratio is
//! printed from them.

use std::time::Instant;

use crate::{
    bench::{Bench, Config},
    progress_bar,
};

/// The method's passes, in the order they run.
pub const PASSES: [&str; 6] = [
    "hbao",
    "world_cache",
    "far_trace",
    "far_filter",
    "far_trace_unresolved",
    "composite",
];

/// Minimum, median and maximum of a set of samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    pub min: f64,
    pub median: f64,
    pub max: f64,
}

impl Spread {
    pub fn of(values: &[f64]) -> Option<Self> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        (!v.is_empty()).then(|| Self {
            min: v[0],
            median: v[v.len() / 2],
            max: v[v.len() - 1],
        })
    }

    pub fn scaled(self, by: f64) -> Self {
        Self {
            min: self.min * by,
            median: self.median * by,
            max: self.max * by,
        }
    }
}

impl std::fmt::Display for Spread {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let digits = f.precision().unwrap_or(2);
        write!(
            f,
            "{:.digits$} ({:.digits$}–{:.digits$})",
            self.median, self.min, self.max
        )
    }
}

/// What a configuration costs per frame, one sample per round.
#[derive(Clone, Debug, Default)]
pub struct Timing {
    /// GI's cost of a frame in each round (ms): on a CPU adapter the drained frame time minus
    /// the same round's frame with GI off, else the sum of the passes' timestamps.
    pub rounds: Vec<f64>,
    /// Median GPU ms of each pass ([`PASSES`]) over all rounds, from timestamp queries.
    pub pass_ms: Vec<Option<f64>>,
    /// Every timestamp reading of each pass ([`PASSES`]) over all rounds (ms).
    pub pass_readings: Vec<Vec<f64>>,
}

impl Timing {
    pub fn cost(&self) -> Option<Spread> {
        Spread::of(&self.rounds)
    }
}

/// The timestamp readings worth a median: on a CPU adapter, whose timestamps land where it
/// synchronises, many read near 0 and only those over 1 ms are kept; elsewhere all.
pub fn credible_readings(readings: &[f64], cpu_adapter: bool) -> Vec<f64> {
    readings
        .iter()
        .copied()
        .filter(|ms| !cpu_adapter || *ms > 1.0)
        .collect()
}

/// Times each of `configs` (one frame's settings each) in `rounds` interleaved rounds of
/// `warmup` + `frames` frames, with GI off measured in every round as the baseline.
pub fn time_rounds(
    bench: &mut Bench,
    configs: &[Config],
    rounds: u32,
    warmup: u32,
    frames: u32,
) -> Vec<Timing> {
    let mut timings = vec![Timing::default(); configs.len()];
    let mut pass_samples = vec![vec![Vec::new(); PASSES.len()]; configs.len()];
    let bar = progress_bar(
        "timing",
        u64::from(rounds) * configs.len() as u64,
        "configurations × rounds",
    );
    for round in 0..rounds {
        bench.gi().enabled = false;
        let baseline = drained_median(bench, warmup, frames, &mut |_| {});
        bench.gi().enabled = true;
        let mut order: Vec<usize> = (0..configs.len()).collect();
        if round % 2 == 1 {
            order.reverse();
        }
        for i in order {
            bench.apply(&configs[i]);
            let start = Instant::now();
            let samples = &mut pass_samples[i];
            let mut since = [start; PASSES.len()];
            let frame_ms = drained_median(bench, warmup, frames, &mut |bench| {
                for (p, pass) in PASSES.iter().enumerate() {
                    let span = format!("traced_gi/{pass}");
                    samples[p].extend(bench.next_span_ms(&span, &mut since[p]));
                }
            });
            let timestamps: f64 = samples.iter().filter_map(|s| s.last()).sum();
            timings[i]
                .rounds
                .push(if bench.cpu_adapter || !bench.has_timestamps {
                    frame_ms - baseline
                } else {
                    timestamps
                });
            bar.inc(1);
        }
    }
    bar.finish();
    for (timing, samples) in timings.iter_mut().zip(pass_samples) {
        timing.pass_ms = samples.iter().cloned().map(harness::median).collect();
        timing.pass_readings = samples;
    }
    timings
}

/// The median drained frame time over `frames` frames after `warmup`, calling `after` after
/// each timed frame.
pub fn drained_median(
    bench: &mut Bench,
    warmup: u32,
    frames: u32,
    after: &mut dyn FnMut(&Bench),
) -> f64 {
    harness::median(drained_frames(bench, warmup, frames, after)).unwrap_or(0.0)
}

/// Each drained frame time (ms) of `frames` frames after `warmup`, calling `after` after each.
pub fn drained_frames(
    bench: &mut Bench,
    warmup: u32,
    frames: u32,
    after: &mut dyn FnMut(&Bench),
) -> Vec<f64> {
    for _ in 0..warmup {
        bench.app.update();
    }
    let mut ms = Vec::new();
    for _ in 0..frames.max(1) {
        ms.push(harness::drained_frame_ms(&mut bench.app));
        after(bench);
    }
    ms
}

/// Per-round differences `a − b`, each divided by `per`.
pub fn differences(a: &Timing, b: &Timing, per: f64) -> Vec<f64> {
    a.rounds
        .iter()
        .zip(&b.rounds)
        .map(|(a, b)| (a - b) / per)
        .collect()
}

/// Whether the measured costs grow with the work they do: the marginal cost of a ray at one
/// pixel, estimated from each doubling of brute force's rays (full resolution) and from full
/// against half resolution at equal rays, must be positive and agree within a factor of
/// `TOLERANCE` of their median. Speedups are printed only where this holds.
pub struct ScalingCheck {
    /// Each estimate: what it compares, and its spread over the rounds (ns per ray·pixel).
    pub estimates: Vec<(String, Spread)>,
    pub holds: bool,
}

/// How far the estimates of a ray's cost may spread (×/÷) and the costs still count as
/// growing with the work.
pub const TOLERANCE: f64 = 1.5;

impl ScalingCheck {
    /// `brute`: (rays, timing) at full resolution, one frame each, ascending; `pixel_pairs`:
    /// (rays, full-resolution timing, half-resolution timing) of otherwise equal settings.
    pub fn new(
        brute: &[(u32, &Timing)],
        pixel_pairs: &[(u32, &Timing, &Timing)],
        pixels: f64,
    ) -> Self {
        let mut estimates = Vec::new();
        for pair in brute.windows(2) {
            let ((r0, t0), (r1, t1)) = (pair[0], pair[1]);
            let work = f64::from(r1 - r0) * pixels;
            if let Some(s) = Spread::of(&differences(t1, t0, work / 1e6)) {
                estimates.push((format!("{r0}→{r1} rays, full resolution"), s));
            }
        }
        for &(rays, full, half) in pixel_pairs {
            // Half resolution traces a quarter of the pixels.
            let work = f64::from(rays) * pixels * 0.75;
            if let Some(s) = Spread::of(&differences(full, half, work / 1e6)) {
                estimates.push((format!("{rays} rays, full vs half resolution"), s));
            }
        }
        let medians: Vec<f64> = estimates.iter().map(|(_, s)| s.median).collect();
        let holds = Spread::of(&medians).is_some_and(|all| {
            all.min > 0.0
                && medians
                    .iter()
                    .all(|&m| m * TOLERANCE >= all.median && m <= all.median * TOLERANCE)
        });
        Self { estimates, holds }
    }

    pub fn describe(&self) -> String {
        let list: Vec<String> = self
            .estimates
            .iter()
            .map(|(what, s)| format!("{what}: {s:.2}"))
            .collect();
        format!(
            "Cost scaling check ({}): the marginal cost of a ray at a pixel in ns, median (min–max) \
             over the rounds — {}. Speedups are printed only where every estimate is positive \
             and within ×/÷{TOLERANCE} of their median.",
            if self.holds { "holds" } else { "fails" },
            list.join("; ")
        )
    }
}
