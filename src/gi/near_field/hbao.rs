//! Horizon-based ambient occlusion from the depth buffer (`shaders/gi/near_field/hbao.wgsl`).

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
    shaders,
};

/// `@group(1)`: the AO output and the near field's parameters.
fn hbao_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_hbao",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                texture_storage_2d(AO_FORMAT, StorageTextureAccess::WriteOnly),
                uniform_buffer::<NearFieldUniform>(false),
            ),
        ),
    )
}

/// The HBAO pipeline.
#[derive(Resource)]
pub struct HbaoPipeline {
    /// `@group(1)`: the AO output.
    pub layout: BindGroupLayoutDescriptor,
    /// The compute pipeline.
    pub id: CachedComputePipelineId,
}

impl HbaoPipeline {
    /// Storage bindings of its pipeline (the common group and its own).
    pub fn storage_needs() -> StorageNeeds {
        StorageNeeds::of(&[common_layout(), hbao_layout()], ShaderStages::COMPUTE)
    }
}

impl FromWorld for HbaoPipeline {
    fn from_world(world: &mut World) -> Self {
        let layout = hbao_layout();
        let shader = shaders::hbao::load(world);
        let id = queue_compute(
            world,
            "traced_gi_hbao",
            std::slice::from_ref(&layout),
            shader,
            "hbao",
        );
        Self { layout, id }
    }
}
