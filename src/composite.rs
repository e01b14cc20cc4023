//! Composition: Bevy's lit image + albedo × AO × filtered far irradiance / π, or one of the
//! paper's figure-2 debug views in place of the image (`shaders/composite.wgsl`).

use bevy::{
    asset::{embedded_asset, load_embedded_asset},
    core_pipeline::FullscreenShader,
    prelude::*,
    render::{
        diagnostic::RecordDiagnostics,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, BlendComponent,
            BlendFactor, BlendOperation, BlendState, CachedRenderPipelineId, ColorTargetState,
            ColorWrites, FragmentState, PipelineCache, RenderPassDescriptor,
            RenderPipelineDescriptor, ShaderStages, SpecializedRenderPipeline,
            SpecializedRenderPipelines, TextureFormat, TextureSampleType,
            binding_types::texture_2d,
        },
        renderer::{RenderContext, ViewQuery},
        sync_world::MainEntity,
        view::{ViewTarget, ViewUniformOffset},
    },
};

use crate::{
    features::ViewFeatures,
    reference::ReferenceAccumulation,
    scene::extract::GpuScene,
    settings::DebugView,
    stats::TracedGiStats,
    view::{
        ExtractedTracedGi, TracedGiUniformOffset, TracedGiViewBindGroup, TracedGiViewTextures,
        common_layout,
    },
};

pub(crate) fn register_shader(app: &mut App) {
    embedded_asset!(app, "../shaders/composite.wgsl");
}

/// The composite pipeline, specialised by target format and blend mode.
#[derive(Resource)]
pub struct CompositePipeline {
    /// `@group(1)`: AO, raw and filtered far irradiance.
    pub layout: BindGroupLayoutDescriptor,
    shader: Handle<Shader>,
    fullscreen: FullscreenShader,
}

impl FromWorld for CompositePipeline {
    fn from_world(world: &mut World) -> Self {
        let texture = || texture_2d(TextureSampleType::Float { filterable: false });
        Self {
            layout: BindGroupLayoutDescriptor::new(
                "traced_gi_composite",
                &BindGroupLayoutEntries::sequential(
                    ShaderStages::FRAGMENT,
                    (texture(), texture(), texture()),
                ),
            ),
            shader: load_embedded_asset!(world, "../shaders/composite.wgsl"),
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
                entry_point: Some("composite".into()),
                targets: vec![Some(ColorTargetState {
                    format: key.format,
                    blend: (!key.replace).then_some(BlendState {
                        color: add,
                        alpha: keep,
                    }),
                    write_mask: ColorWrites::ALL,
                })],
                ..default()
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
    views: Query<(Entity, &ViewTarget, &ExtractedTracedGi)>,
    pipeline: Res<CompositePipeline>,
    mut pipelines: ResMut<SpecializedRenderPipelines<CompositePipeline>>,
    cache: Res<PipelineCache>,
) {
    for (entity, target, gi) in &views {
        let key = CompositeKey {
            format: target.main_texture_format(),
            replace: gi.settings.debug_view.replaces_image(),
        };
        let id = pipelines.specialize(&cache, &pipeline, key);
        commands.entity(entity).insert(CompositePipelineId(id));
    }
}

/// What the composite queries of a view.
pub type CompositeView = (
    &'static ExtractedTracedGi,
    &'static ViewTarget,
    &'static TracedGiViewTextures,
    &'static TracedGiViewBindGroup,
    &'static ViewUniformOffset,
    &'static TracedGiUniformOffset,
    &'static CompositePipelineId,
    Option<&'static ReferenceAccumulation>,
    (&'static MainEntity, &'static ViewFeatures),
);

/// Composes a GI view (timed as `render/traced_gi/composite`). The direct-only view and a scene
/// that is not on the GPU leave Bevy's image as it is.
#[allow(clippy::too_many_arguments)]
pub fn composite(
    view: ViewQuery<CompositeView>,
    pipeline: Res<CompositePipeline>,
    pipeline_cache: Res<PipelineCache>,
    scene: Res<GpuScene>,
    stats: Res<TracedGiStats>,
    mut ctx: RenderContext,
) {
    let (gi, target, textures, common, view_offset, gi_offset, id, reference, (camera, features)) =
        view.into_inner();
    let replace = gi.settings.debug_view.replaces_image();
    // Nothing traced and nothing to show in its place: the indirect term is 0, Bevy's image
    // stands as it is.
    if gi.settings.debug_view == DebugView::DirectOnly
        || scene.bound.is_none()
        || (!features.trace && !replace)
    {
        return;
    }
    stats.pass(camera.id(), "composite", None);
    let Some(render_pipeline) = pipeline_cache.get_render_pipeline(id.0) else {
        return;
    };
    // In reference mode the reference stands in for the far irradiance, raw and filtered.
    let (raw, filtered) = match reference {
        Some(r) => (&r.view, &r.view),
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
        &BindGroupEntries::sequential((&textures.ao.default_view, raw, filtered)),
    );
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "traced_gi/composite");
    {
        let mut pass = ctx
            .command_encoder()
            .begin_render_pass(&RenderPassDescriptor {
                label: Some("traced_gi_composite"),
                color_attachments: &[Some(target.get_color_attachment())],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
        pass.set_pipeline(render_pipeline);
        pass.set_bind_group(0, &common.0, &[view_offset.offset, gi_offset.0]);
        pass.set_bind_group(1, &inputs, &[]);
        pass.draw(0..3, 0..1);
    }
    span.end(ctx.command_encoder());
}
