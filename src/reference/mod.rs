//! The ground truth: a path-traced reference of the indirect diffuse irradiance at every pixel,
//! accumulated over frames (`shaders/reference/path_tracer.wgsl`), and an independent CPU estimate of the same
//! quantity ([`cpu`]).
//!
//! Add [`TracedGiReference`] to a [`TracedGi`] camera and the method's passes (HBAO, far trace,
//! filter) stop for that camera; the reference takes the far irradiance's place in the composite,
//! with no AO. Every debug view still works: `RawFarIrradiance` shows the reference irradiance,
//! [`DebugView::StandardError`](crate::DebugView::StandardError) its standard error. The
//! accumulation restarts whenever the camera, the scene, the lights, the sky, the exposure or the
//! reference settings change; [`TracedGiReferenceProgress`] says how far it got.
//!
//! One bounce ([`TracedGiReference::one_bounce`]) is exactly what the method's far field
//! estimates, so the difference between the two is the method's error; many bounces
//! ([`TracedGiReference::multi_bounce`]) is full diffuse GI, what one bounce leaves out.

pub mod cpu;

use std::sync::{Arc, Mutex};

use bevy::{
    core_pipeline::schedule::{Core3d, Core3dSystems},
    platform::collections::HashMap,
    prelude::*,
    render::{
        Extract, ExtractSchedule, GpuResourceAppExt, Render, RenderApp, RenderSystems,
        camera::ExtractedCamera,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, Buffer,
            BufferDescriptor, BufferUsages, CachedComputePipelineId, ComputePipelineDescriptor,
            Extent3d, PipelineCache, ShaderStages, ShaderType, SpecializedComputePipeline,
            SpecializedComputePipelines, StorageTextureAccess, Texture, TextureDescriptor,
            TextureDimension, TextureFormat, TextureUsages, TextureView, UniformBuffer,
            binding_types::{
                storage_buffer_read_only_sized, storage_buffer_sized, texture_storage_2d,
                uniform_buffer,
            },
        },
        renderer::{RenderContext, RenderDevice, RenderQueue, ViewQuery},
        sync_world::{MainEntity, RenderEntity},
        view::ExtractedView,
    },
};

use crate::{
    lighting::{emitters::SceneEmitters, lights::GpuLights},
    render::{
        GiPrepareSystems,
        pass::PassRecorder,
        pass::{Dispatch, GiView, Threads, TracePipelineTemplate, run_compute},
        specialization::{SceneFeatures, ViewFeatures},
        stats::RayCounters,
        view::{ExtractedTracedGi, GiSupport, IndirectOverride, ViewEnvironment, gi_is_on},
    },
    scene::GpuScene,
    settings::TracedGi,
    shaders,
};

/// The reference renderer: cameras with [`TracedGiReference`] get it in place of the method.
pub struct ReferencePlugin;

impl Plugin for ReferencePlugin {
    fn build(&self, app: &mut App) {
        shaders::path_tracer::register(app);
        app.register_type::<TracedGiReference>()
            .init_resource::<TracedGiReferenceProgress>();
    }

    fn finish(&self, app: &mut App) {
        let progress = app.world().resource::<TracedGiReferenceProgress>().clone();
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        let needs = ReferencePipeline::template(GpuScene::default().layout, Handle::default())
            .storage_needs();
        let limits = render_app.world().resource::<RenderDevice>().limits();
        if let Some(refusal) = needs.refusal(&limits) {
            // The method does not need the reference: cameras asking for it keep the method.
            warn!("traced GI: the reference renderer is off, it {refusal}");
            return;
        }
        render_app
            .insert_resource(progress)
            .init_resource::<SpecializedComputePipelines<ReferencePipeline>>()
            .init_gpu_resource::<ReferencePipeline>()
            .add_systems(
                ExtractSchedule,
                extract_reference.after(crate::render::view::extract_traced_gi),
            )
            .add_systems(
                Render,
                prepare_reference
                    .after(GiPrepareSystems::Features)
                    .in_set(RenderSystems::PrepareResources),
            )
            .add_systems(
                Core3d,
                reference
                    .after(Core3dSystems::Prepass)
                    .before(Core3dSystems::MainPass),
            );
    }
}

/// A reference camera's settings in the render world (present while its GI is on).
#[derive(Component, Clone, Debug)]
pub struct ExtractedReference(pub TracedGiReference);

/// The reference's own parameters (`ReferenceParams` in `shaders/reference/path_tracer.wgsl`).
#[derive(Clone, Copy, Debug, Default, ShaderType)]
pub struct ReferenceUniform {
    /// Path vertices per path.
    pub bounces: u32,
    /// Paths per pixel each dispatch adds (1, or 0 to only write the output).
    pub samples: u32,
    /// Seed of its random numbers.
    pub seed: u32,
}

/// What reference extraction reads of a camera.
type ReferenceCameras = Query<
    'static,
    'static,
    (
        RenderEntity,
        &'static Camera,
        Option<&'static TracedGi>,
        Option<&'static TracedGiReference>,
    ),
    With<Camera3d>,
>;

/// Copies each GI camera's reference settings into the render world, and with them the slot
/// ([`IndirectOverride`]) that turns the method's passes off for it.
pub fn extract_reference(
    mut commands: Commands,
    cameras: Extract<ReferenceCameras>,
    scene: Option<Res<GpuScene>>,
    support: Res<GiSupport>,
) {
    for (entity, camera, gi, reference) in &cameras {
        let mut target = commands.entity(entity);
        match reference {
            Some(r) if gi_is_on(camera, gi, scene.as_deref(), &support) => {
                target
                    .insert(ExtractedReference(r.clone()))
                    .insert_if_new(IndirectOverride::default());
            }
            _ => {
                target.remove::<(ExtractedReference, IndirectOverride, ReferenceAccumulation)>();
            }
        }
    }
}

/// Replaces the method with a progressive path-traced reference on this camera.
///
/// The reference traces full resolution with independent random numbers, so its error falls as
/// 1/√samples and its standard error is known per pixel. Each frame adds `samples_per_frame`
/// paths per pixel until `max_samples`; then it stops tracing and keeps the image.
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default, Clone)]
#[require(TracedGi)]
pub struct TracedGiReference {
    /// Path vertices that add light: 1 is one bounce (the method's far field); more adds
    /// interreflections, with Russian roulette after the third. At most
    /// [`Self::MAX_BOUNCES`].
    pub bounces: u32,
    /// Paths per pixel each frame adds (1 to 1024): more converges in fewer frames, each longer.
    pub samples_per_frame: u32,
    /// Paths per pixel after which the reference stops.
    pub max_samples: u32,
    /// Seed of the random numbers: two seeds give two independent references.
    pub seed: u32,
}

impl Default for TracedGiReference {
    fn default() -> Self {
        Self::one_bounce()
    }
}

impl TracedGiReference {
    /// The most path vertices a reference traces (Russian roulette ends paths long before).
    pub const MAX_BOUNCES: u32 = 64;
    /// Paths per pixel the default reference accumulates.
    /// At 16,384 the Cornell box's standard error is 0.8% of its mean (1.6% at 4,096: the
    /// ceiling's hot spot above the point light makes one-bounce paths noisy).
    pub const DEFAULT_MAX_SAMPLES: u32 = 16384;

    /// One bounce: the far-field quantity the method estimates, converged.
    pub fn one_bounce() -> Self {
        Self {
            bounces: 1,
            samples_per_frame: 64,
            max_samples: Self::DEFAULT_MAX_SAMPLES,
            seed: 0,
        }
    }

    /// Diffuse interreflections to convergence ([`Self::MAX_BOUNCES`] at most).
    pub fn multi_bounce() -> Self {
        Self {
            bounces: Self::MAX_BOUNCES,
            ..Self::one_bounce()
        }
    }

    /// `bounces` clamped to 1..=[`Self::MAX_BOUNCES`].
    pub fn clamped_bounces(&self) -> u32 {
        self.bounces.clamp(1, Self::MAX_BOUNCES)
    }
}

/// Paths per pixel each reference camera has accumulated, readable in the main world (the render
/// world writes it). Cameras without a reference are absent.
#[derive(Resource, Clone, Default)]
pub struct TracedGiReferenceProgress(Arc<Mutex<HashMap<Entity, u32>>>);

impl TracedGiReferenceProgress {
    /// Paths per pixel `camera`'s reference has accumulated since it last restarted.
    pub fn samples(&self, camera: Entity) -> Option<u32> {
        self.0.lock().ok()?.get(&camera).copied()
    }
}

/// Everything the reference depends on: when any of it changes, accumulation restarts.
#[derive(Clone, Debug, PartialEq)]
struct ReferenceKey {
    world_from_view: Mat4,
    clip_from_view: Mat4,
    size: UVec2,
    exposure: f32,
    scene_generation: u64,
    lights_generation: u64,
    sky_radiance: Vec3,
    environment: Option<ViewEnvironment>,
    bounces: u32,
    seed: u32,
}

/// A reference camera's accumulation (render world). Its presence turns the method's passes off.
#[derive(Component)]
pub struct ReferenceAccumulation {
    key: ReferenceKey,
    /// Per pixel: (Σ irradiance, samples) and (Σ luminance², ..).
    buffer: Buffer,
    /// Mean irradiance and the standard error of its luminance (`Rgba32Float`).
    texture: Texture,
    /// View of the output texture, what the composite reads.
    pub view: TextureView,
    /// Paths per pixel accumulated, this frame's included.
    pub samples: u32,
    /// Paths per pixel this frame adds.
    pub frame_samples: u32,
    /// Whether the buffer must be cleared before this frame's dispatch.
    clear: bool,
    /// The pipeline variant for the view's scene features.
    pipeline: CachedComputePipelineId,
    /// This frame's [`ReferenceUniform`].
    params: UniformBuffer<ReferenceUniform>,
}

/// Bytes of accumulation per pixel: two `vec4<f32>`.
const ACCUMULATION_BYTES_PER_PIXEL: u64 = 32;

/// Format of the reference output: f32, so error metrics see no fp16 rounding.
pub const REFERENCE_FORMAT: TextureFormat = TextureFormat::Rgba32Float;

/// What preparing the reference queries of a view.
type ReferenceView = (
    Entity,
    &'static MainEntity,
    &'static ExtractedCamera,
    &'static ExtractedView,
    &'static ExtractedTracedGi,
    &'static ExtractedReference,
    &'static ViewFeatures,
    &'static mut IndirectOverride,
    Option<&'static mut ReferenceAccumulation>,
);

/// Creates, restarts and advances each reference camera's accumulation.
#[allow(clippy::too_many_arguments)]
pub fn prepare_reference(
    mut commands: Commands,
    mut views: Query<ReferenceView>,
    scene: Res<GpuScene>,
    lights: Res<GpuLights>,
    pipeline: Res<ReferencePipeline>,
    mut pipelines: ResMut<SpecializedComputePipelines<ReferencePipeline>>,
    pipeline_cache: Res<PipelineCache>,
    progress: Res<TracedGiReferenceProgress>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    let Ok(mut progress) = progress.0.lock() else {
        return;
    };
    progress.clear();
    for (entity, main, camera, view, gi, reference, features, mut slot, accumulation) in &mut views
    {
        let reference = &reference.0;
        let Some(size) = camera.physical_viewport_size else {
            continue;
        };
        let key = ReferenceKey {
            world_from_view: view.world_from_view.to_matrix(),
            clip_from_view: view.clip_from_view,
            size,
            exposure: camera.exposure,
            scene_generation: scene.generation,
            lights_generation: lights.generation,
            sky_radiance: gi.sky_radiance,
            environment: gi.environment,
            bounces: reference.clamped_bounces(),
            seed: reference.seed,
        };
        let id = pipelines.specialize(&pipeline_cache, &pipeline, features.pipeline);
        let ready = scene.bound.is_some() && pipeline_cache.get_compute_pipeline(id).is_some();
        let advance = |a: &mut ReferenceAccumulation| {
            a.pipeline = id;
            if !features.lit && scene.uploads > 0 {
                // Nothing in the (built) scene gives light: the reference is exactly 0,
                // converged at once.
                a.frame_samples = 0;
                a.samples = reference.max_samples;
                return;
            }
            a.frame_samples = if ready {
                reference
                    .samples_per_frame
                    .clamp(1, 1024)
                    .min(reference.max_samples.saturating_sub(a.samples))
            } else {
                0
            };
            a.samples += a.frame_samples;
            a.params.set(ReferenceUniform {
                bounces: reference.clamped_bounces(),
                // Each of the frame's dispatches adds one path.
                samples: a.frame_samples.min(1),
                seed: reference.seed,
            });
            a.params.write_buffer(&device, &queue);
        };
        match accumulation {
            Some(mut a) if a.key.size == size => {
                if a.key != key {
                    a.key = key;
                    a.samples = 0;
                    a.clear = true;
                } else {
                    a.clear = false;
                }
                advance(&mut a);
                progress.insert(main.id(), a.samples);
                slot.irradiance = Some(a.view.clone());
            }
            _ => {
                let mut a = new_accumulation(&device, key, size, id);
                advance(&mut a);
                progress.insert(main.id(), a.samples);
                slot.irradiance = Some(a.view.clone());
                commands.entity(entity).insert(a);
            }
        }
    }
}

fn new_accumulation(
    device: &RenderDevice,
    key: ReferenceKey,
    size: UVec2,
    pipeline: CachedComputePipelineId,
) -> ReferenceAccumulation {
    let pixels = size.x as u64 * size.y as u64;
    // wgpu zero-initialises new buffers.
    let buffer = device.create_buffer(&BufferDescriptor {
        label: Some("traced_gi_reference_accumulation"),
        size: (pixels * ACCUMULATION_BYTES_PER_PIXEL).max(ACCUMULATION_BYTES_PER_PIXEL),
        usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let texture = device.create_texture(&TextureDescriptor {
        label: Some("traced_gi_reference_irradiance"),
        size: Extent3d {
            width: size.x.max(1),
            height: size.y.max(1),
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: TextureDimension::D2,
        format: REFERENCE_FORMAT,
        usage: TextureUsages::STORAGE_BINDING | TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    let view = texture.create_view(&default());
    ReferenceAccumulation {
        key,
        buffer,
        texture,
        view,
        samples: 0,
        frame_samples: 0,
        // New buffers start at zero, but the first frame's dispatch must still write the texture.
        clear: true,
        pipeline,
        params: UniformBuffer::default(),
    }
}

/// The reference pipeline, specialised on [`SceneFeatures`] like the far trace; its `@group(2)`
/// is the accumulation buffer, the output texture, the emitter list and the ray counters.
#[derive(Resource)]
pub struct ReferencePipeline(pub TracePipelineTemplate);

impl SpecializedComputePipeline for ReferencePipeline {
    type Key = SceneFeatures;

    fn specialize(&self, key: SceneFeatures) -> ComputePipelineDescriptor {
        self.0.descriptor(key, Vec::new())
    }
}

impl ReferencePipeline {
    /// The template over the scene's layout (`@group(1)`) and `shader`.
    pub fn template(
        scene: BindGroupLayoutDescriptor,
        shader: Handle<Shader>,
    ) -> TracePipelineTemplate {
        let layout = BindGroupLayoutDescriptor::new(
            "traced_gi_reference",
            &BindGroupLayoutEntries::sequential(
                ShaderStages::COMPUTE,
                (
                    storage_buffer_sized(false, None),
                    texture_storage_2d(REFERENCE_FORMAT, StorageTextureAccess::WriteOnly),
                    storage_buffer_read_only_sized(false, None),
                    storage_buffer_sized(false, None),
                    uniform_buffer::<ReferenceUniform>(false),
                ),
            ),
        );
        TracePipelineTemplate {
            label: "traced_gi_reference",
            entry_point: "reference",
            layout,
            scene,
            shader,
        }
    }
}

impl FromWorld for ReferencePipeline {
    fn from_world(world: &mut World) -> Self {
        let scene = world.resource::<GpuScene>().layout.clone();
        Self(Self::template(scene, shaders::path_tracer::load(world)))
    }
}

/// Adds this frame's paths to a reference camera's accumulation (timed as
/// `render/traced_gi/reference`). Once converged it traces nothing.
#[allow(clippy::too_many_arguments)]
pub fn reference(
    view: ViewQuery<(GiView, &ReferenceAccumulation)>,
    pipeline: Res<ReferencePipeline>,
    pipeline_cache: Res<PipelineCache>,
    scene: Res<GpuScene>,
    emitters: Res<SceneEmitters>,
    counters: Res<RayCounters>,
    recorder: PassRecorder,
    mut ctx: RenderContext,
) {
    let (view, accumulation) = view.into_inner();
    if accumulation.frame_samples == 0 && !accumulation.clear {
        return;
    }
    let (Some(compute), Some(scene_group), Some(emitters), Some(params)) = (
        pipeline_cache.get_compute_pipeline(accumulation.pipeline),
        scene.bound.as_ref(),
        emitters.buffer(),
        accumulation.params.binding(),
    ) else {
        return;
    };
    if accumulation.clear {
        ctx.command_encoder()
            .clear_buffer(&accumulation.buffer, 0, None);
    }
    let output = ctx.render_device().create_bind_group(
        "traced_gi_reference",
        &pipeline_cache.get_bind_group_layout(&pipeline.0.layout),
        &BindGroupEntries::sequential((
            accumulation.buffer.as_entire_binding(),
            &accumulation.view,
            emitters.as_entire_binding(),
            counters.buffer.as_entire_binding(),
            params,
        )),
    );
    let size = accumulation.texture.size();
    // One dispatch per path per pixel: each is short whatever the sample count, and reads the
    // accumulation the previous one wrote. After a restart with nothing to add, one dispatch
    // still writes the (cleared) output.
    let dispatch = Dispatch {
        pipeline: compute,
        groups: vec![scene_group, &output],
        threads: Threads::Grid(UVec2::new(size.width, size.height)),
    };
    let dispatches = vec![dispatch; accumulation.frame_samples.max(1) as usize];
    run_compute(
        &mut ctx,
        "reference",
        &view,
        &dispatches,
        &recorder,
        Some(view.features.pipeline),
    );
}
