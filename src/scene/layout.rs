//! The scene as the GPU reads it: `#[repr(C)]` structs whose layouts `shaders/scene/traversal.wgsl`
//! declares field for field (sizes tested below).

use bytemuck::{Pod, Zeroable};

/// One node of the binary BVH as the GPU reads it (32 bytes).
///
/// An inner node (`prim_count == 0`) has its two children at `first_index` and `first_index + 1`;
/// a leaf holds `prim_count` triangles starting at `first_index` in [`super::SceneBvh::triangles`].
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

/// A triangle's three world-space vertices, tightly packed (36 bytes): the ray/triangle test needs
/// nothing else, and shading data lives in [`GpuTriangleShading`] so traversal reads less memory.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTriangle {
    /// Vertices `a`, `b`, `c`, in world space.
    pub vertices: [[f32; 3]; 3],
}

/// What shading needs of a triangle once it is hit (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTriangleShading {
    /// Per-vertex world normals, octahedral-encoded as two snorm16 (WGSL `unpack2x16snorm`).
    pub normals: [u32; 3],
    /// Index into [`super::SceneBvh::materials`].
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
    }
}
