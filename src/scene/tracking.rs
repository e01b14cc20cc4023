//! Keeps the scene BVH current in the main world: change detection and gathering, then BVH builds
//! on the async compute task pool, or on the web (where that pool is the frame's own thread) in
//! slices of bounded work, one per frame ([`super::bvh::SlicedBuild`]); [`super::upload`] takes
//! them to the GPU.
//!
//! A static scene costs only the change checks per frame. While a new BVH builds, the previous
//! one stays in use; changes that arrive during a build start one more build when it finishes.

use std::sync::Arc;

use bevy::{
    asset::{AssetEvent, AssetId, Assets},
    camera::visibility::InheritedVisibility,
    ecs::{entity::EntityHashSet, prelude::*},
    image::Image,
    log::{error, warn},
    mesh::{Mesh, Mesh3d},
    pbr::{MeshMaterial3d, StandardMaterial},
    platform::collections::{HashMap, HashSet},
    prelude::*,
    render::extract_resource::ExtractResource,
    tasks::{AsyncComputeTaskPool, Task, block_on, poll_once},
};

use super::{
    bvh::{BvhBuildError, BvhBuildSettings, GpuMaterial, SceneBvh, SlicedBuild},
    gather::{GatherCounts, gather_mesh},
    geometry::SceneGeometry,
    materials::gpu_material,
};

/// The newest finished scene BVH: what GI traces. Replaced whole when a rebuild finishes.
#[derive(Resource, Clone, Default, ExtractResource)]
pub struct TracedGiScene {
    /// The BVH, `None` until the first build finishes.
    pub bvh: Option<Arc<SceneBvh>>,
    /// Counts finished builds; the render world re-uploads when it changes.
    pub generation: u64,
}

/// What went into the scene BVH and what was left out, for users and tests.
#[derive(Resource, Clone, Debug, Default, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct TracedGiSceneStats {
    /// Triangles in the current BVH.
    pub triangles: usize,
    /// Mesh entities that contributed triangles.
    pub meshes: usize,
    /// Distinct materials.
    pub materials: usize,
    /// Triangles dropped for NaN or infinite coordinates, over the last gather.
    pub dropped_non_finite: usize,
    /// Triangles dropped for zero area, over the last gather.
    pub dropped_degenerate: usize,
    /// Triangles dropped for out-of-range indices, over the last gather.
    pub dropped_bad_index: usize,
    /// Mesh entities skipped whole (not triangles, no positions, no CPU data), over the last gather.
    pub skipped_meshes: usize,
    /// BVH builds finished since the app started.
    pub bvh_builds: u64,
    /// Time the gather that fed the last build took, in milliseconds (in the frame, on every
    /// platform).
    pub last_gather_ms: f32,
    /// Time the last build took, in milliseconds (on the web: its slices' time added up).
    pub last_build_ms: f32,
    /// The longest the last build held up a frame, in milliseconds: 0 where it runs beside the
    /// frames; on the web its longest slice.
    pub last_build_blocking_ms: f32,
    /// Bytes the current BVH takes in GPU storage buffers.
    pub gpu_bytes: u64,
    /// Why the last build failed, if it did.
    pub last_error: Option<String>,
}

impl TracedGiSceneStats {
    /// Copies what a gather counted (not what a build measured).
    fn copy_gather_counts_to(&self, to: &mut Self) {
        to.meshes = self.meshes;
        to.materials = self.materials;
        to.dropped_non_finite = self.dropped_non_finite;
        to.dropped_degenerate = self.dropped_degenerate;
        to.dropped_bad_index = self.dropped_bad_index;
        to.skipped_meshes = self.skipped_meshes;
    }
}

/// A BVH build in flight.
enum PendingBuild {
    /// On the task pool, beside the frames; with its wall time in ms.
    Task(Task<(Result<SceneBvh, BvhBuildError>, f32)>),
    /// In slices, one per frame.
    Sliced(Box<SlicedBuild>),
}

/// Whether builds run in slices: where the task pool runs on the frame's thread (the web).
const SLICED_BUILDS: bool = cfg!(target_arch = "wasm32");

/// Work per slice of a sliced build (at least one chunk; see [`SlicedBuild::step`]).
const SLICE_BUDGET: std::time::Duration = std::time::Duration::from_millis(20);

#[derive(Resource, Default)]
pub(crate) struct SceneBuildState {
    /// Something changed since the last gather.
    dirty: bool,
    /// The build in flight and the stats of the gather that fed it.
    build: Option<PendingBuild>,
    pending_stats: TracedGiSceneStats,
    /// Fingerprint of the geometry last sent to a build: change detection also fires for
    /// changes that leave the triangles as they were (a transform set to its own value,
    /// bookkeeping in the frames after a spawn), and those must not cost a build.
    built_fingerprint: Option<u64>,
    /// Textures the last gather read (a change to one of them means a new gather).
    textures: HashSet<AssetId<Image>>,
    /// Entities and meshes already warned about: each problem is reported once.
    warned_entities: EntityHashSet,
    warned_meshes: HashSet<AssetId<Mesh>>,
    /// Materials already warned about for invalid colours (once each).
    warned_materials: HashSet<AssetId<StandardMaterial>>,
}

type MeshEntity<'a> = (
    Entity,
    &'a Mesh3d,
    &'a MeshMaterial3d<StandardMaterial>,
    &'a GlobalTransform,
    &'a InheritedVisibility,
);

/// A mesh entity whose triangles, material or visibility may have changed.
type SceneEntityChanged = (
    With<Mesh3d>,
    With<MeshMaterial3d<StandardMaterial>>,
    Or<(
        Changed<GlobalTransform>,
        Changed<Mesh3d>,
        Changed<MeshMaterial3d<StandardMaterial>>,
        Changed<InheritedVisibility>,
    )>,
);

pub(crate) fn detect_scene_changes(
    mut state: ResMut<SceneBuildState>,
    changed: Query<(), SceneEntityChanged>,
    mut removed_meshes: RemovedComponents<Mesh3d>,
    mut removed_materials: RemovedComponents<MeshMaterial3d<StandardMaterial>>,
    mut mesh_events: MessageReader<AssetEvent<Mesh>>,
    mut material_events: MessageReader<AssetEvent<StandardMaterial>>,
    mut image_events: MessageReader<AssetEvent<Image>>,
) {
    let mut dirty = !changed.is_empty();
    dirty |= removed_meshes.read().count() > 0;
    dirty |= removed_materials.read().count() > 0;
    // Unused event kinds (an asset merely loaded as a dependency) do not change geometry.
    dirty |= mesh_events
        .read()
        .any(|e| !matches!(e, AssetEvent::Unused { .. }));
    dirty |= material_events
        .read()
        .any(|e| !matches!(e, AssetEvent::Unused { .. }));
    let textures = &state.textures;
    dirty |= image_events.read().any(|e| match e {
        AssetEvent::Added { id }
        | AssetEvent::Modified { id }
        | AssetEvent::LoadedWithDependencies { id } => textures.contains(id),
        _ => false,
    });
    state.dirty |= dirty;
}

pub(crate) fn start_scene_build(
    mut state: ResMut<SceneBuildState>,
    mut current_stats: ResMut<TracedGiSceneStats>,
    entities: Query<MeshEntity>,
    meshes: Res<Assets<Mesh>>,
    materials: Res<Assets<StandardMaterial>>,
    images: Res<Assets<Image>>,
) {
    if !state.dirty || state.build.is_some() {
        return;
    }
    state.dirty = false;
    let state = &mut *state;
    let gather_start = bevy::platform::time::Instant::now();

    let mut geometry = SceneGeometry::default();
    let mut material_index: HashMap<AssetId<StandardMaterial>, u32> = HashMap::default();
    let mut stats = TracedGiSceneStats::default();
    let mut counts = GatherCounts::default();
    state.textures.clear();
    for (entity, mesh3d, material3d, transform, visibility) in &entities {
        if !visibility.get() {
            continue;
        }
        // Not loaded yet: its AssetEvent will mark the scene dirty when it arrives.
        let (Some(mesh), Some(material)) = (meshes.get(&mesh3d.0), materials.get(&material3d.0))
        else {
            continue;
        };
        let index = *material_index.entry(material3d.id()).or_insert_with(|| {
            let converted = gpu_material(material, &images);
            if converted.replaced_invalid && state.warned_materials.insert(material3d.id()) {
                warn!(
                    "traced GI: material {:?} of entity {entity} has a NaN, infinite or negative \
                     colour or factor; GI treats it as 0",
                    material3d.id()
                );
            }
            let gpu = converted.material;
            for texture in [&material.base_color_texture, &material.emissive_texture]
                .into_iter()
                .flatten()
            {
                state.textures.insert(texture.id());
            }
            geometry.materials.push(gpu);
            (geometry.materials.len() - 1) as u32
        });
        match gather_mesh(mesh, &transform.affine(), index, &mut geometry) {
            Ok(c) => {
                if c.dropped() > 0 && state.warned_meshes.insert(mesh3d.id()) {
                    warn!(
                        "traced GI: mesh {:?} of entity {entity} has {} bad triangles left out \
                         ({} with NaN/infinite vertices, {} of zero area, {} with indices out \
                         of range); see TracedGiSceneStats",
                        mesh3d.id(),
                        c.dropped(),
                        c.non_finite,
                        c.degenerate,
                        c.bad_index
                    );
                }
                counts += c;
                stats.meshes += 1;
            }
            Err(e) => {
                stats.skipped_meshes += 1;
                if state.warned_entities.insert(entity) {
                    warn!("traced GI: entity {entity} is left out of GI because {e}");
                }
            }
        }
    }
    if geometry.materials.is_empty() {
        geometry.materials.push(GpuMaterial::default());
    }
    stats.materials = material_index.len();
    stats.dropped_non_finite = counts.non_finite;
    stats.dropped_degenerate = counts.degenerate;
    stats.dropped_bad_index = counts.bad_index;
    let fingerprint = geometry.fingerprint();
    stats.last_gather_ms = gather_start.elapsed().as_secs_f32() * 1000.0;
    if state.built_fingerprint == Some(fingerprint) {
        // Same triangles: no build, but the meshes skipped whole may have changed.
        let mut updated = current_stats.clone();
        stats.copy_gather_counts_to(&mut updated);
        if updated != *current_stats {
            *current_stats = updated;
        }
        return;
    }
    state.built_fingerprint = Some(fingerprint);
    state.pending_stats = stats;
    state.build = Some(if SLICED_BUILDS {
        PendingBuild::Sliced(Box::new(SlicedBuild::new(
            geometry,
            BvhBuildSettings::default(),
            SlicedBuild::DEFAULT_CHUNK_REFERENCES,
        )))
    } else {
        PendingBuild::Task(AsyncComputeTaskPool::get().spawn(async move {
            let start = bevy::platform::time::Instant::now();
            let result = SceneBvh::build(&geometry);
            (result, start.elapsed().as_secs_f32() * 1000.0)
        }))
    });
}

pub(crate) fn finish_scene_build(
    mut state: ResMut<SceneBuildState>,
    mut scene: ResMut<TracedGiScene>,
    mut stats: ResMut<TracedGiSceneStats>,
) {
    let finished = match state.build.as_mut() {
        None => return,
        Some(PendingBuild::Task(task)) => block_on(poll_once(task)).map(|(r, ms)| (r, ms, 0.0)),
        Some(PendingBuild::Sliced(build)) => build.step(SLICE_BUDGET).map(|r| {
            let ms = |d: std::time::Duration| d.as_secs_f32() * 1000.0;
            (r, ms(build.worked()), ms(build.longest_step()))
        }),
    };
    let Some((result, ms, blocking_ms)) = finished else {
        return;
    };
    state.build = None;
    state.pending_stats.copy_gather_counts_to(&mut stats);
    stats.last_gather_ms = state.pending_stats.last_gather_ms;
    stats.bvh_builds += 1;
    stats.last_build_ms = ms;
    stats.last_build_blocking_ms = blocking_ms;
    stats.last_error = None;
    match result {
        Ok(bvh) => {
            stats.triangles = bvh.triangle_count();
            stats.gpu_bytes = bvh.gpu_bytes().total();
            scene.bvh = Some(Arc::new(bvh));
            scene.generation += 1;
        }
        Err(e) => {
            error!("traced GI: the scene BVH could not be built, GI keeps the previous one: {e}");
            stats.last_error = Some(e.to_string());
        }
    }
}
