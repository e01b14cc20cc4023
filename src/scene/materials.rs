//! `StandardMaterial` → [`GpuMaterial`]: what diffuse GI needs of a material.

use bevy::{
    asset::Assets,
    color::{ColorToComponents, LinearRgba},
    image::Image,
    math::Vec3,
    pbr::StandardMaterial,
};

use super::layout::GpuMaterial;

/// Samples read at most per texture to average it: a 256² grid gives the mean to well under 1%
/// for any texture, and keeps a 4K texture's cost at ~65k reads.
const MAX_SAMPLES_PER_AXIS: u32 = 256;

/// A converted material, and what the conversion found.
#[derive(Clone, Copy, Debug)]
pub struct ConvertedMaterial {
    /// What the GPU gets.
    pub material: GpuMaterial,
    /// Whether every texture it refers to was available (otherwise convert again later).
    pub complete: bool,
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

/// Converts a material; textures whose CPU data is loaded are folded in by their mean colour.
pub fn gpu_material(material: &StandardMaterial, images: &Assets<Image>) -> ConvertedMaterial {
    let mut complete = true;
    let mut mean = |handle: &Option<bevy::asset::Handle<Image>>| match handle {
        None => Vec3::ONE,
        Some(h) => match images.get(h).and_then(mean_texture_color) {
            Some(c) => c.to_vec3(),
            None => {
                complete = false;
                Vec3::ONE
            }
        },
    };
    let (base, bad_base) =
        valid(material.base_color.to_linear().to_vec3() * mean(&material.base_color_texture));
    let (emissive, bad_emissive) =
        valid(material.emissive.to_vec3() * mean(&material.emissive_texture));
    let weight = material.emissive_exposure_weight;
    let bad_weight = !weight.is_finite();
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
        },
        complete,
        replaced_invalid: bad_base || bad_emissive || bad_weight || !material.metallic.is_finite(),
    }
}

/// Mean linear colour of a 2D texture, or `None` when its pixels are not on the CPU or its
/// format cannot be read.
pub fn mean_texture_color(image: &Image) -> Option<LinearRgba> {
    let (w, h) = (image.width(), image.height());
    if w == 0 || h == 0 || image.data.is_none() {
        return None;
    }
    let (sx, sy) = (w.min(MAX_SAMPLES_PER_AXIS), h.min(MAX_SAMPLES_PER_AXIS));
    let mut sum = [0.0f64; 3];
    for j in 0..sy {
        for i in 0..sx {
            // Sample at cell centres of an sx × sy grid.
            let x = ((2 * i + 1) * w) / (2 * sx);
            let y = ((2 * j + 1) * h) / (2 * sy);
            let c = image.get_color_at(x, y).ok()?.to_linear();
            sum[0] += c.red as f64;
            sum[1] += c.green as f64;
            sum[2] += c.blue as f64;
        }
    }
    let n = (sx * sy) as f64;
    Some(LinearRgba::rgb(
        (sum[0] / n) as f32,
        (sum[1] / n) as f32,
        (sum[2] / n) as f32,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::{
        asset::RenderAssetUsages,
        color::Color,
        render::render_resource::{Extent3d, TextureDimension, TextureFormat},
    };

    #[test]
    fn texture_mean_multiplies_base_color() {
        // Half black, half white (sRGB 255 = linear 1): mean 0.5.
        let (w, h) = (8u32, 4u32);
        let mut data = Vec::new();
        for _y in 0..h {
            for x in 0..w {
                let v = if x < w / 2 { 0 } else { 255 };
                data.extend_from_slice(&[v, v, v, 255]);
            }
        }
        let image = Image::new(
            Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
            TextureDimension::D2,
            data,
            TextureFormat::Rgba8UnormSrgb,
            RenderAssetUsages::all(),
        );
        let mut images = Assets::<Image>::default();
        let handle = images.add(image);
        let material = StandardMaterial {
            base_color: Color::linear_rgb(0.8, 0.4, 0.2),
            base_color_texture: Some(handle),
            metallic: 0.25,
            ..Default::default()
        };
        let ConvertedMaterial {
            material: gpu,
            complete,
            replaced_invalid,
        } = gpu_material(&material, &images);
        assert!(complete && !replaced_invalid);
        for (got, want) in gpu.base_color.iter().zip([0.4, 0.2, 0.1]) {
            assert!((got - want).abs() < 1e-3, "{got} vs {want}");
        }
        assert_eq!(gpu.metallic, 0.25);

        let missing = StandardMaterial {
            base_color_texture: Some(bevy::asset::Handle::default()),
            ..Default::default()
        };
        assert!(!gpu_material(&missing, &images).complete);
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
        let converted = gpu_material(&material, &images);
        assert!(converted.replaced_invalid);
        let gpu = converted.material;
        assert_eq!(gpu.base_color, [0.0, 0.5, 0.0]);
        assert_eq!(gpu.emissive, [0.0, 2.0, 0.0]);
        assert_eq!(gpu.metallic, 0.0);
        let fine = StandardMaterial {
            emissive: LinearRgba::rgb(5.0, 0.0, 1.0),
            ..Default::default()
        };
        assert!(!gpu_material(&fine, &images).replaced_invalid);
    }
}
