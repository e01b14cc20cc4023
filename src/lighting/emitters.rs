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

use crate::{
    metrics::luminance,
    scene::{SceneBvh, TracedGiScene},
};

/// The scene's emissive triangles as `shaders/reference/path_tracer.wgsl` samples them (render world),
/// rebuilt when the scene does; also what tells specialisation the scene has emission.
#[derive(Resource, Default)]
pub struct SceneEmitters {
    /// The [`TracedGiScene::generation`] the list was built from.
    generation: Option<u64>,
    /// Header (count, Σ weight) then (triangle, cumulative probability) per emitter.
    buffer: Option<Buffer>,
    /// Emissive triangles in the list.
    count: usize,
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

/// The emitter list of a scene: every BVH triangle whose material emits, with the cumulative
/// probability of picking it ∝ area × luminance of its emission; and the total weight.
pub fn emitter_list(bvh: &SceneBvh) -> (Vec<(u32, f32)>, f32) {
    let mut weights = Vec::new();
    let mut total = 0.0f64;
    for (i, (triangle, shading)) in bvh.triangles.iter().zip(&bvh.shading).enumerate() {
        let emissive = Vec3::from(bvh.materials[shading.material as usize].emissive);
        let [a, b, c] = triangle.vertices.map(Vec3::from);
        let weight = (b - a).cross(c - a).length() as f64 / 2.0 * luminance(emissive) as f64;
        if weight > 0.0 && weight.is_finite() {
            total += weight;
            weights.push((i as u32, total));
        }
    }
    let list = weights
        .iter()
        .enumerate()
        .map(|(i, (triangle, cumulative))| {
            // The last is exactly 1, so every random number in [0, 1) finds an emitter.
            let cdf = if i + 1 == weights.len() {
                1.0
            } else {
                (cumulative / total) as f32
            };
            (*triangle, cdf)
        })
        .collect();
    (list, total as f32)
}

/// Uploads the emitter list when the scene changes.
pub fn prepare_scene_emitters(
    scene: Option<Res<TracedGiScene>>,
    mut emitters: ResMut<SceneEmitters>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    let Some(bvh) = scene.as_ref().and_then(|s| s.bvh.as_ref()) else {
        return;
    };
    let generation = scene.as_ref().map(|s| s.generation);
    if emitters.buffer.is_some() && emitters.generation == generation {
        return;
    }
    let (list, total) = emitter_list(bvh);
    let mut data: Vec<u32> = vec![list.len() as u32, total.to_bits()];
    data.extend(list.iter().flat_map(|(t, cdf)| [*t, cdf.to_bits()]));
    // WGSL's runtime-sized array needs at least one entry.
    data.extend([u32::MAX, 1f32.to_bits()]);
    let buffer = device.create_buffer(&BufferDescriptor {
        label: Some("traced_gi_emitters"),
        size: (data.len() * 4) as u64,
        usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    queue.write_buffer(&buffer, 0, bytemuck::cast_slice(&data));
    emitters.uploaded_bytes += buffer.size();
    emitters.buffer = Some(buffer);
    emitters.generation = generation;
    emitters.count = list.len();
}
