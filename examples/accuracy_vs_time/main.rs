//! What accuracy costs in time, for one scene:
//! `cargo run --release --example accuracy_vs_time -- --scene assets/atrium.glb --out results`
//! (`--scene cornell` for the built-in Cornell box).
//!
//! 1. Converges the reference ([`TracedGiReference`]) of the camera's view: the indirect
//!    irradiance the method estimates, path traced without approximations, with as many
//!    bounces as the settings carry (multi-bounce by default); also the references after a
//!    light step and at each pose of a camera path.
//! 2. Measures the default settings' error 1, 2, 4, … 64 frames after a reset of the temporal
//!    filter's history (the convergence), then sweeps the method's settings — rays per pixel
//!    {1, 2, 4, 8, 16, 32} × trace resolution {full, half, quarter} × filter {none, mip blur,
//!    spatiotemporal (firefly clamp on and off)} × AO {off, on} — each after it settles (64
//!    frames for the temporal filter's history): relative RMSE and mean relative error of the
//!    linear indirect irradiance (`DebugView::IndirectIrradiance`), PSNR and SSIM of the final
//!    image after a fixed tonemap.
//! 3. Brute force in the same run: the far trace at full resolution, unfiltered, without AO, its
//!    rays per pixel doubled until it is as accurate as the default settings (past the 64 rays
//!    a frame traces, by averaging consecutive frames, costed as that many frames).
//! 4. Flicker of the final image over 32 static frames per filter; the error on the frames a
//!    moving camera arrives at 6 poses; the error for 60 frames after a light moves (peak, lag).
//! 5. Timing: every configuration interleaved in `--rounds` rounds (alternating order), GI
//!    off measured in each round as the baseline; a spread (min–max over rounds) per row; the
//!    costs checked to grow with rays × pixels before a speedup is printed; the denoiser's cost
//!    in rays per pixel at the default resolution.
//!
//! Writes `<out>/<scene>.csv`, `<scene>.md` and `<scene>.png` (error vs time, Pareto front in red).
//! Other flags: `--size WxH` (default 320x180), `--reference-samples N` (default 16384),
//! `--pose-samples N` (default 1024), `--rounds N` (default 5), `--warmup N` and `--frames N`
//! per round (default 3 and 8), `--quick` (a few configurations only), `--replot` (rewrite the
//! table and chart from `<out>/<scene>.csv` without measuring), `--near-field` (compare the near
//! fields instead: `near_field.rs`), `--bounces` (one bounce against multi-bounce instead:
//! `bounces.rs`), `--costs-only` alone (the denoiser's cost only: `denoiser.rs`).

mod bench;
mod bounces;
mod chart;
mod denoiser;
mod near_field;
mod report;
mod scenarios;
mod timing;

use std::{path::PathBuf, time::Instant};

use bevy::prelude::*;
use bevy_traced_gi::{FarFilter, TraceResolution, TracedGiReference};
use indicatif::{ProgressBar, ProgressStyle};

use bench::{Bench, Config};
use report::Row;
use timing::{ScalingCheck, Timing};

/// Frames after a reset at which the convergence of the default settings is measured.
const CONVERGENCE_AT: [u32; 7] = [1, 2, 4, 8, 16, 32, 64];
/// The most rays per pixel brute force accumulates (16 frames of 64).
const MAX_BRUTE_FORCE_RAYS: u32 = 1024;

#[derive(argh::FromArgs)]
/// The accuracy-vs-time benchmark: converges the reference of a view, sweeps the method's
/// settings against it, and writes a CSV, a Markdown table and a chart.
struct Args {
    /// a glTF file, or `cornell` for the built-in Cornell box
    #[argh(option, default = "String::from(\"cornell\")")]
    scene: String,
    /// the folder the results go to
    #[argh(option, default = "PathBuf::from(\"accuracy\")")]
    out: PathBuf,
    /// view size, WxH (default 320x180: a 5-level à-trous kernel spans a 160×90 view)
    #[argh(
        option,
        default = "UVec2::new(320, 180)",
        from_str_fn(harness::example::parse_size)
    )]
    size: UVec2,
    /// paths per pixel the reference (static and after the light step) converges to
    #[argh(option, default = "TracedGiReference::DEFAULT_MAX_SAMPLES")]
    reference_samples: u32,
    /// paths per pixel of the references at the camera path's poses
    #[argh(option, default = "1024")]
    pose_samples: u32,
    /// timing rounds (every configuration timed once per round)
    #[argh(option, default = "5")]
    rounds: u32,
    /// frames a configuration renders in a round before it is timed
    #[argh(option, default = "3")]
    warmup: u32,
    /// frames a configuration is timed over in a round (their median)
    #[argh(option, default = "8")]
    frames: u32,
    /// a short sweep, for trying the tool
    #[argh(switch)]
    quick: bool,
    /// redraw the chart and table from the CSV in --out, without rendering
    #[argh(switch)]
    replot: bool,
    /// compare the near fields instead (our HBAO, Bevy's SSAO, ray-traced occlusion): AO
    /// images against converged ray-traced occlusion, their costs, and the final irradiance
    /// with each; writes `<scene>_near_field.md` and `.png`
    #[argh(switch)]
    near_field: bool,
    /// with --near-field: time the depth-buffer near fields only (our HBAO, Bevy's SSAO) at
    /// --timing-size, without references or images (writes `<scene>_near_field_costs.md`);
    /// with --bounces (which --near-field gives way to): time one bounce and multi-bounce only,
    /// without references (writes `<scene>_bounces_costs.md`); alone: time the denoiser's
    /// cost only, without references (writes `<scene>_denoiser_costs.md`)
    #[argh(switch)]
    costs_only: bool,
    /// compare one bounce with multi-bounce instead: the default settings with each, against
    /// the converged multi-bounce reference, and what the world cache costs; writes
    /// `<scene>_bounces.md`
    #[argh(switch)]
    bounces: bool,
    /// measure the light step alone: its reference (`--reference-samples`), then the responses
    /// of the default with the firefly clamp on and off in `--rounds` alternating rounds: the
    /// mean response's lag, and each round's (one response's lag moves with its noise)
    #[argh(switch)]
    light_step: bool,
    /// measure the moving camera alone: the references at the path's poses
    /// (`--pose-samples`), then the arrival errors of the mip blur and the default in
    /// `--rounds` alternating rounds, beside the default's error settled at each pose (what
    /// the motion costs)
    #[argh(switch)]
    moving_camera: bool,
    /// measure the static view alone: its reference (`--reference-samples`), the default's
    /// convergence after a reset, its settled error and PSNR (AO on and off), where its error
    /// is (`<scene>_error.png`), and its flicker against the mip blur's, without the sweep
    #[argh(switch)]
    static_only: bool,
    /// the world cache's slots (default: `WorldCacheSettings`'s)
    #[argh(option)]
    world_cache_slots: Option<u32>,
    /// with --near-field: the view size the near fields are timed at (default 960x540)
    #[argh(
        option,
        default = "UVec2::new(960, 540)",
        from_str_fn(harness::example::parse_size)
    )]
    timing_size: UVec2,
}

impl Args {
    fn parse() -> Self {
        let mut args: Args = argh::from_env();
        args.frames = args.frames.max(1);
        args.rounds = args.rounds.max(1);
        args
    }

    /// The scene's name in file names and titles.
    fn scene_name(&self) -> String {
        std::path::Path::new(&self.scene)
            .file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().into_owned())
    }

    /// The sweep's configurations.
    fn sweep(&self) -> Vec<Config> {
        let rays: &[u32] = if self.quick {
            &[1, 4, 8]
        } else {
            &[1, 2, 4, 8, 16, 32]
        };
        let resolutions: &[TraceResolution] = if self.quick {
            &[TraceResolution::Half]
        } else {
            &[
                TraceResolution::Full,
                TraceResolution::Half,
                TraceResolution::Quarter,
            ]
        };
        let mut configs = Vec::new();
        for &rays in rays {
            for &resolution in resolutions {
                for (filter, firefly_clamp) in [
                    (FarFilter::None, true),
                    (FarFilter::MipBlur, true),
                    (FarFilter::Spatiotemporal, true),
                    (FarFilter::Spatiotemporal, false),
                ] {
                    for ao in [false, true] {
                        configs.push(Config {
                            brute_force: false,
                            rays,
                            resolution,
                            filter,
                            ao,
                            firefly_clamp,
                            ..Config::default_settings()
                        });
                    }
                }
            }
        }
        configs
    }
}

/// A progress bar on stderr: `what`, the bar, `done/of unit`, elapsed and remaining time
/// (hidden where stderr is not a terminal).
pub fn progress_bar(what: &str, of: u64, unit: &str) -> ProgressBar {
    let style = ProgressStyle::with_template(&format!(
        "{{prefix:>10}} [{{bar:30}}] {{pos}}/{{len}} {unit} ({{elapsed}}, ~{{eta}} left)"
    ))
    .expect("a valid progress template")
    .progress_chars("#>.");
    ProgressBar::new(of)
        .with_style(style)
        .with_prefix(what.to_owned())
}

/// How the default settings start over before a convergence curve.
#[derive(Clone, Copy, PartialEq)]
enum Restart {
    /// A camera cut ([`bevy_traced_gi::ResetGiHistory`]): the view's histories start over, the
    /// world cache (world-space light, not the view's) keeps its cells.
    CameraCut,
    /// GI switched off for a frame and on: every history and the world cache start empty, as
    /// when a scene is loaded.
    ColdStart,
}

/// The default settings' relative RMSE `frames` frames after `restart`, for each of
/// [`CONVERGENCE_AT`].
fn convergence(bench: &mut Bench, truth: &bench::Truth, restart: Restart) -> Vec<(u32, f64)> {
    CONVERGENCE_AT
        .iter()
        .map(|&frames| {
            if restart == Restart::ColdStart {
                bench.gi().enabled = false;
                bench.app.update();
            }
            bench.apply(&Config::default_settings());
            bench.gi().debug_view = bevy_traced_gi::DebugView::IndirectIrradiance;
            bench.reset_history();
            // The capture renders the frame it asks for: frames − 1 before it.
            for _ in 1..frames {
                bench.app.update();
            }
            let irradiance = bench.capture(bevy_traced_gi::DebugView::IndirectIrradiance);
            (
                frames,
                bevy_traced_gi::metrics::relative_rmse(&irradiance, &truth.irradiance),
            )
        })
        .collect()
}

/// The shares of the squared error of `test` held by its 1% and 10% worst pixels.
fn error_concentration(
    test: &bevy_traced_gi::metrics::LinearImage,
    truth: &bevy_traced_gi::metrics::LinearImage,
) -> (f64, f64) {
    let mut squared: Vec<f64> = test
        .pixels
        .iter()
        .zip(&truth.pixels)
        .map(|(t, r)| f64::from((*t - *r).length_squared()))
        .collect();
    squared.sort_by(|a, b| b.total_cmp(a));
    let total: f64 = squared.iter().sum::<f64>().max(1e-30);
    let share = |fraction: f64| {
        let n = ((squared.len() as f64 * fraction).ceil() as usize).max(1);
        squared[..n.min(squared.len())].iter().sum::<f64>() / total
    };
    (share(0.01), share(0.1))
}

fn list(values: &[f64]) -> String {
    values
        .iter()
        .map(|e| format!("{e:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn main() {
    let args = Args::parse();
    let name = args.scene_name();
    let out = args.out.clone();
    if args.replot {
        report::replot(&out, &name);
        return;
    }
    std::fs::create_dir_all(&out).expect("output folder");
    if args.near_field && args.costs_only && !args.bounces {
        near_field::run_costs(&args);
        return;
    }
    let mut bench = Bench::new(&args.scene, args.size);
    if !bench.has_timestamps {
        eprintln!(
            "the adapter ({}) gives no GPU timestamps: GPU times are not reported \
             (CPU time is not a stand-in)",
            bench.adapter
        );
    }
    let started = Instant::now();
    let default = Config::default_settings();

    bench.world_cache_slots = args.world_cache_slots;
    if args.bounces {
        bounces::run(&mut bench, &args);
        return;
    }
    if args.costs_only && !args.near_field {
        denoiser::run_costs(&mut bench, &args);
        return;
    }
    if args.light_step {
        light_step_only(&mut bench, &args, default);
        return;
    }
    if args.moving_camera {
        moving_camera_only(&mut bench, &args, default);
        return;
    }
    if args.static_only {
        static_only(&mut bench, &args, default);
        return;
    }
    // References: the static view, the view after the light step, the camera path's poses
    // (multi-bounce, as the default settings are).
    let truth = bench.reference("reference", args.reference_samples);
    if args.near_field {
        let mut timing_bench = Bench::new(&args.scene, args.timing_size);
        near_field::run(
            &mut bench,
            &mut timing_bench,
            &truth,
            args.size,
            &out,
            &name,
            args.rounds,
            args.warmup,
            args.frames,
        );
        return;
    }
    let (light_truth, light_step) =
        scenarios::light_step_reference(&mut bench, args.reference_samples);
    let pose_truths = scenarios::pose_references(&mut bench, args.pose_samples);
    eprintln!(
        "[{:.0} s] references measured",
        started.elapsed().as_secs_f64()
    );

    let convergence = convergence(&mut bench, &truth, Restart::CameraCut);
    eprintln!("convergence of the default after a reset (frames: relative RMSE): {convergence:?}");

    // Errors of the sweep, then of brute force, its rays doubled until as accurate as the
    // default.
    let mut rows: Vec<Row> = Vec::new();
    let sweep = args.sweep();
    let bar = progress_bar("method", sweep.len() as u64, "configurations");
    for config in bar.wrap_iter(sweep.into_iter()) {
        let errors = bench.measure(&truth, &config);
        rows.push(Row {
            config,
            errors,
            timing: Timing::default(),
            pareto: false,
        });
    }
    bar.finish();
    eprintln!("[{:.0} s] sweep measured", started.elapsed().as_secs_f64());
    // Where the default's error is.
    bench.gi().debug_view = bevy_traced_gi::DebugView::IndirectIrradiance;
    bench.settle(&default);
    let default_image = bench.capture(bevy_traced_gi::DebugView::IndirectIrradiance);
    let error_map = out.join(format!("{name}_error.png"));
    report::save_error_map(&error_map, &truth.irradiance, &default_image);
    let concentration = error_concentration(&default_image, &truth.irradiance);
    let default_error = rows
        .iter()
        .find(|r| r.config.is_default())
        .map_or(0.0, |r| r.errors.relative_rmse);
    let bar = progress_bar(
        "brute",
        u64::from(MAX_BRUTE_FORCE_RAYS.ilog2() + 1),
        "ray counts (at most)",
    );
    let mut rays = 1u32;
    loop {
        let config = Config::brute_force(rays);
        let errors = bench.measure(&truth, &config);
        bar.inc(1);
        rows.push(Row {
            config,
            errors,
            timing: Timing::default(),
            pareto: false,
        });
        if errors.relative_rmse <= default_error || rays >= MAX_BRUTE_FORCE_RAYS {
            break;
        }
        rays *= 2;
    }
    bar.finish();

    // Flicker per filter at the default rays.
    let flicker: Vec<(FarFilter, f64)> = [
        FarFilter::None,
        FarFilter::MipBlur,
        FarFilter::Spatiotemporal,
    ]
    .into_iter()
    .map(|filter| {
        let config = Config { filter, ..default };
        (filter, scenarios::flicker(&mut bench, &config))
    })
    .collect();
    eprintln!(
        "[{:.0} s] flicker measured",
        started.elapsed().as_secs_f64()
    );
    let moving: Vec<(FarFilter, Vec<f64>)> = [FarFilter::MipBlur, FarFilter::Spatiotemporal]
        .into_iter()
        .map(|filter| {
            let config = Config { filter, ..default };
            (
                filter,
                scenarios::moving_camera(&mut bench, &config, &pose_truths),
            )
        })
        .collect();
    let light_configs = [
        Config {
            filter: FarFilter::MipBlur,
            ..default
        },
        default,
        Config {
            firefly_clamp: false,
            ..default
        },
    ];
    let light: Vec<(String, scenarios::LightResponse)> = light_configs
        .iter()
        .map(Config::label)
        .zip(scenarios::light_responses(
            &mut bench,
            &light_configs,
            &light_truth,
            args.rounds,
        ))
        .collect();

    eprintln!(
        "[{:.0} s] scenarios measured",
        started.elapsed().as_secs_f64()
    );
    // Timing: each distinct per-frame setting once per round; the default at twice its rays
    // and at one ray too, for what a ray per pixel costs there.
    let [.., twice_the_rays, one_ray] = denoiser::configs();
    let mut timed: Vec<Config> = Vec::new();
    for config in rows
        .iter()
        .map(|r| r.config.per_frame())
        .chain([twice_the_rays, one_ray])
    {
        if !timed.contains(&config) {
            timed.push(config);
        }
    }
    let timings = timing::time_rounds(&mut bench, &timed, args.rounds, args.warmup, args.frames);
    let timing_of = |c: &Config| -> &Timing {
        &timings[timed.iter().position(|t| t == &c.per_frame()).unwrap()]
    };
    eprintln!("[{:.0} s] timing measured", started.elapsed().as_secs_f64());
    for row in &mut rows {
        row.timing = timing_of(&row.config).clone();
    }

    // Whether cost grows with rays × pixels.
    let pixels = f64::from(args.size.x * args.size.y);
    let brute: Vec<(u32, &Timing)> = rows
        .iter()
        .filter(|r| r.config.brute_force && r.config.frames() == 1)
        .map(|r| (r.config.rays, &r.timing))
        .collect();
    let pairs: Vec<(u32, &Timing, &Timing)> = brute
        .iter()
        .filter_map(|&(rays, full)| {
            let half = timed.iter().position(|t| {
                *t == Config {
                    brute_force: false,
                    resolution: TraceResolution::Half,
                    ..Config::brute_force(rays)
                }
            })?;
            Some((rays, full, &timings[half]))
        })
        .collect();
    let scaling = ScalingCheck::new(&brute, &pairs, pixels);

    // The denoiser's cost in rays per pixel at the default's resolution.
    let [_, unfiltered, twice_the_rays, one_ray] = denoiser::configs();
    let denoiser = denoiser::DenoiserCost::new(
        [
            timing_of(&default),
            timing_of(&unfiltered),
            timing_of(&twice_the_rays),
            timing_of(&one_ray),
        ],
        default.rays,
        bench.cpu_adapter,
    );

    let mut extras = String::new();
    extras.push_str(&format!(
        "Where the default's error is ({name}_error.png: reference, default, √(|difference| / \
         mean reference)): the 1% of pixels with the largest error hold {:.0}% of its squared \
         error, the 10% {:.0}%.\n\n",
        concentration.0 * 100.0,
        concentration.1 * 100.0
    ));
    extras.push_str(&scaling.describe());
    extras.push_str("\n\n");
    extras.push_str(&denoiser.describe(scaling.holds));
    extras.push_str("\n\n");
    let by = |f: FarFilter| flicker.iter().find(|(g, _)| *g == f).map_or(0.0, |x| x.1);
    let _ = std::fmt::Write::write_fmt(
        &mut extras,
        format_args!(
            "Flicker (mean |Iₜ − Iₜ₋₁| / mean I of the tonemapped final image over {} static \
             frames, {} rays per pixel, {:?}, AO on): none {:.4}, mip blur {:.4}, \
             spatiotemporal {:.4} — mip blur / spatiotemporal {:.1}× (target ≥ 5×).\n\n",
            scenarios::FLICKER_FRAMES,
            default.rays,
            default.resolution,
            by(FarFilter::None),
            by(FarFilter::MipBlur),
            by(FarFilter::Spatiotemporal),
            by(FarFilter::MipBlur) / by(FarFilter::Spatiotemporal).max(1e-12),
        ),
    );
    let _ = std::fmt::Write::write_fmt(
        &mut extras,
        format_args!(
            "Moving camera ({}; references {} paths per pixel at each pose): relative RMSE on \
             the arrival frames — {} (target ≤ 0.25).\n\n",
            scenarios::path_description(&bench),
            args.pose_samples,
            moving
                .iter()
                .map(|(f, e)| format!(
                    "{f:?}: {} (max {:.3})",
                    list(e),
                    e.iter().copied().fold(0.0, f64::max)
                ))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    );
    let _ = std::fmt::Write::write_fmt(
        &mut extras,
        format_args!(
            "Light step ({light_step}), error against the changed scene's reference for {} \
             frames: {} (target: back within {}× of steady state in ≤ 30 frames).\n\n\
             Error after the light step, per frame:\n\n{}",
            scenarios::LIGHT_FRAMES,
            light
                .iter()
                .map(|(label, r)| format!("{label}: {}", r.summary()))
                .collect::<Vec<_>>()
                .join("; "),
            scenarios::LAG_FACTOR,
            light
                .iter()
                .map(|(label, r)| format!("- {label}: {}", list(&r.errors)))
                .collect::<Vec<_>>()
                .join("\n")
        ),
    );

    let header = format!(
        "{}×{} pixels, reference {} paths per pixel (as many bounces as the defaults carry; its \
         own noise, its standard error as a relative RMSE, {:.3}), adapter {}. Error of the \
         linear indirect irradiance against the reference (mean of {} frames); PSNR and SSIM of \
         the final image (Reinhard + sRGB). ★ = on the Pareto front. Time: {}; {} interleaved \
         rounds of {} frames after {} warm-up frames each, median (min–max) over the rounds. \
         The default's relative RMSE at frames {} after a reset: {}.",
        args.size.x,
        args.size.y,
        args.reference_samples,
        truth.noise_floor(),
        bench.adapter,
        bench::ERROR_FRAMES,
        if bench.cpu_adapter || !bench.has_timestamps {
            "what GI adds to the wall time of a frame with the GPU drained (minus the same \
             round's frame with GI off; ≤ 0 is below the noise and left off the chart), since \
             a CPU adapter's timestamps land where it synchronises"
        } else {
            "the sum of the GI passes' GPU timestamps"
        },
        args.rounds,
        args.frames,
        args.warmup,
        CONVERGENCE_AT.map(|f| f.to_string()).join(", "),
        list(&convergence.iter().map(|c| c.1).collect::<Vec<_>>()),
    );
    eprintln!(
        "{} configurations in {:.0} s\n{extras}",
        rows.len(),
        started.elapsed().as_secs_f64()
    );
    report::report(&out, &name, &header, &extras, rows);
}

/// `--light-step`: the light step's reference, then each round the responses of the default with
/// the firefly clamp on and off, printed, and the median lag of each.
fn light_step_only(bench: &mut Bench, args: &Args, default: Config) {
    let (truth, step) = scenarios::light_step_reference(bench, args.reference_samples);
    println!("light step: {step}");
    // The last: the world cache settling at its steady budget (cells / budget frames a
    // sample), what its settling budget buys.
    let configs = [
        default,
        Config {
            firefly_clamp: false,
            ..default
        },
        Config {
            settling_updates: 0,
            ..default
        },
    ];
    let responses = scenarios::light_responses(bench, &configs, &truth, args.rounds);
    for (config, response) in configs.iter().zip(responses) {
        println!(
            "{}: {}; per frame {}",
            config.label(),
            response.summary(),
            list(&response.errors)
        );
    }
}

/// `--moving-camera`: the arrival errors per pose over the rounds (median), and the default's
/// error settled at each pose: the part of an arrival error that is the motion's.
fn moving_camera_only(bench: &mut Bench, args: &Args, default: Config) {
    println!("camera path: {}", scenarios::path_description(bench));
    // The start pose too, as a reference of the same paths: what the path's poses add to it.
    let start = bench.reference("start", args.pose_samples);
    bench.gi().debug_view = bevy_traced_gi::DebugView::IndirectIrradiance;
    let start_error = bench.measure(&start, &default).relative_rmse;
    let path = args
        .out
        .join(format!("{}_pose0_error.png", args.scene_name()));
    let image = bench.capture(bevy_traced_gi::DebugView::IndirectIrradiance);
    report::save_error_map(&path, &start.irradiance, &image);
    println!(
        "{}, settled at the start: {start_error:.3}",
        default.label()
    );
    let truths = scenarios::pose_references(bench, args.pose_samples);
    println!(
        "references' own noise (relative RMSE): {}",
        list(&truths.iter().map(|t| t.noise_floor()).collect::<Vec<_>>())
    );
    let configs = [
        Config {
            filter: FarFilter::MipBlur,
            ..default
        },
        default,
    ];
    let mut errors: Vec<Vec<Vec<f64>>> = vec![Vec::new(); configs.len()];
    for round in 0..args.rounds {
        for (config, errors) in configs.iter().zip(&mut errors) {
            let arrival = scenarios::moving_camera(bench, config, &truths);
            println!("round {round}, {}: {}", config.label(), list(&arrival));
            errors.push(arrival);
        }
    }
    for (config, errors) in configs.iter().zip(&errors) {
        let medians: Vec<f64> = (0..errors[0].len())
            .map(|pose| {
                let mut at: Vec<f64> = errors.iter().map(|e| e[pose]).collect();
                at.sort_by(f64::total_cmp);
                at[at.len() / 2]
            })
            .collect();
        println!(
            "{}, median over the rounds: {} (max {:.3})",
            config.label(),
            list(&medians),
            medians.iter().copied().fold(0.0, f64::max)
        );
    }
    let settled = scenarios::settled_at_poses(bench, &default, &truths);
    println!(
        "{}, settled at each pose: {}",
        default.label(),
        list(&settled.iter().map(|(e, _)| *e).collect::<Vec<_>>())
    );
    for (p, ((_, image), truth)) in settled.iter().zip(&truths).enumerate() {
        let path = args
            .out
            .join(format!("{}_pose{}_error.png", args.scene_name(), p + 1));
        report::save_error_map(&path, &truth.irradiance, image);
    }
}

/// `--static-only`: the default's convergence and settled errors against the static reference.
fn static_only(bench: &mut Bench, args: &Args, default: Config) {
    let truth = bench.reference("reference", args.reference_samples);
    println!(
        "reference's own noise (relative RMSE): {:.3}",
        truth.noise_floor()
    );
    for (restart, what) in [
        (Restart::CameraCut, "a camera cut (the world cache kept)"),
        (
            Restart::ColdStart,
            "a cold start (GI off for a frame: the world cache empty too)",
        ),
    ] {
        let curve = convergence(bench, &truth, restart);
        println!("convergence of the default after {what} (frames: relative RMSE): {curve:?}");
    }
    for config in [
        default,
        Config {
            ao: false,
            ..default
        },
    ] {
        let e = bench.measure(&truth, &config);
        println!(
            "{}: relative RMSE {:.4}, mean relative error {:.4}, PSNR {:.2} dB, SSIM {:.4}",
            config.label(),
            e.relative_rmse,
            e.mean_relative_error,
            e.psnr,
            e.ssim
        );
    }
    bench.gi().debug_view = bevy_traced_gi::DebugView::IndirectIrradiance;
    bench.settle(&default);
    let image = bench.capture(bevy_traced_gi::DebugView::IndirectIrradiance);
    let (one, ten) = error_concentration(&image, &truth.irradiance);
    println!(
        "the 1% of pixels with the largest error hold {:.0}% of its squared error, the 10% {:.0}%",
        one * 100.0,
        ten * 100.0
    );
    let path = args.out.join(format!("{}_error.png", args.scene_name()));
    report::save_error_map(&path, &truth.irradiance, &image);
    // Flicker of the final image, the default against the paper's mip blur at equal rays.
    let mip_blur = Config {
        filter: FarFilter::MipBlur,
        ..default
    };
    let flicker = [default, mip_blur].map(|c| scenarios::flicker(bench, &c));
    println!(
        "flicker (mean |I_t - I_t-1| / mean I over 32 static frames): {} {:.4}, {} {:.4}: \
         {:.1}x lower",
        default.label(),
        flicker[0],
        mip_blur.label(),
        flicker[1],
        flicker[1] / flicker[0].max(1e-12)
    );
}
