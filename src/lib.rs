//! Real-time diffuse global illumination for Bevy on ordinary triangle meshes, without hardware
//! ray tracing.
//!
//! # Quick start
//!
//! Add [`TracedGiPlugin`] to the app and [`TracedGi`] to an HDR 3D camera without MSAA; every
//! visible `Mesh3d` and every light is then part of GI, shaded by its material where GI can read
//! it (`StandardMaterial`, and any type registered with [`TracedMaterialPlugin`]):
//!
//! ```no_run
//! use bevy::{camera::Hdr, prelude::*};
//! use bevy_traced_gi::{TracedGi, TracedGiPlugin};
//!
//! fn main() {
//!     App::new()
//!         .add_plugins((DefaultPlugins, TracedGiPlugin))
//!         .add_systems(Startup, setup)
//!         .run();
//! }
//!
//! fn setup(mut commands: Commands) {
//!     // GI reads Bevy's G-buffer: an HDR camera without MSAA (TracedGi adds the prepasses).
//!     commands.spawn((Camera3d::default(), Hdr, Msaa::Off, TracedGi::default()));
//!     // ... your meshes and lights, or a glTF scene.
//! }
//! ```
//!
//! `examples/minimal.rs` in the repository is the same app with a lit room.
//!
//! # What runs each frame
//!
//! For each camera with [`TracedGi`]:
//! 1. [`gi::near_field`] finds how much of each pixel's hemisphere is blocked nearby: ambient
//!    occlusion from the depth buffer (HBAO) or traced against the scene (the near field);
//! 2. [`gi::far_trace`] traces a few cosine-weighted rays per pixel from the G-buffer against a
//!    BVH that [obvhs](https://docs.rs/obvhs) builds on the CPU ([`scene`]) and stores the
//!    incident irradiance, not multiplied by albedo (the far field); with [`Bounces::Multi`]
//!    its hits also reflect what [`gi::world_cache`], a world-space irradiance cache, gathered
//!    for them, so light bounces more than once;
//! 3. [`gi::filter`] denoises it: by default ([`FarFilter::Spatiotemporal`]) a reprojected
//!    temporal accumulation, a variance-guided à-trous filter and a joint bilateral upsample to
//!    full resolution; [`FarFilter::MipBlur`] is the method paper's mip chain and edge-aware
//!    upsample;
//! 4. [`gi::composite`] adds albedo × filtered irradiance / π to Bevy's direct lighting, with
//!    the AO's detail under the trace's resolution (each pixel's AO over its traced block's).
//!
//! [`reference`](mod@reference) replaces the method on a camera with a converged path-traced
//! reference of the same quantity, to judge its error on your own scene.
//!
//! # Layout
//!
//! The crate is layered, each layer importing only those before it (`tests/layers.rs` checks):
//! [`settings`] and [`metrics`]; [`scene`] (geometry, BVH, tracking, upload); [`lighting`]
//! (lights, emitters, sky); [`ray_query`]; [`render`] (what every pass of a view shares); then
//! [`gi`] (the method) and [`reference`](mod@reference), which never import each other: the
//! reference takes the method's place through [`render::view::IndirectOverride`].
//!
//! [`ray_query`] traces rays against the same scene on the CPU or on any wgpu adapter, without
//! an `App`.
#![warn(missing_docs)]

pub mod gi;
pub mod lighting;
pub mod metrics;
pub mod ray_query;
pub mod reference;
pub mod render;
pub mod scene;
pub mod settings;
mod shaders;

use bevy::app::{PluginGroup, PluginGroupBuilder};

// The README's Rust blocks are compiled as doctests, so that its quick start cannot rot.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;

pub use reference::{TracedGiReference, TracedGiReferenceProgress};
pub use scene::traced_material::{
    NotTraced, TracedMaterial, TracedMaterialPlugin, TracedMesh3d, TracedSurface,
};
pub use settings::{
    Bounces, DebugView, FarFilter, NearFieldOcclusion, NearFieldSettings, ResetGiHistory,
    SpatiotemporalSettings, TraceResolution, TracedGi, WorldCacheSettings,
};

/// Adds traced global illumination to an app: cameras with [`TracedGi`] get it.
///
/// The plugins, in order: [`scene::SceneBvhPlugin`] keeps the scene BVH current;
/// [`lighting::LightingPlugin`] the light and emitter lists and the sky; [`render::GiRenderPlugin`]
/// prepares every GI view (and makes deferred the default opaque renderer method, since GI reads
/// Bevy's G-buffer; adds `RenderDiagnosticsPlugin` for per-pass GPU timings
/// `render/traced_gi/<pass>/elapsed_gpu` in `DiagnosticsStore`); [`gi::GiPlugin`] runs the method;
/// [`reference::ReferencePlugin`] the reference renderer.
#[derive(Default)]
pub struct TracedGiPlugin;

impl PluginGroup for TracedGiPlugin {
    fn build(self) -> PluginGroupBuilder {
        PluginGroupBuilder::start::<Self>()
            .add(scene::SceneBvhPlugin)
            .add(lighting::LightingPlugin)
            .add(render::GiRenderPlugin)
            .add(gi::GiPlugin)
            .add(reference::ReferencePlugin)
    }
}
