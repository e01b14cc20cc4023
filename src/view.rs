//! What each GI camera owns in the render world: its settings (extracted), its uniform, its
//! textures, and the common bind group (`@group(0)` of `shaders/common.wgsl`) every pass reads.

use bevy::{
    core_pipeline::prepass::ViewPrepassTextures,
    light::{AmbientLight, EnvironmentMapLight, GlobalAmbientLight},
    prelude::*,
    render::{
        Extract,
        camera::ExtractedCamera,
        render_asset::RenderAssets,
        render_resource::{
            BindGroup, BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            DynamicUniformBuffer, Extent3d, PipelineCache, SamplerBindingType, ShaderStages,
            ShaderType, TextureDescriptor, TextureDimension, TextureFormat, TextureSampleType,
            TextureUsages, TextureView, TextureViewDescriptor,
            binding_types::{
                sampler, storage_buffer_read_only_sized, texture_2d, texture_cube,
                texture_depth_2d, uniform_buffer,
            },
        },
        renderer::{RenderDevice, RenderQueue},
        sync_world::RenderEntity,
        texture::{CachedTexture, FallbackImage, GpuImage, TextureCache},
        view::{ViewUniform, ViewUniforms},
    },
};

use crate::{
    environment::EnvironmentDiffuseForGi,
    features::ViewFeatures,
    reference::{ReferenceAccumulation, TracedGiReference},
    scene::{extract::GpuScene, lights::GpuLights},
    settings::{FarFilter, TracedGi},
    stats::TracedGiStats,
};

/// Format of the far irradiance textures: HDR colour, linear depth in alpha.
pub const FAR_IRRADIANCE_FORMAT: TextureFormat = TextureFormat::Rgba16Float;
/// Format of the AO texture (r32float: the narrowest single-channel storage format WebGPU has).
pub const AO_FORMAT: TextureFormat = TextureFormat::R32Float;

/// The uniform of `shaders/common.wgsl` (`TracedGiSettings`).
#[derive(Clone, Copy, Debug, Default, ShaderType)]
pub struct TracedGiUniform {
    /// Far rays per traced pixel.
    pub rays_per_pixel: u32,
    /// View pixels per traced pixel along each axis.
    pub trace_scale: u32,
    /// [`crate::settings::DebugView::shader_index`].
    pub debug_view: u32,
    /// Entries of the light list.
    pub light_count: u32,
    /// Far rays blocked closer than this are left out of the far average (AO covers them).
    pub far_tmin: f32,
    /// HBAO radius, world units.
    pub hbao_radius: f32,
    /// HBAO directions.
    pub hbao_directions: u32,
    /// HBAO steps per direction.
    pub hbao_steps: u32,
    /// HBAO strength (0 = off).
    pub hbao_strength: f32,
    /// Scale of the indirect term.
    pub intensity: f32,
    /// Frame counter: the ray sequence advances with it.
    pub frame: u32,
    /// Mip levels of the filter (0 = unfiltered).
    pub filter_levels: u32,
    /// 1 when the far field is traced this frame; 0 when nothing gives it light (then it is 0).
    pub far_field: u32,
    /// Reference mode: path vertices per reference path; 0 when the method runs.
    pub reference_bounces: u32,
    /// Reference mode: paths per pixel each dispatch adds (1, or 0 to only write the output).
    pub reference_samples: u32,
    /// Reference mode: seed of its random numbers.
    pub reference_seed: u32,
    /// Radiance of the sky seen by rays that miss, physical units (without an environment map).
    pub sky_radiance: Vec3,
    /// The view's `EnvironmentMapLight` intensity; 0 without one (or before it loads).
    pub environment_intensity: f32,
    /// World direction → cubemap direction.
    pub environment_rotation: Mat3,
}

/// A GI camera's settings in the render world, with what extraction adds to them.
#[derive(Component, Clone, Debug)]
pub struct ExtractedTracedGi {
    /// The camera's settings.
    pub settings: TracedGi,
    /// Radiance of the uniform sky (the view's ambient light: colour × brightness).
    pub sky_radiance: Vec3,
    /// The view's `EnvironmentMapLight`: diffuse map, intensity, rotation.
    pub environment: Option<(AssetId<Image>, f32, Quat)>,
    /// The camera's reference settings: the reference replaces the method when present.
    pub reference: Option<TracedGiReference>,
}

/// Marks a camera whose Bevy ambient light we zeroed: with GI on, the traced sky replaces it.
#[derive(Component)]
pub struct AmbientSuppressed;

/// What extraction reads of a camera.
type GiCamera = (
    RenderEntity,
    &'static Camera,
    Option<&'static TracedGi>,
    Option<&'static AmbientLight>,
    Option<&'static EnvironmentMapLight>,
    Option<&'static EnvironmentDiffuseForGi>,
    Option<&'static TracedGiReference>,
);

/// Copies every 3D camera's GI state into the render world. With GI on, Bevy's own ambient light
/// is turned off for that view (`AmbientLight { brightness: 0 }`), so the sky is not counted
/// twice; it is restored when GI goes off.
pub fn extract_traced_gi(
    mut commands: Commands,
    cameras: Extract<Query<GiCamera, With<Camera3d>>>,
    global_ambient: Extract<Res<GlobalAmbientLight>>,
    suppressed: Query<(), With<AmbientSuppressed>>,
    scene: Option<Res<GpuScene>>,
) {
    // A scene the adapter cannot hold turns GI off whole: Bevy's ambient light stays on then.
    let scene_ok = scene.is_none_or(|s| s.error.is_none());
    for (entity, camera, gi, ambient, environment, held_diffuse, reference) in &cameras {
        let on = scene_ok && camera.is_active && gi.is_some_and(|g| g.enabled);
        let mut target = commands.entity(entity);
        if on {
            let (color, brightness) = match ambient {
                Some(a) => (a.color, a.brightness),
                None => (global_ambient.color, global_ambient.brightness),
            };
            target.insert((
                ExtractedTracedGi {
                    settings: gi.unwrap().clone(),
                    sky_radiance: color.to_linear().to_vec3() * brightness,
                    // The camera's own diffuse map (held aside while Bevy sees a black one).
                    environment: environment.map(|e| {
                        let diffuse = held_diffuse.map_or(e.diffuse_map.id(), |h| h.0.id());
                        (diffuse, e.intensity, e.rotation)
                    }),
                    reference: reference.cloned(),
                },
                AmbientLight {
                    brightness: 0.0,
                    ..default()
                },
                AmbientSuppressed,
            ));
        } else {
            target.remove::<(
                ExtractedTracedGi,
                TracedGiViewTextures,
                TracedGiViewBindGroup,
                TracedGiUniformOffset,
            )>();
            if suppressed.contains(entity) {
                target.remove::<AmbientSuppressed>();
                // Bevy's extraction re-inserts the camera's own AmbientLight each frame, if any.
                if ambient.is_none() {
                    target.remove::<AmbientLight>();
                }
            }
        }
    }
}

/// A view's GI textures.
#[derive(Component)]
pub struct TracedGiViewTextures {
    /// HBAO visibility, full resolution.
    pub ao: CachedTexture,
    /// Raw far irradiance, trace resolution.
    pub far_raw: CachedTexture,
    /// The filter's mip chain (absent without a filter).
    pub far_mips: Option<(CachedTexture, Vec<TextureView>)>,
    /// Filtered far irradiance, full resolution (absent without a filter).
    pub far_filtered: Option<CachedTexture>,
    /// Traced pixels.
    pub trace_size: UVec2,
}

/// The texture sizes a view of `size` needs: (trace size, mip-chain base size and level count).
pub fn texture_layout(size: UVec2, settings: &TracedGi) -> (UVec2, Option<(UVec2, u32)>) {
    let scale = settings.trace_resolution.scale();
    let trace = (size + scale - 1) / scale;
    let mips = match settings.filter {
        FarFilter::None => None,
        // Down to 1/16 of the view: 4 levels from a full-resolution trace, 3 from half, 2 from
        // quarter; level 0 is half the trace size.
        FarFilter::MipBlur => {
            let base = ((trace + 1) / 2).max(UVec2::ONE);
            // A texture has at most log2(largest side) + 1 levels: tiny views get fewer.
            let levels = (16 / scale).ilog2().min(base.max_element().ilog2() + 1);
            Some((base, levels))
        }
    };
    (trace, mips)
}

/// Size of mip `level` of a texture whose level 0 is `base` (as wgpu sizes mips).
pub fn mip_size(base: UVec2, level: u32) -> UVec2 {
    (base >> level).max(UVec2::ONE)
}

/// GPU bytes of a view's GI textures, per view pixel: what the settings cost in memory.
pub fn texture_bytes_per_pixel(size: UVec2, settings: &TracedGi) -> f64 {
    let (trace, mips) = texture_layout(size, settings);
    let px = |s: UVec2| (s.x as u64 * s.y as u64) as f64;
    let mut bytes = px(size) * 4.0 + px(trace) * 8.0;
    if let Some((base, levels)) = mips {
        bytes += (0..levels)
            .map(|l| px(mip_size(base, l)) * 8.0)
            .sum::<f64>();
        bytes += px(size) * 8.0;
    }
    bytes / px(size)
}

fn storage_texture(
    cache: &mut TextureCache,
    device: &RenderDevice,
    label: &'static str,
    size: UVec2,
    format: TextureFormat,
    mips: u32,
) -> CachedTexture {
    cache.get(
        device,
        TextureDescriptor {
            label: Some(label),
            size: Extent3d {
                width: size.x.max(1),
                height: size.y.max(1),
                depth_or_array_layers: 1,
            },
            mip_level_count: mips,
            sample_count: 1,
            dimension: TextureDimension::D2,
            format,
            usage: TextureUsages::STORAGE_BINDING | TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
    )
}

/// Per-view uniform buffer of all GI views.
#[derive(Resource, Default)]
pub struct TracedGiUniforms(pub DynamicUniformBuffer<TracedGiUniform>);

/// Offset of a view's [`TracedGiUniform`] in [`TracedGiUniforms`].
#[derive(Component)]
pub struct TracedGiUniformOffset(pub u32);

/// What preparing a GI view reads.
type ViewToPrepare = (
    Entity,
    &'static ExtractedCamera,
    &'static ExtractedTracedGi,
    Option<&'static ReferenceAccumulation>,
    Option<&'static ViewFeatures>,
);

/// Allocates each GI view's textures and writes its uniform.
#[allow(clippy::too_many_arguments)]
pub fn prepare_traced_gi_views(
    mut commands: Commands,
    views: Query<ViewToPrepare>,
    mut texture_cache: ResMut<TextureCache>,
    mut uniforms: ResMut<TracedGiUniforms>,
    lights: Res<GpuLights>,
    images: Res<RenderAssets<GpuImage>>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    stats: Res<TracedGiStats>,
    mut frame: Local<u32>,
) {
    *frame = frame.wrapping_add(1);
    uniforms.0.clear();
    for (entity, camera, gi, reference, features) in &views {
        let Some(size) = camera.physical_viewport_size else {
            continue;
        };
        let s = &gi.settings;
        let (trace_size, mips) = texture_layout(size, s);
        let ao = storage_texture(
            &mut texture_cache,
            &device,
            "traced_gi_ao",
            size,
            AO_FORMAT,
            1,
        );
        let far_raw = storage_texture(
            &mut texture_cache,
            &device,
            "traced_gi_far_raw",
            trace_size,
            FAR_IRRADIANCE_FORMAT,
            1,
        );
        let (far_mips, far_filtered) = match mips {
            Some((base, levels)) => {
                let chain = storage_texture(
                    &mut texture_cache,
                    &device,
                    "traced_gi_far_mips",
                    base,
                    FAR_IRRADIANCE_FORMAT,
                    levels,
                );
                let views = (0..levels)
                    .map(|level| {
                        chain.texture.create_view(&TextureViewDescriptor {
                            label: Some("traced_gi_far_mip"),
                            base_mip_level: level,
                            mip_level_count: Some(1),
                            ..default()
                        })
                    })
                    .collect();
                let filtered = storage_texture(
                    &mut texture_cache,
                    &device,
                    "traced_gi_far_filtered",
                    size,
                    FAR_IRRADIANCE_FORMAT,
                    1,
                );
                (Some((chain, views)), Some(filtered))
            }
            None => (None, None),
        };
        let ao_on = s.hbao.strength > 0.0;
        // An environment map counts once its image is on the GPU.
        let (environment_intensity, environment_rotation) = match gi.environment {
            Some((id, intensity, rotation)) if images.get(id).is_some() => {
                (intensity.max(0.0), Mat3::from_quat(rotation.inverse()))
            }
            _ => (0.0, Mat3::IDENTITY),
        };
        let offset = uniforms.0.push(&TracedGiUniform {
            rays_per_pixel: s.clamped_rays_per_pixel(),
            trace_scale: s.trace_resolution.scale(),
            debug_view: s.debug_view.shader_index(),
            light_count: lights.count(),
            far_tmin: if ao_on { s.hbao.radius.max(0.0) } else { 0.0 },
            hbao_radius: s.hbao.radius.max(1e-6),
            hbao_directions: s.hbao.directions.clamp(1, 32),
            hbao_steps: s.hbao.steps.clamp(1, 32),
            hbao_strength: s.hbao.strength.max(0.0),
            intensity: s.intensity.max(0.0),
            frame: *frame,
            filter_levels: mips.map_or(0, |m| m.1),
            far_field: features.is_none_or(|f| f.trace) as u32,
            reference_bounces: match (&gi.reference, reference) {
                (Some(r), Some(_)) => r.clamped_bounces(),
                _ => 0,
            },
            // Each of the frame's dispatches adds one path (src/reference/mod.rs).
            reference_samples: reference.map_or(0, |r| r.frame_samples.min(1)),
            reference_seed: gi.reference.as_ref().map_or(0, |r| r.seed),
            sky_radiance: gi.sky_radiance,
            environment_intensity,
            environment_rotation,
        });
        commands.entity(entity).insert((
            TracedGiViewTextures {
                ao,
                far_raw,
                far_mips,
                far_filtered,
                trace_size,
            },
            TracedGiUniformOffset(offset),
        ));
    }
    uniforms.0.write_buffer(&device, &queue);
    if let Some(buffer) = uniforms.0.buffer() {
        stats.uploaded(buffer.size(), false);
    }
}

/// Layout of `@group(0)` in `shaders/common.wgsl` and `hit_shading.wgsl`.
pub fn common_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_common",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE | ShaderStages::FRAGMENT,
            (
                uniform_buffer::<ViewUniform>(true),
                uniform_buffer::<TracedGiUniform>(true),
                texture_depth_2d(),
                texture_2d(TextureSampleType::Float { filterable: false }),
                texture_2d(TextureSampleType::Uint),
                storage_buffer_read_only_sized(false, None),
                texture_cube(TextureSampleType::Float { filterable: true }),
                sampler(SamplerBindingType::Filtering),
            ),
        ),
    )
}

/// A view's `@group(0)`.
#[derive(Component)]
pub struct TracedGiViewBindGroup(pub BindGroup);

/// Builds each GI view's common bind group.
#[allow(clippy::too_many_arguments)]
pub fn prepare_traced_gi_bind_groups(
    mut commands: Commands,
    views: Query<(Entity, &ViewPrepassTextures, &ExtractedTracedGi)>,
    images: Res<RenderAssets<GpuImage>>,
    fallback: Res<FallbackImage>,
    view_uniforms: Res<ViewUniforms>,
    uniforms: Res<TracedGiUniforms>,
    lights: Res<GpuLights>,
    device: Res<RenderDevice>,
    pipeline_cache: Res<PipelineCache>,
) {
    let (Some(view_binding), Some(settings_binding), Some(lights_buffer)) = (
        view_uniforms.uniforms.binding(),
        uniforms.0.binding(),
        lights.buffer.as_ref(),
    ) else {
        return;
    };
    let layout = pipeline_cache.get_bind_group_layout(&common_layout());
    for (entity, prepass, gi) in &views {
        let environment = gi
            .environment
            .and_then(|(id, _, _)| images.get(id))
            .unwrap_or(&fallback.cube);
        let (Some(depth), Some(normal), Some(gbuffer)) = (
            prepass.depth_view(),
            prepass.normal_view(),
            prepass.deferred_view(),
        ) else {
            continue;
        };
        let bind_group = device.create_bind_group(
            "traced_gi_common",
            &layout,
            &BindGroupEntries::sequential((
                view_binding.clone(),
                settings_binding.clone(),
                depth,
                normal,
                gbuffer,
                lights_buffer.as_entire_binding(),
                &environment.texture_view,
                &environment.sampler,
            )),
        );
        commands
            .entity(entity)
            .insert(TracedGiViewBindGroup(bind_group));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::TraceResolution;

    #[test]
    fn gi_textures_fit_32_bytes_per_pixel() {
        let size = UVec2::new(1920, 1080);
        for (res, filter) in [
            (TraceResolution::Full, FarFilter::MipBlur),
            (TraceResolution::Half, FarFilter::MipBlur),
            (TraceResolution::Quarter, FarFilter::MipBlur),
            (TraceResolution::Full, FarFilter::None),
        ] {
            let s = TracedGi {
                trace_resolution: res,
                filter,
                ..default()
            };
            let b = texture_bytes_per_pixel(size, &s);
            assert!(b <= 32.0, "{res:?} {filter:?}: {b} bytes per pixel");
        }
        let full = TracedGi {
            trace_resolution: TraceResolution::Full,
            ..default()
        };
        // AO 4 + raw 8 + mips 8·(1/4 + 1/16 + 1/64 + 1/256) + filtered 8.
        assert!((texture_bytes_per_pixel(size, &full) - 22.66).abs() < 0.05);
    }
}
