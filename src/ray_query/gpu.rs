//! Ray queries on a wgpu device with the plugin's own WGSL (`shaders/scene/traversal.wgsl`), for tests,
//! benchmarks and users' tools that have no Bevy `App`.

use std::sync::Arc;

use bevy::math::Vec2;
use wgpu::util::DeviceExt;

use super::{Ray, RayHit};
use crate::scene::{
    bvh::SceneBvh,
    gpu::{GpuSceneBuffers, SceneTooLarge, scene_bind_group_layout_entries},
};
use crate::shaders::compose_standalone;

const NO_HIT: u32 = u32::MAX;
const WORKGROUP_SIZE: u32 = 64;
/// Rays per dispatch: keeps each submission short (drivers reset long-running ones) and buffers small.
const RAYS_PER_BATCH: usize = 1 << 20;

/// Why a [`GpuRayQuery`] could not be made.
#[derive(Debug)]
pub enum GpuRayQueryError {
    /// No adapter: on Linux without a GPU, install lavapipe (`apt-get install mesa-vulkan-drivers`).
    NoAdapter(wgpu::RequestAdapterError),
    /// The adapter refused to open a device.
    NoDevice(wgpu::RequestDeviceError),
}

impl std::fmt::Display for GpuRayQueryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoAdapter(e) => write!(
                f,
                "no GPU adapter ({e}); without a GPU, install lavapipe: \
                 apt-get install mesa-vulkan-drivers"
            ),
            Self::NoDevice(e) => write!(f, "the adapter opened no device: {e}"),
        }
    }
}

impl std::error::Error for GpuRayQueryError {}

/// A device with the ray-query pipelines compiled.
pub struct GpuRayQuery {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter_info: wgpu::AdapterInfo,
    rays_layout: wgpu::BindGroupLayout,
    scene_layout: wgpu::BindGroupLayout,
    closest_pipeline: wgpu::ComputePipeline,
    any_pipeline: wgpu::ComputePipeline,
    bounce_pipeline: wgpu::ComputePipeline,
}

/// A scene uploaded for [`GpuRayQuery`].
pub struct GpuRayScene {
    buffers: GpuSceneBuffers,
    bind_group: wgpu::BindGroup,
    /// Per BLAS, the source triangle of each of its triangles (hits map back through them).
    source_triangle: Vec<Arc<[u32]>>,
    /// The BLAS of each instance.
    instance_blas: Vec<u32>,
}

impl GpuRayScene {
    /// The scene's GPU buffers (their sizes are in `bytes`).
    pub fn buffers(&self) -> &GpuSceneBuffers {
        &self.buffers
    }
}

impl GpuRayQuery {
    /// Opens the adapter wgpu picks by default (`WGPU_BACKEND`, `WGPU_ADAPTER_NAME` are honoured).
    pub fn new() -> Result<Self, GpuRayQueryError> {
        Self::with_limits(wgpu::Limits::default())
    }

    /// Like [`GpuRayQuery::new`], but asks for a device with exactly `limits` (lower them to
    /// see how a weak adapter would cope).
    pub fn with_limits(limits: wgpu::Limits) -> Result<Self, GpuRayQueryError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
            &instance, None,
        ))
        .map_err(GpuRayQueryError::NoAdapter)?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("traced_gi_ray_query"),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(GpuRayQueryError::NoDevice)?;
        Ok(Self::from_device(device, queue, adapter.get_info()))
    }

    /// Uses a device the caller already has.
    pub fn from_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        adapter_info: wgpu::AdapterInfo,
    ) -> Self {
        let source = compose_standalone(&[crate::shaders::SCENE, crate::shaders::RAY_QUERY]);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("traced_gi_ray_query"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let storage = |binding, read_only| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let rays_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("traced_gi_rays"),
            entries: &[storage(0, true), storage(1, false)],
        });
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("traced_gi_scene"),
            entries: &scene_bind_group_layout_entries(),
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("traced_gi_ray_query"),
            bind_group_layouts: &[Some(&rays_layout), Some(&scene_layout)],
            immediate_size: 0,
        });
        let pipeline = |entry_point| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry_point),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry_point),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let closest_pipeline = pipeline("closest_hits");
        let any_pipeline = pipeline("any_hits");
        let bounce_pipeline = pipeline("bounce_hits");
        Self {
            device,
            queue,
            adapter_info,
            rays_layout,
            scene_layout,
            closest_pipeline,
            any_pipeline,
            bounce_pipeline,
        }
    }

    /// The adapter's name, driver and backend.
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.adapter_info
    }

    /// The device, e.g. to read its limits.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// Uploads a scene, or says which of the device's limits it exceeds.
    pub fn upload(&self, bvh: &SceneBvh) -> Result<GpuRayScene, SceneTooLarge> {
        // The ray and hit buffers are the two storage buffers beside the scene's.
        let buffers = GpuSceneBuffers::new(&self.device, &self.queue, bvh, 2)?;
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("traced_gi_scene"),
            layout: &self.scene_layout,
            entries: &buffers.bind_group_entries(),
        });
        Ok(GpuRayScene {
            buffers,
            bind_group,
            source_triangle: bvh
                .blases
                .iter()
                .map(|b| b.source_triangle.clone().into())
                .collect(),
            instance_blas: bvh.instances.iter().map(|i| i.blas).collect(),
        })
    }

    /// Closest hit of each ray, as [`SceneBvh::closest_hit`] would find it.
    pub fn closest_hits(&self, scene: &GpuRayScene, rays: &[Ray]) -> Vec<Option<RayHit>> {
        self.decode(scene, self.run(&self.closest_pipeline, scene, rays))
    }

    fn decode(&self, scene: &GpuRayScene, raw: Vec<[u32; 8]>) -> Vec<Option<RayHit>> {
        raw.into_iter()
            .map(|[t, triangle, u, v, instance, ..]| {
                (triangle != NO_HIT).then(|| {
                    let blas = scene.instance_blas[instance as usize] as usize;
                    let local = triangle - scene.buffers.placement.triangle_base[blas];
                    RayHit {
                        t: f32::from_bits(t),
                        triangle: scene.source_triangle[blas][local as usize],
                        barycentrics: Vec2::new(f32::from_bits(u), f32::from_bits(v)),
                        bvh_triangle: local,
                        instance,
                    }
                })
            })
            .collect()
    }

    /// For each pair, as [`SceneBvh::bounce_hit`]: the closest hit of `rays[i]`, then that of
    /// the ray leaving it along `next[i].direction`, offset with the WGSL `offset_ray_origin`.
    pub fn bounce_hits(
        &self,
        scene: &GpuRayScene,
        rays: &[Ray],
        next: &[Ray],
    ) -> Vec<(Option<RayHit>, Option<RayHit>)> {
        assert_eq!(rays.len(), next.len(), "one next ray per ray");
        let pairs: Vec<Ray> = rays.iter().zip(next).flat_map(|(r, n)| [*r, *n]).collect();
        let hits = self.decode(scene, self.run(&self.bounce_pipeline, scene, &pairs));
        hits.chunks_exact(2).map(|h| (h[0], h[1])).collect()
    }

    /// Whether each ray hits anything, as [`SceneBvh::any_hit`] would say.
    pub fn any_hits(&self, scene: &GpuRayScene, rays: &[Ray]) -> Vec<bool> {
        self.run(&self.any_pipeline, scene, rays)
            .into_iter()
            .map(|[_, triangle, ..]| triangle != NO_HIT)
            .collect()
    }

    /// Traces `rays` and reads back two `vec4<u32>` per ray: t bits, triangle, u bits, v bits;
    /// the instance.
    /// `rays.len()` threads' worth of rays, or half as many threads for `bounce_hits` pairs
    /// (batches are even-sized, so pairs never straddle two).
    fn run(
        &self,
        pipeline: &wgpu::ComputePipeline,
        scene: &GpuRayScene,
        rays: &[Ray],
    ) -> Vec<[u32; 8]> {
        let mut out = Vec::with_capacity(rays.len());
        for batch in rays.chunks(RAYS_PER_BATCH) {
            out.extend(self.run_batch(pipeline, scene, batch));
        }
        out
    }

    fn run_batch(
        &self,
        pipeline: &wgpu::ComputePipeline,
        scene: &GpuRayScene,
        rays: &[Ray],
    ) -> Vec<[u32; 8]> {
        if rays.is_empty() {
            return Vec::new();
        }
        let ray_buffer = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("traced_gi_rays"),
                contents: bytemuck::cast_slice(rays),
                usage: wgpu::BufferUsages::STORAGE,
            });
        let hit_bytes = (rays.len() * 32) as u64;
        let hit_buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("traced_gi_hits"),
            size: hit_bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("traced_gi_hits_readback"),
            size: hit_bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let rays_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("traced_gi_rays"),
            layout: &self.rays_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: ray_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: hit_buffer.as_entire_binding(),
                },
            ],
        });
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &rays_group, &[]);
            pass.set_bind_group(1, &scene.bind_group, &[]);
            // Rows of at most 65535 workgroups (the default per-dimension limit).
            let threads = if std::ptr::eq(pipeline, &self.bounce_pipeline) {
                rays.len() as u32 / 2
            } else {
                rays.len() as u32
            };
            let groups = threads.div_ceil(WORKGROUP_SIZE);
            let x = groups.min(65535);
            pass.dispatch_workgroups(x, groups.div_ceil(x), 1);
        }
        encoder.copy_buffer_to_buffer(&hit_buffer, 0, &readback, 0, hit_bytes);
        self.queue.submit([encoder.finish()]);
        let slice = readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |r| r.expect("mapping the hit buffer"));
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .expect("waiting for the ray-query dispatch");
        let data = slice.get_mapped_range();
        bytemuck::cast_slice::<u8, [u32; 8]>(&data).to_vec()
    }
}
