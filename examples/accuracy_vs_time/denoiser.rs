//! What the denoiser costs, in rays per pixel at the default's resolution: its passes (the
//! default minus the same settings unfiltered) over what one more ray per pixel adds (the
//! default at twice its rays minus the default, per ray), per round, both by drained frame
//! times and by the passes' own timestamps (`far_filter` and `far_trace_unresolved` against
//! the far trace's growth: its slope over one ray, the default's and twice those). By the
//! timestamps also against the far trace run at one ray per pixel, all it does for a ray
//! included (its G-buffer reads, the emitter sample, the world cache's lookups).
//! The full sweep prints it from its own timing; `--costs-only` (without `--near-field` or
//! `--bounces`) times those four configurations alone, without references, and writes
//! `<scene>_denoiser_costs.md`.

use std::fmt::Write as _;

use bevy_traced_gi::{DebugView, FarFilter, metrics::least_squares_line};

use crate::{
    bench::{Bench, Config},
    timing::{PASSES, Spread, Timing, credible_readings, differences, time_rounds},
};

/// The four configurations the cost is measured from: the default, the default unfiltered, the
/// default at twice its rays and at one ray per pixel.
pub fn configs() -> [Config; 4] {
    let default = Config::default_settings();
    [
        default,
        Config {
            filter: FarFilter::None,
            ..default
        },
        Config {
            rays: default.rays * 2,
            ..default
        },
        Config { rays: 1, ..default },
    ]
}

/// The denoiser's cost measured from the timings of [`configs`]' three configurations.
pub struct DenoiserCost {
    /// By frame times (or, on a GPU with timestamps, their sums): the filter's ms, a ray per
    /// pixel's ms, and the per-round ratios.
    filter: Option<Spread>,
    ray: Option<Spread>,
    per_round: Option<Spread>,
    /// By the passes' timestamps: `far_filter`'s and `far_trace_unresolved`'s ms at the
    /// default, and the far trace's growth per ray per pixel (the least-squares slope of its
    /// medians at one ray, the default's and twice those).
    timestamp_filter: Option<f64>,
    timestamp_ray: Option<f64>,
    /// The far trace's median at one ray per pixel.
    timestamp_one_ray: Option<f64>,
    /// The far trace's timestamps at twice the rays over at the default (≈ 2 where its cost
    /// grows with its rays).
    timestamp_scaling: Option<f64>,
    /// The largest distance of the three medians from the fitted line, over their median.
    timestamp_misfit: Option<f64>,
    /// Rays per pixel at the default.
    rays: u32,
}

fn pass_median(timing: &Timing, pass: &str, cpu_adapter: bool) -> Option<f64> {
    let p = PASSES.iter().position(|&q| q == pass)?;
    harness::median(credible_readings(&timing.pass_readings[p], cpu_adapter))
}

impl DenoiserCost {
    /// From the timings of the default, the default unfiltered and the default at twice its
    /// rays (`rays` per pixel at the default).
    pub fn new(
        [default, unfiltered, twice_the_rays, one_ray]: [&Timing; 4],
        rays: u32,
        cpu_adapter: bool,
    ) -> Self {
        let filter = differences(default, unfiltered, 1.0);
        let ray = differences(twice_the_rays, default, f64::from(rays));
        let share: Vec<f64> = filter.iter().zip(&ray).map(|(f, r)| f / r).collect();
        let trace = |t: &Timing| pass_median(t, "far_trace", cpu_adapter);
        let (trace_default, trace_twice) = (trace(default), trace(twice_the_rays));
        let line = [
            (1.0, trace(one_ray)),
            (f64::from(rays), trace_default),
            (f64::from(2 * rays), trace_twice),
        ]
        .into_iter()
        .map(|(x, y)| y.map(|y| (x, y)))
        .collect::<Option<Vec<_>>>()
        .map(|points| fit_line(&points));
        Self {
            filter: Spread::of(&filter),
            ray: Spread::of(&ray),
            per_round: Spread::of(&share),
            // The pixels the filter's upsample could not resolve are traced only with it: its
            // cost too.
            timestamp_filter: pass_median(default, "far_filter", cpu_adapter).map(|f| {
                f + pass_median(default, "far_trace_unresolved", cpu_adapter).unwrap_or(0.0)
            }),
            timestamp_ray: line.map(|l| l.slope),
            timestamp_one_ray: trace(one_ray),
            timestamp_scaling: trace_default.zip(trace_twice).map(|(d, t)| t / d),
            timestamp_misfit: line.map(|l| l.misfit),
            rays,
        }
    }

    /// A paragraph for the results: both measures, with their spreads; `meaningful` is
    /// whether the sweep's scaling check held (where it ran).
    pub fn describe(&self, meaningful: bool) -> String {
        let mut s = String::new();
        match (self.filter, self.ray, self.per_round) {
            (Some(f), Some(r), Some(p)) => {
                let _ = write!(
                    s,
                    "Denoiser cost: its passes add {f:.2} ms to the default's frame; a ray per \
                     pixel at the default's resolution adds {r:.2} ms; so the denoiser costs \
                     {:.2} rays per pixel (the ratio of the medians; per-round ratios {p:.2}, \
                     which explode where a round's ray cost is near 0; target < 1){}.",
                    f.median / r.median,
                    if meaningful {
                        ""
                    } else {
                        " — not meaningful: the scaling check failed"
                    }
                );
            }
            _ => s.push_str("Denoiser cost: not measured by frame times."),
        }
        match (
            self.timestamp_filter,
            self.timestamp_ray,
            self.timestamp_scaling,
            self.timestamp_misfit,
        ) {
            (Some(f), Some(r), Some(k), Some(m)) if r > 0.0 => {
                let _ = write!(
                    s,
                    " By the passes' timestamps: far_filter and far_trace_unresolved {f:.1} ms, \
                     the far trace {r:.1} ms per ray per pixel (the slope of its medians at 1, \
                     {} and {} rays, which lie within {:.0}% of the line; it grows {k:.2}× from \
                     {} to twice the rays), so {:.2} rays per pixel.",
                    self.rays,
                    2 * self.rays,
                    100.0 * m,
                    self.rays,
                    f / r
                );
            }
            _ => s.push_str(" The passes' timestamps do not give it."),
        }
        if let (Some(f), Some(one)) = (self.timestamp_filter, self.timestamp_one_ray) {
            let _ = write!(
                s,
                " The far trace run at one ray per pixel (all it does for a ray: its G-buffer \
                 reads, the emitter sample, the world cache's lookups) takes {one:.1} ms: the \
                 denoiser costs {:.2} of it.",
                f / one
            );
        }
        s
    }
}

/// A least-squares line through timings against rays per pixel.
#[derive(Clone, Copy)]
struct Line {
    /// ms per ray per pixel.
    slope: f64,
    /// The largest distance of a point from the line, over the points' median.
    misfit: f64,
}

fn fit_line(points: &[(f64, f64)]) -> Line {
    let (slope, at_zero) = least_squares_line(points);
    let median = harness::median(points.iter().map(|p| p.1).collect()).unwrap_or(at_zero);
    let misfit = points
        .iter()
        .map(|(x, y)| (y - (at_zero + slope * x)).abs())
        .fold(0.0, f64::max)
        / median;
    Line { slope, misfit }
}

/// `--costs-only`: times [`configs`] in rounds and writes `<out>/<scene>_denoiser_costs.md`.
pub fn run_costs(bench: &mut Bench, args: &crate::Args) {
    let (out, name) = (args.out.as_path(), args.scene_name());
    // Timed on the view the errors are measured on, as the sweep times it.
    bench.gi().debug_view = DebugView::IndirectIrradiance;
    let configs = configs();
    let timings = time_rounds(bench, &configs, args.rounds, args.warmup, args.frames);
    let cost = DenoiserCost::new(
        [&timings[0], &timings[1], &timings[2], &timings[3]],
        configs[0].rays,
        bench.cpu_adapter,
    );
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# {name}: what the denoiser costs\n\nView {}×{}, adapter {}; `--costs-only`: the \
         default, the default unfiltered, the default at twice its rays and at one ray, {} \
         interleaved \
         rounds of {} frames after {} warm-up frames each; GI's share of a frame, median \
         (min–max) ms: {}.\n",
        bench.size.x,
        bench.size.y,
        bench.adapter,
        args.rounds,
        args.frames,
        args.warmup,
        configs
            .iter()
            .zip(&timings)
            .map(|(c, t)| format!(
                "{} {}",
                c.label(),
                t.cost().map_or("–".into(), |s| format!("{s:.1}"))
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
    md.push_str(&cost.describe(true));
    md.push_str(
        "\n\nPasses' timestamps, median ms of the credible readings, default | twice the rays \
         | one ray (unfiltered, which runs no far_filter pass, is left out: its readings of it \
         are late ones of the configuration before):\n\n",
    );
    for (p, pass) in PASSES.iter().enumerate() {
        let cells: Vec<String> = [&timings[0], &timings[2], &timings[3]]
            .into_iter()
            .map(|t| {
                harness::median(credible_readings(&t.pass_readings[p], bench.cpu_adapter))
                    .map_or("–".into(), |m| format!("{m:.1}"))
            })
            .collect();
        let _ = writeln!(md, "- {pass}: {}", cells.join(" | "));
    }
    let path = out.join(format!("{name}_denoiser_costs.md"));
    std::fs::write(&path, &md).expect("write the denoiser's costs");
    eprintln!("{md}\nwrote {}", path.display());
}
