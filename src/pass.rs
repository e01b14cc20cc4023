//! What the GI compute passes share: the view data they query, how their pipelines are queued,
//! and how a pass is encoded and timed (`render/traced_gi/<pass>` in `DiagnosticsStore`).

use bevy::{
    prelude::*,
    render::{
        diagnostic::RecordDiagnostics,
        render_resource::{
            BindGroup, BindGroupLayoutDescriptor, BindGroupLayoutEntries, CachedComputePipelineId,
            ComputePassDescriptor, ComputePipeline, ComputePipelineDescriptor, PipelineCache,
            ShaderStages, StorageTextureAccess, TextureFormat, binding_types::texture_storage_2d,
        },
        renderer::RenderContext,
        sync_world::MainEntity,
        view::ViewUniformOffset,
    },
    shader::ShaderDefVal,
};

use crate::{
    features::{SceneFeatures, ViewFeatures},
    stats::TracedGiStats,
    view::{
        ExtractedTracedGi, TracedGiUniformOffset, TracedGiViewBindGroup, TracedGiViewTextures,
        common_layout,
    },
};

/// What every GI pass queries of its view; views without GI lack these, so passes skip them.
pub type GiView = (
    &'static ExtractedTracedGi,
    &'static TracedGiViewTextures,
    &'static TracedGiViewBindGroup,
    &'static ViewUniformOffset,
    &'static TracedGiUniformOffset,
    &'static MainEntity,
    &'static ViewFeatures,
);

/// A pass's own bind group layout: one write-only storage texture, its output.
pub fn output_layout(label: &'static str, format: TextureFormat) -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        label,
        &BindGroupLayoutEntries::single(
            ShaderStages::COMPUTE,
            texture_storage_2d(format, StorageTextureAccess::WriteOnly),
        ),
    )
}

/// A compute pipeline whose `@group(0)` is the common view group, then `layouts`.
pub fn compute_descriptor(
    label: impl Into<std::borrow::Cow<'static, str>>,
    layouts: &[BindGroupLayoutDescriptor],
    shader: Handle<Shader>,
    entry_point: &'static str,
    shader_defs: Vec<ShaderDefVal>,
) -> ComputePipelineDescriptor {
    let mut layout = vec![common_layout()];
    layout.extend_from_slice(layouts);
    ComputePipelineDescriptor {
        label: Some(label.into()),
        layout,
        shader,
        shader_defs,
        entry_point: Some(entry_point.into()),
        ..default()
    }
}

/// What a tracing pass's pipeline is made of: `@group(1)` is the scene, `@group(2)` the pass's
/// own; specialised on the view's [`SceneFeatures`] (`far_trace`, `reference`).
pub struct TraceShader {
    /// Pipeline label.
    pub label: &'static str,
    /// Entry point.
    pub entry_point: &'static str,
    /// The scene's layout (`@group(1)`).
    pub scene: BindGroupLayoutDescriptor,
    /// The pass's own layout (`@group(2)`).
    pub layout: BindGroupLayoutDescriptor,
    /// The shader.
    pub shader: Handle<Shader>,
}

impl TraceShader {
    /// The pipeline for a scene with `features`.
    pub fn descriptor(&self, features: SceneFeatures) -> ComputePipelineDescriptor {
        compute_descriptor(
            self.label,
            &[self.scene.clone(), self.layout.clone()],
            self.shader.clone(),
            self.entry_point,
            features.shader_defs(),
        )
    }
}

/// Queues a [`compute_descriptor`] pipeline without shader defs.
pub fn queue_compute(
    world: &World,
    label: impl Into<std::borrow::Cow<'static, str>>,
    layouts: &[BindGroupLayoutDescriptor],
    shader: Handle<Shader>,
    entry_point: &'static str,
) -> CachedComputePipelineId {
    world
        .resource::<PipelineCache>()
        .queue_compute_pipeline(compute_descriptor(
            label,
            layouts,
            shader,
            entry_point,
            Vec::new(),
        ))
}

/// One dispatch: the pipeline, its bind groups after the common one, and threads in x and y
/// (8 × 8 workgroups).
pub type Dispatch<'a> = (&'a ComputePipeline, Vec<&'a BindGroup>, UVec2);

/// Encodes the dispatches as one compute pass named `traced_gi_<name>`, timed under
/// `render/traced_gi/<name>`, and records it in the frame's [`TracedGiStats`] with the features
/// its pipeline was specialised on (`specialized_on`).
pub fn run_compute(
    ctx: &mut RenderContext,
    name: &'static str,
    view: &GiViewItem,
    dispatches: &[Dispatch],
    stats: &TracedGiStats,
    specialized_on: Option<SceneFeatures>,
) {
    let (_, _, common, view_offset, gi_offset, camera, _) = view;
    stats.pass(camera.id(), name, specialized_on);
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), format!("traced_gi/{name}"));
    {
        let label = format!("traced_gi_{name}");
        let mut pass = ctx
            .command_encoder()
            .begin_compute_pass(&ComputePassDescriptor {
                label: Some(&label),
                timestamp_writes: None,
            });
        pass.set_bind_group(0, &common.0, &[view_offset.offset, gi_offset.0]);
        for (pipeline, groups, threads) in dispatches {
            pass.set_pipeline(pipeline);
            for (i, group) in groups.iter().enumerate() {
                pass.set_bind_group(1 + i as u32, *group, &[]);
            }
            pass.dispatch_workgroups(threads.x.div_ceil(8), threads.y.div_ceil(8), 1);
        }
    }
    span.end(ctx.command_encoder());
}

/// A [`GiView`] as a pass system receives it.
pub type GiViewItem<'a> = bevy::ecs::query::QueryItem<'a, 'a, GiView>;
