//! Material textures as ray hits read them: each base-colour and emissive texture of the scene's
//! materials resampled into one layer of a 2D array texture, [`TEXTURE_LAYER_SIZE`]² texels of
//! sRGB-encoded RGBA8 (`Rgba8UnormSrgb`, so the GPU decodes it as Bevy decodes base colour).
//!
//! One fixed, coarse resolution for every texture, with no mips: diffuse GI is low-frequency (a
//! far ray's hit is averaged with every other ray's and then filtered, so texture detail finer
//! than a few centimetres on a wall never shows in indirect light), and one size lets every
//! texture share one binding within WebGPU's limits (256 layers, [`MAX_TEXTURE_LAYERS`]). The
//! resampling is a box filter in linear colour (up to 4×4 reads of the source per texel), so a
//! layer's mean is its texture's. Texel values above 1 (HDR emissive textures) are clipped: the
//! material's factor carries the intensity.
//!
//! `shaders/scene/traversal.wgsl` samples the layers (`sample_texture`, `texture_alpha`) with
//! the same wrap modes and filtering as [`SceneTextures::sample`] and [`SceneTextures::alpha`].

use bevy::{
    color::{ColorToComponents, ColorToPacked, LinearRgba, Srgba},
    image::{
        Image, ImageAddressMode, ImageSampler, ImageSamplerDescriptor, TextureFormatPixelInfo,
    },
    math::{Vec2, Vec4},
};

use super::layout::{GpuTextureRef, NO_TEXTURE};

/// Texels along each side of a layer.
pub const TEXTURE_LAYER_SIZE: u32 = 64;

/// Layers at most: WebGPU's default `maxTextureArrayLayers`. Textures beyond them fall back to
/// their mean colour (with a warning).
pub const MAX_TEXTURE_LAYERS: u32 = 256;

/// Source reads per layer texel along each axis at most when a texture is shrunk.
const MAX_READS_PER_AXIS: u32 = 4;

/// How texture coordinates outside [0, 1] wrap, as the texture's sampler says (Bevy's
/// `ImageAddressMode`; a border colour is read as clamping).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TextureWrap {
    /// The edge texel repeats.
    #[default]
    Clamp = 0,
    /// The texture tiles.
    Repeat = 1,
    /// The texture tiles, every other copy mirrored.
    Mirror = 2,
}

impl TextureWrap {
    fn of(mode: ImageAddressMode) -> Self {
        match mode {
            ImageAddressMode::Repeat => Self::Repeat,
            ImageAddressMode::MirrorRepeat => Self::Mirror,
            ImageAddressMode::ClampToEdge | ImageAddressMode::ClampToBorder => Self::Clamp,
        }
    }

    /// The wrap modes along u and v of a sampler descriptor.
    pub fn of_descriptor(d: &ImageSamplerDescriptor) -> [Self; 2] {
        [Self::of(d.address_mode_u), Self::of(d.address_mode_v)]
    }

    /// The wrap modes along u and v of an image's sampler; `default` for Bevy's default
    /// sampler (`ImagePlugin::default_sampler`, which clamps unless the app says otherwise).
    pub fn of_sampler(sampler: &ImageSampler, default: [Self; 2]) -> [Self; 2] {
        match sampler {
            ImageSampler::Default => default,
            ImageSampler::Descriptor(d) => Self::of_descriptor(d),
        }
    }

    /// Texel `i` of a row of `n` wrapped into it (as `wrap_texel` in the WGSL).
    fn apply(self, i: i32, n: i32) -> i32 {
        match self {
            Self::Clamp => i.clamp(0, n - 1),
            Self::Repeat => i.rem_euclid(n),
            Self::Mirror => {
                let m = i.rem_euclid(2 * n);
                if m >= n { 2 * n - 1 - m } else { m }
            }
        }
    }
}

/// A texture reference: `layer` read with `wrap` along u and v.
pub fn texture_ref(layer: u32, wrap: [TextureWrap; 2]) -> GpuTextureRef {
    (layer & 0xffff) | ((wrap[0] as u32) << 16) | ((wrap[1] as u32) << 18)
}

fn layer_of(texture: GpuTextureRef) -> u32 {
    texture & 0xffff
}

fn wrap_of(texture: GpuTextureRef) -> [TextureWrap; 2] {
    let mode = |bits: u32| match bits & 3 {
        1 => TextureWrap::Repeat,
        2 => TextureWrap::Mirror,
        _ => TextureWrap::Clamp,
    };
    [mode(texture >> 16), mode(texture >> 18)]
}

/// A texture coordinate in texels, kept finite and where an `i32` holds its floor (a NaN or
/// huge coordinate reads texel 0, as in the WGSL).
fn texel_coordinate(uv: f32) -> f32 {
    let x = uv * TEXTURE_LAYER_SIZE as f32;
    if x.abs() < 1e7 { x } else { 0.0 }
}

/// The layers of a scene's textures.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneTextures {
    /// Texels, layer after layer, each row after row: sRGB-encoded colour, linear alpha.
    pub texels: Vec<[u8; 4]>,
    /// Each layer's mean, linear RGBA.
    pub means: Vec<Vec4>,
}

impl SceneTextures {
    /// Layers held.
    pub fn layers(&self) -> u32 {
        self.means.len() as u32
    }

    /// Bytes of texels (what the GPU texture takes).
    pub fn bytes(&self) -> u64 {
        (self.texels.len() * 4) as u64
    }

    /// Whether another layer fits under [`MAX_TEXTURE_LAYERS`].
    pub fn full(&self) -> bool {
        self.layers() >= MAX_TEXTURE_LAYERS
    }

    /// Adds `image` as a new layer and returns the layer, or `None` when its pixels are not on
    /// the CPU, its format cannot be read, or the layers are full.
    pub fn add_image(&mut self, image: &Image) -> Option<u32> {
        if self.full() {
            return None;
        }
        let texels = resample(image)?;
        Some(self.push_layer(texels))
    }

    /// Adds a layer of [`TEXTURE_LAYER_SIZE`]² texels (sRGB colour, linear alpha).
    pub fn push_layer(&mut self, texels: Vec<[u8; 4]>) -> u32 {
        assert_eq!(
            texels.len(),
            (TEXTURE_LAYER_SIZE * TEXTURE_LAYER_SIZE) as usize
        );
        let sum: Vec4 = texels.iter().map(|&t| decode(t)).sum();
        self.means.push(sum / texels.len() as f32);
        self.texels.extend(texels);
        self.layers() - 1
    }

    /// Replaces the texels of `layer` (its image changed), keeping its number.
    pub fn replace_layer(&mut self, layer: u32, texels: Vec<[u8; 4]>) {
        let n = (TEXTURE_LAYER_SIZE * TEXTURE_LAYER_SIZE) as usize;
        assert_eq!(texels.len(), n);
        let sum: Vec4 = texels.iter().map(|&t| decode(t)).sum();
        self.means[layer as usize] = sum / n as f32;
        self.texels[layer as usize * n..][..n].copy_from_slice(&texels);
    }

    fn texel(&self, layer: u32, wrap: [TextureWrap; 2], x: i32, y: i32) -> Vec4 {
        let n = TEXTURE_LAYER_SIZE as i32;
        let (x, y) = (wrap[0].apply(x, n), wrap[1].apply(y, n));
        let i = (layer as usize * (n * n) as usize) + (y * n + x) as usize;
        decode(self.texels[i])
    }

    /// Linear RGBA of `texture` at `uv`, bilinear between texel centres (white without a
    /// texture): as `sample_texture` in the WGSL.
    pub fn sample(&self, texture: GpuTextureRef, uv: Vec2) -> Vec4 {
        let layer = layer_of(texture);
        if layer == NO_TEXTURE || layer >= self.layers() {
            return Vec4::ONE;
        }
        let wrap = wrap_of(texture);
        let p = Vec2::new(texel_coordinate(uv.x), texel_coordinate(uv.y)) - 0.5;
        let i = p.floor();
        let f = p - i;
        let (x, y) = (i.x as i32, i.y as i32);
        let row = |y| {
            self.texel(layer, wrap, x, y)
                .lerp(self.texel(layer, wrap, x + 1, y), f.x)
        };
        row(y).lerp(row(y + 1), f.y)
    }

    /// Alpha of `texture` at `uv`, of the texel it falls in (1 without a texture): what the
    /// alpha test reads, as `texture_alpha` in the WGSL.
    pub fn alpha(&self, texture: GpuTextureRef, uv: Vec2) -> f32 {
        let layer = layer_of(texture);
        if layer == NO_TEXTURE || layer >= self.layers() {
            return 1.0;
        }
        let x = texel_coordinate(uv.x).floor() as i32;
        let y = texel_coordinate(uv.y).floor() as i32;
        self.texel(layer, wrap_of(texture), x, y).w
    }

    /// Mean linear RGBA of `texture` (white without one).
    pub fn mean(&self, texture: GpuTextureRef) -> Vec4 {
        self.means
            .get(layer_of(texture) as usize)
            .copied()
            .unwrap_or(Vec4::ONE)
    }
}

/// A stored texel as linear RGBA: how `Rgba8UnormSrgb` reads.
fn decode(t: [u8; 4]) -> Vec4 {
    let c = LinearRgba::from(Srgba::rgba_u8(t[0], t[1], t[2], 255));
    Vec4::new(c.red, c.green, c.blue, t[3] as f32 / 255.0)
}

/// Linear RGBA → a stored texel.
fn encode(c: Vec4) -> [u8; 4] {
    let srgb = Srgba::from(LinearRgba::rgb(c.x, c.y, c.z)).to_u8_array();
    [
        srgb[0],
        srgb[1],
        srgb[2],
        (c.w.clamp(0.0, 1.0) * 255.0).round() as u8,
    ]
}

/// The texels of an image that [`resample`] reads, copied out of it: at most
/// `(TEXTURE_LAYER_SIZE · 4)²` (256²) of them however large the image, so that resampling, which
/// decodes and filters them, can run off the main thread on a copy far smaller than the image.
#[derive(Clone, Debug)]
pub struct LayerSource(Image);

impl LayerSource {
    /// The texels of `image` a layer is resampled from, or `None` when its pixels are not on the
    /// CPU or its format has no fixed texel size (block-compressed: [`resample`] cannot read it
    /// either).
    pub fn of(image: &Image) -> Option<Self> {
        use bevy::{
            asset::RenderAssetUsages,
            math::UVec3,
            render::render_resource::{Extent3d, TextureDimension},
        };
        let (w, h) = (image.width(), image.height());
        let format = image.texture_descriptor.format;
        let texel_bytes = format.pixel_size().ok()?;
        if w == 0 || h == 0 || image.data.is_none() {
            return None;
        }
        // Where an axis has more texels than resampling reads, the grid it reads: texel k of
        // the copy is the source's k·w/(n·MAX_READS_PER_AXIS), the very texel `resample`'s
        // sub-sample k reads, so resampling the copy gives the image's layer exactly.
        let most = TEXTURE_LAYER_SIZE * MAX_READS_PER_AXIS;
        let (cw, ch) = (w.min(most), h.min(most));
        let mut data = Vec::with_capacity((cw * ch) as usize * texel_bytes);
        for y in 0..ch {
            let sy = (y as u64 * h as u64 / ch as u64) as u32;
            for x in 0..cw {
                let sx = (x as u64 * w as u64 / cw as u64) as u32;
                data.extend_from_slice(image.pixel_bytes(UVec3::new(sx, sy, 0)).ok()?);
            }
        }
        Some(Self(Image::new(
            Extent3d {
                width: cw,
                height: ch,
                depth_or_array_layers: 1,
            },
            TextureDimension::D2,
            data,
            format,
            RenderAssetUsages::MAIN_WORLD,
        )))
    }

    /// The layer: [`resample`] of the copied texels (the same as of the image).
    pub fn resample(&self) -> Option<Vec<[u8; 4]>> {
        resample(&self.0)
    }
}

/// `image` box-filtered to a layer, or `None` when its pixels cannot be read.
pub fn resample(image: &Image) -> Option<Vec<[u8; 4]>> {
    let (w, h) = (image.width(), image.height());
    if w == 0 || h == 0 || image.data.is_none() {
        return None;
    }
    let n = TEXTURE_LAYER_SIZE;
    // Reads per layer texel along each axis: enough to cover the source texels it spans (up to
    // MAX_READS_PER_AXIS), one where the texture is smaller than a layer.
    let (rx, ry) = (
        w.div_ceil(n).clamp(1, MAX_READS_PER_AXIS),
        h.div_ceil(n).clamp(1, MAX_READS_PER_AXIS),
    );
    let mut texels = Vec::with_capacity((n * n) as usize);
    for j in 0..n {
        for i in 0..n {
            let mut sum = Vec4::ZERO;
            for b in 0..ry {
                for a in 0..rx {
                    // The source texel under sub-sample (a, b) of layer texel (i, j).
                    let x = ((i * rx + a) as u64 * w as u64 / (n * rx) as u64) as u32;
                    let y = ((j * ry + b) as u64 * h as u64 / (n * ry) as u64) as u32;
                    let c = image.get_color_at(x, y).ok()?.to_linear();
                    let v = Vec4::from(c.to_f32_array());
                    // NaN texels read as black.
                    sum += if v.is_finite() {
                        v.max(Vec4::ZERO)
                    } else {
                        Vec4::ZERO
                    };
                }
            }
            texels.push(encode(sum / (rx * ry) as f32));
        }
    }
    Some(texels)
}

/// An sRGB RGBA8 image of `w` × `h` texels from a function of the texel: the library's unit
/// tests' images (the integration tests' harness has its own, `srgb_image`).
#[cfg(test)]
pub(crate) fn srgb_test_image(w: u32, h: u32, texel: impl Fn(u32, u32) -> [u8; 4]) -> Image {
    use bevy::{
        asset::RenderAssetUsages,
        render::render_resource::{Extent3d, TextureDimension, TextureFormat},
    };
    let data = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .flat_map(|(x, y)| texel(x, y))
        .collect();
    Image::new(
        Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::all(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker_layer() -> Vec<[u8; 4]> {
        let n = TEXTURE_LAYER_SIZE;
        (0..n * n)
            .map(|i| {
                let (x, y) = (i % n, i / n);
                if (x / 8 + y / 8).is_multiple_of(2) {
                    [255, 255, 255, 255]
                } else {
                    [255, 0, 0, 0]
                }
            })
            .collect()
    }

    #[test]
    fn wrap_modes_fold_texels_into_the_layer() {
        let n = 4;
        assert_eq!(TextureWrap::Clamp.apply(-3, n), 0);
        assert_eq!(TextureWrap::Clamp.apply(9, n), 3);
        assert_eq!(TextureWrap::Repeat.apply(-1, n), 3);
        assert_eq!(TextureWrap::Repeat.apply(9, n), 1);
        // Mirrored: 0 1 2 3 | 3 2 1 0 | 0 1 ...
        let mirrored: Vec<i32> = (-2..10).map(|i| TextureWrap::Mirror.apply(i, n)).collect();
        assert_eq!(mirrored, vec![1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0, 1]);
    }

    #[test]
    fn sampling_follows_the_texels_and_wraps() {
        let mut textures = SceneTextures::default();
        let layer = textures.push_layer(checker_layer());
        let repeat = texture_ref(layer, [TextureWrap::Repeat; 2]);
        let clamp = texture_ref(layer, [TextureWrap::Clamp; 2]);
        let texel = 1.0 / TEXTURE_LAYER_SIZE as f32;
        // Inside a white square, and inside a red one.
        let white = textures.sample(repeat, Vec2::splat(4.0 * texel));
        let red = textures.sample(repeat, Vec2::new(12.0 * texel, 4.0 * texel));
        assert!((white - Vec4::ONE).abs().max_element() < 1e-6, "{white}");
        assert!(
            (red - Vec4::new(1.0, 0.0, 0.0, 0.0)).abs().max_element() < 1e-6,
            "{red}"
        );
        // Halfway between the centres of a white and a red texel: their average.
        let edge = textures.sample(repeat, Vec2::new(8.0 * texel, 4.0 * texel));
        assert!(
            (edge - Vec4::new(1.0, 0.5, 0.5, 0.5)).abs().max_element() < 1e-6,
            "{edge}"
        );
        // Repeating, u + 1 is u; clamped, u beyond 1 is the last column (red at row 4).
        assert_eq!(
            textures.sample(repeat, Vec2::new(1.0 + 12.0 * texel, 4.0 * texel)),
            red
        );
        assert_eq!(textures.sample(clamp, Vec2::new(7.0, 4.0 * texel)), red);
        // Alpha is the texel's, not filtered.
        assert_eq!(textures.alpha(repeat, Vec2::new(7.9 * texel, 0.0)), 1.0);
        assert_eq!(textures.alpha(repeat, Vec2::new(8.1 * texel, 0.0)), 0.0);
        // No texture: white; a NaN coordinate reads texel 0.
        assert_eq!(textures.sample(NO_TEXTURE, Vec2::ZERO), Vec4::ONE);
        assert_eq!(textures.sample(clamp, Vec2::NAN), white);
        assert_eq!(textures.mean(repeat).w, 0.5);
    }

    #[test]
    fn resampling_keeps_the_mean_and_the_pattern() {
        // 256² texels of 32-texel red/white squares: 8 texels per square after resampling.
        let image = srgb_test_image(256, 256, |x, y| {
            if (x / 32 + y / 32).is_multiple_of(2) {
                [255, 255, 255, 255]
            } else {
                [255, 0, 0, 255]
            }
        });
        let mut textures = SceneTextures::default();
        let layer = textures.add_image(&image).unwrap();
        let mean = textures.mean(texture_ref(layer, [TextureWrap::Clamp; 2]));
        assert!(
            (mean - Vec4::new(1.0, 0.5, 0.5, 1.0)).abs().max_element() < 1e-3,
            "{mean}"
        );
        let texels = &textures.texels;
        assert_eq!(texels[0], [255, 255, 255, 255]);
        assert_eq!(texels[8], [255, 0, 0, 255]);
        assert_eq!(texels[8 * 64], [255, 0, 0, 255]);
        assert_eq!(textures.bytes(), 64 * 64 * 4);
    }

    #[test]
    fn a_layer_resampled_from_its_source_copy_is_the_image_s() {
        // Texels that differ everywhere (a hash of the position), so any misread shows.
        let image = |w: u32, h: u32| {
            srgb_test_image(w, h, |x, y| {
                let v = (y * w + x).wrapping_mul(2_654_435_761).to_le_bytes();
                [v[0], v[1], v[2], v[3] | 1]
            })
        };
        // Larger than the reads along both axes, along one, and smaller than a layer.
        for (w, h) in [(1000, 700), (3001, 90), (50, 17)] {
            let image = image(w, h);
            let source = LayerSource::of(&image).unwrap();
            assert!(source.0.width() <= 256 && source.0.height() <= 256);
            assert_eq!(source.resample(), resample(&image), "{w}x{h}");
        }
        let mut no_pixels = image(4, 4);
        no_pixels.data = None;
        assert!(LayerSource::of(&no_pixels).is_none());
    }
}
