//! Skinned and morph-target meshes as Bevy draws them: their vertices posed on the CPU each frame
//! they move, the same way Bevy's vertex shader poses them, for their BLAS to be refit.
//!
//! Bevy (`bevy_pbr`'s `mesh.wgsl`, `skinning.wgsl`, `morph.wgsl`) adds each morph target's
//! displacement × its weight to the vertex position and normal first, then skins: the vertex's
//! four joint matrices (joint `GlobalTransform` × inverse bind pose) weighted by its four joint
//! weights, as they are (not renormalised), give world space; normals take the inverse transpose
//! of that matrix's 3×3 part. A skinned mesh's own transform is not used; a morphed mesh without
//! a skin stays in its own space, placed by its transform. [`DeformSource::pose_vertices`] does
//! the same arithmetic in the same order.
//!
//! Why on the CPU: the BLAS is built and refit there (as every BVH here: obvhs builds on the
//! CPU, CPU and GPU traversal read the same tree), and the posed positions are what the refit
//! reads. Posing costs a pass over the vertices, under a millisecond for a 25k-vertex character
//! (`benches/deform.rs`), and runs only in frames where the pose changed.

use bevy::{
    math::{Affine3A, Mat3A, Vec2, Vec3, Vec3A},
    mesh::{Mesh, VertexAttributeValues, morph::MorphAttributes},
};

use super::{
    bvh::{
        Blas, BvhBuildError, BvhBuildSettings, GpuBvhNode, GpuTriangle, GpuTriangleShading,
        SliverSplitting, decode_normal, encode_normal,
    },
    gather::{GatherCounts, GatherError, for_each_triangle, triangle_list_positions},
    geometry::{SceneGeometry, Untraceable, geometric_normal, untraceable},
    layout::GpuMaterial,
};

/// What posing a mesh needs of it, read once per mesh asset: its vertices in the bind pose,
/// joint indices and weights, morph displacements, and the triangles GI traces.
#[derive(Clone, Debug, Default)]
pub struct DeformSource {
    /// Vertex positions as authored (the bind pose, no morph weights).
    positions: Vec<Vec3>,
    /// Vertex normals as authored, if the mesh has them.
    normals: Option<Vec<Vec3>>,
    /// Each vertex's four joints and weights, if the mesh is skinned.
    skin: Option<VertexSkin>,
    /// Morph displacements, target-major (`target × vertices + vertex`), as Bevy stores them.
    morph: Vec<MorphAttributes>,
    /// Number of morph targets.
    morph_targets: usize,
    /// The traced triangles' vertex indices: those in range and traceable in the bind pose. Their
    /// order is the order of the posed geometry's triangles, which a BLAS's `source_triangle`
    /// indexes; a refit keeps it.
    triangles: Vec<[u32; 3]>,
    /// Their texture coordinates (fixed: posing moves vertices only).
    uvs: Vec<[Vec2; 3]>,
    /// The triangles left out, by reason (counted in the scene's stats like a static mesh's).
    counts: GatherCounts,
}

/// Each vertex's four joint indices and their weights.
type VertexSkin = (Vec<[u16; 4]>, Vec<[f32; 4]>);

/// A mesh entity's pose: its joint matrices and morph weights this frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Pose {
    /// Per joint of the skin: the joint's `GlobalTransform` × its inverse bind pose (empty when
    /// the entity is not skinned).
    pub joints: Vec<Affine3A>,
    /// Per morph target, its weight (empty when it has none).
    pub weights: Vec<f32>,
}

impl DeformSource {
    /// Reads `mesh`'s vertices, skin and morph targets; the counts say which triangles were
    /// left out (as [`super::gather::gather_mesh`] says them for a static mesh).
    pub fn from_mesh(mesh: &Mesh) -> Result<(Self, GatherCounts), GatherError> {
        let positions: Vec<Vec3> = triangle_list_positions(mesh)?
            .iter()
            .map(|&p| Vec3::from(p))
            .collect();
        let n = positions.len();
        let normals = match mesh.try_attribute_option(Mesh::ATTRIBUTE_NORMAL)? {
            Some(VertexAttributeValues::Float32x3(v)) if v.len() == n => {
                Some(v.iter().map(|&v| Vec3::from(v)).collect())
            }
            _ => None,
        };
        let joints = match mesh.try_attribute_option(Mesh::ATTRIBUTE_JOINT_INDEX)? {
            Some(VertexAttributeValues::Uint16x4(v)) if v.len() == n => Some(v.clone()),
            _ => None,
        };
        let weights = match mesh.try_attribute_option(Mesh::ATTRIBUTE_JOINT_WEIGHT)? {
            Some(VertexAttributeValues::Float32x4(v)) if v.len() == n => Some(v.clone()),
            _ => None,
        };
        let morph = mesh.try_morph_targets().cloned().unwrap_or_default();
        let morph_targets = morph.len().checked_div(n).unwrap_or(0);
        let uv_attribute = match mesh.try_attribute_option(Mesh::ATTRIBUTE_UV_0)? {
            Some(VertexAttributeValues::Float32x2(uv)) if uv.len() == n => Some(uv),
            _ => None,
        };
        let mut source = Self {
            positions,
            normals,
            skin: joints.zip(weights),
            morph,
            morph_targets,
            ..Default::default()
        };
        let mut counts = GatherCounts::default();
        let add = |i: [usize; 3]| {
            if i.iter().any(|&i| i >= n) {
                counts.bad_index += 1;
                return;
            }
            match untraceable(i.map(|i| source.positions[i])) {
                Some(Untraceable::NonFinite) => return counts.non_finite += 1,
                Some(Untraceable::ZeroArea) => return counts.degenerate += 1,
                None => {}
            }
            source.triangles.push(i.map(|i| i as u32));
            source.uvs.push(match uv_attribute {
                Some(uv) => i.map(|i| {
                    let v = Vec2::from(uv[i]);
                    if v.is_finite() { v } else { Vec2::ZERO }
                }),
                None => [Vec2::ZERO; 3],
            });
            counts.added += 1;
        };
        for_each_triangle(mesh, n, add)?;
        source.counts = counts;
        Ok((source, counts))
    }

    /// Whether the mesh has joint indices and weights (a `SkinnedMesh` without them is drawn
    /// as authored, and traced so).
    pub fn skinned(&self) -> bool {
        self.skin.is_some()
    }

    /// Number of morph targets the mesh has.
    pub fn morph_targets(&self) -> usize {
        self.morph_targets
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// The triangles added and those left out, by reason.
    pub fn counts(&self) -> GatherCounts {
        self.counts
    }

    /// Number of traced triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// The vertices posed by `pose` into `out`: in world space when the mesh is skinned and
    /// `pose` has joints, else in the mesh's own space. Returns the number of vertices whose
    /// posed position is not finite (a joint matrix or weight with NaN): their triangles
    /// collapse to a point no ray hits.
    pub fn pose_vertices(&self, pose: &Pose, out: &mut PosedVertices) -> usize {
        let n = self.positions.len();
        out.positions.clear();
        out.positions.extend_from_slice(&self.positions);
        let mut normals = self.normals.clone();
        // Morph targets first, as Bevy's vertex shader applies them; a weight of 0 is skipped
        // there too.
        for (target, &weight) in pose.weights.iter().enumerate().take(self.morph_targets) {
            if weight == 0.0 {
                continue;
            }
            let deltas = &self.morph[target * n..(target + 1) * n];
            for (p, d) in out.positions.iter_mut().zip(deltas) {
                *p += weight * d.position;
            }
            if let Some(normals) = normals.as_mut() {
                for (v, d) in normals.iter_mut().zip(deltas) {
                    *v += weight * d.normal;
                }
            }
        }
        if let Some((joints, weights)) = self.skin.as_ref().filter(|_| !pose.joints.is_empty()) {
            for (v, (joint, weight)) in joints.iter().zip(weights).enumerate() {
                // Σ weight × joint matrix, as `skin_model`; a joint index past the skin's joints
                // contributes nothing.
                let mut m3 = Mat3A::ZERO;
                let mut t = Vec3A::ZERO;
                for (&j, &w) in joint.iter().zip(weight) {
                    if let Some(m) = pose.joints.get(j as usize) {
                        m3 += m.matrix3 * w;
                        t += m.translation * w;
                    }
                }
                let p = m3 * Vec3A::from(out.positions[v]) + t;
                out.positions[v] = p.into();
                if let Some(normals) = normals.as_mut() {
                    // `skin_normals`: the inverse transpose of the skin's 3×3 part (its scale
                    // does not matter: the normal is normalised).
                    let cofactor = Mat3A::from_cols(
                        m3.y_axis.cross(m3.z_axis),
                        m3.z_axis.cross(m3.x_axis),
                        m3.x_axis.cross(m3.y_axis),
                    );
                    let sign = m3.x_axis.dot(cofactor.x_axis).signum();
                    normals[v] = Vec3::from(cofactor * Vec3A::from(normals[v]) * sign);
                }
            }
        }
        out.normals.clear();
        if let Some(normals) = normals {
            // A zero or NaN normal falls back to the face's (`u32::MAX` marks it).
            out.normals
                .extend(normals.iter().map(|n| match n.try_normalize() {
                    Some(n) => encode_normal(n),
                    None => u32::MAX,
                }));
        }
        out.non_finite = out.positions.iter().filter(|p| !p.is_finite()).count();
        out.non_finite
    }

    /// Triangle `t`'s posed vertices and encoded normals: a triangle with a vertex not finite
    /// collapsed to a point (no ray hits it, its box stays finite); the face normal where a
    /// vertex has none.
    fn posed_triangle(&self, t: usize, posed: &PosedVertices) -> ([Vec3; 3], [u32; 3]) {
        let tri = self.triangles[t];
        let mut p = tri.map(|i| posed.positions[i as usize]);
        if posed.non_finite > 0 && !p.iter().all(|v| v.is_finite()) {
            let point = p
                .iter()
                .copied()
                .find(|v| v.is_finite())
                .unwrap_or(Vec3::ZERO);
            p = [point; 3];
        }
        let face = || encode_normal(geometric_normal(p));
        let normals = if posed.normals.is_empty() {
            [face(); 3]
        } else {
            tri.map(|i| match posed.normals[i as usize] {
                u32::MAX => face(),
                n => n,
            })
        };
        (p, normals)
    }

    /// The posed triangles as geometry to build a BVH of, into `out` (cleared first), with
    /// material 0, in the order a BLAS's `source_triangle` indexes.
    pub fn geometry(&self, posed: &PosedVertices, out: &mut SceneGeometry) {
        out.positions.clear();
        out.normals.clear();
        out.uvs.clear();
        out.triangle_materials.clear();
        if out.materials.is_empty() {
            out.materials.push(GpuMaterial::default());
        }
        for (t, uvs) in self.uvs.iter().enumerate() {
            let (p, normals) = self.posed_triangle(t, posed);
            out.push(p, normals.map(decode_normal), *uvs, 0);
        }
    }

    /// `blas` (built from this mesh's [`Self::geometry`]) refit to `posed`.
    pub fn refit(&self, blas: &Blas, posed: &PosedVertices) -> Blas {
        let mut refit = blas.clone();
        refit.refit_with(|t| self.posed_triangle(t as usize, posed));
        refit
    }

    /// The sizes every BLAS of this mesh is padded to ([`Self::build`]): a tree over `n`
    /// triangles without split slivers has at most `2n - 1` nodes and `n` leaf entries. Fixed
    /// sizes let the GPU take a rebuild into the same place as a refit.
    pub fn blas_capacity(&self) -> (usize, usize) {
        let n = self.triangles.len().max(1);
        (2 * n - 1, n)
    }

    /// Builds the BLAS of the posed `geometry` ([`Self::geometry`]): without split slivers (a
    /// posed mesh's triangles stay one leaf entry each), padded to `capacity`
    /// ([`Self::blas_capacity`]) with nodes and entries nothing refers to.
    pub fn build(
        geometry: &SceneGeometry,
        capacity: (usize, usize),
    ) -> Result<Blas, BvhBuildError> {
        Ok(pad(
            Blas::build_with(geometry, Self::build_settings())?,
            capacity,
        ))
    }

    /// How posed meshes' BLASes are built: the defaults without sliver splitting.
    pub fn build_settings() -> BvhBuildSettings {
        BvhBuildSettings {
            slivers: SliverSplitting::OFF,
            ..Default::default()
        }
    }
}

/// A pose's vertices: positions and encoded normals ([`encode_normal`]; `u32::MAX` where the
/// posed normal is zero or not finite; empty when the mesh has none).
#[derive(Clone, Debug, Default)]
pub struct PosedVertices {
    /// Posed positions, one per vertex.
    pub positions: Vec<Vec3>,
    /// Posed normals, encoded.
    pub normals: Vec<u32>,
    /// How many positions are not finite.
    pub non_finite: usize,
}

/// `blas` with room to `capacity` (nodes, leaf entries): nodes and entries no leaf refers to.
pub(crate) fn pad(mut blas: Blas, (nodes, entries): (usize, usize)) -> Blas {
    if blas.nodes.len() < nodes {
        blas.nodes.resize(nodes, GpuBvhNode::default());
    }
    if blas.triangles.len() < entries {
        blas.triangles.resize(entries, GpuTriangle::default());
        blas.shading.resize(entries, GpuTriangleShading::default());
        blas.source_triangle.resize(entries, u32::MAX);
        blas.primary.resize(entries, false);
    }
    blas
}
