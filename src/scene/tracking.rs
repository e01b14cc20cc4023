//! Keeps the scene BVH current in the main world, in two levels:
//!
//! - **A BLAS per mesh asset**, in the mesh's own space, shared by every entity that shows the
//!   mesh. It is built when the mesh is first seen and rebuilt only when the asset changes: on
//!   the async compute task pool (the mesh's triangles are gathered there too), or on the web,
//!   where that pool is the frame's own thread, in slices of bounded work, one per frame
//!   ([`super::bvh::SlicedBuild`]). While a BLAS builds, the previous one stays in use.
//! - **A BLAS per skinned or morphed entity** ([`super::deform`]), posed as Bevy draws it: built
//!   once (beside the frames, as above), then refit in place each frame its pose changes, and
//!   rebuilt beside the frames when the refit tree's cost has grown past
//!   [`DEFORM_REBUILD_COST_GROWTH`] times its build's. A refit keeps the BLAS's sizes, so the GPU
//!   takes it into its place in the buffers.
//! - **Instances and the TLAS** over them, rebuilt on the main thread whenever an entity's
//!   transform, visibility, mesh or material changes, or a BLAS build finishes: a thousand
//!   instances take well under a millisecond, and nothing of any triangle is copied.
//!
//! [`super::upload`] takes the result to the GPU: the BLASes when they change, else only the
//! tables (TLAS, instances, materials). A static scene costs only the change checks per frame.

use std::sync::Arc;

use bevy::{
    asset::{AssetEvent, AssetId, AssetServer, Assets, UntypedAssetId},
    camera::visibility::InheritedVisibility,
    ecs::{
        archetype::{ArchetypeId, Archetypes},
        component::Components,
        entity::{EntityHashMap, EntityHashSet},
        prelude::*,
        system::SystemParam,
    },
    image::Image,
    log::{error, warn},
    math::{Affine3A, Mat4},
    mesh::{
        Mesh, Mesh3d,
        morph::{MeshMorphWeights, MorphWeights},
        skinning::{SkinnedMesh, SkinnedMeshInverseBindposes},
    },
    platform::collections::{HashMap, HashSet},
    prelude::*,
    reflect::TypeRegistry,
    render::extract_resource::ExtractResource,
    tasks::{AsyncComputeTaskPool, Task, block_on, poll_once},
};

use super::{
    bvh::{
        Blas, BvhBuildError, BvhBuildSettings, GpuMaterial, SceneBvh, SceneInstance, SlicedBuild,
    },
    deform::{DeformSource, Pose, PosedVertices, pad},
    describe::{describe_asset, describe_entity},
    gather::{GatherCounts, GatherError, gather_mesh},
    geometry::SceneGeometry,
    materials::{ConvertedMaterial, TextureLayers, gpu_material},
    mesh_copy::{COPY_BUDGET_BYTES, CopyStep, MeshCopy},
    textures::{MAX_TEXTURE_LAYERS, SceneTextures, TextureWrap},
    traced_material::{NotTraced, TracedMaterials, TracedMesh3d, TracedSurface},
};

/// The newest scene BVH: what GI traces. Replaced whole when instances or BLASes change.
#[derive(Resource, Clone, Default, ExtractResource)]
pub struct TracedGiScene {
    /// The BVH, `None` until the first build finishes.
    pub bvh: Option<Arc<SceneBvh>>,
    /// Counts new scene BVHs; the render world uploads the tables when it changes.
    pub generation: u64,
    /// Counts changes to the set of BLASes; the render world uploads BLASes when it changes. A
    /// deformed BLAS refit in place (same slot, same sizes) does not count: the render world
    /// writes it over its old one.
    pub blas_generation: u64,
}

/// What went into the scene BVH and what was left out, for users and tests.
#[derive(Resource, Clone, Debug, Default, PartialEq, Reflect)]
#[reflect(Resource)]
pub struct TracedGiSceneStats {
    /// Triangles the current BVH traces (an instanced mesh's once per instance).
    pub triangles: usize,
    /// Triangles it stores: each BLAS's once, however many instances show it.
    pub stored_triangles: usize,
    /// Mesh entities that contributed triangles.
    pub meshes: usize,
    /// BLASes the instances show: one per distinct mesh, or a mesh's oriented parts
    /// ([`Blas::build_parts`]).
    pub blases: usize,
    /// Distinct materials.
    pub materials: usize,
    /// Texture layers the materials' textures take (at most [`MAX_TEXTURE_LAYERS`]).
    pub texture_layers: u32,
    /// Bytes of those layers on the GPU.
    pub texture_bytes: u64,
    /// Textures read by their mean colour because the layers were full.
    pub textures_over_cap: usize,
    /// Triangles dropped for NaN or infinite coordinates, over the meshes in the scene.
    pub dropped_non_finite: usize,
    /// Triangles dropped for zero area, over the meshes in the scene.
    pub dropped_degenerate: usize,
    /// Triangles dropped for out-of-range indices, over the meshes in the scene.
    pub dropped_bad_index: usize,
    /// Triangles kept but wound against their vertex normals, over the meshes in the scene
    /// ([`GatherCounts::wound_against_normals`]; a mesh with 1% or more of them is warned
    /// about).
    pub wound_against_normals: usize,
    /// Mesh entities skipped whole (not triangles, no positions, no CPU data, a transform that
    /// cannot be inverted).
    pub skipped_meshes: usize,
    /// Mesh entities traced as opaque occluders of
    /// [`UNREGISTERED_ALBEDO`](super::traced_material::UNREGISTERED_ALBEDO) because GI cannot
    /// read their material: its type has no
    /// [`TracedMaterialPlugin`](super::traced_material::TracedMaterialPlugin), or they have none
    /// (counted in `meshes` too).
    pub unregistered_material_meshes: usize,
    /// Mesh entities traced with a [`TracedMesh3d`] stand-in (counted in `meshes` too).
    pub proxy_meshes: usize,
    /// Skinned or morphed mesh entities traced as posed, each with a BLAS of its own (counted
    /// in `meshes` too).
    pub deformed_meshes: usize,
    /// Of those, the ones whose pose changed in the last frame, whose BLAS was refit.
    pub deforming_meshes: usize,
    /// Time posing and refitting them took in the last frame, in milliseconds (0 when none
    /// moved): what animated meshes cost the frame on the CPU.
    pub last_deform_ms: f32,
    /// Deformed BLASes refit since the app started.
    pub deform_refits: u64,
    /// Deformed BLASes rebuilt since the app started because their refit tree's cost grew past
    /// [`DEFORM_REBUILD_COST_GROWTH`] times its build's (first builds not counted).
    pub deform_rebuilds: u64,
    /// Scene BVHs finished since the app started: each is a TLAS build, with the BLASes that
    /// finished since the one before.
    pub bvh_builds: u64,
    /// BLAS builds finished since the app started.
    pub blas_builds: u64,
    /// Time the slowest of the last BLAS builds took with its gather, in milliseconds (on the
    /// web: its slices' time added up). The last builds are those applied together, in one
    /// frame: a scene spawned at once is built as one batch.
    pub last_build_ms: f32,
    /// The longest gather of the last BLAS builds, in milliseconds.
    pub last_gather_ms: f32,
    /// The longest the last BLAS builds held up a frame, in milliseconds: 0 where builds run
    /// beside the frames; on the web their longest slice.
    pub last_build_blocking_ms: f32,
    /// Time the last TLAS build took (instances gathered and the tree built), in milliseconds:
    /// what moving an entity costs the frame.
    pub last_tlas_ms: f32,
    /// Bytes the current BVH takes in GPU storage buffers.
    pub gpu_bytes: u64,
    /// Of those, the tables uploaded when anything moves (TLAS, instances, materials).
    pub gpu_table_bytes: u64,
    /// Why the last build failed, if it did.
    pub last_error: Option<String>,
}

/// A BLAS build's result: the BLAS or why not, the gather's counts, and times in ms (build with
/// gather, gather, longest frame held up).
type BlasResult = (Result<Vec<Blas>, BlasError>, GatherCounts, [f32; 3]);

/// Why a mesh has no BLAS.
#[derive(Clone, Debug)]
enum BlasError {
    Gather(GatherError),
    Build(BvhBuildError),
}

/// A BLAS build in flight.
enum PendingBuild {
    /// The mesh's data being copied out of its asset, a slice a frame, for the task.
    Copying(MeshCopy),
    /// On the task pool, beside the frames.
    Task(Task<BlasResult>),
    /// In slices, one per frame, with the gather's counts and time.
    Sliced(Box<SlicedBuild>, GatherCounts, f32),
}

/// Whether builds run in slices: where the task pool runs on the frame's thread (the web).
const SLICED_BUILDS: bool = cfg!(target_arch = "wasm32");

/// Work per slice of a sliced build (at least one chunk; see [`SlicedBuild::step`]).
const SLICE_BUDGET: std::time::Duration = std::time::Duration::from_millis(20);

/// One mesh asset's BLAS and its build.
struct BlasEntry {
    /// The BLASes instances of the mesh trace (one, or its oriented parts: see
    /// [`Blas::build_parts`]); empty until its first build finishes.
    parts: Vec<Arc<Blas>>,
    /// What the build of `parts` dropped.
    counts: GatherCounts,
    /// Why the mesh has no BLAS (it is then left out).
    error: Option<BlasError>,
    /// The build in flight, and the frame it started in (builds started in one frame are
    /// applied together, so a scene spawned at once appears at once).
    build: Option<(PendingBuild, u64)>,
    /// A finished build waiting for the others of its frame.
    finished: Option<(BlasResult, u64)>,
    /// The asset changed while a build was running: build again when it ends.
    stale: bool,
}

#[derive(Resource, Default)]
pub(crate) struct SceneBuildState {
    /// Frames seen (numbers the builds' batches).
    frame: u64,
    /// BLASes by mesh asset, and the order they were first seen in (the order in the GPU
    /// buffers, so a new mesh does not reorder the others).
    blases: HashMap<AssetId<Mesh>, BlasEntry>,
    blas_order: Vec<AssetId<Mesh>>,
    /// Instances, materials or BLASes changed since the last TLAS.
    dirty: bool,
    /// The BLASes of the current scene (to tell whether a new TLAS brings new ones), and the
    /// first of them that is a posed entity's.
    published_blases: Vec<Arc<Blas>>,
    published_first_deformed: usize,
    /// The instances, materials and texture layers of the current scene (a change to an entity
    /// that leaves them as they were costs no upload).
    published: Option<(Vec<SceneInstance>, Vec<GpuMaterial>, Arc<SceneTextures>)>,
    /// The materials' textures as layers (and those being resampled).
    texture_layers: TextureLayers,
    /// How images with Bevy's default sampler wrap: `ImagePlugin::default_sampler`'s address
    /// modes (set when the plugin finishes).
    pub(crate) default_wrap: [TextureWrap; 2],
    /// Whether the layers' cap was warned about.
    warned_texture_cap: bool,
    /// Textures the current materials read (a change to one means new materials).
    textures: HashSet<AssetId<Image>>,
    /// Materials converted for the GPU (resampling a texture takes a while): an
    /// entity that moves costs no conversion. Emptied when a material or texture changes.
    /// `None` is the stand-in for materials GI cannot read.
    converted: HashMap<Option<UntypedAssetId>, ConvertedMaterial>,
    /// Entities and meshes already warned about: each problem is reported once.
    warned_entities: EntityHashSet,
    warned_meshes: HashSet<AssetId<Mesh>>,
    /// Meshes already warned about for being wound against their normals.
    warned_wound_meshes: HashSet<AssetId<Mesh>>,
    /// Materials already warned about for invalid colours (once each).
    warned_materials: HashSet<UntypedAssetId>,
    /// Material types GI cannot read already warned about (once each; "" for no material).
    warned_material_types: HashSet<String>,
    /// Skinned and morphed entities' own BLASes, and the order they were first seen in (their
    /// slots follow the meshes' BLASes in that order).
    deformed: EntityHashMap<DeformedEntry>,
    deformed_order: Vec<Entity>,
    /// What posing each deformed mesh asset needs (read once, shared by its entities), or why
    /// it cannot be traced.
    deform_sources: HashMap<AssetId<Mesh>, Result<Arc<DeformSource>, GatherError>>,
}

/// A refit tree whose cost (by the surface-area heuristic, [`Blas::sah_cost`]) has grown past
/// this factor of its last build's is rebuilt, beside the frames; it is refit meanwhile. At
/// 1.25 a character's rays stay within about 1.2× of a fresh build's cost per ray (`benches/deform.rs`).
pub const DEFORM_REBUILD_COST_GROWTH: f32 = 1.25;

/// A deformed BLAS build in flight: on the task pool, or in slices on the web.
enum DeformBuild {
    Task(Task<Result<Blas, BvhBuildError>>),
    Sliced(Box<SlicedBuild>, (usize, usize)),
}

impl DeformBuild {
    /// Builds the posed `geometry`'s BLAS, padded to `capacity` ([`DeformSource::build`]).
    fn start(geometry: SceneGeometry, capacity: (usize, usize)) -> Self {
        if SLICED_BUILDS {
            return Self::Sliced(
                Box::new(SlicedBuild::new(
                    geometry,
                    DeformSource::build_settings(),
                    SlicedBuild::DEFAULT_CHUNK_REFERENCES,
                )),
                capacity,
            );
        }
        Self::Task(
            AsyncComputeTaskPool::get()
                .spawn(async move { DeformSource::build(&geometry, capacity) }),
        )
    }

    /// The built BLAS once done (a slice of work on the web).
    fn poll(&mut self) -> Option<Result<Blas, BvhBuildError>> {
        match self {
            Self::Task(task) => block_on(poll_once(task)),
            Self::Sliced(build, capacity) => build
                .step(SLICE_BUDGET)
                .map(|r| r.map(|blas| pad(blas, *capacity))),
        }
    }
}

/// A skinned or morphed entity's BLAS, posed as the entity is drawn.
struct DeformedEntry {
    mesh: AssetId<Mesh>,
    /// The BLAS and the pose it is in; `None` until its first build finishes. A pose with joints
    /// is in world space (skinned: Bevy does not apply the entity's transform), one without in
    /// the mesh's own space, placed by the entity's transform.
    blas: Option<(Arc<Blas>, Pose)>,
    /// The cost of its tree when it was built ([`Blas::sah_cost`]).
    built_cost: f32,
    /// A build in flight, and the pose it builds.
    build: Option<(DeformBuild, Pose)>,
    /// The posed vertices and triangles (kept to reuse their memory).
    posed: PosedVertices,
    geometry: SceneGeometry,
}

impl DeformedEntry {
    fn new(mesh: AssetId<Mesh>) -> Self {
        Self {
            mesh,
            blas: None,
            built_cost: 0.0,
            build: None,
            posed: PosedVertices::default(),
            geometry: SceneGeometry::default(),
        }
    }

    /// Starts the build of its BLAS in `pose`, whose vertices `posed` holds.
    fn start_build(&mut self, source: &DeformSource, pose: Pose) {
        source.geometry(&self.posed, &mut self.geometry);
        let build = DeformBuild::start(self.geometry.clone(), source.blas_capacity());
        self.build = Some((build, pose));
    }
}

/// Whether GI poses an entity's mesh: skinned or morphed, and traced by its own mesh (a
/// [`TracedMesh3d`] stand-in is rigid).
fn deforms(proxy: bool, skinned: bool, morphed: bool) -> bool {
    !proxy && (skinned || morphed)
}

/// The pose of an entity as Bevy draws it this frame, or `None` while its joints or inverse
/// bind poses are not there yet.
fn pose_of(
    skin: Option<&SkinnedMesh>,
    morph: Option<&MeshMorphWeights>,
    transforms: &Query<&GlobalTransform>,
    bindposes: &Assets<SkinnedMeshInverseBindposes>,
    morph_weights: &Query<&MorphWeights>,
) -> Option<Pose> {
    let joints = match skin {
        Some(skin) => {
            let inverse_bindposes = bindposes.get(&skin.inverse_bindposes)?;
            skin.joints
                .iter()
                .zip(inverse_bindposes.iter())
                .map(|(&joint, inverse_bindpose)| {
                    let joint = transforms.get(joint).ok()?;
                    // `extract_joints_for_skin`: the joint's transform × its inverse bind pose.
                    Some(Affine3A::from_mat4(
                        Mat4::from(joint.affine()) * *inverse_bindpose,
                    ))
                })
                .collect::<Option<Vec<_>>>()?
        }
        None => Vec::new(),
    };
    let weights = match morph {
        Some(MeshMorphWeights::Value { weights }) => weights.clone(),
        Some(MeshMorphWeights::Reference(entity)) => morph_weights
            .get(*entity)
            .map(|w| w.weights().to_vec())
            .unwrap_or_default(),
        None => Vec::new(),
    };
    Some(Pose { joints, weights })
}

/// The entities GI poses: skinned or morphed, traced by their own mesh.
type PosedEntity = (
    Or<(With<SkinnedMesh>, With<MeshMorphWeights>)>,
    With<Mesh3d>,
    Without<TracedMesh3d>,
    Without<NotTraced>,
);

/// What posing an entity reads of it.
type DeformedEntity<'a> = (
    Entity,
    Option<&'a Name>,
    &'a Mesh3d,
    &'a InheritedVisibility,
    Option<&'a SkinnedMesh>,
    Option<&'a MeshMorphWeights>,
);

/// Poses each skinned or morphed entity whose pose changed and refits its BLAS (only visible
/// ones: a hidden entity is refit when it is shown); starts its first build and the rebuilds
/// its refits call for; drops those that are gone.
#[allow(clippy::too_many_arguments)]
pub(crate) fn update_deformed_meshes(
    mut state: ResMut<SceneBuildState>,
    mut stats: ResMut<TracedGiSceneStats>,
    entities: Query<DeformedEntity, PosedEntity>,
    transforms: Query<&GlobalTransform>,
    morph_weights: Query<&MorphWeights>,
    bindposes: Res<Assets<SkinnedMeshInverseBindposes>>,
    meshes: Res<Assets<Mesh>>,
    server: Option<Res<AssetServer>>,
) {
    let state = &mut *state;
    let start = bevy::platform::time::Instant::now();
    let mut deforming = 0;
    let mut seen = EntityHashSet::default();
    for (entity, name, mesh, visibility, skin, morph) in &entities {
        seen.insert(entity);
        let mesh_id = mesh.id();
        let entry = state.deformed.entry(entity).or_insert_with(|| {
            state.deformed_order.push(entity);
            DeformedEntry::new(mesh_id)
        });
        if entry.mesh != mesh_id {
            *entry = DeformedEntry::new(mesh_id);
            state.dirty = true;
        }
        let source = match state.deform_sources.get(&mesh_id) {
            Some(source) => source.clone(),
            None => {
                let Some(asset) = meshes.get(mesh_id) else {
                    // Not loaded yet: it joins the scene when it is.
                    continue;
                };
                let source = DeformSource::from_mesh(asset).map(|(source, counts)| {
                    if counts.dropped() > 0 && state.warned_meshes.insert(mesh_id) {
                        warn_bad_triangles(
                            &describe_asset("mesh", mesh_id, server.as_deref()),
                            &counts,
                        );
                    }
                    Arc::new(source)
                });
                state.deform_sources.insert(mesh_id, source.clone());
                source
            }
        };
        let source = match source {
            Ok(source) => source,
            Err(e) => {
                if state.warned_entities.insert(entity) {
                    warn!(
                        "traced GI: {} is left out of GI because {e} ({})",
                        describe_entity(entity, name),
                        describe_asset("mesh", mesh_id, server.as_deref())
                    );
                }
                if entry.blas.take().is_some() {
                    state.dirty = true;
                }
                continue;
            }
        };
        if skin.is_some() && !source.skinned() && state.warned_entities.insert(entity) {
            warn!(
                "traced GI: {} has a SkinnedMesh but its mesh ({}) has no JOINT_INDEX and \
                 JOINT_WEIGHT attributes; GI traces it unskinned",
                describe_entity(entity, name),
                describe_asset("mesh", mesh_id, server.as_deref())
            );
        }
        let Some(mut pose) = pose_of(skin, morph, &transforms, &bindposes, &morph_weights) else {
            continue;
        };
        if !source.skinned() {
            // Joints that move nothing: the mesh is posed by its morph weights alone, in its
            // own space (and is not refit when only they move).
            pose.joints.clear();
        }
        if let Some((build, _)) = entry.build.as_mut()
            && let Some(result) = build.poll()
        {
            let (_, built_pose) = entry.build.take().expect("build in flight");
            match result {
                Ok(blas) => {
                    if entry.blas.is_some() {
                        stats.deform_rebuilds += 1;
                    }
                    entry.built_cost = blas.sah_cost();
                    entry.blas = Some((Arc::new(blas), built_pose));
                    state.dirty = true;
                }
                Err(e) => {
                    error!(
                        "traced GI: the BVH of {} could not be built, so GI leaves it out: {e}",
                        describe_entity(entity, name)
                    );
                    stats.last_error = Some(e.to_string());
                }
            }
        }
        let Some((blas, blas_pose)) = entry.blas.as_ref() else {
            if entry.build.is_none() {
                source.pose_vertices(&pose, &mut entry.posed);
                entry.start_build(&source, pose);
            }
            continue;
        };
        if !visibility.get() || *blas_pose == pose {
            // Still, or hidden (refit when shown): nothing to do.
            continue;
        }
        let non_finite = source.pose_vertices(&pose, &mut entry.posed);
        if non_finite > 0 && state.warned_entities.insert(entity) {
            warn!(
                "traced GI: {} posed {non_finite} vertices to NaN or infinite positions (a joint \
                 transform or morph weight that is not finite); GI leaves their triangles out",
                describe_entity(entity, name)
            );
        }
        let refit = source.refit(blas, &entry.posed);
        let grown = refit.sah_cost() > DEFORM_REBUILD_COST_GROWTH * entry.built_cost;
        entry.blas = Some((Arc::new(refit), pose.clone()));
        if grown && entry.build.is_none() {
            entry.start_build(&source, pose);
        }
        deforming += 1;
        stats.deform_refits += 1;
        state.dirty = true;
    }
    let before = state.deformed.len();
    state.deformed.retain(|e, _| seen.contains(e));
    if state.deformed.len() != before {
        let deformed = &state.deformed;
        state.deformed_order.retain(|e| deformed.contains_key(e));
        state.dirty = true;
    }
    // Sources no entity poses any more.
    let used: HashSet<AssetId<Mesh>> = state.deformed.values().map(|e| e.mesh).collect();
    state.deform_sources.retain(|id, _| used.contains(id));
    stats.deforming_meshes = deforming;
    stats.last_deform_ms = if deforming > 0 {
        start.elapsed().as_secs_f32() * 1000.0
    } else {
        0.0
    };
}

type MeshEntity<'a> = (
    Entity,
    Option<&'a Name>,
    TracedMeshOf<'a>,
    &'a GlobalTransform,
    &'a InheritedVisibility,
    Has<SkinnedMesh>,
    Has<MeshMorphWeights>,
);

/// The mesh GI traces for an entity: its [`TracedMesh3d`] stand-in, else its [`Mesh3d`].
type TracedMeshOf<'a> = (Option<&'a Mesh3d>, Option<&'a TracedMesh3d>);

/// The mesh asset GI traces for an entity, and whether it is a stand-in.
fn traced_mesh((mesh, proxy): TracedMeshOf) -> Option<(AssetId<Mesh>, bool)> {
    match (proxy, mesh) {
        (Some(proxy), _) => Some((proxy.0.id(), true)),
        (None, Some(mesh)) => Some((mesh.id(), false)),
        (None, None) => None,
    }
}

/// The entities GI traces: with a mesh or a stand-in, not left out.
type TracedEntity = (Or<(With<Mesh3d>, With<TracedMesh3d>)>, Without<NotTraced>);

/// A traced entity whose instance (transform, mesh or visibility) may have changed. (Material
/// changes come through [`TracedMaterials`].)
type SceneEntityChanged = (
    Or<(With<Mesh3d>, With<TracedMesh3d>)>,
    Or<(
        Changed<GlobalTransform>,
        Changed<Mesh3d>,
        Changed<TracedMesh3d>,
        Changed<InheritedVisibility>,
        Added<NotTraced>,
    )>,
);

#[allow(clippy::too_many_arguments)]
pub(crate) fn detect_scene_changes(
    mut state: ResMut<SceneBuildState>,
    mut traced_materials: ResMut<TracedMaterials>,
    changed: Query<(), SceneEntityChanged>,
    mut removed_meshes: RemovedComponents<Mesh3d>,
    mut removed_proxies: RemovedComponents<TracedMesh3d>,
    mut removed_opt_outs: RemovedComponents<NotTraced>,
    mut mesh_events: MessageReader<AssetEvent<Mesh>>,
    mut image_events: MessageReader<AssetEvent<Image>>,
    images: Res<Assets<Image>>,
) {
    let state = &mut *state;
    state.frame += 1;
    let mut dirty = !changed.is_empty();
    dirty |= removed_meshes.read().count() > 0;
    dirty |= removed_proxies.read().count() > 0;
    dirty |= removed_opt_outs.read().count() > 0;
    dirty |= std::mem::take(&mut traced_materials.entities_changed);
    for event in mesh_events.read() {
        match *event {
            AssetEvent::Modified { id } => {
                // Only this mesh's BLAS is rebuilt; the old one is traced meanwhile.
                if let Some(entry) = state.blases.get_mut(&id) {
                    entry.stale = true;
                }
                // Its posed entities are read again and built anew.
                if state.deform_sources.remove(&id).is_some() {
                    for entry in state.deformed.values_mut().filter(|e| e.mesh == id) {
                        *entry = DeformedEntry::new(id);
                    }
                    dirty = true;
                }
            }
            AssetEvent::Removed { id } => {
                state.blases.remove(&id);
                state.blas_order.retain(|m| *m != id);
                state.deform_sources.remove(&id);
                dirty = true;
            }
            // A mesh that arrives: entities waiting for it start its build below.
            AssetEvent::Added { .. } | AssetEvent::LoadedWithDependencies { .. } => dirty = true,
            AssetEvent::Unused { .. } => {}
        }
    }
    // Materials of any registered type added, changed or removed: converted again.
    for id in traced_materials.changed_assets.drain(..) {
        state.converted.remove(&Some(id));
        dirty = true;
    }
    // An image the materials read arrived or changed: convert them again. One that has a layer
    // is resampled into it (the old texels are read meanwhile); its materials convert again
    // when the new texels are in (`update_scene_tlas`).
    let mut texture_changed = false;
    for event in image_events.read() {
        if let AssetEvent::Added { id }
        | AssetEvent::Modified { id }
        | AssetEvent::LoadedWithDependencies { id } = event
        {
            let has_layer = state.texture_layers.image_changed(*id, images.get(*id));
            texture_changed |= !has_layer && state.textures.contains(id);
        }
        if let AssetEvent::Removed { id } = event {
            if state.texture_layers.image_removed(*id) {
                // Its layer goes to the next new image: no material may keep pointing at it
                // (hidden entities' included), and those over the cap may take it.
                let layers = &state.texture_layers;
                state.converted.retain(|_, c| {
                    !c.images
                        .iter()
                        .flatten()
                        .any(|i| i == id || layers.over_cap.contains(i))
                });
                dirty = true;
            }
            texture_changed |= state.textures.contains(id);
        }
    }
    if texture_changed {
        state.converted.clear();
    }
    state.dirty |= dirty || texture_changed;
}

/// Object-space triangles of `mesh` and what was dropped, with the gather's time in ms.
fn gather_object_space(mesh: &Mesh) -> Result<(SceneGeometry, GatherCounts, f32), GatherError> {
    let start = bevy::platform::time::Instant::now();
    let mut geometry = SceneGeometry {
        materials: vec![GpuMaterial::default()],
        ..Default::default()
    };
    let counts = gather_mesh(mesh, &Affine3A::IDENTITY, 0, &mut geometry)?;
    Ok((geometry, counts, start.elapsed().as_secs_f32() * 1000.0))
}

/// Starts the build of `mesh`'s BLAS.
fn start_blas_build(mesh: &Mesh) -> PendingBuild {
    if SLICED_BUILDS {
        // One thread: the gather runs in the frame (it is linear in the mesh, the build is not).
        return match gather_object_space(mesh) {
            Ok((geometry, counts, gather_ms)) => PendingBuild::Sliced(
                Box::new(SlicedBuild::new(
                    geometry,
                    BvhBuildSettings::default(),
                    SlicedBuild::DEFAULT_CHUNK_REFERENCES,
                )),
                counts,
                gather_ms,
            ),
            Err(e) => {
                let failed: BlasResult =
                    (Err(BlasError::Gather(e)), GatherCounts::default(), [0.0; 3]);
                PendingBuild::Task(AsyncComputeTaskPool::get().spawn(async move { failed }))
            }
        };
    }
    // The mesh's data is copied for the task (a slice a frame), where the gather and the build
    // run beside the frames.
    match MeshCopy::new(mesh) {
        Ok(copy) => PendingBuild::Copying(copy),
        Err(e) => {
            let failed: BlasResult = (Err(BlasError::Gather(e)), GatherCounts::default(), [0.0; 3]);
            PendingBuild::Task(AsyncComputeTaskPool::get().spawn(async move { failed }))
        }
    }
}

/// The build task of a copied mesh: gather, then build.
fn spawn_blas_task(mesh: Mesh) -> PendingBuild {
    PendingBuild::Task(AsyncComputeTaskPool::get().spawn(async move {
        let start = bevy::platform::time::Instant::now();
        match gather_object_space(&mesh) {
            Ok((geometry, counts, gather_ms)) => {
                drop(mesh);
                let blas = Blas::build_parts(&geometry, BvhBuildSettings::default())
                    .map_err(BlasError::Build);
                let ms = start.elapsed().as_secs_f32() * 1000.0;
                (blas, counts, [ms, gather_ms, 0.0])
            }
            Err(e) => (Err(BlasError::Gather(e)), GatherCounts::default(), [0.0; 3]),
        }
    }))
}

/// Starts BLAS builds for meshes seen for the first time and for meshes that changed.
pub(crate) fn start_blas_builds(
    mut state: ResMut<SceneBuildState>,
    entities: Query<(TracedMeshOf, Has<SkinnedMesh>, Has<MeshMorphWeights>), TracedEntity>,
    meshes: Res<Assets<Mesh>>,
) {
    let state = &mut *state;
    if state.dirty {
        // Hidden entities' meshes too: showing an entity then changes instances only, and an
        // app that hid and showed entities holds the BLASes a fresh one in its state builds.
        // Posed entities have their own ([`update_deformed_meshes`]).
        for (mesh, skinned, morphed) in &entities {
            let Some((id, proxy)) = traced_mesh(mesh) else {
                continue;
            };
            if deforms(proxy, skinned, morphed) {
                continue;
            }
            if state.blases.contains_key(&id) || meshes.get(id).is_none() {
                continue;
            }
            state.blas_order.push(id);
            state.blases.insert(
                id,
                BlasEntry {
                    parts: Vec::new(),
                    counts: GatherCounts::default(),
                    error: None,
                    build: None,
                    finished: None,
                    stale: true,
                },
            );
        }
    }
    for (id, entry) in &mut state.blases {
        if entry.stale && entry.build.is_none() && entry.finished.is_none() {
            let Some(mesh) = meshes.get(*id) else {
                continue;
            };
            entry.stale = false;
            entry.build = Some((start_blas_build(mesh), state.frame));
        }
    }
}

/// Polls BLAS builds; applies those of a frame's batch once all of them are done.
pub(crate) fn finish_blas_builds(
    mut state: ResMut<SceneBuildState>,
    mut stats: ResMut<TracedGiSceneStats>,
    meshes: Res<Assets<Mesh>>,
    server: Option<Res<AssetServer>>,
    users: Query<(Entity, Option<&Name>, TracedMeshOf)>,
) {
    let state = &mut *state;
    // A mesh as a warning names it: its file and label, or (made in code) an entity that shows it.
    let describe_mesh = |id: AssetId<Mesh>| {
        let mesh = describe_asset("mesh", id, server.as_deref());
        if server.as_deref().is_some_and(|s| s.get_path(id).is_some()) {
            return mesh;
        }
        match users
            .iter()
            .find(|(_, _, m)| traced_mesh(*m).is_some_and(|(m, _)| m == id))
        {
            Some((entity, name, _)) => {
                format!("{mesh}, shown by {}", describe_entity(entity, name))
            }
            _ => mesh,
        }
    };
    let mut copy_budget = COPY_BUDGET_BYTES;
    let deadline = bevy::platform::time::Instant::now() + SLICE_BUDGET;
    let mut sliced = false;
    for (id, entry) in &mut state.blases {
        let Some((build, batch)) = entry.build.as_mut() else {
            continue;
        };
        if let PendingBuild::Copying(copy) = build {
            if copy_budget == 0 {
                continue;
            }
            let Some(mesh) = meshes.get(*id) else {
                continue;
            };
            match copy.step(mesh, &mut copy_budget) {
                CopyStep::More => {}
                CopyStep::Done(copied) => *build = spawn_blas_task(*copied),
                // Its arrays changed length mid-copy: again from the start. (An edit that keeps
                // the lengths marks the entry stale, which builds once more after this one.)
                CopyStep::Changed => *build = start_blas_build(mesh),
            }
            continue;
        }
        let result = match build {
            PendingBuild::Copying(_) => None,
            PendingBuild::Task(task) => block_on(poll_once(task)),
            // One budget for all the frame's slices: several meshes building at once hold the
            // frame up no longer than one (the first always makes progress).
            PendingBuild::Sliced(..)
                if sliced && bevy::platform::time::Instant::now() >= deadline =>
            {
                None
            }
            PendingBuild::Sliced(build, counts, gather_ms) => {
                sliced = true;
                let left = deadline.saturating_duration_since(bevy::platform::time::Instant::now());
                build.step(left).map(|r| {
                    let ms = |d: std::time::Duration| d.as_secs_f32() * 1000.0;
                    (
                        r.map(|blas| vec![blas]).map_err(BlasError::Build),
                        *counts,
                        [
                            ms(build.worked()) + *gather_ms,
                            *gather_ms,
                            ms(build.longest_step()),
                        ],
                    )
                })
            }
        };
        if let Some(result) = result {
            entry.finished = Some((result, *batch));
            entry.build = None;
        }
    }
    let waiting: HashSet<u64> = state
        .blases
        .values()
        .filter_map(|e| e.build.as_ref().map(|(_, batch)| *batch))
        .collect();
    let mut applied_any = false;
    for (id, entry) in &mut state.blases {
        if entry
            .finished
            .as_ref()
            .is_none_or(|(_, batch)| waiting.contains(batch))
        {
            continue;
        }
        let ((result, counts, times), _) = entry.finished.take().expect("finished build");
        stats.blas_builds += 1;
        // The slowest of the builds applied together (a scene spawned at once is one batch).
        if !applied_any {
            applied_any = true;
            (
                stats.last_build_ms,
                stats.last_gather_ms,
                stats.last_build_blocking_ms,
            ) = (0.0, 0.0, 0.0);
        }
        let [build_ms, gather_ms, blocking_ms] = times;
        stats.last_build_ms = stats.last_build_ms.max(build_ms);
        stats.last_gather_ms = stats.last_gather_ms.max(gather_ms);
        stats.last_build_blocking_ms = stats.last_build_blocking_ms.max(blocking_ms);
        match result {
            Ok(blas) => {
                if counts.dropped() > 0 && state.warned_meshes.insert(*id) {
                    warn_bad_triangles(&describe_mesh(*id), &counts);
                }
                // 1% or more (the old atrium's arches were 1.4% of its stone): authored so,
                // not a stray triangle of a smoothing.
                if counts.wound_against_normals > 0
                    && 100 * counts.wound_against_normals >= counts.added
                    && state.warned_wound_meshes.insert(*id)
                {
                    warn!(
                        "traced GI: {} has {} of its {} triangles wound against their \
                         vertex normals (counter-clockwise is the front in glTF and Bevy): with \
                         back-face culling Bevy does not draw them from the side their normals \
                         face, while GI rays hit both sides, so the traced light can come from \
                         geometry the image does not show; reverse the winding (or make the \
                         material double-sided)",
                        describe_mesh(*id),
                        counts.wound_against_normals,
                        counts.added
                    );
                }
                entry.parts = blas.into_iter().map(Arc::new).collect();
                entry.counts = counts;
                entry.error = None;
            }
            Err(BlasError::Build(e)) => {
                error!(
                    "traced GI: the BVH of {} could not be built, so GI leaves it out: {e}",
                    describe_mesh(*id)
                );
                stats.last_error = Some(e.to_string());
                entry.error = Some(BlasError::Build(e));
            }
            Err(e) => {
                entry.parts.clear();
                entry.error = Some(e);
            }
        }
        state.dirty = true;
    }
}

/// Says once per mesh (the caller keeps count) which of its triangles GI leaves out.
fn warn_bad_triangles(mesh: &str, counts: &GatherCounts) {
    warn!(
        "traced GI: {mesh} has {} bad triangles, which GI leaves out ({} with NaN/infinite \
         vertices, {} of zero area, {} with indices out of range); the rest of the mesh is \
         traced (counts in TracedGiSceneStats); fix the mesh's vertices or indices to trace them",
        counts.dropped(),
        counts.non_finite,
        counts.degenerate,
        counts.bad_index
    );
}

/// Names the material component of an entity whose material GI cannot read, for its warning.
/// Each archetype's is looked up once: a TLAS rebuild (whenever anything moves) asks again for
/// every such entity.
#[derive(SystemParam)]
pub(crate) struct MaterialTypeNames<'w, 's> {
    entities: &'w bevy::ecs::entity::Entities,
    archetypes: &'w Archetypes,
    components: &'w Components,
    registry: Option<Res<'w, AppTypeRegistry>>,
    by_archetype: Local<'s, HashMap<ArchetypeId, Option<String>>>,
}

impl MaterialTypeNames<'_, '_> {
    /// The material type of `entity`'s `MeshMaterial3d<M>` (Bevy's `MaterialPlugin<M>`
    /// registers it for reflection), or `None` if it has none.
    fn of(&mut self, entity: Entity) -> Option<String> {
        let archetype = self.entities.get_spawned(entity).ok()?.archetype_id;
        let (archetypes, components, registry) = (self.archetypes, self.components, &self.registry);
        self.by_archetype
            .entry(archetype)
            .or_insert_with(|| {
                let registry = registry.as_ref()?.read();
                archetypes[archetype]
                    .components()
                    .iter()
                    .filter_map(|&id| components.get_info(id)?.type_id())
                    .find_map(|type_id| material_type(&registry, type_id))
            })
            .clone()
    }
}

/// `M` where `type_id` is `MeshMaterial3d<M>`'s.
fn material_type(registry: &TypeRegistry, type_id: std::any::TypeId) -> Option<String> {
    let path = registry.get(type_id)?.type_info().type_path();
    let (_, inner) = path.split_once("::MeshMaterial3d<")?;
    let inner = inner.strip_suffix('>')?;
    Some(inner.to_string())
}

/// Gathers the instances and materials and, if they changed, builds the TLAS and publishes the
/// new scene.
#[allow(clippy::too_many_arguments)]
pub(crate) fn update_scene_tlas(
    mut state: ResMut<SceneBuildState>,
    mut scene: ResMut<TracedGiScene>,
    mut stats: ResMut<TracedGiSceneStats>,
    entities: Query<MeshEntity, TracedEntity>,
    traced_materials: Res<TracedMaterials>,
    mut material_types: MaterialTypeNames,
    images: Res<Assets<Image>>,
    server: Option<Res<AssetServer>>,
) {
    let server = server.as_deref();
    let state = &mut *state;
    // Layers whose resampling ended: the materials that read them convert again below (a new
    // layer completes them; a changed image's may bring a new mean or wrap mode).
    let changed = state.texture_layers.finish(SLICE_BUDGET);
    if !changed.is_empty() {
        state
            .converted
            .retain(|_, c| !c.images.iter().flatten().any(|i| changed.contains(i)));
        state.dirty = true;
    }
    if !state.dirty {
        return;
    }
    if scene.bvh.is_none()
        && state
            .blases
            .values()
            .any(|e| e.build.is_some() || e.finished.is_some())
    {
        // The first scene waits for the first BLASes: no empty scene is traced meanwhile.
        return;
    }
    state.dirty = false;
    let start = bevy::platform::time::Instant::now();
    // Each mesh's BLASes (one, or its oriented parts) are consecutive: its first slot and count.
    let mut blas_slot: HashMap<AssetId<Mesh>, (u32, u32)> = HashMap::default();
    let mut blases: Vec<Arc<Blas>> = Vec::new();
    let mut instances = Vec::new();
    let mut gpu_materials: Vec<GpuMaterial> = Vec::new();
    // Each material's first slot; `None` is the stand-in for materials GI cannot read.
    let mut material_index: HashMap<Option<UntypedAssetId>, u32> = HashMap::default();
    let unregistered = TracedSurface::unregistered();
    let mut counts = GatherCounts::default();
    let mut skipped = 0;
    let mut placed_entities = 0;
    let (mut unregistered_entities, mut proxy_entities) = (0, 0);
    // Whether a material of the scene waits for a new texture layer.
    let mut awaits_layer = false;
    state.textures.clear();
    // Meshes no entity shows any more: their BLASes are dropped (and their builds). The BLASes
    // of the others are all in the scene, hidden or not, so that hiding or showing an entity
    // changes instances only and uploads no BLAS.
    let referenced: HashSet<AssetId<Mesh>> = entities
        .iter()
        .filter_map(|e| traced_mesh(e.2).filter(|&(_, p)| !deforms(p, e.5, e.6)))
        .map(|(id, _)| id)
        .collect();
    state.blases.retain(|id, _| referenced.contains(id));
    let blases_ref = &state.blases;
    state.blas_order.retain(|id| blases_ref.contains_key(id));
    for id in &state.blas_order {
        if let Some(entry) = state.blases.get(id)
            && !entry.parts.is_empty()
        {
            blas_slot.insert(*id, (blases.len() as u32, entry.parts.len() as u32));
            blases.extend(entry.parts.iter().cloned());
            counts += entry.counts;
        }
    }
    // Posed meshes' dropped triangles count once per mesh, as static meshes' do.
    for source in state
        .deform_sources
        .values()
        .filter_map(|s| s.as_ref().ok())
    {
        counts += source.counts();
    }
    // Then each posed entity's own, in the order they were first seen.
    let first_deformed_slot = blases.len();
    let mut deformed_slot: EntityHashMap<(u32, bool)> = EntityHashMap::default();
    for entity in &state.deformed_order {
        if let Some(entry) = state.deformed.get(entity)
            && let Some((blas, pose)) = &entry.blas
        {
            let world_space = !pose.joints.is_empty();
            deformed_slot.insert(*entity, (blases.len() as u32, world_space));
            blases.push(blas.clone());
        }
    }
    let mut deformed_entities = 0;
    for (entity, name, mesh, transform, visibility, skinned, morphed) in &entities {
        let Some((mesh_id, proxy)) = traced_mesh(mesh) else {
            continue;
        };
        if !visibility.get() {
            continue;
        }
        let deformed = deforms(proxy, skinned, morphed);
        let slot = if deformed {
            // Its own BLAS, posed: in world space when skinned (Bevy does not apply a skinned
            // mesh's own transform), else in the mesh's space. Until its first build finishes,
            // or when its mesh cannot be traced (said once), it is left out.
            let Some(&(slot, world_space)) = deformed_slot.get(&entity) else {
                continue;
            };
            Some((slot, 1, world_space))
        } else {
            blas_slot
                .get(&mesh_id)
                .map(|&(first, parts)| (first, parts, false))
        };
        let Some((first_slot, parts, world_space)) = slot else {
            // Left out: its mesh could not be gathered or built (said once), or is not loaded
            // or built yet (it joins the scene when its BLAS is ready).
            match state.blases.get(&mesh_id).and_then(|e| e.error.as_ref()) {
                Some(BlasError::Gather(e)) => {
                    skipped += 1;
                    if state.warned_entities.insert(entity) {
                        warn!(
                            "traced GI: {} is left out of GI because {e} ({})",
                            describe_entity(entity, name),
                            describe_asset("mesh", mesh_id, server)
                        );
                    }
                }
                Some(BlasError::Build(_)) => skipped += 1,
                None => {}
            }
            continue;
        };
        // Its material: one of a registered type (waiting while its asset loads), or the
        // stand-in where GI cannot read it (warned about once per material type).
        let material_id = traced_materials.of_entity.get(&entity).copied();
        let surface = match material_id {
            Some(id) => match traced_materials.surfaces.get(&id) {
                Some(surface) => surface,
                None => continue,
            },
            None => {
                unregistered_entities += 1;
                let material_type = material_types.of(entity);
                if state
                    .warned_material_types
                    .insert(material_type.clone().unwrap_or_default())
                {
                    let what = match &material_type {
                        Some(m) => format!(
                            "its material type {m} is not registered with GI (add \
                             `TracedMaterialPlugin::<{m}>` and implement `TracedMaterial` for \
                             it)"
                        ),
                        None => "it has no material (no `MeshMaterial3d`)".to_string(),
                    };
                    warn!(
                        "traced GI: {} is traced as an opaque grey occluder because {what}; the \
                         same holds for every such mesh (counted in \
                         TracedGiSceneStats::unregistered_material_meshes)",
                        describe_entity(entity, name),
                    );
                }
                &unregistered
            }
        };
        proxy_entities += proxy as usize;
        deformed_entities += deformed as usize;
        let material_base = *material_index.entry(material_id).or_insert_with(|| {
            let converted = *state.converted.entry(material_id).or_insert_with(|| {
                gpu_material(
                    surface,
                    &images,
                    &mut state.texture_layers,
                    state.default_wrap,
                )
            });
            awaits_layer |= converted.awaits_layer;
            if !converted.complete {
                // A texture still loading: convert again when it arrives.
                state.converted.remove(&material_id);
            }
            if let Some(id) = material_id
                && converted.replaced_invalid
                && state.warned_materials.insert(id)
            {
                warn!(
                    "traced GI: {} of {} has a NaN, infinite or negative colour or factor; GI \
                     treats it as 0 (fix the material's colours to trace them)",
                    describe_asset("material", id, server),
                    describe_entity(entity, name)
                );
            }
            for texture in surface.textures() {
                state.textures.insert(texture.id());
            }
            gpu_materials.push(converted.material);
            (gpu_materials.len() - 1) as u32
        });
        let world_from_object = if world_space {
            Affine3A::IDENTITY
        } else {
            transform.affine()
        };
        let placed: Option<Vec<SceneInstance>> = (first_slot..first_slot + parts)
            .map(|slot| {
                let part = &blases[slot as usize];
                SceneInstance::of_part(slot, world_from_object, part, material_base)
            })
            .collect();
        match placed {
            Some(placed) => {
                placed_entities += 1;
                instances.extend(placed);
            }
            None => {
                skipped += 1;
                if state.warned_entities.insert(entity) {
                    warn!(
                        "traced GI: {} is left out of GI because its transform cannot be \
                         inverted (a zero scale, or NaN); give it a non-zero, finite scale",
                        describe_entity(entity, name)
                    );
                }
            }
        }
    }
    if awaits_layer {
        // Textures of the materials are being resampled: the scene is published with their
        // layers a few frames later (the previous one is traced meanwhile), not with colours
        // that change when the layers arrive. Only the scene's own materials hold it back.
        state.dirty = true;
        return;
    }
    stats.meshes = placed_entities;
    stats.blases = blases.len();
    stats.materials = material_index.len();
    stats.dropped_non_finite = counts.non_finite;
    stats.dropped_degenerate = counts.degenerate;
    stats.dropped_bad_index = counts.bad_index;
    stats.wound_against_normals = counts.wound_against_normals;
    stats.skipped_meshes = skipped;
    stats.unregistered_material_meshes = unregistered_entities;
    stats.proxy_meshes = proxy_entities;
    stats.deformed_meshes = deformed_entities;
    let textures = state.texture_layers.textures.clone();
    stats.texture_layers = textures.layers();
    stats.texture_bytes = textures.bytes();
    // Over the cap and read by the scene's materials.
    stats.textures_over_cap = state
        .texture_layers
        .over_cap
        .iter()
        .filter(|id| state.textures.contains(*id))
        .count();
    if stats.textures_over_cap > 0 && !state.warned_texture_cap {
        state.warned_texture_cap = true;
        warn!(
            "traced GI: the scene's materials have more than {MAX_TEXTURE_LAYERS} textures; GI \
             reads {} of them by their mean colour (see TracedGiSceneStats::textures_over_cap)",
            stats.textures_over_cap
        );
    }
    if gpu_materials.is_empty() {
        gpu_materials.push(GpuMaterial::default());
    }
    let same_blases = state.published_blases.len() == blases.len()
        && state
            .published_blases
            .iter()
            .zip(&blases)
            .all(|(a, b)| Arc::ptr_eq(a, b));
    // The same set of BLASes on the GPU where only posed ones were refit: same slots, same sizes
    // (the render world writes them over the old ones).
    let same_set = state.published_blases.len() == blases.len()
        && state.published_first_deformed == first_deformed_slot
        && state
            .published_blases
            .iter()
            .zip(&blases)
            .enumerate()
            .all(|(slot, (a, b))| {
                Arc::ptr_eq(a, b)
                    || slot >= first_deformed_slot
                        && a.nodes.len() == b.nodes.len()
                        && a.triangles.len() == b.triangles.len()
            });
    if same_blases
        && state.published.as_ref().is_some_and(|(i, m, t)| {
            *i == instances && *m == gpu_materials && Arc::ptr_eq(t, &textures)
        })
    {
        // A change that left every instance as it was (a transform set to its own value).
        return;
    }
    let published = (instances.clone(), gpu_materials.clone(), textures.clone());
    match SceneBvh::from_instances(blases.clone(), instances, gpu_materials) {
        Ok(bvh) => {
            let bvh = bvh.with_textures(textures);
            stats.bvh_builds += 1;
            stats.triangles = bvh.triangle_count();
            stats.stored_triangles = bvh.stored_triangle_count();
            let bytes = bvh.gpu_bytes();
            stats.gpu_bytes = bytes.total();
            stats.gpu_table_bytes = bytes.tables;
            stats.last_tlas_ms = start.elapsed().as_secs_f32() * 1000.0;
            if !same_set || scene.bvh.is_none() {
                scene.blas_generation += 1;
            }
            scene.bvh = Some(Arc::new(bvh));
            scene.generation += 1;
            // Still failing: a mesh whose BLAS could not be built (it is left out).
            stats.last_error = state.blases.values().find_map(|e| match &e.error {
                Some(BlasError::Build(b)) => Some(b.to_string()),
                _ => None,
            });
            state.published_blases = blases;
            state.published_first_deformed = first_deformed_slot;
            state.published = Some(published);
        }
        Err(e) => {
            error!(
                "traced GI: the scene's TLAS could not be built, GI keeps the previous one: {e}"
            );
            stats.last_error = Some(e.to_string());
        }
    }
}
