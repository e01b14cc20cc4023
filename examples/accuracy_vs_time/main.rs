//! What accuracy costs in time, for one scene:
//! `cargo run --release --example accuracy_vs_time -- --scene assets/atrium.glb --out results`
//! (`--scene cornell` for the built-in Cornell box).
//!
//! 1. Converges the one-bounce reference ([`TracedGiReference`]) of the camera's view: the
//!    indirect irradiance the method estimates, path traced without approximations.
//! 2. Measures the default settings' error 1, 2, 4, … 64 frames after a reset of the temporal
//!    filter's history (the convergence), then sweeps the method's settings — rays per pixel
//!    {1, 2, 4, 8, 16, 32} × trace resolution {full, half, quarter} × filter {none, mip blur,
//!    spatiotemporal} × AO {off, on} — and for each, after a warm-up (and 64 frames for the
//!    temporal filter's history to converge), takes the median GPU time of each pass over the timed frames (timestamp queries;
//!    without them it says so and reports no time) and the error against the reference: relative
//!    RMSE and mean relative error of the linear indirect irradiance (`DebugView::
//!    IndirectIrradiance`), PSNR and SSIM of the final image after a fixed tonemap.
//! 3. Brute force in the same run: the far trace at full resolution, unfiltered, without AO, its
//!    rays per pixel doubled until it is as accurate as the default settings; the default's
//!    speedup at equal error.
//!
//! Writes `<out>/<scene>.csv`, `<scene>.md` and `<scene>.png` (error vs time, Pareto front in red).
//! Other flags: `--size WxH` (default 160x90), `--reference-samples N` (default 16384),
//! `--warmup N` and `--frames N` (default 8 and 16), `--quick` (a few configurations only),
//! `--replot` (rewrite the table and chart from `<out>/<scene>.csv` without measuring).

mod chart;

use std::{fmt::Write as _, path::PathBuf, time::Instant};

use bevy::{
    asset::AssetPlugin,
    camera::RenderTarget,
    diagnostic::{DiagnosticPath, DiagnosticsStore},
    gltf::GltfAssetLabel,
    prelude::*,
    world_serialization::WorldAssetRoot,
};
use bevy_traced_gi::{
    DebugView, FarFilter, HbaoSettings, ResetGiHistory, TraceResolution, TracedGi,
    TracedGiReference, TracedGiReferenceProgress,
    metrics::{LinearImage, mean_relative_error, psnr, relative_rmse, ssim, tonemapped},
    scene::TracedGiScene,
};
use chart::{ChartPoint, pareto_front, write_chart};
use indicatif::{ProgressBar, ProgressStyle};

/// Frames each configuration's errors are averaged over.
const ERROR_FRAMES: usize = 3;
/// Frames a temporal filter accumulates before it is timed and measured (its steady state: twice
/// the default history of 32 frames).
const CONVERGE_FRAMES: u32 = 64;
/// Frames after a reset at which the convergence of the default settings is measured.
const CONVERGENCE_AT: [u32; 7] = [1, 2, 4, 8, 16, 32, 64];

/// The method's passes, in the order they run.
const PASSES: [&str; 4] = ["hbao", "far_trace", "far_filter", "composite"];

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
    /// view size, WxH (default 160x90)
    #[argh(
        option,
        default = "UVec2::new(160, 90)",
        from_str_fn(harness::example::parse_size)
    )]
    size: UVec2,
    /// paths per pixel the reference converges to
    #[argh(option, default = "TracedGiReference::DEFAULT_MAX_SAMPLES")]
    reference_samples: u32,
    /// frames each configuration renders before it is measured
    #[argh(option, default = "8")]
    warmup: u32,
    /// frames each configuration is timed over
    #[argh(option, default = "16")]
    frames: u32,
    /// a short sweep, for trying the tool
    #[argh(switch)]
    quick: bool,
    /// redraw the chart and table from the CSV in --out, without rendering
    #[argh(switch)]
    replot: bool,
}

impl Args {
    fn parse() -> Self {
        let mut args: Args = argh::from_env();
        args.frames = args.frames.max(1);
        args
    }

    /// The scene's name in file names and titles.
    fn scene_name(&self) -> String {
        std::path::Path::new(&self.scene)
            .file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().into_owned())
    }
}

/// One measured configuration.
#[derive(Clone, Debug)]
struct Row {
    /// "method" or "brute force".
    kind: &'static str,
    rays: u32,
    resolution: TraceResolution,
    filter: FarFilter,
    ao: bool,
    /// Median GPU ms per pass ([`PASSES`]), from timestamp queries.
    pass_ms: Vec<Option<f64>>,
    total_ms: Option<f64>,
    /// Median wall time of a frame with the GPU drained, minus the same with GI off: what GI
    /// adds to a frame (the time axis on CPU adapters, whose timestamps are unreliable).
    gi_frame_ms: f64,
    /// The time axis: `total_ms`, or `gi_frame_ms` on a CPU adapter.
    cost_ms: Option<f64>,
    relative_rmse: f64,
    mean_relative_error: f64,
    psnr: f64,
    ssim: f64,
    pareto: bool,
}

impl Row {
    fn label(&self) -> String {
        format!(
            "{} rpp, {:?}, {:?}, AO {}",
            self.rays,
            self.resolution,
            self.filter,
            if self.ao { "on" } else { "off" }
        )
    }

    fn is_default(&self) -> bool {
        let d = TracedGi::default();
        self.kind == "method"
            && self.rays == d.rays_per_pixel
            && self.resolution == d.trace_resolution
            && self.filter == d.filter
            && self.ao
    }
}

/// The reference's images: linear indirect irradiance and the tonemapped final image.
struct Truth {
    irradiance: LinearImage,
    final_image: LinearImage,
}

struct Bench {
    app: App,
    camera: Entity,
    target: Handle<Image>,
    args: Args,
    has_timestamps: bool,
    /// Median drained frame time with GI off (ms).
    baseline_frame_ms: f64,
    /// Whether the adapter is a CPU (lavapipe): time by drained frames, not timestamps.
    cpu_adapter: bool,
}

impl Bench {
    fn new(args: Args) -> Self {
        let builtin = args.scene == "cornell";
        let (folder, file) = if builtin {
            (PathBuf::from("assets"), String::new())
        } else {
            let path = PathBuf::from(&args.scene);
            let folder = path
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .map_or(PathBuf::from("."), PathBuf::from);
            let file = path.file_name().unwrap().to_string_lossy().into_owned();
            (std::fs::canonicalize(&folder).unwrap_or(folder), file)
        };
        let assets = AssetPlugin {
            file_path: folder.to_string_lossy().into_owned(),
            ..default()
        };
        let Some(mut app) = harness::headless_app_serving(None, true, assets) else {
            eprintln!("no GPU adapter: install lavapipe (apt-get install mesa-vulkan-drivers)");
            std::process::exit(1);
        };
        let target = harness::hdr_target(&mut app, args.size);
        let world = app.world_mut();
        let camera = (
            harness::linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            TracedGi::default(),
        );
        let camera = if builtin {
            harness::cornell::spawn_cornell_view(world, camera)
        } else {
            let scene = world
                .resource::<AssetServer>()
                .load(GltfAssetLabel::Scene(0).from_asset(file));
            world.spawn(WorldAssetRoot(scene));
            world.spawn(camera).id()
        };
        let mut bench = Self {
            app,
            camera,
            target,
            args,
            has_timestamps: false,
            baseline_frame_ms: 0.0,
            cpu_adapter: false,
        };
        // The scene's first BVH, then the camera framed on it (glTF scenes).
        harness::update_until(&mut bench.app, 10_000, |app| {
            app.world()
                .resource::<TracedGiScene>()
                .bvh
                .as_ref()
                .is_some_and(|b| b.triangle_count() > 0)
        });
        if !builtin {
            let bvh = bench.app.world().resource::<TracedGiScene>().bvh.clone();
            let framing = harness::example::framing(bvh.as_ref().unwrap());
            *bench.app.world_mut().get_mut::<Transform>(camera).unwrap() = framing;
        }
        for _ in 0..10 {
            bench.app.update();
        }
        bench.has_timestamps = bench.pass_ms("far_trace", None).is_some();
        bench.cpu_adapter = bench
            .app
            .sub_app(bevy::render::RenderApp)
            .world()
            .resource::<bevy::render::renderer::RenderAdapterInfo>()
            .device_type
            == wgpu::DeviceType::Cpu;
        bench.gi().enabled = false;
        bench.baseline_frame_ms = bench.time(&[], |_| {}).1;
        bench.gi().enabled = true;
        bench
    }

    fn gi(&mut self) -> Mut<'_, TracedGi> {
        self.app
            .world_mut()
            .get_mut::<TracedGi>(self.camera)
            .unwrap()
    }

    /// The latest GPU time of `pass`, if measured after `since`.
    fn pass_ms(&self, pass: &str, since: Option<Instant>) -> Option<f64> {
        let path = DiagnosticPath::new(format!("render/traced_gi/{pass}/elapsed_gpu"));
        let m = self
            .app
            .world()
            .resource::<DiagnosticsStore>()
            .get(&path)?
            .measurement()?;
        since.is_none_or(|s| m.time > s).then_some(m.value)
    }

    /// Medians of each pass's GPU time and of the drained frame time over `frames` frames
    /// (after `warmup`), calling `each` before every frame.
    fn time(
        &mut self,
        passes: &[&str],
        mut each: impl FnMut(&mut Self),
    ) -> (Vec<Option<f64>>, f64) {
        for _ in 0..self.args.warmup {
            each(self);
            self.app.update();
        }
        let start = Instant::now();
        let mut samples = vec![Vec::new(); passes.len()];
        let mut frames = Vec::new();
        for _ in 0..self.args.frames {
            each(self);
            frames.push(harness::drained_frame_ms(&mut self.app));
            for (i, pass) in passes.iter().enumerate() {
                if let Some(ms) = self.pass_ms(pass, Some(start)) {
                    samples[i].push(ms);
                }
            }
        }
        let passes = samples.into_iter().map(harness::median).collect();
        (passes, harness::median(frames).unwrap_or(0.0))
    }

    /// The camera's `view` as linear values (irradiance views × π: irradiance).
    fn capture(&mut self, view: DebugView) -> LinearImage {
        self.gi().debug_view = view;
        let image = harness::capture(&mut self.app, &self.target);
        let mut linear = LinearImage::from_rgba(image.width, image.height, &image.pixels);
        if view == DebugView::IndirectIrradiance {
            linear
                .pixels
                .iter_mut()
                .for_each(|p| *p *= std::f32::consts::PI);
        }
        linear
    }

    /// Converges the one-bounce reference, with a progress bar.
    fn reference(&mut self) -> Truth {
        let samples = self.args.reference_samples;
        self.app
            .world_mut()
            .entity_mut(self.camera)
            .insert(TracedGiReference {
                max_samples: samples,
                ..TracedGiReference::one_bounce()
            });
        let camera = self.camera;
        let bar = progress_bar("reference", samples as u64, "paths per pixel");
        loop {
            let done = self
                .app
                .world()
                .resource::<TracedGiReferenceProgress>()
                .samples(camera)
                .unwrap_or(0);
            bar.set_position(done as u64);
            if done >= samples {
                break;
            }
            self.app.update();
        }
        bar.finish();
        let truth = Truth {
            irradiance: self.capture(DebugView::IndirectIrradiance),
            final_image: tonemapped(&self.capture(DebugView::Final)),
        };
        self.app
            .world_mut()
            .entity_mut(self.camera)
            .remove::<TracedGiReference>();
        truth
    }

    /// The errors, averaged over [`ERROR_FRAMES`] frames: one frame's error varies with its
    /// rays (a bright spot hit or missed), by ±20% on the Cornell box.
    fn errors(&mut self, truth: &Truth, row: &mut Row) {
        let n = ERROR_FRAMES as f64;
        for _ in 0..ERROR_FRAMES {
            let irradiance = self.capture(DebugView::IndirectIrradiance);
            row.relative_rmse += relative_rmse(&irradiance, &truth.irradiance) / n;
            row.mean_relative_error += mean_relative_error(&irradiance, &truth.irradiance) / n;
            let final_image = tonemapped(&self.capture(DebugView::Final));
            row.psnr += psnr(&final_image, &truth.final_image) / n;
            row.ssim += ssim(&final_image, &truth.final_image) / n;
        }
    }

    /// One configuration of the method.
    fn method(
        &mut self,
        truth: &Truth,
        rays: u32,
        res: TraceResolution,
        filter: FarFilter,
        ao: bool,
    ) -> Row {
        *self.gi() = TracedGi {
            rays_per_pixel: rays,
            trace_resolution: res,
            filter,
            hbao: HbaoSettings {
                strength: if ao { 1.0 } else { 0.0 },
                ..default()
            },
            ..default()
        };
        if filter == FarFilter::Spatiotemporal {
            // A fresh history (the previous configuration's is not this one's), converged.
            self.reset_history();
            for _ in 0..CONVERGE_FRAMES {
                self.app.update();
            }
        }
        let (pass_ms, frame_ms) = self.time(&PASSES, |_| {});
        let mut row = Row {
            kind: "method",
            rays,
            resolution: res,
            filter,
            ao,
            total_ms: total(&pass_ms),
            pass_ms,
            gi_frame_ms: frame_ms - self.baseline_frame_ms,
            cost_ms: None,
            relative_rmse: 0.0,
            mean_relative_error: 0.0,
            psnr: 0.0,
            ssim: 0.0,
            pareto: false,
        };
        self.errors(truth, &mut row);
        row.cost_ms = cost(&row, self.cpu_adapter);
        row
    }

    /// Brute force: the method's far trace at full resolution, unfiltered, without AO, with
    /// `rays` rays per pixel.
    /// Starts the view's temporal history over on the next frame ([`ResetGiHistory`]).
    fn reset_history(&mut self) {
        self.app
            .world_mut()
            .entity_mut(self.camera)
            .insert(ResetGiHistory);
    }

    /// The default settings' error `frames` frames after a reset, for each of
    /// [`CONVERGENCE_AT`]: (frames, relative RMSE of the indirect irradiance).
    fn convergence(&mut self, truth: &Truth) -> Vec<(u32, f64)> {
        CONVERGENCE_AT
            .iter()
            .map(|&frames| {
                *self.gi() = TracedGi::default();
                self.reset_history();
                // The capture renders the frame it asks for: frames − 1 before it.
                self.gi().debug_view = DebugView::IndirectIrradiance;
                for _ in 1..frames {
                    self.app.update();
                }
                let irradiance = self.capture(DebugView::IndirectIrradiance);
                (frames, relative_rmse(&irradiance, &truth.irradiance))
            })
            .collect()
    }

    fn brute_force(&mut self, truth: &Truth, rays: u32) -> Row {
        let mut row = self.method(truth, rays, TraceResolution::Full, FarFilter::None, false);
        row.kind = "brute force";
        row
    }
}

/// The time axis: timestamps on a GPU; on a CPU adapter (its timestamps land where it
/// synchronises) what GI adds to a drained frame, none where that is below the noise (≤ 0).
fn cost(row: &Row, cpu_adapter: bool) -> Option<f64> {
    if cpu_adapter {
        (row.gi_frame_ms > 0.0).then_some(row.gi_frame_ms)
    } else {
        row.total_ms
    }
}

fn total(pass_ms: &[Option<f64>]) -> Option<f64> {
    let measured: Vec<f64> = pass_ms.iter().flatten().copied().collect();
    (!measured.is_empty()).then(|| measured.iter().sum())
}

/// A progress bar on stderr: `what`, the bar, `done/of unit`, elapsed and remaining time.
fn progress_bar(what: &str, of: u64, unit: &str) -> ProgressBar {
    let style = ProgressStyle::with_template(&format!(
        "{{prefix:>10}} [{{bar:30}}] {{pos}}/{{len}} {unit} ({{elapsed}}, ~{{eta}} left)"
    ))
    .expect("a valid progress template")
    .progress_chars("#>.");
    ProgressBar::new(of)
        .with_style(style)
        .with_prefix(what.to_owned())
}

fn main() {
    let args = Args::parse();
    let name = args.scene_name();
    let out = args.out.clone();
    let quick = args.quick;
    if args.replot {
        replot(&out, &name);
        return;
    }
    std::fs::create_dir_all(&out).expect("output folder");
    let mut bench = Bench::new(args);
    let adapter = bench
        .app
        .sub_app(bevy::render::RenderApp)
        .world()
        .resource::<bevy::render::renderer::RenderAdapterInfo>()
        .name
        .clone();
    if !bench.has_timestamps {
        eprintln!(
            "the adapter ({adapter}) gives no GPU timestamps: GPU times are not reported \
             (CPU time is not a stand-in)"
        );
    }
    let started = Instant::now();
    let truth = bench.reference();
    let convergence = bench.convergence(&truth);
    eprintln!("convergence of the default after a reset (frames: relative RMSE): {convergence:?}");

    let rays: &[u32] = if quick {
        &[1, 4]
    } else {
        &[1, 2, 4, 8, 16, 32]
    };
    let resolutions: &[TraceResolution] = if quick {
        &[TraceResolution::Half]
    } else {
        &[
            TraceResolution::Full,
            TraceResolution::Half,
            TraceResolution::Quarter,
        ]
    };
    let mut configs = Vec::new();
    for &r in rays {
        for &res in resolutions {
            for filter in [
                FarFilter::None,
                FarFilter::MipBlur,
                FarFilter::Spatiotemporal,
            ] {
                for ao in [false, true] {
                    configs.push((r, res, filter, ao));
                }
            }
        }
    }
    let mut rows = Vec::new();
    let bar = progress_bar("method", configs.len() as u64, "configurations");
    for &(r, res, filter, ao) in bar.wrap_iter(configs.iter()) {
        rows.push(bench.method(&truth, r, res, filter, ao));
    }
    bar.finish();

    // Brute force: double the rays until as accurate as the default settings (or the most rays
    // a frame may trace).
    let default_error = rows
        .iter()
        .find(|r| r.is_default())
        .map_or(rows[0].relative_rmse, |r| r.relative_rmse);
    let mut rays = 1u32;
    let bar = progress_bar(
        "brute",
        u64::from(TracedGi::MAX_RAYS_PER_PIXEL.ilog2() + 1),
        "ray counts (at most)",
    );
    loop {
        let row = bench.brute_force(&truth, rays);
        bar.inc(1);
        let reached = row.relative_rmse <= default_error;
        rows.push(row);
        if reached || rays >= TracedGi::MAX_RAYS_PER_PIXEL {
            break;
        }
        rays *= 2;
    }
    bar.finish();

    let header = format!(
        "{}×{} pixels, reference {} paths per pixel (one bounce), adapter {adapter}; medians of {} \
         frames after {} warm-up frames. Error of the linear indirect irradiance against the \
         reference (mean of {ERROR_FRAMES} frames); PSNR and SSIM of the final image (Reinhard + sRGB). ★ = on the Pareto front. \
         Time axis: {}. The default's relative RMSE at frames {} after a reset: {}.",
        bench.args.size.x,
        bench.args.size.y,
        bench.args.reference_samples,
        bench.args.frames,
        bench.args.warmup,
        if bench.cpu_adapter {
            CPU_TIME_AXIS
        } else {
            "the sum of the GI passes' GPU timestamps"
        },
        CONVERGENCE_AT.map(|f| f.to_string()).join(", "),
        convergence
            .iter()
            .map(|(_, e)| format!("{e:.3}"))
            .collect::<Vec<_>>()
            .join(", "),
    );
    eprintln!(
        "{} configurations in {:.0} s",
        rows.len(),
        started.elapsed().as_secs_f64()
    );
    report(&out, &name, &header, rows);
}

/// How the time axis is measured on a CPU adapter (also how `--replot` recognises one).
const CPU_TIME_AXIS: &str = "a CPU adapter, whose timestamps land where it synchronises: what GI \
     adds to the wall time of a frame with the GPU drained (median, minus the same with GI off; \
     below the noise, ≤ 0, left off the chart)";

/// The Pareto front, the speedup, and the CSV, Markdown table and chart.
fn report(out: &std::path::Path, name: &str, header: &str, mut rows: Vec<Row>) {
    let default_error = rows
        .iter()
        .find(|r| r.is_default())
        .map_or(rows[0].relative_rmse, |r| r.relative_rmse);
    let points: Vec<ChartPoint> = rows
        .iter()
        .map(|r| ChartPoint {
            ms: r.cost_ms.unwrap_or(0.0),
            error: r.relative_rmse,
            brute_force: r.kind == "brute force",
        })
        .collect();
    for i in pareto_front(&points) {
        rows[i].pareto = true;
    }
    let summary = speedup_summary(&rows, default_error);
    write_csv(&out.join(format!("{name}.csv")), name, &rows);
    write_markdown(
        &out.join(format!("{name}.md")),
        name,
        header,
        &rows,
        &summary,
    );
    let size = header
        .split(' ')
        .next()
        .unwrap_or_default()
        .replace('×', "x");
    let title = format!("{name} {size}: indirect irradiance error vs GI time");
    if let Err(e) = write_chart(&out.join(format!("{name}.png")), &title, &points) {
        eprintln!("could not write the chart: {e}");
    }
    eprintln!("{summary}\nwrote {}/{name}.csv, .md, .png", out.display());
}

/// `--replot`: the rows of a CSV this tool wrote, and the header of its Markdown table.
fn replot(out: &std::path::Path, name: &str) {
    let csv = std::fs::read_to_string(out.join(format!("{name}.csv"))).expect("the CSV");
    let md = std::fs::read_to_string(out.join(format!("{name}.md"))).unwrap_or_default();
    let header = md.lines().nth(2).unwrap_or_default().to_string();
    let cpu_adapter = header.contains("CPU adapter");
    let resolution = |v: &str| match v {
        "Full" => TraceResolution::Full,
        "Quarter" => TraceResolution::Quarter,
        _ => TraceResolution::Half,
    };
    let number = |v: &str| v.parse::<f64>().ok();
    let rows = csv
        .lines()
        .skip(1)
        .filter_map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            (f.len() >= 17).then(|| {
                let mut row = Row {
                    kind: if f[1] == "brute force" {
                        "brute force"
                    } else {
                        "method"
                    },
                    rays: f[2].parse().unwrap_or(1),
                    resolution: resolution(f[3]),
                    filter: match f[4] {
                        "None" => FarFilter::None,
                        "Spatiotemporal" => FarFilter::Spatiotemporal,
                        _ => FarFilter::MipBlur,
                    },
                    ao: f[5] == "true",
                    pass_ms: f[6..10].iter().map(|v| number(v)).collect(),
                    total_ms: number(f[10]),
                    gi_frame_ms: number(f[11]).unwrap_or(0.0),
                    cost_ms: None,
                    relative_rmse: number(f[12]).unwrap_or(0.0),
                    mean_relative_error: number(f[13]).unwrap_or(0.0),
                    psnr: number(f[14]).unwrap_or(0.0),
                    ssim: number(f[15]).unwrap_or(0.0),
                    pareto: false,
                };
                row.cost_ms = cost(&row, cpu_adapter);
                row
            })
        })
        .collect();
    report(out, name, &header, rows);
}

/// The default settings' speedup over brute force at equal error: brute force's time at the
/// default's error, interpolated log-log between the two doublings that bracket it.
fn speedup_summary(rows: &[Row], default_error: f64) -> String {
    let Some(default) = rows.iter().find(|r| r.is_default()) else {
        return "the default configuration was not measured".into();
    };
    // Brute-force points whose time is below the noise cannot place the crossing.
    let brute: Vec<&Row> = rows
        .iter()
        .filter(|r| r.kind == "brute force" && r.cost_ms.is_some())
        .collect();
    let (Some(default_ms), Some(last)) = (default.cost_ms, brute.last()) else {
        return "no times for the default or brute force: no speedup".into();
    };
    if last.relative_rmse > default_error {
        return format!(
            "brute force did not reach the default's error ({default_error:.4}) by {} rays per \
             pixel ({:.4}, {:.2} ms): speedup > {:.1}×",
            last.rays,
            last.relative_rmse,
            last.cost_ms.unwrap_or(0.0),
            last.cost_ms.unwrap_or(0.0) / default_ms
        );
    }
    let equal_ms = match brute.iter().rposition(|r| r.relative_rmse > default_error) {
        Some(i) => {
            let (a, b) = (brute[i], brute[i + 1]);
            let (ea, eb) = (a.relative_rmse.ln(), b.relative_rmse.ln());
            let t = (default_error.ln() - ea) / (eb - ea);
            let (ta, tb) = (a.cost_ms.unwrap_or(1.0).ln(), b.cost_ms.unwrap_or(1.0).ln());
            (ta + t * (tb - ta)).exp()
        }
        None => brute[0].cost_ms.unwrap_or(0.0),
    };
    format!(
        "default ({}) error {default_error:.4} in {default_ms:.3} ms; brute force reaches it in \
         {equal_ms:.3} ms: speedup {:.1}× at equal error",
        default.label(),
        equal_ms / default_ms
    )
}

fn ms(v: Option<f64>) -> String {
    v.map_or("n/a".into(), |v| format!("{v:.4}"))
}

fn write_csv(path: &std::path::Path, scene: &str, rows: &[Row]) {
    let mut s = String::from(
        "scene,kind,rays_per_pixel,trace_resolution,filter,ao,hbao_ms,far_trace_ms,far_filter_ms,\
         composite_ms,timestamp_total_ms,gi_frame_ms,relative_rmse,mean_relative_error,psnr_db,ssim,\
         pareto\n",
    );
    for r in rows {
        let passes: Vec<String> = r.pass_ms.iter().map(|v| ms(*v)).collect();
        let _ = writeln!(
            s,
            "{scene},{},{},{:?},{:?},{},{},{},{:.4},{:.5},{:.5},{:.3},{:.4},{}",
            r.kind,
            r.rays,
            r.resolution,
            r.filter,
            r.ao,
            passes.join(","),
            ms(r.total_ms),
            r.gi_frame_ms,
            r.relative_rmse,
            r.mean_relative_error,
            r.psnr,
            r.ssim,
            r.pareto
        );
    }
    std::fs::write(path, s).expect("write the CSV");
}

fn write_markdown(path: &std::path::Path, scene: &str, header: &str, rows: &[Row], summary: &str) {
    let mut s = format!(
        "# Accuracy vs time: {scene}\n\n{header}\n\n{summary}\n\n\
         | kind | rays/px | trace | filter | AO | GPU ms (timestamps) | GI ms per drained frame | rel. RMSE | mean rel. error | PSNR dB | SSIM | |\n\
         |---|---:|---|---|---|---:|---:|---:|---:|---:|---:|---|\n"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:?} | {:?} | {} | {} | {:.3} | {:.4} | {:.4} | {:.2} | {:.4} | {} |",
            r.kind,
            r.rays,
            r.resolution,
            r.filter,
            if r.ao { "on" } else { "off" },
            ms(r.total_ms),
            r.gi_frame_ms,
            r.relative_rmse,
            r.mean_relative_error,
            r.psnr,
            r.ssim,
            match (r.pareto, r.is_default()) {
                (true, true) => "★ default",
                (true, false) => "★",
                (false, true) => "default",
                _ => "",
            }
        );
    }
    std::fs::write(path, s).expect("write the Markdown table");
}
