//! World-space triangles with normals and materials: what gathering produces and BVH building reads.

use bevy::math::Vec3;

use super::bvh::GpuMaterial;

/// A scene's triangles in world space, flat arrays indexed by triangle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneGeometry {
    /// Vertices of each triangle.
    pub positions: Vec<[Vec3; 3]>,
    /// Unit normal at each vertex (the geometric normal where the mesh has none).
    pub normals: Vec<[Vec3; 3]>,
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
            geometry.push(tri, [n; 3], 0);
        }
        geometry
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.positions.len()
    }

    /// Appends one triangle.
    pub fn push(&mut self, positions: [Vec3; 3], normals: [Vec3; 3], material: u32) {
        self.positions.push(positions);
        self.normals.push(normals);
        self.triangle_materials.push(material);
    }
}

/// Unit normal of the triangle's plane (counter-clockwise front), or +Z for a degenerate one.
pub fn geometric_normal([a, b, c]: [Vec3; 3]) -> Vec3 {
    (b - a).cross(c - a).normalize_or(Vec3::Z)
}
