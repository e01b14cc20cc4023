//! What textures and alpha masks at ray hits cost: GI's time on one scene whose materials are
//! textured, the same materials with their textures' mean colours instead, and the textured ones
//! alpha-masked (with textures whose alpha is 1 everywhere, so every hit stays: the alpha test's
//! cost on every triangle, where an opaque scene tests none). In one run, interleaved in blocks,
//! as ratios with their spread over blocks; with 4 and 8 rays per pixel, to check that the cost
//! grows with the rays before a ratio is read. `cargo bench --bench textures` (`-- --quick` for
//! fewer frames; `--profile dev` to reuse the tests' build).
//!
//! GI's time is the wall time of a frame with the GPU drained less the same with GI off, for the
//! same materials in the same block (Bevy's own rendering of them differs: a masked material
//! discards, a textured one samples) (on a CPU adapter the pass timestamps land where the driver synchronises, not
//! where the passes ran). Textures change only the passes that shade ray hits (the far trace,
//! the world cache's update), so the difference textured − mean colours is also given over the
//! cost of 4 more rays per pixel (GI at 8 rays less GI at 4): the lookups' cost in units of
//! tracing.

use bevy::{
    camera::RenderTarget,
    prelude::*,
    render::{RenderApp, renderer::RenderAdapterInfo},
};
use bevy_traced_gi::TracedGi;
use harness::*;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Variant {
    Textured,
    MeanColours,
    Masked,
}

const VARIANTS: [Variant; 3] = [Variant::Textured, Variant::MeanColours, Variant::Masked];

/// A 256² checker of `a` and `b` (sRGB), alpha 1.
fn checker(a: [u8; 3], b: [u8; 3]) -> Image {
    srgb_image(256, 256, |x, y| {
        let c = if (x / 32 + y / 32).is_multiple_of(2) {
            a
        } else {
            b
        };
        [c[0], c[1], c[2], 255]
    })
}

/// Sets every material of the scene to `variant`: (material, its texture, its mean colour).
fn apply(
    app: &mut App,
    materials: &[(Handle<StandardMaterial>, Handle<Image>, Color)],
    variant: Variant,
) {
    let mut assets = app.world_mut().resource_mut::<Assets<StandardMaterial>>();
    for (handle, texture, mean) in materials {
        let mut m = assets.get_mut(handle).unwrap();
        match variant {
            Variant::Textured | Variant::Masked => {
                m.base_color = Color::WHITE;
                m.base_color_texture = Some(texture.clone());
            }
            Variant::MeanColours => {
                m.base_color = *mean;
                m.base_color_texture = None;
            }
        }
        m.alpha_mode = if variant == Variant::Masked {
            AlphaMode::Mask(0.5)
        } else {
            AlphaMode::Opaque
        };
    }
}

/// Median wall time of a frame with the GPU drained, over `frames` frames.
fn measure(app: &mut App, frames: usize) -> f64 {
    median((0..frames).map(|_| drained_frame_ms(app)).collect()).unwrap_or(0.0)
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let (blocks, frames) = if quick { (3, 6) } else { (5, 16) };
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let adapter = app
        .sub_app(RenderApp)
        .world()
        .resource::<RenderAdapterInfo>()
        .name
        .clone();
    let target = hdr_target(&mut app, UVec2::new(320, 180));
    let world = app.world_mut();
    // A room of textured walls, floor and boxes in the sun: every far ray hits a textured surface.
    let colours = [
        ([230, 230, 230], [120, 120, 120]),
        ([200, 40, 30], [230, 230, 230]),
        ([30, 60, 190], [230, 230, 230]),
        ([40, 160, 60], [200, 200, 60]),
    ];
    let mut materials = Vec::new();
    for (a, b) in colours {
        let image = checker(a, b);
        let mean = bevy_traced_gi::scene::materials::mean_texture_color(&image).unwrap();
        let texture = world.resource_mut::<Assets<Image>>().add(image);
        let material = world
            .resource_mut::<Assets<StandardMaterial>>()
            .add(StandardMaterial::default());
        materials.push((material, texture, Color::from(mean)));
    }
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let floor = meshes.add(Plane3d::default().mesh().size(10.0, 10.0));
    let wall = meshes.add(Rectangle::new(10.0, 4.0));
    let cube = meshes.add(Cuboid::new(1.0, 1.0, 1.0));
    world.spawn((Mesh3d(floor), MeshMaterial3d(materials[0].0.clone())));
    for (k, (x, z, turn)) in [(0.0, -5.0, 0.0), (-5.0, 0.0, 0.5), (5.0, 0.0, -0.5)]
        .into_iter()
        .enumerate()
    {
        world.spawn((
            Mesh3d(wall.clone()),
            MeshMaterial3d(materials[1 + k].0.clone()),
            Transform::from_xyz(x, 2.0, z)
                .with_rotation(Quat::from_rotation_y(turn * std::f32::consts::PI)),
        ));
    }
    for i in 0..12 {
        let (x, z) = ((i % 4) as f32 * 2.0 - 3.0, (i / 4) as f32 * 2.0 - 2.0);
        world.spawn((
            Mesh3d(cube.clone()),
            MeshMaterial3d(materials[i % 4].0.clone()),
            Transform::from_xyz(x, 0.5, z).with_rotation(Quat::from_rotation_y(i as f32)),
        ));
    }
    world.spawn((
        DirectionalLight {
            illuminance: 20_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::default().looking_to(Vec3::new(0.3, -1.0, -0.4), Vec3::Y),
    ));
    let camera = world
        .spawn((
            linear_hdr_camera(),
            RenderTarget::Image(target.into()),
            Transform::from_xyz(0.0, 3.0, 7.0).looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::Y),
            TracedGi::default(),
        ))
        .id();
    for _ in 0..10 {
        app.update();
    }
    // GI's ms per [variant][rays index], one entry per block: the variant with GI on less the
    // same variant with GI off, measured one after the other.
    let rays = [4u32, 8];
    let mut gi = vec![vec![Vec::new(); rays.len()]; VARIANTS.len()];
    for _ in 0..blocks {
        for (r, &n) in rays.iter().enumerate() {
            app.world_mut()
                .get_mut::<TracedGi>(camera)
                .unwrap()
                .rays_per_pixel = n;
            for (v, &variant) in VARIANTS.iter().enumerate() {
                apply(&mut app, &materials, variant);
                let mut on_off = [0.0; 2];
                for (k, enabled) in [false, true].into_iter().enumerate() {
                    app.world_mut().get_mut::<TracedGi>(camera).unwrap().enabled = enabled;
                    // Warm-up: the new materials reach the GPU, the last setting's frames drain.
                    for _ in 0..4 {
                        app.update();
                    }
                    on_off[k] = measure(&mut app, frames);
                }
                gi[v][r].push(on_off[1] - on_off[0]);
            }
        }
    }
    let per_block =
        |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(a, b)| a / b).collect() };
    let spread = |mut v: Vec<f64>| median_and_range(&mut v);
    let mut table = String::from(
        "| rays per pixel | GI ms, textured | mean colours | masked | textured / mean colours | masked / textured | (textured − mean colours) / (GI at 8 rays − GI at 4) |\n|---|---|---|---|---|---|---|\n",
    );
    let four_more_rays: Vec<f64> = gi[0][1].iter().zip(&gi[0][0]).map(|(a, b)| a - b).collect();
    for (r, &n) in rays.iter().enumerate() {
        let lookups: Vec<f64> = gi[0][r]
            .iter()
            .zip(&gi[1][r])
            .zip(&four_more_rays)
            .map(|((t, m), d)| (t - m) / d)
            .collect();
        table += &format!(
            "| {n} | {} | {} | {} | {} | {} | {} |\n",
            spread(gi[0][r].clone()),
            spread(gi[1][r].clone()),
            spread(gi[2][r].clone()),
            spread(per_block(&gi[0][r], &gi[1][r])),
            spread(per_block(&gi[2][r], &gi[0][r])),
            spread(lookups),
        );
    }
    let growth = spread(per_block(&gi[0][1], &gi[0][0]));
    println!(
        "adapter: {adapter}; 320×180, TracedGi::default() but the rays; GI ms = drained frame \
         less GI off for the same materials in the same block, median over {frames} frames, \
         median (min–max) over {blocks} interleaved blocks; ratios per block\n\n{table}\nCost \
         scaling check: GI at 8 / 4 rays, textured: {growth} (over 1.3 for GI's cost to be read \
         as growing with its rays: its other passes do not)"
    );
}
