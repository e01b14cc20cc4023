//! The ground truth: a path-traced reference of the indirect diffuse irradiance at every pixel,
//! accumulated over frames (`shaders/reference.wgsl`), and an independent CPU estimate of the same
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
pub mod metrics;

use std::sync::{Arc, Mutex};

use bevy::{
    asset::{embedded_asset, load_embedded_asset},
    platform::collections::HashMap,
    prelude::*,
    render::{
        camera::ExtractedCamera,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, Buffer,
            BufferDescriptor, BufferUsages, CachedComputePipelineId, ComputePipelineDescriptor,
            Extent3d, PipelineCache, ShaderStages, SpecializedComputePipeline,
            SpecializedComputePipelines, StorageTextureAccess, Texture, TextureDescriptor,
            TextureDimension, TextureFormat, TextureUsages, TextureView,
            binding_types::{
                storage_buffer_read_only_sized, storage_buffer_sized, texture_storage_2d,
            },
        },
        renderer::{RenderContext, RenderDevice, RenderQueue, ViewQuery},
        sync_world::MainEntity,
        view::ExtractedView,
    },
};

use crate::{
    TracedGi,
    features::{SceneFeatures, ViewFeatures},
    pass::{GiView, TraceShader, run_compute},
    scene::{
        SceneBvh,
        extract::{GpuScene, TracedGiScene},
        lights::GpuLights,
    },
    stats::{RayCounters, TracedGiStats},
    view::ExtractedTracedGi,
};

pub(crate) fn register_shader(app: &mut App) {
    embedded_asset!(app, "../../shaders/reference.wgsl");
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
    environment: Option<(AssetId<Image>, f32, Quat)>,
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
}

/// Bytes of accumulation per pixel: two `vec4<f32>`.
const ACCUMULATION_BYTES_PER_PIXEL: u64 = 32;

/// Format of the reference output: f32, so error metrics see no fp16 rounding.
pub const REFERENCE_FORMAT: TextureFormat = TextureFormat::Rgba32Float;

/// Plugin-internal: adds the reference pass to the render app.
pub(crate) fn build(app: &mut App) {
    app.register_type::<TracedGiReference>()
        .init_resource::<TracedGiReferenceProgress>();
}

/// What preparing the reference queries of a view.
type ReferenceView = (
    Entity,
    &'static MainEntity,
    &'static ExtractedCamera,
    &'static ExtractedView,
    &'static ExtractedTracedGi,
    &'static ViewFeatures,
    Option<&'static mut ReferenceAccumulation>,
);

/// Creates, restarts and advances each reference camera's accumulation.
#[allow(clippy::too_many_arguments)]
pub fn prepare_reference(
    mut commands: Commands,
    mut views: Query<ReferenceView>,
    stale: Query<Entity, (With<ReferenceAccumulation>, Without<ExtractedTracedGi>)>,
    scene: Res<GpuScene>,
    lights: Res<GpuLights>,
    pipeline: Res<ReferencePipeline>,
    mut pipelines: ResMut<SpecializedComputePipelines<ReferencePipeline>>,
    pipeline_cache: Res<PipelineCache>,
    progress: Res<TracedGiReferenceProgress>,
    device: Res<RenderDevice>,
) {
    let Ok(mut progress) = progress.0.lock() else {
        return;
    };
    progress.clear();
    for entity in &stale {
        commands.entity(entity).remove::<ReferenceAccumulation>();
    }
    for (entity, main, camera, view, gi, features, accumulation) in &mut views {
        let (Some(reference), Some(size)) = (&gi.reference, camera.physical_viewport_size) else {
            if accumulation.is_some() {
                commands.entity(entity).remove::<ReferenceAccumulation>();
            }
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
            if !features.trace && scene.uploads > 0 {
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
            }
            _ => {
                let mut a = new_accumulation(&device, key, size, id);
                advance(&mut a);
                progress.insert(main.id(), a.samples);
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
    }
}

/// The reference pipeline, specialised on [`SceneFeatures`] like the far trace; its `@group(2)`
/// is the accumulation buffer, the output texture, the emitter list and the ray counters.
#[derive(Resource)]
pub struct ReferencePipeline(pub TraceShader);

impl SpecializedComputePipeline for ReferencePipeline {
    type Key = SceneFeatures;

    fn specialize(&self, key: SceneFeatures) -> ComputePipelineDescriptor {
        self.0.descriptor(key)
    }
}

impl FromWorld for ReferencePipeline {
    fn from_world(world: &mut World) -> Self {
        let layout = BindGroupLayoutDescriptor::new(
            "traced_gi_reference",
            &BindGroupLayoutEntries::sequential(
                ShaderStages::COMPUTE,
                (
                    storage_buffer_sized(false, None),
                    texture_storage_2d(REFERENCE_FORMAT, StorageTextureAccess::WriteOnly),
                    storage_buffer_read_only_sized(false, None),
                    storage_buffer_sized(false, None),
                ),
            ),
        );
        Self(TraceShader {
            label: "traced_gi_reference",
            entry_point: "reference",
            layout,
            scene: world.resource::<GpuScene>().layout.clone(),
            shader: load_embedded_asset!(world, "../../shaders/reference.wgsl"),
        })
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
    emitters: Res<ReferenceEmitters>,
    counters: Res<RayCounters>,
    stats: Res<TracedGiStats>,
    mut ctx: RenderContext,
) {
    let (view, accumulation) = view.into_inner();
    if accumulation.frame_samples == 0 && !accumulation.clear {
        return;
    }
    let (Some(compute), Some((_, scene_group)), Some(emitters)) = (
        pipeline_cache.get_compute_pipeline(accumulation.pipeline),
        scene.bound.as_ref(),
        emitters.buffer.as_ref(),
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
        )),
    );
    let size = accumulation.texture.size();
    // One dispatch per path per pixel: each is short whatever the sample count, and reads the
    // accumulation the previous one wrote. After a restart with nothing to add, one dispatch
    // still writes the (cleared) output.
    let dispatch = (
        compute,
        vec![scene_group, &output],
        UVec2::new(size.width, size.height),
    );
    let dispatches = vec![dispatch; accumulation.frame_samples.max(1) as usize];
    run_compute(
        &mut ctx,
        "reference",
        &view,
        &dispatches,
        &stats,
        Some(view.6.pipeline),
    );
}

/// The scene's emissive triangles as `shaders/reference.wgsl` samples them (render world),
/// rebuilt when the scene does; also what tells `features` the scene has emission.
#[derive(Resource, Default)]
pub struct ReferenceEmitters {
    /// The [`TracedGiScene::generation`] the list was built from.
    generation: Option<u64>,
    /// Header (count, Σ weight) then (triangle, cumulative probability) per emitter.
    buffer: Option<Buffer>,
    /// Emissive triangles in the list.
    count: usize,
}

impl ReferenceEmitters {
    /// Emissive triangles in the current scene (0 before its first BVH).
    pub fn count(&self) -> usize {
        self.count
    }
}

/// The emitter list of a scene: every BVH triangle whose material emits, with the cumulative
/// probability of picking it ∝ area × luminance of its emission; and the total weight.
pub fn emitter_list(bvh: &SceneBvh) -> (Vec<(u32, f32)>, f32) {
    let mut weights = Vec::new();
    let mut total = 0.0f64;
    for (i, (triangle, shading)) in bvh.triangles.iter().zip(&bvh.shading).enumerate() {
        let emissive = Vec3::from(bvh.materials[shading.material as usize].emissive);
        let [a, b, c] = triangle.vertices.map(Vec3::from);
        let weight = (b - a).cross(c - a).length() as f64 / 2.0 * cpu::luminance(emissive) as f64;
        if weight > 0.0 && weight.is_finite() {
            total += weight;
            weights.push((i as u32, total));
        }
    }
    let list = weights
        .iter()
        .enumerate()
        .map(|(i, (triangle, cumulative))| {
            // The last is exactly 1, so every random number in [0, 1) finds an emitter.
            let cdf = if i + 1 == weights.len() {
                1.0
            } else {
                (cumulative / total) as f32
            };
            (*triangle, cdf)
        })
        .collect();
    (list, total as f32)
}

/// Uploads the emitter list when the scene changes.
pub fn prepare_reference_emitters(
    scene: Option<Res<TracedGiScene>>,
    mut emitters: ResMut<ReferenceEmitters>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    stats: Res<TracedGiStats>,
) {
    let Some(bvh) = scene.as_ref().and_then(|s| s.bvh.as_ref()) else {
        return;
    };
    let generation = scene.as_ref().map(|s| s.generation);
    if emitters.buffer.is_some() && emitters.generation == generation {
        return;
    }
    let (list, total) = emitter_list(bvh);
    let mut data: Vec<u32> = vec![list.len() as u32, total.to_bits()];
    data.extend(list.iter().flat_map(|(t, cdf)| [*t, cdf.to_bits()]));
    // WGSL's runtime-sized array needs at least one entry.
    data.extend([u32::MAX, 1f32.to_bits()]);
    let buffer = device.create_buffer(&BufferDescriptor {
        label: Some("traced_gi_reference_emitters"),
        size: (data.len() * 4) as u64,
        usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    queue.write_buffer(&buffer, 0, bytemuck::cast_slice(&data));
    stats.uploaded(buffer.size(), true);
    emitters.buffer = Some(buffer);
    emitters.generation = generation;
    emitters.count = list.len();
}
