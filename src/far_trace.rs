//! The far field: per-pixel hemisphere rays traced against the scene BVH (`shaders/far_trace.wgsl`).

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

use crate::{
    scene::extract::GpuScene,
    view::{
        ExtractedTracedGi, FAR_IRRADIANCE_FORMAT, TracedGiUniformOffset, TracedGiViewBindGroup,
        TracedGiViewTextures, common_layout,
    },
};

pub(crate) fn register_shader(app: &mut App) {
    embedded_asset!(app, "../shaders/far_trace.wgsl");
}

/// The far-trace pipeline.
#[derive(Resource)]
pub struct FarTracePipeline {
    /// `@group(2)`: the raw far irradiance output.
    pub layout: BindGroupLayoutDescriptor,
    /// The compute pipeline.
    pub id: CachedComputePipelineId,
}

impl FromWorld for FarTracePipeline {
    fn from_world(world: &mut World) -> Self {
        let layout = BindGroupLayoutDescriptor::new(
            "traced_gi_far_trace",
            &BindGroupLayoutEntries::single(
                ShaderStages::COMPUTE,
                texture_storage_2d(FAR_IRRADIANCE_FORMAT, StorageTextureAccess::WriteOnly),
            ),
        );
        let scene = world.resource::<GpuScene>().layout.clone();
        let id =
            world
                .resource::<PipelineCache>()
                .queue_compute_pipeline(ComputePipelineDescriptor {
                    label: Some("traced_gi_far_trace".into()),
                    layout: vec![common_layout(), scene, layout.clone()],
                    shader: load_embedded_asset!(world, "../shaders/far_trace.wgsl"),
                    entry_point: Some("far_trace".into()),
                    ..default()
                });
        Self { layout, id }
    }
}

/// Traces the far field for a GI view (timed as `render/traced_gi/far_trace`). Without a scene
/// on the GPU (none built yet, or over the adapter's limits) nothing is traced.
pub fn far_trace(
    view: ViewQuery<(
        &ExtractedTracedGi,
        &TracedGiViewTextures,
        &TracedGiViewBindGroup,
        &ViewUniformOffset,
        &TracedGiUniformOffset,
    )>,
    pipeline: Res<FarTracePipeline>,
    pipeline_cache: Res<PipelineCache>,
    scene: Res<GpuScene>,
    mut ctx: RenderContext,
) {
    let (_, textures, common, view_offset, gi_offset) = view.into_inner();
    let (Some(compute), Some((_, scene_group))) = (
        pipeline_cache.get_compute_pipeline(pipeline.id),
        scene.bound.as_ref(),
    ) else {
        return;
    };
    let output = ctx.render_device().create_bind_group(
        "traced_gi_far_trace",
        &pipeline_cache.get_bind_group_layout(&pipeline.layout),
        &BindGroupEntries::single(&textures.far_raw.default_view),
    );
    let size = textures.trace_size;
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "traced_gi/far_trace");
    {
        let mut pass = ctx
            .command_encoder()
            .begin_compute_pass(&ComputePassDescriptor {
                label: Some("traced_gi_far_trace"),
                timestamp_writes: None,
            });
        pass.set_pipeline(compute);
        pass.set_bind_group(0, &common.0, &[view_offset.offset, gi_offset.0]);
        pass.set_bind_group(1, scene_group, &[]);
        pass.set_bind_group(2, &output, &[]);
        pass.dispatch_workgroups(size.x.div_ceil(8), size.y.div_ceil(8), 1);
    }
    span.end(ctx.command_encoder());
}
