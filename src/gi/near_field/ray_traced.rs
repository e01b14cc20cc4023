//! Ray-traced near-field occlusion: cosine-weighted rays of the radius's length against the
//! scene's BVH from every pixel (`shaders/gi/near_field/ray_traced.wgsl`).

use bevy::{
    prelude::*,
    render::render_resource::{BindGroupLayoutDescriptor, CachedComputePipelineId, ShaderStages},
};

use super::output_layout;
use crate::{
    render::{
        bindings::common_layout,
        pass::{StorageNeeds, queue_compute},
    },
    scene::GpuScene,
    shaders,
};

/// The ray-traced AO pipeline. It traces visibility only, so one pipeline serves every scene
/// (no shading features to specialise on).
#[derive(Resource)]
pub struct RayTracedAoPipeline {
    /// `@group(2)`: the AO output.
    pub layout: BindGroupLayoutDescriptor,
    /// The compute pipeline.
    pub id: CachedComputePipelineId,
}

impl RayTracedAoPipeline {
    /// Storage bindings of its pipeline: the common group, the scene's (`scene`) and its own.
    pub fn storage_needs(scene: BindGroupLayoutDescriptor) -> StorageNeeds {
        StorageNeeds::of(
            &[
                common_layout(),
                scene,
                output_layout("traced_gi_ray_traced_ao"),
            ],
            ShaderStages::COMPUTE,
        )
    }
}

impl FromWorld for RayTracedAoPipeline {
    fn from_world(world: &mut World) -> Self {
        let layout = output_layout("traced_gi_ray_traced_ao");
        let scene = world.resource::<GpuScene>().layout.clone();
        let shader = shaders::ray_traced_ao::load(world);
        let id = queue_compute(
            world,
            "traced_gi_ray_traced_ao",
            &[scene, layout.clone()],
            shader,
            "ray_traced_ao",
        );
        Self { layout, id }
    }
}
