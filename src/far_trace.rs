//! The far field: per-pixel hemisphere rays traced against the scene BVH (`shaders/far_trace.wgsl`).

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
    reference::ReferenceAccumulation,
    pass::{GiView, output_layout, queue_compute, run_compute},
    scene::extract::GpuScene,
    view::FAR_IRRADIANCE_FORMAT,
};

pub(crate) fn register_shader(app: &mut App) {
    embedded_asset!(app, "../shaders/far_trace.wgsl");
}

/// The far-trace pipeline.
#[derive(Resource)]
pub struct FarTracePipeline {
    /// `@group(2)`: the raw far irradiance output (`@group(1)` is the scene).
    pub layout: BindGroupLayoutDescriptor,
    /// The compute pipeline.
    pub id: CachedComputePipelineId,
}

impl FromWorld for FarTracePipeline {
    fn from_world(world: &mut World) -> Self {
        let layout = output_layout("traced_gi_far_trace", FAR_IRRADIANCE_FORMAT);
        let scene = world.resource::<GpuScene>().layout.clone();
        let shader = load_embedded_asset!(world, "../shaders/far_trace.wgsl");
        let id = queue_compute(
            world,
            "traced_gi_far_trace".into(),
            &[scene, layout.clone()],
            shader,
            "far_trace",
        );
        Self { layout, id }
    }
}

/// Traces the far field for a GI view (timed as `render/traced_gi/far_trace`). Without a scene
/// on the GPU (over the adapter's limits) nothing is traced.
pub fn far_trace(
    view: ViewQuery<GiView, Without<ReferenceAccumulation>>,
    pipeline: Res<FarTracePipeline>,
    pipeline_cache: Res<PipelineCache>,
    scene: Res<GpuScene>,
    mut ctx: RenderContext,
) {
    let view = view.into_inner();
    let (Some(compute), Some((_, scene_group))) = (
        pipeline_cache.get_compute_pipeline(pipeline.id),
        scene.bound.as_ref(),
    ) else {
        return;
    };
    let textures = view.1;
    let output = ctx.render_device().create_bind_group(
        "traced_gi_far_trace",
        &pipeline_cache.get_bind_group_layout(&pipeline.layout),
        &BindGroupEntries::single(&textures.far_raw.default_view),
    );
    run_compute(
        &mut ctx,
        "far_trace",
        &view,
        &[(compute, vec![scene_group, &output], textures.trace_size)],
    );
}
