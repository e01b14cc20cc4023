//! Error of an image against a reference: what the accuracy benchmark reports and the tests
//! assert. Linear metrics compare irradiance as stored (exposed, unmultiplied by albedo);
//! PSNR and SSIM compare final images after [`tonemap`].

use bevy::math::Vec3;

/// Rec. 709 luminance: what the reference's standard error and SSIM weigh (`luminance` in
/// `shaders/render/bindings.wgsl` is the same).
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// An image of linear RGB values, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearImage {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width × height` pixels.
    pub pixels: Vec<Vec3>,
}

impl LinearImage {
    /// An image from RGBA pixels (alpha dropped).
    pub fn from_rgba(width: u32, height: u32, pixels: &[[f32; 4]]) -> Self {
        Self {
            width,
            height,
            pixels: pixels.iter().map(|p| Vec3::new(p[0], p[1], p[2])).collect(),
        }
    }
}

/// Relative RMSE: √(Σ |test − reference|² / Σ |reference|²) over all pixels and channels.
///
/// A ratio of sums, not a mean of per-pixel ratios, so that dark pixels (whose relative error is
/// unbounded) do not dominate; pixels where both are 0 (sky) contribute nothing.
pub fn relative_rmse(test: &LinearImage, reference: &LinearImage) -> f64 {
    let (mut error, mut norm) = (0.0f64, 0.0f64);
    for (t, r) in test.pixels.iter().zip(&reference.pixels) {
        error += (*t - *r).as_dvec3().length_squared();
        norm += r.as_dvec3().length_squared();
    }
    (error / norm.max(f64::MIN_POSITIVE)).sqrt()
}

/// Mean relative error: Σ |test − reference| / Σ |reference| over all pixels and channels (the
/// relative mean absolute error, a ratio of sums for the same reason as [`relative_rmse`]).
pub fn mean_relative_error(test: &LinearImage, reference: &LinearImage) -> f64 {
    let (mut error, mut norm) = (0.0f64, 0.0f64);
    for (t, r) in test.pixels.iter().zip(&reference.pixels) {
        let d = (*t - *r).abs().as_dvec3();
        error += d.x + d.y + d.z;
        let r = r.abs().as_dvec3();
        norm += r.x + r.y + r.z;
    }
    error / norm.max(f64::MIN_POSITIVE)
}

/// Linear HDR → display values in [0, 1]: Reinhard per channel (x / (1 + x)), then the sRGB
/// transfer function. A fixed, simple operator applied alike to the method and the reference.
pub fn tonemap(linear: Vec3) -> Vec3 {
    let encode = |c: f32| {
        let c = if c.is_finite() { c.max(0.0) } else { 0.0 };
        let x = c / (1.0 + c);
        if x <= 0.003_130_8 {
            12.92 * x
        } else {
            1.055 * x.powf(1.0 / 2.4) - 0.055
        }
    };
    Vec3::new(encode(linear.x), encode(linear.y), encode(linear.z))
}

/// [`tonemap`] of every pixel.
pub fn tonemapped(image: &LinearImage) -> LinearImage {
    LinearImage {
        pixels: image.pixels.iter().map(|p| tonemap(*p)).collect(),
        ..*image
    }
}

/// Peak signal-to-noise ratio in dB of two display images (values in [0, 1]); infinite when
/// they are equal.
pub fn psnr(test: &LinearImage, reference: &LinearImage) -> f64 {
    let n = (test.pixels.len() * 3).max(1) as f64;
    let mse: f64 = test
        .pixels
        .iter()
        .zip(&reference.pixels)
        .map(|(t, r)| (*t - *r).as_dvec3().length_squared())
        .sum::<f64>()
        / n;
    10.0 * (1.0 / mse).log10()
}

/// Structural similarity (Wang et al. 2004) of two display images' luminance: 11 × 11 Gaussian
/// windows (σ = 1.5), C1 = 0.01², C2 = 0.03², averaged over the image. 1 means identical.
pub fn ssim(test: &LinearImage, reference: &LinearImage) -> f64 {
    let (w, h) = (test.width as usize, test.height as usize);
    let luma = |img: &LinearImage| -> Vec<f64> {
        img.pixels.iter().map(|p| luminance(*p) as f64).collect()
    };
    let (x, y) = (luma(test), luma(reference));
    let product =
        |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(a, b)| a * b).collect() };
    let blur = |v: &[f64]| gaussian_blur(v, w, h);
    let (mx, my) = (blur(&x), blur(&y));
    let (sxx, syy, sxy) = (
        blur(&product(&x, &x)),
        blur(&product(&y, &y)),
        blur(&product(&x, &y)),
    );
    const C1: f64 = 0.01 * 0.01;
    const C2: f64 = 0.03 * 0.03;
    let mut total = 0.0;
    for i in 0..w * h {
        let (vx, vy, cov) = (
            sxx[i] - mx[i] * mx[i],
            syy[i] - my[i] * my[i],
            sxy[i] - mx[i] * my[i],
        );
        total += ((2.0 * mx[i] * my[i] + C1) * (2.0 * cov + C2))
            / ((mx[i] * mx[i] + my[i] * my[i] + C1) * (vx + vy + C2));
    }
    total / (w * h).max(1) as f64
}

/// Separable 11-tap Gaussian (σ = 1.5), weights renormalised at the borders.
fn gaussian_blur(v: &[f64], w: usize, h: usize) -> Vec<f64> {
    let weights: Vec<f64> = (-5i32..=5)
        .map(|i| (-(i * i) as f64 / (2.0 * 1.5 * 1.5)).exp())
        .collect();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; src.len()];
        for y in 0..h {
            for x in 0..w {
                let (mut sum, mut norm) = (0.0, 0.0);
                for (k, weight) in weights.iter().enumerate() {
                    let o = k as i64 - 5;
                    let (sx, sy) = if horizontal {
                        (x as i64 + o, y as i64)
                    } else {
                        (x as i64, y as i64 + o)
                    };
                    if sx >= 0 && sy >= 0 && (sx as usize) < w && (sy as usize) < h {
                        sum += weight * src[sy as usize * w + sx as usize];
                        norm += weight;
                    }
                }
                out[y * w + x] = sum / norm;
            }
        }
        out
    };
    pass(&pass(v, true), false)
}

/// The least-squares line through `points` (x, y): its slope and its value at x = 0.
pub fn least_squares_line(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    let slope = sxy / sxx;
    (slope, my - slope * mx)
}

/// Least-squares slope of log(y) against log(x): −0.5 for an error falling as 1/√N.
pub fn log_log_slope(points: &[(f64, f64)]) -> f64 {
    let logs: Vec<(f64, f64)> = points.iter().map(|(x, y)| (x.ln(), y.ln())).collect();
    least_squares_line(&logs).0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(values: &[f32]) -> LinearImage {
        LinearImage {
            width: values.len() as u32,
            height: 1,
            pixels: values.iter().map(|v| Vec3::splat(*v)).collect(),
        }
    }

    #[test]
    fn metrics_of_known_images() {
        let r = image(&[1.0, 1.0, 0.0, 2.0]);
        let t = image(&[1.5, 0.5, 0.0, 2.0]);
        // Σ d² = 3 · (0.25 + 0.25), Σ r² = 3 · 6.
        assert!((relative_rmse(&t, &r) - (0.5f64 / 6.0).sqrt()).abs() < 1e-9);
        assert!((mean_relative_error(&t, &r) - 1.0 / 4.0).abs() < 1e-9);
        assert_eq!(relative_rmse(&r, &r), 0.0);
        assert!(psnr(&r, &r).is_infinite());
        assert!((ssim(&r, &r) - 1.0).abs() < 1e-12);
        assert!(ssim(&t, &r) < 1.0);
        assert!((tonemap(Vec3::ONE).x - 0.735_356_7).abs() < 1e-5);
        let slope = log_log_slope(&[(1.0, 1.0), (4.0, 0.5), (16.0, 0.25)]);
        assert!((slope + 0.5).abs() < 1e-12);
    }
}
