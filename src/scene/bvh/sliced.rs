//! The scene's BVH built in slices of bounded work, for a thread that must keep drawing frames.
//!
//! On the web Bevy's task pool is the page's one thread: a build run as one task holds up the
//! frame it runs in for all of its time (4.2 s for a million triangles in Chromium). A
//! [`SlicedBuild`] does the same work in steps that each stop once a time budget is spent, and
//! every unit of work is bounded: the traceable triangles, the sliver splitting's two passes and
//! the Morton codes in ranges of triangles or boxes; one sort; subtrees over chunks of the boxes
//! in Morton order (the sort, and the folds for the scene's bounds and the final depth check, are
//! single units over all boxes), each built as the whole scene would be (PLOC and the depth repair, or the
//! bounded SAH builder) and copied into a balanced tree over the chunks (consecutive along the
//! Morton curve, so neighbouring chunks are near in space, as in an LBVH) whose height is taken
//! off the chunks' depth bound; then the GPU arrays in ranges. The tree is not the one
//! [`Blas::build`] makes, but it holds the same triangles within the same depth and finds
//! the same closest hits (`tests/bvh_hard_geometry.rs`). Natively the build runs beside the
//! frames and is not sliced.
//!
//! A simplification: the sliced build makes one BLAS in the mesh's own space and no oriented
//! parts ([`Blas::build_parts`]); a mesh of parallel slivers is split into pieces as before and
//! traces more slowly on the web than natively.

use std::{ops::Range, time::Duration};

use bevy::{math::Vec3, platform::time::Instant};

use super::{
    Blas, BvhBuildError, BvhBuildSettings, DepthRepair, GpuBvhNode, LeafArrays, MAX_DEPTH,
    Prepared,
    bounded::Tree,
    push_traceable,
    split::{Bounds, References, Splitter},
};
use crate::scene::geometry::SceneGeometry;

/// Triangles or boxes per unit of the linear passes: each unit costs about what one chunk's
/// subtree does.
const LINEAR_UNIT: usize = 32 * 1024;

/// A BVH build that advances in [`SlicedBuild::step`]s.
pub struct SlicedBuild {
    geometry: SceneGeometry,
    settings: BvhBuildSettings,
    chunk_references: usize,
    stage: Stage,
    /// Time spent in steps so far.
    worked: Duration,
    /// The longest step so far.
    longest_step: Duration,
    steps: u32,
}

enum Stage {
    Traceable {
        traceable: Vec<u32>,
        next: usize,
    },
    Counting {
        traceable: Vec<u32>,
        positions: Vec<[Vec3; 3]>,
        splitter: Splitter,
        next: usize,
    },
    Emitting {
        traceable: Vec<u32>,
        positions: Vec<[Vec3; 3]>,
        splitter: Splitter,
        refs: References,
        next: usize,
    },
    Coding {
        prepared: Prepared,
        scene: Bounds,
        codes: Vec<(u32, u32)>,
    },
    Sorting {
        prepared: Prepared,
        codes: Vec<(u32, u32)>,
    },
    Chunks {
        prepared: Prepared,
        /// Reference ids in Morton order of their boxes' centres.
        order: Vec<u32>,
        chunks: ChunkedTree,
    },
    Arrays {
        prepared: Prepared,
        tree: Tree,
        repair: DepthRepair,
        arrays: LeafArrays,
        next: usize,
    },
    Done,
}

impl SlicedBuild {
    /// Box references per chunk by default: 1.5 ms of work per chunk natively on this project's
    /// 2-core machine (a 2M-triangle sphere), a few ms in Chromium; a slice's budget groups
    /// several.
    pub const DEFAULT_CHUNK_REFERENCES: usize = 8192;

    /// A build of `geometry` with chunks of about `chunk_references` boxes.
    pub fn new(
        geometry: SceneGeometry,
        settings: BvhBuildSettings,
        chunk_references: usize,
    ) -> Self {
        Self {
            geometry,
            settings,
            chunk_references: chunk_references.max(1),
            stage: Stage::Traceable {
                traceable: Vec::new(),
                next: 0,
            },
            worked: Duration::ZERO,
            longest_step: Duration::ZERO,
            steps: 0,
        }
    }

    /// Works until `budget` is spent (at least one bounded unit of work) and returns the BVH
    /// once it is built.
    pub fn step(&mut self, budget: Duration) -> Option<Result<Blas, BvhBuildError>> {
        let start = Instant::now();
        let mut result = None;
        while result.is_none() {
            let stage = std::mem::replace(&mut self.stage, Stage::Done);
            (self.stage, result) = self.advance(stage, start);
            if matches!(self.stage, Stage::Done) || start.elapsed() >= budget {
                break;
            }
        }
        let spent = start.elapsed();
        self.worked += spent;
        self.longest_step = self.longest_step.max(spent);
        self.steps += 1;
        result
    }

    /// One unit of work.
    fn advance(
        &self,
        stage: Stage,
        start: Instant,
    ) -> (Stage, Option<Result<Blas, BvhBuildError>>) {
        let geometry = &self.geometry;
        let unit = |next: usize, len: usize| next..(next + LINEAR_UNIT).min(len);
        let stage = match stage {
            Stage::Traceable {
                mut traceable,
                next,
            } if next < geometry.triangle_count() => {
                let range = unit(next, geometry.triangle_count());
                let end = range.end;
                push_traceable(geometry, range, &mut traceable);
                Stage::Traceable {
                    traceable,
                    next: end,
                }
            }
            Stage::Traceable { traceable, .. } if traceable.is_empty() => {
                let empty = Blas::empty();
                return (Stage::Done, Some(Ok(empty)));
            }
            Stage::Traceable { traceable, .. } => Stage::Counting {
                positions: Vec::with_capacity(traceable.len()),
                splitter: Splitter::new(traceable.len(), self.settings.slivers),
                traceable,
                next: 0,
            },
            Stage::Counting {
                traceable,
                mut positions,
                mut splitter,
                next,
            } if next < traceable.len() => {
                let range = unit(next, traceable.len());
                let end = range.end;
                positions.extend(
                    traceable[range.clone()]
                        .iter()
                        .map(|&i| geometry.positions[i as usize]),
                );
                splitter.count(&positions, range);
                Stage::Counting {
                    traceable,
                    positions,
                    splitter,
                    next: end,
                }
            }
            Stage::Counting {
                traceable,
                positions,
                mut splitter,
                ..
            } => Stage::Emitting {
                refs: splitter.references(),
                traceable,
                positions,
                splitter,
                next: 0,
            },
            Stage::Emitting {
                traceable,
                positions,
                splitter,
                mut refs,
                next,
            } if next < traceable.len() => {
                let range = unit(next, traceable.len());
                let end = range.end;
                splitter.emit(&positions, range, &mut refs);
                Stage::Emitting {
                    traceable,
                    positions,
                    splitter,
                    refs,
                    next: end,
                }
            }
            Stage::Emitting {
                traceable, refs, ..
            } => {
                let mut prepared = Prepared::from_parts(self.settings, traceable, refs);
                // Its cost is bounded: both trees over a sample of at most 2,048 boxes.
                prepared.choose_builder();
                Stage::Coding {
                    scene: prepared
                        .refs
                        .bounds
                        .iter()
                        .fold(Bounds::EMPTY, |a, &b| a.union(b)),
                    codes: Vec::with_capacity(prepared.refs.bounds.len()),
                    prepared,
                }
            }
            Stage::Coding {
                prepared,
                scene,
                mut codes,
            } if codes.len() < prepared.refs.bounds.len() => {
                let range = unit(codes.len(), prepared.refs.bounds.len());
                codes.extend(morton_codes(&prepared.refs.bounds, range, scene));
                Stage::Coding {
                    prepared,
                    scene,
                    codes,
                }
            }
            Stage::Coding {
                prepared, codes, ..
            } => Stage::Sorting { prepared, codes },
            Stage::Sorting {
                prepared,
                mut codes,
            } => {
                codes.sort_unstable();
                let order: Vec<u32> = codes.into_iter().map(|(_, i)| i).collect();
                let chunks = ChunkedTree::new(order.len().div_ceil(self.chunk_references));
                Stage::Chunks {
                    prepared,
                    order,
                    chunks,
                }
            }
            Stage::Chunks {
                prepared,
                order,
                mut chunks,
            } if chunks.built < chunks.count => {
                // Equal chunks, so none is a small remainder.
                let (k, count) = (chunks.built, chunks.count);
                // In u64: usize is 32 bits on the web, where k·n overflows past 5.9M boxes.
                let bound = |k: usize| (k as u64 * order.len() as u64 / count as u64) as usize;
                let ids = &order[bound(k)..bound(k + 1)];
                let (tree, repair) = chunk_tree(&prepared, ids, chunks.chunk_depth());
                chunks.insert(tree, repair);
                Stage::Chunks {
                    prepared,
                    order,
                    chunks,
                }
            }
            Stage::Chunks {
                prepared, chunks, ..
            } => {
                let (tree, repair) = chunks.finish();
                Stage::Arrays {
                    arrays: LeafArrays::with_capacity(tree.leaf_references.len()),
                    prepared,
                    tree,
                    repair,
                    next: 0,
                }
            }
            Stage::Arrays {
                prepared,
                tree,
                repair,
                mut arrays,
                next,
            } if next < tree.leaf_references.len() => {
                let range = unit(next, tree.leaf_references.len());
                let end = range.end;
                prepared.push_leaf_data(geometry, &tree.leaf_references[range], &mut arrays);
                Stage::Arrays {
                    prepared,
                    tree,
                    repair,
                    arrays,
                    next: end,
                }
            }
            Stage::Arrays {
                prepared,
                tree,
                repair,
                arrays,
                ..
            } => {
                let time = self.worked + start.elapsed();
                let bvh = prepared.assemble(tree, arrays, repair, time);
                return (Stage::Done, Some(bvh));
            }
            Stage::Done => Stage::Done,
        };
        (stage, None)
    }

    /// Time spent in steps so far.
    pub fn worked(&self) -> Duration {
        self.worked
    }

    /// The longest step so far: the longest a frame waited for this build.
    pub fn longest_step(&self) -> Duration {
        self.longest_step
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u32 {
        self.steps
    }
}

/// The subtree over the references `ids` (global ids) of at most `max_depth` levels, built as
/// the whole scene would be; its leaves hold global ids.
fn chunk_tree(prepared: &Prepared, ids: &[u32], max_depth: u32) -> (Tree, DepthRepair) {
    let refs = &prepared.refs;
    let local = References {
        bounds: ids.iter().map(|&r| refs.bounds[r as usize]).collect(),
        triangle: ids.iter().map(|&r| refs.triangle[r as usize]).collect(),
    };
    let (mut tree, repair) = prepared.tree_over(&local, max_depth);
    for r in &mut tree.leaf_references {
        *r = ids[*r as usize];
    }
    (tree, repair)
}

/// Morton codes (10 bits per axis over `scene`) of the centres of `bounds[range]`, with their
/// ids.
fn morton_codes(
    bounds: &[Bounds],
    range: Range<usize>,
    scene: Bounds,
) -> impl Iterator<Item = (u32, u32)> + '_ {
    let scale = 1023.0 / scene.extent().max(Vec3::splat(f32::MIN_POSITIVE));
    let spread = |v: u32| {
        // The bits of a 10-bit value moved to every third position.
        let mut x = v & 0x3ff;
        x = (x | (x << 16)) & 0x0300_00ff;
        x = (x | (x << 8)) & 0x0300_f00f;
        x = (x | (x << 4)) & 0x030c_30c3;
        (x | (x << 2)) & 0x0924_9249
    };
    range.map(move |i| {
        let q = ((bounds[i].centroid() - scene.min) * scale)
            .clamp(Vec3::ZERO, Vec3::splat(1023.0))
            .as_uvec3();
        (
            spread(q.x) | (spread(q.y) << 1) | (spread(q.z) << 2),
            i as u32,
        )
    })
}

/// A balanced tree over `count` chunk slots, made first, into which each chunk's subtree is
/// copied as it is built; the inner boxes are set once every chunk is in.
struct ChunkedTree {
    tree: Tree,
    /// Output node of each chunk's root.
    slots: Vec<usize>,
    /// The balanced tree's inner nodes, children after parents.
    inner: Vec<usize>,
    /// Levels of the balanced tree above the chunks' roots.
    height: u32,
    count: usize,
    built: usize,
    repair: DepthRepair,
}

impl ChunkedTree {
    fn new(count: usize) -> Self {
        let mut tree = Tree {
            nodes: vec![GpuBvhNode::default()],
            leaf_references: Vec::new(),
        };
        let (mut slots, mut inner) = (vec![0; count], Vec::new());
        let mut height = 0;
        // (output slot, range of chunks, levels above)
        let mut work = vec![(0usize, 0..count, 0u32)];
        while let Some((slot, range, above)) = work.pop() {
            if range.len() == 1 {
                slots[range.start] = slot;
                height = height.max(above);
                continue;
            }
            let children = tree.nodes.len();
            tree.nodes.push(GpuBvhNode::default());
            tree.nodes.push(GpuBvhNode::default());
            tree.nodes[slot].first_index = children as u32;
            inner.push(slot);
            let mid = range.start + range.len() / 2;
            work.push((children, range.start..mid, above + 1));
            work.push((children + 1, mid..range.end, above + 1));
        }
        Self {
            tree,
            slots,
            inner,
            height,
            count,
            built: 0,
            repair: DepthRepair::default(),
        }
    }

    /// The depth each chunk's subtree may have, so the whole fits the traversal stack.
    fn chunk_depth(&self) -> u32 {
        MAX_DEPTH - self.height
    }

    /// Copies the next chunk's subtree in: node j ≥ 1 goes to `base + j - 1`, its root to the
    /// chunk's slot. Children stay in pairs, so shifting every child index keeps them so.
    fn insert(&mut self, chunk: Tree, repair: DepthRepair) {
        let out = &mut self.tree;
        let base = out.nodes.len() as u32;
        let leaves = out.leaf_references.len() as u32;
        let moved = |node: GpuBvhNode| GpuBvhNode {
            first_index: if node.prim_count > 0 {
                node.first_index + leaves
            } else {
                base + node.first_index - 1
            },
            ..node
        };
        out.nodes[self.slots[self.built]] = moved(chunk.nodes[0]);
        out.nodes.extend(chunk.nodes[1..].iter().map(|&n| moved(n)));
        out.leaf_references
            .extend_from_slice(&chunk.leaf_references);
        self.repair.rebuilt_subtrees += repair.rebuilt_subtrees;
        self.repair.rebuilt_references += repair.rebuilt_references;
        self.repair.depth_before = self
            .repair
            .depth_before
            .max(repair.depth_before + self.height);
        self.built += 1;
    }

    /// The tree, its inner boxes set (children before parents).
    fn finish(mut self) -> (Tree, DepthRepair) {
        let nodes = &mut self.tree.nodes;
        for &i in self.inner.iter().rev() {
            let first = nodes[i].first_index as usize;
            let (a, b) = (nodes[first], nodes[first + 1]);
            nodes[i].min = Vec3::from(a.min).min(Vec3::from(b.min)).to_array();
            nodes[i].max = Vec3::from(a.max).max(Vec3::from(b.max)).to_array();
        }
        (self.tree, self.repair)
    }
}
