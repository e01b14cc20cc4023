//! Bevy meshes → world-space triangles. Pure functions on `Mesh` data, unit-tested without an `App`.

use bevy::{
    math::{Affine3A, Vec2, Vec3},
    mesh::{Indices, Mesh, MeshAccessError, PrimitiveTopology, VertexAttributeValues},
};

use super::geometry::{SceneGeometry, Untraceable, geometric_normal, untraceable};

/// Triangles one mesh contributed and those it lost, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GatherCounts {
    /// Triangles added to the scene.
    pub added: usize,
    /// Triangles dropped because a vertex had a NaN or infinite coordinate (after transforming).
    pub non_finite: usize,
    /// Triangles dropped because they have zero area.
    pub degenerate: usize,
    /// Triangles dropped because an index pointed past the vertex buffer.
    pub bad_index: usize,
    /// Triangles kept whose authored vertex normals all point against their winding's face
    /// normal (counter-clockwise in front, as glTF and Bevy take it). Bevy's default back-face
    /// culling then leaves them out of the image seen from the side their normals face, while
    /// rays hit both sides: the traced light and the image disagree there (a sheet the camera
    /// does not see shades what is behind it).
    pub wound_against_normals: usize,
}

impl GatherCounts {
    /// All dropped triangles.
    pub fn dropped(&self) -> usize {
        self.non_finite + self.degenerate + self.bad_index
    }
}

impl std::ops::AddAssign for GatherCounts {
    fn add_assign(&mut self, o: Self) {
        self.added += o.added;
        self.non_finite += o.non_finite;
        self.degenerate += o.degenerate;
        self.bad_index += o.bad_index;
        self.wound_against_normals += o.wound_against_normals;
    }
}

/// Why a whole mesh was skipped.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum GatherError {
    /// Not a triangle list (lines, points, strips): nothing for a ray to hit.
    NotTriangles(PrimitiveTopology),
    /// The mesh has no `Float32x3` position attribute.
    NoPositions,
    /// The mesh's vertex data lives only in the render world (`RenderAssetUsages::RENDER_WORLD`).
    NoCpuData,
}

impl std::fmt::Display for GatherError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotTriangles(t) => write!(f, "its topology is {t:?}, not TriangleList"),
            Self::NoPositions => write!(f, "it has no Float32x3 POSITION attribute"),
            Self::NoCpuData => write!(
                f,
                "its vertex data was moved to the GPU (RenderAssetUsages::RENDER_WORLD only); \
                 keep MAIN_WORLD usage for meshes that should take part in GI"
            ),
        }
    }
}

impl std::error::Error for GatherError {}

impl From<MeshAccessError> for GatherError {
    fn from(e: MeshAccessError) -> Self {
        match e {
            MeshAccessError::ExtractedToRenderWorld => Self::NoCpuData,
            MeshAccessError::NotFound => Self::NoPositions,
        }
    }
}

/// The positions of a triangle-list mesh whose data is on the CPU, or why it cannot be traced:
/// what gathering and copying a mesh for its BLAS both check first.
pub(crate) fn triangle_list_positions(mesh: &Mesh) -> Result<&[[f32; 3]], GatherError> {
    let topology = mesh.primitive_topology();
    if topology != PrimitiveTopology::TriangleList {
        return Err(GatherError::NotTriangles(topology));
    }
    match mesh.try_attribute_option(Mesh::ATTRIBUTE_POSITION)? {
        Some(VertexAttributeValues::Float32x3(positions)) => Ok(positions),
        _ => Err(GatherError::NoPositions),
    }
}

/// Appends `mesh`'s triangles, transformed by `transform`, to `out` with material `material`.
///
/// Each vertex is transformed once, so vertices shared by triangles stay bit-identical in world
/// space: the watertight triangle test depends on it.
pub fn gather_mesh(
    mesh: &Mesh,
    transform: &Affine3A,
    material: u32,
    out: &mut SceneGeometry,
) -> Result<GatherCounts, GatherError> {
    let positions: Vec<Vec3> = triangle_list_positions(mesh)?
        .iter()
        .map(|&p| transform.transform_point3(Vec3::from(p)))
        .collect();

    // Normals transform by the inverse transpose; mirroring transforms flip the winding.
    let normal_matrix = transform.matrix3.inverse().transpose();
    let mirrored = transform.matrix3.determinant() < 0.0;
    let normals: Option<Vec<Vec3>> = match mesh.try_attribute_option(Mesh::ATTRIBUTE_NORMAL)? {
        Some(VertexAttributeValues::Float32x3(n)) if n.len() == positions.len() => Some(
            n.iter()
                .map(|&n| Vec3::from(normal_matrix * bevy::math::Vec3A::from(n)))
                .collect(),
        ),
        _ => None,
    };

    let uvs: Option<&[[f32; 2]]> = match mesh.try_attribute_option(Mesh::ATTRIBUTE_UV_0)? {
        Some(VertexAttributeValues::Float32x2(uv)) if uv.len() == positions.len() => Some(uv),
        _ => None,
    };

    let mut counts = GatherCounts::default();
    let add = |i: [usize; 3]| {
        if i.iter().any(|&i| i >= positions.len()) {
            counts.bad_index += 1;
            return;
        }
        let tri = i.map(|i| positions[i]);
        match untraceable(tri) {
            Some(Untraceable::NonFinite) => return counts.non_finite += 1,
            Some(Untraceable::ZeroArea) => return counts.degenerate += 1,
            None => {}
        }
        let mut face = geometric_normal(tri);
        if mirrored {
            face = -face;
        }
        let vertex_normals = match &normals {
            // A zero or NaN authored normal falls back to the face's.
            Some(n) => i.map(|i| n[i].try_normalize().unwrap_or(face)),
            None => [face; 3],
        };
        if vertex_normals.iter().all(|n| n.dot(face) < 0.0) {
            counts.wound_against_normals += 1;
        }
        // A NaN texture coordinate reads the texture at 0 (shading keeps the point finite).
        let vertex_uvs = match uvs {
            Some(uv) => i.map(|i| {
                let v = Vec2::from(uv[i]);
                if v.is_finite() { v } else { Vec2::ZERO }
            }),
            None => [Vec2::ZERO; 3],
        };
        out.push(tri, vertex_normals, vertex_uvs, material);
        counts.added += 1;
    };

    for_each_triangle(mesh, positions.len(), add)?;
    Ok(counts)
}

/// Calls `f` with the vertex indices of each triangle of a triangle-list mesh of `vertices`
/// vertices: its index buffer's, or three consecutive vertices each where it has none. Indices
/// are not checked against `vertices`.
pub(crate) fn for_each_triangle(
    mesh: &Mesh,
    vertices: usize,
    mut f: impl FnMut([usize; 3]),
) -> Result<(), GatherError> {
    match mesh.try_indices_option()? {
        Some(Indices::U16(idx)) => idx
            .chunks_exact(3)
            .for_each(|t| f([t[0] as usize, t[1] as usize, t[2] as usize])),
        Some(Indices::U32(idx)) => idx
            .chunks_exact(3)
            .for_each(|t| f([t[0] as usize, t[1] as usize, t[2] as usize])),
        None => (0..vertices / 3).for_each(|t| f([3 * t, 3 * t + 1, 3 * t + 2])),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::asset::RenderAssetUsages;

    fn mesh(positions: Vec<[f32; 3]>, indices: Option<Indices>) -> Mesh {
        let mut m = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::all());
        m.insert_attribute(Mesh::ATTRIBUTE_POSITION, positions);
        if let Some(i) = indices {
            m.insert_indices(i);
        }
        m
    }

    const QUAD: [[f32; 3]; 4] = [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]];

    #[test]
    fn u16_u32_and_non_indexed_meshes_give_the_same_triangles() {
        let t = Affine3A::from_translation(Vec3::new(1.0, 2.0, 3.0));
        let mut a = SceneGeometry::default();
        let mut b = SceneGeometry::default();
        let mut c = SceneGeometry::default();
        gather_mesh(
            &mesh(QUAD.to_vec(), Some(Indices::U16(vec![0, 1, 2, 0, 2, 3]))),
            &t,
            0,
            &mut a,
        )
        .unwrap();
        gather_mesh(
            &mesh(QUAD.to_vec(), Some(Indices::U32(vec![0, 1, 2, 0, 2, 3]))),
            &t,
            0,
            &mut b,
        )
        .unwrap();
        let flat = [0, 1, 2, 0, 2, 3].map(|i| QUAD[i]).to_vec();
        gather_mesh(&mesh(flat, None), &t, 0, &mut c).unwrap();
        assert_eq!(a, b);
        assert_eq!(a, c);
        assert_eq!(a.triangle_count(), 2);
        assert_eq!(a.positions[0][0], Vec3::new(1.0, 2.0, 3.0));
        // No normals in the mesh: the geometric normal, +Z for this counter-clockwise quad.
        assert_eq!(a.normals[0], [Vec3::Z; 3]);
    }

    #[test]
    fn bad_triangles_are_dropped_and_counted() {
        let positions = vec![
            [0., 0., 0.],
            [1., 0., 0.],
            [0., 1., 0.],
            [f32::NAN, 0., 0.],
            [2., 0., 0.],
            [f32::INFINITY, 1., 1.],
        ];
        // good, NaN, degenerate (repeated vertex), infinite, collinear, index out of range
        let idx = vec![0, 1, 2, 0, 3, 1, 0, 0, 1, 5, 1, 2, 0, 1, 4, 0, 1, 9];
        let mut g = SceneGeometry::default();
        let counts = gather_mesh(
            &mesh(positions, Some(Indices::U32(idx))),
            &Affine3A::IDENTITY,
            7,
            &mut g,
        )
        .unwrap();
        assert_eq!(
            counts,
            GatherCounts {
                added: 1,
                non_finite: 2,
                degenerate: 2,
                bad_index: 1,
                wound_against_normals: 0,
            }
        );
        assert_eq!(g.triangle_materials, vec![7]);
    }

    #[test]
    fn triangles_wound_against_their_normals_are_counted() {
        // One counter-clockwise triangle (face +Z) with normals +Z, one with normals −Z, one
        // clockwise (face −Z) with normals +Z: the last two are wound against their normals.
        let positions = (0..3)
            .flat_map(|z| [[0., 0., z as f32], [1., 0., z as f32], [0., 1., z as f32]])
            .collect();
        let mut m = mesh(
            positions,
            Some(Indices::U32(vec![0, 1, 2, 3, 4, 5, 6, 8, 7])),
        );
        let normals: Vec<[f32; 3]> = [[0., 0., 1.], [0., 0., -1.], [0., 0., 1.]]
            .into_iter()
            .flat_map(|n| [n; 3])
            .collect();
        m.insert_attribute(Mesh::ATTRIBUTE_NORMAL, normals);
        let mut g = SceneGeometry::default();
        let counts = gather_mesh(&m, &Affine3A::IDENTITY, 0, &mut g).unwrap();
        assert_eq!((counts.added, counts.wound_against_normals), (3, 2));
        // A mirroring transform flips winding and normals alike: still two.
        let mut g = SceneGeometry::default();
        let mirror = Affine3A::from_scale(Vec3::new(-1.0, 1.0, 1.0));
        let counts = gather_mesh(&m, &mirror, 0, &mut g).unwrap();
        assert_eq!(counts.wound_against_normals, 2);
    }

    #[test]
    fn normals_follow_non_uniform_scale_and_mirroring() {
        let mut m = mesh(QUAD.to_vec(), Some(Indices::U16(vec![0, 1, 2])));
        // A normal tilted in x/z: under a scale of 2 in x it must tilt less (inverse transpose).
        m.insert_attribute(Mesh::ATTRIBUTE_NORMAL, vec![[1.0f32, 0.0, 1.0]; 4]);
        let mut g = SceneGeometry::default();
        let scale = Affine3A::from_scale(Vec3::new(2.0, 1.0, 1.0));
        gather_mesh(&m, &scale, 0, &mut g).unwrap();
        let n = g.normals[0][0];
        assert!(
            (n - Vec3::new(0.5, 0.0, 1.0).normalize()).length() < 1e-6,
            "{n}"
        );

        let plain = mesh(QUAD.to_vec(), Some(Indices::U16(vec![0, 1, 2])));
        let mut g = SceneGeometry::default();
        gather_mesh(
            &plain,
            &Affine3A::from_scale(Vec3::new(-1.0, 1.0, 1.0)),
            0,
            &mut g,
        )
        .unwrap();
        // Mirrored in x, the quad still faces +Z.
        assert_eq!(g.normals[0][0], Vec3::Z);
    }

    #[test]
    fn non_triangle_and_gpu_only_meshes_are_refused() {
        let lines = Mesh::new(PrimitiveTopology::LineList, RenderAssetUsages::all());
        let mut g = SceneGeometry::default();
        assert_eq!(
            gather_mesh(&lines, &Affine3A::IDENTITY, 0, &mut g),
            Err(GatherError::NotTriangles(PrimitiveTopology::LineList))
        );
        let empty = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::all());
        assert_eq!(
            gather_mesh(&empty, &Affine3A::IDENTITY, 0, &mut g),
            Err(GatherError::NoPositions)
        );
        let mut gpu_only = mesh(QUAD.to_vec(), None);
        gpu_only.asset_usage = RenderAssetUsages::RENDER_WORLD;
        gpu_only.take_gpu_data().unwrap();
        assert_eq!(
            gather_mesh(&gpu_only, &Affine3A::IDENTITY, 0, &mut g),
            Err(GatherError::NoCpuData)
        );
    }
}
