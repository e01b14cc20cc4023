//! The scene's BVH built in slices of bounded work, for a thread that must keep drawing frames.
//!
//! On the web Bevy's task pool is the page's one thread: a build run as one task holds up the
//! frame it runs in for all of its time (4.2 s for a million triangles in Chromium). A
//! [`SlicedBuild`] does the same work in steps that each stop once a time budget is spent:
//! preparing the boxes; then subtrees over chunks of the boxes in Morton order (the slices), each
//! built as the whole scene would be (PLOC and the depth repair, or the bounded SAH builder);
//! then a balanced tree over the chunks (they are consecutive along the Morton curve, so
//! neighbouring chunks are near in space, as in an LBVH), the depth bounded again over the whole;
//! then the GPU arrays. The tree is not the one [`SceneBvh::build`] makes, but it holds the same
//! triangles, within the same depth, and finds the same closest hits
//! (`tests/bvh_hard_geometry.rs`). Natively the build runs beside the frames and is not sliced.

use std::time::Duration;

use bevy::platform::time::Instant;

use super::{
    BvhBuildError, BvhBuildSettings, DepthRepair, GpuBvhNode, Prepared, SceneBvh,
    bounded::Tree,
    materials_of,
    split::{Bounds, References},
};
use crate::scene::geometry::SceneGeometry;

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
    Prepare,
    Chunks {
        prepared: Prepared,
        /// Reference ids in Morton order of their boxes' centres.
        order: Vec<u32>,
        /// Subtrees built so far, one per chunk of `order`; their leaves hold global ids.
        chunks: Vec<Tree>,
        count: usize,
    },
    Finish {
        prepared: Prepared,
        tree: Tree,
        repair: DepthRepair,
    },
    Done,
}

impl SlicedBuild {
    /// Box references per chunk by default: about 35 ms of work per chunk in Chromium on this
    /// project's 2-core machine (4.2 µs per reference), well under a frame of a slow adapter.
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
            stage: Stage::Prepare,
            worked: Duration::ZERO,
            longest_step: Duration::ZERO,
            steps: 0,
        }
    }

    /// Works until `budget` is spent (at least one unit of work: the preparation, one chunk, the
    /// stitching or the GPU arrays) and returns the BVH once it is built.
    pub fn step(&mut self, budget: Duration) -> Option<Result<SceneBvh, BvhBuildError>> {
        let start = Instant::now();
        let mut result = None;
        loop {
            self.stage = match std::mem::replace(&mut self.stage, Stage::Done) {
                Stage::Prepare => match Prepared::new(&self.geometry, self.settings) {
                    None => {
                        result = Some(Ok(SceneBvh::empty(materials_of(&self.geometry))));
                        Stage::Done
                    }
                    Some(prepared) => {
                        let order = morton_order(&prepared.refs.bounds);
                        let count = order.len().div_ceil(self.chunk_references);
                        Stage::Chunks {
                            prepared,
                            order,
                            chunks: Vec::with_capacity(count),
                            count,
                        }
                    }
                },
                Stage::Chunks {
                    prepared,
                    order,
                    mut chunks,
                    count,
                } if chunks.len() < count => {
                    // Equal chunks, so none is a small remainder.
                    let k = chunks.len();
                    let range = k * order.len() / count..(k + 1) * order.len() / count;
                    chunks.push(chunk_tree(&prepared, &order[range]));
                    Stage::Chunks {
                        prepared,
                        order,
                        chunks,
                        count,
                    }
                }
                Stage::Chunks {
                    prepared, chunks, ..
                } => {
                    let stitched = stitch(chunks);
                    let (tree, repair) = prepared.bound(&stitched);
                    Stage::Finish {
                        prepared,
                        tree,
                        repair,
                    }
                }
                Stage::Finish {
                    prepared,
                    tree,
                    repair,
                } => {
                    let elapsed = self.worked + start.elapsed();
                    result = Some(prepared.finish(&self.geometry, tree, repair, elapsed));
                    Stage::Done
                }
                Stage::Done => Stage::Done,
            };
            if result.is_some() || matches!(self.stage, Stage::Done) || start.elapsed() >= budget {
                break;
            }
        }
        let spent = start.elapsed();
        self.worked += spent;
        self.longest_step = self.longest_step.max(spent);
        self.steps += 1;
        result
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

/// The subtree over the references `ids` (global ids), built as the whole scene would be.
fn chunk_tree(prepared: &Prepared, ids: &[u32]) -> Tree {
    let refs = &prepared.refs;
    let local = References {
        bounds: ids.iter().map(|&r| refs.bounds[r as usize]).collect(),
        triangle: ids.iter().map(|&r| refs.triangle[r as usize]).collect(),
    };
    let (mut tree, _) = prepared.tree_over(&local);
    for r in &mut tree.leaf_references {
        *r = ids[*r as usize];
    }
    tree
}

/// Reference ids sorted by the Morton code of their boxes' centres (10 bits per axis over the
/// scene's bounds).
fn morton_order(bounds: &[Bounds]) -> Vec<u32> {
    let scene = bounds.iter().fold(Bounds::EMPTY, |a, &b| a.union(b));
    let scale = 1023.0
        / scene
            .extent()
            .max(bevy::math::Vec3::splat(f32::MIN_POSITIVE));
    let spread = |v: u32| {
        // Bits of a 10-bit value moved to every third position.
        let mut x = v & 0x3ff;
        x = (x | (x << 16)) & 0x0300_00ff;
        x = (x | (x << 8)) & 0x0300_f00f;
        x = (x | (x << 4)) & 0x030c_30c3;
        (x | (x << 2)) & 0x0924_9249
    };
    let mut keyed: Vec<(u32, u32)> = bounds
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let q = ((b.centroid() - scene.min) * scale)
                .clamp(bevy::math::Vec3::ZERO, bevy::math::Vec3::splat(1023.0))
                .as_uvec3();
            (
                spread(q.x) | (spread(q.y) << 1) | (spread(q.z) << 2),
                i as u32,
            )
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// One tree with `chunks`' subtrees as the leaves of a balanced tree over them, in order.
fn stitch(chunks: Vec<Tree>) -> Tree {
    let mut out = Tree {
        nodes: vec![GpuBvhNode::default()],
        leaf_references: Vec::with_capacity(chunks.iter().map(|c| c.leaf_references.len()).sum()),
    };
    let root_bounds: Vec<Bounds> = chunks
        .iter()
        .map(|c| Bounds {
            min: c.nodes[0].min.into(),
            max: c.nodes[0].max.into(),
        })
        .collect();
    // (output slot, range of chunks)
    let mut work = vec![(0usize, 0..chunks.len())];
    while let Some((slot, range)) = work.pop() {
        if range.len() == 1 {
            let chunk = &chunks[range.start];
            // Node j ≥ 1 of the chunk goes to `base + j - 1`; its root to `slot`. Children stay
            // in pairs, so shifting every child index keeps them so.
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
            out.nodes[slot] = moved(chunk.nodes[0]);
            out.nodes.extend(chunk.nodes[1..].iter().map(|&n| moved(n)));
            out.leaf_references
                .extend_from_slice(&chunk.leaf_references);
            continue;
        }
        let bounds = root_bounds[range.clone()]
            .iter()
            .fold(Bounds::EMPTY, |a, &b| a.union(b));
        let children = out.nodes.len();
        out.nodes.push(GpuBvhNode::default());
        out.nodes.push(GpuBvhNode::default());
        out.nodes[slot] = GpuBvhNode {
            min: bounds.min.to_array(),
            prim_count: 0,
            max: bounds.max.to_array(),
            first_index: children as u32,
        };
        let mid = range.start + range.len() / 2;
        work.push((children, range.start..mid));
        work.push((children + 1, mid..range.end));
    }
    out
}
