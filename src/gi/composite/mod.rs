//! Composition: Bevy's lit image + albedo × AO detail (a pixel's AO over its traced block's mean)
//! × filtered far irradiance / π, or one of the
//! paper's figure-2 debug views in place of the image (`shaders/gi/composite.wgsl`).

use bevy::{
    core_pipeline::FullscreenShader,
    ecs::query::QueryData,
    prelude::*,
    render::{
        GpuResourceAppExt, Render, RenderApp, RenderSystems,
        diagnostic::RecordDiagnostics,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, BlendComponent,
            BlendFactor, BlendOperation, BlendState, CachedRenderPipelineId, ColorTargetState,
            ColorWrites, FragmentState, PipelineCache, RenderPassDescriptor,
            RenderPipelineDescriptor, ShaderStages, ShaderType, SpecializedRenderPipeline,
            SpecializedRenderPipelines, TextureFormat, TextureSampleType,
            binding_types::{texture_2d, uniform_buffer},
        },
        renderer::{RenderContext, ViewQuery},
        view::ViewTarget,
    },
};

use crate::{
    render::{
        GiPrepareSystems,
        bindings::common_layout,
        check_support,
        pass::PassRecorder,
        pass::{GiView, StorageNeeds},
        specialization::ViewFeatures,
        uniform::{PassParams, PassUniform, prepare_pass_params},
        view::{ExtractedTracedGi, IndirectOverride},
    },
    scene::GpuScene,
    settings::{DebugView, FarFilter},
    shaders,
};

/// The composition of the indirect term with Bevy's image: its shader, pipelines and the system
/// that picks each view's variant.
pub struct CompositePlugin;

impl Plugin for CompositePlugin {
    fn build(&self, app: &mut App) {
        shaders::composite::register(app);
    }

    fn finish(&self, app: &mut App) {
        if !check_support(app, "the composite", CompositePipeline::storage_needs()) {
            return;
        }
        app.sub_app_mut(RenderApp)
            .init_resource::<SpecializedRenderPipelines<CompositePipeline>>()
            .init_gpu_resource::<CompositePipeline>()
            .add_systems(
                Render,
                (
                    prepare_pass_params::<CompositeUniform>.in_set(GiPrepareSystems::Views),
                    prepare_composite_pipelines.in_set(RenderSystems::Prepare),
                ),
            );
    }
}

/// `@group(1)`: AO, raw and filtered far irradiance, and the pass's parameters.
fn composite_layout() -> BindGroupLayoutDescriptor {
    let texture = || texture_2d(TextureSampleType::Float { filterable: false });
    BindGroupLayoutDescriptor::new(
        "traced_gi_composite",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::FRAGMENT,
            (
                texture(),
                texture(),
                texture(),
                uniform_buffer::<CompositeUniform>(false),
            ),
        ),
    )
}

/// The composite's parameters (`CompositeParams` in `shaders/gi/composite.wgsl`).
#[derive(Clone, Copy, Debug, ShaderType)]
pub struct CompositeUniform {
    /// [`DebugView::shader_index`].
    pub debug_view: u32,
    /// Scale of the indirect term.
    pub intensity: f32,
    /// Near-field strength: at 0 no AO was computed and visibility is 1.
    pub ao_strength: f32,
    /// 1 when the view has a filter (its filtered texture holds the output).
    pub filtered: u32,
    /// 1 when the far field is traced this frame; 0 when nothing gives it light.
    pub far_field: u32,
}

impl PassUniform for CompositeUniform {
    fn for_view(gi: &ExtractedTracedGi, features: &ViewFeatures) -> Self {
        let s = &gi.settings;
        Self {
            debug_view: s.debug_view.shader_index(),
            intensity: s.intensity.max(0.0),
            ao_strength: s.near_field.strength.max(0.0),
            filtered: (s.filter != FarFilter::None) as u32,
            far_field: features.lit as u32,
        }
    }
}

/// The composite pipeline, specialised by target format and blend mode.
#[derive(Resource)]
pub struct CompositePipeline {
    /// `@group(1)`: AO, raw and filtered far irradiance.
    pub layout: BindGroupLayoutDescriptor,
    shader: Handle<Shader>,
    fullscreen: FullscreenShader,
}

impl CompositePipeline {
    /// Storage bindings of its pipelines (the common group and its own), in the fragment stage.
    pub fn storage_needs() -> StorageNeeds {
        StorageNeeds::of(
            &[common_layout(), composite_layout()],
            ShaderStages::FRAGMENT,
        )
    }
}

impl FromWorld for CompositePipeline {
    fn from_world(world: &mut World) -> Self {
        Self {
            layout: composite_layout(),
            shader: shaders::composite::load(world),
            fullscreen: world.resource::<FullscreenShader>().clone(),
        }
    }
}

/// What a composite pipeline variant is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct CompositeKey {
    /// The view target's format.
    pub format: TextureFormat,
    /// Replace the image (debug views) instead of adding to it.
    pub replace: bool,
    /// Another renderer's irradiance ([`IndirectOverride`]) stands in for the far field: full
    /// resolution, unfiltered, no AO (shader def `INDIRECT_OVERRIDE`).
    pub indirect_override: bool,
}

impl SpecializedRenderPipeline for CompositePipeline {
    type Key = CompositeKey;

    fn specialize(&self, key: CompositeKey) -> RenderPipelineDescriptor {
        let add = BlendComponent {
            src_factor: BlendFactor::One,
            dst_factor: BlendFactor::One,
            operation: BlendOperation::Add,
        };
        let keep = BlendComponent {
            src_factor: BlendFactor::Zero,
            dst_factor: BlendFactor::One,
            operation: BlendOperation::Add,
        };
        RenderPipelineDescriptor {
            label: Some("traced_gi_composite".into()),
            layout: vec![common_layout(), self.layout.clone()],
            vertex: self.fullscreen.to_vertex_state(),
            fragment: Some(FragmentState {
                shader: self.shader.clone(),
                shader_defs: if key.indirect_override {
                    vec!["INDIRECT_OVERRIDE".into()]
                } else {
                    Vec::new()
                },
                entry_point: Some("composite".into()),
                targets: vec![Some(ColorTargetState {
                    format: key.format,
                    blend: (!key.replace).then_some(BlendState {
                        color: add,
                        alpha: keep,
                    }),
                    write_mask: ColorWrites::ALL,
                })],
            }),
            ..default()
        }
    }
}

/// The composite pipeline variant a view uses.
#[derive(Component)]
pub struct CompositePipelineId(pub CachedRenderPipelineId);

/// Picks each GI view's composite pipeline variant.
pub fn prepare_composite_pipelines(
    mut commands: Commands,
    views: Query<(
        Entity,
        &ViewTarget,
        &ExtractedTracedGi,
        Has<IndirectOverride>,
    )>,
    pipeline: Res<CompositePipeline>,
    mut pipelines: ResMut<SpecializedRenderPipelines<CompositePipeline>>,
    cache: Res<PipelineCache>,
) {
    for (entity, target, gi, indirect_override) in &views {
        let key = CompositeKey {
            format: target.main_texture_format(),
            replace: gi.settings.debug_view.replaces_image(),
            indirect_override,
        };
        let id = pipelines.specialize(&cache, &pipeline, key);
        commands.entity(entity).insert(CompositePipelineId(id));
    }
}

/// What the composite queries of a view.
#[derive(QueryData)]
pub struct CompositeView {
    /// What every GI pass queries of its view.
    pub view: GiView,
    /// Where Bevy's image is.
    pub target: &'static ViewTarget,
    /// The pipeline variant.
    pub pipeline: &'static CompositePipelineId,
    /// Irradiance that stands in for the method's, if another renderer replaces it.
    pub indirect_override: Option<&'static IndirectOverride>,
    /// The pass's parameters.
    pub params: &'static PassParams<CompositeUniform>,
}

/// Composes a GI view (timed as `render/traced_gi/composite`). The direct-only view and a scene
/// that is not on the GPU leave Bevy's image as it is.
#[allow(clippy::too_many_arguments)]
pub fn composite(
    view: ViewQuery<CompositeView>,
    pipeline: Res<CompositePipeline>,
    pipeline_cache: Res<PipelineCache>,
    scene: Res<GpuScene>,
    recorder: PassRecorder,
    mut ctx: RenderContext,
) {
    let composite = view.into_inner();
    let view = &composite.view;
    let (gi, textures, features) = (view.gi, view.textures, view.features);
    let replace = gi.settings.debug_view.replaces_image();
    // Nothing traced and nothing to show in its place: the indirect term is 0, Bevy's image
    // stands as it is.
    if gi.settings.debug_view == DebugView::DirectOnly
        || scene.bound.is_none()
        || (!features.lit && !replace)
    {
        return;
    }
    recorder.stats.pass(view.camera.id(), "composite", None);
    let (Some(render_pipeline), Some(params)) = (
        pipeline_cache.get_render_pipeline(composite.pipeline.0),
        composite.params.0.binding(),
    ) else {
        return;
    };
    // A replacing renderer's irradiance stands in for the far irradiance, raw and filtered.
    let (raw, filtered) = match composite.indirect_override {
        Some(IndirectOverride {
            irradiance: Some(irradiance),
        }) => (irradiance, irradiance),
        Some(IndirectOverride { irradiance: None }) => return,
        None => {
            let raw = &textures.far_raw.default_view;
            let filtered = textures
                .far_filtered
                .as_ref()
                .map_or(raw, |t| &t.default_view);
            (raw, filtered)
        }
    };
    let inputs = ctx.render_device().create_bind_group(
        "traced_gi_composite",
        &pipeline_cache.get_bind_group_layout(&pipeline.layout),
        &BindGroupEntries::sequential((&textures.ao.default_view, raw, filtered, params)),
    );
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "traced_gi/composite");
    {
        let mut pass = ctx
            .command_encoder()
            .begin_render_pass(&RenderPassDescriptor {
                label: Some("traced_gi_composite"),
                color_attachments: &[Some(composite.target.get_color_attachment())],
                depth_stencil_attachment: None,
                timestamp_writes: recorder.render_timestamps("composite"),
                occlusion_query_set: None,
                multiview_mask: None,
            });
        pass.set_pipeline(render_pipeline);
        pass.set_bind_group(
            0,
            &view.bind_group.0,
            &[view.view_offset.offset, view.gi_offset.0],
        );
        pass.set_bind_group(1, &inputs, &[]);
        pass.draw(0..3, 0..1);
    }
    span.end(ctx.command_encoder());
}
