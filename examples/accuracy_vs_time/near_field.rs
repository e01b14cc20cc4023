//! The near field compared (`--near-field`): our HBAO, Bevy's SSAO and ray-traced occlusion,
//! each against ray-traced occlusion converged to 1,024 rays per pixel at the same radius, their
//! costs interleaved in rounds; then the final indirect irradiance with each near field against
//! the converged reference (multi-bounce, as the defaults are), so the near field's share of the
//! total error shows.
//!
//! Bevy's SSAO has its radius fixed in its shader (0.5 × 1.457 view-space metres), so the AO
//! images are all compared at that radius; the final irradiance is compared at the plugin's
//! default radius (0.5 m) and at Bevy's. The far trace shades every hit, near ones too, and
//! does not read the near field; the composite multiplies its filtered irradiance by each
//! pixel's AO over the mean AO of its traced block's pixels on its surface: the near field gives
//! the detail under the trace's resolution. So the final irradiance with each near field is the
//! filtered irradiance without one (strength 0) × AO / AO's mean over the traced pixel's block
//! ([`with_detail`]), for Bevy's SSAO too, which the plugin cannot read; checked against the
//! plugin's own composite with HBAO.

use std::{
    fmt::Write as _,
    path::Path,
    sync::{Arc, Mutex},
};

use bevy::{
    core_pipeline::{
        blit::{BlitPipeline, BlitPipelineKey},
        schedule::{Core3d, Core3dSystems},
    },
    pbr::{
        ScreenSpaceAmbientOcclusion, ScreenSpaceAmbientOcclusionQualityLevel,
        ScreenSpaceAmbientOcclusionResources,
    },
    prelude::*,
    render::{
        Render, RenderApp, RenderSystems,
        gpu_readback::{Readback, ReadbackComplete},
        render_asset::RenderAssets,
        render_resource::{
            CachedRenderPipelineId, LoadOp, Operations, PipelineCache, RenderPassColorAttachment,
            RenderPassDescriptor, SpecializedRenderPipelines, StoreOp, TextureFormat,
            TextureUsages,
        },
        renderer::{RenderContext, RenderDevice, ViewQuery},
        texture::GpuImage,
    },
};
use bevy_traced_gi::{
    DebugView, NearFieldOcclusion, NearFieldSettings,
    metrics::{LinearImage, relative_rmse},
};

use crate::{
    bench::{Bench, Truth, mean_of},
    progress_bar,
    timing::{Spread, credible_readings, drained_frames},
};

/// Bevy's SSAO radius: `effect_radius` in `bevy_pbr/src/ssao/ssao.wgsl` (view-space metres).
pub const SSAO_RADIUS: f32 = 0.5 * 1.457;
/// The plugin's default near-field radius.
const DEFAULT_RADIUS: f32 = 0.5;
/// Frames the filtered irradiance settles for before it is measured: the temporal filter's
/// history, and the world cache's after the AO images, for which no far ray looked it up (the
/// atrium's 74,000 cells take 18 frames each to be updated once: 0.23 relative RMSE after 64
/// frames, 0.19 after 192 and 576).
const SETTLE_FRAMES: u32 = 192;
/// Frames an AO image is given before it is captured: our near fields' history, which starts
/// over when the settings change, averages 16.
const HISTORY_FRAMES: u32 = 16;
/// Rays per pixel of the converged ray-traced occlusion: 16 frames of 64.
const CONVERGED_FRAMES: u32 = 16;
const CONVERGED: NearFieldOcclusion = NearFieldOcclusion::RayTraced { rays_per_pixel: 64 };
/// HBAO at a high setting: 12× the default's samples.
const HBAO_HIGH: NearFieldOcclusion = NearFieldOcclusion::Hbao {
    directions: 12,
    steps: 12,
};
/// HBAO as it was the default before 4 directions were: 3× the default's samples.
const HBAO_6X6: NearFieldOcclusion = NearFieldOcclusion::Hbao {
    directions: 6,
    steps: 6,
};
/// HBAO as it was the default before the near field's history: 2× the default's samples.
const HBAO_4X6: NearFieldOcclusion = NearFieldOcclusion::Hbao {
    directions: 4,
    steps: 6,
};
const TRACED_4: NearFieldOcclusion = NearFieldOcclusion::RayTraced { rays_per_pixel: 4 };
const TRACED_16: NearFieldOcclusion = NearFieldOcclusion::RayTraced { rays_per_pixel: 16 };

/// One way of finding the near field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NearField {
    Ours(NearFieldOcclusion),
    /// Bevy's `ScreenSpaceAmbientOcclusion` at a quality level.
    BevySsao(ScreenSpaceAmbientOcclusionQualityLevel),
}

impl NearField {
    /// Its render diagnostic span (GPU timestamps).
    fn span(&self) -> &'static str {
        match self {
            Self::Ours(NearFieldOcclusion::Hbao { .. }) => "traced_gi/hbao",
            Self::Ours(NearFieldOcclusion::RayTraced { .. }) => "traced_gi/ray_traced_ao",
            Self::BevySsao(_) => "ssao",
        }
    }

    fn label(&self) -> String {
        match *self {
            Self::Ours(NearFieldOcclusion::Hbao { directions, steps }) => {
                let default = Self::Ours(NearFieldOcclusion::default()) == *self;
                format!(
                    "our HBAO, {directions} directions × {steps} steps{}",
                    if default { " (default)" } else { "" }
                )
            }
            Self::Ours(NearFieldOcclusion::RayTraced { rays_per_pixel }) => {
                format!("ray-traced, {rays_per_pixel} rays per pixel")
            }
            Self::BevySsao(level) => {
                let default = ScreenSpaceAmbientOcclusion::default().quality_level == level;
                format!(
                    "Bevy SSAO, {level:?}{}",
                    if default { " (default)" } else { "" }
                )
            }
        }
    }
}

/// The near fields whose AO images and costs are compared.
const COMPARED: [NearField; 8] = [
    NearField::Ours(NearFieldOcclusion::Hbao {
        directions: 2,
        steps: 6,
    }),
    NearField::Ours(HBAO_4X6),
    NearField::Ours(HBAO_6X6),
    NearField::Ours(HBAO_HIGH),
    NearField::Ours(TRACED_4),
    NearField::Ours(TRACED_16),
    NearField::BevySsao(ScreenSpaceAmbientOcclusionQualityLevel::High),
    NearField::BevySsao(ScreenSpaceAmbientOcclusionQualityLevel::Ultra),
];

/// Where the render world copies Bevy's SSAO texture (which cannot be copied from: no
/// `COPY_SRC`) so that it can be read back.
#[derive(Resource, Clone)]
struct SsaoCopy(Handle<Image>);

#[derive(Resource)]
struct SsaoCopyPipeline(CachedRenderPipelineId);

fn prepare_ssao_copy(
    mut commands: Commands,
    existing: Option<Res<SsaoCopyPipeline>>,
    cache: Res<PipelineCache>,
    blit: Res<BlitPipeline>,
    mut pipelines: ResMut<SpecializedRenderPipelines<BlitPipeline>>,
) {
    if existing.is_none() {
        let key = BlitPipelineKey {
            target_format: TextureFormat::R32Float,
            blend_state: None,
            samples: 1,
            source_space: None,
        };
        commands.insert_resource(SsaoCopyPipeline(pipelines.specialize(&cache, &blit, key)));
    }
}

/// Draws the view's SSAO texture into [`SsaoCopy`] (after the main pass, which reads it).
fn copy_ssao(
    view: ViewQuery<&ScreenSpaceAmbientOcclusionResources>,
    copy: Res<SsaoCopy>,
    pipeline: Option<Res<SsaoCopyPipeline>>,
    cache: Res<PipelineCache>,
    blit: Res<BlitPipeline>,
    images: Res<RenderAssets<GpuImage>>,
    mut ctx: RenderContext,
) {
    let ssao = view.into_inner();
    let (Some(pipeline), Some(target)) = (pipeline, images.get(&copy.0)) else {
        return;
    };
    let Some(pipeline) = cache.get_render_pipeline(pipeline.0) else {
        return;
    };
    let device: RenderDevice = ctx.render_device().clone();
    let group = blit.create_bind_group(
        &device,
        &ssao.screen_space_ambient_occlusion_texture.default_view,
        &cache,
    );
    let mut pass = ctx
        .command_encoder()
        .begin_render_pass(&RenderPassDescriptor {
            label: Some("ssao_copy"),
            color_attachments: &[Some(RenderPassColorAttachment {
                view: &target.texture_view,
                depth_slice: None,
                resolve_target: None,
                ops: Operations {
                    load: LoadOp::Clear(default()),
                    store: StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, &group, &[]);
    pass.draw(0..3, 0..1);
}

/// Adds the SSAO copy to `bench`'s app; returns the image it copies into.
fn install_ssao_copy(bench: &mut Bench, size: UVec2) -> Handle<Image> {
    let mut image = Image::new_target_texture(size.x, size.y, TextureFormat::R32Float, None);
    image.texture_descriptor.usage |= TextureUsages::COPY_SRC;
    let handle = bench
        .app
        .world_mut()
        .resource_mut::<Assets<Image>>()
        .add(image);
    let render = bench.app.sub_app_mut(RenderApp);
    render.insert_resource(SsaoCopy(handle.clone()));
    render.add_systems(Render, prepare_ssao_copy.in_set(RenderSystems::Prepare));
    render.add_systems(
        Core3d,
        copy_ssao
            .after(Core3dSystems::MainPass)
            .before(Core3dSystems::EarlyPostProcess),
    );
    handle
}

/// Renders until the SSAO copy is read back; its visibility per pixel.
fn read_ssao(bench: &mut Bench, copy: &Handle<Image>, size: UVec2) -> LinearImage {
    let slot: Arc<Mutex<Option<Vec<u8>>>> = Arc::default();
    let fill = slot.clone();
    let reader = bench
        .app
        .world_mut()
        .spawn(Readback::texture(copy.clone()))
        .observe(move |done: On<ReadbackComplete>| {
            *fill.lock().unwrap() = Some(done.data.clone());
        })
        .id();
    harness::update_until(&mut bench.app, 100, |_| slot.lock().unwrap().is_some());
    bench.app.world_mut().despawn(reader);
    let bytes = slot.lock().unwrap().take().unwrap();
    // Rows are padded to 256 bytes.
    let row = (size.x as usize * 4).div_ceil(256) * 256;
    let mut pixels = Vec::with_capacity((size.x * size.y) as usize);
    for y in 0..size.y as usize {
        let values: &[f32] = bytemuck::cast_slice(&bytes[y * row..y * row + size.x as usize * 4]);
        pixels.extend(values.iter().map(|&v| [v, v, v, 1.0]));
    }
    LinearImage::from_rgba(size.x, size.y, &pixels)
}

/// Sets the camera up for `near_field` at `radius` (Bevy's SSAO on or off with it).
fn set_near_field(bench: &mut Bench, near_field: NearField, radius: f32) {
    let camera = bench.camera;
    let occlusion = match near_field {
        NearField::Ours(o) => {
            bench
                .app
                .world_mut()
                .entity_mut(camera)
                .remove::<ScreenSpaceAmbientOcclusion>();
            o
        }
        NearField::BevySsao(quality_level) => {
            bench
                .app
                .world_mut()
                .entity_mut(camera)
                .insert(ScreenSpaceAmbientOcclusion {
                    quality_level,
                    ..default()
                });
            NearFieldOcclusion::default()
        }
    };
    bench.gi().near_field = NearFieldSettings {
        occlusion,
        radius,
        ..default()
    };
}

/// The AO image of `near_field` at `radius`, averaged over `frames` frames.
fn ao_image(
    bench: &mut Bench,
    copy: &Handle<Image>,
    size: UVec2,
    near_field: NearField,
    radius: f32,
    frames: u32,
) -> LinearImage {
    set_near_field(bench, near_field, radius);
    // Our near fields' history starts over with the settings and averages 16 frames.
    for _ in 0..HISTORY_FRAMES {
        bench.app.update();
    }
    mean_of(frames, || match near_field {
        NearField::Ours(_) => bench.capture(DebugView::AmbientOcclusion),
        NearField::BevySsao(_) => read_ssao(bench, copy, size),
    })
}

/// An AO image's errors against the converged one, over the pixels with a surface.
#[derive(Clone, Copy, Debug)]
struct AoErrors {
    relative_rmse: f64,
    /// Mean visibility over the converged mean.
    mean_ratio: f64,
    /// Occlusion found (1 − visibility) over the converged occlusion.
    occlusion_ratio: f64,
}

fn ao_errors(test: &LinearImage, truth: &LinearImage, surface: &[bool]) -> AoErrors {
    let (mut error, mut norm, mut sum_t, mut sum_r, mut occ_t, mut occ_r) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for ((t, r), _) in test
        .pixels
        .iter()
        .zip(&truth.pixels)
        .zip(surface)
        .filter(|(_, s)| **s)
    {
        let (t, r) = (f64::from(t.x), f64::from(r.x));
        error += (t - r) * (t - r);
        norm += r * r;
        sum_t += t;
        sum_r += r;
        occ_t += 1.0 - t;
        occ_r += 1.0 - r;
    }
    AoErrors {
        relative_rmse: (error / norm.max(1e-30)).sqrt(),
        mean_ratio: sum_t / sum_r.max(1e-30),
        occlusion_ratio: occ_t / occ_r.max(1e-30),
    }
}

/// The indirect irradiance the composite gives with near field `ao` from `far`, the filtered
/// irradiance without a near field: `far` × `ao` over `ao`'s mean in each `scale`×`scale`
/// block of pixels with a surface (a traced pixel's), at least 0.1 (the composite's floor).
/// Where the composite keeps to the pixel's own surface in a block (within 5% of its depth),
/// this takes every surface pixel in it.
fn with_detail(ao: &LinearImage, far: &LinearImage, surface: &[bool], scale: u32) -> LinearImage {
    let (w, h) = (ao.width, ao.height);
    let mut out = far.clone();
    for by in (0..h).step_by(scale as usize) {
        for bx in (0..w).step_by(scale as usize) {
            let block: Vec<usize> = (by..(by + scale).min(h))
                .flat_map(|y| (bx..(bx + scale).min(w)).map(move |x| (y * w + x) as usize))
                .filter(|&i| surface[i])
                .collect();
            let mean =
                block.iter().map(|&i| ao.pixels[i].x).sum::<f32>() / block.len().max(1) as f32;
            let mean = mean.clamp(0.1, 1.0);
            for i in block {
                out.pixels[i] *= ao.pixels[i].x / mean;
            }
        }
    }
    out
}

/// The filtered indirect irradiance (π × the view) with the near field `near_field` at
/// `radius` (strength 0 for `None`: no near field, every hit traced) after [`SETTLE_FRAMES`],
/// averaged over 4 frames.
fn indirect_irradiance(
    bench: &mut Bench,
    near_field: Option<NearField>,
    radius: f32,
) -> LinearImage {
    set_near_field(
        bench,
        near_field.unwrap_or(NearField::Ours(NearFieldOcclusion::default())),
        radius,
    );
    if near_field.is_none() {
        bench.gi().near_field.strength = 0.0;
    }
    bench.gi().debug_view = DebugView::IndirectIrradiance;
    bench.reset_history();
    for _ in 0..SETTLE_FRAMES {
        bench.app.update();
    }
    bench.mean_capture(DebugView::IndirectIrradiance, 4)
}

/// Runs the comparison on `bench`'s view and writes `<out>/<name>_near_field.{md,png}`.
#[allow(clippy::too_many_arguments)]
pub fn run(
    bench: &mut Bench,
    timing_bench: &mut Bench,
    truth: &Truth,
    size: UVec2,
    out: &Path,
    name: &str,
    rounds: u32,
    warmup: u32,
    frames: u32,
) {
    let copy = install_ssao_copy(bench, size);
    bench.apply(&crate::bench::Config::default_settings());
    let surface: Vec<bool> = truth
        .irradiance
        .pixels
        .iter()
        .map(|p| p.max_element() > 0.0)
        .collect();

    // 1. AO images at Bevy's radius against converged ray-traced occlusion.
    let (converged, images) = ao_images(bench, &copy, size, &COMPARED, &surface);

    // 2. Costs: the AO view traces no far field, so a round's frame with the near field at
    // strength 0 (nothing but the composite) is the baseline every near field is measured
    // against.
    // Timed on a larger view of the same scene (`timing_bench`), where a pass's work is not lost
    // in the frame's fixed costs.
    let costs = time_near_fields(timing_bench, &COMPARED, rounds, warmup, frames);

    // 3. The final indirect irradiance with each near field.
    let mut finals = Vec::new();
    for (radius, near_fields) in [
        (
            DEFAULT_RADIUS,
            vec![
                NearField::Ours(NearFieldOcclusion::default()),
                NearField::Ours(HBAO_4X6),
                NearField::Ours(HBAO_6X6),
                NearField::Ours(HBAO_HIGH),
                NearField::Ours(TRACED_4),
            ],
        ),
        (
            SSAO_RADIUS,
            vec![
                NearField::Ours(NearFieldOcclusion::default()),
                NearField::BevySsao(ScreenSpaceAmbientOcclusionQualityLevel::High),
                NearField::BevySsao(ScreenSpaceAmbientOcclusionQualityLevel::Ultra),
            ],
        ),
    ] {
        let far = indirect_irradiance(bench, None, radius);
        let converged = ao_image(
            bench,
            &copy,
            size,
            NearField::Ours(CONVERGED),
            radius,
            CONVERGED_FRAMES,
        );
        let scale = bench.gi().trace_resolution.scale();
        let detail = |ao: &LinearImage| with_detail(ao, &far, &surface, scale);
        let exact = relative_rmse(&detail(&converged), &truth.irradiance);
        // No near field: every hit traced, nothing under the trace's resolution.
        let none = relative_rmse(&far, &truth.irradiance);
        let mut rows = Vec::new();
        for near_field in near_fields {
            let ao = ao_image(bench, &copy, size, near_field, radius, 1);
            rows.push((near_field, relative_rmse(&detail(&ao), &truth.irradiance)));
        }
        // The decomposition against the plugin's own composite with HBAO (deterministic per
        // pixel): the relative RMSE between them.
        set_near_field(
            bench,
            NearField::Ours(NearFieldOcclusion::default()),
            radius,
        );
        let hbao = bench.capture(DebugView::AmbientOcclusion);
        let composed = indirect_irradiance(
            bench,
            Some(NearField::Ours(NearFieldOcclusion::default())),
            radius,
        );
        let check = relative_rmse(&detail(&hbao), &composed);
        finals.push((radius, exact, none, rows, check));
    }
    set_near_field(
        bench,
        NearField::Ours(NearFieldOcclusion::default()),
        DEFAULT_RADIUS,
    );

    let picture = out.join(format!("{name}_near_field.png"));
    if let Err(e) = write_picture(&picture, &converged, &images, &surface) {
        eprintln!("could not write {}: {e}", picture.display());
    }
    let timing_size = timing_bench.size;
    let md = markdown(name, size, timing_size, &images, &costs, &finals, rounds);
    let path = out.join(format!("{name}_near_field.md"));
    std::fs::write(&path, &md).expect("write the near-field table");
    println!("{md}");
    eprintln!("wrote {} and {}", path.display(), picture.display());
}

/// Ray-traced occlusion converged at Bevy's radius, and each of `fields`' AO image with its
/// errors against it over the `surface` pixels.
fn ao_images(
    bench: &mut Bench,
    copy: &Handle<Image>,
    size: UVec2,
    fields: &[NearField],
    surface: &[bool],
) -> (LinearImage, Vec<(NearField, AoErrors, LinearImage)>) {
    let bar = progress_bar("AO images", fields.len() as u64 + 1, "near fields");
    let converged = ao_image(
        bench,
        copy,
        size,
        NearField::Ours(CONVERGED),
        SSAO_RADIUS,
        CONVERGED_FRAMES,
    );
    bar.inc(1);
    let mut images = Vec::new();
    for &near_field in fields {
        let image = ao_image(bench, copy, size, near_field, SSAO_RADIUS, 1);
        images.push((near_field, ao_errors(&image, &converged, surface), image));
        bar.inc(1);
    }
    bar.finish();
    (converged, images)
}

/// Each compared near field's cost per frame (ms, frame − baseline in the same round), and
/// their ratios to Bevy's default SSAO per round.
struct Costs {
    per_field: Vec<(NearField, Spread)>,
    ratio_to_ssao: Vec<(NearField, Spread)>,
    /// Each near field's own GPU timestamps (its span: `render/traced_gi/hbao`, `render/ssao`,
    /// ...) over the timed frames ([`credible_readings`]), where the adapter gives them.
    timestamps: Vec<Option<Spread>>,
    /// Which of the timed fields is Bevy's default SSAO.
    ssao: usize,
    /// The fastest frame of all rounds less the fastest baseline frame (ms): on a machine whose
    /// noise only ever adds time, a second estimate beside the medians.
    fastest: Vec<f64>,
    /// Cost ratios of 4× the work (HBAO 12×12 / 6×6; 16 / 4 rays): each must be over 2 for the
    /// costs to be read as growing with their work.
    scaling: Vec<(&'static str, Spread)>,
}

fn time_near_fields(
    bench: &mut Bench,
    fields: &[NearField],
    rounds: u32,
    warmup: u32,
    frames: u32,
) -> Costs {
    bench.gi().debug_view = DebugView::AmbientOcclusion;
    let mut samples = vec![Vec::new(); fields.len()];
    let mut stamps = vec![Vec::new(); fields.len()];
    let mut fastest = vec![f64::INFINITY; fields.len()];
    let mut fastest_baseline = f64::INFINITY;
    let bar = progress_bar(
        "timing",
        u64::from(rounds) * (fields.len() as u64 + 1),
        "configurations × rounds",
    );
    for round in 0..rounds {
        set_near_field(
            bench,
            NearField::Ours(NearFieldOcclusion::default()),
            SSAO_RADIUS,
        );
        bench.gi().near_field.strength = 0.0;
        let baseline_frames = drained_frames(bench, warmup, frames, &mut |_| {});
        fastest_baseline = baseline_frames
            .iter()
            .copied()
            .fold(fastest_baseline, f64::min);
        let baseline = harness::median(baseline_frames).unwrap_or(0.0);
        bar.inc(1);
        let mut order: Vec<usize> = (0..fields.len()).collect();
        if round % 2 == 1 {
            order.reverse();
        }
        for i in order {
            set_near_field(bench, fields[i], SSAO_RADIUS);
            if matches!(fields[i], NearField::BevySsao(_)) {
                bench.gi().near_field.strength = 0.0;
            }
            let mut since = std::time::Instant::now();
            let span = fields[i].span();
            let stamps = &mut stamps[i];
            let times = drained_frames(bench, warmup, frames, &mut |bench| {
                stamps.extend(bench.next_span_ms(span, &mut since));
            });
            fastest[i] = times.iter().copied().fold(fastest[i], f64::min);
            samples[i].push(harness::median(times).unwrap_or(0.0) - baseline);
            bar.inc(1);
        }
    }
    bar.finish();
    bench
        .app
        .world_mut()
        .entity_mut(bench.camera)
        .remove::<ScreenSpaceAmbientOcclusion>();
    let index = |f: NearField| fields.iter().position(|c| *c == f);
    let ssao = index(NearField::BevySsao(
        ScreenSpaceAmbientOcclusion::default().quality_level,
    ))
    .expect("Bevy's default SSAO is timed: the ratios are to it");
    let ratio = |a: usize, b: usize| {
        let per_round: Vec<f64> = samples[a]
            .iter()
            .zip(&samples[b])
            .map(|(a, b)| a / b)
            .collect();
        Spread::of(&per_round).unwrap()
    };
    // 4× the work, where both of a pair were timed.
    let scaling = [
        ("HBAO 12×12 / 6×6", HBAO_HIGH, HBAO_6X6),
        ("ray-traced 16 / 4 rays", TRACED_16, TRACED_4),
    ]
    .into_iter()
    .filter_map(|(what, more, less)| {
        let (more, less) = (index(NearField::Ours(more))?, index(NearField::Ours(less))?);
        Some((what, ratio(more, less)))
    })
    .collect();
    Costs {
        per_field: fields
            .iter()
            .zip(&samples)
            .map(|(f, s)| (*f, Spread::of(s).unwrap()))
            .collect(),
        ratio_to_ssao: (0..fields.len())
            .map(|i| (fields[i], ratio(i, ssao)))
            .collect(),
        timestamps: stamps
            .iter()
            .map(|s| Spread::of(&credible_readings(s, bench.cpu_adapter)))
            .collect(),
        ssao,
        fastest: fastest.iter().map(|f| f - fastest_baseline).collect(),
        scaling,
    }
}

/// `--costs-only`: the depth-buffer near fields' costs and AO errors alone (no references of
/// the irradiance, no ray-traced near field timed: minutes rather than an hour), for trying a
/// change to HBAO; writes `<scene>_near_field_costs.md`. The full run's tables are what the
/// docs/results/near_field.md quotes.
pub fn run_costs(args: &crate::Args) {
    let (out, name) = (args.out.as_path(), args.scene_name());
    let (rounds, warmup, frames) = (args.rounds, args.warmup, args.frames);
    let fields: Vec<NearField> = COMPARED
        .into_iter()
        .filter(|f| !matches!(f, NearField::Ours(NearFieldOcclusion::RayTraced { .. })))
        .collect();
    // AO errors at `--size`, as in the full run, but over the pixels the far trace gives light
    // in the first frame (sky pixels are not traced), where the full run takes those the
    // reference lights.
    let (ao_size, ao_md) = {
        let mut bench = Bench::new(&args.scene, args.size);
        let copy = install_ssao_copy(&mut bench, args.size);
        bench.apply(&crate::bench::Config::default_settings());
        let far = bench.mean_capture(DebugView::FilteredFarIrradiance, 1);
        let surface: Vec<bool> = far.pixels.iter().map(|p| p.max_element() > 0.0).collect();
        let (_, images) = ao_images(&mut bench, &copy, args.size, &fields, &surface);
        let mut md = String::new();
        for (field, e, _) in &images {
            let _ = writeln!(
                md,
                "| {} | {:.4} | {:.4} | {:.3} |",
                field.label(),
                e.relative_rmse,
                e.mean_ratio,
                e.occlusion_ratio
            );
        }
        (bench.size, md)
    };
    let mut bench = Bench::new(&args.scene, args.timing_size);
    let bench = &mut bench;
    let costs = time_near_fields(bench, &fields, rounds, warmup, frames);
    let size = bench.size;
    let mut md = format!(
        "# Near field costs: {name}, {}×{}\n\n## AO against ray-traced occlusion converged to {} \
         rays per pixel at {}×{}, radius {SSAO_RADIUS} m (Bevy SSAO's)\n\nOver the pixels the far \
         trace lights (sky pixels are not traced).\n\n| near field | relative RMSE | mean \
         visibility / converged | occlusion found / converged |\n|---|---|---|---|\n{ao_md}\n\
         ## Costs at {}×{}\n\nms per frame over a frame without a near field, \
         median (min–max) of {rounds} interleaved rounds; ratio to Bevy's default SSAO per \
         round. Fastest frames: the fastest frame of all rounds less the fastest frame without a near \
         field, and its ratio to Bevy SSAO's (on a machine whose noise only adds time, a second \
         estimate). Timestamps: the pass's own GPU span, median (min–max) of its readings (on a \
         CPU adapter, which writes them where it synchronises, of those over 1 ms).\n\n| near field | cost ms | \
         cost / Bevy SSAO (default) | fastest frames ms | / Bevy SSAO | timestamps ms |\n\
         |---|---|---|---|---|---|\n",
        size.x,
        size.y,
        64 * CONVERGED_FRAMES,
        ao_size.x,
        ao_size.y,
        size.x,
        size.y
    );
    let ssao_fastest = costs.fastest[costs.ssao];
    for ((((field, cost), (_, ratio)), stamps), fastest) in costs
        .per_field
        .iter()
        .zip(&costs.ratio_to_ssao)
        .zip(&costs.timestamps)
        .zip(&costs.fastest)
    {
        let stamps = stamps.map_or("–".into(), |s| format!("{s:.3}"));
        let _ = writeln!(
            md,
            "| {} | {cost:.3} | {ratio:.3} | {fastest:.3} | {:.3} | {stamps} |",
            field.label(),
            fastest / ssao_fastest
        );
    }
    for (what, s) in &costs.scaling {
        let _ = writeln!(
            md,
            "\nCost scaling, {what}: {s:.2} (over 2 to be read as growing with the work)."
        );
    }
    let path = out.join(format!("{name}_near_field_costs.md"));
    std::fs::write(&path, &md).expect("write the near-field cost table");
    println!("{md}");
    eprintln!("wrote {}", path.display());
}

type Finals = Vec<(f32, f64, f64, Vec<(NearField, f64)>, f64)>;

fn markdown(
    name: &str,
    size: UVec2,
    timing_size: UVec2,
    images: &[(NearField, AoErrors, LinearImage)],
    costs: &Costs,
    finals: &Finals,
    rounds: u32,
) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Near field: {name}, {}×{}\n\n## AO against ray-traced occlusion converged to {} rays \
         per pixel, radius {SSAO_RADIUS} m (Bevy SSAO's)\n\nOver the pixels with a surface. \
         Cost: ms per frame at {}×{} over a frame without a near field (the AO view traces \
         no far field), median (min–max) of {rounds} interleaved rounds; ratio to Bevy's \
         default SSAO per round.\n\n| near field | relative RMSE | mean visibility / converged | occlusion \
         found / converged | cost ms | cost / Bevy SSAO (default) |\n|---|---|---|---|---|---|",
        size.x,
        size.y,
        64 * CONVERGED_FRAMES,
        timing_size.x,
        timing_size.y,
    );
    for ((field, e, _), ((_, cost), (_, ratio))) in images
        .iter()
        .zip(costs.per_field.iter().zip(&costs.ratio_to_ssao))
    {
        let _ = writeln!(
            md,
            "| {} | {:.4} | {:.4} | {:.3} | {cost:.3} | {ratio:.3} |",
            field.label(),
            e.relative_rmse,
            e.mean_ratio,
            e.occlusion_ratio
        );
    }
    let scaling: Vec<String> = costs
        .scaling
        .iter()
        .map(|(what, s)| format!("{what}: {s:.2}"))
        .collect();
    let holds = costs.scaling.iter().all(|(_, s)| s.median > 2.0);
    let _ = writeln!(
        md,
        "\nCost scaling check ({}): 4× the work costs, per round, {} (each over 2 for the costs \
         to be read as growing with their work).",
        if holds { "holds" } else { "fails" },
        scaling.join("; ")
    );
    let _ = writeln!(
        md,
        "\n## Indirect irradiance with each near field against the converged reference\n\n\
         Relative RMSE, after {SETTLE_FRAMES} frames. The far trace shades every hit and the near \
         field adds the \
         detail under the trace's resolution: each row is the filtered irradiance without a near \
         field × AO / AO's mean over the traced pixel's block. \"Converged ray-traced\" is that \
         with an exact near field; \"none\" the irradiance without one.\n\n| radius m | near field | relative \
         RMSE | / converged ray-traced |\n|---|---|---|---|"
    );
    for (radius, exact, none, rows, check) in finals {
        let _ = writeln!(
            md,
            "| {radius} | ray-traced, converged ({} rays) | {exact:.4} | 1.000 |",
            64 * CONVERGED_FRAMES
        );
        for (field, error) in rows {
            let _ = writeln!(
                md,
                "| {radius} | {} | {error:.4} | {:.3} |",
                field.label(),
                error / exact
            );
        }
        let _ = writeln!(md, "| {radius} | none | {none:.4} | {:.3} |", none / exact);
        let _ = writeln!(
            md,
            "| {radius} | (check: relative RMSE of this emulation with HBAO against the plugin's composite: {check:.4}) | | |"
        );
    }
    md
}

/// The converged AO and each compared AO image in a row, their error maps (|difference| × 4,
/// red where too dark, blue where too light) below; pixels without a surface black.
fn write_picture(
    path: &Path,
    converged: &LinearImage,
    images: &[(NearField, AoErrors, LinearImage)],
    surface: &[bool],
) -> Result<(), image::ImageError> {
    let (w, h) = (converged.width, converged.height);
    let columns = images.len() as u32 + 1;
    let mut picture = image::RgbImage::new(w * columns, h * 2);
    let byte = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    for (c, image) in std::iter::once(converged)
        .chain(images.iter().map(|(_, _, i)| i))
        .enumerate()
    {
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                if !surface[i] {
                    continue;
                }
                let v = image.pixels[i].x;
                picture.put_pixel(c as u32 * w + x, y, image::Rgb([byte(v); 3]));
                let d = 4.0 * (v - converged.pixels[i].x);
                picture.put_pixel(c as u32 * w + x, h + y, image::Rgb([byte(-d), 0, byte(d)]));
            }
        }
    }
    picture.save_with_format(path, image::ImageFormat::Png)
}
