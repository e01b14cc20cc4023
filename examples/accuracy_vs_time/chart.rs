//! The accuracy-vs-time chart (log-log), drawn by `plotters` into a pixel buffer and written as
//! PNG by `image`; its text uses the font Bevy already ships (`bevy::text::DEFAULT_FONT_DATA`),
//! so the chart looks the same on every machine and needs no system fonts.

use std::{error::Error, path::Path};

use plotters::{
    coord::combinators::{LogCoord, WithKeyPoints},
    prelude::*,
};

/// One plotted configuration.
pub struct ChartPoint {
    /// GPU milliseconds per frame (x axis).
    pub ms: f64,
    /// Relative RMSE against the reference (y axis).
    pub error: f64,
    /// Whether this point belongs to the brute-force baseline series.
    pub brute_force: bool,
}

impl ChartPoint {
    /// Whether the point can be placed on a log-log chart.
    fn plottable(&self) -> bool {
        self.ms.is_finite() && self.error.is_finite() && self.ms > 0.0 && self.error > 0.0
    }
}

/// Indices of `points` (among those with brute_force == false) on the Pareto front, sorted by ms.
///
/// Points that cannot be plotted (non-finite, or `ms`/`error` <= 0) are ignored.
/// Exact duplicates of a front point are all kept.
pub fn pareto_front(points: &[ChartPoint]) -> Vec<usize> {
    let candidates: Vec<usize> = (0..points.len())
        .filter(|&i| !points[i].brute_force && points[i].plottable())
        .collect();
    let dominated = |p: &ChartPoint| {
        candidates.iter().any(|&j| {
            let q = &points[j];
            q.ms <= p.ms && q.error <= p.error && (q.ms < p.ms || q.error < p.error)
        })
    };
    let mut front: Vec<usize> = candidates
        .iter()
        .copied()
        .filter(|&i| !dominated(&points[i]))
        .collect();
    front.sort_by(|&a, &b| points[a].ms.total_cmp(&points[b].ms));
    front
}

const SIZE: (u32, u32) = (900, 600);
/// The font family the chart's text asks for; registered once as Bevy's embedded font.
const FONT: &str = "sans-serif";
const GREY: RGBColor = RGBColor(150, 150, 150);
const PARETO: RGBColor = RGBColor(215, 30, 30);
const BRUTE: RGBColor = RGBColor(30, 80, 220);

/// Draws the chart and writes it as PNG: every configuration in grey, the Pareto front in red,
/// the brute-force series in blue.
///
/// Points with non-finite values or `ms`/`error` <= 0 are skipped; if none is left, empty axes
/// spanning 0.1..10 are drawn.
pub fn write_chart(path: &Path, title: &str, points: &[ChartPoint]) -> Result<(), Box<dyn Error>> {
    // Registering again replaces the same font: harmless when several charts are written.
    plotters::style::register_font(FONT, FontStyle::Normal, bevy::text::DEFAULT_FONT_DATA)
        .map_err(|_| "Bevy's embedded font is not a valid TrueType font")?;
    let mut pixels = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        let valid: Vec<&ChartPoint> = points.iter().filter(|p| p.plottable()).collect();
        let x = log_range(valid.iter().map(|p| p.ms));
        let y = log_range(valid.iter().map(|p| p.error));
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 20))
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(log_axis(x), log_axis(y))?;
        chart
            .configure_mesh()
            .x_desc("GI ms per frame")
            .y_desc("relative RMSE")
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_label(*v))
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()?;

        let front = pareto_front(points);
        let at = |p: &ChartPoint| (p.ms, p.error);
        let others = points
            .iter()
            .enumerate()
            .filter(|(i, p)| p.plottable() && !p.brute_force && !front.contains(i));
        chart
            .draw_series(others.map(|(_, p)| Circle::new(at(p), 4, GREY.stroke_width(1))))?
            .label("configurations")
            .legend(|c| Circle::new(c, 4, GREY.stroke_width(1)));
        let front_points = || front.iter().map(|&i| at(&points[i]));
        chart
            .draw_series(LineSeries::new(front_points(), PARETO.stroke_width(2)))?
            .label("Pareto front")
            .legend(|c| Circle::new(c, 5, PARETO.stroke_width(2)));
        chart.draw_series(front_points().map(|c| Circle::new(c, 5, PARETO.stroke_width(2))))?;
        let mut brute: Vec<&ChartPoint> = valid.into_iter().filter(|p| p.brute_force).collect();
        brute.sort_by(|a, b| a.ms.total_cmp(&b.ms));
        let square =
            |(x, y): (i32, i32)| Rectangle::new([(x - 4, y - 4), (x + 4, y + 4)], BRUTE.filled());
        chart
            .draw_series(LineSeries::new(
                brute.iter().map(|p| at(p)),
                BRUTE.stroke_width(2),
            ))?
            .label("brute force")
            .legend(square);
        chart.draw_series(brute.iter().map(|p| {
            EmptyElement::at(at(p)) + Rectangle::new([(-4, -4), (4, 4)], BRUTE.filled())
        }))?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 15))
            .background_style(WHITE.mix(0.9))
            .border_style(RGBColor(60, 60, 60))
            .draw()?;
        root.present()?;
    }
    let image = image::RgbImage::from_raw(SIZE.0, SIZE.1, pixels).ok_or("chart buffer size")?;
    image.save_with_format(path, image::ImageFormat::Png)?;
    Ok(())
}

/// A log axis over `range`, labelled at 1, 2 and 5 × 10ⁿ (only at 10ⁿ over more than 3.5
/// decades), with a light grid line at every m × 10ⁿ.
fn log_axis(range: std::ops::Range<f64>) -> WithKeyPoints<LogCoord<f64>> {
    let decades = range.end.log10() - range.start.log10();
    let labelled: &[u32] = if decades <= 3.5 { &[1, 2, 5] } else { &[1] };
    let ticks = |m: &[u32]| {
        let exponents = range.start.log10().floor() as i32..=range.end.log10().floor() as i32;
        exponents
            .flat_map(|e| m.iter().map(move |&m| f64::from(m) * 10f64.powi(e)))
            .filter(|v| range.contains(v))
            .collect::<Vec<_>>()
    };
    let (bold, light) = (ticks(labelled), ticks(&[1, 2, 3, 4, 5, 6, 7, 8, 9]));
    range
        .log_scale()
        .with_key_points(bold)
        .with_light_points(light)
}

/// A tick's value as short as it can be said: "0.05", "2", "300".
fn tick_label(value: f64) -> String {
    format!("{:.*}", (-value.log10().floor()).max(0.0) as usize, value)
}

/// The range of positive values on a log axis, widened to at least one decade and padded by 6%
/// of its decades on each side; 0.1..10 (padded) when there are none.
fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v.log10()), hi.max(v.log10()))
    });
    let (lo, hi) = if lo > hi {
        (-1.0, 1.0)
    } else if hi - lo < 1.0 {
        let c = 0.5 * (lo + hi);
        (c - 0.5, c + 0.5)
    } else {
        (lo, hi)
    };
    let pad = 0.06 * (hi - lo);
    10f64.powf(lo - pad)..10f64.powf(hi + pad)
}
