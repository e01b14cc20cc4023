//! The scene BVH in GPU storage buffers (render world), uploaded when a new build arrives.

use bevy::{
    log::error,
    prelude::*,
    render::{
        render_resource::{BindGroup, BindGroupLayoutDescriptor, PipelineCache},
        renderer::RenderDevice,
    },
};

use super::{
    gpu::{GpuSceneBuffers, SceneTooLarge, scene_bind_group_layout_entries},
    tracking::TracedGiScene,
};

/// The scene in GPU storage buffers (render world), bound as `@group(1)` of the GI passes.
#[derive(Resource)]
pub struct GpuScene {
    /// Layout of the scene's bind group (`shaders/scene/traversal.wgsl`).
    pub layout: BindGroupLayoutDescriptor,
    /// The uploaded buffers and their bind group; `None` before the first upload or when the
    /// scene does not fit the adapter (then GI is off).
    pub bound: Option<(GpuSceneBuffers, BindGroup)>,
    /// The [`TracedGiScene::generation`] uploaded (or refused).
    pub generation: u64,
    /// Uploads of built scenes so far (the empty placeholder traced before the first build
    /// finishes does not count).
    pub uploads: u64,
    /// Why the current scene is not on the GPU.
    pub error: Option<SceneTooLarge>,
    /// Bytes uploaded so far (what the frame stats take differences of).
    pub uploaded_bytes: u64,
}

impl Default for GpuScene {
    fn default() -> Self {
        Self {
            layout: BindGroupLayoutDescriptor::new(
                "traced_gi_scene",
                &scene_bind_group_layout_entries(),
            ),
            bound: None,
            generation: 0,
            uploads: 0,
            error: None,
            uploaded_bytes: 0,
        }
    }
}

pub(crate) fn upload_scene(
    scene: Option<Res<TracedGiScene>>,
    mut gpu: ResMut<GpuScene>,
    device: Res<RenderDevice>,
    pipeline_cache: Res<PipelineCache>,
) {
    let Some(scene) = scene else { return };
    let Some(bvh) = scene.bvh.as_ref() else {
        return;
    };
    if scene.generation == gpu.generation {
        return;
    }
    gpu.generation = scene.generation;
    match GpuSceneBuffers::new(device.wgpu_device(), bvh, 0) {
        Ok(buffers) => {
            let layout = pipeline_cache.get_bind_group_layout(&gpu.layout);
            let bind_group =
                device.create_bind_group("traced_gi_scene", &layout, &buffers.bind_group_entries());
            gpu.uploaded_bytes += bvh.gpu_bytes().total();
            gpu.bound = Some((buffers, bind_group));
            gpu.uploads += scene.bvh.is_some() as u64;
            gpu.error = None;
        }
        Err(e) => {
            if gpu.error.as_ref() != Some(&e) {
                error!("traced GI is off: {e}");
            }
            gpu.bound = None;
            gpu.error = Some(e);
        }
    }
}
