//! What GI did in a frame, for users and tests: rays and shadow rays traced (counted on the GPU,
//! read back asynchronously), BVH builds, bytes uploaded, each view's scene features and the
//! passes that ran, with what they were specialised on. Read [`TracedGiStats`] in the main world;
//! the counts are also diagnostics (`traced_gi/rays`, `traced_gi/shadow_rays`,
//! `traced_gi/bytes_uploaded`, `traced_gi/bvh_builds` in `DiagnosticsStore`).

use std::sync::{Arc, Mutex, atomic::Ordering};

use bevy::{
    diagnostic::{Diagnostic, DiagnosticPath, Diagnostics, RegisterDiagnostic},
    prelude::*,
    render::{
        render_resource::{Buffer, BufferDescriptor, BufferUsages},
        renderer::{RenderDevice, RenderQueue},
        sync_world::MainEntity,
    },
};

use super::{
    readback::Readbacks,
    specialization::{SceneFeatures, ViewFeatures},
    uniform::{PassUniformUploads, TracedGiUniforms},
};
use crate::{
    lighting::{emitters::SceneEmitters, lights::GpuLights},
    scene::{GpuScene, TracedGiSceneStats},
};

/// One pass that ran for a view.
#[derive(Clone, Debug, PartialEq)]
pub struct PassRun {
    /// `hbao` or `ray_traced_ao`, `far_trace`, `far_filter`, `reference` or `composite`.
    pub pass: &'static str,
    /// The scene features its pipeline was specialised on (trace passes only).
    pub specialized_on: Option<SceneFeatures>,
}

/// What a GI view had and ran in a frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ViewStats {
    /// The camera (main world).
    pub camera: Option<Entity>,
    /// Its scene's features.
    pub features: SceneFeatures,
    /// Whether its far field was traced (false when nothing gives it light).
    pub far_field_traced: bool,
    /// GPU bytes of its world cache (0 without one: one bounce, or nothing to bounce).
    pub world_cache_bytes: u64,
    /// The passes that ran, in order.
    pub passes: Vec<PassRun>,
}

/// One frame of GI work.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameStats {
    /// Closest-hit rays traced (far field and reference), as the GPU counted them. Read back
    /// asynchronously: these are from a frame or two earlier than the rest.
    pub rays: u64,
    /// Shadow rays traced.
    pub shadow_rays: u64,
    /// World-cache cells that traced rays this frame, over all views (read back as `rays`),
    /// each [`crate::WorldCacheSettings::rays_per_update`] rays with their shadow rays (not in
    /// `rays` and `shadow_rays`, which count the far trace's and the reference's).
    pub world_cache_updates: u64,
    /// World-cache cells alive (looked up within their lifetime: the list of live cells the
    /// cache's passes work through), over all views (read back as `rays`).
    pub world_cache_cells: u64,
    /// BVH builds finished since the app started.
    pub bvh_builds: u64,
    /// Bytes written to GPU buffers this frame: scene BVH, lights, emitters, view uniforms.
    pub bytes_uploaded: u64,
    /// Of those, scene data (BVH, lights, emitters): 0 on frames where nothing changed.
    pub scene_bytes_uploaded: u64,
    /// Of the scene's, BLAS data (triangles and their trees): 0 on frames where only entities
    /// moved, which upload the TLAS, instance and material tables alone.
    pub blas_bytes_uploaded: u64,
    /// Each GI view.
    pub views: Vec<ViewStats>,
}

impl FrameStats {
    /// The stats of `camera`'s view.
    pub fn view(&self, camera: Entity) -> Option<&ViewStats> {
        self.views.iter().find(|v| v.camera == Some(camera))
    }

    /// The passes `camera` ran, by name.
    pub fn passes_run(&self, camera: Entity) -> Vec<&'static str> {
        self.view(camera)
            .map(|v| v.passes.iter().map(|p| p.pass).collect())
            .unwrap_or_default()
    }
}

#[derive(Default)]
struct Shared {
    current: FrameStats,
    last: FrameStats,
    /// The last counters read back: rays, shadow rays, cache updates, live cells.
    counters: [u64; 4],
    /// Scene, light and emitter bytes uploaded up to the last frame (they only grow).
    scene_bytes_so_far: u64,
    /// Of those, BLAS bytes.
    blas_bytes_so_far: u64,
    /// Pass uniform bytes written up to the last frame.
    pass_uniform_bytes_so_far: u64,
}

/// The last complete frame's GI stats (shared by the main and render worlds).
#[derive(Resource, Clone, Default)]
pub struct TracedGiStats(Arc<Mutex<Shared>>);

impl TracedGiStats {
    /// The last frame the render world finished.
    pub fn last_frame(&self) -> FrameStats {
        self.0.lock().map(|s| s.last.clone()).unwrap_or_default()
    }

    fn with(&self, f: impl FnOnce(&mut FrameStats)) {
        if let Ok(mut s) = self.0.lock() {
            f(&mut s.current);
        }
    }

    /// Whether `pass` has run for `camera` so far this frame (a pass that reads another's output
    /// skips a frame the other could not run in, e.g. while its pipeline compiles).
    pub fn ran(&self, camera: Entity, pass: &'static str) -> bool {
        self.0.lock().is_ok_and(|s| {
            s.current
                .views
                .iter()
                .find(|v| v.camera == Some(camera))
                .is_some_and(|v| v.passes.iter().any(|p| p.pass == pass))
        })
    }

    /// Records the size of `camera`'s world cache.
    pub(crate) fn world_cache(&self, camera: Entity, bytes: u64) {
        self.with(|f| {
            if let Some(v) = f.views.iter_mut().find(|v| v.camera == Some(camera)) {
                v.world_cache_bytes = bytes;
            }
        });
    }

    /// Records a pass that ran for `camera`.
    pub(crate) fn pass(&self, camera: Entity, pass: &'static str, on: Option<SceneFeatures>) {
        self.with(|f| {
            if let Some(v) = f.views.iter_mut().find(|v| v.camera == Some(camera)) {
                v.passes.push(PassRun {
                    pass,
                    specialized_on: on,
                });
            }
        });
    }
}

/// Diagnostic paths of the counts.
pub const RAYS: DiagnosticPath = DiagnosticPath::const_new("traced_gi/rays");
/// Shadow rays per frame.
pub const SHADOW_RAYS: DiagnosticPath = DiagnosticPath::const_new("traced_gi/shadow_rays");
/// Bytes uploaded per frame.
pub const BYTES_UPLOADED: DiagnosticPath = DiagnosticPath::const_new("traced_gi/bytes_uploaded");
/// BVH builds so far.
pub const BVH_BUILDS: DiagnosticPath = DiagnosticPath::const_new("traced_gi/bvh_builds");

/// Plugin-internal: the main-world side.
pub(crate) fn build(app: &mut App) {
    app.init_resource::<TracedGiStats>()
        .register_diagnostic(Diagnostic::new(RAYS))
        .register_diagnostic(Diagnostic::new(SHADOW_RAYS))
        .register_diagnostic(Diagnostic::new(BYTES_UPLOADED))
        .register_diagnostic(Diagnostic::new(BVH_BUILDS))
        .add_systems(Last, publish_diagnostics);
}

fn publish_diagnostics(
    stats: Res<TracedGiStats>,
    scene: Res<TracedGiSceneStats>,
    mut diagnostics: Diagnostics,
) {
    let Ok(mut shared) = stats.0.lock() else {
        return;
    };
    shared.last.bvh_builds = scene.bvh_builds;
    let last = shared.last.clone();
    diagnostics.add_measurement(&RAYS, || last.rays as f64);
    diagnostics.add_measurement(&SHADOW_RAYS, || last.shadow_rays as f64);
    diagnostics.add_measurement(&BYTES_UPLOADED, || last.bytes_uploaded as f64);
    diagnostics.add_measurement(&BVH_BUILDS, || last.bvh_builds as f64);
}

/// The GPU's ray counters (render world): `[rays, shadow rays, world-cache cells updated,
/// world-cache cells alive]`, zeroed each frame, copied to
/// one of a few staging buffers after the frame and mapped without waiting.
#[derive(Resource)]
pub struct RayCounters {
    /// What the trace passes bind (`@group(2)`).
    pub buffer: Buffer,
    staging: Readbacks<()>,
}

/// Bytes of the counters: four u32.
const COUNTER_BYTES: u64 = 16;

impl FromWorld for RayCounters {
    fn from_world(world: &mut World) -> Self {
        let device = world.resource::<RenderDevice>();
        Self {
            buffer: device.create_buffer(&BufferDescriptor {
                label: Some("traced_gi_ray_counters"),
                size: COUNTER_BYTES,
                usage: BufferUsages::STORAGE | BufferUsages::COPY_SRC | BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            // Three in flight: a readback may take a frame or two.
            staging: Readbacks::new(device, "traced_gi_ray_counters_readback", COUNTER_BYTES, 3),
        }
    }
}

/// Starts the frame's stats and zeroes the counters.
pub fn begin_frame(stats: Res<TracedGiStats>, counters: Res<RayCounters>, queue: Res<RenderQueue>) {
    if let Ok(mut s) = stats.0.lock() {
        s.current = FrameStats::default();
    }
    queue.write_buffer(&counters.buffer, 0, &[0; COUNTER_BYTES as usize]);
}

/// Records each GI view's features, before its passes run.
pub fn record_views(views: Query<(&MainEntity, &ViewFeatures)>, stats: Res<TracedGiStats>) {
    stats.with(|f| {
        f.views
            .extend(views.iter().map(|(camera, features)| ViewStats {
                camera: Some(camera.id()),
                features: features.present,
                far_field_traced: features.lit,
                world_cache_bytes: 0,
                passes: Vec::new(),
            }))
    });
}

/// What was uploaded to the GPU, as the scene, lighting and uniform resources count it.
#[derive(bevy::ecs::system::SystemParam)]
pub struct Uploads<'w> {
    scene: Option<Res<'w, GpuScene>>,
    lights: Option<Res<'w, GpuLights>>,
    emitters: Option<Res<'w, SceneEmitters>>,
    uniforms: Option<Res<'w, TracedGiUniforms>>,
    pass_uniforms: Option<Res<'w, PassUniformUploads>>,
}

impl Uploads<'_> {
    /// Scene, light and emitter bytes uploaded since the app started.
    fn scene_bytes_so_far(&self) -> u64 {
        self.scene.as_ref().map_or(0, |s| s.uploaded_bytes)
            + self.lights.as_ref().map_or(0, |l| l.uploaded_bytes)
            + self.emitters.as_ref().map_or(0, |e| e.uploaded_bytes)
    }

    /// BLAS bytes uploaded since the app started.
    fn blas_bytes_so_far(&self) -> u64 {
        self.scene.as_ref().map_or(0, |s| s.uploaded_blas_bytes)
    }

    /// Bytes of the pass families' own uniforms written since the app started.
    fn pass_uniform_bytes_so_far(&self) -> u64 {
        self.pass_uniforms
            .as_ref()
            .map_or(0, |p| p.0.load(Ordering::Relaxed))
    }

    /// The view uniforms, written every frame.
    fn uniform_bytes(&self) -> u64 {
        self.uniforms
            .as_ref()
            .and_then(|u| u.0.buffer())
            .map_or(0, |b| b.size())
    }
}

/// Finishes the frame: reads back counters that arrived, starts one more readback, and publishes
/// the frame.
pub fn end_frame(
    stats: Res<TracedGiStats>,
    mut counters: ResMut<RayCounters>,
    uploads: Uploads,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    let mut rays = None;
    // Map callbacks run when the device is polled.
    let _ = device.poll(bevy::render::render_resource::PollType::Poll);
    for (bytes, ()) in counters.staging.arrived() {
        let words: [u32; 4] = bytemuck::pod_read_unaligned(&bytes[..16]);
        rays = Some(words.map(|w| w as u64));
    }
    let source = counters.buffer.clone();
    counters.staging.start(
        &device,
        &queue,
        "traced_gi_ray_counters_readback",
        COUNTER_BYTES,
        (),
        |encoder, staging| encoder.copy_buffer_to_buffer(&source, 0, staging, 0, COUNTER_BYTES),
    );
    if let Ok(mut s) = stats.0.lock() {
        if let Some(r) = rays {
            s.counters = r;
        }
        let mut frame = std::mem::take(&mut s.current);
        [
            frame.rays,
            frame.shadow_rays,
            frame.world_cache_updates,
            frame.world_cache_cells,
        ] = s.counters;
        let scene_bytes = uploads.scene_bytes_so_far();
        frame.scene_bytes_uploaded = scene_bytes - s.scene_bytes_so_far;
        let pass_uniform_bytes = uploads.pass_uniform_bytes_so_far();
        frame.bytes_uploaded = frame.scene_bytes_uploaded
            + uploads.uniform_bytes()
            + (pass_uniform_bytes - s.pass_uniform_bytes_so_far);
        s.scene_bytes_so_far = scene_bytes;
        let blas_bytes = uploads.blas_bytes_so_far();
        frame.blas_bytes_uploaded = blas_bytes - s.blas_bytes_so_far;
        s.blas_bytes_so_far = blas_bytes;
        s.pass_uniform_bytes_so_far = pass_uniform_bytes;
        frame.bvh_builds = s.last.bvh_builds;
        s.last = frame;
    }
}
