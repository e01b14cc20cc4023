//! [`TracedSurface`] → [`GpuMaterial`]: what diffuse GI needs of a material, its textures as
//! layers of [`SceneTextures`] (or, where they cannot have one, folded in by their mean colour).

use std::{sync::Arc, time::Duration};

use bevy::{
    asset::{AssetId, Assets, Handle},
    color::{ColorToComponents, LinearRgba},
    image::Image,
    math::{Vec3, Vec4},
    mesh::UvChannel,
    platform::{
        collections::{HashMap, HashSet},
        time::Instant,
    },
    prelude::AlphaMode,
    tasks::{AsyncComputeTaskPool, Task, block_on, poll_once},
};

use super::{
    layout::{GpuMaterial, GpuTextureRef, NO_TEXTURE},
    textures::{LayerSource, MAX_TEXTURE_LAYERS, SceneTextures, TextureWrap, texture_ref},
    traced_material::TracedSurface,
};
use crate::metrics::luminance;

/// Samples read at most per texture to average it: a 256² grid gives the mean to well under 1%
/// for any texture, and keeps a 4K texture's cost at ~65k reads.
const MAX_SAMPLES_PER_AXIS: u32 = 256;

/// The alpha cutoff of materials Bevy blends (and of alpha to coverage): rays pass where alpha
/// is below one half, a stand-in for partial transparency that a ray cannot have.
pub const BLEND_ALPHA_CUTOFF: f32 = 0.5;

/// Whether layers are resampled by tasks beside the frames: on the web (one thread) the tasks
/// would run between frames all at once, so [`TextureLayers::finish`] works through them
/// within a time budget per frame instead.
const RESAMPLE_IN_TASKS: bool = cfg!(not(target_arch = "wasm32"));

/// A layer being resampled.
#[derive(Debug)]
enum Resampling {
    /// By a task of the async compute pool.
    Task(Task<Option<Vec<[u8; 4]>>>),
    /// Waiting for [`TextureLayers::finish`] to resample it (without tasks).
    Queued(LayerSource),
    /// Resampled (waited for by [`TextureLayers::finish_all`]), to be added.
    Ended(Option<Vec<[u8; 4]>>),
}

impl Resampling {
    fn start(source: LayerSource) -> Self {
        match AsyncComputeTaskPool::try_get() {
            Some(pool) if RESAMPLE_IN_TASKS => {
                Self::Task(pool.spawn(async move { source.resample() }))
            }
            _ => Self::Queued(source),
        }
    }
}

/// An image being resampled, and where its texels go.
#[derive(Debug)]
struct PendingLayer {
    /// Its layer, where it has one already (its image changed: the old texels are read
    /// meanwhile); `None` for a new layer.
    layer: Option<u32>,
    resampling: Resampling,
    /// The image changed again while it was resampled: what to resample next, once this
    /// resampling's texels are in (a running task is never cancelled, so an image that changes
    /// every frame still gets its layer, a frame or few behind).
    next: Option<LayerSource>,
}

/// What [`TextureLayers::layer`] found for an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum LayerLookup {
    /// Hits read this layer.
    Ready(u32),
    /// Being resampled: the layer comes in a later frame.
    Resampling,
    /// It gets none (unreadable pixels, or the layers are full): its mean colour stands in.
    None,
}

/// The scene's texture layers and which image each holds: kept across material conversions,
/// so a texture is resampled once. Resampling runs off the main thread: a material whose
/// texture has no layer yet starts its resampling (of a copy of the texels it reads, see
/// [`LayerSource`]) and is incomplete until [`TextureLayers::finish`] adds the layer; an image
/// that changes keeps its layer, whose old texels are read until the new ones are in.
#[derive(Debug, Default)]
pub struct TextureLayers {
    /// The layers (shared with the scene BVHs that read them).
    pub textures: Arc<SceneTextures>,
    /// The layer of each image resampled.
    pub layer_of: HashMap<AssetId<Image>, u32>,
    /// Images left at their mean colour because the layers were full.
    pub over_cap: HashSet<AssetId<Image>>,
    /// Images being resampled.
    pending: HashMap<AssetId<Image>, PendingLayer>,
    /// Images whose pixels could not be resampled (not asked again until they change).
    unreadable: HashSet<AssetId<Image>>,
    /// Layers of removed images, which new layers reuse before growing the array.
    free: Vec<u32>,
}

impl TextureLayers {
    /// The layer of `image`, starting its resampling the first time it is asked for.
    fn layer(&mut self, id: AssetId<Image>, image: &Image) -> LayerLookup {
        if let Some(&layer) = self.layer_of.get(&id) {
            return LayerLookup::Ready(layer);
        }
        if self.pending.contains_key(&id) {
            return LayerLookup::Resampling;
        }
        if self.unreadable.contains(&id) {
            return LayerLookup::None;
        }
        // New layers being resampled count against the cap: each will take one.
        if self.textures.layers() as usize + self.new_layers_resampling()
            >= MAX_TEXTURE_LAYERS as usize + self.free.len()
        {
            self.over_cap.insert(id);
            return LayerLookup::None;
        }
        let Some(source) = LayerSource::of(image) else {
            self.unreadable.insert(id);
            return LayerLookup::None;
        };
        let resampling = Resampling::start(source);
        self.pending.insert(
            id,
            PendingLayer {
                layer: None,
                resampling,
                next: None,
            },
        );
        // Over the cap before, and a removed image's layer is free now.
        self.over_cap.remove(&id);
        LayerLookup::Resampling
    }

    /// `image` changed: its layer, if it has one (or is getting one), is resampled again (after
    /// a resampling under way, which is not cancelled), and one that could not be read is tried
    /// again when a material next asks. Returns whether it has or is getting a layer.
    pub fn image_changed(&mut self, id: AssetId<Image>, image: Option<&Image>) -> bool {
        self.unreadable.remove(&id);
        let source = image.and_then(LayerSource::of);
        if let Some(pending) = self.pending.get_mut(&id) {
            // Resampled after the one under way (pixels gone: the last ones read stay).
            if source.is_some() {
                pending.next = source;
            }
            return true;
        }
        let Some(&layer) = self.layer_of.get(&id) else {
            return false;
        };
        // Pixels gone: the layer keeps the last ones read.
        if let Some(source) = source {
            self.pending.insert(
                id,
                PendingLayer {
                    layer: Some(layer),
                    resampling: Resampling::start(source),
                    next: None,
                },
            );
        }
        true
    }

    /// `image` was removed: its layer is free for a new image. Returns whether a layer was
    /// freed (then the materials that read it must be converted again, and those over the cap
    /// may get it).
    pub fn image_removed(&mut self, id: AssetId<Image>) -> bool {
        self.pending.remove(&id);
        self.unreadable.remove(&id);
        self.over_cap.remove(&id);
        let freed = self.layer_of.remove(&id);
        if let Some(layer) = freed {
            self.free.push(layer);
        }
        freed.is_some()
    }

    /// New layers being resampled (the materials that read them are incomplete until they are
    /// in; a changed image's layer, resampled again, is read as it was meanwhile).
    pub fn new_layers_resampling(&self) -> usize {
        self.pending.values().filter(|p| p.layer.is_none()).count()
    }

    /// Adds the layers whose resampling ended, and replaces those of changed images
    /// (resampling queued ones for up to `budget`, the first always); returns the images whose
    /// layers changed. New layers are numbered in the order they end (within a frame, in the
    /// images' order): the numbers of those already added never change.
    pub fn finish(&mut self, budget: Duration) -> Vec<AssetId<Image>> {
        // No deadline where the budget is beyond any (Duration::MAX).
        let deadline = Instant::now().checked_add(budget);
        let mut ended = Vec::new();
        for (id, pending) in &mut self.pending {
            let result = match &mut pending.resampling {
                Resampling::Task(task) => block_on(poll_once(task)),
                Resampling::Queued(_)
                    if !ended.is_empty() && deadline.is_some_and(|d| Instant::now() >= d) =>
                {
                    None
                }
                Resampling::Queued(source) => Some(source.resample()),
                Resampling::Ended(texels) => Some(texels.take()),
            };
            if let Some(texels) = result {
                ended.push((*id, texels));
            }
        }
        ended.sort_by_key(|(id, _)| *id);
        let mut changed = Vec::new();
        for (id, texels) in ended {
            let Some(pending) = self.pending.remove(&id) else {
                continue;
            };
            let layer = match (pending.layer, texels) {
                (Some(layer), Some(texels)) => {
                    Arc::make_mut(&mut self.textures).replace_layer(layer, texels);
                    Some(layer)
                }
                (None, Some(texels)) => {
                    let textures = Arc::make_mut(&mut self.textures);
                    let layer = match self.free.pop() {
                        Some(layer) => {
                            textures.replace_layer(layer, texels);
                            layer
                        }
                        None => textures.push_layer(texels),
                    };
                    self.layer_of.insert(id, layer);
                    Some(layer)
                }
                // Unreadable after all: a layer keeps its last texels, a new one is not made.
                (layer @ Some(_), None) => layer,
                (None, None) => {
                    self.unreadable.insert(id);
                    None
                }
            };
            changed.push(id);
            // Changed meanwhile: resampled again (into the layer it has now, if any).
            if let Some(source) = pending.next {
                self.unreadable.remove(&id);
                self.pending.insert(
                    id,
                    PendingLayer {
                        layer,
                        resampling: Resampling::start(source),
                        next: None,
                    },
                );
            }
        }
        changed
    }

    /// Waits for every resampling under way (for tests and tools that convert materials
    /// outside an app).
    pub fn finish_all(&mut self) {
        // Until nothing is left (a changed image's next resampling starts as one ends).
        while !self.pending.is_empty() {
            for pending in self.pending.values_mut() {
                if let Resampling::Task(task) = &mut pending.resampling {
                    pending.resampling = Resampling::Ended(block_on(task));
                }
            }
            self.finish(Duration::MAX);
        }
    }
}

/// A converted material, and what the conversion found.
#[derive(Clone, Copy, Debug)]
pub struct ConvertedMaterial {
    /// What the GPU gets.
    pub material: GpuMaterial,
    /// Whether every texture it refers to was available (otherwise convert again later).
    pub complete: bool,
    /// Whether it waits for a texture's new layer being resampled (then it is incomplete).
    pub awaits_layer: bool,
    /// The images it reads (base colour, emissive): a change to one converts it again.
    pub images: [Option<AssetId<Image>>; 2],
    /// Whether a colour or factor was NaN, infinite or negative and was replaced (colours by 0,
    /// the exposure weight by Bevy's default 0): a NaN emitter would otherwise light the whole
    /// scene with NaN.
    pub replaced_invalid: bool,
}

/// Replaces NaN, infinite and negative values by 0.
fn valid(v: Vec3) -> (Vec3, bool) {
    let ok = v.is_finite() && v.cmpge(Vec3::ZERO).all();
    let fixed = Vec3::from_array(
        v.to_array()
            .map(|c| if c.is_finite() { c.max(0.0) } else { 0.0 }),
    );
    (fixed, !ok)
}

/// Where rays pass through a material: its alpha cutoff (see [`GpuMaterial::alpha_cutoff`]).
/// Masked materials cut at their cutoff, blended ones at [`BLEND_ALPHA_CUTOFF`]; additive and
/// multiplicative ones are traced opaque.
fn alpha_cutoff(mode: AlphaMode) -> f32 {
    match mode {
        AlphaMode::Mask(cutoff) if cutoff.is_finite() => cutoff.max(0.0),
        AlphaMode::Mask(_) => BLEND_ALPHA_CUTOFF,
        AlphaMode::Blend | AlphaMode::Premultiplied | AlphaMode::AlphaToCoverage => {
            BLEND_ALPHA_CUTOFF
        }
        AlphaMode::Opaque | AlphaMode::Add | AlphaMode::Multiply => 0.0,
    }
}

/// Converts a material's surface: its textures read through `UV_0` get layers of `layers`; the
/// others (and any beyond the layers' cap) are folded in by their mean colour. `default_wrap` is
/// how images with Bevy's default sampler wrap (`ImagePlugin::default_sampler`'s address modes).
pub fn gpu_material(
    material: &TracedSurface,
    images: &Assets<Image>,
    layers: &mut TextureLayers,
    default_wrap: [TextureWrap; 2],
) -> ConvertedMaterial {
    let mut complete = true;
    let mut awaits_layer = false;
    // A texture's reference and the factor its mean multiplies the material's colour by (1
    // where it has a layer: hits read it there).
    let mut texture = |handle: &Option<Handle<Image>>,
                       channel: &UvChannel|
     -> (GpuTextureRef, Vec4) {
        let Some(h) = handle else {
            return (NO_TEXTURE, Vec4::ONE);
        };
        let Some(image) = images.get(h) else {
            complete = false;
            return (NO_TEXTURE, Vec4::ONE);
        };
        if *channel == UvChannel::Uv0 {
            match layers.layer(h.id(), image) {
                LayerLookup::Ready(layer) => {
                    return (
                        texture_ref(layer, TextureWrap::of_sampler(&image.sampler, default_wrap)),
                        Vec4::ONE,
                    );
                }
                LayerLookup::Resampling => {
                    complete = false;
                    awaits_layer = true;
                    return (NO_TEXTURE, Vec4::ONE);
                }
                LayerLookup::None => {}
            }
        }
        match mean_texture_color(image) {
            Some(c) => (NO_TEXTURE, Vec4::from(c.to_f32_array())),
            None => {
                complete = false;
                (NO_TEXTURE, Vec4::ONE)
            }
        }
    };
    let (base_texture, base_mean) =
        texture(&material.base_color_texture, &material.base_color_channel);
    let (emissive_texture, emissive_mean) =
        texture(&material.emissive_texture, &material.emissive_channel);
    let base_linear = material.base_color.to_linear();
    let (base, bad_base) = valid(base_linear.to_vec3() * base_mean.truncate());
    let (emissive, bad_emissive) = valid(material.emissive.to_vec3() * emissive_mean.truncate());
    // Emitters are picked by their mean emission's luminance: the layer's mean, as a factor.
    let emissive_texture_mean = if emissive_texture == NO_TEXTURE {
        1.0
    } else {
        let layer_mean = layers.textures.mean(emissive_texture).truncate();
        let plain = luminance(emissive);
        if plain > 0.0 {
            luminance(emissive * layer_mean) / plain
        } else {
            1.0
        }
    };
    // A texture without a layer has no alpha to test texel by texel: its surface is traced as
    // opaque as its factor says (a cut-out mask's mean alpha would let rays through all of it,
    // or through none).
    let alpha = base_linear.alpha;
    let weight = material.emissive_exposure_weight;
    let bad_weight = !weight.is_finite();
    let affine = material.uv_transform;
    let uv_transform = [
        affine.matrix2.x_axis.x,
        affine.matrix2.x_axis.y,
        affine.matrix2.y_axis.x,
        affine.matrix2.y_axis.y,
    ];
    let uv_finite = affine.is_finite();
    ConvertedMaterial {
        material: GpuMaterial {
            base_color: base.to_array(),
            // clamp keeps NaN: NaN metallic reads as not metallic.
            metallic: if material.metallic.is_finite() {
                material.metallic.clamp(0.0, 1.0)
            } else {
                0.0
            },
            emissive: emissive.to_array(),
            emissive_exposure_weight: if bad_weight { 0.0 } else { weight },
            uv_transform: if uv_finite {
                uv_transform
            } else {
                GpuMaterial::default().uv_transform
            },
            uv_offset: if uv_finite {
                affine.translation.to_array()
            } else {
                [0.0; 2]
            },
            base_color_texture: base_texture,
            emissive_texture,
            emissive_texture_mean,
            alpha: if alpha.is_finite() {
                alpha.clamp(0.0, 1.0)
            } else {
                1.0
            },
            alpha_cutoff: alpha_cutoff(material.alpha_mode),
            padding: 0,
        },
        complete,
        awaits_layer,
        images: [
            material.base_color_texture.as_ref().map(Handle::id),
            material.emissive_texture.as_ref().map(Handle::id),
        ],
        replaced_invalid: bad_base
            || bad_emissive
            || bad_weight
            || !material.metallic.is_finite()
            || !uv_finite,
    }
}

/// Mean linear colour and alpha of a 2D texture, or `None` when its pixels are not on the CPU or its
/// format cannot be read.
pub fn mean_texture_color(image: &Image) -> Option<LinearRgba> {
    let (w, h) = (image.width(), image.height());
    if w == 0 || h == 0 || image.data.is_none() {
        return None;
    }
    let (sx, sy) = (w.min(MAX_SAMPLES_PER_AXIS), h.min(MAX_SAMPLES_PER_AXIS));
    let mut sum = [0.0f64; 4];
    for j in 0..sy {
        for i in 0..sx {
            // Sample at cell centres of an sx × sy grid.
            let x = ((2 * i + 1) * w) / (2 * sx);
            let y = ((2 * j + 1) * h) / (2 * sy);
            let c = image.get_color_at(x, y).ok()?.to_linear();
            sum[0] += c.red as f64;
            sum[1] += c.green as f64;
            sum[2] += c.blue as f64;
            sum[3] += c.alpha as f64;
        }
    }
    let n = (sx * sy) as f64;
    Some(LinearRgba::new(
        (sum[0] / n) as f32,
        (sum[1] / n) as f32,
        (sum[2] / n) as f32,
        (sum[3] / n) as f32,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    use bevy::color::Color;

    use bevy::pbr::StandardMaterial;

    const CLAMP: [TextureWrap; 2] = [TextureWrap::Clamp; 2];

    fn convert(
        material: &StandardMaterial,
        images: &Assets<Image>,
        layers: &mut TextureLayers,
        wrap: [TextureWrap; 2],
    ) -> ConvertedMaterial {
        gpu_material(&TracedSurface::from(material), images, layers, wrap)
    }

    #[test]
    fn texture_mean_multiplies_base_color() {
        // Half black, half white (sRGB 255 = linear 1): mean 0.5.
        let image = crate::scene::textures::srgb_test_image(8, 4, |x, _| {
            let v = if x < 4 { 0 } else { 255 };
            [v, v, v, 255]
        });
        let mut images = Assets::<Image>::default();
        let handle = images.add(image);
        let material = StandardMaterial {
            base_color: Color::linear_rgb(0.8, 0.4, 0.2),
            base_color_texture: Some(handle),
            metallic: 0.25,
            ..Default::default()
        };
        // Read through UV_0: first incomplete while its layer is resampled, then a layer and
        // the factor alone in the material.
        let mut layers = TextureLayers::default();
        let first = convert(&material, &images, &mut layers, CLAMP);
        assert!(!first.complete && first.awaits_layer);
        assert_eq!(first.material.base_color_texture, NO_TEXTURE);
        assert_eq!(layers.new_layers_resampling(), 1);
        layers.finish_all();
        assert_eq!(layers.new_layers_resampling(), 0);
        let ConvertedMaterial {
            material: gpu,
            complete,
            replaced_invalid,
            ..
        } = convert(&material, &images, &mut layers, CLAMP);
        assert!(complete && !replaced_invalid);
        assert_eq!(gpu.base_color_texture & 0xffff, 0);
        assert_eq!(layers.textures.layers(), 1);
        for (got, want) in gpu.base_color.iter().zip([0.8, 0.4, 0.2]) {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        assert_eq!(gpu.metallic, 0.25);
        // The same image again: the same layer.
        convert(&material, &images, &mut layers, CLAMP);
        assert_eq!(layers.textures.layers(), 1);

        // Read through UV_1 (which hits do not carry): folded in by its mean.
        let second_channel = StandardMaterial {
            base_color_channel: UvChannel::Uv1,
            ..material
        };
        let gpu = convert(&second_channel, &images, &mut layers, CLAMP).material;
        assert_eq!(gpu.base_color_texture, NO_TEXTURE);
        for (got, want) in gpu.base_color.iter().zip([0.4, 0.2, 0.1]) {
            assert!((got - want).abs() < 1e-3, "{got} vs {want}");
        }

        let missing = StandardMaterial {
            base_color_texture: Some(bevy::asset::Handle::default()),
            ..Default::default()
        };
        assert!(!convert(&missing, &images, &mut layers, CLAMP).complete);
    }

    #[test]
    fn alpha_modes_set_where_rays_pass() {
        let images = Assets::<Image>::default();
        let mut layers = TextureLayers::default();
        let mut cutoff = |mode| {
            let material = StandardMaterial {
                alpha_mode: mode,
                ..Default::default()
            };
            convert(&material, &images, &mut layers, CLAMP)
                .material
                .alpha_cutoff
        };
        assert_eq!(cutoff(AlphaMode::Opaque), 0.0);
        assert_eq!(cutoff(AlphaMode::Mask(0.3)), 0.3);
        assert_eq!(cutoff(AlphaMode::Blend), BLEND_ALPHA_CUTOFF);
        assert_eq!(cutoff(AlphaMode::Add), 0.0);
        assert_eq!(cutoff(AlphaMode::Mask(f32::NAN)), BLEND_ALPHA_CUTOFF);
    }

    #[test]
    fn nan_and_negative_colours_are_replaced_and_reported() {
        let images = Assets::<Image>::default();
        let material = StandardMaterial {
            base_color: Color::linear_rgb(f32::NAN, 0.5, -1.0),
            emissive: LinearRgba::rgb(f32::INFINITY, 2.0, f32::NAN),
            metallic: f32::NAN,
            ..Default::default()
        };
        let converted = convert(&material, &images, &mut TextureLayers::default(), CLAMP);
        assert!(converted.replaced_invalid);
        let gpu = converted.material;
        assert_eq!(gpu.base_color, [0.0, 0.5, 0.0]);
        assert_eq!(gpu.emissive, [0.0, 2.0, 0.0]);
        assert_eq!(gpu.metallic, 0.0);
        let fine = StandardMaterial {
            emissive: LinearRgba::rgb(5.0, 0.0, 1.0),
            ..Default::default()
        };
        assert!(!convert(&fine, &images, &mut TextureLayers::default(), CLAMP).replaced_invalid);
    }
}
