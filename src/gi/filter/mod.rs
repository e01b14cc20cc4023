//! The far irradiance's filters ([`crate::FarFilter`]): the paper's, a depth-aware mip chain
//! then an edge-aware upsample to full resolution (`shaders/gi/filter/mip_blur.wgsl`), and the
//! [`spatiotemporal`] one.

pub mod spatiotemporal;

use bevy::{
    prelude::*,
    render::{
        GpuResourceAppExt,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            CachedComputePipelineId, ComputePipeline, PipelineCache, ShaderStages,
            StorageTextureAccess, TextureSampleType, TextureView,
            binding_types::{texture_2d, texture_storage_2d},
        },
        renderer::{RenderContext, ViewQuery},
    },
};

use self::spatiotemporal::{FarHistory, SpatiotemporalPipelines};
use crate::{
    render::{
        GiPrepareSystems,
        bindings::common_layout,
        check_support,
        pass::PassRecorder,
        pass::{Dispatch, GiView, StorageNeeds, Threads, queue_compute, run_compute},
        textures::{EdgePixels, FAR_IRRADIANCE_FORMAT, MipChain, UnresolvedPixels, mip_size},
    },
    shaders,
};

/// The far irradiance's filter ([`crate::FarFilter`]): its shader and pipelines.
pub struct FilterPlugin;

impl Plugin for FilterPlugin {
    fn build(&self, app: &mut App) {
        shaders::mip_blur::register(app);
        shaders::spatiotemporal_library(app);
        shaders::spatiotemporal_temporal::register(app);
        shaders::spatiotemporal_atrous::register(app);
        shaders::spatiotemporal_upsample::register(app);
        shaders::spatiotemporal_unresolved_history::register(app);
    }

    fn finish(&self, app: &mut App) {
        let needs = StorageNeeds::max(&[
            FarFilterPipelines::storage_needs(),
            SpatiotemporalPipelines::storage_needs(),
        ]);
        if check_support(app, "the far filter", needs) {
            app.sub_app_mut(bevy::render::RenderApp)
                .init_gpu_resource::<FarFilterPipelines>()
                .init_gpu_resource::<SpatiotemporalPipelines>()
                .add_systems(
                    bevy::render::Render,
                    spatiotemporal::prepare_far_history.in_set(GiPrepareSystems::Views),
                );
        }
    }
}

/// Layout of the filter's `@group(1)`: source texture and destination storage texture.
fn filter_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_far_filter",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                texture_2d(TextureSampleType::Float { filterable: false }),
                texture_storage_2d(FAR_IRRADIANCE_FORMAT, StorageTextureAccess::WriteOnly),
            ),
        ),
    )
}

/// The mip blur's two pipelines, which share one layout.
#[derive(Resource)]
pub struct FarFilterPipelines {
    /// `@group(1)`: source texture and destination storage texture.
    pub layout: BindGroupLayoutDescriptor,
    /// One level of the mip chain from the one above.
    pub downsample: CachedComputePipelineId,
    /// The coarsest level to full resolution, edge-aware.
    pub upsample: CachedComputePipelineId,
}

impl FarFilterPipelines {
    /// Storage bindings of its pipelines (the common group and its own).
    pub fn storage_needs() -> StorageNeeds {
        StorageNeeds::of(&[common_layout(), filter_layout()], ShaderStages::COMPUTE)
    }
}

impl FromWorld for FarFilterPipelines {
    fn from_world(world: &mut World) -> Self {
        let layout = filter_layout();
        let shader = shaders::mip_blur::load(world);
        let pipeline = |entry: &'static str| {
            let label = format!("traced_gi_far_filter_{entry}");
            queue_compute(
                world,
                label,
                std::slice::from_ref(&layout),
                shader.clone(),
                entry,
            )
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
#[allow(clippy::type_complexity)]
pub fn far_filter(
    view: ViewQuery<(
        GiView,
        Option<&FarHistory>,
        Option<&UnresolvedPixels>,
        Option<&EdgePixels>,
    )>,
    pipelines: Res<FarFilterPipelines>,
    spatiotemporal: Res<SpatiotemporalPipelines>,
    pipeline_cache: Res<PipelineCache>,
    recorder: PassRecorder,
    mut ctx: RenderContext,
) {
    let (view, history, unresolved, edges) = view.into_inner();
    // Nothing traced: nothing to filter (the composite takes the far field as 0).
    if !view.features.far_trace {
        return;
    }
    let textures = view.textures;
    // The trace did not run this frame (its pipeline still compiling, say): its texture holds
    // nothing new, which must not enter the history as a dark sample.
    if !recorder.stats.ran(view.camera.id(), "far_trace") {
        return;
    }
    if let (Some(history), Some(filtered), Some(unresolved), Some(edges)) =
        (history, &textures.far_filtered, unresolved, edges)
    {
        spatiotemporal::run(
            &mut ctx,
            &view,
            history,
            spatiotemporal::FilterOutputs {
                filtered,
                unresolved,
                edges,
            },
            &spatiotemporal,
            &pipeline_cache,
            &recorder,
        );
        return;
    }
    let (
        Some(MipChain {
            texture: chain,
            levels: mips,
        }),
        Some(filtered),
    ) = (&textures.far_mips, &textures.far_filtered)
    else {
        return;
    };
    let (Some(downsample), Some(upsample)) = (
        pipeline_cache.get_compute_pipeline(pipelines.downsample),
        pipeline_cache.get_compute_pipeline(pipelines.upsample),
    ) else {
        return;
    };
    // (source, destination, destination size, pipeline) for each step: the mip chain from the
    // raw trace down, then the coarsest level up to full resolution.
    let mut steps: Vec<(&TextureView, &TextureView, UVec2, &ComputePipeline)> = Vec::new();
    let mut source = &textures.far_raw.default_view;
    let base = chain.texture.size();
    for (level, mip) in mips.iter().enumerate() {
        // The mip's own size, as the texture defines it.
        let size = mip_size(UVec2::new(base.width, base.height), level as u32);
        steps.push((source, mip, size, downsample));
        source = mip;
    }
    let full = filtered.texture.size();
    steps.push((
        source,
        &filtered.default_view,
        UVec2::new(full.width, full.height),
        upsample,
    ));
    let layout = pipeline_cache.get_bind_group_layout(&pipelines.layout);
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
    let dispatches: Vec<_> = steps
        .iter()
        .zip(&groups)
        .map(|((_, _, size, pipeline), group)| Dispatch {
            pipeline,
            groups: vec![group],
            threads: Threads::Grid(*size),
        })
        .collect();
    run_compute(&mut ctx, "far_filter", &view, &dispatches, &recorder, None);
}
