//! World-space triangles with normals and materials: what gathering produces and BVH building reads.

use bevy::math::{Vec2, Vec3};

use super::layout::GpuMaterial;

/// A scene's triangles in world space, flat arrays indexed by triangle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneGeometry {
    /// Vertices of each triangle.
    pub positions: Vec<[Vec3; 3]>,
    /// Unit normal at each vertex (the geometric normal where the mesh has none).
    pub normals: Vec<[Vec3; 3]>,
    /// Texture coordinates (the mesh's `UV_0`) at each vertex; 0 where the mesh has none.
    pub uvs: Vec<[Vec2; 3]>,
    /// Index into `materials` for each triangle.
    pub triangle_materials: Vec<u32>,
    /// Materials the triangles refer to.
    pub materials: Vec<GpuMaterial>,
}

impl SceneGeometry {
    /// Triangles with geometric normals and the default material, e.g. for the ray-query API.
    pub fn from_triangles(triangles: &[[Vec3; 3]]) -> Self {
        let mut geometry = Self {
            materials: vec![GpuMaterial::default()],
            ..Default::default()
        };
        for &tri in triangles {
            let n = geometric_normal(tri);
            geometry.push(tri, [n; 3], [Vec2::ZERO; 3], 0);
        }
        geometry
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.positions.len()
    }

    /// A 64-bit hash of every triangle, normal and material, to tell whether a new gather
    /// changed anything. Hashes 32-bit words (about 1 ns each): far cheaper than the gather.
    pub fn fingerprint(&self) -> u64 {
        let words = bytemuck::cast_slice::<_, u32>(&self.positions)
            .iter()
            .chain(bytemuck::cast_slice::<_, u32>(&self.normals))
            .chain(bytemuck::cast_slice::<_, u32>(&self.uvs))
            .chain(&self.triangle_materials)
            .chain(bytemuck::cast_slice::<_, u32>(&self.materials));
        // FNV-1a over words; the final mix spreads the last words' bits.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for &w in words {
            h = (h ^ w as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
        (h ^ (h >> 29)).wrapping_mul(0xbf58_476d_1ce4_e5b9) ^ (self.positions.len() as u64)
    }

    /// Appends one triangle.
    pub fn push(
        &mut self,
        positions: [Vec3; 3],
        normals: [Vec3; 3],
        uvs: [Vec2; 3],
        material: u32,
    ) {
        self.positions.push(positions);
        self.normals.push(normals);
        self.uvs.push(uvs);
        self.triangle_materials.push(material);
    }
}

/// Unit normal of the triangle's plane (counter-clockwise front), or +Z for a degenerate one.
pub fn geometric_normal([a, b, c]: [Vec3; 3]) -> Vec3 {
    (b - a).cross(c - a).normalize_or(Vec3::Z)
}

/// Why a triangle cannot take part in tracing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Untraceable {
    /// A vertex has a NaN or infinite coordinate.
    NonFinite,
    /// Zero area (repeated or collinear vertices, or collapsed by rounding): no ray can hit it,
    /// and many of them at one point make BVH builders produce degenerate, very deep trees.
    ZeroArea,
}

/// Whether a triangle can be hit, and if not why (the one check gathering and BVH building share).
pub fn untraceable([a, b, c]: [Vec3; 3]) -> Option<Untraceable> {
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return Some(Untraceable::NonFinite);
    }
    let area2 = (b - a).cross(c - a).length();
    (!(area2 > 0.0 && area2.is_finite())).then_some(Untraceable::ZeroArea)
}
