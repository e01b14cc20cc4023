//! The scene in GPU storage buffers (render world).
//!
//! Two kinds of upload. When the set of BLASes changes (a mesh added, edited or no longer used),
//! their nodes, triangles and shading data go into new buffers, at most
//! [`BLAS_UPLOAD_SLICE_BYTES`] a frame so a large mesh never stalls one; the old buffers stay
//! bound, with the tables that match them, until the new ones are complete. When only instances
//! or materials change (an entity moved, shown, hidden, recoloured), only the tables are
//! written: the TLAS, the instance records and the materials, a few hundred bytes per instance.

use bevy::{
    log::error,
    prelude::*,
    render::{
        render_resource::{
            BindGroup, BindGroupEntry, BindGroupLayoutDescriptor, Buffer, BufferDescriptor,
            BufferUsages, PipelineCache,
        },
        renderer::{RenderDevice, RenderQueue},
    },
};
use std::sync::Arc;

use super::{
    bvh::{GpuSceneBytes, SceneBvh},
    gpu::{
        BlasPlacement, SceneTooLarge, check_scene_fits, scene_bind_group_layout_entries,
        scene_tables,
    },
    tracking::TracedGiScene,
};

/// The most BLAS bytes written to the GPU in one frame: about a millisecond of copying here. A
/// 1M-triangle mesh (about 67 MB) takes 16 frames, and no frame copies more than this.
pub const BLAS_UPLOAD_SLICE_BYTES: u64 = 4 << 20;

/// BLAS buffers on the GPU and where each BLAS is in them.
struct BlasBuffers {
    nodes: Buffer,
    triangles: Buffer,
    shading: Buffer,
    placement: BlasPlacement,
    /// The [`TracedGiScene::blas_generation`] they hold.
    generation: u64,
}

/// BLAS buffers being filled, slice by slice.
struct BlasUpload {
    buffers: BlasBuffers,
    /// The scene whose BLASes they are.
    bvh: Arc<SceneBvh>,
    /// Which part is next: (buffer 0–2, BLAS index, byte offset inside that BLAS's part).
    part: usize,
    blas: usize,
    offset: u64,
}

/// The scene in GPU storage buffers (render world), bound as `@group(1)` of the GI passes.
#[derive(Resource)]
pub struct GpuScene {
    /// Layout of the scene's bind group (`shaders/scene/traversal.wgsl`).
    pub layout: BindGroupLayoutDescriptor,
    /// The scene's bind group; `None` before the first upload or when the scene does not fit
    /// the adapter (then GI is off).
    pub bound: Option<BindGroup>,
    /// The [`TracedGiScene::generation`] bound (or refused).
    pub generation: u64,
    /// BLAS uploads completed (the empty placeholder traced before the first build finishes
    /// does not count).
    pub uploads: u64,
    /// Why the current scene is not on the GPU.
    pub error: Option<SceneTooLarge>,
    /// Bytes uploaded so far, BLASes and tables (what the frame stats take differences of).
    pub uploaded_bytes: u64,
    /// Of those, BLAS bytes.
    pub uploaded_blas_bytes: u64,
    /// Sizes of the bound scene's buffers.
    pub bytes: GpuSceneBytes,
    blas: Option<BlasBuffers>,
    pending: Option<BlasUpload>,
    tables: Option<Buffer>,
    /// The BLAS upload the bind group binds.
    bound_uploads: u64,
}

impl Default for GpuScene {
    fn default() -> Self {
        Self {
            layout: BindGroupLayoutDescriptor::new(
                "traced_gi_scene",
                &scene_bind_group_layout_entries(),
            ),
            bound: None,
            generation: 0,
            uploads: 0,
            error: None,
            uploaded_bytes: 0,
            uploaded_blas_bytes: 0,
            bytes: GpuSceneBytes::default(),
            blas: None,
            pending: None,
            tables: None,
            bound_uploads: 0,
        }
    }
}

impl GpuScene {
    /// Whether BLASes are on their way to the GPU (the previous ones are traced meanwhile).
    pub fn uploading(&self) -> bool {
        self.pending.is_some()
    }
}

/// A BLAS's bytes for one of the three BLAS buffers.
fn blas_part(bvh: &SceneBvh, part: usize, blas: usize) -> &[u8] {
    let b = &bvh.blases[blas];
    match part {
        0 => bytemuck::cast_slice(&b.nodes),
        1 => bytemuck::cast_slice(&b.triangles),
        _ => bytemuck::cast_slice(&b.shading),
    }
}

pub(crate) fn upload_scene(
    scene: Option<Res<TracedGiScene>>,
    mut gpu: ResMut<GpuScene>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    pipeline_cache: Res<PipelineCache>,
) {
    let Some(scene) = scene else { return };
    let Some(bvh) = scene.bvh.as_ref() else {
        return;
    };
    let gpu = &mut *gpu;
    let blas_current = |g: &GpuScene| {
        g.blas
            .as_ref()
            .is_some_and(|b| b.generation == scene.blas_generation)
    };
    let blas_pending = |g: &GpuScene| {
        g.pending
            .as_ref()
            .is_some_and(|p| p.buffers.generation == scene.blas_generation)
    };

    // New BLASes: check the limits, then start filling new buffers.
    if !blas_current(gpu) && !blas_pending(gpu) && gpu.generation != scene.generation {
        gpu.pending = None;
        let bytes = bvh.gpu_bytes();
        if let Err(e) = check_scene_fits(&bytes, &device.limits(), 0) {
            if gpu.error.as_ref() != Some(&e) {
                error!("traced GI is off: {e}");
            }
            gpu.generation = scene.generation;
            gpu.bound = None;
            gpu.blas = None;
            gpu.error = Some(e);
            return;
        }
        let buffer = |label, size: u64| {
            device.create_buffer(&BufferDescriptor {
                label: Some(label),
                // wgpu refuses empty bindings; every BLAS has a node and a triangle anyway.
                size: size.max(16),
                usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        gpu.pending = Some(BlasUpload {
            buffers: BlasBuffers {
                nodes: buffer("traced_gi_blas_nodes", bytes.nodes),
                triangles: buffer("traced_gi_triangle_positions", bytes.triangles),
                shading: buffer("traced_gi_triangle_shading", bytes.shading),
                placement: BlasPlacement::of(bvh),
                generation: scene.blas_generation,
            },
            bvh: bvh.clone(),
            part: 0,
            blas: 0,
            offset: 0,
        });
    }

    // Fill the pending buffers, a slice a frame.
    if let Some(upload) = gpu.pending.as_mut() {
        let mut budget = BLAS_UPLOAD_SLICE_BYTES;
        while upload.part < 3 && budget > 0 {
            let target = match upload.part {
                0 => &upload.buffers.nodes,
                1 => &upload.buffers.triangles,
                _ => &upload.buffers.shading,
            };
            let base = match upload.part {
                0 => upload.buffers.placement.node_base[upload.blas] as u64 * 32,
                1 => upload.buffers.placement.triangle_base[upload.blas] as u64 * 36,
                _ => upload.buffers.placement.triangle_base[upload.blas] as u64 * 16,
            };
            let bytes = blas_part(&upload.bvh, upload.part, upload.blas);
            let start = upload.offset as usize;
            // Whole multiples of 4 bytes, as write_buffer needs (every part's size is one).
            let end = (start + budget as usize).min(bytes.len()) & !3;
            let end = if end <= start { bytes.len() } else { end };
            queue.write_buffer(target, base + upload.offset, &bytes[start..end]);
            let written = (end - start) as u64;
            gpu.uploaded_bytes += written;
            gpu.uploaded_blas_bytes += written;
            budget = budget.saturating_sub(written);
            upload.offset = end as u64;
            if end == bytes.len() {
                upload.offset = 0;
                upload.blas += 1;
                if upload.blas == upload.bvh.blases.len() {
                    upload.blas = 0;
                    upload.part += 1;
                }
            }
        }
        if upload.part == 3 {
            let done = gpu.pending.take().expect("pending upload");
            gpu.blas = Some(done.buffers);
            gpu.uploads += 1;
            // The tables must now follow the new BLASes.
            gpu.generation = u64::MAX;
        }
    }

    // Tables for the scene whose BLASes are on the GPU (they are only ever bound together).
    if gpu.generation == scene.generation || !blas_current(gpu) {
        return;
    }
    gpu.generation = scene.generation;
    let GpuScene {
        blas: Some(blas),
        tables,
        bound,
        bound_uploads,
        ..
    } = gpu
    else {
        return;
    };
    let rows = scene_tables(bvh, &blas.placement);
    let bytes: &[u8] = bytemuck::cast_slice(&rows);
    let fits = tables
        .as_ref()
        .is_some_and(|t| t.size() >= bytes.len() as u64);
    let mut new_bind_group = bound.is_none() || *bound_uploads != gpu.uploads;
    if !fits {
        // Room to grow: an entity added or two does not mean a new buffer and bind group.
        *tables = Some(device.create_buffer(&BufferDescriptor {
            label: Some("traced_gi_scene_tables"),
            size: (bytes.len() as u64 * 5 / 4).next_multiple_of(16),
            usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }));
        new_bind_group = true;
    }
    let tables = tables.as_ref().expect("tables buffer");
    queue.write_buffer(tables, 0, bytes);
    if new_bind_group {
        let layout = pipeline_cache.get_bind_group_layout(&gpu.layout);
        let entries: Vec<BindGroupEntry> = [&blas.nodes, &blas.triangles, &blas.shading, tables]
            .into_iter()
            .enumerate()
            .map(|(i, b)| BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        *bound = Some(device.create_bind_group("traced_gi_scene", &layout, &entries));
        *bound_uploads = gpu.uploads;
    }
    gpu.uploaded_bytes += bytes.len() as u64;
    gpu.bytes = bvh.gpu_bytes();
    gpu.error = None;
}
