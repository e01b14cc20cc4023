//! Refitting a BLAS to moved vertices: the tree's topology kept, its boxes recomputed bottom-up.
//!
//! What animated meshes need each frame ([`crate::scene::deform`]): a refit costs a pass over
//! the triangles and the nodes, a small fraction of a build, but its boxes were chosen for the
//! pose the tree was built in, so its quality decays as the mesh moves away from that pose.
//! [`Blas::sah_cost`] measures it; the caller rebuilds when it has grown too far.

use bevy::math::Vec3;

use super::{Blas, GpuBvhNode, bounded, decode_normal, encode_normal};
use crate::scene::{geometry::SceneGeometry, layout::GpuTriangle};

impl Blas {
    /// This BLAS with its triangles moved to `geometry`'s positions and normals, and its boxes
    /// refit to them: `geometry` must have the triangles the BLAS was built from, in the same
    /// order ([`Blas::source_triangle`] indexes it), only moved. Texture coordinates and
    /// materials stay.
    ///
    /// A split sliver's leaves each bound its whole triangle after a refit (a build clips each
    /// piece's box): traversal stays exact, the boxes are only looser. The same conservative
    /// box test and watertight triangle test run on the refit tree as on a built one.
    pub fn refit(&self, geometry: &SceneGeometry) -> Blas {
        let mut blas = self.clone();
        blas.refit_with(|source| {
            let s = source as usize;
            (
                geometry.positions[s],
                geometry.normals[s].map(encode_normal),
            )
        });
        blas
    }

    /// Refits the BLAS to the triangles `triangle` gives for each source triangle index: its
    /// vertices and encoded normals ([`encode_normal`]) in the mesh's space. What posed meshes
    /// use ([`crate::scene::deform`]), reading their vertices without a per-triangle copy.
    pub fn refit_with(&mut self, triangle: impl Fn(u32) -> ([Vec3; 3], [u32; 3])) {
        // An oriented part's triangles are stored turned into its frame.
        let frame = self.object_from_blas.transpose();
        let turned = frame != bevy::math::Mat3::IDENTITY;
        for ((stored, shading), &source) in self
            .triangles
            .iter_mut()
            .zip(&mut self.shading)
            .zip(&self.source_triangle)
        {
            if source == u32::MAX {
                // A placeholder (the empty BLAS's, or room kept for a rebuild).
                continue;
            }
            let (mut positions, mut normals) = triangle(source);
            if turned {
                positions = positions.map(|v| frame * v);
                normals = normals.map(|n| encode_normal(frame * decode_normal(n)));
            }
            *stored = GpuTriangle {
                vertices: positions.map(|v| v.to_array()),
            };
            shading.normals = normals;
        }
        refit_node(&mut self.nodes, 0, &self.triangles);
    }

    /// The tree's cost by the surface-area heuristic, per unit of the root's area: the expected
    /// number of node and triangle tests of a ray that enters the root. A refit tree's cost
    /// over its last build's is how far its quality has decayed.
    pub fn sah_cost(&self) -> f32 {
        bounded::sah_cost(&self.nodes)
    }
}

/// Sets node `i`'s box (and its subtree's) to bound its triangles; returns it. Recursion depth
/// is the tree's, at most [`super::MAX_DEPTH`].
fn refit_node(nodes: &mut [GpuBvhNode], i: usize, triangles: &[GpuTriangle]) -> (Vec3, Vec3) {
    let node = nodes[i];
    let (min, max) = if node.prim_count == 0 {
        let first = node.first_index as usize;
        let (a_min, a_max) = refit_node(nodes, first, triangles);
        let (b_min, b_max) = refit_node(nodes, first + 1, triangles);
        (a_min.min(b_min), a_max.max(b_max))
    } else {
        let first = node.first_index as usize;
        triangles[first..first + node.prim_count as usize]
            .iter()
            .flat_map(|t| t.vertices)
            .map(Vec3::from)
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    nodes[i].min = min.to_array();
    nodes[i].max = max.to_array();
    (min, max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::Affine3A;

    /// A grid of quads in the plane z = 0.
    fn grid(n: u32) -> SceneGeometry {
        let mut triangles = Vec::new();
        for y in 0..n {
            for x in 0..n {
                let p = |dx: u32, dy: u32| Vec3::new((x + dx) as f32, (y + dy) as f32, 0.0);
                triangles.push([p(0, 0), p(1, 0), p(1, 1)]);
                triangles.push([p(0, 0), p(1, 1), p(0, 1)]);
            }
        }
        SceneGeometry::from_triangles(&triangles)
    }

    fn moved(geometry: &SceneGeometry, f: impl Fn(Vec3) -> Vec3) -> SceneGeometry {
        let triangles: Vec<[Vec3; 3]> = geometry.positions.iter().map(|t| t.map(&f)).collect();
        SceneGeometry::from_triangles(&triangles)
    }

    #[test]
    fn a_refit_bounds_every_triangle_and_costs_a_rigid_move_nothing() {
        let geometry = grid(16);
        let blas = Blas::build(&geometry).unwrap();
        let shift = Affine3A::from_translation(Vec3::new(3.0, -2.0, 5.0));
        let refit = blas.refit(&moved(&geometry, |v| shift.transform_point3(v)));
        // Moved rigidly: every box moved with it, so the cost is the same.
        assert!((refit.sah_cost() - blas.sah_cost()).abs() < 1e-3 * blas.sah_cost());
        // Bent: every leaf still bounds its triangles and every parent its children.
        let bent = refit.refit(&moved(&geometry, |v| {
            Vec3::new(v.x, v.y, (v.x * 0.4).sin() * 3.0)
        }));
        let inside = |n: &GpuBvhNode, v: Vec3| {
            v.cmpge(Vec3::from(n.min)).all() && v.cmple(Vec3::from(n.max)).all()
        };
        for n in &bent.nodes {
            if n.prim_count == 0 {
                for c in [
                    &bent.nodes[n.first_index as usize],
                    &bent.nodes[n.first_index as usize + 1],
                ] {
                    assert!(inside(n, c.min.into()) && inside(n, c.max.into()));
                }
            } else {
                let first = n.first_index as usize;
                for t in &bent.triangles[first..first + n.prim_count as usize] {
                    assert!(t.vertices.iter().all(|&v| inside(n, v.into())));
                }
            }
        }
        // (Rays against refit trees: tests/deform.rs, on the CPU and the GPU.)
    }
}
