//! Ray queries against a [`SceneBvh`], usable without a Bevy `App`: on the CPU
//! ([`SceneBvh::closest_hit`], [`SceneBvh::any_hit`]) and on any wgpu adapter, lavapipe included
//! ([`GpuRayQuery`]), with the same semantics and the same WGSL the plugin traces with. The GPU
//! queries are native only: they block until the device answers, which the web cannot do (on
//! the web the plugin's passes trace the same WGSL inside Bevy's frame).
//!
//! ```no_run
//! use bevy::math::Vec3;
//! use bevy_traced_gi::ray_query::{GpuRayQuery, Ray};
//! use bevy_traced_gi::scene::{SceneBvh, SceneGeometry};
//!
//! let triangles = [[Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)]];
//! let bvh = SceneBvh::build(&SceneGeometry::from_triangles(&triangles)).unwrap();
//! let ray = Ray::new(Vec3::new(0.0, 0.0, 5.0), Vec3::NEG_Z);
//!
//! let cpu = bvh.closest_hit(&ray).unwrap();
//! let gpu = GpuRayQuery::new().unwrap();
//! let scene = gpu.upload(&bvh).unwrap();
//! let hits = gpu.closest_hits(&scene, &[ray]);
//! assert_eq!(hits[0].unwrap().triangle, cpu.triangle);
//! assert!(!bvh.any_hit(&Ray { tmax: 4.0, ..ray }));
//! ```

mod cpu;
// The headless GPU queries wait for the device, which a browser's main thread cannot.
#[cfg(not(target_arch = "wasm32"))]
mod gpu;

use bevy::math::{Vec2, Vec3};
use bytemuck::{Pod, Zeroable};

pub use cpu::offset_ray_origin;
#[cfg(not(target_arch = "wasm32"))]
pub use gpu::{GpuRayQuery, GpuRayQueryError, GpuRayScene};

#[allow(unused_imports)]
use crate::scene::SceneBvh;

/// A ray; hits count for `t` in the open interval (`tmin`, `tmax`), in units of `direction`'s
/// length. `tmin` must be ≥ 0. A zero direction hits nothing.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Ray {
    /// Where the ray starts.
    pub origin: Vec3,
    /// Hits closer than this are ignored.
    pub tmin: f32,
    /// Direction; need not be normalised.
    pub direction: Vec3,
    /// Hits farther than this are ignored.
    pub tmax: f32,
}

impl Ray {
    /// A ray from `origin` along `direction`, with `tmin = 0` and `tmax = ∞`.
    pub fn new(origin: Vec3, direction: Vec3) -> Self {
        Self {
            origin,
            tmin: 0.0,
            direction,
            tmax: f32::INFINITY,
        }
    }
}

/// Where a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Distance along the ray, in units of its direction's length.
    pub t: f32,
    /// Index of the triangle in the [`crate::scene::SceneGeometry`] its BLAS was built from
    /// (for a scene built flat, the scene's geometry).
    pub triangle: u32,
    /// Weights of the triangle's second and third vertices; the first's is `1 - x - y`.
    pub barycentrics: Vec2,
    /// Index of the triangle in its BLAS's BVH order.
    pub bvh_triangle: u32,
    /// The instance hit (index into [`crate::scene::SceneBvh::instances`]).
    pub instance: u32,
}
