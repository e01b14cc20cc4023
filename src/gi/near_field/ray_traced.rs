//! Ray-traced near-field occlusion: cosine-weighted rays of the radius's length against the
//! scene's BVH from every pixel (`shaders/gi/near_field/ray_traced.wgsl`).

use bevy::{
    prelude::*,
    render::render_resource::{
        BindGroupLayoutDescriptor, BindGroupLayoutEntries, CachedComputePipelineId, ShaderStages,
        StorageTextureAccess,
        binding_types::{texture_storage_2d, uniform_buffer},
    },
};

use super::NearFieldUniform;
use crate::{
    render::{
        bindings::common_layout,
        pass::{StorageNeeds, queue_compute},
        textures::AO_FORMAT,
    },
    scene::GpuScene,
    shaders,
};

/// `@group(2)`: the AO output and the near field's parameters (`@group(1)` is the scene).
fn ray_traced_ao_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_ray_traced_ao",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                texture_storage_2d(AO_FORMAT, StorageTextureAccess::WriteOnly),
                uniform_buffer::<NearFieldUniform>(false),
            ),
        ),
    )
}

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
            &[common_layout(), scene, ray_traced_ao_layout()],
            ShaderStages::COMPUTE,
        )
    }
}

impl FromWorld for RayTracedAoPipeline {
    fn from_world(world: &mut World) -> Self {
        let layout = ray_traced_ao_layout();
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
