//! The results: rows, the Pareto front, the speedup at equal error, and the CSV, Markdown table
//! and chart (also redrawn from a CSV with `--replot`).

use std::{fmt::Write as _, path::Path};

use bevy_traced_gi::{FarFilter, TraceResolution};

use crate::{
    bench::{Config, Errors},
    chart::{ChartPoint, pareto_front, write_chart},
    timing::{PASSES, Spread, Timing},
};

/// One measured configuration.
#[derive(Clone, Debug)]
pub struct Row {
    pub config: Config,
    pub errors: Errors,
    /// The timing of one frame of its settings (brute force accumulating several frames costs
    /// that many).
    pub timing: Timing,
    pub pareto: bool,
}

impl Row {
    /// What the configuration costs (ms): per frame × frames accumulated.
    pub fn cost(&self) -> Option<Spread> {
        self.timing
            .cost()
            .map(|s| s.scaled(f64::from(self.config.frames())))
    }

    /// The time axis: the cost's median, none where it is below the noise (≤ 0).
    fn axis_ms(&self) -> Option<f64> {
        self.cost().map(|c| c.median).filter(|&m| m > 0.0)
    }
}

/// Where the measured extras (scaling check, denoiser share, flicker, motion, lag) sit in the
/// Markdown file, so that `--replot` keeps them.
const EXTRAS_BEGIN: &str = "<!-- measured in the run -->";
const EXTRAS_END: &str = "<!-- end of what was measured in the run -->";

/// Whether the run's cost scaling check held (printed in its extras).
fn scaling_holds(extras: &str) -> bool {
    extras.contains("Cost scaling check (holds)")
}

/// The Pareto front, the speedup, and the CSV, Markdown table and chart.
pub fn report(out: &Path, name: &str, header: &str, extras: &str, mut rows: Vec<Row>) {
    let points: Vec<ChartPoint> = rows
        .iter()
        .map(|r| ChartPoint {
            ms: r.axis_ms().unwrap_or(0.0),
            error: r.errors.relative_rmse,
            brute_force: r.config.brute_force,
        })
        .collect();
    for i in pareto_front(&points) {
        rows[i].pareto = true;
    }
    let summary = speedup_summary(&rows, scaling_holds(extras));
    write_csv(&out.join(format!("{name}.csv")), name, &rows);
    write_markdown(
        &out.join(format!("{name}.md")),
        name,
        header,
        &summary,
        extras,
        &rows,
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

/// `--replot`: the rows of a CSV this tool wrote, and the header and extras of its Markdown.
pub fn replot(out: &Path, name: &str) {
    let csv = std::fs::read_to_string(out.join(format!("{name}.csv"))).expect("the CSV");
    let md = std::fs::read_to_string(out.join(format!("{name}.md"))).unwrap_or_default();
    let header = md.lines().nth(2).unwrap_or_default().to_string();
    let extras = md
        .split_once(EXTRAS_BEGIN)
        .and_then(|(_, rest)| rest.split_once(EXTRAS_END))
        .map_or(String::new(), |(e, _)| e.trim().to_string());
    let mut lines = csv.lines();
    let columns: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let rows = lines
        .filter_map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let get = |c: &str| {
                columns
                    .iter()
                    .position(|&n| n == c)
                    .and_then(|i| f.get(i).copied())
            };
            let number = |c: &str| get(c).and_then(|v| v.parse::<f64>().ok());
            let config = Config {
                brute_force: get("kind")? == "brute force",
                rays: get("rays_per_pixel")?.parse().ok()?,
                resolution: match get("trace_resolution")? {
                    "Full" => TraceResolution::Full,
                    "Quarter" => TraceResolution::Quarter,
                    _ => TraceResolution::Half,
                },
                filter: match get("filter")? {
                    "None" => FarFilter::None,
                    "Spatiotemporal" => FarFilter::Spatiotemporal,
                    _ => FarFilter::MipBlur,
                },
                firefly_clamp: get("firefly_clamp")? != "off",
                ao: get("ao")? == "true",
                // Results from before the world cache have no column: they were one bounce.
                bounces: match get("bounces") {
                    Some("Multi") => bevy_traced_gi::Bounces::Multi,
                    _ => bevy_traced_gi::Bounces::One,
                },
                // The sweep runs the default budget.
                cache_updates: Config::default_settings().cache_updates,
                settling_updates: Config::default_settings().settling_updates,
            };
            let frames = f64::from(config.frames());
            let rounds = ["cost_min_ms", "cost_median_ms", "cost_max_ms"]
                .iter()
                .filter_map(|c| number(c))
                .map(|v| v / frames)
                .collect();
            Some(Row {
                config,
                errors: Errors {
                    relative_rmse: number("relative_rmse")?,
                    mean_relative_error: number("mean_relative_error")?,
                    psnr: number("psnr_db")?,
                    ssim: number("ssim")?,
                },
                timing: Timing {
                    rounds,
                    pass_ms: PASSES.iter().map(|p| number(&format!("{p}_ms"))).collect(),
                    // The CSV keeps the medians only.
                    pass_readings: Vec::new(),
                },
                pareto: false,
            })
        })
        .collect();
    report(out, name, &header, &extras, rows);
}

/// The default settings' speedup over brute force at equal error: brute force's time at the
/// default's error, interpolated log-log between the two doublings that bracket it. Printed
/// only where the run's costs were checked to grow with the work.
fn speedup_summary(rows: &[Row], scaling_holds: bool) -> String {
    let Some(default) = rows.iter().find(|r| r.config.is_default()) else {
        return "The default configuration was not measured.".into();
    };
    let default_error = default.errors.relative_rmse;
    // Brute-force points whose time is below the noise cannot place the crossing.
    let brute: Vec<&Row> = rows
        .iter()
        .filter(|r| r.config.brute_force && r.axis_ms().is_some())
        .collect();
    let (Some(default_ms), Some(last)) = (default.axis_ms(), brute.last()) else {
        return "No times for the default or brute force: no speedup.".into();
    };
    if !scaling_holds {
        return format!(
            "Speedup withheld: the costs of this run do not grow with rays × pixels (see the \
             scaling check), so a ratio of them would not mean anything. The default's error: \
             {default_error:.4}."
        );
    }
    if last.errors.relative_rmse > default_error {
        let last_ms = last.axis_ms().unwrap_or(0.0);
        return format!(
            "Brute force did not reach the default's error ({default_error:.4}) by {} rays per \
             pixel ({:.4}, {last_ms:.1} ms): speedup > {:.1}× at equal error.",
            last.config.rays,
            last.errors.relative_rmse,
            last_ms / default_ms
        );
    }
    let equal_ms = match brute
        .iter()
        .rposition(|r| r.errors.relative_rmse > default_error)
    {
        Some(i) => {
            let (a, b) = (brute[i], brute[i + 1]);
            let (ea, eb) = (a.errors.relative_rmse.ln(), b.errors.relative_rmse.ln());
            let t = (default_error.ln() - ea) / (eb - ea);
            let (ta, tb) = (
                a.axis_ms().unwrap_or(1.0).ln(),
                b.axis_ms().unwrap_or(1.0).ln(),
            );
            (ta + t * (tb - ta)).exp()
        }
        None => brute[0].axis_ms().unwrap_or(0.0),
    };
    format!(
        "The default ({}) reaches error {default_error:.4} in {default_ms:.2} ms; brute force \
         reaches it in {equal_ms:.1} ms (interpolated between its measured doublings, no \
         extrapolation): speedup {:.1}× at equal error.",
        default.config.label(),
        equal_ms / default_ms
    )
}

fn ms(v: Option<f64>) -> String {
    v.map_or("n/a".into(), |v| format!("{v:.4}"))
}

fn write_csv(path: &Path, scene: &str, rows: &[Row]) {
    let mut s = String::from(
        "scene,kind,rays_per_pixel,frames,trace_resolution,filter,firefly_clamp,ao,bounces,",
    );
    for p in PASSES {
        let _ = write!(s, "{p}_ms,");
    }
    s.push_str(
        "cost_min_ms,cost_median_ms,cost_max_ms,relative_rmse,mean_relative_error,psnr_db,ssim,\
         pareto\n",
    );
    for r in rows {
        let c = &r.config;
        let passes: Vec<String> = r.timing.pass_ms.iter().map(|v| ms(*v)).collect();
        let cost = r.cost();
        let _ = writeln!(
            s,
            "{scene},{},{},{},{:?},{:?},{},{},{:?},{},{},{},{},{:.5},{:.5},{:.4},{:.5},{}",
            c.kind(),
            c.rays,
            c.frames(),
            c.resolution,
            c.filter,
            match c.clamp_label() {
                "" => "n/a",
                l => l,
            },
            c.ao,
            c.bounces,
            passes.join(","),
            ms(cost.map(|c| c.min)),
            ms(cost.map(|c| c.median)),
            ms(cost.map(|c| c.max)),
            r.errors.relative_rmse,
            r.errors.mean_relative_error,
            r.errors.psnr,
            r.errors.ssim,
            r.pareto
        );
    }
    std::fs::write(path, s).expect("write the CSV");
}

fn write_markdown(
    path: &Path,
    scene: &str,
    header: &str,
    summary: &str,
    extras: &str,
    rows: &[Row],
) {
    let mut s = format!(
        "# Accuracy vs time: {scene}\n\n{header}\n\n{summary}\n\n{EXTRAS_BEGIN}\n{extras}\n\
         {EXTRAS_END}\n\n\
         | kind | rays/px | trace | filter | clamp | AO | GPU ms (timestamps) | GI ms: median (min–max) | rel. RMSE | mean rel. error | PSNR dB | SSIM | |\n\
         |---|---:|---|---|---|---|---:|---:|---:|---:|---:|---:|---|\n"
    );
    for r in rows {
        let c = &r.config;
        let timestamps: Vec<f64> = r.timing.pass_ms.iter().flatten().copied().collect();
        let rays = if c.frames() > 1 {
            format!("{} ({} frames)", c.rays, c.frames())
        } else {
            c.rays.to_string()
        };
        let _ = writeln!(
            s,
            "| {} | {rays} | {:?} | {:?} | {} | {} | {} | {} | {:.4} | {:.4} | {:.2} | {:.4} | {} |",
            c.kind(),
            c.resolution,
            c.filter,
            c.clamp_label(),
            if c.ao { "on" } else { "off" },
            if timestamps.is_empty() {
                "n/a".into()
            } else {
                format!("{:.3}", timestamps.iter().sum::<f64>())
            },
            r.cost().map_or("n/a".into(), |c| format!("{c:.2}")),
            r.errors.relative_rmse,
            r.errors.mean_relative_error,
            r.errors.psnr,
            r.errors.ssim,
            match (r.pareto, c.is_default()) {
                (true, true) => "★ default",
                (true, false) => "★",
                (false, true) => "default",
                _ => "",
            }
        );
    }
    std::fs::write(path, s).expect("write the Markdown table");
}

/// [`write_error_map`], saying on stderr where it could not (the measurements go on).
pub fn save_error_map(
    path: &Path,
    truth: &bevy_traced_gi::metrics::LinearImage,
    method: &bevy_traced_gi::metrics::LinearImage,
) {
    if let Err(e) = write_error_map(path, truth, method) {
        eprintln!("could not write {}: {e}", path.display());
    }
}

/// Where the default's error is: the reference's indirect irradiance, the default's, and their
/// difference relative to the reference's mean (its square root: black 0, white ≥ 1), side by
/// side, the irradiance tonemapped as the final images are.
pub fn write_error_map(
    path: &Path,
    truth: &bevy_traced_gi::metrics::LinearImage,
    method: &bevy_traced_gi::metrics::LinearImage,
) -> Result<(), Box<dyn std::error::Error>> {
    use bevy_traced_gi::metrics::tonemap;
    let (w, h) = (truth.width, truth.height);
    let mean = truth
        .pixels
        .iter()
        .map(|p| p.element_sum() / 3.0)
        .sum::<f32>()
        / truth.pixels.len().max(1) as f32;
    let mut image = image::RgbImage::new(w * 3, h);
    let byte = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let (t, m) = (truth.pixels[i], method.pixels[i]);
            let error = ((m - t).abs().element_sum() / 3.0 / mean.max(1e-9)).sqrt();
            for (panel, c) in [tonemap(t), tonemap(m), bevy::math::Vec3::splat(error)]
                .into_iter()
                .enumerate()
            {
                image.put_pixel(
                    panel as u32 * w + x,
                    y,
                    image::Rgb([byte(c.x), byte(c.y), byte(c.z)]),
                );
            }
        }
    }
    image.save_with_format(path, image::ImageFormat::Png)?;
    Ok(())
}
