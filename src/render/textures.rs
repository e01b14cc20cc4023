//! A GI view's textures: sizes per trace resolution and filter, their memory per pixel, and the
//! system that allocates them from Bevy's texture cache.

use bevy::{
    prelude::*,
    render::{
        camera::ExtractedCamera,
        render_resource::{
            Extent3d, TextureDescriptor, TextureDimension, TextureFormat, TextureUsages,
            TextureView, TextureViewDescriptor,
        },
        renderer::RenderDevice,
        texture::{CachedTexture, TextureCache},
    },
};

use super::view::ExtractedTracedGi;
use crate::settings::{FarFilter, TracedGi};

/// Format of the far irradiance textures: HDR colour, linear depth in alpha.
pub const FAR_IRRADIANCE_FORMAT: TextureFormat = TextureFormat::Rgba16Float;
/// Format of the AO texture (r32float: the narrowest single-channel storage format WebGPU has).
pub const AO_FORMAT: TextureFormat = TextureFormat::R32Float;

/// A view's GI textures.
#[derive(Component)]
pub struct TracedGiViewTextures {
    /// HBAO visibility, full resolution.
    pub ao: CachedTexture,
    /// Raw far irradiance, trace resolution.
    pub far_raw: CachedTexture,
    /// The filter's mip chain (absent without a filter).
    pub far_mips: Option<MipChain>,
    /// Filtered far irradiance, full resolution (absent without a filter).
    pub far_filtered: Option<CachedTexture>,
    /// Traced pixels.
    pub trace_size: UVec2,
    /// History for temporal passes (a denoiser's accumulation): `None` until a pass asks for it.
    pub history: Option<HistoryPair>,
}

/// A texture with all its mip levels and a view of each level.
pub struct MipChain {
    /// The texture.
    pub texture: CachedTexture,
    /// One view per level, level 0 first.
    pub levels: Vec<TextureView>,
}

/// Last frame's and this frame's version of a temporal quantity, swapped each frame (as Bevy's
/// TAA keeps its history): passes read `read` and write `write`.
pub struct HistoryPair {
    /// What the previous frame wrote.
    pub read: CachedTexture,
    /// What this frame writes.
    pub write: CachedTexture,
}

impl HistoryPair {
    /// Two textures of `size` and `format` from the cache, swapped on frame parity: the one
    /// written this frame is read the next. The labels keep the cache from handing out one
    /// texture twice.
    pub fn from_cache(
        cache: &mut TextureCache,
        device: &RenderDevice,
        labels: [&'static str; 2],
        size: UVec2,
        format: TextureFormat,
        frame: u32,
    ) -> Self {
        let a = storage_texture(cache, device, labels[0], size, format, 1);
        let b = storage_texture(cache, device, labels[1], size, format, 1);
        if frame.is_multiple_of(2) {
            Self { read: a, write: b }
        } else {
            Self { read: b, write: a }
        }
    }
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

/// Allocates each GI view's textures.
pub fn prepare_view_textures(
    mut commands: Commands,
    views: Query<(Entity, &ExtractedCamera, &ExtractedTracedGi)>,
    mut texture_cache: ResMut<TextureCache>,
    device: Res<RenderDevice>,
) {
    for (entity, camera, gi) in &views {
        let Some(size) = camera.physical_viewport_size else {
            continue;
        };
        let (trace_size, mips) = texture_layout(size, &gi.settings);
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
                let texture = storage_texture(
                    &mut texture_cache,
                    &device,
                    "traced_gi_far_mips",
                    base,
                    FAR_IRRADIANCE_FORMAT,
                    levels,
                );
                let levels = (0..levels)
                    .map(|level| {
                        texture.texture.create_view(&TextureViewDescriptor {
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
                (Some(MipChain { texture, levels }), Some(filtered))
            }
            None => (None, None),
        };
        commands.entity(entity).insert(TracedGiViewTextures {
            ao,
            far_raw,
            far_mips,
            far_filtered,
            trace_size,
            history: None,
        });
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
