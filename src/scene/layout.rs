//! The scene as the GPU reads it: `#[repr(C)]` structs whose layouts `shaders/scene/traversal.wgsl`
//! declares field for field (sizes tested below).

use bevy::math::Vec2;
use bytemuck::{Pod, Zeroable};
use half::f16;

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
    /// 1 when a material of its triangles is alpha-masked (they are alpha-tested), else 0.
    pub masked: u32,
}

/// Rows of 16 bytes of the header, an instance and a material in the scene's tables buffer (its
/// layout: [`crate::scene::gpu`]).
pub(crate) const HEADER_ROWS: usize = 1;
pub(crate) const INSTANCE_ROWS: usize = 7;
pub(crate) const MATERIAL_ROWS: usize = 5;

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

/// What shading needs of a triangle once it is hit (32 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTriangleShading {
    /// Per-vertex normals in the BLAS's space, octahedral-encoded as two snorm16 (WGSL
    /// `unpack2x16snorm`).
    pub normals: [u32; 3],
    /// Index into [`super::bvh::SceneBvh::materials`], relative to the instance's material base.
    pub material: u32,
    /// Texture coordinates (the mesh's `UV_0`) of vertex `a`; 0 where the mesh has none.
    pub uv_a: [f32; 2],
    /// Those of `b` and `c` less `a`'s, each as two half floats (WGSL `unpack2x16float`): full
    /// precision where a texture repeats many times over a mesh, 16 bytes instead of 24.
    pub uv_deltas: [u32; 2],
}

impl GpuTriangleShading {
    /// Packs a triangle's encoded normals, its vertices' texture coordinates and its material.
    pub fn new(normals: [u32; 3], uvs: [Vec2; 3], material: u32) -> Self {
        let delta = |v: Vec2| {
            let d = v - uvs[0];
            // Half floats end at 65504: a delta beyond is clamped, a NaN one is 0.
            let h = |x: f32| {
                let x = if x.is_nan() {
                    0.0
                } else {
                    x.clamp(-65504.0, 65504.0)
                };
                f16::from_f32(x).to_bits() as u32
            };
            h(d.x) | (h(d.y) << 16)
        };
        Self {
            normals,
            material,
            uv_a: uvs[0].to_array(),
            uv_deltas: [delta(uvs[1]), delta(uvs[2])],
        }
    }

    /// Texture coordinates of the point of barycentrics `(u, v)` (the weights of `b` and `c`),
    /// as `shaders/scene/traversal.wgsl` computes them.
    pub fn uv_at(&self, barycentrics: Vec2) -> Vec2 {
        let unpack = |w: u32| {
            Vec2::new(
                f16::from_bits(w as u16).to_f32(),
                f16::from_bits((w >> 16) as u16).to_f32(),
            )
        };
        Vec2::from(self.uv_a)
            + barycentrics.x * unpack(self.uv_deltas[0])
            + barycentrics.y * unpack(self.uv_deltas[1])
    }
}

/// A texture of a material as hits read it: its layer in [`super::textures::SceneTextures`] (low
/// 16 bits; [`NO_TEXTURE`] for none) and its wrap modes along u and v (2 bits each above them).
pub type GpuTextureRef = u32;

/// The layer of a [`GpuTextureRef`] without a texture.
pub const NO_TEXTURE: u32 = 0xffff;

/// A material as hit shading reads it (80 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    /// Linear base colour (RGB): Bevy's `base_color`, times its texture's mean where the
    /// texture has no layer.
    pub base_color: [f32; 3],
    /// Metallic factor: metals have no diffuse response.
    pub metallic: f32,
    /// Emitted radiance as Bevy's `StandardMaterial::emissive` gives it (linear RGB, nits), times
    /// its texture's mean where the texture has no layer.
    pub emissive: [f32; 3],
    /// Bevy's `emissive_exposure_weight`: how much the camera's exposure applies to `emissive`.
    pub emissive_exposure_weight: f32,
    /// Bevy's `uv_transform`, its 2×2 part by columns: `uv' = m · uv + uv_offset`.
    pub uv_transform: [f32; 4],
    /// Bevy's `uv_transform`'s translation.
    pub uv_offset: [f32; 2],
    /// The base colour texture, multiplied into `base_color` at hits.
    pub base_color_texture: GpuTextureRef,
    /// The emissive texture, multiplied into `emissive` at hits.
    pub emissive_texture: GpuTextureRef,
    /// Base colour alpha (the factor's; the texture's multiplies it).
    pub alpha: f32,
    /// Rays pass through where alpha is below this: Bevy's `AlphaMode::Mask` cutoff (blended
    /// materials 0.5), 0 for opaque materials.
    pub alpha_cutoff: f32,
    /// The emissive texture's mean as a factor on `emissive`'s luminance (1 without a
    /// texture): emitters are picked by `luminance(emissive) × emissive_texture_mean`.
    pub emissive_texture_mean: f32,
    /// Unused: pads the record to 16-byte rows.
    pub padding: u32,
}

impl Default for GpuMaterial {
    /// White, dielectric, not emissive, opaque, untextured: what a default `StandardMaterial` is.
    fn default() -> Self {
        Self {
            base_color: [1.0; 3],
            metallic: 0.0,
            emissive: [0.0; 3],
            emissive_exposure_weight: 0.0,
            uv_transform: [1.0, 0.0, 0.0, 1.0],
            uv_offset: [0.0; 2],
            base_color_texture: NO_TEXTURE,
            emissive_texture: NO_TEXTURE,
            alpha: 1.0,
            alpha_cutoff: 0.0,
            emissive_texture_mean: 1.0,
            padding: 0,
        }
    }
}

impl GpuMaterial {
    /// Whether rays may pass through it (an alpha test is needed).
    pub fn masked(&self) -> bool {
        self.alpha_cutoff > 0.0
    }

    /// The luminance of its mean emission (its emissive texture's mean included): what
    /// emitters are picked by, as `emitter_area_density` in `shaders/lighting/emitters.wgsl`.
    pub fn emitted_luminance(&self) -> f32 {
        crate::metrics::luminance(self.emissive.into()) * self.emissive_texture_mean
    }

    /// `uv` through the material's `uv_transform`.
    pub fn transform_uv(&self, uv: [f32; 2]) -> [f32; 2] {
        let m = self.uv_transform;
        [
            m[0] * uv[0] + m[2] * uv[1] + self.uv_offset[0],
            m[1] * uv[0] + m[3] * uv[1] + self.uv_offset[1],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gpu_structs_have_the_sizes_wgsl_expects() {
        assert_eq!(size_of::<GpuBvhNode>(), 32);
        assert_eq!(size_of::<GpuTriangle>(), 36);
        assert_eq!(size_of::<GpuTriangleShading>(), 32);
        assert_eq!(size_of::<GpuMaterial>(), 80);
        assert_eq!(size_of::<GpuMaterial>(), 16 * MATERIAL_ROWS);
        assert_eq!(size_of::<GpuInstance>(), 112);
    }
}
