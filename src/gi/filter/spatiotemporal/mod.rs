//! The spatiotemporal filter ([`FarFilter::Spatiotemporal`]; its shaders, a file per pass, in
//! `shaders/gi/filter/spatiotemporal/`):
//! at trace resolution, each pixel's history is reprojected through the previous view (or
//! Bevy's motion vectors where an object moved) and blended with the new sample (luminance
//! moments give its variance; each 8×8 workgroup compares its pixels' recent samples with their
//! histories, summed over the block, and shortens the histories where the light changed, which
//! one pixel's few rays are too noisy to show), then a variance-guided à-trous filter smooths
//! it, and a joint bilateral upsample brings it to full resolution against the G-buffer, listing
//! the pixels it cannot resolve ([`crate::render::textures::UnresolvedPixels`]) for the far
//! trace to trace on their own. The upsample runs in two passes: the 2×2 traced pixels around
//! every pixel, then, as an indirect dispatch over the pixels it listed
//! ([`crate::render::textures::EdgePixels`]), a closer look where none of them is on the pixel's
//! surface or an emitter is near (the 4×4 search, the test beside an emitter's edge). The
//! temporal pass writes each traced pixel's result with its depth and normal in one texel
//! ([`FAR_GUIDED_FORMAT`]), which every à-trous level passes on, so that a filter tap is one
//! texture load and its distance from the pixel's plane two dot products (no position
//! reconstructed per tap).
//!
//! The history belongs to the view ([`FarHistory`], textures it owns rather than the texture
//! cache's, so two cameras of one size never share one) and starts over (zero textures, which
//! read as "no history") on a resize, a change of rays or trace resolution, and when the view's
//! filter runs again after a frame without it; it is not read for a frame when the view's
//! environment map arrives or goes (all of the sky's light changes at once) or the camera
//! carries [`crate::ResetGiHistory`].

use bevy::{
    camera::MainPassResolutionOverride,
    diagnostic::FrameCount,
    prelude::*,
    render::{
        camera::{ExtractedCamera, TemporalJitter},
        render_asset::RenderAssets,
        render_resource::{
            BindGroupEntries, BindGroupEntry, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            CachedComputePipelineId, PipelineCache, ShaderStages, ShaderType, StorageTextureAccess,
            TextureFormat, TextureSampleType, UniformBuffer,
            binding_types::{storage_buffer_sized, texture_2d, texture_storage_2d, uniform_buffer},
        },
        renderer::{RenderContext, RenderDevice, RenderQueue},
        texture::{CachedTexture, GpuImage},
        view::ExtractedView,
    },
    shader::ShaderDefVal,
};

use crate::{
    render::{
        bindings::common_layout,
        pass::PassRecorder,
        pass::{Dispatch, GiViewItem, StorageNeeds, Threads, compute_descriptor, run_compute},
        specialization::ViewFeatures,
        textures::{
            EdgePixels, FAR_GUIDED_FORMAT, FAR_HISTORY_FORMAT, FAR_IRRADIANCE_FORMAT,
            FAR_MOMENTS_FORMAT, HistoryTextures, UnresolvedPixels, texture_layout,
        },
        uniform::drawn_clip_from_view,
        view::ExtractedTracedGi,
    },
    settings::{DebugView, FarFilter, SpatiotemporalSettings, TraceResolution},
    shaders,
};

/// `SpatiotemporalParams` in the shader: the previous view, for reprojection, and the filter's
/// knobs.
#[derive(Clone, Copy, Debug, Default, ShaderType)]
pub struct SpatiotemporalUniform {
    /// Last frame's world → clip (where a surface point was on screen).
    pub previous_clip_from_world: Mat4,
    /// Last frame's clip → world (where a history texel's surface was).
    pub previous_world_from_clip: Mat4,
    /// Last frame's linear depth of a world point p is `dot(this, (p, 1))`: minus the third row
    /// of its view ← world.
    pub previous_depth_from_world: Vec4,
    /// Exposure now over exposure when the history was written: irradiance is stored exposed.
    pub exposure_ratio: f32,
    /// 0 when the history must not be read (fresh textures are zero anyway; this also covers a
    /// frame the view skipped).
    pub history_valid: u32,
    /// [`SpatiotemporalSettings::max_history`].
    pub max_history: u32,
    /// [`SpatiotemporalSettings::firefly_clamp`].
    pub firefly_clamp: u32,
    /// [`SpatiotemporalSettings::luminance_sigma`].
    pub luminance_sigma: f32,
    /// What the upsample writes: 0 the irradiance, 1 the history length over `max_history`
    /// ([`DebugView::HistoryLength`]), 2 the standard deviation
    /// ([`DebugView::FarStandardDeviation`]).
    pub output: u32,
}

/// What a view was last frame, for the next frame's reprojection.
#[derive(Clone, Copy)]
struct PreviousView {
    clip_from_world: Mat4,
    world_from_clip: Mat4,
    depth_from_world: Vec4,
    exposure: f32,
    frame: u32,
}

/// A view's spatiotemporal history and scratch textures (render world, kept across frames
/// while the view's GI runs with [`FarFilter::Spatiotemporal`]).
#[derive(Component)]
pub struct FarHistory {
    /// Traced pixels the textures were made for.
    size: UVec2,
    /// Settings whose change makes the history meaningless: rays and trace resolution.
    made_for: (u32, TraceResolution),
    /// Whether the view's environment map was on the GPU: the sky's light arriving (or going)
    /// changes every pixel at once, so the history starts over rather than lag behind.
    environment_ready: bool,
    /// Accumulated irradiance (rgb) and history length in frames (a).
    irradiance: HistoryTextures,
    /// Luminance mean and mean square, then the pixel's depth and normal (the reprojection
    /// test's guide).
    moments: HistoryTextures,
    /// The à-trous ping-pong (guided texels: irradiance, its standard deviation, the pixel's
    /// depth and normal): both textures are scratch, written each frame before they are read.
    atrous: HistoryTextures,
    uniform: UniformBuffer<SpatiotemporalUniform>,
    previous: Option<PreviousView>,
    generation: u64,
}

impl FarHistory {
    fn new(device: &RenderDevice, size: UVec2, made_for: (u32, TraceResolution)) -> Self {
        Self {
            size,
            made_for,
            environment_ready: false,
            irradiance: HistoryTextures::new(
                device,
                "traced_gi_far_history",
                size,
                FAR_HISTORY_FORMAT,
            ),
            moments: HistoryTextures::new(
                device,
                "traced_gi_far_moments",
                size,
                FAR_MOMENTS_FORMAT,
            ),
            atrous: HistoryTextures::new(device, "traced_gi_far_atrous", size, FAR_GUIDED_FORMAT),
            uniform: UniformBuffer::default(),
            previous: None,
            generation: NEXT_GENERATION.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        }
    }

    /// Traced pixels the history holds.
    pub fn trace_size(&self) -> UVec2 {
        self.size
    }

    /// Which history this is: a new number each time a view's history starts over (resize,
    /// settings), the same while it accumulates.
    pub fn generation(&self) -> u64 {
        self.generation
    }
}

static NEXT_GENERATION: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Layout of the temporal pass's `@group(1)`: the raw trace, the parameters, last frame's
/// irradiance and moments, their new versions, and its guided texels (the à-trous input).
fn temporal_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_far_temporal",
        &BindGroupLayoutEntries::with_indices(
            ShaderStages::COMPUTE,
            (
                (
                    0,
                    texture_2d(TextureSampleType::Float { filterable: false }),
                ),
                (2, uniform_buffer::<SpatiotemporalUniform>(false)),
                (
                    3,
                    texture_2d(TextureSampleType::Float { filterable: false }),
                ),
                (
                    4,
                    texture_2d(TextureSampleType::Float { filterable: false }),
                ),
                (
                    5,
                    texture_storage_2d(FAR_HISTORY_FORMAT, StorageTextureAccess::WriteOnly),
                ),
                (
                    6,
                    texture_storage_2d(FAR_MOMENTS_FORMAT, StorageTextureAccess::WriteOnly),
                ),
                (
                    8,
                    texture_storage_2d(FAR_GUIDED_FORMAT, StorageTextureAccess::WriteOnly),
                ),
            ),
        ),
    )
}

/// Layout of an à-trous level's `@group(1)`: the parameters, the guided texels it reads and
/// those it writes.
fn atrous_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_far_atrous",
        &BindGroupLayoutEntries::with_indices(
            ShaderStages::COMPUTE,
            (
                (2, uniform_buffer::<SpatiotemporalUniform>(false)),
                (7, texture_2d(TextureSampleType::Uint)),
                (
                    8,
                    texture_storage_2d(FAR_GUIDED_FORMAT, StorageTextureAccess::WriteOnly),
                ),
            ),
        ),
    )
}

/// Layout of the upsample's `@group(1)`: the full-resolution filtered irradiance it writes, the
/// parameters, this frame's irradiance history (its lengths, for [`DebugView::HistoryLength`]),
/// the last level's guided texels, the view's [`UnresolvedPixels`] and its [`EdgePixels`] with
/// their dispatch (the upsample's; its closer look, `upsample_edges`, binds no dispatch).
fn upsample_layout() -> BindGroupLayoutDescriptor {
    let mut layout = upsample_edges_layout();
    layout.label = "traced_gi_far_upsample".into();
    layout
        .entries
        .push(storage_buffer_sized(false, None).build(15, ShaderStages::COMPUTE));
    layout
}

/// Layout of the upsample's closer look's `@group(1)` (and its debug views'): the upsample's
/// but the edge pixels' dispatch.
fn upsample_edges_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_far_upsample_edges",
        &BindGroupLayoutEntries::with_indices(
            ShaderStages::COMPUTE,
            (
                (
                    1,
                    texture_storage_2d(FAR_IRRADIANCE_FORMAT, StorageTextureAccess::WriteOnly),
                ),
                (2, uniform_buffer::<SpatiotemporalUniform>(false)),
                (
                    3,
                    texture_2d(TextureSampleType::Float { filterable: false }),
                ),
                (7, texture_2d(TextureSampleType::Uint)),
                (9, storage_buffer_sized(false, None)),
                (
                    10,
                    texture_storage_2d(TextureFormat::R32Uint, StorageTextureAccess::WriteOnly),
                ),
                (14, storage_buffer_sized(false, None)),
                (16, storage_buffer_sized(false, None)),
            ),
        ),
    )
}

/// Layout of the unresolved pixels' history gather's `@group(1)` (after the upsample): the
/// parameters, the count and list of unresolved pixels, the filtered irradiance (where each
/// kept its history) and their entries' history it writes ([`UnresolvedPixels`]).
fn unresolved_history_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_far_unresolved_history",
        &BindGroupLayoutEntries::with_indices(
            ShaderStages::COMPUTE,
            (
                (2, uniform_buffer::<SpatiotemporalUniform>(false)),
                (7, texture_2d(TextureSampleType::Uint)),
                (9, storage_buffer_sized(false, None)),
                (11, texture_2d(TextureSampleType::Uint)),
                (
                    12,
                    texture_2d(TextureSampleType::Float { filterable: false }),
                ),
                (
                    13,
                    texture_storage_2d(FAR_IRRADIANCE_FORMAT, StorageTextureAccess::WriteOnly),
                ),
            ),
        ),
    )
}

/// The spatiotemporal filter's pipelines.
#[derive(Resource)]
pub struct SpatiotemporalPipelines {
    temporal_layout: BindGroupLayoutDescriptor,
    atrous_layout: BindGroupLayoutDescriptor,
    upsample_layout: BindGroupLayoutDescriptor,
    upsample_edges_layout: BindGroupLayoutDescriptor,
    unresolved_history_layout: BindGroupLayoutDescriptor,
    /// Without and with emitters in the view's scene (`EMISSIVE`: it marks the traced pixels
    /// whose block of full-resolution pixels holds an emitter).
    temporal: [CachedComputePipelineId; 2],
    /// One per level: the step between taps is a shader constant (WebGPU has no push constants).
    atrous: Vec<CachedComputePipelineId>,
    /// Without and with emitters in the view's scene (`EMISSIVE`: the upsample lists the pixels
    /// beside an emitter's edge; a scene without emitters skips the G-buffer loads of that test).
    upsample: [CachedComputePipelineId; 2],
    /// The upsample's closer look at its edge pixels, likewise.
    upsample_edges: [CachedComputePipelineId; 2],
    /// The upsample in the debug views of the filter ([`DebugView::HistoryLength`],
    /// [`DebugView::FarStandardDeviation`]), so that the upsample itself holds no debug code.
    upsample_debug: CachedComputePipelineId,
    unresolved_history: CachedComputePipelineId,
}

impl SpatiotemporalPipelines {
    /// Storage bindings of its pipelines (the common group and its own; the temporal pass's are
    /// the most).
    pub fn storage_needs() -> StorageNeeds {
        StorageNeeds::max(&[
            StorageNeeds::of(&[common_layout(), temporal_layout()], ShaderStages::COMPUTE),
            StorageNeeds::of(&[common_layout(), atrous_layout()], ShaderStages::COMPUTE),
            StorageNeeds::of(&[common_layout(), upsample_layout()], ShaderStages::COMPUTE),
            StorageNeeds::of(
                &[common_layout(), unresolved_history_layout()],
                ShaderStages::COMPUTE,
            ),
        ])
    }
}

impl FromWorld for SpatiotemporalPipelines {
    fn from_world(world: &mut World) -> Self {
        let temporal_shader = shaders::spatiotemporal_temporal::load(world);
        let atrous_shader = shaders::spatiotemporal_atrous::load(world);
        let upsample_shader = shaders::spatiotemporal_upsample::load(world);
        let unresolved_history_shader = shaders::spatiotemporal_unresolved_history::load(world);
        let cache = world.resource::<PipelineCache>();
        let upsample_edges_layout = upsample_edges_layout();
        let (temporal_layout, atrous_layout, upsample_layout, unresolved_history_layout) = (
            temporal_layout(),
            atrous_layout(),
            upsample_layout(),
            unresolved_history_layout(),
        );
        let queue = |label: String,
                     layout: &BindGroupLayoutDescriptor,
                     shader: &Handle<Shader>,
                     entry,
                     defs| {
            cache.queue_compute_pipeline(compute_descriptor(
                label,
                std::slice::from_ref(layout),
                shader.clone(),
                entry,
                defs,
            ))
        };
        let emissive = || [Vec::new(), vec![ShaderDefVal::from("EMISSIVE")]];
        let temporal = emissive().map(|defs| {
            queue(
                "traced_gi_far_temporal".into(),
                &temporal_layout,
                &temporal_shader,
                "temporal",
                defs,
            )
        });
        let atrous = (0..SpatiotemporalSettings::MAX_ATROUS_LEVELS)
            .map(|level| {
                queue(
                    format!("traced_gi_far_atrous_{level}"),
                    &atrous_layout,
                    &atrous_shader,
                    "atrous",
                    vec![ShaderDefVal::UInt("ATROUS_STEP".into(), 1 << level)],
                )
            })
            .collect();
        let upsample = emissive().map(|defs| {
            queue(
                "traced_gi_far_upsample".into(),
                &upsample_layout,
                &upsample_shader,
                "upsample",
                defs,
            )
        });
        let upsample_edges = emissive().map(|defs| {
            queue(
                "traced_gi_far_upsample_edges".into(),
                &upsample_edges_layout,
                &upsample_shader,
                "upsample_edges",
                defs,
            )
        });
        let upsample_debug = queue(
            "traced_gi_far_upsample_debug".into(),
            &upsample_edges_layout,
            &upsample_shader,
            "upsample_debug",
            Vec::new(),
        );
        let unresolved_history = queue(
            "traced_gi_far_unresolved_history".into(),
            &unresolved_history_layout,
            &unresolved_history_shader,
            "unresolved_history",
            Vec::new(),
        );
        Self {
            temporal_layout,
            atrous_layout,
            upsample_layout,
            upsample_edges_layout,
            unresolved_history_layout,
            temporal,
            atrous,
            upsample,
            upsample_edges,
            upsample_debug,
            unresolved_history,
        }
    }
}

/// Keeps each spatiotemporal view's [`FarHistory`]: made (or remade) for its size and
/// settings, swapped, and its uniform written with last frame's view; dropped from views that
/// no longer filter this way.
#[allow(clippy::type_complexity)]
pub fn prepare_far_history(
    mut commands: Commands,
    mut views: Query<(
        Entity,
        &ExtractedTracedGi,
        &ExtractedView,
        &ExtractedCamera,
        &ViewFeatures,
        Option<&mut FarHistory>,
        Option<&TemporalJitter>,
        Option<&MainPassResolutionOverride>,
    )>,
    stale: Query<Entity, (With<FarHistory>, Without<ExtractedTracedGi>)>,
    frame: Res<FrameCount>,
    images: Res<RenderAssets<GpuImage>>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    for entity in &stale {
        commands.entity(entity).remove::<FarHistory>();
    }
    for (entity, gi, view, camera, features, history, jitter, resolution) in &mut views {
        let settings = &gi.settings;
        let (Some(size), true) = (
            camera.physical_viewport_size,
            settings.filter == FarFilter::Spatiotemporal && features.far_trace,
        ) else {
            if history.is_some() {
                commands.entity(entity).remove::<FarHistory>();
            }
            continue;
        };
        let trace = texture_layout(size, settings).0;
        let made_for = (settings.clamped_rays_per_pixel(), settings.trace_resolution);
        let mut fresh = None;
        let history = match history {
            Some(h) if h.size == trace && h.made_for == made_for => h.into_inner(),
            _ => fresh.insert(FarHistory::new(&device, trace, made_for)),
        };
        history.irradiance.swap();
        history.moments.swap();

        // The view as it is drawn (with TAA's jitter): the history texels are in its pixels,
        // so next frame reprojects into them through this.
        let view_from_world = view.world_from_view.to_matrix().inverse();
        let clip_from_view = drawn_clip_from_view(view, jitter, resolution);
        let clip_from_world = match jitter {
            Some(_) => clip_from_view * view_from_world,
            None => view
                .clip_from_world
                .unwrap_or(clip_from_view * view_from_world),
        };
        let world_from_clip = view.world_from_view.to_matrix() * clip_from_view.inverse();
        let current = PreviousView {
            clip_from_world,
            world_from_clip,
            depth_from_world: -view_from_world.row(2),
            exposure: camera.exposure,
            frame: frame.0,
        };
        // As the view's uniform decides whether the sky is the environment map.
        let environment_ready = gi
            .environment
            .is_some_and(|e| images.get(e.diffuse).is_some());
        let lighting_changed = std::mem::replace(&mut history.environment_ready, environment_ready)
            != environment_ready;
        let previous = history.previous.filter(|p| {
            p.frame.wrapping_add(1) == frame.0 && !lighting_changed && !gi.reset_history
        });
        let s = &settings.spatiotemporal;
        let last = previous.unwrap_or(current);
        history.uniform.set(SpatiotemporalUniform {
            previous_clip_from_world: last.clip_from_world,
            previous_world_from_clip: last.world_from_clip,
            previous_depth_from_world: last.depth_from_world,
            exposure_ratio: if last.exposure > 0.0 {
                current.exposure / last.exposure
            } else {
                1.0
            },
            history_valid: previous.is_some() as u32,
            max_history: s.max_history.max(1),
            firefly_clamp: s.firefly_clamp as u32,
            luminance_sigma: s.luminance_sigma.max(1e-3),
            output: match settings.debug_view {
                DebugView::HistoryLength => 1,
                DebugView::FarStandardDeviation => 2,
                _ => 0,
            },
        });
        history.uniform.write_buffer(&device, &queue);
        history.previous = Some(current);
        if let Some(fresh) = fresh {
            commands.entity(entity).insert(fresh);
        }
    }
}

/// What the filter writes for the view besides its history: the filtered irradiance (full
/// resolution) and the list of the pixels its upsample could not resolve.
pub struct FilterOutputs<'a> {
    /// The filtered irradiance.
    pub filtered: &'a CachedTexture,
    /// The unresolved pixels.
    pub unresolved: &'a UnresolvedPixels,
    /// The upsample's edge pixels.
    pub edges: &'a EdgePixels,
}

/// Encodes the filter for one view: temporal, the à-trous levels, the upsample into `outputs`
/// and its closer look at the edge pixels (or the debug views' upsample), the unresolved pixels'
/// history (one pass, timed as `render/traced_gi/far_filter`).
pub fn run(
    ctx: &mut RenderContext,
    view: &GiViewItem,
    history: &FarHistory,
    FilterOutputs {
        filtered,
        unresolved,
        edges,
    }: FilterOutputs,
    pipelines: &SpatiotemporalPipelines,
    pipeline_cache: &PipelineCache,
    recorder: &PassRecorder,
) {
    let levels = view
        .gi
        .settings
        .spatiotemporal
        .atrous_levels
        .min(SpatiotemporalSettings::MAX_ATROUS_LEVELS) as usize;
    let emitters = view.features.pipeline.emissive as usize;
    // The upsample's passes: the debug views' alone, or the upsample and its closer look.
    let debug_view = history.uniform.get().output != 0;
    let (Some(temporal), Some(upsample), Some(upsample_edges)) = (
        pipeline_cache.get_compute_pipeline(pipelines.temporal[emitters]),
        pipeline_cache.get_compute_pipeline(if debug_view {
            pipelines.upsample_debug
        } else {
            pipelines.upsample[emitters]
        }),
        pipeline_cache.get_compute_pipeline(pipelines.upsample_edges[emitters]),
    ) else {
        return;
    };
    let Some(unresolved_history) =
        pipeline_cache.get_compute_pipeline(pipelines.unresolved_history)
    else {
        return;
    };
    let Some(atrous) = pipelines.atrous[..levels]
        .iter()
        .map(|id| pipeline_cache.get_compute_pipeline(*id))
        .collect::<Option<Vec<_>>>()
    else {
        return;
    };
    let device = ctx.render_device().clone();
    let scratch = [history.atrous.read(), history.atrous.write()];
    let uniform = history.uniform.binding().expect("written in prepare");
    let temporal_group = device.create_bind_group(
        "traced_gi_far_temporal",
        &pipeline_cache.get_bind_group_layout(&pipelines.temporal_layout),
        &BindGroupEntries::with_indices((
            (0, &view.textures.far_raw.default_view),
            (2, uniform.clone()),
            (3, history.irradiance.read()),
            (4, history.moments.read()),
            (5, history.irradiance.write()),
            (6, history.moments.write()),
            (8, scratch[0]),
        )),
    );
    let atrous_layout = pipeline_cache.get_bind_group_layout(&pipelines.atrous_layout);
    // Level k reads the ping-pong texture k % 2 and writes the other; the upsample reads
    // whichever the last level wrote.
    let atrous_groups: Vec<_> = (0..levels)
        .map(|k| {
            device.create_bind_group(
                "traced_gi_far_atrous",
                &atrous_layout,
                &BindGroupEntries::with_indices((
                    (2, uniform.clone()),
                    (7, scratch[k % 2]),
                    (8, scratch[1 - k % 2]),
                )),
            )
        })
        .collect();
    // The closer look's group (and the debug views'), then the upsample's: it and the edge
    // pixels' dispatch, which the closer look is dispatched by and so cannot bind.
    let upsample_edges_entries = BindGroupEntries::with_indices((
        (1, &filtered.default_view),
        (2, uniform.clone()),
        (3, history.irradiance.write()),
        (7, scratch[levels % 2]),
        (9, unresolved.count.as_entire_binding()),
        (10, &unresolved.list_view),
        (14, edges.list.as_entire_binding()),
        (16, unresolved.dispatch.as_entire_binding()),
    ));
    let upsample_edges_group = device.create_bind_group(
        "traced_gi_far_upsample_edges",
        &pipeline_cache.get_bind_group_layout(&pipelines.upsample_edges_layout),
        &upsample_edges_entries,
    );
    let mut upsample_entries = upsample_edges_entries.to_vec();
    upsample_entries.push(BindGroupEntry {
        binding: 15,
        resource: edges.dispatch.as_entire_binding(),
    });
    let upsample_group = device.create_bind_group(
        "traced_gi_far_upsample",
        &pipeline_cache.get_bind_group_layout(&pipelines.upsample_layout),
        &upsample_entries,
    );
    let unresolved_history_group = device.create_bind_group(
        "traced_gi_far_unresolved_history",
        &pipeline_cache.get_bind_group_layout(&pipelines.unresolved_history_layout),
        &BindGroupEntries::with_indices((
            (2, uniform.clone()),
            (7, scratch[levels % 2]),
            (9, unresolved.count.as_entire_binding()),
            (11, &unresolved.list_view),
            (12, &filtered.default_view),
            (13, &unresolved.history_view),
        )),
    );
    let trace = history.size;
    let mut dispatches = vec![Dispatch {
        pipeline: temporal,
        groups: vec![&temporal_group],
        threads: Threads::Grid(trace),
    }];
    for (pipeline, group) in atrous.into_iter().zip(&atrous_groups) {
        dispatches.push(Dispatch {
            pipeline,
            groups: vec![group],
            threads: Threads::Grid(trace),
        });
    }
    let full = filtered.texture.size();
    dispatches.push(Dispatch {
        pipeline: upsample,
        groups: vec![if debug_view {
            &upsample_edges_group
        } else {
            &upsample_group
        }],
        threads: Threads::Grid(UVec2::new(full.width, full.height)),
    });
    if !debug_view {
        dispatches.push(Dispatch {
            pipeline: upsample_edges,
            groups: vec![&upsample_edges_group],
            threads: Threads::Indirect(&edges.dispatch),
        });
    }
    dispatches.push(Dispatch {
        pipeline: unresolved_history,
        groups: vec![&unresolved_history_group],
        threads: Threads::Indirect(&unresolved.dispatch),
    });
    run_compute(ctx, "far_filter", view, &dispatches, recorder, None);
    unresolved.copy_count(ctx.command_encoder());
}
