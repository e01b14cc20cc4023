//! The paper's filter for the far irradiance: a depth-aware mip chain, then an edge-aware
//! upsample to full resolution (`shaders/far_filter.wgsl`).

use bevy::{
    asset::{embedded_asset, load_embedded_asset},
    prelude::*,
    render::{
        diagnostic::RecordDiagnostics,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            CachedComputePipelineId, ComputePassDescriptor, ComputePipelineDescriptor,
            PipelineCache, ShaderStages, StorageTextureAccess, TextureSampleType, TextureView,
            binding_types::{texture_2d, texture_storage_2d},
        },
        renderer::{RenderContext, ViewQuery},
        view::ViewUniformOffset,
    },
};

use crate::view::{
    ExtractedTracedGi, FAR_IRRADIANCE_FORMAT, TracedGiUniformOffset, TracedGiViewBindGroup,
    TracedGiViewTextures, common_layout,
};

pub(crate) fn register_shader(app: &mut App) {
    embedded_asset!(app, "../shaders/far_filter.wgsl");
}

/// The filter's two pipelines, which share one layout.
#[derive(Resource)]
pub struct FarFilterPipelines {
    /// `@group(1)`: source texture and destination storage texture.
    pub layout: BindGroupLayoutDescriptor,
    /// One level of the mip chain from the one above.
    pub downsample: CachedComputePipelineId,
    /// The coarsest level to full resolution, edge-aware.
    pub upsample: CachedComputePipelineId,
}

impl FromWorld for FarFilterPipelines {
    fn from_world(world: &mut World) -> Self {
        let layout = BindGroupLayoutDescriptor::new(
            "traced_gi_far_filter",
            &BindGroupLayoutEntries::sequential(
                ShaderStages::COMPUTE,
                (
                    texture_2d(TextureSampleType::Float { filterable: false }),
                    texture_storage_2d(FAR_IRRADIANCE_FORMAT, StorageTextureAccess::WriteOnly),
                ),
            ),
        );
        let shader = load_embedded_asset!(world, "../shaders/far_filter.wgsl");
        let cache = world.resource::<PipelineCache>();
        let pipeline = |entry: &'static str| {
            cache.queue_compute_pipeline(ComputePipelineDescriptor {
                label: Some(format!("traced_gi_far_filter_{entry}").into()),
                layout: vec![common_layout(), layout.clone()],
                shader: shader.clone(),
                entry_point: Some(entry.into()),
                ..default()
            })
        };
        let downsample = pipeline("downsample");
        let upsample = pipeline("upsample");
        Self {
            layout,
            downsample,
            upsample,
        }
    }
}

/// Filters a GI view's far irradiance (timed as `render/traced_gi/far_filter`); does nothing for
/// views without a filter.
pub fn far_filter(
    view: ViewQuery<(
        &ExtractedTracedGi,
        &TracedGiViewTextures,
        &TracedGiViewBindGroup,
        &ViewUniformOffset,
        &TracedGiUniformOffset,
    )>,
    pipelines: Res<FarFilterPipelines>,
    pipeline_cache: Res<PipelineCache>,
    mut ctx: RenderContext,
) {
    let (_, textures, common, view_offset, gi_offset) = view.into_inner();
    let (Some((_, mips)), Some(filtered)) = (&textures.far_mips, &textures.far_filtered) else {
        return;
    };
    let (Some(downsample), Some(upsample)) = (
        pipeline_cache.get_compute_pipeline(pipelines.downsample),
        pipeline_cache.get_compute_pipeline(pipelines.upsample),
    ) else {
        return;
    };
    let layout = pipeline_cache.get_bind_group_layout(&pipelines.layout);
    // (source, destination, destination size, pipeline) for every step of the chain.
    let mut steps: Vec<(&TextureView, &TextureView, UVec2, bool)> = Vec::new();
    let mut source = &textures.far_raw.default_view;
    let mut size = textures.trace_size;
    for mip in mips {
        size = ((size + 1) / 2).max(UVec2::ONE);
        steps.push((source, mip, size, false));
        source = mip;
    }
    let full = filtered.texture.size();
    steps.push((
        source,
        &filtered.default_view,
        UVec2::new(full.width, full.height),
        true,
    ));
    let groups: Vec<_> = steps
        .iter()
        .map(|(src, dst, _, _)| {
            ctx.render_device().create_bind_group(
                "traced_gi_far_filter",
                &layout,
                &BindGroupEntries::sequential((*src, *dst)),
            )
        })
        .collect();

    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "traced_gi/far_filter");
    {
        let mut pass = ctx
            .command_encoder()
            .begin_compute_pass(&ComputePassDescriptor {
                label: Some("traced_gi_far_filter"),
                timestamp_writes: None,
            });
        pass.set_bind_group(0, &common.0, &[view_offset.offset, gi_offset.0]);
        for ((_, _, size, is_upsample), group) in steps.iter().zip(&groups) {
            pass.set_pipeline(if *is_upsample { upsample } else { downsample });
            pass.set_bind_group(1, group, &[]);
            pass.dispatch_workgroups(size.x.div_ceil(8), size.y.div_ceil(8), 1);
        }
    }
    span.end(ctx.command_encoder());
}
