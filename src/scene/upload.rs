//! The scene in GPU storage buffers (render world).
//!
//! Two kinds of upload. When the set of BLASes changes (a mesh added, edited or no longer used),
//! or the instances outgrow the room kept for the TLAS at the start of the node buffer, the
//! BLASes' nodes, triangles and shading data go into new buffers, at most
//! [`BLAS_UPLOAD_SLICE_BYTES`] a frame so a large mesh never stalls one; the old buffers stay
//! bound, with the tables that match them, until the new ones are complete. When only instances
//! or materials change (an entity moved, shown, hidden, recoloured), only the TLAS (into its
//! room) and the tables are written: the instance records and the materials, 176 bytes or so
//! per instance in all. A posed mesh's BLAS refit in place (an animated character, each frame it
//! moves) keeps its slot and sizes: its nodes, triangles and shading data are written over the
//! old ones, with the tables. The materials' texture layers go into a new texture when they change
//! (a material or image changed), with the tables.

use bevy::{
    log::error,
    prelude::*,
    render::{
        render_resource::{
            BindGroup, BindGroupEntry, BindGroupLayoutDescriptor, BindingResource, Buffer,
            BufferDescriptor, BufferUsages, PipelineCache, TextureDataOrder, TextureView,
        },
        renderer::{RenderDevice, RenderQueue},
    },
};
use std::sync::Arc;

use super::{
    bvh::{Blas, GpuSceneBytes, SceneBvh},
    gpu::{
        BlasPlacement, SceneTooLarge, check_scene_fits, scene_bind_group_layout_entries,
        scene_tables, texture_array_data, texture_array_view_descriptor,
    },
    layout::GpuTriangleShading,
    textures::SceneTextures,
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
    /// The BLASes in them, slot by slot (a refit BLAS of the same generation differs from its
    /// slot's and is written over it).
    held: Vec<Arc<Blas>>,
}

impl BlasBuffers {
    /// Writes the BLASes of `bvh` that differ from those held (refits: same sizes) into their
    /// places; returns the bytes written.
    fn write_refits(&mut self, bvh: &SceneBvh, queue: &RenderQueue) -> u64 {
        let mut written = 0;
        for (slot, (held, blas)) in self.held.iter_mut().zip(&bvh.blases).enumerate() {
            if Arc::ptr_eq(held, blas) {
                continue;
            }
            // Same generation, so the same sizes (`update_scene_tlas` counts a new generation
            // otherwise): the placement holds.
            debug_assert_eq!(held.nodes.len(), blas.nodes.len());
            debug_assert_eq!(held.triangles.len(), blas.triangles.len());
            let parts: [(&Buffer, u64, &[u8]); 3] = [
                (
                    &self.nodes,
                    self.placement.node_base[slot] as u64 * 32,
                    bytemuck::cast_slice(&blas.nodes),
                ),
                (
                    &self.triangles,
                    self.placement.triangle_base[slot] as u64 * 36,
                    bytemuck::cast_slice(&blas.triangles),
                ),
                (
                    &self.shading,
                    self.placement.triangle_base[slot] as u64
                        * size_of::<GpuTriangleShading>() as u64,
                    bytemuck::cast_slice(&blas.shading),
                ),
            ];
            for (buffer, offset, bytes) in parts {
                queue.write_buffer(buffer, offset, bytes);
                written += bytes.len() as u64;
            }
            *held = blas.clone();
        }
        written
    }
}

/// BLAS buffers being filled, slice by slice.
struct BlasUpload {
    buffers: BlasBuffers,
    /// The scene whose BLASes they are, and its [`TracedGiScene::generation`].
    bvh: Arc<SceneBvh>,
    scene_generation: u64,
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
    /// The scene the bind group holds: while new BLASes upload, an older one than
    /// [`TracedGiScene`]'s. Whatever reads the scene in the render world (the emitter list)
    /// reads this one, so it agrees with what the GPU traces.
    pub bound_scene: Option<Arc<SceneBvh>>,
    /// The [`TracedGiScene::generation`] bound (or refused).
    pub generation: u64,
    /// BLAS uploads completed.
    pub uploads: u64,
    /// Why the current scene is not on the GPU.
    pub error: Option<SceneTooLarge>,
    /// Bytes uploaded so far, BLASes, TLAS and tables (what the frame stats take differences of).
    pub uploaded_bytes: u64,
    /// Of those, BLAS bytes.
    pub uploaded_blas_bytes: u64,
    /// Sizes of the bound scene's buffers.
    pub bytes: GpuSceneBytes,
    blas: Option<BlasBuffers>,
    pending: Option<BlasUpload>,
    tables: Option<Buffer>,
    /// The texture layers on the GPU, and the scene's they are.
    textures: Option<(Arc<SceneTextures>, TextureView)>,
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
            bound_scene: None,
            generation: 0,
            uploads: 0,
            error: None,
            uploaded_bytes: 0,
            uploaded_blas_bytes: 0,
            bytes: GpuSceneBytes::default(),
            blas: None,
            pending: None,
            tables: None,
            textures: None,
            bound_uploads: 0,
        }
    }
}

impl GpuScene {
    /// Whether BLASes are on their way to the GPU (the previous ones are traced meanwhile).
    pub fn uploading(&self) -> bool {
        self.pending.is_some()
    }

    /// Turns GI off for the scene `generation` with `error` (said once).
    fn refuse(&mut self, generation: u64, error: SceneTooLarge) {
        if self.error.as_ref() != Some(&error) {
            error!("traced GI is off: {error}");
        }
        self.generation = generation;
        self.bound = None;
        self.bound_scene = None;
        self.error = Some(error);
    }

    /// Writes `bvh`'s TLAS and tables for the BLAS buffers on the GPU and binds them (a new
    /// bind group only when a buffer is new); refuses the scene if its tables exceed the
    /// adapter's limit.
    fn bind(
        &mut self,
        bvh: &Arc<SceneBvh>,
        generation: u64,
        device: &RenderDevice,
        queue: &RenderQueue,
        pipeline_cache: &PipelineCache,
    ) {
        let Some(blas) = self.blas.as_mut() else {
            return;
        };
        // Posed BLASes refit since: into their places, before the tables that show them.
        let refit_bytes = blas.write_refits(bvh, queue);
        self.uploaded_bytes += refit_bytes;
        self.uploaded_blas_bytes += refit_bytes;
        let blas = &*blas;
        let rows = scene_tables(bvh, &blas.placement);
        let bytes: &[u8] = bytemuck::cast_slice(&rows);
        let limits = device.limits();
        let limit = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        if bytes.len() as u64 > limit {
            let error = SceneTooLarge::Buffer {
                name: "instance and material",
                bytes: bytes.len() as u64,
                limit,
            };
            return self.refuse(generation, error);
        }
        let fits = self
            .tables
            .as_ref()
            .is_some_and(|t| t.size() >= bytes.len() as u64);
        let mut new_bind_group = self.bound.is_none() || self.bound_uploads != self.uploads;
        if !fits {
            // Room to grow (within the limit): an entity added or two does not mean a new
            // buffer and bind group.
            let size = (bytes.len() as u64 * 5 / 4).next_multiple_of(16).min(limit);
            self.tables = Some(device.create_buffer(&BufferDescriptor {
                label: Some("traced_gi_scene_tables"),
                size: size.max(bytes.len() as u64),
                usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
            new_bind_group = true;
        }
        let Some(tables) = self.tables.as_ref() else {
            return;
        };
        queue.write_buffer(tables, 0, bytes);
        // The TLAS into its room at the start of the node buffer.
        let tlas: &[u8] = bytemuck::cast_slice(&bvh.tlas);
        queue.write_buffer(&blas.nodes, 0, tlas);
        // New texture layers (materials or images changed): a new texture. Its at most 256
        // layers are within every WebGPU adapter's limits.
        if !self
            .textures
            .as_ref()
            .is_some_and(|(t, _)| Arc::ptr_eq(t, &bvh.textures))
        {
            let (descriptor, texels) = texture_array_data(&bvh.textures);
            let texture = device.create_texture_with_data(
                queue,
                &descriptor,
                TextureDataOrder::default(),
                &texels,
            );
            let view = texture.create_view(&texture_array_view_descriptor());
            self.textures = Some((bvh.textures.clone(), view));
            self.uploaded_bytes += texels.len() as u64;
            new_bind_group = true;
        }
        if new_bind_group {
            let layout = pipeline_cache.get_bind_group_layout(&self.layout);
            let Some((_, textures)) = self.textures.as_ref() else {
                return;
            };
            let mut entries: Vec<BindGroupEntry> =
                [&blas.nodes, &blas.triangles, &blas.shading, tables]
                    .into_iter()
                    .enumerate()
                    .map(|(i, b)| BindGroupEntry {
                        binding: i as u32,
                        resource: b.as_entire_binding(),
                    })
                    .collect();
            entries.push(BindGroupEntry {
                binding: entries.len() as u32,
                resource: BindingResource::TextureView(textures),
            });
            self.bound = Some(device.create_bind_group("traced_gi_scene", &layout, &entries));
            self.bound_uploads = self.uploads;
        }
        self.uploaded_bytes += (bytes.len() + tlas.len()) as u64;
        self.bytes = bvh.gpu_bytes();
        self.bound_scene = Some(bvh.clone());
        self.generation = generation;
        self.error = None;
    }
}

impl BlasUpload {
    /// The part being uploaded: its buffer, where in it the current BLAS's part starts, and
    /// that part's bytes (nodes, triangles, shading: parts 0, 1, 2).
    fn part(&self) -> (&Buffer, u64, &[u8]) {
        let (buffers, placement) = (&self.buffers, &self.buffers.placement);
        let b = &self.bvh.blases[self.blas];
        match self.part {
            0 => (
                &buffers.nodes,
                placement.node_base[self.blas] as u64 * 32,
                bytemuck::cast_slice(&b.nodes),
            ),
            1 => (
                &buffers.triangles,
                placement.triangle_base[self.blas] as u64 * 36,
                bytemuck::cast_slice(&b.triangles),
            ),
            _ => (
                &buffers.shading,
                placement.triangle_base[self.blas] as u64 * size_of::<GpuTriangleShading>() as u64,
                bytemuck::cast_slice(&b.shading),
            ),
        }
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
    // Buffers serve this scene when they hold its BLASes and have room for its TLAS.
    let serves = |b: &BlasBuffers| {
        b.generation == scene.blas_generation && b.placement.tlas_capacity >= bvh.tlas.len() as u64
    };

    // New BLASes, or more instances than the TLAS's room, and no upload in flight: check the
    // limits, then start filling new buffers. (An upload in flight is finished first, even if
    // the scene has moved on: restarting could starve a large one forever.)
    let current = gpu.blas.as_ref().is_some_and(serves);
    if !current && gpu.pending.is_none() && gpu.generation != scene.generation {
        let placement = BlasPlacement::of(bvh, BlasPlacement::tlas_room(bvh.instances.len()));
        let bytes = GpuSceneBytes {
            nodes: placement.nodes * 32,
            ..bvh.gpu_bytes()
        };
        if let Err(e) = check_scene_fits(&bytes, &device.limits(), 0) {
            gpu.blas = None;
            return gpu.refuse(scene.generation, e);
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
                nodes: buffer("traced_gi_scene_nodes", bytes.nodes),
                triangles: buffer("traced_gi_triangle_positions", bytes.triangles),
                shading: buffer("traced_gi_triangle_shading", bytes.shading),
                placement,
                generation: scene.blas_generation,
                held: bvh.blases.clone(),
            },
            bvh: bvh.clone(),
            scene_generation: scene.generation,
            part: 0,
            blas: 0,
            offset: 0,
        });
    }

    // Fill the pending buffers, a slice a frame.
    if let Some(upload) = gpu.pending.as_mut() {
        let mut budget = BLAS_UPLOAD_SLICE_BYTES;
        while upload.part < 3 && budget > 0 {
            let (target, base, bytes) = upload.part();
            let start = upload.offset as usize;
            // Whole multiples of 4 bytes, as write_buffer needs (every part's size is one).
            let end = (start + budget as usize).min(bytes.len()) & !3;
            let end = if end <= start { bytes.len() } else { end };
            queue.write_buffer(target, base + upload.offset, &bytes[start..end]);
            let part_done = end == bytes.len();
            let written = (end - start) as u64;
            gpu.uploaded_bytes += written;
            gpu.uploaded_blas_bytes += written;
            budget = budget.saturating_sub(written);
            upload.offset = end as u64;
            if part_done {
                upload.offset = 0;
                upload.blas += 1;
                if upload.blas == upload.bvh.blases.len() {
                    upload.blas = 0;
                    upload.part += 1;
                }
            }
        }
        if upload.part == 3
            && let Some(done) = gpu.pending.take()
        {
            gpu.blas = Some(done.buffers);
            gpu.uploads += 1;
            if !gpu.blas.as_ref().is_some_and(serves) {
                // The scene moved on meanwhile: bind the one these BLASes were made for (newer
                // than what was bound), and start the next upload next frame.
                gpu.bind(
                    &done.bvh,
                    done.scene_generation,
                    &device,
                    &queue,
                    &pipeline_cache,
                );
                return;
            }
            // The tables must now follow the new BLASes.
            gpu.generation = u64::MAX;
        }
    }

    // Tables for the scene, when the BLASes on the GPU are its own (they are only ever bound
    // together).
    if gpu.generation == scene.generation || !gpu.blas.as_ref().is_some_and(serves) {
        return;
    }
    gpu.bind(bvh, scene.generation, &device, &queue, &pipeline_cache);
}
