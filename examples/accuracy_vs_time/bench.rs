//! The app under measurement: one camera on one scene, its settings, references and captures.

use std::path::PathBuf;

use bevy::{
    asset::AssetPlugin,
    camera::RenderTarget,
    diagnostic::{DiagnosticPath, DiagnosticsStore},
    gltf::GltfAssetLabel,
    prelude::*,
    world_serialization::WorldAssetRoot,
};
use bevy_traced_gi::{
    Bounces, DebugView, FarFilter, NearFieldSettings, ResetGiHistory, SpatiotemporalSettings,
    TraceResolution, TracedGi, TracedGiReference, TracedGiReferenceProgress, WorldCacheSettings,
    metrics::{LinearImage, mean_relative_error, psnr, relative_rmse, ssim, tonemapped},
    scene::TracedGiScene,
};

use crate::progress_bar;

/// Frames each configuration's errors are averaged over: one frame's error varies with its rays
/// (a bright spot hit or missed), by ±20% on the Cornell box unfiltered.
pub const ERROR_FRAMES: usize = 3;
/// Frames a temporal filter accumulates before it is measured (its steady state: twice the
/// default history of 32 frames).
pub const CONVERGE_FRAMES: u32 = 64;

/// One configuration of the method (or of brute force: the far trace at full resolution,
/// unfiltered, without AO, accumulated over `frames()` frames when it asks for more rays than
/// one frame traces).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    pub brute_force: bool,
    /// Rays per pixel in all (brute force: over all its frames).
    pub rays: u32,
    pub resolution: TraceResolution,
    pub filter: FarFilter,
    pub ao: bool,
    /// The spatiotemporal filter's firefly clamp (meaningless for the other filters).
    pub firefly_clamp: bool,
    /// One bounce, or all of them through the world cache (brute force too: its far trace
    /// reads the cache as the method's does).
    pub bounces: Bounces,
    /// The world cache's update budget ([`WorldCacheSettings::updates_per_frame`]); 0 keeps
    /// its lookups but updates nothing (what the lookups alone cost).
    pub cache_updates: u32,
    /// Its budget while it settles after a light change
    /// ([`WorldCacheSettings::settling_updates_per_frame`]); at or below `cache_updates`, none.
    pub settling_updates: u32,
}

impl Config {
    /// The plugin's defaults.
    pub fn default_settings() -> Self {
        let d = TracedGi::default();
        Self {
            brute_force: false,
            rays: d.rays_per_pixel,
            resolution: d.trace_resolution,
            filter: d.filter,
            ao: d.near_field.strength > 0.0,
            firefly_clamp: d.spatiotemporal.firefly_clamp,
            bounces: d.bounces,
            cache_updates: d.world_cache.updates_per_frame,
            settling_updates: d.world_cache.settling_updates_per_frame,
        }
    }

    /// Brute force with `rays` rays per pixel.
    pub fn brute_force(rays: u32) -> Self {
        Self {
            brute_force: true,
            rays,
            resolution: TraceResolution::Full,
            filter: FarFilter::None,
            ao: false,
            firefly_clamp: true,
            bounces: TracedGi::default().bounces,
            cache_updates: TracedGi::default().world_cache.updates_per_frame,
            settling_updates: TracedGi::default().world_cache.settling_updates_per_frame,
        }
    }

    /// Frames whose images are averaged: 1, or as many as brute force needs for its rays.
    pub fn frames(&self) -> u32 {
        self.rays.div_ceil(TracedGi::MAX_RAYS_PER_PIXEL).max(1)
    }

    /// What one frame renders: the same configuration with the rays of one frame.
    pub fn per_frame(&self) -> Self {
        Self {
            rays: self.rays / self.frames(),
            ..*self
        }
    }

    pub fn settings(&self) -> TracedGi {
        TracedGi {
            rays_per_pixel: self.rays / self.frames(),
            trace_resolution: self.resolution,
            filter: self.filter,
            spatiotemporal: SpatiotemporalSettings {
                firefly_clamp: self.firefly_clamp,
                ..default()
            },
            near_field: NearFieldSettings {
                strength: if self.ao { 1.0 } else { 0.0 },
                ..default()
            },
            bounces: self.bounces,
            world_cache: WorldCacheSettings {
                updates_per_frame: self.cache_updates,
                settling_updates_per_frame: self.settling_updates,
                ..default()
            },
            ..default()
        }
    }

    pub fn kind(&self) -> &'static str {
        if self.brute_force {
            "brute force"
        } else {
            "method"
        }
    }

    pub fn is_default(&self) -> bool {
        *self == Self::default_settings()
    }

    /// "on"/"off" for the spatiotemporal filter's clamp, "" for the others.
    pub fn clamp_label(&self) -> &'static str {
        match (self.filter, self.firefly_clamp) {
            (FarFilter::Spatiotemporal, true) => "on",
            (FarFilter::Spatiotemporal, false) => "off",
            _ => "",
        }
    }

    pub fn label(&self) -> String {
        let clamp = match self.clamp_label() {
            "" => String::new(),
            c => format!(", clamp {c}"),
        };
        let bounces = match self.bounces {
            Bounces::One => ", one bounce",
            Bounces::Multi => "",
        };
        let default = Self::default_settings();
        let settling = if self.bounces == Bounces::Multi
            && self.settling_updates <= self.cache_updates
            && default.settling_updates > default.cache_updates
        {
            ", no settling budget"
        } else {
            ""
        };
        format!(
            "{} rpp, {:?}, {:?}{clamp}, AO {}{bounces}{settling}",
            self.rays,
            self.resolution,
            self.filter,
            if self.ao { "on" } else { "off" }
        )
    }
}

/// Errors of an image pair against the reference.
#[derive(Clone, Copy, Debug, Default)]
pub struct Errors {
    pub relative_rmse: f64,
    pub mean_relative_error: f64,
    pub psnr: f64,
    pub ssim: f64,
}

/// The reference's images: linear indirect irradiance and the tonemapped final image.
pub struct Truth {
    pub irradiance: LinearImage,
    pub final_image: LinearImage,
    /// The reference's standard error per pixel (of its irradiance's luminance, in every
    /// channel).
    pub standard_error: LinearImage,
}

impl Truth {
    /// The relative RMSE an exact method would show against this reference: its own noise,
    /// from its standard error (taken alike in the three channels, so an estimate where the
    /// light is coloured).
    pub fn noise_floor(&self) -> f64 {
        let (mut error, mut norm) = (0.0f64, 0.0f64);
        for (e, r) in self
            .standard_error
            .pixels
            .iter()
            .zip(&self.irradiance.pixels)
        {
            error += e.as_dvec3().length_squared();
            norm += r.as_dvec3().length_squared();
        }
        (error / norm.max(f64::MIN_POSITIVE)).sqrt()
    }
}

pub struct Bench {
    pub app: App,
    pub camera: Entity,
    target: Handle<Image>,
    /// The camera's starting pose (the framing).
    pub start: Transform,
    /// The scene's largest extent (metres): moves are scaled by it.
    pub extent: f32,
    pub has_timestamps: bool,
    /// Whether the adapter is a CPU (lavapipe): time by drained frames, not timestamps.
    pub cpu_adapter: bool,
    pub adapter: String,
    /// The view's size.
    pub size: UVec2,
    /// `--world-cache-slots`: the world cache's slots in every configuration (its default
    /// otherwise).
    pub world_cache_slots: Option<u32>,
}

impl Bench {
    pub fn new(scene: &str, size: UVec2) -> Self {
        let builtin = scene == "cornell";
        let (folder, file) = if builtin {
            (PathBuf::from("assets"), String::new())
        } else {
            let path = PathBuf::from(scene);
            let folder = path
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .map_or(PathBuf::from("."), PathBuf::from);
            let file = path.file_name().unwrap().to_string_lossy().into_owned();
            (std::fs::canonicalize(&folder).unwrap_or(folder), file)
        };
        let assets = AssetPlugin {
            file_path: folder.to_string_lossy().into_owned(),
            ..default()
        };
        let Some(mut app) = harness::headless_app_serving(None, true, assets) else {
            eprintln!("no GPU adapter: install lavapipe (apt-get install mesa-vulkan-drivers)");
            std::process::exit(1);
        };
        let target = harness::hdr_target(&mut app, size);
        let world = app.world_mut();
        let camera = (
            harness::linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            TracedGi::default(),
        );
        let camera = if builtin {
            harness::cornell::spawn_cornell_view(world, camera)
        } else {
            let scene = world
                .resource::<AssetServer>()
                .load(GltfAssetLabel::Scene(0).from_asset(file));
            world.spawn(WorldAssetRoot(scene));
            world.spawn(camera).id()
        };
        // The scene's first BVH, then the camera framed on it (glTF scenes).
        harness::update_until(&mut app, 10_000, |app| {
            app.world()
                .resource::<TracedGiScene>()
                .bvh
                .as_ref()
                .is_some_and(|b| b.triangle_count() > 0)
        });
        let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
        let (min, max) = bvh.bounds();
        let extent = (max - min).max_element();
        if !builtin {
            *app.world_mut().get_mut::<Transform>(camera).unwrap() =
                harness::example::framing(&bvh);
        }
        let start = *app.world().get::<Transform>(camera).unwrap();
        for _ in 0..10 {
            app.update();
        }
        let render = app.sub_app(bevy::render::RenderApp).world();
        let info = render.resource::<bevy::render::renderer::RenderAdapterInfo>();
        let (cpu_adapter, adapter) = (info.device_type == wgpu::DeviceType::Cpu, info.name.clone());
        let mut bench = Self {
            app,
            camera,
            target,
            start,
            extent,
            has_timestamps: false,
            cpu_adapter,
            adapter,
            size,
            world_cache_slots: None,
        };
        bench.has_timestamps = bench.pass_ms("far_trace", None).is_some();
        bench
    }

    pub fn gi(&mut self) -> Mut<'_, TracedGi> {
        self.app
            .world_mut()
            .get_mut::<TracedGi>(self.camera)
            .unwrap()
    }

    pub fn set_pose(&mut self, pose: Transform) {
        *self
            .app
            .world_mut()
            .get_mut::<Transform>(self.camera)
            .unwrap() = pose;
    }

    /// Applies `config`'s settings (the debug view kept).
    pub fn apply(&mut self, config: &Config) {
        let view = self.gi().debug_view;
        let mut settings = config.settings();
        if let Some(slots) = self.world_cache_slots {
            settings.world_cache.slots = slots;
        }
        *self.gi() = TracedGi {
            debug_view: view,
            ..settings
        };
    }

    /// Starts the view's temporal history over on the next frame ([`ResetGiHistory`]).
    pub fn reset_history(&mut self) {
        self.app
            .world_mut()
            .entity_mut(self.camera)
            .insert(ResetGiHistory);
    }

    /// Applies `config`, and for the temporal filter starts a fresh history (the previous
    /// configuration's is not this one's) and lets it converge.
    pub fn settle(&mut self, config: &Config) {
        self.apply(config);
        if config.filter == FarFilter::Spatiotemporal {
            self.reset_history();
            for _ in 0..CONVERGE_FRAMES {
                self.app.update();
            }
        } else {
            self.app.update();
        }
    }

    /// The latest GPU time of `pass`, if measured after `since`.
    pub fn pass_ms(&self, pass: &str, since: Option<std::time::Instant>) -> Option<f64> {
        self.span_ms(&format!("traced_gi/{pass}"), since)
    }

    /// The latest GPU time of any render diagnostic span (`render/<span>/elapsed_gpu`), if
    /// measured after `since`.
    pub fn span_ms(&self, span: &str, since: Option<std::time::Instant>) -> Option<f64> {
        let (time, ms) = self.span_measurement(span)?;
        since.is_none_or(|s| time > s).then_some(ms)
    }

    /// A reading of `span` newer than `since`, which moves on to it: each reading is taken once
    /// however many frames ask before the next arrives.
    pub fn next_span_ms(&self, span: &str, since: &mut std::time::Instant) -> Option<f64> {
        let (time, ms) = self
            .span_measurement(span)
            .filter(|(time, _)| *time > *since)?;
        *since = time;
        Some(ms)
    }

    /// When `span`'s latest reading was taken, and its GPU ms.
    fn span_measurement(&self, span: &str) -> Option<(std::time::Instant, f64)> {
        let path = DiagnosticPath::new(format!("render/{span}/elapsed_gpu"));
        let m = self
            .app
            .world()
            .resource::<DiagnosticsStore>()
            .get(&path)?
            .measurement()?;
        Some((m.time, m.value))
    }

    /// The camera's `view` as linear values (irradiance views × π: irradiance). Renders the
    /// frame it reads.
    pub fn capture(&mut self, view: DebugView) -> LinearImage {
        if self.gi().debug_view != view {
            self.gi().debug_view = view;
        }
        let image = harness::capture(&mut self.app, &self.target);
        let mut linear = LinearImage::from_rgba(image.width, image.height, &image.pixels);
        if view == DebugView::IndirectIrradiance {
            linear
                .pixels
                .iter_mut()
                .for_each(|p| *p *= std::f32::consts::PI);
        }
        linear
    }

    /// Converges the reference of the current view to `samples` paths per pixel, with a
    /// progress bar: one-bounce or multi-bounce as the camera's [`TracedGi::bounces`] is (what
    /// the method estimates).
    pub fn reference(&mut self, what: &str, samples: u32) -> Truth {
        let reference = match self.gi().bounces {
            Bounces::One => TracedGiReference::one_bounce(),
            Bounces::Multi => TracedGiReference::multi_bounce(),
        };
        self.app
            .world_mut()
            .entity_mut(self.camera)
            .insert(TracedGiReference {
                max_samples: samples,
                ..reference
            });
        let camera = self.camera;
        let bar = progress_bar(what, samples as u64, "paths per pixel");
        loop {
            let done = self
                .app
                .world()
                .resource::<TracedGiReferenceProgress>()
                .samples(camera)
                .unwrap_or(0);
            bar.set_position(done as u64);
            if done >= samples {
                break;
            }
            self.app.update();
        }
        bar.finish();
        let truth = Truth {
            irradiance: self.capture(DebugView::IndirectIrradiance),
            final_image: tonemapped(&self.capture(DebugView::Final)),
            standard_error: self.capture(DebugView::StandardError),
        };
        self.app
            .world_mut()
            .entity_mut(self.camera)
            .remove::<TracedGiReference>();
        self.app.update();
        truth
    }

    /// The errors of the current settings, averaged over [`ERROR_FRAMES`] frames; each frame's
    /// images are the mean of `frames` consecutive frames (brute force's accumulation).
    pub fn errors(&mut self, truth: &Truth, frames: u32) -> Errors {
        let n = ERROR_FRAMES as f64;
        let mut e = Errors::default();
        for _ in 0..ERROR_FRAMES {
            let irradiance = self.mean_capture(DebugView::IndirectIrradiance, frames);
            e.relative_rmse += relative_rmse(&irradiance, &truth.irradiance) / n;
            e.mean_relative_error += mean_relative_error(&irradiance, &truth.irradiance) / n;
            let final_image = tonemapped(&self.mean_capture(DebugView::Final, frames));
            e.psnr += psnr(&final_image, &truth.final_image) / n;
            e.ssim += ssim(&final_image, &truth.final_image) / n;
        }
        e
    }

    /// The mean of `frames` consecutive captures of `view`.
    pub fn mean_capture(&mut self, view: DebugView, frames: u32) -> LinearImage {
        mean_of(frames, || self.capture(view))
    }

    /// Measures `config`'s errors after it settles.
    pub fn measure(&mut self, truth: &Truth, config: &Config) -> Errors {
        self.settle(config);
        self.errors(truth, config.frames())
    }
}

/// The mean of `frames` images (at least one) that `next` gives in turn.
pub fn mean_of(frames: u32, mut next: impl FnMut() -> LinearImage) -> LinearImage {
    let mut sum = next();
    for _ in 1..frames {
        let image = next();
        sum.pixels
            .iter_mut()
            .zip(&image.pixels)
            .for_each(|(s, n)| *s += *n);
    }
    let scale = 1.0 / frames.max(1) as f32;
    sum.pixels.iter_mut().for_each(|p| *p *= scale);
    sum
}
