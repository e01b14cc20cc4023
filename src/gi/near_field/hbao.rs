//! Horizon-based ambient occlusion from the depth buffer (`shaders/gi/near_field/hbao.wgsl`).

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
    shaders,
};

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
        StorageNeeds::of(
            &[common_layout(), output_layout("traced_gi_hbao")],
            ShaderStages::COMPUTE,
        )
    }
}

impl FromWorld for HbaoPipeline {
    fn from_world(world: &mut World) -> Self {
        let layout = output_layout("traced_gi_hbao");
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
