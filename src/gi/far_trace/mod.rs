//! The far field: per-pixel hemisphere rays traced against the scene BVH, with emitters sampled
//! by area and combined by MIS (`shaders/gi/far_trace.wgsl`), with a pipeline specialised on
//! each view's scene features and on whether it reads a world cache ([`super::world_cache`]).

use bevy::{
    prelude::*,
    render::{
        GpuResourceAppExt, RenderApp,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            CachedComputePipelineId, ComputePipelineDescriptor, PipelineCache, ShaderStages,
            ShaderType, SpecializedComputePipeline, SpecializedComputePipelines,
            StorageTextureAccess,
            binding_types::{
                storage_buffer_read_only_sized, storage_buffer_sized, texture_storage_2d,
                uniform_buffer,
            },
        },
        renderer::{RenderContext, ViewQuery},
    },
};

use super::world_cache::{WorldCache, WorldCachePlaceholder, WorldCacheUniform};
use crate::{
    lighting::emitters::SceneEmitters,
    render::{
        GiPrepareSystems, check_support,
        pass::PassRecorder,
        pass::{Dispatch, GiView, TracePipelineTemplate, run_compute},
        specialization::{SceneFeatures, ViewFeatures},
        stats::RayCounters,
        textures::FAR_IRRADIANCE_FORMAT,
        uniform::{PassParams, PassUniform, prepare_pass_params},
        view::ExtractedTracedGi,
    },
    scene::GpuScene,
    settings::DebugView,
    shaders,
};

/// The far field: its shader, pipelines and the system that picks each view's variant.
pub struct FarTracePlugin;

impl Plugin for FarTracePlugin {
    fn build(&self, app: &mut App) {
        shaders::far_trace::register(app);
    }

    fn finish(&self, app: &mut App) {
        let needs = FarTracePipeline::template(GpuScene::default().layout, Handle::default())
            .storage_needs();
        if !check_support(app, "the far trace", needs) {
            return;
        }
        app.sub_app_mut(RenderApp)
            .init_resource::<SpecializedComputePipelines<FarTracePipeline>>()
            .init_gpu_resource::<FarTracePipeline>()
            .add_systems(
                bevy::render::Render,
                (
                    prepare_pass_params::<FarTraceUniform>.in_set(GiPrepareSystems::Views),
                    prepare_far_trace_pipelines
                        .in_set(bevy::render::RenderSystems::PrepareBindGroups),
                ),
            );
    }
}

/// The far-trace pipeline, specialised on [`FarTraceKey`]; its `@group(2)` is the raw far
/// irradiance output, the ray counters, the emitter list, its parameters, and the view's world
/// cache with its parameters.
#[derive(Resource)]
pub struct FarTracePipeline(pub TracePipelineTemplate);

impl FarTracePipeline {
    /// The template over the scene's layout (`@group(1)`) and `shader`.
    pub fn template(
        scene: BindGroupLayoutDescriptor,
        shader: Handle<Shader>,
    ) -> TracePipelineTemplate {
        TracePipelineTemplate {
            label: "traced_gi_far_trace",
            entry_point: "far_trace",
            layout: BindGroupLayoutDescriptor::new(
                "traced_gi_far_trace",
                &BindGroupLayoutEntries::sequential(
                    ShaderStages::COMPUTE,
                    (
                        texture_storage_2d(FAR_IRRADIANCE_FORMAT, StorageTextureAccess::WriteOnly),
                        storage_buffer_sized(false, None),
                        storage_buffer_read_only_sized(false, None),
                        uniform_buffer::<FarTraceUniform>(false),
                        storage_buffer_sized(false, None),
                        uniform_buffer::<WorldCacheUniform>(false),
                    ),
                ),
            ),
            scene,
            shader,
        }
    }
}

impl FromWorld for FarTracePipeline {
    fn from_world(world: &mut World) -> Self {
        let scene = world.resource::<GpuScene>().layout.clone();
        Self(Self::template(scene, shaders::far_trace::load(world)))
    }
}

/// What a far-trace variant is specialised on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FarTraceKey {
    /// The scene's features (the hit shading's defs).
    pub features: SceneFeatures,
    /// Hits reflect the view's world cache (`WORLD_CACHE`).
    pub world_cache: bool,
}

impl SpecializedComputePipeline for FarTracePipeline {
    type Key = FarTraceKey;

    fn specialize(&self, key: FarTraceKey) -> ComputePipelineDescriptor {
        let defs = if key.world_cache {
            vec!["WORLD_CACHE".into()]
        } else {
            Vec::new()
        };
        self.0.descriptor(key.features, defs)
    }
}

/// The far trace's parameters (`FarTraceParams` in `shaders/gi/far_trace.wgsl`).
#[derive(Clone, Copy, Debug, ShaderType)]
pub struct FarTraceUniform {
    /// Far rays per traced pixel.
    pub rays_per_pixel: u32,
    /// 1 when emitters are sampled too ([`crate::TracedGi::sample_emitters`]).
    pub sample_emitters: u32,
    /// 1 to write the world cache's irradiance at each pixel instead of tracing
    /// ([`DebugView::WorldCache`]).
    pub show_world_cache: u32,
}

impl PassUniform for FarTraceUniform {
    fn for_view(gi: &ExtractedTracedGi, _features: &ViewFeatures) -> Self {
        let s = &gi.settings;
        Self {
            rays_per_pixel: s.clamped_rays_per_pixel(),
            sample_emitters: s.sample_emitters as u32,
            show_world_cache: (s.debug_view == DebugView::WorldCache) as u32,
        }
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
        let key = FarTraceKey {
            features: features.pipeline,
            world_cache: features.world_cache,
        };
        let id = pipelines.specialize(&cache, &pipeline, key);
        commands.entity(entity).insert(FarTracePipelineId(id));
    }
}

/// Traces the far field for a GI view (timed as `render/traced_gi/far_trace`). Nothing is
/// traced without a scene on the GPU (over the adapter's limits) or when nothing in the scene
/// gives light (the far field is 0 then).
#[allow(clippy::too_many_arguments)]
pub fn far_trace(
    view: ViewQuery<(
        GiView,
        &FarTracePipelineId,
        &PassParams<FarTraceUniform>,
        Option<&WorldCache>,
    )>,
    pipeline: Res<FarTracePipeline>,
    placeholder: Res<WorldCachePlaceholder>,
    pipeline_cache: Res<PipelineCache>,
    scene: Res<GpuScene>,
    emitters: Res<SceneEmitters>,
    counters: Res<RayCounters>,
    recorder: PassRecorder,
    mut ctx: RenderContext,
) {
    let (view, id, params, cache) = view.into_inner();
    let features = view.features;
    if !features.far_trace {
        return;
    }
    // Without a cache (one bounce) the pipeline reads none: a one-slot stand-in fills the
    // layout.
    let cache = match cache.and_then(WorldCache::bindings) {
        Some(bindings) if features.world_cache => Some(bindings),
        _ => placeholder.params.buffer().map(|p| (&placeholder.cells, p)),
    };
    let (
        Some(compute),
        Some(scene_group),
        Some(emitters),
        Some(params),
        Some((cells, cache_params)),
    ) = (
        pipeline_cache.get_compute_pipeline(id.0),
        scene.bound.as_ref(),
        emitters.buffer(),
        params.0.binding(),
        cache,
    )
    else {
        return;
    };
    let textures = view.textures;
    let output = ctx.render_device().create_bind_group(
        "traced_gi_far_trace",
        &pipeline_cache.get_bind_group_layout(&pipeline.0.layout),
        &BindGroupEntries::sequential((
            &textures.far_raw.default_view,
            counters.buffer.as_entire_binding(),
            emitters.as_entire_binding(),
            params,
            cells.as_entire_binding(),
            cache_params.as_entire_binding(),
        )),
    );
    run_compute(
        &mut ctx,
        "far_trace",
        &view,
        &[Dispatch {
            pipeline: compute,
            groups: vec![scene_group, &output],
            threads: textures.trace_size,
        }],
        &recorder,
        Some(features.pipeline),
    );
}
