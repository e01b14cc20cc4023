//! The near field: horizon-based ambient occlusion from the depth buffer (`shaders/hbao.wgsl`).

use bevy::{
    asset::{embedded_asset, load_embedded_asset},
    prelude::*,
    render::{
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, CachedComputePipelineId, PipelineCache,
        },
        renderer::{RenderContext, ViewQuery},
    },
};

use crate::{
    pass::{GiView, output_layout, queue_compute, run_compute},
    reference::ReferenceAccumulation,
    stats::TracedGiStats,
    view::AO_FORMAT,
};

pub(crate) fn register_shader(app: &mut App) {
    embedded_asset!(app, "../shaders/hbao.wgsl");
}

/// The HBAO pipeline.
#[derive(Resource)]
pub struct HbaoPipeline {
    /// `@group(1)`: the AO output.
    pub layout: BindGroupLayoutDescriptor,
    /// The compute pipeline.
    pub id: CachedComputePipelineId,
}

impl FromWorld for HbaoPipeline {
    fn from_world(world: &mut World) -> Self {
        let layout = output_layout("traced_gi_hbao", AO_FORMAT);
        let shader = load_embedded_asset!(world, "../shaders/hbao.wgsl");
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

/// Runs HBAO for a GI view (timed as `render/traced_gi/hbao`).
pub fn hbao(
    view: ViewQuery<GiView, Without<ReferenceAccumulation>>,
    pipeline: Res<HbaoPipeline>,
    pipeline_cache: Res<PipelineCache>,
    stats: Res<TracedGiStats>,
    mut ctx: RenderContext,
) {
    let view = view.into_inner();
    if !view.6.hbao {
        return;
    }
    let Some(compute) = pipeline_cache.get_compute_pipeline(pipeline.id) else {
        return;
    };
    let ao = &view.1.ao;
    let output = ctx.render_device().create_bind_group(
        "traced_gi_hbao",
        &pipeline_cache.get_bind_group_layout(&pipeline.layout),
        &BindGroupEntries::single(&ao.default_view),
    );
    let size = ao.texture.size();
    run_compute(
        &mut ctx,
        "hbao",
        &view,
        &[(compute, vec![&output], UVec2::new(size.width, size.height))],
        &stats,
        None,
    );
}
