//! The scene's GPU storage buffers and their bind group layout, shared by the plugin's passes
//! and the headless ray-query API (`@group(1)` in `shaders/scene/traversal.wgsl`).

use wgpu::util::DeviceExt;

use super::bvh::{GpuSceneBytes, SceneBvh};

/// Storage buffers a shader stage needs for the scene: nodes, triangles, shading, materials.
pub const SCENE_STORAGE_BUFFERS: u32 = 4;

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
        ("material", bytes.materials),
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
    /// BVH nodes (`bvh_nodes`).
    pub nodes: wgpu::Buffer,
    /// Triangle vertices in BVH order (`triangle_positions`).
    pub triangles: wgpu::Buffer,
    /// Per-triangle shading data (`triangle_shading`).
    pub shading: wgpu::Buffer,
    /// Materials (`materials`).
    pub materials: wgpu::Buffer,
    /// Their sizes.
    pub bytes: GpuSceneBytes,
}

impl GpuSceneBuffers {
    /// Uploads `bvh`, or says which limit it exceeds (nothing is allocated then).
    pub fn new(
        device: &wgpu::Device,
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
        Ok(Self {
            nodes: storage("traced_gi_bvh_nodes", bytemuck::cast_slice(&bvh.nodes)),
            triangles: storage(
                "traced_gi_triangle_positions",
                bytemuck::cast_slice(&bvh.triangles),
            ),
            shading: storage(
                "traced_gi_triangle_shading",
                bytemuck::cast_slice(&bvh.shading),
            ),
            materials: storage("traced_gi_materials", bytemuck::cast_slice(&bvh.materials)),
            bytes,
        })
    }

    /// Bind group entries in the order of [`scene_bind_group_layout_entries`].
    pub fn bind_group_entries(&self) -> [wgpu::BindGroupEntry<'_>; 4] {
        [&self.nodes, &self.triangles, &self.shading, &self.materials]
            .into_iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect::<Vec<_>>()
            .try_into()
            .expect("four entries")
    }
}

/// Layout of `@group(1)` in `shaders/scene/traversal.wgsl`: four read-only storage buffers, compute stage.
pub fn scene_bind_group_layout_entries() -> [wgpu::BindGroupLayoutEntry; 4] {
    std::array::from_fn(|i| wgpu::BindGroupLayoutEntry {
        binding: i as u32,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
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
            materials: 10,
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
