//! Depth-bounded trees: any input fits the traversal stack, and degenerate subtrees are rebuilt.
//!
//! PLOC (obvhs's builder) pairs nearest neighbours bottom-up. Where every box contains one point
//! (triangles fanning out from a vertex, coincident copies, nested scaled copies) each round pairs
//! one node with everything else and the tree becomes a chain whose depth grows with the
//! triangle count: a 252-triangle fan was 70 levels deep, a 1,024-segment `Circle` 270, past the
//! 64 entries of the traversal stack. This module walks the built tree, finds the subtrees that
//! are far deeper than their size needs, and rebuilds only those with a top-down binned SAH
//! builder that never exceeds a given height: where the surface-area heuristic's split would
//! leave a side too deep for the height left, it splits at the object median instead (which
//! halves the count, so it always fits: identical centroids are split by index). Ordinary
//! subtrees are copied untouched, so ordinary scenes keep PLOC's tree and its build time.
//!
//! The same functions bound any tree built over boxes ([`bound_depth`], [`build_bounded`]): a
//! two-level BVH's instance and mesh trees can use them as they are.

use super::{
    GpuBvhNode,
    split::{Bounds, References},
};

/// Height of the shallowest tree over `count` references with leaves of up to `leaf_size`
/// (1 for a single leaf).
pub(crate) fn ideal_height(count: usize, leaf_size: usize) -> u32 {
    let leaves = count.max(1).div_ceil(leaf_size.max(1));
    1 + leaves.next_power_of_two().trailing_zeros()
}

/// A subtree deeper than this is degenerate and rebuilt: twice the ideal height and then some.
/// PLOC's ordinary trees are 1.3–1.8× the ideal (24–32 levels for 1M triangles, ideal 18), so
/// this only catches chains; the bounded builder's trees stay under it
/// ([`REBUILT_EXTRA_LEVELS`] < the slack).
fn degenerate_above(count: usize, leaf_size: usize) -> u32 {
    2 * ideal_height(count, leaf_size) + 8
}

/// Levels beyond the ideal that the bounded SAH builder may use where the heuristic asks for
/// an unbalanced split (a few large boxes beside many small ones).
const REBUILT_EXTRA_LEVELS: u32 = 8;

/// Which subtrees of obvhs's tree a build rebuilt to bound its depth
/// ([`super::Blas::depth_repair`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DepthRepair {
    /// Subtrees rebuilt by the bounded builder.
    pub rebuilt_subtrees: u32,
    /// References in the rebuilt subtrees.
    pub rebuilt_references: u32,
    /// Depth of the tree as built, before the repair.
    pub depth_before: u32,
}

/// A tree over references: nodes as the GPU reads them, whose leaves index `leaf_references`.
pub(crate) struct Tree {
    pub nodes: Vec<GpuBvhNode>,
    /// Reference ids in leaf order.
    pub leaf_references: Vec<u32>,
}

/// Copies `tree` (root at 0) into a tree of at most `max_depth` levels whose subtrees are none
/// degenerate (with `rebuild_degenerate`), rebuilding the subtrees that are. `refs` holds the box
/// of each reference id.
pub(crate) fn bound_depth(
    tree: &Tree,
    refs: &References,
    max_depth: u32,
    leaf_size: usize,
    rebuild_degenerate: bool,
) -> (Tree, DepthRepair) {
    let nodes = &tree.nodes;
    // One walk from the root (iteratively: a chain can be deep); its reverse visits children
    // before parents, which is all the bottom-up values below need.
    let mut order = Vec::with_capacity(nodes.len());
    let mut stack = vec![0usize];
    while let Some(i) = stack.pop() {
        order.push(i);
        if nodes[i].prim_count == 0 {
            stack.push(nodes[i].first_index as usize);
            stack.push(nodes[i].first_index as usize + 1);
        }
    }
    // Per node: height and reference count as built, the height after repair, and whether the
    // repair rebuilds it.
    let mut height = vec![0u32; nodes.len()];
    let mut count = vec![0usize; nodes.len()];
    let mut repaired = vec![0u32; nodes.len()];
    let mut rebuild = vec![false; nodes.len()];
    for &i in order.iter().rev() {
        let node = &nodes[i];
        if node.prim_count > 0 {
            (height[i], count[i], repaired[i]) = (1, node.prim_count as usize, 1);
            continue;
        }
        let (l, r) = (node.first_index as usize, node.first_index as usize + 1);
        height[i] = 1 + height[l].max(height[r]);
        count[i] = count[l] + count[r];
        let kept = 1 + repaired[l].max(repaired[r]);
        // Above a rebuilt subtree, a node whose height comes from that subtree and exceeds what a
        // rebuild of this node would take is the rest of the same chain: rebuild it with it.
        let chain_above_rebuilt = [l, r].iter().any(|&c| {
            rebuild[c] && 1 + repaired[c] > ideal_height(count[i], leaf_size) + REBUILT_EXTRA_LEVELS
        });
        if rebuild_degenerate
            && (chain_above_rebuilt || kept > degenerate_above(count[i], leaf_size))
        {
            rebuild[i] = true;
            repaired[i] = ideal_height(count[i], leaf_size) + REBUILT_EXTRA_LEVELS;
        } else {
            repaired[i] = kept;
        }
    }

    let mut out = Tree {
        nodes: vec![GpuBvhNode::default()],
        leaf_references: Vec::with_capacity(tree.leaf_references.len()),
    };
    let mut report = DepthRepair {
        depth_before: height[0],
        ..Default::default()
    };
    let mut scratch = Vec::new();
    // (source node, output slot, levels left including this one)
    let mut work = vec![(0usize, 0usize, max_depth)];
    while let Some((i, slot, levels)) = work.pop() {
        let node = nodes[i];
        if rebuild[i] || repaired[i] > levels {
            scratch.clear();
            collect_references(tree, i, &mut scratch);
            report.rebuilt_subtrees += 1;
            report.rebuilt_references += scratch.len() as u32;
            let height =
                (ideal_height(scratch.len(), leaf_size) + REBUILT_EXTRA_LEVELS).min(levels);
            build_into(&mut out, slot, &mut scratch, refs, height, leaf_size);
        } else if node.prim_count > 0 {
            let first = out.leaf_references.len() as u32;
            let range = node.first_index as usize..(node.first_index + node.prim_count) as usize;
            out.leaf_references
                .extend_from_slice(&tree.leaf_references[range]);
            out.nodes[slot] = GpuBvhNode {
                first_index: first,
                ..node
            };
        } else {
            let children = out.nodes.len();
            out.nodes.push(GpuBvhNode::default());
            out.nodes.push(GpuBvhNode::default());
            out.nodes[slot] = GpuBvhNode {
                first_index: children as u32,
                ..node
            };
            work.push((node.first_index as usize, children, levels - 1));
            work.push((node.first_index as usize + 1, children + 1, levels - 1));
        }
    }
    (out, report)
}

fn collect_references(tree: &Tree, root: usize, into: &mut Vec<u32>) {
    let mut stack = vec![root];
    while let Some(i) = stack.pop() {
        let node = &tree.nodes[i];
        if node.prim_count > 0 {
            let range = node.first_index as usize..(node.first_index + node.prim_count) as usize;
            into.extend_from_slice(&tree.leaf_references[range]);
        } else {
            stack.push(node.first_index as usize);
            stack.push(node.first_index as usize + 1);
        }
    }
}

/// Builds a tree of at most `max_height` levels (at least the ideal height) over every reference.
pub(crate) fn build_bounded(refs: &References, max_height: u32, leaf_size: usize) -> Tree {
    let mut ids: Vec<u32> = (0..refs.bounds.len() as u32).collect();
    let mut out = Tree {
        nodes: vec![GpuBvhNode::default()],
        leaf_references: Vec::with_capacity(ids.len()),
    };
    let height = max_height.max(ideal_height(ids.len(), leaf_size));
    build_into(&mut out, 0, &mut ids, refs, height, leaf_size);
    out
}

/// Bins per axis for the surface-area heuristic.
const BINS: usize = 16;
/// Cost of visiting an inner node against testing one triangle (obvhs's collapse uses 3 too).
const NODE_COST: f32 = 3.0;

/// The surface-area heuristic's cost of a tree (root at 0), as this builder weighs it: inner
/// nodes at [`NODE_COST`] triangle tests, leaves at one per triangle, each by its area over the
/// root's.
pub(crate) fn sah_cost(nodes: &[GpuBvhNode]) -> f32 {
    let area = |n: &GpuBvhNode| {
        Bounds {
            min: n.min.into(),
            max: n.max.into(),
        }
        .half_area() as f64
    };
    let cost: f64 = nodes
        .iter()
        .map(|n| match n.prim_count {
            0 => NODE_COST as f64 * area(n),
            count => count as f64 * area(n),
        })
        .sum();
    (cost / area(&nodes[0]).max(f64::MIN_POSITIVE)) as f32
}

/// Top-down binned SAH into `out.nodes[slot]`, never deeper than `max_height`, which must be at
/// least [`ideal_height`] of `ids.len()`.
fn build_into(
    out: &mut Tree,
    slot: usize,
    ids: &mut [u32],
    refs: &References,
    max_height: u32,
    leaf_size: usize,
) {
    // (output slot, range of `ids`, levels left)
    let mut work = vec![(slot, 0..ids.len(), max_height)];
    while let Some((slot, range, levels)) = work.pop() {
        let part = &mut ids[range.clone()];
        let bounds = part
            .iter()
            .fold(Bounds::EMPTY, |b, &r| b.union(refs.bounds[r as usize]));
        let n = part.len();
        let split = if levels <= 1 || n <= 1 {
            None
        } else {
            choose_split(part, refs, bounds, leaf_size, levels)
        };
        let Some(mid) = split else {
            let first = out.leaf_references.len() as u32;
            out.leaf_references.extend_from_slice(part);
            out.nodes[slot] = GpuBvhNode {
                min: bounds.min.to_array(),
                prim_count: n as u32,
                max: bounds.max.to_array(),
                first_index: first,
            };
            continue;
        };
        let children = out.nodes.len();
        out.nodes.push(GpuBvhNode::default());
        out.nodes.push(GpuBvhNode::default());
        out.nodes[slot] = GpuBvhNode {
            min: bounds.min.to_array(),
            prim_count: 0,
            max: bounds.max.to_array(),
            first_index: children as u32,
        };
        work.push((children, range.start..range.start + mid, levels - 1));
        work.push((children + 1, range.start + mid..range.end, levels - 1));
    }
}

/// Reorders `part` and returns where its right half starts, or `None` for a leaf.
fn choose_split(
    part: &mut [u32],
    refs: &References,
    bounds: Bounds,
    leaf_size: usize,
    levels: u32,
) -> Option<usize> {
    let n = part.len();
    let centroid = |r: u32| refs.bounds[r as usize].centroid();
    let centroids = part
        .iter()
        .fold(Bounds::EMPTY, |b, &r| b.with_point(centroid(r)));
    let fits = |count: usize| ideal_height(count, leaf_size) < levels;

    // The surface-area heuristic over BINS bins on each axis of the centroids' box.
    let mut best: Option<(f32, usize, usize)> = None; // (cost, axis, bins left of the split)
    let extent = centroids.extent();
    for axis in 0..3 {
        if extent[axis] <= 0.0 {
            continue;
        }
        let scale = BINS as f32 / extent[axis];
        let bin_of =
            |r: u32| (((centroid(r)[axis] - centroids.min[axis]) * scale) as usize).min(BINS - 1);
        let mut bin_bounds = [Bounds::EMPTY; BINS];
        let mut bin_count = [0usize; BINS];
        for &r in part.iter() {
            let b = bin_of(r);
            bin_bounds[b] = bin_bounds[b].union(refs.bounds[r as usize]);
            bin_count[b] += 1;
        }
        let mut right_area = [0.0f32; BINS];
        let mut acc = Bounds::EMPTY;
        for b in (1..BINS).rev() {
            acc = acc.union(bin_bounds[b]);
            right_area[b] = acc.half_area();
        }
        let (mut left, mut left_count) = (Bounds::EMPTY, 0);
        for b in 1..BINS {
            left = left.union(bin_bounds[b - 1]);
            left_count += bin_count[b - 1];
            let right_count = n - left_count;
            if left_count == 0 || right_count == 0 {
                continue;
            }
            let cost = left.half_area() * left_count as f32 + right_area[b] * right_count as f32;
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, b));
            }
        }
    }
    let parent_area = bounds.half_area();
    let leaf_cost = n as f32;
    if let Some((cost, axis, bins_left)) = best {
        let split_cost = NODE_COST + cost / parent_area.max(f32::MIN_POSITIVE);
        if n <= leaf_size && (split_cost >= leaf_cost || levels <= 1) {
            return None;
        }
        let scale = BINS as f32 / extent[axis];
        let min = centroids.min[axis];
        let mid = partition(part, |r| {
            (((centroid(r)[axis] - min) * scale) as usize).min(BINS - 1) < bins_left
        });
        if fits(mid) && fits(n - mid) {
            return Some(mid);
        }
    } else if n <= leaf_size {
        return None;
    }
    // The heuristic's split would leave a side too deep (or every centroid is the same point):
    // the object median along the widest axis halves the count, which always fits.
    let axis = centroids.largest_axis();
    let mid = n / 2;
    part.select_nth_unstable_by(mid, |&a, &b| {
        centroid(a)[axis].total_cmp(&centroid(b)[axis])
    });
    Some(mid)
}

/// Moves the ids for which `left` holds to the front; returns how many there are.
fn partition(part: &mut [u32], left: impl Fn(u32) -> bool) -> usize {
    let mut mid = 0;
    for i in 0..part.len() {
        if left(part[i]) {
            part.swap(i, mid);
            mid += 1;
        }
    }
    mid
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::Vec3;

    fn depth(tree: &Tree) -> u32 {
        let mut deepest = 0;
        let mut stack = vec![(0usize, 1u32)];
        while let Some((i, d)) = stack.pop() {
            deepest = deepest.max(d);
            let n = &tree.nodes[i];
            if n.prim_count == 0 {
                stack.push((n.first_index as usize, d + 1));
                stack.push((n.first_index as usize + 1, d + 1));
            }
        }
        deepest
    }

    fn references(bounds: Vec<Bounds>) -> References {
        References {
            triangle: (0..bounds.len() as u32).collect(),
            bounds,
        }
    }

    #[test]
    fn ideal_heights() {
        assert_eq!(ideal_height(1, 8), 1);
        assert_eq!(ideal_height(8, 8), 1);
        assert_eq!(ideal_height(9, 8), 2);
        assert_eq!(ideal_height(64, 8), 4);
        assert_eq!(ideal_height(65, 8), 5);
    }

    #[test]
    fn identical_boxes_build_a_balanced_tree() {
        let b = Bounds {
            min: Vec3::ZERO,
            max: Vec3::ONE,
        };
        let refs = references(vec![b; 10_000]);
        let tree = build_bounded(&refs, 0, 8);
        assert_eq!(depth(&tree), ideal_height(10_000, 8));
        let mut seen = tree.leaf_references.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..10_000).collect::<Vec<_>>());
    }

    #[test]
    fn a_chain_is_rebuilt_and_the_rest_is_kept() {
        // Under the root: a balanced tree over references 0..2048 (one per leaf) and a chain
        // over 2048..2348 (each chain node: one leaf and the rest of the chain).
        let (balanced, chain) = (2048usize, 300usize);
        let boxes: Vec<Bounds> = (0..balanced + chain)
            .map(|i| Bounds {
                min: Vec3::splat(i as f32),
                max: Vec3::splat(i as f32 + 1.0),
            })
            .collect();
        let refs = references(boxes.clone());
        let leaf = |r: usize| GpuBvhNode {
            min: boxes[r].min.to_array(),
            prim_count: 1,
            max: boxes[r].max.to_array(),
            first_index: r as u32,
        };
        let inner = |first: usize| GpuBvhNode {
            first_index: first as u32,
            ..Default::default()
        };
        let mut nodes = vec![inner(1), GpuBvhNode::default(), GpuBvhNode::default()];
        // The balanced side, breadth-first into slot 1.
        let mut queue = std::collections::VecDeque::from([(1usize, 0usize, balanced)]);
        while let Some((slot, start, end)) = queue.pop_front() {
            if end - start == 1 {
                nodes[slot] = leaf(start);
                continue;
            }
            let first = nodes.len();
            nodes.extend([GpuBvhNode::default(); 2]);
            nodes[slot] = inner(first);
            let mid = (start + end) / 2;
            queue.push_back((first, start, mid));
            queue.push_back((first + 1, mid, end));
        }
        let balanced_nodes = nodes.len() - 2;
        // The chain, into slot 2.
        let mut current = 2;
        for k in balanced..balanced + chain - 1 {
            let first = nodes.len();
            nodes[current] = inner(first);
            nodes.push(leaf(k));
            nodes.push(if k + 2 == balanced + chain {
                leaf(k + 1)
            } else {
                GpuBvhNode::default()
            });
            current = first + 1;
        }
        let tree = Tree {
            nodes,
            leaf_references: (0..(balanced + chain) as u32).collect(),
        };
        let (fixed, report) = bound_depth(&tree, &refs, 64, 8, true);
        assert!(report.depth_before > 64, "{report:?}");
        assert_eq!(report.rebuilt_subtrees, 1, "{report:?}");
        assert_eq!(report.rebuilt_references, chain as u32, "{report:?}");
        assert!(
            depth(&fixed)
                <= 1 + ideal_height(balanced, 1).max(ideal_height(chain, 8) + REBUILT_EXTRA_LEVELS)
        );
        let mut seen = fixed.leaf_references.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..(balanced + chain) as u32).collect::<Vec<_>>());
        // The balanced side is copied as it was: same node count, same depth.
        let mut stack = vec![1usize];
        let mut copied = 0;
        while let Some(i) = stack.pop() {
            copied += 1;
            if fixed.nodes[i].prim_count == 0 {
                stack.extend([
                    fixed.nodes[i].first_index as usize,
                    fixed.nodes[i].first_index as usize + 1,
                ]);
            }
        }
        assert_eq!(copied, balanced_nodes);
    }
}
