//! The far field: per-pixel hemisphere rays traced against the scene BVH (`shaders/far_trace.wgsl`),
//! with a pipeline specialised on each view's scene features.

use bevy::{
    asset::{embedded_asset, load_embedded_asset},
    prelude::*,
    render::{
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            CachedComputePipelineId, ComputePipelineDescriptor, PipelineCache, ShaderStages,
            SpecializedComputePipeline, SpecializedComputePipelines, StorageTextureAccess,
            binding_types::{storage_buffer_sized, texture_storage_2d},
        },
        renderer::{RenderContext, ViewQuery},
    },
};

use crate::{
    features::{SceneFeatures, ViewFeatures},
    pass::{GiView, TraceShader, run_compute},
    reference::ReferenceAccumulation,
    scene::extract::GpuScene,
    stats::{RayCounters, TracedGiStats},
    view::FAR_IRRADIANCE_FORMAT,
};

pub(crate) fn register_shader(app: &mut App) {
    embedded_asset!(app, "../shaders/far_trace.wgsl");
}

/// The far-trace pipeline, specialised on [`SceneFeatures`]; its `@group(2)` is the raw far
/// irradiance output and the ray counters.
#[derive(Resource)]
pub struct FarTracePipeline(pub TraceShader);

impl FromWorld for FarTracePipeline {
    fn from_world(world: &mut World) -> Self {
        Self(TraceShader {
            label: "traced_gi_far_trace",
            entry_point: "far_trace",
            layout: BindGroupLayoutDescriptor::new(
                "traced_gi_far_trace",
                &BindGroupLayoutEntries::sequential(
                    ShaderStages::COMPUTE,
                    (
                        texture_storage_2d(FAR_IRRADIANCE_FORMAT, StorageTextureAccess::WriteOnly),
                        storage_buffer_sized(false, None),
                    ),
                ),
            ),
            scene: world.resource::<GpuScene>().layout.clone(),
            shader: load_embedded_asset!(world, "../shaders/far_trace.wgsl"),
        })
    }
}

impl SpecializedComputePipeline for FarTracePipeline {
    type Key = SceneFeatures;

    fn specialize(&self, key: SceneFeatures) -> ComputePipelineDescriptor {
        self.0.descriptor(key)
    }
}

/// The far-trace pipeline variant a view uses.
#[derive(Component)]
pub struct FarTracePipelineId(pub CachedComputePipelineId);

/// Picks each GI view's far-trace variant from its features.
pub fn prepare_far_trace_pipelines(
    mut commands: Commands,
    views: Query<(Entity, &ViewFeatures)>,
    pipeline: Res<FarTracePipeline>,
    mut pipelines: ResMut<SpecializedComputePipelines<FarTracePipeline>>,
    cache: Res<PipelineCache>,
) {
    for (entity, features) in &views {
        let id = pipelines.specialize(&cache, &pipeline, features.pipeline);
        commands.entity(entity).insert(FarTracePipelineId(id));
    }
}

/// Traces the far field for a GI view (timed as `render/traced_gi/far_trace`). Nothing is
/// traced without a scene on the GPU (over the adapter's limits) or when nothing in the scene
/// gives light (the far field is 0 then).
#[allow(clippy::too_many_arguments)]
pub fn far_trace(
    view: ViewQuery<(GiView, &FarTracePipelineId), Without<ReferenceAccumulation>>,
    pipeline: Res<FarTracePipeline>,
    pipeline_cache: Res<PipelineCache>,
    scene: Res<GpuScene>,
    counters: Res<RayCounters>,
    stats: Res<TracedGiStats>,
    mut ctx: RenderContext,
) {
    let (view, id) = view.into_inner();
    let features = view.6;
    if !features.trace {
        return;
    }
    let (Some(compute), Some((_, scene_group))) = (
        pipeline_cache.get_compute_pipeline(id.0),
        scene.bound.as_ref(),
    ) else {
        return;
    };
    let textures = view.1;
    let output = ctx.render_device().create_bind_group(
        "traced_gi_far_trace",
        &pipeline_cache.get_bind_group_layout(&pipeline.0.layout),
        &BindGroupEntries::sequential((
            &textures.far_raw.default_view,
            counters.buffer.as_entire_binding(),
        )),
    );
    run_compute(
        &mut ctx,
        "far_trace",
        &view,
        &[(compute, vec![scene_group, &output], textures.trace_size)],
        &stats,
        Some(features.pipeline),
    );
}
