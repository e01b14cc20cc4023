//! The scene's GPU storage buffers and their bind group layout, shared by the plugin's passes
//! and the headless ray-query API (`@group(1)` in `shaders/scene/traversal.wgsl`).
//!
//! Four buffers: the nodes (the TLAS's first, in room reserved for it, then every BLAS's), the
//! triangles and their shading data, each BLAS after the other (indices inside a BLAS are
//! relative to its start, so a BLAS's bytes are copied as they are); and the scene's *tables*,
//! which change when anything moves with the TLAS: the instances and the materials, in one
//! buffer of 16-byte rows because WebGPU allows 8 storage buffers per stage and the reference
//! pass needs all of them:
//!
//! | rows | what |
//! |---|---|
//! | 0 | header: TLAS nodes, first instance row, first material row, instances |
//! | first instance row + 7·i … | instance i ([`GpuInstance`]) |
//! | first material row + 5·i … | material i ([`super::bvh::GpuMaterial`]) |
//!
//! Beside the buffers, the materials' texture layers ([`super::textures::SceneTextures`]) in one
//! 2D array texture (at least one layer, white, so it is never empty).
//!
//! The TLAS shares the node buffer so traversal fetches every node the same way (a branch on
//! the level around each fetch cost the GPU traversal, `benches/two_level.rs`).

use wgpu::util::DeviceExt;

use super::bvh::{GpuInstance, GpuSceneBytes, SceneBvh};
use super::layout::{HEADER_ROWS, INSTANCE_ROWS, MATERIAL_ROWS, affine_rows, tables_bytes};
use super::textures::{SceneTextures, TEXTURE_LAYER_SIZE};

/// The texture array of `textures`: its descriptor and texels (one white layer when there are
/// none: a texture binding cannot be empty).
pub fn texture_array_data(textures: &SceneTextures) -> (wgpu::TextureDescriptor<'static>, Vec<u8>) {
    let layers = textures.layers().max(1);
    let mut data: Vec<u8> = bytemuck::cast_slice(&textures.texels).to_vec();
    if textures.layers() == 0 {
        data = vec![255; (TEXTURE_LAYER_SIZE * TEXTURE_LAYER_SIZE * 4) as usize];
    }
    let descriptor = wgpu::TextureDescriptor {
        label: Some("traced_gi_scene_textures"),
        size: wgpu::Extent3d {
            width: TEXTURE_LAYER_SIZE,
            height: TEXTURE_LAYER_SIZE,
            depth_or_array_layers: layers,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8UnormSrgb,
        usage: wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    };
    (descriptor, data)
}

/// The view the scene's bind group binds: all layers, as an array even with one.
pub fn texture_array_view_descriptor() -> wgpu::TextureViewDescriptor<'static> {
    wgpu::TextureViewDescriptor {
        label: Some("traced_gi_scene_textures"),
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    }
}

/// Storage buffers a shader stage needs for the scene: nodes, triangles, shading, tables.
pub const SCENE_STORAGE_BUFFERS: u32 = 4;

/// Where each BLAS starts in the node and triangle buffers.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BlasPlacement {
    /// Nodes reserved for the TLAS at the start of the node buffer.
    pub tlas_capacity: u64,
    /// First node of each BLAS.
    pub node_base: Vec<u32>,
    /// First triangle of each BLAS.
    pub triangle_base: Vec<u32>,
    /// Nodes of the buffer: the TLAS's room and all BLASes'.
    pub nodes: u64,
    /// Triangles of all BLASes.
    pub triangles: u64,
}

impl BlasPlacement {
    /// Each BLAS of `bvh` after the other, in order, after `tlas_capacity` nodes kept for the
    /// TLAS.
    pub fn of(bvh: &SceneBvh, tlas_capacity: u64) -> Self {
        let mut placement = Self {
            tlas_capacity,
            nodes: tlas_capacity,
            ..Default::default()
        };
        for blas in &bvh.blases {
            placement.node_base.push(placement.nodes as u32);
            placement.triangle_base.push(placement.triangles as u32);
            placement.nodes += blas.nodes.len() as u64;
            placement.triangles += blas.triangles.len() as u64;
        }
        placement
    }

    /// Room for the TLAS of `instances` instances and twice as many again: the node buffer is
    /// made anew (all BLASes uploaded again) only when the instances outgrow it.
    pub fn tlas_room(instances: usize) -> u64 {
        (4 * instances as u64).next_power_of_two().max(64)
    }
}

/// The tables buffer of `bvh` with its BLASes at `placement` (see the module's docs).
pub fn scene_tables(bvh: &SceneBvh, placement: &BlasPlacement) -> Vec<[u32; 4]> {
    let instance_row = HEADER_ROWS;
    let material_row = instance_row + INSTANCE_ROWS * bvh.instances.len();
    let bytes = tables_bytes(bvh.instances.len(), bvh.materials.len());
    let mut rows: Vec<[u32; 4]> = Vec::with_capacity(bytes as usize / 16);
    rows.push([
        bvh.tlas.len() as u32,
        instance_row as u32,
        material_row as u32,
        bvh.instances.len() as u32,
    ]);
    for (i, instance) in bvh.instances.iter().enumerate() {
        let blas = instance.blas as usize;
        let gpu = GpuInstance {
            world_from_object: affine_rows(&instance.world_from_object),
            object_from_world: affine_rows(&instance.object_from_world),
            node_base: placement.node_base[blas],
            triangle_base: placement.triangle_base[blas],
            material_base: instance.material_base,
            masked: bvh.instance_masked(i) as u32,
        };
        rows.extend(bytemuck::cast::<_, [[u32; 4]; INSTANCE_ROWS]>(gpu));
    }
    rows.extend(
        bvh.materials
            .iter()
            .flat_map(|m| bytemuck::cast::<_, [[u32; 4]; MATERIAL_ROWS]>(*m)),
    );
    rows
}

/// The scene does not fit the adapter: which limit, and by how much.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SceneTooLarge {
    /// One buffer is larger than `max_storage_buffer_binding_size` (or `max_buffer_size`).
    Buffer {
        /// Which buffer.
        name: &'static str,
        /// Its size in bytes.
        bytes: u64,
        /// The adapter's limit in bytes.
        limit: u64,
    },
    /// The adapter offers fewer storage buffers per shader stage than the scene needs.
    StorageBuffers {
        /// Buffers the passes need in one stage.
        needed: u32,
        /// The adapter's limit.
        limit: u32,
    },
}

impl std::fmt::Display for SceneTooLarge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Buffer { name, bytes, limit } => write!(
                f,
                "the scene's {name} buffer needs {bytes} bytes but this adapter binds at most \
                 {limit} bytes per storage buffer: the scene has too many triangles for it"
            ),
            Self::StorageBuffers { needed, limit } => write!(
                f,
                "GI needs {needed} storage buffers per shader stage but this adapter allows {limit}"
            ),
        }
    }
}

impl std::error::Error for SceneTooLarge {}

/// Checks that every scene buffer fits the adapter's limits, before anything is allocated.
/// `extra_storage_buffers` are those a pass binds beside the scene's.
pub fn check_scene_fits(
    bytes: &GpuSceneBytes,
    limits: &wgpu::Limits,
    extra_storage_buffers: u32,
) -> Result<(), SceneTooLarge> {
    let needed = SCENE_STORAGE_BUFFERS + extra_storage_buffers;
    if limits.max_storage_buffers_per_shader_stage < needed {
        return Err(SceneTooLarge::StorageBuffers {
            needed,
            limit: limits.max_storage_buffers_per_shader_stage,
        });
    }
    let limit = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size);
    let mut buffers = [
        ("BVH node", bytes.nodes),
        ("triangle", bytes.triangles),
        ("triangle shading", bytes.shading),
        ("instance and material", bytes.tables),
    ];
    // Name the largest offender: the one that decides how far the scene must shrink.
    buffers.sort_by_key(|&(_, size)| std::cmp::Reverse(size));
    for (name, size) in buffers {
        if size > limit {
            return Err(SceneTooLarge::Buffer {
                name,
                bytes: size,
                limit,
            });
        }
    }
    Ok(())
}

/// The scene's four storage buffers on one device.
#[derive(Debug)]
pub struct GpuSceneBuffers {
    /// The TLAS's nodes, then every BLAS's (`scene_nodes`).
    pub nodes: wgpu::Buffer,
    /// Triangle vertices in BVH order (`triangle_positions`).
    pub triangles: wgpu::Buffer,
    /// Per-triangle shading data (`triangle_shading`).
    pub shading: wgpu::Buffer,
    /// The TLAS, instances and materials (`scene_tables`).
    pub tables: wgpu::Buffer,
    /// The materials' texture layers (`scene_textures`).
    pub textures: wgpu::TextureView,
    /// Where each BLAS starts.
    pub placement: BlasPlacement,
    /// Their sizes.
    pub bytes: GpuSceneBytes,
}

impl GpuSceneBuffers {
    /// Uploads `bvh`, or says which limit it exceeds (nothing is allocated then).
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        bvh: &SceneBvh,
        extra_storage_buffers: u32,
    ) -> Result<Self, SceneTooLarge> {
        let bytes = bvh.gpu_bytes();
        check_scene_fits(&bytes, &device.limits(), extra_storage_buffers)?;
        let storage = |label, contents: &[u8]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let concat = |part: &dyn Fn(&super::bvh::Blas) -> &[u8]| -> Vec<u8> {
            bvh.blases
                .iter()
                .flat_map(|b| part(b).iter().copied())
                .collect()
        };
        // The TLAS exactly fills its room: a headless scene does not change.
        let placement = BlasPlacement::of(bvh, bvh.tlas.len() as u64);
        let mut nodes: Vec<u8> = bytemuck::cast_slice(&bvh.tlas).to_vec();
        nodes.extend(concat(&|b| bytemuck::cast_slice(&b.nodes)));
        let (descriptor, texels) = texture_array_data(&bvh.textures);
        let textures = device
            .create_texture_with_data(queue, &descriptor, Default::default(), &texels)
            .create_view(&texture_array_view_descriptor());
        Ok(Self {
            nodes: storage("traced_gi_scene_nodes", &nodes),
            triangles: storage(
                "traced_gi_triangle_positions",
                &concat(&|b| bytemuck::cast_slice(&b.triangles)),
            ),
            shading: storage(
                "traced_gi_triangle_shading",
                &concat(&|b| bytemuck::cast_slice(&b.shading)),
            ),
            tables: storage(
                "traced_gi_scene_tables",
                bytemuck::cast_slice(&scene_tables(bvh, &placement)),
            ),
            textures,
            placement,
            bytes,
        })
    }

    /// Bind group entries in the order of [`scene_bind_group_layout_entries`].
    pub fn bind_group_entries(&self) -> Vec<wgpu::BindGroupEntry<'_>> {
        let mut entries: Vec<wgpu::BindGroupEntry> =
            [&self.nodes, &self.triangles, &self.shading, &self.tables]
                .into_iter()
                .enumerate()
                .map(|(i, b)| wgpu::BindGroupEntry {
                    binding: i as u32,
                    resource: b.as_entire_binding(),
                })
                .collect();
        entries.push(wgpu::BindGroupEntry {
            binding: SCENE_STORAGE_BUFFERS,
            resource: wgpu::BindingResource::TextureView(&self.textures),
        });
        entries
    }
}

/// Layout of `@group(1)` in `shaders/scene/traversal.wgsl`: four read-only storage buffers and
/// the texture array (read with `textureLoad`, so unfiltered), compute stage.
pub fn scene_bind_group_layout_entries() -> [wgpu::BindGroupLayoutEntry; 5] {
    std::array::from_fn(|i| wgpu::BindGroupLayoutEntry {
        binding: i as u32,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: if i < SCENE_STORAGE_BUFFERS as usize {
            wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: true },
                has_dynamic_offset: false,
                min_binding_size: None,
            }
        } else {
            wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: false },
                view_dimension: wgpu::TextureViewDimension::D2Array,
                multisampled: false,
            }
        },
        count: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oversized_buffers_are_named() {
        let limits = wgpu::Limits {
            max_storage_buffer_binding_size: 1000,
            ..wgpu::Limits::default()
        };
        let bytes = GpuSceneBytes {
            nodes: 10,
            triangles: 1001,
            shading: 10,
            tables: 10,
        };
        let err = check_scene_fits(&bytes, &limits, 0).unwrap_err();
        assert_eq!(
            err,
            SceneTooLarge::Buffer {
                name: "triangle",
                bytes: 1001,
                limit: 1000
            }
        );
        assert!(err.to_string().contains("1001 bytes"));
        let few = wgpu::Limits {
            max_storage_buffers_per_shader_stage: 4,
            ..wgpu::Limits::default()
        };
        assert!(matches!(
            check_scene_fits(&GpuSceneBytes::default(), &few, 2),
            Err(SceneTooLarge::StorageBuffers {
                needed: 6,
                limit: 4
            })
        ));
    }
}
