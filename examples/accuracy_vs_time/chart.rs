//! Accuracy-vs-time scatter chart (log-log) written as a PNG, with a tiny
//! built-in bitmap font so no font files or extra crates are needed.

use image::{ImageFormat, Rgb, RgbImage};
use std::path::Path;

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

const WIDTH: u32 = 900;
const HEIGHT: u32 = 600;
/// Plot area in pixels: left, right, top, bottom.
const LEFT: i32 = 110;
const RIGHT: i32 = 875;
const TOP: i32 = 70;
const BOTTOM: i32 = 515;
/// Font scale factor, glyph advance and glyph height in pixels.
const SCALE: i32 = 2;
const ADVANCE: i32 = 6 * SCALE;
const GLYPH_H: i32 = 7 * SCALE;

const BLACK: Rgb<u8> = Rgb([0, 0, 0]);
const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
const FRAME: Rgb<u8> = Rgb([60, 60, 60]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);
const GREY: Rgb<u8> = Rgb([150, 150, 150]);
const RED: Rgb<u8> = Rgb([215, 30, 30]);
const BLUE: Rgb<u8> = Rgb([30, 80, 220]);

/// Draws the chart and writes it as PNG.
///
/// Points with non-finite values or `ms`/`error` <= 0 are skipped; if none is
/// left, empty axes spanning 0.1..10 are drawn.
pub fn write_chart(
    path: &Path,
    title: &str,
    points: &[ChartPoint],
) -> Result<(), image::ImageError> {
    let mut img = RgbImage::from_pixel(WIDTH, HEIGHT, WHITE);
    let valid: Vec<&ChartPoint> = points.iter().filter(|p| p.plottable()).collect();
    let (x_lo, x_hi) = log_range(valid.iter().map(|p| p.ms));
    let (y_lo, y_hi) = log_range(valid.iter().map(|p| p.error));
    let to_px = |p: &ChartPoint| {
        let fx = (p.ms.log10() - x_lo) / (x_hi - x_lo);
        let fy = (p.error.log10() - y_lo) / (y_hi - y_lo);
        let x = LEFT as f64 + fx * f64::from(RIGHT - LEFT);
        let y = BOTTOM as f64 - fy * f64::from(BOTTOM - TOP);
        (x.round() as i32, y.round() as i32)
    };
    draw_axis(&mut img, x_lo, x_hi, true);
    draw_axis(&mut img, y_lo, y_hi, false);

    let front = pareto_front(points);
    let mut brute: Vec<&ChartPoint> = valid.iter().copied().filter(|p| p.brute_force).collect();
    brute.sort_by(|a, b| a.ms.total_cmp(&b.ms));
    for (i, p) in points.iter().enumerate() {
        if p.plottable() && !p.brute_force && !front.contains(&i) {
            marker(&mut img, to_px(p), 4, GREY, false);
        }
    }
    polyline(&mut img, brute.iter().map(|p| to_px(p)), BLUE);
    for p in &brute {
        marker(&mut img, to_px(p), 4, BLUE, true);
    }
    polyline(&mut img, front.iter().map(|&i| to_px(&points[i])), RED);
    for &i in &front {
        marker(&mut img, to_px(&points[i]), 5, RED, false);
    }

    // Frame, titles and legend on top of everything.
    fill_rect(&mut img, LEFT, TOP, RIGHT - LEFT + 1, 1, FRAME);
    fill_rect(&mut img, LEFT, BOTTOM, RIGHT - LEFT + 1, 1, FRAME);
    fill_rect(&mut img, LEFT, TOP, 1, BOTTOM - TOP + 1, FRAME);
    fill_rect(&mut img, RIGHT, TOP, 1, BOTTOM - TOP + 1, FRAME);
    let center = WIDTH as i32 / 2;
    text(&mut img, center - text_width(title) / 2, 12, title, false);
    let x_title = "GI ms per frame";
    let y_title = "relative RMSE";
    let mid_x = (LEFT + RIGHT) / 2;
    text(
        &mut img,
        mid_x - text_width(x_title) / 2,
        BOTTOM + 45,
        x_title,
        false,
    );
    let mid_y = (TOP + BOTTOM) / 2;
    text(&mut img, 8, mid_y + text_width(y_title) / 2, y_title, true);
    let legend = [
        ("configurations", GREY, false),
        ("Pareto front", RED, false),
        ("brute force", BLUE, true),
    ];
    let item_w = |s: &str| 18 + text_width(s) + 30;
    let total: i32 = legend.iter().map(|(s, _, _)| item_w(s)).sum::<i32>() - 30;
    let mut x = center - total / 2;
    for (label, color, square) in legend {
        marker(&mut img, (x + 5, 46), 5, color, square);
        text(&mut img, x + 18, 40, label, false);
        x += item_w(label);
    }
    img.save_with_format(path, ImageFormat::Png)
}

/// Log10 range of positive values, widened to at least one decade and padded;
/// 0.1..10 (plus padding) when there are none.
fn log_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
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
    (lo - pad, hi + pad)
}

/// Draws tick marks, grid lines and tick labels for one log10 axis range.
///
/// Every m×10^e (m = 1..9) gets a tick; labels go to decades, and to 2× and
/// 5× when the range is under ~3.5 decades, skipping any label that would
/// overlap one already placed.
fn draw_axis(img: &mut RgbImage, lo: f64, hi: f64, horizontal: bool) {
    let span = hi - lo;
    let mut ticks = Vec::new();
    for e in lo.floor() as i32..=hi.floor() as i32 {
        for m in 1..=9u32 {
            let v = f64::from(m).log10() + f64::from(e);
            if (lo..=hi).contains(&v) {
                let rank = match m {
                    1 => 0,
                    2 | 5 => 1,
                    _ => 2,
                };
                ticks.push((rank, v, m, e));
            }
        }
    }
    let max_rank = if span <= 3.5 { 1 } else { 0 };
    ticks.sort_by_key(|t| t.0);
    let mut placed: Vec<(i32, i32)> = Vec::new();
    for (rank, v, m, e) in ticks {
        let f = (v - lo) / span;
        let pos = if horizontal {
            LEFT + (f * f64::from(RIGHT - LEFT)).round() as i32
        } else {
            BOTTOM - (f * f64::from(BOTTOM - TOP)).round() as i32
        };
        let label = tick_label(m, e);
        let w = text_width(&label);
        let extent = if horizontal {
            (pos - w / 2 - 5, pos + w / 2 + 5)
        } else {
            (pos - GLYPH_H / 2 - 3, pos + GLYPH_H / 2 + 3)
        };
        let free = !placed.iter().any(|&(a, b)| extent.0 < b && a < extent.1);
        let labelled = rank <= max_rank && free;
        let len = if labelled { 7 } else { 4 };
        if horizontal {
            fill_rect(img, pos, BOTTOM, 1, len, FRAME);
        } else {
            fill_rect(img, LEFT - len + 1, pos, len, 1, FRAME);
        }
        if labelled {
            placed.push(extent);
            if horizontal {
                fill_rect(img, pos, TOP + 1, 1, BOTTOM - TOP - 1, GRID);
                text(img, pos - w / 2, BOTTOM + 12, &label, false);
            } else {
                fill_rect(img, LEFT + 1, pos, RIGHT - LEFT - 1, 1, GRID);
                text(img, LEFT - 10 - w, pos - GLYPH_H / 2, &label, false);
            }
        }
    }
}

/// Label for m×10^e: plain decimals ("0.05", "20") or "me±e" for extremes.
fn tick_label(m: u32, e: i32) -> String {
    match e {
        -4..=-1 => format!(
            "{:.*}",
            e.unsigned_abs() as usize,
            f64::from(m) * 10f64.powi(e)
        ),
        0..=4 => (u64::from(m) * 10u64.pow(e as u32)).to_string(),
        _ => format!("{m}e{e}"),
    }
}

/// Fills a clipped axis-aligned rectangle.
fn fill_rect(img: &mut RgbImage, x: i32, y: i32, w: i32, h: i32, color: Rgb<u8>) {
    let (x0, x1) = (x.max(0), (x + w).min(img.width() as i32));
    let (y0, y1) = (y.max(0), (y + h).min(img.height() as i32));
    for py in y0..y1 {
        for px in x0..x1 {
            img.put_pixel(px as u32, py as u32, color);
        }
    }
}

/// Filled circle (or square) marker of radius `r` with a white outline.
fn marker(img: &mut RgbImage, (cx, cy): (i32, i32), r: i32, color: Rgb<u8>, square: bool) {
    for (rad, c) in [(r + 1, WHITE), (r, color)] {
        for dy in -rad..=rad {
            for dx in -rad..=rad {
                if square || dx * dx + dy * dy <= rad * rad + rad {
                    fill_rect(img, cx + dx, cy + dy, 1, 1, c);
                }
            }
        }
    }
}

/// Joins consecutive points with 2-pixel-wide Bresenham lines.
fn polyline(img: &mut RgbImage, pts: impl Iterator<Item = (i32, i32)>, color: Rgb<u8>) {
    let mut prev: Option<(i32, i32)> = None;
    for (x1, y1) in pts {
        if let Some((mut x, mut y)) = prev {
            let (dx, dy) = ((x1 - x).abs(), -(y1 - y).abs());
            let (sx, sy) = ((x1 - x).signum(), (y1 - y).signum());
            let mut err = dx + dy;
            loop {
                fill_rect(img, x, y, 2, 2, color);
                if x == x1 && y == y1 {
                    break;
                }
                let e2 = 2 * err;
                if e2 >= dy {
                    err += dy;
                    x += sx;
                }
                if e2 <= dx {
                    err += dx;
                    y += sy;
                }
            }
        }
        prev = Some((x1, y1));
    }
}

/// Pixel width of `s` in the scaled bitmap font.
fn text_width(s: &str) -> i32 {
    (s.chars().count() as i32 * ADVANCE - SCALE).max(0)
}

/// Draws `s` in black with its top-left corner at (x, y), or, when `vertical`, rotated
/// 90° counter-clockwise (reading upwards) starting at its bottom-left (x, y).
fn text(img: &mut RgbImage, x: i32, y: i32, s: &str, vertical: bool) {
    for (i, c) in s.chars().enumerate() {
        for (row, bits) in glyph(c.to_ascii_uppercase()).iter().enumerate() {
            for col in 0..5 {
                if bits >> (4 - col) & 1 == 1 {
                    let u = i as i32 * ADVANCE + col * SCALE;
                    let v = row as i32 * SCALE;
                    let (px, py) = if vertical {
                        (x + v, y - u - SCALE)
                    } else {
                        (x + u, y + v)
                    };
                    fill_rect(img, px, py, SCALE, SCALE, BLACK);
                }
            }
        }
    }
}

/// 5×7 glyph rows (bit 4 = leftmost column); unknown characters become '?'.
fn glyph(c: char) -> [u8; 7] {
    match c {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        ' ' => [0x00; 7],
        'A' => [0x0E, 0x11, 0x11, 0x11, 0x1F, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        _ => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04],
    }
}
