//! Real-time diffuse global illumination for Bevy on ordinary triangle meshes, without hardware
//! ray tracing.
//!
//! The far field of indirect diffuse light is traced per pixel against a BVH that
//! [obvhs](https://docs.rs/obvhs) builds on the CPU and the plugin uploads to GPU storage buffers.
//! This version of the crate provides the geometry backbone: [`scene`] keeps a BVH of everything
//! visible current on the GPU, and [`ray_query`] traces rays against it on the CPU or on any
//! wgpu adapter with the same WGSL.

#![warn(missing_docs)]

pub mod ray_query;
pub mod scene;
mod shaders;

use bevy::app::{App, Plugin};

/// Adds traced global illumination to an app: for now the scene BVH, kept current on the GPU.
#[derive(Default)]
pub struct TracedGiPlugin;

impl Plugin for TracedGiPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(scene::SceneBvhPlugin);
    }
}
