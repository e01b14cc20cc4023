//! The near field: horizon-based ambient occlusion from the depth buffer (`shaders/hbao.wgsl`).

use bevy::{
    asset::{embedded_asset, load_embedded_asset},
    prelude::*,
    render::{
        diagnostic::RecordDiagnostics,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            CachedComputePipelineId, ComputePassDescriptor, ComputePipelineDescriptor,
            PipelineCache, ShaderStages, StorageTextureAccess, binding_types::texture_storage_2d,
        },
        renderer::{RenderContext, ViewQuery},
        view::ViewUniformOffset,
    },
};

use crate::view::{
    AO_FORMAT, ExtractedTracedGi, TracedGiUniformOffset, TracedGiViewBindGroup,
    TracedGiViewTextures, common_layout,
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
        let layout = BindGroupLayoutDescriptor::new(
            "traced_gi_hbao",
            &BindGroupLayoutEntries::single(
                ShaderStages::COMPUTE,
                texture_storage_2d(AO_FORMAT, StorageTextureAccess::WriteOnly),
            ),
        );
        let id =
            world
                .resource::<PipelineCache>()
                .queue_compute_pipeline(ComputePipelineDescriptor {
                    label: Some("traced_gi_hbao".into()),
                    layout: vec![common_layout(), layout.clone()],
                    shader: load_embedded_asset!(world, "../shaders/hbao.wgsl"),
                    entry_point: Some("hbao".into()),
                    ..default()
                });
        Self { layout, id }
    }
}

/// Runs HBAO for a GI view (timed as `render/traced_gi/hbao`).
pub fn hbao(
    view: ViewQuery<(
        &ExtractedTracedGi,
        &TracedGiViewTextures,
        &TracedGiViewBindGroup,
        &ViewUniformOffset,
        &TracedGiUniformOffset,
    )>,
    pipeline: Res<HbaoPipeline>,
    pipeline_cache: Res<PipelineCache>,
    mut ctx: RenderContext,
) {
    let (_, textures, common, view_offset, gi_offset) = view.into_inner();
    let Some(compute) = pipeline_cache.get_compute_pipeline(pipeline.id) else {
        return;
    };
    let output = ctx.render_device().create_bind_group(
        "traced_gi_hbao",
        &pipeline_cache.get_bind_group_layout(&pipeline.layout),
        &BindGroupEntries::single(&textures.ao.default_view),
    );
    let size = textures.ao.texture.size();
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "traced_gi/hbao");
    {
        let mut pass = ctx
            .command_encoder()
            .begin_compute_pass(&ComputePassDescriptor {
                label: Some("traced_gi_hbao"),
                timestamp_writes: None,
            });
        pass.set_pipeline(compute);
        pass.set_bind_group(0, &common.0, &[view_offset.offset, gi_offset.0]);
        pass.set_bind_group(1, &output, &[]);
        pass.dispatch_workgroups(size.width.div_ceil(8), size.height.div_ceil(8), 1);
    }
    span.end(ctx.command_encoder());
}
