//! The world-space irradiance cache of [`Bounces::Multi`](crate::Bounces::Multi)
//! (`shaders/gi/world_cache/`): the light that reaches a surface after any number of diffuse
//! bounces, which far-ray hits reflect so that the far field carries every bounce, not one.
//!
//! A cell holds the irradiance a small patch of surface gets from everything the far trace's
//! hit shading does not sample itself: the sky, emitters and bounced light (Bevy's lights are
//! shadow-rayed at every hit, exactly, as with one bounce; after kajiya's split of what is
//! cached). Cells live in a hash grid (after bevy_solari's world cache): keyed by position
//! quantised by a cell size that doubles with the distance from the camera, and by the
//! surface's dominant normal axis; far-ray hits create the cells they need and keep them alive.
//! A lookup also stamps its cell with the frame. Each frame builds a list of the live cells:
//! those it looks up and those of last frame's list that have not expired. Before the far trace,
//! [`world_cache`] runs two dispatches of a thread per update, whatever the number of slots:
//! - `update`: up to [`WorldCacheSettings::updates_per_frame`] cells of last frame's list
//!   ([`WorldCacheSettings::settling_updates_per_frame`] while the cache settles, see below; the
//!   budget starts a budget further round the list each frame; the list's order changes from
//!   frame to frame, so this spreads the updates over the cells rather than giving strict turns)
//!   trace cosine rays from the point that created them; a hit returns its emission and its
//!   reflection of Bevy's lights and of the cache, so light travels one bounce further each
//!   frame;
//! - `blend`: each cell's average takes its new sample with weight 1 / history (a weight that
//!   depends on nothing but the count, so the average stays unbiased); when the cache starts
//!   and after the scene's lights or sky change, each cell takes its newest sample alone for [`REPLACE_SAMPLES`]
//!   samples, then the cap grows by one every two samples back to
//!   [`WorldCacheSettings::max_history`] (after geometry moves, from 8: [`MOVED_SETTLING`]);
//!   its threads also carry last frame's live cells over to this frame's list (each thread a
//!   share of the list).
//!
//! While it settles the budget rises to cover every live cell each frame, up to
//! [`WorldCacheSettings::settling_updates_per_frame`]: the ramp counts a cell's samples, and a
//! view of 14,000 live cells (the Cornell box at 320×180) under a budget of 4,096 would
//! otherwise take 3.4 frames a sample, 265 frames to settle instead of 78. The price is up to
//! that many rays a frame for those frames, paid only when the cache starts or the light
//! changed (every frame where a light changes every frame). Moved geometry does not raise it:
//! its light changes the cells near it, which the steady budget follows from a history of 8.
//!
//! A cell no lookup reached for [`WorldCacheSettings::lifetime`] frames has expired: the next
//! key that probes its slot without finding a cell of its own takes it over, and it leaves the
//! list. No pass visits every slot, so the cache's time follows its live cells and the budget,
//! and its size costs memory alone.
//!
//! The cache belongs to the view (cell sizes follow its camera): a second camera has its own.
//! An empty cache reads 0 everywhere, which gives exactly the one-bounce image.
//!
//! Simplifications: a cell's rays start from the one point that created it (its first lookup),
//! so a cell straddling a corner or a thin wall gathers one side's light for both (rays shorter
//! than their cell read the finest level, which keeps that within a finest cell); the cell's
//! irradiance is constant over it (the far field, an integral over many hits, smooths the
//! blocks); exposure changes rescale nothing (the cache is in physical units).

use bevy::{
    prelude::*,
    render::{
        GpuResourceAppExt, RenderApp,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, Buffer,
            BufferDescriptor, BufferUsages, CachedComputePipelineId, ComputePipelineDescriptor,
            PipelineCache, ShaderStages, ShaderType, SpecializedComputePipeline,
            SpecializedComputePipelines, UniformBuffer,
            binding_types::{storage_buffer_sized, uniform_buffer},
        },
        renderer::{RenderContext, RenderDevice, RenderQueue, ViewQuery},
        sync_world::MainEntity,
    },
};

use crate::{
    lighting::lights::GpuLights,
    render::{
        GiPrepareSystems, check_support,
        pass::{Dispatch, GiView, PassRecorder, Threads, TracePipelineTemplate, run_compute},
        specialization::{SceneFeatures, ViewFeatures},
        stats::{RayCounters, TracedGiStats},
        view::{ExtractedTracedGi, ViewEnvironment},
    },
    scene::GpuScene,
    settings::WorldCacheSettings,
    shaders,
};

/// The world cache: its shaders, pipelines and each view's cache.
pub struct WorldCachePlugin;

impl Plugin for WorldCachePlugin {
    fn build(&self, app: &mut App) {
        shaders::world_cache_library(app);
        shaders::world_cache_update::register(app);
    }

    fn finish(&self, app: &mut App) {
        let needs =
            WorldCachePipeline::template(GpuScene::default().layout, Handle::default(), "update")
                .storage_needs();
        if !check_support(app, "the world cache", needs) {
            return;
        }
        app.sub_app_mut(RenderApp)
            .init_resource::<SpecializedComputePipelines<WorldCachePipeline>>()
            .init_gpu_resource::<WorldCachePipeline>()
            .init_gpu_resource::<WorldCachePlaceholder>()
            .add_systems(
                bevy::render::Render,
                (
                    prepare_world_caches.in_set(GiPrepareSystems::Views),
                    prepare_world_cache_pipelines
                        .in_set(bevy::render::RenderSystems::PrepareBindGroups),
                ),
            );
    }
}

/// The world cache's parameters (`WorldCacheParams` in `shaders/gi/world_cache/cache.wgsl`).
#[derive(Clone, Copy, Debug, Default, ShaderType)]
pub struct WorldCacheUniform {
    /// [`WorldCacheSettings::cell_size`].
    pub cell_size: f32,
    /// [`WorldCacheSettings::lod_distance`].
    pub lod_distance: f32,
    /// [`WorldCacheSettings::lifetime`].
    pub lifetime: u32,
    /// The most samples a cell's average holds this frame: [`WorldCacheSettings::max_history`],
    /// or less while the cache settles after the scene's light changed ([`REPLACE_SAMPLES`]).
    pub history_cap: u32,
    /// This frame's update budget: [`WorldCacheSettings::updates_per_frame`], or more while
    /// the cache settles ([`WorldCacheSettings::settling_updates_per_frame`]).
    pub updates_per_frame: u32,
    /// [`WorldCacheSettings::rays_per_update`], clamped.
    pub rays_per_update: u32,
    /// The cache's frame count: its parity picks the list of live cells the frame builds,
    /// and lookups stamp cells with it.
    pub frame: u32,
    /// Where in last frame's list of live cells this frame's updates start.
    pub first_update: u32,
}

/// Samples a cell takes after the cache starts, or the scene's lights or sky change, in which
/// its average is replaced by its newest sample (history 1); the cap then grows by one every two
/// samples up to [`WorldCacheSettings::max_history`] (78 samples: a faster ramp, one a sample,
/// lowers the noise sooner but closes what is left of the old light more slowly, by α(1 − a) a
/// sample: a furnace of albedo 0.8 took 256 frames instead of 152 to come within 2%). Counted
/// in frames where the budget updates every cell each frame, and in cells / budget frames each
/// where it does not. Each sample carries
/// the new light one bounce further, and the gap to it shrinks by α(1 − albedo) a sample: with
/// α = 1 by the albedo itself (0.75¹⁶ = 1% in a white room), where a fixed α = 1/32 would take
/// 128 samples per e-fold. The price is a noisy cache for those frames (one sample per cell).
pub const REPLACE_SAMPLES: u32 = 16;

/// Where the ramp stands after only geometry moved: an object's light changes the cells near
/// it, and the rest keep most of their average (a history of 8, ramping up from there).
pub const MOVED_SETTLING: u32 = REPLACE_SAMPLES + 14;

/// The history cap `samples` samples after the light changed.
fn history_cap(samples: u32, max_history: u32) -> u32 {
    (1 + samples.saturating_sub(REPLACE_SAMPLES) / 2).min(max_history.max(1))
}

/// The update budget of a frame `samples` samples after the cache's start or the last light
/// change, with `live` live cells: the settling budget until the history cap is back at
/// `max_history` (as many updates as cells, up to it), the steady budget after.
fn update_budget(settings: &WorldCacheSettings, samples: u32, live: u64) -> u32 {
    let steady = settings.updates_per_frame;
    let max_history = settings.max_history.max(1);
    if history_cap(samples, max_history) >= max_history {
        return steady;
    }
    let cells = u32::try_from(live).unwrap_or(u32::MAX);
    steady.max(settings.settling_updates_per_frame.min(cells))
}

/// What the cache's light depends on besides its own cells: when it changes, histories are cut.
#[derive(Clone, Copy, Debug, PartialEq)]
struct LightingInputs {
    lights: u64,
    sky: Vec3,
    environment: Option<ViewEnvironment>,
    scene: u64,
}

/// A view's world cache (render world): its cells on the GPU, its parameters, and what its
/// light was gathered under.
#[derive(Component)]
pub struct WorldCache {
    buffer: Buffer,
    slots: u32,
    uniform: UniformBuffer<WorldCacheUniform>,
    inputs: Option<LightingInputs>,
    /// Frames the cache has run (the uniform's `frame`).
    frames: u32,
    /// A cell's samples since the cache started or its light last changed (the history cap's
    /// ramp), estimated from the budgets and the live cells; set back to [`MOVED_SETTLING`]
    /// when geometry moves.
    samples: f64,
    /// The same count, which moved geometry does not set back: the settling budget's.
    samples_since_light_change: f64,
    /// Where in the list of live cells the next frame's updates start.
    next_update: u32,
}

impl WorldCache {
    fn new(device: &RenderDevice, slots: u32) -> Self {
        Self {
            // New buffers are zero: every slot free.
            buffer: device.create_buffer(&BufferDescriptor {
                label: Some("traced_gi_world_cache"),
                size: cache_bytes(slots),
                // COPY_DST: the list of live cells that a frame builds starts empty.
                usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            slots,
            uniform: UniformBuffer::default(),
            inputs: None,
            frames: 0,
            samples: 0.0,
            samples_since_light_change: 0.0,
            next_update: 0,
        }
    }

    /// Slots of the cache.
    pub fn slots(&self) -> u32 {
        self.slots
    }

    /// GPU bytes of the cache.
    pub fn bytes(&self) -> u64 {
        self.buffer.size()
    }

    /// The cells' buffer and the parameters, as the far trace binds them (`@group(2)`
    /// bindings 4 and 5).
    pub fn bindings(&self) -> Option<(&Buffer, &Buffer)> {
        Some((&self.buffer, self.uniform.buffer()?))
    }
}

/// Bytes of a cache of `slots` slots: its header and the slots.
fn cache_bytes(slots: u32) -> u64 {
    WorldCacheSettings::HEADER_BYTES + WorldCacheSettings::BYTES_PER_SLOT * slots as u64
}

/// What the far trace binds in place of a cache for a view without one (one free slot, never
/// read: its pipelines are built without `WORLD_CACHE`).
#[derive(Resource)]
pub struct WorldCachePlaceholder {
    /// The one-slot cache.
    pub cells: Buffer,
    /// Its parameters.
    pub params: UniformBuffer<WorldCacheUniform>,
}

impl FromWorld for WorldCachePlaceholder {
    fn from_world(world: &mut World) -> Self {
        let device = world.resource::<RenderDevice>();
        let queue = world.resource::<RenderQueue>();
        let mut params = UniformBuffer::from(WorldCacheUniform::default());
        params.write_buffer(device, queue);
        Self {
            cells: device.create_buffer(&BufferDescriptor {
                label: Some("traced_gi_world_cache_placeholder"),
                size: cache_bytes(1),
                usage: BufferUsages::STORAGE,
                mapped_at_creation: false,
            }),
            params,
        }
    }
}

/// The cache's layout in `@group(2)`, shared by its passes and the far trace: the ray counters
/// (binding 1), the cells (4) and the parameters (5).
fn update_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_world_cache",
        &BindGroupLayoutEntries::with_indices(
            ShaderStages::COMPUTE,
            (
                (1, storage_buffer_sized(false, None)),
                (4, storage_buffer_sized(false, None)),
                (5, uniform_buffer::<WorldCacheUniform>(false)),
            ),
        ),
    )
}

/// The cache's pipelines: the update, specialised on the scene's features as the far trace is
/// (its hits are shaded alike), and the blend.
#[derive(Resource)]
pub struct WorldCachePipeline {
    /// The update's template.
    pub update: TracePipelineTemplate,
    /// The blend pipeline (it traces nothing: one for every scene).
    pub blend: CachedComputePipelineId,
}

impl WorldCachePipeline {
    /// A template of the cache's passes over the scene's layout and `shader`.
    pub fn template(
        scene: BindGroupLayoutDescriptor,
        shader: Handle<Shader>,
        entry_point: &'static str,
    ) -> TracePipelineTemplate {
        TracePipelineTemplate {
            label: "traced_gi_world_cache",
            entry_point,
            layout: update_layout(),
            scene,
            shader,
        }
    }
}

impl FromWorld for WorldCachePipeline {
    fn from_world(world: &mut World) -> Self {
        let scene = world.resource::<GpuScene>().layout.clone();
        let shader = shaders::world_cache_update::load(world);
        let blend = Self::template(scene.clone(), shader.clone(), "blend");
        let blend = world
            .resource::<PipelineCache>()
            .queue_compute_pipeline(blend.descriptor(SceneFeatures::GENERAL, Vec::new()));
        Self {
            update: Self::template(scene, shader, "update"),
            blend,
        }
    }
}

impl SpecializedComputePipeline for WorldCachePipeline {
    type Key = SceneFeatures;

    fn specialize(&self, key: SceneFeatures) -> ComputePipelineDescriptor {
        self.update.descriptor(key, Vec::new())
    }
}

/// The update pipeline variant a view uses.
#[derive(Component)]
pub struct WorldCachePipelineId(pub CachedComputePipelineId);

/// Picks each cached view's update variant from its features.
pub fn prepare_world_cache_pipelines(
    mut commands: Commands,
    views: Query<(Entity, &ViewFeatures), With<WorldCache>>,
    pipeline: Res<WorldCachePipeline>,
    mut pipelines: ResMut<SpecializedComputePipelines<WorldCachePipeline>>,
    cache: Res<PipelineCache>,
) {
    for (entity, features) in &views {
        let id = pipelines.specialize(&cache, &pipeline, features.pipeline);
        commands.entity(entity).insert(WorldCachePipelineId(id));
    }
}

/// Keeps each multi-bounce view's [`WorldCache`]: made (zeroed) for its slot count, its
/// parameters written for the frame; dropped from views that no longer use one.
#[allow(clippy::too_many_arguments)]
pub fn prepare_world_caches(
    mut commands: Commands,
    mut views: Query<(
        Entity,
        &MainEntity,
        &ExtractedTracedGi,
        &ViewFeatures,
        Option<&mut WorldCache>,
    )>,
    stale: Query<Entity, (With<WorldCache>, Without<ExtractedTracedGi>)>,
    lights: Res<GpuLights>,
    scene: Res<GpuScene>,
    stats: Res<TracedGiStats>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    mut warned: Local<bool>,
    mut warned_full: Local<bool>,
) {
    for entity in &stale {
        commands.entity(entity).remove::<WorldCache>();
    }
    // Live cells over all views, read back a frame or two late.
    let live = stats.last_frame().world_cache_cells;
    for (entity, camera, gi, features, cache) in &mut views {
        if !features.world_cache {
            if cache.is_some() {
                commands.entity(entity).remove::<WorldCache>();
            }
            continue;
        }
        let settings = &gi.settings.world_cache;
        let mut slots = settings.clamped_slots();
        // WebGPU's default storage binding is 128 MiB: a cache the adapter cannot bind is
        // made as large as it can.
        let limit = device.limits().max_storage_buffer_binding_size;
        while cache_bytes(slots) > limit && slots > 256 {
            slots /= 2;
        }
        if slots != settings.clamped_slots() && !*warned {
            *warned = true;
            warn!(
                "traced GI: a world cache of {} slots ({} bytes) exceeds the adapter's storage \
                 binding limit of {limit} bytes; using {slots} slots",
                settings.clamped_slots(),
                cache_bytes(settings.clamped_slots())
            );
        }
        let mut fresh = None;
        let cache = match cache {
            Some(c) if c.slots == slots => c.into_inner(),
            _ => fresh.insert(WorldCache::new(&device, slots)),
        };
        let inputs = LightingInputs {
            lights: lights.generation,
            sky: gi.sky_radiance,
            environment: gi.environment,
            scene: scene.generation,
        };
        match cache.inputs.replace(inputs) {
            Some(last)
                if last.lights != inputs.lights
                    || last.sky != inputs.sky
                    || last.environment != inputs.environment =>
            {
                cache.samples = 0.0;
                cache.samples_since_light_change = 0.0;
            }
            Some(last) if last.scene != inputs.scene => {
                cache.samples = cache.samples.min(f64::from(MOVED_SETTLING))
            }
            _ => {}
        }
        // Past 3/4 of the slots, lookups run out of probes and read 0 (the far field darkens):
        // say so once.
        if live > u64::from(slots) * 3 / 4 && !*warned_full {
            *warned_full = true;
            warn!(
                "traced GI: the world cache holds {live} live cells in {slots} slots; lookups \
                 that find no free slot read no bounced light: raise WorldCacheSettings::slots"
            );
        }
        // The ramp counts a cell's samples, not frames: where more cells live than the budget
        // updates, each is sampled once every cells / budget frames, and the 16 samples it
        // takes to replace the old light take as many times longer.
        let cap = history_cap(cache.samples as u32, settings.max_history);
        let updates = update_budget(settings, cache.samples_since_light_change as u32, live);
        let budget = u64::from(updates.max(1));
        let samples = budget as f64 / live.max(budget) as f64;
        cache.samples += samples;
        cache.samples_since_light_change += samples;
        cache.uniform.set(WorldCacheUniform {
            cell_size: settings.cell_size.max(1e-4),
            lod_distance: settings.lod_distance.max(1e-4),
            lifetime: settings.lifetime.max(1),
            history_cap: cap,
            updates_per_frame: updates,
            rays_per_update: settings
                .rays_per_update
                .clamp(1, WorldCacheSettings::MAX_RAYS_PER_UPDATE),
            frame: cache.frames,
            first_update: cache.next_update,
        });
        cache.next_update = cache.next_update.wrapping_add(updates);
        cache.uniform.write_buffer(&device, &queue);
        // The length of the list this frame builds (`WorldCache::live[frame & 1]` in the
        // shader), last read by the previous frame's passes: queue writes land between the
        // frames' command buffers.
        let list_length = 4 * u64::from(cache.frames & 1);
        queue.write_buffer(&cache.buffer, list_length, &[0; 4]);
        cache.frames = cache.frames.wrapping_add(1);
        stats.world_cache(camera.id(), cache.bytes());
        if let Some(cache) = fresh {
            commands.entity(entity).insert(cache);
        }
    }
}

/// Updates a multi-bounce view's world cache (timed as `render/traced_gi/world_cache`): the
/// update, then the blend, before the far trace reads it.
pub fn world_cache(
    view: ViewQuery<(GiView, &WorldCache, &WorldCachePipelineId)>,
    pipeline: Res<WorldCachePipeline>,
    pipeline_cache: Res<PipelineCache>,
    scene: Res<GpuScene>,
    counters: Res<RayCounters>,
    recorder: PassRecorder,
    mut ctx: RenderContext,
) {
    let (view, cache, id) = view.into_inner();
    if !view.features.world_cache {
        return;
    }
    let (Some(update), Some(blend), Some(scene_group), Some((cells, params))) = (
        pipeline_cache.get_compute_pipeline(id.0),
        pipeline_cache.get_compute_pipeline(pipeline.blend),
        scene.bound.as_ref(),
        cache.bindings(),
    ) else {
        return;
    };
    let group = ctx.render_device().create_bind_group(
        "traced_gi_world_cache",
        &pipeline_cache.get_bind_group_layout(&pipeline.update.layout),
        &BindGroupEntries::with_indices((
            (1, counters.buffer.as_entire_binding()),
            (4, cells.as_entire_binding()),
            (5, params.as_entire_binding()),
        )),
    );
    // One thread per update, in rows of 256: no thread per slot.
    let updates = cache.uniform.get().updates_per_frame.clamp(1, cache.slots);
    let threads = UVec2::new(256, updates.div_ceil(256));
    let dispatch = |pipeline| Dispatch {
        pipeline,
        groups: vec![scene_group, &group],
        threads: Threads::Grid(threads),
    };
    run_compute(
        &mut ctx,
        "world_cache",
        &view,
        &[dispatch(update), dispatch(blend)],
        &recorder,
        Some(view.features.pipeline),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_history_is_replaced_then_grows_every_two_samples() {
        assert_eq!(history_cap(0, 32), 1);
        assert_eq!(history_cap(REPLACE_SAMPLES, 32), 1);
        assert_eq!(history_cap(REPLACE_SAMPLES + 14, 32), 8);
        assert_eq!(history_cap(MOVED_SETTLING, 32), 8);
        assert_eq!(history_cap(REPLACE_SAMPLES + 61, 32), 31);
        assert_eq!(history_cap(REPLACE_SAMPLES + 62, 32), 32);
        assert_eq!(history_cap(1000, 32), 32);
    }

    #[test]
    fn a_settling_cache_updates_every_live_cell_up_to_its_budget() {
        let settings = WorldCacheSettings::default();
        let steady = settings.updates_per_frame;
        // Settled: the steady budget, however many cells live.
        assert_eq!(
            update_budget(&settings, REPLACE_SAMPLES + 62, 14_000),
            steady
        );
        // Settling: every live cell, between the two budgets.
        assert_eq!(
            update_budget(&settings, REPLACE_SAMPLES + 61, 14_000),
            14_000
        );
        assert_eq!(update_budget(&settings, 0, 14_000), 14_000);
        assert_eq!(update_budget(&settings, 0, 1_000), steady);
        assert_eq!(
            update_budget(&settings, 0, 75_000),
            settings.settling_updates_per_frame
        );
        // A settling budget below the steady one changes nothing.
        let low = WorldCacheSettings {
            settling_updates_per_frame: 0,
            ..settings
        };
        assert_eq!(update_budget(&low, 0, 14_000), steady);
    }
}
