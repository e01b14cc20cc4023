//! An independent CPU estimate of the reference irradiance at given surface points: the same
//! light transport as `shaders/reference/path_tracer.wgsl` (same lights, materials, units and sky), written
//! again in Rust over the CPU ray queries, with its own random numbers and a different estimator:
//! emissive surfaces count only where cosine-sampled rays hit them (the shader also samples them
//! by area, with MIS). Same expectation, different variance: tests compare the two within their
//! standard errors.
//!
//! The sky is the uniform one (Bevy's ambient light): environment maps are not sampled here.

use bevy::math::{Mat3, Vec3};

pub use crate::metrics::luminance;
use crate::{
    lighting::lights::GpuLight,
    ray_query::{Ray, RayHit},
    scene::SceneBvh,
};

/// What the CPU reference traces and shades.
#[derive(Clone, Copy, Debug)]
pub struct CpuReference<'a> {
    /// The scene, as the GPU traces it.
    pub bvh: &'a SceneBvh,
    /// The light list, as the GPU reads it.
    pub lights: &'a [GpuLight],
    /// Radiance of the uniform sky (physical units).
    pub sky_radiance: Vec3,
    /// The camera's exposure (Bevy's `Exposure::exposure()`): results are exposed, like the GPU's.
    pub exposure: f32,
    /// Path vertices that add light (1 = one bounce).
    pub bounces: u32,
}

/// A Monte Carlo estimate: the mean irradiance and the standard error of its luminance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Mean irradiance (exposed).
    pub mean: Vec3,
    /// Standard error of the mean's luminance.
    pub standard_error: f32,
    /// Samples taken.
    pub samples: u32,
}

/// Path vertices after which paths may end at random (as the shader).
const ROULETTE_AFTER: u32 = 2;

impl CpuReference<'_> {
    /// `samples` paths from `origin` (already off the surface) around the unit normal `normal`.
    pub fn irradiance(&self, origin: Vec3, normal: Vec3, samples: u32, seed: u64) -> Estimate {
        let mut rng = SplitMix64(seed);
        let (mut sum, mut squares) = (Vec3::ZERO, 0.0f64);
        for _ in 0..samples {
            let e = self.path_irradiance(origin, normal, &mut rng);
            sum += e;
            squares += (luminance(e) as f64).powi(2);
        }
        let n = samples.max(1) as f64;
        let mean = sum / n as f32;
        let variance =
            ((squares - n * (luminance(mean) as f64).powi(2)) / (n - 1.0).max(1.0)).max(0.0);
        Estimate {
            mean,
            standard_error: (variance / n).sqrt() as f32,
            samples,
        }
    }

    fn path_irradiance(&self, origin: Vec3, normal: Vec3, rng: &mut SplitMix64) -> Vec3 {
        let mut ray = Ray::new(origin, cosine_direction(normal, rng.unit(), rng.unit()));
        let mut throughput = Vec3::ONE;
        let mut radiance = Vec3::ZERO;
        for bounce in 0..self.bounces {
            let Some(hit) = self.bvh.closest_hit(&ray) else {
                radiance += throughput * self.sky_radiance * self.exposure;
                break;
            };
            let n = self.facing_normal(&hit, ray.direction);
            radiance += throughput * self.hit_radiance(&hit, n);
            throughput *= self.albedo(&hit);
            if bounce >= ROULETTE_AFTER {
                let survive = throughput.max_element().min(0.95);
                if rng.unit() >= survive {
                    break;
                }
                throughput /= survive;
            }
            if throughput.cmple(Vec3::ZERO).all() {
                break;
            }
            // Around the geometric normal, as the shader (an interpolated one can dip under).
            let side = self.bvh.hit_geometric_normal(&hit);
            let side = if side.dot(ray.direction) > 0.0 {
                -side
            } else {
                side
            };
            let direction = cosine_direction(side, rng.unit(), rng.unit());
            ray = self.bvh.continue_ray(&hit, direction, f32::INFINITY);
        }
        std::f32::consts::PI * radiance
    }

    fn material(&self, hit: &RayHit) -> &crate::scene::bvh::GpuMaterial {
        self.bvh.hit_material(hit)
    }

    fn albedo(&self, hit: &RayHit) -> Vec3 {
        self.bvh.hit_albedo(hit)
    }

    /// The interpolated vertex normal on the side the ray came from.
    fn facing_normal(&self, hit: &RayHit, direction: Vec3) -> Vec3 {
        let n = self.bvh.hit_shading_normal(hit);
        if self.bvh.hit_geometric_normal(hit).dot(direction) > 0.0 {
            -n
        } else {
            n
        }
    }

    /// Exposed radiance leaving the hit: emission plus the diffuse reflection of every light.
    fn hit_radiance(&self, hit: &RayHit, n: Vec3) -> Vec3 {
        let p = self.bvh.hit_position(hit);
        let irradiance: Vec3 = self
            .lights
            .iter()
            .map(|light| self.light_irradiance(light, hit, p, n))
            .sum();
        let m = self.material(hit);
        let emitted =
            self.bvh.hit_emissive(hit) * (1.0 + (self.exposure - 1.0) * m.emissive_exposure_weight);
        self.albedo(hit) / std::f32::consts::PI * irradiance * self.exposure + emitted
    }

    /// Bevy's lighting of one light at `p` (lux, unexposed), 0 in its shadow.
    fn light_irradiance(&self, light: &GpuLight, hit: &RayHit, p: Vec3, n: Vec3) -> Vec3 {
        let position = Vec3::from(light.position_or_direction);
        let (to_light, distance, falloff) = if light.kind == GpuLight::DIRECTIONAL {
            (position, f32::MAX, 1.0)
        } else {
            let offset = position - p;
            let d2 = offset.length_squared();
            let distance = d2.sqrt();
            // bevy_pbr::lighting::getDistanceAttenuation.
            let factor = d2 * light.inverse_range_squared;
            let smooth = (1.0 - factor * factor).clamp(0.0, 1.0);
            let mut falloff = smooth * smooth / d2.max(1e-4);
            if light.kind == GpuLight::SPOT {
                let cd = Vec3::from(light.spot_direction).dot(-offset / distance.max(1e-20));
                let a = (cd * light.spot_scale + light.spot_offset).clamp(0.0, 1.0);
                falloff *= a * a;
            }
            (offset / distance.max(1e-20), distance, falloff)
        };
        let n_dot_l = n.dot(to_light);
        if n_dot_l <= 0.0 || falloff <= 0.0 {
            return Vec3::ZERO;
        }
        if light.casts_shadows != 0 {
            let tmax = (distance - light.radius).max(0.0) * 0.9999;
            if self
                .bvh
                .any_hit(&self.bvh.continue_ray(hit, to_light, tmax))
            {
                return Vec3::ZERO;
            }
        }
        Vec3::from(light.color) * (n_dot_l * falloff)
    }
}

/// Cosine-weighted direction around the unit normal `n` (pdf cos θ / π).
pub fn cosine_direction(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let phi = std::f32::consts::TAU * u2;
    let local = Vec3::new(r * phi.cos(), r * phi.sin(), (1.0 - u1).max(0.0).sqrt());
    let (t, b) = n.any_orthonormal_pair();
    (Mat3::from_cols(t, b, n) * local).normalize()
}

/// SplitMix64 (Steele et al. 2014): a different generator from the shader's hash chain, so the
/// two estimates share no random numbers.
struct SplitMix64(u64);

impl SplitMix64 {
    fn unit(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 24) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneGeometry;

    /// A plane under a uniform sky gets E = π·L, with no variance (every ray escapes).
    #[test]
    fn open_plane_gets_pi_l() {
        let tri = [[
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, -1.0),
        ]];
        let bvh = SceneBvh::build(&SceneGeometry::from_triangles(&tri)).unwrap();
        let reference = CpuReference {
            bvh: &bvh,
            lights: &[],
            sky_radiance: Vec3::splat(2.0),
            exposure: 0.5,
            bounces: 4,
        };
        let e = reference.irradiance(Vec3::new(0.0, 0.01, 0.0), Vec3::Y, 256, 1);
        assert!(
            (e.mean - Vec3::splat(std::f32::consts::PI))
                .abs()
                .max_element()
                < 1e-4
        );
        assert!(e.standard_error < 1e-4);
    }
}
