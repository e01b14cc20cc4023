//! The scene as the GPU reads it: `#[repr(C)]` structs whose layouts `shaders/scene/traversal.wgsl`
//! declares field for field (sizes tested below).

use bytemuck::{Pod, Zeroable};

/// One node of the binary BVH as the GPU reads it (32 bytes).
///
/// An inner node (`prim_count == 0`) has its two children at `first_index` and `first_index + 1`;
/// a leaf holds `prim_count` triangles starting at `first_index` in [`super::bvh::Blas::triangles`]
/// (a TLAS leaf: the one instance `first_index`). Indices are relative to the BLAS.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuBvhNode {
    /// Lower corner of the node's bounding box.
    pub min: [f32; 3],
    /// Number of triangles in a leaf; 0 for an inner node.
    pub prim_count: u32,
    /// Upper corner of the node's bounding box.
    pub max: [f32; 3],
    /// First child (inner node) or first triangle (leaf).
    pub first_index: u32,
}

/// An instance as the GPU reads it (112 bytes): where a BLAS is placed and where its data starts.
/// Transforms are the rows of 3×4 affine matrices: `p' = (row · (p, 1))` per coordinate.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuInstance {
    /// Object space → world space.
    pub world_from_object: [[f32; 4]; 3],
    /// World space → object space (rays are transformed by it).
    pub object_from_world: [[f32; 4]; 3],
    /// The BLAS's root in the node buffer; its nodes' child indices are relative to it.
    pub node_base: u32,
    /// The BLAS's first triangle in the triangle buffers; its leaves' indices are relative to it.
    pub triangle_base: u32,
    /// Added to the material index of each triangle.
    pub material_base: u32,
    /// Unused: pads the record to 16-byte rows.
    pub padding: u32,
}

/// Rows of 16 bytes of the header, an instance and a material in the scene's tables buffer (its
/// layout: [`crate::scene::gpu`]).
pub(crate) const HEADER_ROWS: usize = 1;
pub(crate) const INSTANCE_ROWS: usize = 7;
pub(crate) const MATERIAL_ROWS: usize = 2;

/// Bytes of the tables buffer of a scene with `instances` instances and `materials` materials.
pub fn tables_bytes(instances: usize, materials: usize) -> u64 {
    16 * (HEADER_ROWS + INSTANCE_ROWS * instances + MATERIAL_ROWS * materials) as u64
}

/// The rows of a 3×4 affine matrix, as [`GpuInstance`] stores them.
pub fn affine_rows(m: &bevy::math::Affine3A) -> [[f32; 4]; 3] {
    let (x, y, z, t) = (
        m.matrix3.x_axis,
        m.matrix3.y_axis,
        m.matrix3.z_axis,
        m.translation,
    );
    [
        [x.x, y.x, z.x, t.x],
        [x.y, y.y, z.y, t.y],
        [x.z, y.z, z.z, t.z],
    ]
}

/// A triangle's three vertices in its BLAS's space, tightly packed (36 bytes): the ray/triangle test needs
/// nothing else, and shading data lives in [`GpuTriangleShading`] so traversal reads less memory.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTriangle {
    /// Vertices `a`, `b`, `c`, in the BLAS's space.
    pub vertices: [[f32; 3]; 3],
}

/// What shading needs of a triangle once it is hit (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTriangleShading {
    /// Per-vertex normals in the BLAS's space, octahedral-encoded as two snorm16 (WGSL
    /// `unpack2x16snorm`).
    pub normals: [u32; 3],
    /// Index into [`super::bvh::SceneBvh::materials`], relative to the instance's material base.
    pub material: u32,
}

/// A material as hit shading reads it (32 bytes). Alpha is not kept: the scene is traced opaque.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    /// Linear base colour (RGB), with the mean of its texture folded in.
    pub base_color: [f32; 3],
    /// Metallic factor: metals have no diffuse response.
    pub metallic: f32,
    /// Emitted radiance as Bevy's `StandardMaterial::emissive` gives it (linear RGB, nits).
    pub emissive: [f32; 3],
    /// Bevy's `emissive_exposure_weight`: how much the camera's exposure applies to `emissive`.
    pub emissive_exposure_weight: f32,
}

impl Default for GpuMaterial {
    /// White, dielectric, not emissive: what an untextured default `StandardMaterial` is.
    fn default() -> Self {
        Self {
            base_color: [1.0; 3],
            metallic: 0.0,
            emissive: [0.0; 3],
            emissive_exposure_weight: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gpu_structs_have_the_sizes_wgsl_expects() {
        assert_eq!(size_of::<GpuBvhNode>(), 32);
        assert_eq!(size_of::<GpuTriangle>(), 36);
        assert_eq!(size_of::<GpuTriangleShading>(), 16);
        assert_eq!(size_of::<GpuMaterial>(), 32);
        assert_eq!(size_of::<GpuInstance>(), 112);
    }
}
