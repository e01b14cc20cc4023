//! Bevy's extracted lights → the GPU light list the hit shading reads (`shaders/render/hit_shading.wgsl`).
//!
//! Units are Bevy's own, converted as bevy_pbr converts them for its direct lighting, so traced
//! bounces and Bevy's direct light agree: directional lights carry colour × illuminance (lux),
//! point and spot lights colour × intensity in lm / 4π sr (Bevy divides lumens by 4π at
//! extraction), with Bevy's range falloff and spot cone.

use bevy::{
    pbr::{ExtractedDirectionalLight, ExtractedPointLight},
    prelude::*,
    render::{
        render_resource::{Buffer, BufferDescriptor, BufferUsages},
        renderer::{RenderDevice, RenderQueue},
    },
};
use bytemuck::{Pod, Zeroable};

/// One light as the GPU reads it (64 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuLight {
    /// Directional: unit direction towards the light. Point and spot: world position.
    pub position_or_direction: [f32; 3],
    /// 0 directional, 1 point, 2 spot.
    pub kind: u32,
    /// Colour × illuminance (directional) or × intensity in lm / 4π sr (point, spot).
    pub color: [f32; 3],
    /// 1 / range² (point and spot; 0 for directional).
    pub inverse_range_squared: f32,
    /// Spot: the direction the light points to.
    pub spot_direction: [f32; 3],
    /// Spot: Bevy's angular falloff scale, 1 / (cos inner − cos outer).
    pub spot_scale: f32,
    /// Spot: Bevy's angular falloff offset, −cos outer × scale.
    pub spot_offset: f32,
    /// The light's radius (shadow rays stop short of it).
    pub radius: f32,
    /// Whether shadow rays are traced for it (Bevy's `shadow_maps_enabled`).
    pub casts_shadows: u32,
    /// Padding to 16 bytes.
    pub _pad: u32,
}

impl GpuLight {
    /// [`Self::kind`] of a directional light (`LIGHT_DIRECTIONAL` in WGSL).
    pub const DIRECTIONAL: u32 = 0;
    /// [`Self::kind`] of a point light.
    pub const POINT: u32 = 1;
    /// [`Self::kind`] of a spot light.
    pub const SPOT: u32 = 2;

    /// A directional light as Bevy lights with it.
    pub fn directional(light: &ExtractedDirectionalLight) -> Self {
        Self {
            position_or_direction: light.transform.back().to_array(),
            kind: Self::DIRECTIONAL,
            color: (light.color.to_vec3() * light.illuminance).to_array(),
            casts_shadows: light.shadow_maps_enabled as u32,
            ..Default::default()
        }
    }

    /// A point or spot light as Bevy lights with it.
    pub fn point_or_spot(light: &ExtractedPointLight) -> Self {
        let mut gpu = Self {
            position_or_direction: light.transform.translation().to_array(),
            kind: Self::POINT,
            color: (light.color.to_vec3() * light.intensity).to_array(),
            inverse_range_squared: 1.0 / (light.range * light.range).max(f32::MIN_POSITIVE),
            radius: light.radius,
            casts_shadows: light.shadow_maps_enabled as u32,
            ..Default::default()
        };
        if let Some((inner, outer)) = light.spot_light_angles {
            let cos_outer = outer.cos();
            let scale = 1.0 / (inner.cos() - cos_outer).max(1e-4);
            gpu.kind = Self::SPOT;
            gpu.spot_direction = light.transform.forward().to_array();
            gpu.spot_scale = scale;
            gpu.spot_offset = -cos_outer * scale;
        }
        gpu
    }
}

/// The light list on the GPU (render world). Re-uploaded only when a light changes.
#[derive(Resource, Default)]
pub struct GpuLights {
    /// What was uploaded.
    pub lights: Vec<GpuLight>,
    /// The storage buffer (at least one entry: WGSL arrays cannot be empty).
    pub buffer: Option<Buffer>,
    /// Counts uploads: it changes exactly when the light list does.
    pub generation: u64,
    /// Bytes uploaded so far (what the frame stats take differences of).
    pub uploaded_bytes: u64,
}

impl GpuLights {
    /// Number of real lights.
    pub fn count(&self) -> u32 {
        self.lights.len() as u32
    }
}

/// Gathers Bevy's extracted lights into [`GpuLights`].
pub fn prepare_gpu_lights(
    directional: Query<&ExtractedDirectionalLight>,
    points: Query<&ExtractedPointLight>,
    mut gpu: ResMut<GpuLights>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    let lights: Vec<GpuLight> = directional
        .iter()
        .map(GpuLight::directional)
        .chain(points.iter().map(GpuLight::point_or_spot))
        .collect();
    if gpu.buffer.is_some() && lights == gpu.lights {
        return;
    }
    let entries = lights.len().max(1);
    let bytes = (entries * size_of::<GpuLight>()) as u64;
    if gpu.buffer.as_ref().is_none_or(|b| b.size() < bytes) {
        gpu.buffer = Some(device.create_buffer(&BufferDescriptor {
            label: Some("traced_gi_lights"),
            size: bytes,
            usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }));
    }
    let mut data = lights.clone();
    if data.is_empty() {
        data.push(GpuLight::default());
    }
    queue.write_buffer(gpu.buffer.as_ref().unwrap(), 0, bytemuck::cast_slice(&data));
    gpu.uploaded_bytes += bytes;
    gpu.lights = lights;
    gpu.generation += 1;
}
