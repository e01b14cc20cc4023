//! The BVH over world-space triangles, in the layout the GPU traces.
//!
//! obvhs builds a binary BVH (Bvh2) with PLOC; we copy it into our own `#[repr(C)]` structs so the
//! GPU layout does not depend on obvhs's features or glam version, and reorder triangles into BVH
//! order so a leaf's triangles are contiguous (no indirection while tracing).
//!
//! Why Bvh2 and not obvhs's 8-wide CwBvh (measured by `benches/ray_query.rs`, table in
//! docs/results/bvh.md): with the `fast` preset it builds within 10% of CwBvh and takes 83 bytes per triangle
//! on the GPU (67 before texture coordinates), and its traversal is simple enough to keep the CPU and WGSL versions identical ray
//! for ray. CwBvh traverses faster on the CPU (1.5–1.8×); an 8-wide WGSL traversal is future work.

use std::time::Duration;

// `std::time::Instant` panics on the web; Bevy's works everywhere.
use bevy::platform::time::Instant;

use bevy::math::{Mat3, Vec3};
use obvhs::{
    BvhBuildParams,
    aabb::Aabb as ObvhsAabb,
    bvh2::{leaf_collapser::collapse, reinsertion::ReinsertionOptimizer},
    ploc::PlocBuilder,
};

use super::geometry::{SceneGeometry, untraceable};
pub use super::layout::{GpuBvhNode, GpuInstance, GpuMaterial, GpuTriangle, GpuTriangleShading};

mod bounded;
pub mod oriented;
mod refit;
mod sliced;
pub mod split;
mod two_level;

pub use bounded::DepthRepair;
pub use sliced::SlicedBuild;
pub use split::SliverSplitting;
pub use two_level::{SceneBvh, SceneInstance};

/// Entries in the traversal stack, on the GPU (`shaders/scene/traversal.wgsl`) and the CPU alike.
/// A binary BVH needs at most one stack entry per level, so this bounds the depth we accept.
pub const TRAVERSAL_STACK_SIZE: usize = 64;

/// One mesh's triangles ready to trace, in the mesh's own space (a bottom-level BVH): BVH nodes,
/// triangles in BVH order and their shading data. A [`SceneBvh`] places BLASes in the world
/// through instances; a scene built flat ([`SceneBvh::build`]) is one BLAS in world space, or a
/// few where large groups of parallel slivers get a frame of their own ([`Blas::build_parts`]).
///
/// The same data is traced on the CPU (through [`SceneBvh::closest_hit`], [`SceneBvh::any_hit`])
/// and uploaded to GPU storage buffers ([`crate::scene::gpu::GpuSceneBuffers`]).
#[derive(Clone, Debug, Default)]
pub struct Blas {
    /// BVH nodes; the root is `nodes[0]`.
    pub nodes: Vec<GpuBvhNode>,
    /// Triangles in BVH order.
    pub triangles: Vec<GpuTriangle>,
    /// Shading data, parallel to `triangles`; its material indices are relative to the
    /// material base of the instance that places the BLAS.
    pub shading: Vec<GpuTriangleShading>,
    /// Distinct triangles (see [`Blas::triangle_count`]).
    distinct_triangles: usize,
    /// Per leaf entry: whether it stands for its triangle. A triangle listed more than once (the
    /// pieces of a split sliver) has one primary entry; an oriented part's seam copies have
    /// none (their triangle's own part has it). What counts triangles and emitters reads this.
    pub primary: Vec<bool>,
    /// The BLAS's frame → the mesh's space: the identity, or for an oriented part of a mesh the
    /// rotation its triangles were turned by (an instance places the BLAS by its transform
    /// times this).
    pub object_from_blas: Mat3,
    /// One more than the largest material index of its triangles (relative to an instance's
    /// material base): which materials an instance of it can show.
    pub material_count: u32,
    /// For each triangle in BVH order, its index in the [`SceneGeometry`] it was built from;
    /// `u32::MAX` for the placeholder triangle of an empty scene.
    pub source_triangle: Vec<u32>,
    /// Levels from the root to the deepest leaf (1 for a root leaf), at most [`MAX_DEPTH`].
    pub depth: u32,
    /// Which subtrees of obvhs's tree were rebuilt to bound the depth.
    pub depth_repair: DepthRepair,
    /// Time spent building the tree: splitting, obvhs's builder and the depth repair.
    pub build_time: Duration,
}

/// Why a BVH could not be built.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BvhBuildError {
    /// The tree is deeper than the traversal stack ([`TRAVERSAL_STACK_SIZE`]) could follow.
    TooDeep {
        /// Depth of the tree that was built.
        depth: u32,
    },
    /// More instances than a TLAS within [`TLAS_MAX_DEPTH`] levels can hold.
    TooManyInstances {
        /// Instances in the scene.
        instances: usize,
    },
}

impl std::fmt::Display for BvhBuildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooDeep { depth } => write!(
                f,
                "a mesh's BVH is {depth} levels deep, more than the {MAX_DEPTH} its traversal \
                 stack can follow"
            ),
            Self::TooManyInstances { instances } => write!(
                f,
                "the scene has {instances} mesh instances, more than the {} a top-level BVH of \
                 {TLAS_MAX_DEPTH} levels can hold",
                1u64 << (TLAS_MAX_DEPTH - 1)
            ),
        }
    }
}

impl std::error::Error for BvhBuildError {}

/// How [`Blas::build_with`] builds: obvhs's PLOC parameters and sliver splitting.
#[derive(Clone, Copy, Debug)]
pub struct BvhBuildSettings {
    /// obvhs's parameters for the PLOC build, reinsertion and leaf collapse. Its own
    /// `pre_split` is ignored: [`BvhBuildSettings::slivers`] splits instead.
    pub params: BvhBuildParams,
    /// How long thin triangles get several boxes (see [`split`]).
    pub slivers: SliverSplitting,
    /// Rebuild subtrees far deeper than their size needs (chains from fans, coincident or nested
    /// copies) with the bounded SAH builder. When false obvhs's tree is kept as it is unless it is
    /// deeper than [`MAX_DEPTH`], and then rebuilt whole (for comparison in benchmarks).
    pub rebuild_degenerate: bool,
}

impl Default for BvhBuildSettings {
    /// obvhs's `fast` PLOC preset, leaves of up to 8 triangles, and sliver splitting. Measured on
    /// 1M triangles the `fast` preset traced fastest of fastest/very_fast/fast/medium; `fastest`
    /// builds 40% quicker but traces 30% slower and needs 116 bytes per triangle. Splitting costs
    /// ordinary scenes next to nothing (few triangles qualify) and makes slivers and fans trace
    /// many times faster (`benches/ray_query.rs`, table in docs/results/bvh.md).
    fn default() -> Self {
        Self {
            params: BvhBuildParams::fast_build(),
            slivers: SliverSplitting::default(),
            rebuild_degenerate: true,
        }
    }
}

impl BvhBuildSettings {
    /// Default settings with other obvhs parameters.
    pub fn with_params(params: BvhBuildParams) -> Self {
        Self {
            params,
            ..Default::default()
        }
    }
}

/// The materials a scene carries: at least one, so the GPU buffer is never empty.
pub(crate) fn materials_of(geometry: &SceneGeometry) -> Vec<GpuMaterial> {
    if geometry.materials.is_empty() {
        vec![GpuMaterial::default()]
    } else {
        geometry.materials.clone()
    }
}

/// Appends the triangles of `range` a ray can hit (only those go into the tree; indices still
/// refer to `geometry`).
pub(crate) fn push_traceable(
    geometry: &SceneGeometry,
    range: std::ops::Range<usize>,
    out: &mut Vec<u32>,
) {
    out.extend(
        range
            .filter(|&i| untraceable(geometry.positions[i]).is_none())
            .map(|i| i as u32),
    );
}

/// What every build of a scene starts from: the triangles a ray can hit and their boxes.
pub(crate) struct Prepared {
    settings: BvhBuildSettings,
    /// Indices into the geometry of the triangles in the tree.
    traceable: Vec<u32>,
    /// Their boxes (several for a split sliver); `triangle` indexes `traceable`.
    pub(crate) refs: split::References,
    /// Built top-down by the binned SAH builder instead of PLOC: slivers split into so many
    /// boxes that it traces faster, or PLOC's tree would be poor ([`Prepared::choose_builder`]).
    top_down: bool,
    pub(crate) leaf_size: u32,
}

impl Prepared {
    /// `None` when no triangle can be hit.
    pub(crate) fn new(geometry: &SceneGeometry, settings: BvhBuildSettings) -> Option<Self> {
        let mut traceable = Vec::new();
        push_traceable(geometry, 0..geometry.triangle_count(), &mut traceable);
        Self::of_traceable(geometry, settings, traceable)
    }

    /// [`Self::new`] with the traceable triangles already found.
    fn of_traceable(
        geometry: &SceneGeometry,
        settings: BvhBuildSettings,
        traceable: Vec<u32>,
    ) -> Option<Self> {
        if traceable.is_empty() {
            return None;
        }
        let positions: Vec<[Vec3; 3]> = traceable
            .iter()
            .map(|&i| geometry.positions[i as usize])
            .collect();
        let refs = split::references(&positions, settings.slivers);
        drop(positions);
        Some(Self::from_parts(settings, traceable, refs))
    }

    /// From the traceable triangles and their boxes (`refs.triangle` indexing `traceable`).
    pub(crate) fn from_parts(
        settings: BvhBuildSettings,
        traceable: Vec<u32>,
        refs: split::References,
    ) -> Self {
        let top_down =
            refs.bounds.len() as f32 > traceable.len() as f32 * SAH_ABOVE_REFERENCES_PER_TRIANGLE;
        Self {
            settings,
            traceable,
            refs,
            top_down,
            leaf_size: settings.params.max_prims_per_leaf.clamp(1, 255),
        }
    }

    /// Builds top-down by SAH also where PLOC's tree would be poor ([`Self::ploc_is_poor`]);
    /// called once per build, before the tree (whole or in chunks) is built.
    pub(crate) fn choose_builder(&mut self) {
        if !self.top_down && self.settings.rebuild_degenerate {
            self.top_down = self.ploc_is_poor();
        }
    }

    /// Whether PLOC would build this mesh a poor tree: on an even sample of its boxes, PLOC's
    /// tree costs (by the surface-area heuristic) more than [`POOR_PLOC_COST`] times the
    /// top-down SAH builder's. PLOC merges clusters bottom-up by the smallest union, and where
    /// a mesh has parallel layers (a floor and a ceiling of long boards, two faces of parallel
    /// strips) wide clusters of one layer merge with the other's across the gap, so nodes span
    /// the gap and a ray between the layers enters them all: such a mesh traced 14× slower
    /// than the SAH builder's tree. Ordinary meshes cost 1.0–1.15× as much as SAH's tree, and
    /// PLOC builds them 1.3–1.7× faster, so they keep it. The check builds both trees over at
    /// most [`POOR_PLOC_SAMPLE`] boxes.
    fn ploc_is_poor(&self) -> bool {
        let n = self.refs.bounds.len();
        if n < 64 {
            return false;
        }
        let stride = n.div_ceil(POOR_PLOC_SAMPLE);
        let sample = split::References {
            bounds: self.refs.bounds.iter().step_by(stride).copied().collect(),
            triangle: self.refs.triangle.iter().step_by(stride).copied().collect(),
        };
        let leaf_size = self.leaf_size as usize;
        let ploc = build_ploc(&sample, self.settings.params, self.leaf_size);
        let sah = bounded::build_bounded(&sample, MAX_DEPTH, leaf_size);
        bounded::sah_cost(&ploc.nodes) > POOR_PLOC_COST * bounded::sah_cost(&sah.nodes)
    }

    /// The tree over `refs` (all of the scene's, or a slice of them), at most `max_depth`
    /// levels deep: PLOC and the depth repair, or the bounded SAH builder where slivers dominate.
    /// Leaves index `refs`.
    pub(crate) fn tree_over(
        &self,
        refs: &split::References,
        max_depth: u32,
    ) -> (bounded::Tree, DepthRepair) {
        let leaf_size = self.leaf_size as usize;
        if self.top_down && self.settings.rebuild_degenerate {
            let tree = bounded::build_bounded(refs, max_depth, leaf_size);
            let depth_before = tree_depth(&tree.nodes);
            let repair = DepthRepair {
                depth_before,
                ..Default::default()
            };
            (tree, repair)
        } else {
            let built = build_ploc(refs, self.settings.params, self.leaf_size);
            let (tree, mut repair) = bounded::bound_depth(
                &built,
                refs,
                max_depth,
                leaf_size,
                self.settings.rebuild_degenerate,
            );
            if self.top_down {
                repair.depth_before = tree_depth(&tree.nodes);
            }
            (tree, repair)
        }
    }

    /// The scene's BVH from its tree over all of [`Self::refs`]: triangles and shading data in
    /// leaf order.
    pub(crate) fn finish(
        &self,
        geometry: &SceneGeometry,
        tree: bounded::Tree,
        depth_repair: DepthRepair,
        build_time: Duration,
    ) -> Result<Blas, BvhBuildError> {
        let mut arrays = LeafArrays::with_capacity(tree.leaf_references.len());
        self.push_leaf_data(geometry, &tree.leaf_references, &mut arrays);
        self.assemble(tree, arrays, depth_repair, build_time)
    }

    /// Appends the triangles and shading data of the leaf references `leaf_references`.
    pub(crate) fn push_leaf_data(
        &self,
        geometry: &SceneGeometry,
        leaf_references: &[u32],
        arrays: &mut LeafArrays,
    ) {
        for &r in leaf_references {
            let i = self.traceable[self.refs.triangle[r as usize] as usize];
            arrays.source_triangle.push(i);
            arrays.triangles.push(GpuTriangle {
                vertices: geometry.positions[i as usize].map(|v| v.to_array()),
            });
            arrays.shading.push(GpuTriangleShading::new(
                geometry.normals[i as usize].map(encode_normal),
                geometry.uvs[i as usize],
                geometry.triangle_materials[i as usize],
            ));
        }
    }

    /// The BVH from the tree and every leaf's data.
    pub(crate) fn assemble(
        &self,
        tree: bounded::Tree,
        arrays: LeafArrays,
        depth_repair: DepthRepair,
        build_time: Duration,
    ) -> Result<Blas, BvhBuildError> {
        let depth = tree_depth(&tree.nodes);
        if depth > MAX_DEPTH {
            // `bound_depth` rules this out; kept so a regression is an error, not a GPU hang.
            return Err(BvhBuildError::TooDeep { depth });
        }
        let primary = first_entries(&arrays.source_triangle);
        Ok(Blas {
            distinct_triangles: primary.iter().filter(|&&p| p).count(),
            primary,
            object_from_blas: Mat3::IDENTITY,
            material_count: arrays
                .shading
                .iter()
                .map(|s| s.material + 1)
                .max()
                .unwrap_or(1),
            nodes: tree.nodes,
            triangles: arrays.triangles,
            shading: arrays.shading,
            source_triangle: arrays.source_triangle,
            depth,
            depth_repair,
            build_time,
        })
    }
}

/// Whether each entry of `source_triangle` is its triangle's first (`u32::MAX`, the empty
/// placeholder, never is).
fn first_entries(source_triangle: &[u32]) -> Vec<bool> {
    let real = || source_triangle.iter().filter(|&&i| i != u32::MAX);
    let mut seen = vec![false; real().max().map_or(0, |&i| i as usize + 1)];
    source_triangle
        .iter()
        .map(|&i| i != u32::MAX && !std::mem::replace(&mut seen[i as usize], true))
        .collect()
}

/// A BVH's per-triangle arrays in leaf order, as they are filled.
#[derive(Default)]
pub(crate) struct LeafArrays {
    source_triangle: Vec<u32>,
    triangles: Vec<GpuTriangle>,
    shading: Vec<GpuTriangleShading>,
}

impl LeafArrays {
    pub(crate) fn with_capacity(n: usize) -> Self {
        Self {
            source_triangle: Vec::with_capacity(n),
            triangles: Vec::with_capacity(n),
            shading: Vec::with_capacity(n),
        }
    }
}

/// The deepest top-level BVH [`SceneBvh`] builds over its instances: 2²³ instances at the least.
pub const TLAS_MAX_DEPTH: u32 = 24;

/// The deepest BLAS [`Blas::build`] produces. A ray's traversal stack holds a path through the
/// top level and one through a BLAS at once, so the two bounds add up to the stack's size.
pub const MAX_DEPTH: u32 = TRAVERSAL_STACK_SIZE as u32 - TLAS_MAX_DEPTH;

impl Blas {
    /// Builds the BVH of `geometry` with the default [`BvhBuildSettings`].
    pub fn build(geometry: &SceneGeometry) -> Result<Self, BvhBuildError> {
        Self::build_with(geometry, BvhBuildSettings::default())
    }

    /// Builds the BVH of `geometry` in the mesh's own frame: slivers split into several boxes,
    /// PLOC over the boxes (or top-down SAH where PLOC's tree would be poor, or slivers
    /// dominate), then any degenerate or too deep subtree rebuilt so the tree is at most
    /// [`MAX_DEPTH`] levels deep whatever the input. A split triangle appears in several leaves,
    /// which traversal handles.
    pub fn build_with(
        geometry: &SceneGeometry,
        settings: BvhBuildSettings,
    ) -> Result<Self, BvhBuildError> {
        Self::build_prepared(geometry, Prepared::new(geometry, settings), Instant::now())
    }

    /// Every one-frame build ends here: the builder chosen, the tree, the leaf arrays.
    fn build_prepared(
        geometry: &SceneGeometry,
        prepared: Option<Prepared>,
        start: Instant,
    ) -> Result<Self, BvhBuildError> {
        let Some(mut prepared) = prepared else {
            return Ok(Self::empty());
        };
        prepared.choose_builder();
        let (tree, depth_repair) = prepared.tree_over(&prepared.refs, MAX_DEPTH);
        prepared.finish(geometry, tree, depth_repair, start.elapsed())
    }

    /// Builds a mesh's BLASes: one, as [`Blas::build_with`] builds it, or where large groups of
    /// parallel slivers would trace far faster in a frame aligned with them (see
    /// [`oriented`]), one per part: the rest of the mesh in its own space (when anything is
    /// left), then each group turned into its frame ([`Blas::object_from_blas`]). Hits on any
    /// part report the mesh's triangle indices.
    pub fn build_parts(
        geometry: &SceneGeometry,
        settings: BvhBuildSettings,
    ) -> Result<Vec<Self>, BvhBuildError> {
        if !settings.slivers.oriented_parts {
            return Ok(vec![Self::build_with(geometry, settings)?]);
        }
        let start = Instant::now();
        let mut traceable = Vec::new();
        push_traceable(geometry, 0..geometry.triangle_count(), &mut traceable);
        let Some(parts) =
            oriented::partition(&geometry.positions, &traceable, settings.slivers.waste)
        else {
            let prepared = Prepared::of_traceable(geometry, settings, traceable);
            return Ok(vec![Self::build_prepared(geometry, prepared, start)?]);
        };
        let mut built = Vec::with_capacity(parts.len());
        for part in parts.iter().filter(|p| !p.own.is_empty()) {
            built.push(Self::build_part(geometry, part, settings)?);
        }
        // Each part's build time is the whole's: the mesh is built once, as one.
        let elapsed = start.elapsed();
        built.iter_mut().for_each(|b| b.build_time = elapsed);
        Ok(built)
    }

    /// One part of a mesh: its triangles and seam copies turned into its frame.
    fn build_part(
        geometry: &SceneGeometry,
        part: &oriented::Part,
        settings: BvhBuildSettings,
    ) -> Result<Self, BvhBuildError> {
        let frame = part.object_from_part.transpose();
        let mut local = SceneGeometry {
            materials: geometry.materials.clone(),
            ..Default::default()
        };
        let sources: Vec<u32> = part
            .own
            .iter()
            .copied()
            .chain(part.seam.iter().map(|(t, _)| *t))
            .collect();
        for &t in &sources {
            let t = t as usize;
            local.push(
                geometry.positions[t].map(|v| frame * v),
                geometry.normals[t].map(|n| frame * n),
                geometry.uvs[t],
                geometry.triangle_materials[t],
            );
        }
        let own = part.own.len();
        let mut refs = split::references(&local.positions[..own], settings.slivers);
        for (k, (_, bounds)) in part.seam.iter().enumerate() {
            refs.bounds.push(*bounds);
            refs.triangle.push((own + k) as u32);
        }
        // Parts of parallel strips on parallel faces are what PLOC builds poorly (their long
        // boxes, centred on one line, merge across the gap): the builder check sees to it.
        let prepared = Prepared::from_parts(settings, (0..sources.len() as u32).collect(), refs);
        let mut blas = Self::build_prepared(&local, Some(prepared), Instant::now())?;
        for (source, primary) in blas.source_triangle.iter_mut().zip(&mut blas.primary) {
            if *source as usize >= own {
                // A seam copy: its own part counts it.
                *primary = false;
            }
            *source = sources[*source as usize];
        }
        blas.distinct_triangles = blas.primary.iter().filter(|&&p| p).count();
        blas.object_from_blas = part.object_from_part;
        Ok(blas)
    }

    /// A scene with nothing to hit: one leaf holding a zero triangle (no ray hits a triangle with
    /// zero area), so every buffer is non-empty and traversal needs no special case.
    pub(crate) fn empty() -> Self {
        Self {
            nodes: vec![GpuBvhNode {
                prim_count: 1,
                ..Default::default()
            }],
            triangles: vec![GpuTriangle::default()],
            shading: vec![GpuTriangleShading::default()],
            material_count: 1,
            distinct_triangles: 0,
            primary: vec![false],
            object_from_blas: Mat3::IDENTITY,
            source_triangle: vec![u32::MAX],
            depth: 1,
            depth_repair: DepthRepair::default(),
            build_time: Duration::ZERO,
        }
    }

    /// Number of distinct triangles in the tree (the empty scene's placeholder does not count;
    /// nor do untraceable triangles, which are left out of the tree; a split sliver counts once).
    /// Counted once, when the BLAS is built: a new TLAS asks for it every time.
    pub fn triangle_count(&self) -> usize {
        self.distinct_triangles
    }

    /// Number of triangle references in the leaves: [`Blas::triangle_count`] plus the extra
    /// pieces of split slivers (what the GPU's triangle buffers hold).
    pub fn reference_count(&self) -> usize {
        self.source_triangle
            .iter()
            .filter(|&&i| i != u32::MAX)
            .count()
    }

    /// Bytes the BLAS takes in GPU storage buffers: nodes, triangles and shading data.
    pub fn gpu_bytes(&self) -> GpuSceneBytes {
        GpuSceneBytes {
            nodes: std::mem::size_of_val(self.nodes.as_slice()) as u64,
            triangles: std::mem::size_of_val(self.triangles.as_slice()) as u64,
            shading: std::mem::size_of_val(self.shading.as_slice()) as u64,
            tables: 0,
        }
    }
}

/// Sizes of the scene's GPU storage buffers, in bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GpuSceneBytes {
    /// BVH nodes.
    pub nodes: u64,
    /// Triangle vertices.
    pub triangles: u64,
    /// Per-triangle shading data.
    pub shading: u64,
    /// The scene's tables: the instances and the materials (what moving an entity uploads, with
    /// the TLAS's nodes).
    pub tables: u64,
}

impl GpuSceneBytes {
    /// All buffers together.
    pub fn total(&self) -> u64 {
        self.nodes + self.triangles + self.shading + self.tables
    }

    /// The largest single buffer: what `max_storage_buffer_binding_size` must allow.
    pub fn largest(&self) -> u64 {
        self.nodes
            .max(self.triangles)
            .max(self.shading)
            .max(self.tables)
    }
}

/// Above this many boxes per triangle (slivers split into many), the whole scene is built top-down
/// with the binned SAH builder instead of PLOC. PLOC pairs nearest neighbours, and among boxes
/// that overlap almost entirely it builds chains and poor trees (a sliver box traced 3× faster
/// from the SAH tree over the same boxes, `benches/ray_query.rs`); on ordinary scenes PLOC builds
/// about twice as fast, so it stays the default where few triangles are split.
const SAH_ABOVE_REFERENCES_PER_TRIANGLE: f32 = 1.25;

/// obvhs's PLOC over the references' boxes, then what obvhs's `build_bvh2_from_tris` does after
/// it: reinsertion, leaf collapse, reinsertion. Leaves index reference ids.
pub(crate) fn build_ploc(
    refs: &split::References,
    params: BvhBuildParams,
    leaf_size: u32,
) -> bounded::Tree {
    // Cross into obvhs through arrays: its glam need not be Bevy's.
    let aabbs: Vec<ObvhsAabb> = refs
        .bounds
        .iter()
        .map(|b| ObvhsAabb::new(From::from(b.min.to_array()), From::from(b.max.to_array())))
        .collect();
    let mut bvh2 = PlocBuilder::with_capacity(aabbs.len()).build(
        params.ploc_search_distance,
        &aabbs,
        (0..aabbs.len() as u32).collect(),
        params.sort_precision,
        params.search_depth_threshold,
    );
    drop(aabbs);
    // Several boxes may refer to one triangle: obvhs must not assume one box per primitive.
    bvh2.uses_spatial_splits = refs.triangle.windows(2).any(|w| w[0] == w[1]);
    let mut reinsertion = ReinsertionOptimizer::default();
    reinsertion.run(&mut bvh2, params.reinsertion_batch_ratio, None);
    collapse(&mut bvh2, leaf_size, params.collapse_traversal_cost);
    reinsertion.run(
        &mut bvh2,
        params.reinsertion_batch_ratio * params.post_collapse_reinsertion_batch_ratio_multiplier,
        None,
    );
    bounded::Tree {
        nodes: bvh2
            .nodes
            .iter()
            .map(|n| GpuBvhNode {
                min: n.aabb.min.to_array(),
                prim_count: n.prim_count,
                max: n.aabb.max.to_array(),
                first_index: n.first_index,
            })
            .collect(),
        leaf_references: std::mem::take(&mut bvh2.primitive_indices),
    }
}

/// PLOC's tree is poor when it costs more than this many times the SAH builder's (see
/// `Prepared::ploc_is_poor`).
const POOR_PLOC_COST: f32 = 1.5;

/// Boxes the PLOC check samples (building both trees over them takes about 2 ms natively).
const POOR_PLOC_SAMPLE: usize = 2048;

pub(crate) fn tree_depth(nodes: &[GpuBvhNode]) -> u32 {
    // Iterative, so a pathological tree cannot overflow the thread's stack.
    let mut deepest = 0;
    let mut stack = vec![(0usize, 1u32)];
    while let Some((index, depth)) = stack.pop() {
        deepest = deepest.max(depth);
        let node = &nodes[index];
        if node.prim_count == 0 {
            let first = node.first_index as usize;
            stack.push((first, depth + 1));
            stack.push((first + 1, depth + 1));
        }
    }
    deepest
}

/// Octahedral encoding of a unit vector into two snorm16 (what WGSL's `unpack2x16snorm` reads).
/// Error below 3e-5 rad: far below what diffuse shading can show.
pub fn encode_normal(n: Vec3) -> u32 {
    let n = n.normalize_or(Vec3::Z);
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    let (mut x, mut y) = (n.x / l1, n.y / l1);
    if n.z < 0.0 {
        let (ox, oy) = (x, y);
        x = (1.0 - oy.abs()) * sign_not_zero(ox);
        y = (1.0 - ox.abs()) * sign_not_zero(oy);
    }
    let pack = |v: f32| ((v.clamp(-1.0, 1.0) * 32767.0).round() as i16) as u16 as u32;
    pack(x) | (pack(y) << 16)
}

/// Inverse of [`encode_normal`], as `shaders/scene/traversal.wgsl` decodes it.
pub fn decode_normal(packed: u32) -> Vec3 {
    let unpack = |bits: u32| ((bits as u16 as i16) as f32 / 32767.0).max(-1.0);
    let (x, y) = (unpack(packed & 0xffff), unpack(packed >> 16));
    let z = 1.0 - x.abs() - y.abs();
    let t = (-z).max(0.0);
    let x = x + if x >= 0.0 { -t } else { t };
    let y = y + if y >= 0.0 { -t } else { t };
    Vec3::new(x, y, z).normalize()
}

fn sign_not_zero(v: f32) -> f32 {
    if v >= 0.0 { 1.0 } else { -1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Angle from the cross product: `angle_between`'s acos is too coarse near zero.
    fn angle(a: Vec3, b: Vec3) -> f32 {
        a.cross(b).length().atan2(a.dot(b))
    }

    #[test]
    fn normals_survive_octahedral_encoding() {
        let mut worst: f32 = 0.0;
        for i in 0..2000 {
            let a = i as f32 * 2.399_963; // golden angle: points spread over the sphere
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / 2000.0;
            let r = (1.0 - z * z).sqrt();
            let n = Vec3::new(r * a.cos(), r * a.sin(), z);
            worst = worst.max(angle(decode_normal(encode_normal(n)), n));
        }
        for n in [
            Vec3::X,
            Vec3::NEG_X,
            Vec3::Y,
            Vec3::NEG_Y,
            Vec3::Z,
            Vec3::NEG_Z,
        ] {
            worst = worst.max(angle(decode_normal(encode_normal(n)), n));
        }
        assert!(worst < 1e-4, "worst angular error {worst} rad");
    }

    #[test]
    fn empty_scene_has_one_unhittable_leaf() {
        let bvh = Blas::build(&SceneGeometry::default()).unwrap();
        assert_eq!(bvh.nodes.len(), 1);
        assert_eq!(bvh.triangle_count(), 0);
    }
}
