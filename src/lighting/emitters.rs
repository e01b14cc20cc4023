//! The scene's emissive triangles as a list to sample by power (`shaders/reference/path_tracer.wgsl` picks
//! emitters from it), rebuilt once per BVH; its length tells specialisation whether the scene
//! emits light at all.

use bevy::{
    prelude::*,
    render::{
        render_resource::{Buffer, BufferDescriptor, BufferUsages},
        renderer::{RenderDevice, RenderQueue},
    },
};

use crate::scene::{GpuScene, SceneBvh, gpu::BlasPlacement};

/// The scene's emissive triangles as `shaders/reference/path_tracer.wgsl` samples them (render world),
/// rebuilt when the scene does; also what tells specialisation the scene has emission.
#[derive(Resource, Default)]
pub struct SceneEmitters {
    /// The [`GpuScene::generation`] the list was built from.
    generation: Option<u64>,
    /// Header (count, Σ weight) then (instance, triangle, cumulative probability) per emitter.
    buffer: Option<Buffer>,
    /// Emissive triangles in the list.
    count: usize,
    /// What the buffer holds.
    data: Vec<u32>,
    /// Bytes uploaded so far (what the frame stats take differences of).
    pub uploaded_bytes: u64,
}

impl SceneEmitters {
    /// Emissive triangles in the current scene (0 before its first BVH).
    pub fn count(&self) -> usize {
        self.count
    }

    /// The list's storage buffer, once the scene has a BVH.
    pub fn buffer(&self) -> Option<&Buffer> {
        self.buffer.as_ref()
    }
}

/// One emissive triangle of one instance, as the GPU picks it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Emitter {
    /// The instance (index into [`SceneBvh::instances`]).
    pub instance: u32,
    /// The triangle in the GPU's triangle buffers (its BLAS's base plus its index there).
    pub triangle: u32,
    /// Probability of picking this emitter or one before it.
    pub cdf: f32,
}

/// The emitter list of a scene: every instance's triangle whose material emits, with the
/// cumulative probability of picking it ∝ world area × luminance of its emission; and the total
/// weight.
pub fn emitter_list(bvh: &SceneBvh) -> (Vec<Emitter>, f32) {
    // Only the triangles' places matter here, and they do not depend on the TLAS's room.
    let placement = BlasPlacement::of(bvh, 0);
    let mut weights = Vec::new();
    let mut total = 0.0f64;
    for (index, instance) in bvh.instances.iter().enumerate() {
        let blas = &bvh.blases[instance.blas as usize];
        let base = placement.triangle_base[instance.blas as usize];
        let materials = instance.material_base as usize
            ..(instance.material_base + blas.material_count) as usize;
        if !bvh
            .materials
            .get(materials)
            .unwrap_or(&[])
            .iter()
            .any(|m| m.emitted_luminance() > 0.0)
        {
            // Nothing of this instance emits (most instances): no triangle to look at.
            continue;
        }
        for (i, (triangle, shading)) in blas.triangles.iter().zip(&blas.shading).enumerate() {
            if !blas.primary[i] {
                // Another entry of the same triangle (a split sliver's piece, a seam copy): a
                // triangle is picked in proportion to its own area, once.
                continue;
            }
            let material = &bvh.materials[(instance.material_base + shading.material) as usize];
            let luminance = material.emitted_luminance() as f64;
            // NaN counts as no emission.
            if luminance.is_nan() || luminance <= 0.0 {
                continue;
            }
            let [a, b, c] = triangle
                .vertices
                .map(|v| instance.world_from_object.transform_point3(Vec3::from(v)));
            let weight = (b - a).cross(c - a).length() as f64 / 2.0 * luminance;
            if weight > 0.0 && weight.is_finite() {
                total += weight;
                weights.push((index as u32, base + i as u32, total));
            }
        }
    }
    let count = weights.len();
    let list = weights
        .into_iter()
        .enumerate()
        .map(|(i, (instance, triangle, cumulative))| Emitter {
            instance,
            triangle,
            // The last is exactly 1, so every random number in [0, 1) finds an emitter.
            cdf: if i + 1 == count {
                1.0
            } else {
                (cumulative / total) as f32
            },
        })
        .collect();
    (list, total as f32)
}

/// Uploads the emitter list when the scene changes.
pub fn prepare_scene_emitters(
    scene: Option<Res<GpuScene>>,
    mut emitters: ResMut<SceneEmitters>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    // The scene the GPU traces: while new BLASes upload it is older than the main world's, and
    // the list's instances and triangles must be those of the bound tables.
    let Some(bvh) = scene.as_ref().and_then(|s| s.bound_scene.as_ref()) else {
        return;
    };
    let generation = scene.as_ref().map(|s| s.generation);
    if emitters.buffer.is_some() && emitters.generation == generation {
        return;
    }
    let (list, total) = emitter_list(bvh);
    let mut data: Vec<u32> = vec![list.len() as u32, total.to_bits()];
    data.extend(
        list.iter()
            .flat_map(|e| [e.instance, e.triangle, e.cdf.to_bits()]),
    );
    // WGSL's runtime-sized array needs at least one entry.
    data.extend([0, u32::MAX, 1f32.to_bits()]);
    emitters.generation = generation;
    if emitters.buffer.is_some() && emitters.data == data {
        // A new scene whose emitters are those of the last (an entity that moved but does not
        // emit): the buffer holds them already.
        return;
    }
    let buffer = device.create_buffer(&BufferDescriptor {
        label: Some("traced_gi_emitters"),
        size: (data.len() * 4) as u64,
        usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    queue.write_buffer(&buffer, 0, bytemuck::cast_slice(&data));
    emitters.uploaded_bytes += buffer.size();
    emitters.buffer = Some(buffer);
    emitters.count = list.len();
    emitters.data = data;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{
        metrics::luminance,
        scene::{SceneGeometry, layout::GpuMaterial},
    };
    use bevy::math::Vec2;

    /// A square cut into `n` diagonal strips (two slivers each): split into pieces, or with
    /// many strips an oriented part with seam copies. Each triangle is listed once either way.
    fn emissive_strips(n: u32, ordinary_neighbour: bool) -> SceneGeometry {
        let p = |u: u32, v: u32| Vec3::new(u as f32 / n as f32, v as f32 / n as f32, 0.0);
        let mut geometry = SceneGeometry {
            materials: vec![GpuMaterial {
                emissive: [2.0; 3],
                ..Default::default()
            }],
            ..Default::default()
        };
        let mut push = |tri: [Vec3; 3]| geometry.push(tri, [Vec3::Z; 3], [Vec2::ZERO; 3], 0);
        for i in 0..n {
            push([p(i, 0), p(i + 1, 0), p(0, i + 1)]);
            if i > 0 {
                push([p(i, 0), p(0, i + 1), p(0, i)]);
            }
        }
        if ordinary_neighbour {
            push([Vec3::X, Vec3::new(1.1, 0.0, 0.0), Vec3::new(1.0, -0.1, 0.0)]);
        }
        geometry
    }

    #[test]
    fn every_emissive_triangle_is_listed_once_by_its_area() {
        for (n, neighbour) in [(100, false), (2000, true)] {
            let geometry = emissive_strips(n, neighbour);
            let bvh = SceneBvh::build(&geometry).unwrap();
            assert!(bvh.reference_count() > geometry.triangle_count(), "{n}");
            let (list, total) = emitter_list(&bvh);
            assert_eq!(list.len(), geometry.triangle_count(), "{n} strips");
            let area: f64 = geometry
                .positions
                .iter()
                .map(|[a, b, c]| (*b - *a).cross(*c - *a).length() as f64 / 2.0)
                .sum();
            let expected = area * luminance(Vec3::splat(2.0)) as f64;
            assert!(
                (total as f64 - expected).abs() < 1e-4 * expected,
                "{n} strips: {total} vs {expected}"
            );
        }
    }
}
