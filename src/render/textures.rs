//! A GI view's textures: sizes per trace resolution and filter, their memory per pixel, and the
//! system that allocates them from Bevy's texture cache.

use bevy::{
    prelude::*,
    render::{
        camera::ExtractedCamera,
        render_resource::{
            Buffer, BufferDescriptor, BufferUsages, CommandEncoder, Extent3d, TexelCopyBufferInfo,
            TexelCopyBufferLayout, Texture, TextureDescriptor, TextureDimension, TextureFormat,
            TextureUsages, TextureView, TextureViewDescriptor,
        },
        renderer::{RenderDevice, RenderQueue},
        texture::{CachedTexture, TextureCache},
    },
};

use super::view::ExtractedTracedGi;
use crate::settings::{FarFilter, TracedGi};

/// Format of the far irradiance textures: HDR colour, linear depth in alpha.
pub const FAR_IRRADIANCE_FORMAT: TextureFormat = TextureFormat::Rgba16Float;
/// Format of the AO texture (r32float: the narrowest single-channel storage format WebGPU has).
pub const AO_FORMAT: TextureFormat = TextureFormat::R32Float;
/// Format of the spatiotemporal filter's luminance moments and guide (mean, mean square, depth,
/// packed normal): 32-bit, since the mean square of fp16-range luminance overflows fp16.
pub const FAR_MOMENTS_FORMAT: TextureFormat = TextureFormat::Rgba32Float;
/// Format of the spatiotemporal filter's irradiance history (and its length in alpha): 32-bit.
/// A moving average kept in fp16 drifts: a driver may convert to fp16 rounding toward zero
/// (Vulkan allows it; lavapipe does), half an ulp lost per frame, which α = 1/32 turns into 16
/// ulps in the steady state: the white furnace's temporal accumulation sat 1.1% low after 240
/// frames (0.4946 for 0.5), 0.15% with this format (the fp16 of the single writes).
pub const FAR_HISTORY_FORMAT: TextureFormat = TextureFormat::Rgba32Float;
/// Format of the near field's history (`src/gi/near_field/history.rs`): visibility (12 bits),
/// frames (4) and linear depth (fp16) in one 32-bit texel (WebGPU has no two-channel 16-bit
/// storage format).
pub const NEAR_FIELD_HISTORY_FORMAT: TextureFormat = TextureFormat::R32Uint;
/// Bytes per view pixel of the near field's history (last frame's and this frame's).
pub const NEAR_FIELD_HISTORY_BYTES_PER_PIXEL: f64 = 2.0 * 4.0;
/// Format of the spatiotemporal filter's guided texels, the temporal pass's output and each
/// à-trous level's: irradiance and its standard deviation as fp16 pairs with the pixel's depth
/// and normal, so that a filter tap is one load (`Guided` in the shader).
pub const FAR_GUIDED_FORMAT: TextureFormat = TextureFormat::Rgba32Uint;
/// Bytes per traced pixel of the spatiotemporal filter's own textures: history of irradiance
/// and of moments (two Rgba32Float each), and the à-trous ping-pong (two Rgba32Uint).
pub const SPATIOTEMPORAL_BYTES_PER_TRACED_PIXEL: f64 = 2.0 * 16.0 + 2.0 * 16.0 + 2.0 * 16.0;

/// Full-resolution pixels a view's list of unresolved pixels holds, per pixel of the view: the
/// pixels that no traced pixel knows the light of (a 1 cm rim, a thin pole, the glow beside an
/// emitter's edge) lie along edges, a small share of the view.
pub const UNRESOLVED_PER_PIXEL: u32 = 16;
/// Bytes per view pixel of that list and its entries' history: a 32-bit entry and an fp16
/// RGBA history texel per [`UNRESOLVED_PER_PIXEL`] pixels.
pub const UNRESOLVED_BYTES_PER_PIXEL: f64 = (4.0 + 8.0) / UNRESOLVED_PER_PIXEL as f64;
/// Entries in a row of the list's texture.
pub const UNRESOLVED_ROW: u32 = 64;

/// A spatiotemporal view's list of unresolved pixels: those whose light no traced pixel around
/// them knows, which the filter's upsample lists (`upsample` in
/// `shaders/gi/filter/spatiotemporal/upsample.wgsl`) and the far trace then traces at full resolution
/// (`far_trace_unresolved` in `shaders/gi/far_trace.wgsl`). The entries (x | y << 16) are texels
/// of an r32uint texture from its second row on, [`UNRESOLVED_ROW`] a row; the upsample counts
/// them in a storage buffer (atomics need one), which is zeroed before each frame and copied
/// into the texture's first texel for the trace, which then binds no storage buffer for the
/// list (its stage has WebGPU's 8 already). The upsample also counts the 8 × 8 workgroups that
/// cover the listed entries (a row of workgroups per 8 rows of the list) into
/// [`Self::dispatch`]: the trace of the unresolved pixels and the gather of their history are
/// indirect dispatches over those rows alone, not over the whole capacity.
///
/// An unresolved pixel has no traced pixel's history to lean on: it keeps its own in the view's
/// [`PersistentFarFiltered`], where the upsample leaves it. After the upsample, the filter
/// gathers into [`Self::history`] (an entry's texel, as its list texel but a row up) what each
/// listed pixel's surface left there last frame, where it was on screen then (within a tenth of
/// a pixel of a pixel's centre: a still view), if it was unresolved then too and is the same
/// surface (`unresolved_history` in
/// `shaders/gi/filter/spatiotemporal/unresolved_history.wgsl`); the trace blends its new rays into that.
#[derive(Component)]
pub struct UnresolvedPixels {
    /// The count.
    pub count: Buffer,
    /// The indirect dispatch's workgroups over the listed entries: x, y, z.
    pub dispatch: Buffer,
    /// The entries, the count in texel (0, 0).
    pub list: Texture,
    /// A view of `list`.
    pub list_view: TextureView,
    /// Each entry's history: irradiance (rgb) and 1 in alpha where it has one (fp16), a texel
    /// per entry, as the entry's list texel but a row up.
    pub history: Texture,
    /// A view of `history`.
    pub history_view: TextureView,
    /// Entries it holds at most.
    pub capacity: u32,
}

impl UnresolvedPixels {
    /// Bytes of the count's buffer.
    pub const COUNT_BYTES: u64 = 16;

    /// The capacity of a view of `size`: a whole number of rows, as many as a texture of
    /// `max_rows` rows (the device's largest 2D texture) leaves after the count's (8,192 in
    /// WebGPU: a view past about 4K lists fewer than one pixel in 16).
    pub fn capacity_for(size: UVec2, max_rows: u32) -> u32 {
        (size.x * size.y)
            .div_ceil(UNRESOLVED_PER_PIXEL)
            .next_multiple_of(UNRESOLVED_ROW)
            .min(max_rows.saturating_sub(1).max(1) * UNRESOLVED_ROW)
    }

    fn new(device: &RenderDevice, capacity: u32) -> Self {
        let count = device.create_buffer(&BufferDescriptor {
            label: Some("traced_gi_unresolved_count"),
            size: Self::COUNT_BYTES,
            usage: BufferUsages::STORAGE | BufferUsages::COPY_SRC | BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let dispatch = device.create_buffer(&BufferDescriptor {
            label: Some("traced_gi_unresolved_dispatch"),
            size: 12,
            usage: BufferUsages::STORAGE | BufferUsages::INDIRECT | BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut descriptor = storage_descriptor(
            "traced_gi_unresolved_pixels",
            UVec2::new(UNRESOLVED_ROW, 1 + capacity / UNRESOLVED_ROW),
            TextureFormat::R32Uint,
            1,
        );
        descriptor.usage |= TextureUsages::COPY_DST;
        let list = device.create_texture(&descriptor);
        let list_view = list.create_view(&TextureViewDescriptor::default());
        let history = device.create_texture(&storage_descriptor(
            "traced_gi_unresolved_history",
            Self::entry_texels_of(capacity),
            FAR_IRRADIANCE_FORMAT,
            1,
        ));
        let history_view = history.create_view(&TextureViewDescriptor::default());
        Self {
            count,
            dispatch,
            list,
            list_view,
            history,
            history_view,
            capacity,
        }
    }

    /// The list's texels that hold entries (all but the count's row).
    fn entry_texels_of(capacity: u32) -> UVec2 {
        UVec2::new(UNRESOLVED_ROW, capacity / UNRESOLVED_ROW)
    }

    /// The workgroups of an empty list's dispatch: a list row's 8 in x, none in y, one in z.
    pub const EMPTY_DISPATCH: [u32; 3] = [UNRESOLVED_ROW / 8, 0, 1];

    /// Empties the list for the frame.
    fn reset(&self, queue: &RenderQueue) {
        queue.write_buffer(&self.count, 0, &[0; Self::COUNT_BYTES as usize]);
        queue.write_buffer(
            &self.dispatch,
            0,
            bytemuck::cast_slice(&Self::EMPTY_DISPATCH),
        );
    }

    /// Copies the count into the list's first texel (after the upsample, before the trace).
    pub fn copy_count(&self, encoder: &mut CommandEncoder) {
        encoder.copy_buffer_to_texture(
            TexelCopyBufferInfo {
                buffer: &self.count,
                layout: TexelCopyBufferLayout::default(),
            },
            self.list.as_image_copy(),
            Extent3d {
                width: 1,
                height: 1,
                depth_or_array_layers: 1,
            },
        );
    }
}

/// Full-resolution pixels a view's list of edge pixels holds, per pixel of the view: where none
/// of the 2×2 traced pixels around a pixel is on its surface (along silhouettes and creases) or
/// one of them stands for an emitter's pixels, a share of the view.
pub const EDGE_PER_PIXEL: u32 = 4;
/// Bytes per view pixel of that list: a 32-bit entry per [`EDGE_PER_PIXEL`] pixels.
pub const EDGE_BYTES_PER_PIXEL: f64 = 4.0 / EDGE_PER_PIXEL as f64;

/// A spatiotemporal view's list of edge pixels: those its upsample (`upsample` in
/// `shaders/gi/filter/spatiotemporal/upsample.wgsl`) leaves to a closer look (`upsample_edges`: the
/// nearest traced pixel among the 4×4 around, the test beside an emitter), which runs as an
/// indirect dispatch over the entries alone. Two storage buffers, both reset before each frame:
/// the count and the entries (x | y << 16), and the dispatch's workgroups (x, y, z), which the
/// upsample counts as it lists (a dispatch may not bind the buffer it is dispatched by). A
/// pixel past a full list takes the 2×2's nearest traced pixel and is not tested beside an
/// emitter.
#[derive(Component)]
pub struct EdgePixels {
    /// The count, then the entries.
    pub list: Buffer,
    /// The indirect dispatch's workgroups.
    pub dispatch: Buffer,
    /// Entries it holds at most.
    pub capacity: u32,
}

impl EdgePixels {
    /// The workgroups of an empty list's dispatch: none in x, one in y and z.
    pub const EMPTY_DISPATCH: [u32; 3] = [0, 1, 1];

    /// The capacity of a view of `size`.
    pub fn capacity_for(size: UVec2) -> u32 {
        (size.x * size.y).div_ceil(EDGE_PER_PIXEL).max(1)
    }

    fn new(device: &RenderDevice, capacity: u32) -> Self {
        let buffer = |label, size, usage| {
            device.create_buffer(&BufferDescriptor {
                label: Some(label),
                size,
                usage: BufferUsages::STORAGE | BufferUsages::COPY_DST | usage,
                mapped_at_creation: false,
            })
        };
        Self {
            list: buffer(
                "traced_gi_edge_pixels",
                4 * (1 + capacity as u64),
                BufferUsages::empty(),
            ),
            dispatch: buffer("traced_gi_edge_pixels_dispatch", 12, BufferUsages::INDIRECT),
            capacity,
        }
    }

    /// Empties the list for the frame.
    fn reset(&self, queue: &RenderQueue) {
        queue.write_buffer(&self.list, 0, &[0; 4]);
        queue.write_buffer(
            &self.dispatch,
            0,
            bytemuck::cast_slice(&Self::EMPTY_DISPATCH),
        );
    }
}

/// A view's GI textures.
#[derive(Component)]
pub struct TracedGiViewTextures {
    /// The near field's visibility (HBAO's or ray-traced), full resolution.
    pub ao: CachedTexture,
    /// Raw far irradiance, trace resolution.
    pub far_raw: CachedTexture,
    /// The filter's mip chain (absent without a filter).
    pub far_mips: Option<MipChain>,
    /// Filtered far irradiance, full resolution (absent without a filter).
    pub far_filtered: Option<CachedTexture>,
    /// Traced pixels.
    pub trace_size: UVec2,
}

/// A spatiotemporal view's full-resolution filtered irradiance, owned by the view rather than
/// taken from the texture cache so that it keeps its contents from frame to frame: where the
/// upsample leaves an unresolved pixel, it holds what the pixel's own trace wrote last frame,
/// its history ([`UnresolvedPixels`]). New, it is zero: no history.
#[derive(Component)]
pub struct PersistentFarFiltered {
    /// The texture and its view.
    pub texture: CachedTexture,
}

impl PersistentFarFiltered {
    /// Pixels it holds.
    pub fn size(&self) -> UVec2 {
        let size = self.texture.texture.size();
        UVec2::new(size.width, size.height)
    }

    fn new(device: &RenderDevice, size: UVec2) -> Self {
        let texture = device.create_texture(&storage_descriptor(
            "traced_gi_far_filtered",
            size,
            FAR_IRRADIANCE_FORMAT,
            1,
        ));
        let default_view = texture.create_view(&TextureViewDescriptor::default());
        Self {
            texture: CachedTexture {
                texture,
                default_view,
            },
        }
    }
}

/// A texture with all its mip levels and a view of each level.
pub struct MipChain {
    /// The texture.
    pub texture: CachedTexture,
    /// One view per level, level 0 first.
    pub levels: Vec<TextureView>,
}

/// Last frame's and this frame's version of a temporal quantity, owned by one view (not from
/// the texture cache, which would hand one camera's history to another of the same size): passes
/// read [`Self::read`] and write [`Self::write`], and [`Self::swap`] turns this frame's output
/// into the next frame's history. New textures are zero, which temporal passes read as "no
/// history".
pub struct HistoryTextures {
    textures: [(Texture, TextureView); 2],
    current: usize,
}

impl HistoryTextures {
    /// Two textures of `size` and `format`, sampled and written as storage.
    pub fn new(
        device: &RenderDevice,
        label: &'static str,
        size: UVec2,
        format: TextureFormat,
    ) -> Self {
        let make = || {
            let texture = device.create_texture(&storage_descriptor(label, size, format, 1));
            let view = texture.create_view(&TextureViewDescriptor::default());
            (texture, view)
        };
        Self {
            textures: [make(), make()],
            current: 0,
        }
    }

    /// What the previous frame wrote.
    pub fn read(&self) -> &TextureView {
        &self.textures[1 - self.current].1
    }

    /// What this frame writes.
    pub fn write(&self) -> &TextureView {
        &self.textures[self.current].1
    }

    /// Makes this frame's output the history (call once per frame, before the passes).
    pub fn swap(&mut self) {
        self.current = 1 - self.current;
    }
}

/// The texture sizes a view of `size` needs: (trace size, mip-chain base size and level count).
pub fn texture_layout(size: UVec2, settings: &TracedGi) -> (UVec2, Option<(UVec2, u32)>) {
    let scale = settings.trace_resolution.scale();
    let trace = (size + scale - 1) / scale;
    let mips = match settings.filter {
        FarFilter::None | FarFilter::Spatiotemporal => None,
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
    // The near field runs, and keeps its history, at strength 0 only unspecialised.
    if settings.near_field.strength > 0.0 || !settings.specialize {
        bytes += px(size) * NEAR_FIELD_HISTORY_BYTES_PER_PIXEL;
    }
    if let Some((base, levels)) = mips {
        bytes += (0..levels)
            .map(|l| px(mip_size(base, l)) * 8.0)
            .sum::<f64>();
    }
    if settings.filter == FarFilter::Spatiotemporal {
        bytes += px(trace) * SPATIOTEMPORAL_BYTES_PER_TRACED_PIXEL;
    }
    if has_filtered_texture(settings.filter) {
        bytes += px(size) * 8.0;
    }
    if settings.filter == FarFilter::Spatiotemporal {
        bytes += px(size) * (UNRESOLVED_BYTES_PER_PIXEL + EDGE_BYTES_PER_PIXEL);
    }
    bytes / px(size)
}

/// Whether `filter` writes a full-resolution filtered texture (the composite reads it).
pub fn has_filtered_texture(filter: FarFilter) -> bool {
    filter != FarFilter::None
}

fn storage_texture(
    cache: &mut TextureCache,
    device: &RenderDevice,
    label: &'static str,
    size: UVec2,
    format: TextureFormat,
    mips: u32,
) -> CachedTexture {
    cache.get(device, storage_descriptor(label, size, format, mips))
}

/// A 2D texture passes sample and write as storage.
fn storage_descriptor(
    label: &'static str,
    size: UVec2,
    format: TextureFormat,
    mips: u32,
) -> TextureDescriptor<'static> {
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
    }
}

/// Keeps each spatiotemporal view's [`UnresolvedPixels`] and [`EdgePixels`] (made for its size)
/// and empties them for the frame; drops them from the others.
#[allow(clippy::type_complexity)]
pub fn prepare_unresolved_pixels(
    mut commands: Commands,
    views: Query<(
        Entity,
        &ExtractedCamera,
        &ExtractedTracedGi,
        Option<&UnresolvedPixels>,
        Option<&EdgePixels>,
    )>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    for (entity, camera, gi, list, edges) in &views {
        let size = camera
            .physical_viewport_size
            .filter(|_| gi.settings.filter == FarFilter::Spatiotemporal);
        let Some(size) = size else {
            if list.is_some() || edges.is_some() {
                commands
                    .entity(entity)
                    .remove::<(UnresolvedPixels, EdgePixels)>();
            }
            continue;
        };
        let edge_capacity = EdgePixels::capacity_for(size);
        match edges {
            Some(edges) if edges.capacity == edge_capacity => edges.reset(&queue),
            _ => {
                let edges = EdgePixels::new(&device, edge_capacity);
                edges.reset(&queue);
                commands.entity(entity).insert(edges);
            }
        }
        let capacity =
            UnresolvedPixels::capacity_for(size, device.limits().max_texture_dimension_2d);
        match list {
            Some(list) if list.capacity == capacity => list.reset(&queue),
            _ => {
                let list = UnresolvedPixels::new(&device, capacity);
                list.reset(&queue);
                commands.entity(entity).insert(list);
            }
        }
    }
}

/// Allocates each GI view's textures.
pub fn prepare_view_textures(
    mut commands: Commands,
    views: Query<(
        Entity,
        &ExtractedCamera,
        &ExtractedTracedGi,
        Option<&PersistentFarFiltered>,
    )>,
    stale: Query<Entity, (With<PersistentFarFiltered>, Without<ExtractedTracedGi>)>,
    mut texture_cache: ResMut<TextureCache>,
    device: Res<RenderDevice>,
) {
    for entity in &stale {
        commands.entity(entity).remove::<PersistentFarFiltered>();
    }
    for (entity, camera, gi, kept) in &views {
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
        let far_mips = mips.map(|(base, levels)| {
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
            MipChain { texture, levels }
        });
        let far_filtered = match gi.settings.filter {
            FarFilter::None => None,
            FarFilter::MipBlur => Some(storage_texture(
                &mut texture_cache,
                &device,
                "traced_gi_far_filtered",
                size,
                FAR_IRRADIANCE_FORMAT,
                1,
            )),
            FarFilter::Spatiotemporal => Some(match kept {
                // (A texture has at least 1×1.)
                Some(kept) if kept.size() == size.max(UVec2::ONE) => kept.texture.clone(),
                _ => {
                    let kept = PersistentFarFiltered::new(&device, size);
                    let texture = kept.texture.clone();
                    commands.entity(entity).insert(kept);
                    texture
                }
            }),
        };
        if kept.is_some() && gi.settings.filter != FarFilter::Spatiotemporal {
            commands.entity(entity).remove::<PersistentFarFiltered>();
        }
        commands.entity(entity).insert(TracedGiViewTextures {
            ao,
            far_raw,
            far_mips,
            far_filtered,
            trace_size,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::TraceResolution;

    #[test]
    fn the_unresolved_list_fits_the_largest_texture() {
        // An entry per 16 pixels up to the rows a texture has, one row for the count.
        assert_eq!(
            UnresolvedPixels::capacity_for(UVec2::new(320, 180), 8192),
            3648
        );
        assert_eq!(
            UnresolvedPixels::capacity_for(UVec2::new(7680, 4320), 8192),
            8191 * UNRESOLVED_ROW
        );
    }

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
        // The spatiotemporal filter at the default resolution: AO 4 + its history 8 + raw 2 + its
        // own 96 / 4 + filtered 8 + the list of unresolved pixels and their history 0.75 + the
        // list of edge pixels 1.
        let spatiotemporal = TracedGi {
            filter: FarFilter::Spatiotemporal,
            ..default()
        };
        let b = texture_bytes_per_pixel(size, &spatiotemporal);
        assert!(b <= 48.0, "spatiotemporal: {b} bytes per pixel");
        assert!(
            (b - 47.75).abs() < 0.05,
            "spatiotemporal: {b} bytes per pixel"
        );
        let full = TracedGi {
            trace_resolution: TraceResolution::Full,
            filter: FarFilter::MipBlur,
            ..default()
        };
        // AO 4 + its history 8 + raw 8 + mips 8·(1/4 + 1/16 + 1/64 + 1/256) + filtered 8.
        assert!((texture_bytes_per_pixel(size, &full) - 30.66).abs() < 0.05);
    }
}
