//! What the GI compute passes share: the view data they query ([`GiView`]), how their pipelines
//! are queued, and how a pass is encoded and timed (`render/traced_gi/<pass>` in `DiagnosticsStore`).

use bevy::{
    ecs::{query::QueryData, system::SystemParam},
    prelude::*,
    render::{
        diagnostic::RecordDiagnostics,
        render_resource::{
            BindGroup, BindGroupLayoutDescriptor, BindingType, Buffer, BufferBindingType,
            CachedComputePipelineId, ComputePassDescriptor, ComputePipeline,
            ComputePipelineDescriptor, PipelineCache, ShaderStages,
        },
        renderer::RenderContext,
        settings::WgpuLimits,
        sync_world::MainEntity,
        view::ViewUniformOffset,
    },
    shader::ShaderDefVal,
};

use wgpu::{ComputePassTimestampWrites, RenderPassTimestampWrites};

use super::{
    bindings::{TracedGiViewBindGroup, common_layout},
    pass_timing::PassTimestamps,
    specialization::{SceneFeatures, ViewFeatures},
    stats::TracedGiStats,
    textures::TracedGiViewTextures,
    uniform::TracedGiUniformOffset,
    view::ExtractedTracedGi,
};

/// What every GI pass queries of its view; views without GI lack these, so passes skip them.
#[derive(QueryData)]
pub struct GiView {
    /// The camera's settings.
    pub gi: &'static ExtractedTracedGi,
    /// Its GI textures.
    pub textures: &'static TracedGiViewTextures,
    /// Its `@group(0)`.
    pub bind_group: &'static TracedGiViewBindGroup,
    /// Offset of Bevy's view uniform.
    pub view_offset: &'static ViewUniformOffset,
    /// Offset of the GI uniform.
    pub gi_offset: &'static TracedGiUniformOffset,
    /// The camera in the main world.
    pub camera: &'static MainEntity,
    /// What the scene has and which passes run.
    pub features: &'static ViewFeatures,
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

/// The template of a tracing pass's pipelines: `@group(1)` is the scene, `@group(2)` the pass's
/// own; one pipeline per view's [`SceneFeatures`] (`far_trace`, `reference`).
pub struct TracePipelineTemplate {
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

impl TracePipelineTemplate {
    /// Storage bindings of its pipelines: the common group, the scene's and its own.
    pub fn storage_needs(&self) -> StorageNeeds {
        StorageNeeds::of(
            &[common_layout(), self.scene.clone(), self.layout.clone()],
            ShaderStages::COMPUTE,
        )
    }

    /// The pipeline for a scene with `features`, with the pass's own shader defs `extra`.
    pub fn descriptor(
        &self,
        features: SceneFeatures,
        extra: Vec<ShaderDefVal>,
    ) -> ComputePipelineDescriptor {
        let mut defs = features.shader_defs();
        defs.extend(extra);
        compute_descriptor(
            self.label,
            &[self.scene.clone(), self.layout.clone()],
            self.shader.clone(),
            self.entry_point,
            defs,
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

/// One dispatch of a compute pass.
#[derive(Clone)]
pub struct Dispatch<'a> {
    /// The pipeline.
    pub pipeline: &'a ComputePipeline,
    /// Its bind groups after the common one (`@group(1)` on).
    pub groups: Vec<&'a BindGroup>,
    /// How many threads.
    pub threads: Threads<'a>,
}

/// How many threads a [`Dispatch`] runs.
#[derive(Clone, Copy)]
pub enum Threads<'a> {
    /// At least this many in x and y, in 8 × 8 workgroups.
    Grid(UVec2),
    /// The workgroups in x, y and z that the buffer's first three `u32`s hold when the dispatch
    /// runs (a count a previous dispatch wrote), the pipeline's own workgroup size.
    Indirect(&'a Buffer),
}

/// What a pass records besides its commands: that it ran ([`TracedGiStats`]) and its GPU time
/// (Bevy's diagnostics recorder, or [`PassTimestamps`] where only pass boundaries can be timed).
#[derive(SystemParam)]
pub struct PassRecorder<'w> {
    /// The frame's stats.
    pub stats: Res<'w, TracedGiStats>,
    timestamps: Option<Res<'w, PassTimestamps>>,
}

impl PassRecorder<'_> {
    /// The `timestamp_writes` of a compute pass `name`, where passes are timed at their
    /// boundaries.
    pub fn compute_timestamps(&self, name: &'static str) -> Option<ComputePassTimestampWrites<'_>> {
        let (query_set, first) = self.timestamps.as_ref()?.pair(name)?;
        Some(ComputePassTimestampWrites {
            query_set,
            beginning_of_pass_write_index: Some(first),
            end_of_pass_write_index: Some(first + 1),
        })
    }

    /// The `timestamp_writes` of a render pass `name`, likewise.
    pub fn render_timestamps(&self, name: &'static str) -> Option<RenderPassTimestampWrites<'_>> {
        let (query_set, first) = self.timestamps.as_ref()?.pair(name)?;
        Some(RenderPassTimestampWrites {
            query_set,
            beginning_of_pass_write_index: Some(first),
            end_of_pass_write_index: Some(first + 1),
        })
    }
}

/// Encodes the dispatches as one compute pass named `traced_gi_<name>`, timed under
/// `render/traced_gi/<name>`, and records it in the frame's [`TracedGiStats`] with the features
/// its pipeline was specialised on (`specialized_on`).
pub fn run_compute(
    ctx: &mut RenderContext,
    name: &'static str,
    view: &GiViewItem,
    dispatches: &[Dispatch],
    recorder: &PassRecorder,
    specialized_on: Option<SceneFeatures>,
) {
    recorder.stats.pass(view.camera.id(), name, specialized_on);
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), format!("traced_gi/{name}"));
    {
        let label = format!("traced_gi_{name}");
        let mut pass = ctx
            .command_encoder()
            .begin_compute_pass(&ComputePassDescriptor {
                label: Some(&label),
                timestamp_writes: recorder.compute_timestamps(name),
            });
        pass.set_bind_group(
            0,
            &view.bind_group.0,
            &[view.view_offset.offset, view.gi_offset.0],
        );
        for dispatch in dispatches {
            pass.set_pipeline(dispatch.pipeline);
            for (i, group) in dispatch.groups.iter().enumerate() {
                pass.set_bind_group(1 + i as u32, *group, &[]);
            }
            match dispatch.threads {
                Threads::Grid(threads) => {
                    pass.dispatch_workgroups(threads.x.div_ceil(8), threads.y.div_ceil(8), 1);
                }
                Threads::Indirect(buffer) => pass.dispatch_workgroups_indirect(buffer, 0),
            }
        }
    }
    span.end(ctx.command_encoder());
}

/// Storage buffers and storage textures a pipeline binds in one shader stage, counted from its
/// bind group layouts (so a new binding cannot be forgotten by a hand-kept constant).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StorageNeeds {
    /// Storage buffers visible to the stage.
    pub buffers: u32,
    /// Storage textures visible to the stage.
    pub textures: u32,
}

impl StorageNeeds {
    /// What `layouts` bind in `stage`.
    pub fn of(layouts: &[BindGroupLayoutDescriptor], stage: ShaderStages) -> Self {
        let mut needs = Self::default();
        for entry in layouts.iter().flat_map(|l| &l.entries) {
            if !entry.visibility.contains(stage) {
                continue;
            }
            let count = entry.count.map_or(1, |c| c.get());
            match entry.ty {
                BindingType::Buffer {
                    ty: BufferBindingType::Storage { .. },
                    ..
                } => needs.buffers += count,
                BindingType::StorageTexture { .. } => needs.textures += count,
                _ => {}
            }
        }
        needs
    }

    /// The most of each that any of `needs` asks for (the pipelines of a family).
    pub fn max(needs: &[Self]) -> Self {
        needs.iter().fold(Self::default(), |a, b| Self {
            buffers: a.buffers.max(b.buffers),
            textures: a.textures.max(b.textures),
        })
    }

    /// Why an adapter with `limits` cannot run it, if it cannot.
    pub fn refusal(&self, limits: &WgpuLimits) -> Option<String> {
        (self.buffers > limits.max_storage_buffers_per_shader_stage
            || self.textures > limits.max_storage_textures_per_shader_stage)
            .then(|| {
                format!(
                    "needs {} storage buffers and {} storage textures per shader stage; the \
                     adapter allows {} and {}",
                    self.buffers,
                    self.textures,
                    limits.max_storage_buffers_per_shader_stage,
                    limits.max_storage_textures_per_shader_stage
                )
            })
    }
}
