//! The far field: per-pixel hemisphere rays traced against the scene BVH, with emitters sampled
//! by area and combined by MIS (`shaders/gi/far_trace.wgsl`), with a pipeline specialised on
//! each view's scene features and on whether it reads a world cache ([`super::world_cache`]);
//! and, after the spatiotemporal filter, the pixels its upsample could not resolve, each traced
//! on its own at full resolution ([`far_trace_unresolved`]).

use bevy::{
    ecs::system::SystemParam,
    prelude::*,
    render::{
        GpuResourceAppExt, RenderApp,
        render_resource::{
            BindGroup, BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            BindingResource, Buffer, CachedComputePipelineId, ComputePipelineDescriptor,
            PipelineCache, ShaderStages, ShaderType, SpecializedComputePipeline,
            SpecializedComputePipelines, StorageTextureAccess, TextureSampleType,
            binding_types::{
                storage_buffer_read_only_sized, storage_buffer_sized, texture_2d,
                texture_storage_2d, uniform_buffer,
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
        pass::{Dispatch, GiView, StorageNeeds, Threads, TracePipelineTemplate, run_compute},
        specialization::{SceneFeatures, ViewFeatures},
        stats::RayCounters,
        textures::{FAR_IRRADIANCE_FORMAT, UnresolvedPixels},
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
        let scene = GpuScene::default().layout;
        let needs = StorageNeeds::max(&[
            FarTracePipeline::template(scene.clone(), Handle::default()).storage_needs(),
            UnresolvedTracePipeline::template(scene, Handle::default()).storage_needs(),
        ]);
        if !check_support(app, "the far trace", needs) {
            return;
        }
        app.sub_app_mut(RenderApp)
            .init_resource::<SpecializedComputePipelines<FarTracePipeline>>()
            .init_resource::<SpecializedComputePipelines<UnresolvedTracePipeline>>()
            .init_gpu_resource::<FarTracePipeline>()
            .init_gpu_resource::<UnresolvedTracePipeline>()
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
        far_trace_template("traced_gi_far_trace", "far_trace", 6, scene, shader)
    }
}

impl FromWorld for FarTracePipeline {
    fn from_world(world: &mut World) -> Self {
        Self(far_trace_template_in(world, Self::template))
    }
}

/// The pipeline that traces the pixels the spatiotemporal filter's upsample could not resolve
/// ([`UnresolvedPixels`]), each at full resolution into the filtered irradiance, specialised as
/// the far trace is; its `@group(2)` is the far trace's with the filtered irradiance as the
/// output, and the view's list of unresolved pixels and their history after the rest.
#[derive(Resource)]
pub struct UnresolvedTracePipeline(pub TracePipelineTemplate);

impl UnresolvedTracePipeline {
    /// The template over the scene's layout (`@group(1)`) and `shader`.
    pub fn template(
        scene: BindGroupLayoutDescriptor,
        shader: Handle<Shader>,
    ) -> TracePipelineTemplate {
        far_trace_template(
            "traced_gi_far_trace_unresolved",
            "far_trace_unresolved",
            8,
            scene,
            shader,
        )
    }
}

impl FromWorld for UnresolvedTracePipeline {
    fn from_world(world: &mut World) -> Self {
        Self(far_trace_template_in(world, Self::template))
    }
}

/// A far-trace pass's template: its `@group(2)` is the first `bindings` of the output, the ray
/// counters, the emitters, the parameters, the world cache and its parameters, and the list of
/// unresolved pixels and their history (the unresolved pixels' trace only).
fn far_trace_template(
    label: &'static str,
    entry_point: &'static str,
    bindings: usize,
    scene: BindGroupLayoutDescriptor,
    shader: Handle<Shader>,
) -> TracePipelineTemplate {
    let entries = BindGroupLayoutEntries::sequential(
        ShaderStages::COMPUTE,
        (
            texture_storage_2d(FAR_IRRADIANCE_FORMAT, StorageTextureAccess::WriteOnly),
            storage_buffer_sized(false, None),
            storage_buffer_read_only_sized(false, None),
            uniform_buffer::<FarTraceUniform>(false),
            storage_buffer_sized(false, None),
            uniform_buffer::<WorldCacheUniform>(false),
            texture_2d(TextureSampleType::Uint),
            texture_2d(TextureSampleType::Float { filterable: false }),
        ),
    );
    TracePipelineTemplate {
        label,
        entry_point,
        layout: BindGroupLayoutDescriptor::new(label, &entries[..bindings]),
        scene,
        shader,
    }
}

/// `template` over the render world's scene layout and the far trace's shader.
fn far_trace_template_in(
    world: &mut World,
    template: fn(BindGroupLayoutDescriptor, Handle<Shader>) -> TracePipelineTemplate,
) -> TracePipelineTemplate {
    let scene = world.resource::<GpuScene>().layout.clone();
    template(scene, shaders::far_trace::load(world))
}

/// What a far-trace variant is specialised on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FarTraceKey {
    /// The scene's features (the hit shading's defs).
    pub features: SceneFeatures,
    /// Hits reflect the view's world cache (`WORLD_CACHE`).
    pub world_cache: bool,
}

impl FarTraceKey {
    fn descriptor(self, template: &TracePipelineTemplate) -> ComputePipelineDescriptor {
        let defs = if self.world_cache {
            vec!["WORLD_CACHE".into()]
        } else {
            Vec::new()
        };
        template.descriptor(self.features, defs)
    }
}

impl SpecializedComputePipeline for FarTracePipeline {
    type Key = FarTraceKey;

    fn specialize(&self, key: FarTraceKey) -> ComputePipelineDescriptor {
        key.descriptor(&self.0)
    }
}

impl SpecializedComputePipeline for UnresolvedTracePipeline {
    type Key = FarTraceKey;

    fn specialize(&self, key: FarTraceKey) -> ComputePipelineDescriptor {
        key.descriptor(&self.0)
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

/// The far-trace pipeline variants a view uses: the trace's and that of its unresolved pixels.
#[derive(Component)]
pub struct FarTracePipelineId {
    /// The far trace's.
    pub trace: CachedComputePipelineId,
    /// The unresolved pixels' ([`UnresolvedTracePipeline`]).
    pub unresolved: CachedComputePipelineId,
}

/// Picks each GI view's far-trace variants from its features.
pub fn prepare_far_trace_pipelines(
    mut commands: Commands,
    views: Query<(Entity, &ViewFeatures)>,
    trace: Res<FarTracePipeline>,
    unresolved: Res<UnresolvedTracePipeline>,
    mut traces: ResMut<SpecializedComputePipelines<FarTracePipeline>>,
    mut unresolved_traces: ResMut<SpecializedComputePipelines<UnresolvedTracePipeline>>,
    cache: Res<PipelineCache>,
) {
    for (entity, features) in &views {
        let key = FarTraceKey {
            features: features.pipeline,
            world_cache: features.world_cache,
        };
        commands.entity(entity).insert(FarTracePipelineId {
            trace: traces.specialize(&cache, &trace, key),
            unresolved: unresolved_traces.specialize(&cache, &unresolved, key),
        });
    }
}

/// What both far-trace passes read besides their view and pipeline.
#[derive(SystemParam)]
pub struct FarTraceResources<'w> {
    placeholder: Res<'w, WorldCachePlaceholder>,
    pipeline_cache: Res<'w, PipelineCache>,
    scene: Res<'w, GpuScene>,
    emitters: Res<'w, SceneEmitters>,
    counters: Res<'w, RayCounters>,
}

/// What both far-trace passes bind besides their output and the list: the ray counters, the
/// emitters, the parameters and the world cache (a one-slot stand-in without one: one bounce).
struct TraceBindings<'a> {
    scene: &'a BindGroup,
    counters: BindingResource<'a>,
    emitters: BindingResource<'a>,
    params: BindingResource<'a>,
    cells: &'a Buffer,
    cache_params: &'a Buffer,
}

impl<'a> TraceBindings<'a> {
    fn new(
        features: &ViewFeatures,
        params: &'a PassParams<FarTraceUniform>,
        cache: Option<&'a WorldCache>,
        resources: &'a FarTraceResources,
    ) -> Option<Self> {
        let (cells, cache_params) = match cache.and_then(WorldCache::bindings) {
            Some(bindings) if features.world_cache => bindings,
            _ => (
                &resources.placeholder.cells,
                resources.placeholder.params.buffer()?,
            ),
        };
        Some(Self {
            scene: resources.scene.bound.as_ref()?,
            counters: resources.counters.buffer.as_entire_binding(),
            emitters: resources.emitters.buffer()?.as_entire_binding(),
            params: params.0.binding()?,
            cells,
            cache_params,
        })
    }
}

/// Traces the far field for a GI view (timed as `render/traced_gi/far_trace`). Nothing is
/// traced without a scene on the GPU (over the adapter's limits) or when nothing in the scene
/// gives light (the far field is 0 then).
pub fn far_trace(
    view: ViewQuery<(
        GiView,
        &FarTracePipelineId,
        &PassParams<FarTraceUniform>,
        Option<&WorldCache>,
    )>,
    pipeline: Res<FarTracePipeline>,
    resources: FarTraceResources,
    recorder: PassRecorder,
    mut ctx: RenderContext,
) {
    let (view, id, params, cache) = view.into_inner();
    let features = view.features;
    if !features.far_trace {
        return;
    }
    let (Some(compute), Some(bindings)) = (
        resources.pipeline_cache.get_compute_pipeline(id.trace),
        TraceBindings::new(features, params, cache, &resources),
    ) else {
        return;
    };
    let textures = view.textures;
    let output = ctx.render_device().create_bind_group(
        "traced_gi_far_trace",
        &resources
            .pipeline_cache
            .get_bind_group_layout(&pipeline.0.layout),
        &BindGroupEntries::sequential((
            &textures.far_raw.default_view,
            bindings.counters,
            bindings.emitters,
            bindings.params,
            bindings.cells.as_entire_binding(),
            bindings.cache_params.as_entire_binding(),
        )),
    );
    run_compute(
        &mut ctx,
        "far_trace",
        &view,
        &[Dispatch {
            pipeline: compute,
            groups: vec![bindings.scene, &output],
            threads: Threads::Grid(textures.trace_size),
        }],
        &recorder,
        Some(features.pipeline),
    );
}

/// Traces the pixels that the spatiotemporal filter's upsample listed as unresolved, each on its
/// own at full resolution into the filtered irradiance (timed as
/// `render/traced_gi/far_trace_unresolved`), after the filter ran this frame.
#[allow(clippy::type_complexity)]
pub fn far_trace_unresolved(
    view: ViewQuery<(
        GiView,
        &FarTracePipelineId,
        &PassParams<FarTraceUniform>,
        Option<&WorldCache>,
        &UnresolvedPixels,
    )>,
    pipeline: Res<UnresolvedTracePipeline>,
    resources: FarTraceResources,
    recorder: PassRecorder,
    mut ctx: RenderContext,
) {
    let (view, id, params, cache, unresolved) = view.into_inner();
    let features = view.features;
    if !features.far_trace || !recorder.stats.ran(view.camera.id(), "far_filter") {
        return;
    }
    let (Some(compute), Some(bindings), Some(filtered)) = (
        resources.pipeline_cache.get_compute_pipeline(id.unresolved),
        TraceBindings::new(features, params, cache, &resources),
        view.textures.far_filtered.as_ref(),
    ) else {
        return;
    };
    let output = ctx.render_device().create_bind_group(
        "traced_gi_far_trace_unresolved",
        &resources
            .pipeline_cache
            .get_bind_group_layout(&pipeline.0.layout),
        &BindGroupEntries::sequential((
            &filtered.default_view,
            bindings.counters,
            bindings.emitters,
            bindings.params,
            bindings.cells.as_entire_binding(),
            bindings.cache_params.as_entire_binding(),
            &unresolved.list_view,
            &unresolved.history_view,
        )),
    );
    run_compute(
        &mut ctx,
        "far_trace_unresolved",
        &view,
        &[Dispatch {
            pipeline: compute,
            groups: vec![bindings.scene, &output],
            threads: Threads::Indirect(&unresolved.dispatch),
        }],
        &recorder,
        Some(features.pipeline),
    );
}
