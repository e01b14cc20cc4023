//! Real textures at ray hits: a checkered wall colours the floor in front of it square by
//! square, an emissive texture lights the floor in its letter's shape, alpha-masked quads let
//! light through where a fence of real geometry with the same holes does, and the headless ray
//! queries (CPU and GPU) skip masked-out texels alike.

use std::sync::Arc;

use bevy::{
    camera::Exposure,
    image::{ImageAddressMode, ImageSampler, ImageSamplerDescriptor},
    light::GlobalAmbientLight,
    prelude::*,
    render::RenderApp,
};
use bevy_traced_gi::{
    metrics::luminance,
    ray_query::Ray,
    reference::cpu::CpuReference,
    scene::{
        SceneBvh, SceneGeometry, TracedGiScene, TracedGiSceneStats,
        layout::GpuMaterial,
        textures::{SceneTextures, TEXTURE_LAYER_SIZE, TextureWrap, texture_ref},
    },
};
use harness::*;

const SIZE: UVec2 = UVec2::new(128, 72);
/// Frames whose raw far irradiance is averaged.
const FRAMES: usize = 16;
const PI: f32 = std::f32::consts::PI;

/// A headless app with no ambient light and a GI camera at `camera` rendering into a target.
fn scene_app(camera: Transform) -> Option<(App, Handle<Image>, Entity)> {
    let mut app = headless_app(None)?;
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, SIZE);
    let entity = spawn_gi_camera(app.world_mut(), &target, raw_far_field(), camera);
    Some((app, target, entity))
}

/// The mean of `FRAMES` captures after the scene has settled.
fn settled_mean(app: &mut App, target: &Handle<Image>) -> Captured {
    for _ in 0..6 {
        app.update();
    }
    mean_capture(app, target, FRAMES)
}

/// The camera and where it is, as the frames saw them.
fn camera_of(app: &mut App, camera: Entity) -> (Camera, GlobalTransform) {
    let world = app.world_mut();
    let (camera, transform) = world
        .query::<(&Camera, &GlobalTransform)>()
        .get(world, camera)
        .unwrap();
    (camera.clone(), *transform)
}

/// The pixel a world point lands on in the camera's view.
fn pixel_of(app: &mut App, camera: Entity, point: Vec3) -> UVec2 {
    let (camera, transform) = camera_of(app, camera);
    let p = camera.world_to_viewport(&transform, point).unwrap();
    p.as_uvec2().min(SIZE - 1)
}

/// Where the centre of `pixel` sees the floor (y = 0).
fn floor_point(app: &mut App, camera: Entity, pixel: UVec2) -> Vec3 {
    let (camera, transform) = camera_of(app, camera);
    let ray = camera
        .viewport_to_world(&transform, pixel.as_vec2() + 0.5)
        .unwrap();
    let t = -ray.origin.y / ray.direction.y;
    ray.origin + t * *ray.direction
}

fn correlation(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len() as f32;
    let (ma, mb) = (a.iter().sum::<f32>() / n, b.iter().sum::<f32>() / n);
    let cov: f32 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f32 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f32 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn a_checkered_wall_colours_the_floor_square_by_square() {
    // Looking straight down at the floor in front of the wall (seen edge-on).
    let camera = Transform::from_xyz(0.0, 5.0, 0.6).looking_at(Vec3::new(0.0, 0.0, 0.6), -Vec3::Z);
    let Some((mut app, target, camera_entity)) = scene_app(camera) else {
        return;
    };
    let world = app.world_mut();
    // 8 × 4 squares of 0.5 m over a 4 × 2 m wall: one texel each, red and white.
    let checker = srgb_image(8, 4, |x, y| {
        if (x + y).is_multiple_of(2) {
            [255, 255, 255, 255]
        } else {
            [255, 0, 0, 255]
        }
    });
    let checker = world.resource_mut::<Assets<Image>>().add(checker);
    let mut materials = world.resource_mut::<Assets<StandardMaterial>>();
    let wall_material = materials.add(StandardMaterial {
        base_color_texture: Some(checker),
        ..default()
    });
    let white = materials.add(StandardMaterial::default());
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let wall = meshes.add(Rectangle::new(4.0, 2.0));
    let floor = meshes.add(Plane3d::default().mesh().size(8.0, 8.0));
    // The wall stands on the floor at z = 0, facing +z (the rectangle's u runs along +x, v down).
    world.spawn((
        Mesh3d(wall),
        MeshMaterial3d(wall_material),
        Transform::from_xyz(0.0, 1.0, 0.0),
    ));
    world.spawn((Mesh3d(floor), MeshMaterial3d(white), Transform::default()));
    world.spawn((
        DirectionalLight {
            illuminance: 10_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::default().looking_to(Vec3::new(0.1, -1.0, -1.0), Vec3::Y),
    ));
    let far = settled_mean(&mut app, &target);
    assert_eq!(
        app.world().resource::<TracedGiSceneStats>().texture_layers,
        1
    );

    // Along a row of pixels on the floor 0.2 m in front of the wall: the far field's green over
    // red (white squares reflect both, red ones red only), at each pixel's own floor point.
    let row = pixel_of(&mut app, camera_entity, Vec3::new(0.0, 0.0, 0.2)).y;
    let (left, right) = (
        pixel_of(&mut app, camera_entity, Vec3::new(-1.95, 0.0, 0.2)).x,
        pixel_of(&mut app, camera_entity, Vec3::new(1.95, 0.0, 0.2)).x,
    );
    let pixels: Vec<UVec2> = (left..=right).map(|x| UVec2::new(x, row)).collect();
    let points: Vec<Vec3> = pixels
        .iter()
        .map(|&p| floor_point(&mut app, camera_entity, p))
        .collect();
    // E/π, as the debug views show it.
    let gpu: Vec<Vec3> = pixels
        .iter()
        .map(|p| PI * Vec3::from_slice(&far.at(p.x, p.y)[..3]))
        .collect();
    // The converged CPU reference at the same points (one bounce, its own estimator).
    let (bvh, lights) = traced_scene_and_lights(&app);
    let exposure = Exposure::default().exposure();
    let cpu = CpuReference {
        bvh: &bvh,
        lights: &lights,
        sky_radiance: Vec3::ZERO,
        exposure,
        bounces: 1,
    };
    let reference: Vec<Vec3> = points
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            cpu.irradiance(p + Vec3::Y * 1e-3, Vec3::Y, 4096, i as u64 + 1)
                .mean
        })
        .collect();
    let green_over_red = |c: &[Vec3]| c.iter().map(|c| c.y / c.x.max(1e-9)).collect::<Vec<_>>();
    // The square in front of each point (the wall's bottom row: texel row 3): 1 when white.
    let pattern: Vec<f32> = points
        .iter()
        .map(|p| {
            let column = ((p.x + 2.0) / 0.5).floor() as u32;
            ((column + 3).is_multiple_of(2)) as u32 as f32
        })
        .collect();
    let with_pattern = correlation(&green_over_red(&gpu), &pattern);
    let with_reference = correlation(&green_over_red(&gpu), &green_over_red(&reference));
    let error = (gpu
        .iter()
        .zip(&reference)
        .map(|(g, r)| (luminance(*g) - luminance(*r)).powi(2))
        .sum::<f32>()
        / reference.iter().map(|r| luminance(*r).powi(2)).sum::<f32>())
    .sqrt();
    let mean = |c: &[Vec3]| c.iter().map(|c| luminance(*c)).sum::<f32>() / c.len() as f32;
    eprintln!(
        "floor's far irradiance along the wall: {:.4} (CPU reference {:.4})",
        mean(&gpu),
        mean(&reference)
    );
    eprintln!(
        "green/red along the wall: correlation with the squares {with_pattern:.3}, with the CPU \
         reference's {with_reference:.3}; luminance relative RMS difference from the reference \
         {error:.3}"
    );
    assert!(with_pattern > 0.8, "{with_pattern}");
    assert!(with_reference > 0.9, "{with_reference}");
    assert!(error < 0.1, "{error}");
}

#[test]
fn an_emissive_letter_lights_the_floor_in_its_place() {
    let camera = Transform::from_xyz(0.0, 4.0, 0.0).looking_at(Vec3::ZERO, -Vec3::Z);
    let Some((mut app, target, camera_entity)) = scene_app(camera) else {
        return;
    };
    let world = app.world_mut();
    // 16 × 16 texels, black, with a white "L" in one corner: its stem at columns 2–4, rows
    // 1–8, its foot at rows 6–8, columns 2–10 (its centroid off the centre along both axes).
    let lit = |x: u32, y: u32| {
        ((2..5).contains(&x) && (1..9).contains(&y))
            || ((2..11).contains(&x) && (6..9).contains(&y))
    };
    let letter = srgb_image(
        16,
        16,
        |x, y| if lit(x, y) { [255; 4] } else { [0, 0, 0, 255] },
    );
    let letter = world.resource_mut::<Assets<Image>>().add(letter);
    let mut materials = world.resource_mut::<Assets<StandardMaterial>>();
    let sign_material = materials.add(StandardMaterial {
        base_color: Color::BLACK,
        emissive: LinearRgba::rgb(2000.0, 2000.0, 2000.0),
        emissive_texture: Some(letter),
        ..default()
    });
    let white = materials.add(StandardMaterial::default());
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let sign = meshes.add(Rectangle::new(1.0, 1.0));
    let floor = meshes.add(Plane3d::default().mesh().size(8.0, 8.0));
    // The sign hangs 0.3 m over the floor facing down (seen from above, its back is culled).
    let sign_at = Transform::from_xyz(0.0, 0.3, 0.0).looking_to(Vec3::Y, Vec3::Z);
    world.spawn((Mesh3d(sign), MeshMaterial3d(sign_material), sign_at));
    world.spawn((Mesh3d(floor), MeshMaterial3d(white), Transform::default()));
    let far = settled_mean(&mut app, &target);

    // Where the letter is: its texels' centres through the rectangle's UVs (u along +x,
    // v down its local y), placed in the world.
    let mut letter_sum = Vec3::ZERO;
    let mut letter_texels = 0.0;
    for y in 0..16 {
        for x in 0..16 {
            if lit(x, y) {
                let (u, v) = ((x as f32 + 0.5) / 16.0, (y as f32 + 0.5) / 16.0);
                letter_sum += sign_at.transform_point(Vec3::new(u - 0.5, 0.5 - v, 0.0));
                letter_texels += 1.0;
            }
        }
    }
    let letter_centroid = (letter_sum / letter_texels).xz();
    // The floor's far irradiance over a 3 × 3 m square under the sign.
    let (mut sum, mut weight) = (Vec2::ZERO, 0.0);
    for j in 0..31 {
        for i in 0..31 {
            let p = Vec3::new(-1.5 + 0.1 * i as f32, 0.0, -1.5 + 0.1 * j as f32);
            let pixel = pixel_of(&mut app, camera_entity, p);
            let e = luminance(Vec3::from(far.mean_rgb(pixel.x, pixel.y, 0)));
            sum += e * p.xz();
            weight += e;
        }
    }
    let light_centroid = sum / weight;
    eprintln!(
        "letter's centroid {letter_centroid:.3}, the floor's light's {light_centroid:.3} (the \
         sign's centre: 0, 0)"
    );
    assert!(weight > 0.0);
    // The letter sits well off the sign's centre, along both axes, where uniform emission would
    // centre the light.
    assert!(
        letter_centroid.abs().min_element() > 0.1,
        "{letter_centroid}"
    );
    assert!(
        light_centroid.distance(letter_centroid) < 0.05,
        "{light_centroid} vs {letter_centroid}"
    );
}

/// Mean far irradiance (luminance) on a wall whose light comes from a floor lit by the sun
/// through a horizontal fence of 16 strips, every other one open: cut out of one quad by an
/// alpha mask (`masked`, with `mode`), or made of real strips.
fn wall_behind_a_fence(masked: bool, mode: AlphaMode) -> Option<f32> {
    let camera =
        Transform::from_xyz(0.0, 0.75, 2.0).looking_at(Vec3::new(0.0, 0.75, -1.0), Vec3::Y);
    let (mut app, target, camera_entity) = scene_app(camera)?;
    let world = app.world_mut();
    let strips = srgb_image(16, 1, |x, _| {
        if x.is_multiple_of(2) {
            [255, 255, 255, 255]
        } else {
            [255, 255, 255, 0]
        }
    });
    let strips = world.resource_mut::<Assets<Image>>().add(strips);
    let mut materials = world.resource_mut::<Assets<StandardMaterial>>();
    let white = materials.add(StandardMaterial::default());
    let fence_material = materials.add(StandardMaterial {
        base_color_texture: masked.then_some(strips),
        alpha_mode: mode,
        ..default()
    });
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let floor = meshes.add(Plane3d::default().mesh().size(6.0, 6.0));
    let wall = meshes.add(Rectangle::new(2.0, 1.5));
    let quad = meshes.add(Rectangle::new(6.0, 6.0));
    let strip = meshes.add(Rectangle::new(6.0 / 16.0, 6.0));
    world.spawn((
        Mesh3d(floor),
        MeshMaterial3d(white.clone()),
        Transform::default(),
    ));
    world.spawn((
        Mesh3d(wall),
        MeshMaterial3d(white),
        Transform::from_xyz(0.0, 0.75, -1.0),
    ));
    // The fence, 6 × 6 m at 2 m, facing down; strips of 6/16 m along x.
    let fence_at = Transform::from_xyz(0.0, 2.0, 0.0).looking_to(Vec3::Y, Vec3::Z);
    if masked {
        world.spawn((Mesh3d(quad), MeshMaterial3d(fence_material), fence_at));
    } else {
        for k in (0..16).step_by(2) {
            let x = -3.0 + (k as f32 + 0.5) * 6.0 / 16.0;
            world.spawn((
                Mesh3d(strip.clone()),
                MeshMaterial3d(fence_material.clone()),
                fence_at * Transform::from_xyz(x, 0.0, 0.0),
            ));
        }
    }
    world.spawn((
        DirectionalLight {
            illuminance: 10_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::default().looking_to(Vec3::new(0.3, -1.0, 0.2), Vec3::Y),
    ));
    let far = settled_mean(&mut app, &target);
    // The wall's middle 80%.
    let mut corner = |x: f32, y: f32| pixel_of(&mut app, camera_entity, Vec3::new(x, y, -1.0));
    let (a, b) = (corner(-0.8, 1.35), corner(0.8, 0.15));
    let (mut sum, mut n) = (0.0, 0.0);
    for y in a.y.min(b.y)..=a.y.max(b.y) {
        for x in a.x.min(b.x)..=a.x.max(b.x) {
            sum += luminance(Vec3::from_slice(&far.at(x, y)[..3]));
            n += 1.0;
        }
    }
    Some(sum / n)
}

#[test]
fn an_alpha_masked_fence_lets_through_what_real_strips_do() {
    let Some(masked) = wall_behind_a_fence(true, AlphaMode::Mask(0.5)) else {
        return;
    };
    let strips = wall_behind_a_fence(false, AlphaMode::Opaque).unwrap();
    let opaque = wall_behind_a_fence(true, AlphaMode::Opaque).unwrap();
    eprintln!(
        "wall's far irradiance: alpha-masked fence {masked:.4}, fence of real strips {strips:.4} \
         (ratio {:.3}); the masked quad traced opaque {opaque:.4}",
        masked / strips
    );
    assert!((masked / strips - 1.0).abs() < 0.05, "{masked} vs {strips}");
    // The holes matter: closed, the fence leaves the floor in shadow.
    assert!(opaque < 0.5 * strips, "{opaque} vs {strips}");
}

#[test]
fn ray_queries_pass_through_masked_texels_on_cpu_and_gpu() {
    // A unit quad in z = 0 with UVs across it, masked by a checker of 8 × 8 texel squares.
    let quad = [
        (Vec3::new(0.0, 0.0, 0.0), Vec2::new(0.0, 0.0)),
        (Vec3::new(1.0, 0.0, 0.0), Vec2::new(1.0, 0.0)),
        (Vec3::new(1.0, 1.0, 0.0), Vec2::new(1.0, 1.0)),
        (Vec3::new(0.0, 1.0, 0.0), Vec2::new(0.0, 1.0)),
    ];
    let mut geometry = SceneGeometry::default();
    for [a, b, c] in [[0, 1, 2], [0, 2, 3]] {
        geometry.push(
            [quad[a].0, quad[b].0, quad[c].0],
            [Vec3::Z; 3],
            [quad[a].1, quad[b].1, quad[c].1],
            0,
        );
    }
    let n = TEXTURE_LAYER_SIZE;
    let mut textures = SceneTextures::default();
    let layer = textures.push_layer(
        (0..n * n)
            .map(|i| {
                [
                    255,
                    255,
                    255,
                    if ((i % n) / 8 + (i / n) / 8).is_multiple_of(2) {
                        255
                    } else {
                        0
                    },
                ]
            })
            .collect(),
    );
    geometry.materials = vec![GpuMaterial {
        base_color_texture: texture_ref(layer, [TextureWrap::Clamp; 2]),
        alpha_cutoff: 0.5,
        ..default()
    }];
    let bvh = SceneBvh::build(&geometry)
        .unwrap()
        .with_textures(Arc::new(textures));
    assert!(bvh.instance_masked(0));
    // Rays straight down through the centre of each 8-texel square.
    let rays: Vec<Ray> = (0..64)
        .map(|i| {
            let (x, y) = ((i % 8) as f32 + 0.5, (i / 8) as f32 + 0.5);
            Ray::new(Vec3::new(x / 8.0, y / 8.0, 1.0), Vec3::NEG_Z)
        })
        .collect();
    let cpu: Vec<bool> = rays.iter().map(|r| bvh.any_hit(r)).collect();
    let expected: Vec<bool> = (0..64u32)
        .map(|i| (i % 8 + i / 8).is_multiple_of(2))
        .collect();
    assert_eq!(cpu, expected);
    let closest: Vec<bool> = rays.iter().map(|r| bvh.closest_hit(r).is_some()).collect();
    assert_eq!(closest, expected);
    let Some(gpu) = harness::gpu() else {
        return;
    };
    let scene = gpu.upload(&bvh).unwrap();
    let gpu_closest: Vec<bool> = gpu
        .closest_hits(&scene, &rays)
        .iter()
        .map(|h| h.is_some())
        .collect();
    assert_eq!(gpu_closest, expected);
    let gpu_any = gpu.any_hits(&scene, &rays);
    assert_eq!(gpu_any, expected);
    // Traced opaque, the same quad stops every ray.
    let mut opaque = bvh.clone();
    opaque.materials[0].alpha_cutoff = 0.0;
    assert!(rays.iter().all(|r| opaque.any_hit(r)));
}

#[test]
fn repeating_textures_sample_wrapped_coordinates() {
    // A sampler that repeats: u = 1.25 reads as 0.25.
    let mut stripes = srgb_image(
        4,
        1,
        |x, _| if x == 1 { [255, 0, 0, 255] } else { [255; 4] },
    );
    stripes.sampler = ImageSampler::Descriptor(ImageSamplerDescriptor {
        address_mode_u: ImageAddressMode::Repeat,
        ..default()
    });
    let mut textures = SceneTextures::default();
    let layer = textures.add_image(&stripes).unwrap();
    let wrap = TextureWrap::of_sampler(&stripes.sampler, [TextureWrap::Clamp; 2]);
    assert_eq!(wrap, [TextureWrap::Repeat, TextureWrap::Clamp]);
    let reference = texture_ref(layer, wrap);
    let inside = textures.sample(reference, Vec2::new(0.375, 0.5));
    let wrapped = textures.sample(reference, Vec2::new(1.375, 0.5));
    assert_eq!(inside, wrapped);
    assert!(inside.y < 0.01, "{inside}");
}

/// More textures than the layers hold: 256 get layers (resampled off the main thread, all in
/// the first scene published), the rest are read by their mean colour, the stats say so, and the
/// scene still uploads and binds.
#[test]
fn textures_beyond_the_layers_cap_fall_back_to_their_mean_colour() {
    use bevy_traced_gi::scene::{GpuScene, layout::NO_TEXTURE, textures::MAX_TEXTURE_LAYERS};
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let extra = 4;
    let count = MAX_TEXTURE_LAYERS + extra;
    // Each texture one colour of its own (sRGB bytes), so each material shows which it got.
    let colour = |i: u32| [(i % 256) as u8, (50 + 100 * (i / 256)) as u8, 200];
    let world = app.world_mut();
    let mesh = world
        .resource_mut::<Assets<Mesh>>()
        .add(Cuboid::new(0.5, 0.5, 0.5));
    for i in 0..count {
        let [r, g, b] = colour(i);
        let texture = world
            .resource_mut::<Assets<Image>>()
            .add(srgb_image(4, 4, |_, _| [r, g, b, 255]));
        let material = world
            .resource_mut::<Assets<StandardMaterial>>()
            .add(StandardMaterial {
                base_color_texture: Some(texture),
                ..default()
            });
        world.spawn((
            Mesh3d(mesh.clone()),
            MeshMaterial3d(material),
            Transform::from_xyz((i % 16) as f32, 0.0, (i / 16) as f32),
        ));
    }
    let stats = |app: &App| app.world().resource::<TracedGiSceneStats>().clone();
    update_until(&mut app, 500, |app| stats(app).bvh_builds >= 1);
    // The first scene published already has every layer (resampled beside the frames): none
    // of it was traced white.
    let stats = stats(&app);
    assert_eq!(stats.materials, count as usize);
    assert_eq!(stats.texture_layers, MAX_TEXTURE_LAYERS);
    assert_eq!(stats.textures_over_cap, extra as usize);
    let layer_bytes = (TEXTURE_LAYER_SIZE * TEXTURE_LAYER_SIZE * 4) as u64;
    assert_eq!(stats.texture_bytes, MAX_TEXTURE_LAYERS as u64 * layer_bytes);

    let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
    let mut seen: Vec<[f32; 3]> = bvh
        .materials
        .iter()
        .map(|m| {
            let texture = bvh.textures.mean(m.base_color_texture).truncate();
            (Vec3::from_array(m.base_color) * texture).to_array()
        })
        .collect();
    let without_layer = bvh
        .materials
        .iter()
        .filter(|m| m.base_color_texture == NO_TEXTURE)
        .count();
    assert_eq!(without_layer, extra as usize);
    let mut expected: Vec<[f32; 3]> = (0..count)
        .map(|i| {
            let [r, g, b] = colour(i);
            LinearRgba::from(Srgba::rgb_u8(r, g, b))
                .to_vec3()
                .to_array()
        })
        .collect();
    let by_colour = |a: &[f32; 3], b: &[f32; 3]| a.partial_cmp(b).unwrap();
    seen.sort_by(by_colour);
    expected.sort_by(by_colour);
    for (got, want) in seen.iter().zip(&expected) {
        let error = (Vec3::from_array(*got) - Vec3::from_array(*want)).abs();
        assert!(error.max_element() < 5e-3, "{got:?} vs {want:?}");
    }

    // The layers upload and bind within the default limits.
    for _ in 0..3 {
        app.update();
    }
    let gpu = app.sub_app(RenderApp).world().resource::<GpuScene>();
    assert!(gpu.error.is_none(), "{:?}", gpu.error);
    assert!(gpu.bound.is_some());
}

/// An image with Bevy's default sampler wraps as the app's `ImagePlugin::default_sampler` says:
/// clamped by Bevy's default, repeated where the app sets a repeating default.
#[test]
fn images_with_the_default_sampler_wrap_as_the_image_plugin_says() {
    use bevy::render::settings::RenderCreation;
    let wrap_bits = |repeat_by_default: bool| -> Option<u32> {
        gpu()?;
        let mut plugins = headless_plugins(
            RenderCreation::Automatic(Box::default()),
            AssetPlugin::default(),
        )
        .disable::<bevy::render::pipelined_rendering::PipelinedRenderingPlugin>();
        if repeat_by_default {
            plugins = plugins.set(ImagePlugin {
                default_sampler: ImageSamplerDescriptor {
                    address_mode_u: ImageAddressMode::Repeat,
                    address_mode_v: ImageAddressMode::Repeat,
                    ..ImageSamplerDescriptor::linear()
                },
            });
        }
        let mut app = App::new();
        app.add_plugins(plugins)
            .add_plugins(bevy_traced_gi::TracedGiPlugin);
        app.finish();
        app.cleanup();
        let world = app.world_mut();
        let image = srgb_image(8, 8, |x, _| [(x * 30) as u8, 0, 0, 255]);
        assert_eq!(image.sampler, ImageSampler::Default);
        let texture = world.resource_mut::<Assets<Image>>().add(image);
        let material = world
            .resource_mut::<Assets<StandardMaterial>>()
            .add(StandardMaterial {
                base_color_texture: Some(texture),
                ..default()
            });
        let mesh = world
            .resource_mut::<Assets<Mesh>>()
            .add(Cuboid::new(1.0, 1.0, 1.0));
        world.spawn((Mesh3d(mesh), MeshMaterial3d(material)));
        update_until(&mut app, 300, |app| {
            app.world().resource::<TracedGiSceneStats>().bvh_builds >= 1
        });
        let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
        Some(bvh.materials[0].base_color_texture >> 16)
    };
    let Some(clamped) = wrap_bits(false) else {
        return;
    };
    assert_eq!(clamped, 0);
    assert_eq!(wrap_bits(true), Some(0b0101));
}

/// A texture that changes is resampled into its own layer (no other layer is touched, the scene
/// is published again with the new texels), and a removed image's layer goes to the next new one.
#[test]
fn a_changed_texture_is_resampled_into_its_layer_and_a_removed_ones_is_reused() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let solid = |c: [u8; 3]| srgb_image(8, 8, move |_, _| [c[0], c[1], c[2], 255]);
    let world = app.world_mut();
    let mut images = world.resource_mut::<Assets<Image>>();
    let red = images.add(solid([255, 0, 0]));
    let blue = images.add(solid([0, 0, 255]));
    let mut materials = world.resource_mut::<Assets<StandardMaterial>>();
    let textured = |texture: &Handle<Image>| StandardMaterial {
        base_color_texture: Some(texture.clone()),
        ..default()
    };
    let first = materials.add(textured(&red));
    let second = materials.add(textured(&blue));
    let mesh = world
        .resource_mut::<Assets<Mesh>>()
        .add(Cuboid::new(1.0, 1.0, 1.0));
    for (x, material) in [(0.0, first.clone()), (2.0, second.clone())] {
        world.spawn((
            Mesh3d(mesh.clone()),
            MeshMaterial3d(material),
            Transform::from_xyz(x, 0.0, 0.0),
        ));
    }
    let stats = |app: &App| app.world().resource::<TracedGiSceneStats>().clone();
    // The linear colour each material's layer holds (sorted), and the layers in the array.
    let colours = |app: &App| {
        let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
        let mut c: Vec<[u8; 3]> = bvh
            .materials
            .iter()
            .map(|m| {
                let mean = bvh.textures.mean(m.base_color_texture);
                [mean.x, mean.y, mean.z].map(|v| (v * 255.0).round() as u8)
            })
            .collect();
        c.sort();
        (c, bvh.textures.layers())
    };
    update_until(&mut app, 300, |app| stats(app).bvh_builds >= 1);
    assert_eq!(colours(&app), (vec![[0, 0, 255], [255, 0, 0]], 2));

    // Red becomes green: its layer is resampled in place.
    *app.world_mut()
        .resource_mut::<Assets<Image>>()
        .get_mut(&red)
        .unwrap() = solid([0, 255, 0]);
    update_until(&mut app, 300, |app| colours(app).0.contains(&[0, 255, 0]));
    assert_eq!(colours(&app), (vec![[0, 0, 255], [0, 255, 0]], 2));

    // Blue is removed and the second material reads a new yellow image: it takes blue's layer.
    let yellow = app
        .world_mut()
        .resource_mut::<Assets<Image>>()
        .add(solid([255, 255, 0]));
    app.world_mut()
        .resource_mut::<Assets<Image>>()
        .remove(&blue);
    app.world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .get_mut(&second)
        .unwrap()
        .base_color_texture = Some(yellow);
    update_until(&mut app, 300, |app| colours(app).0.contains(&[255, 255, 0]));
    assert_eq!(colours(&app), (vec![[0, 255, 0], [255, 255, 0]], 2));
}

/// An image written every frame (a CPU-animated texture): its resampling is never cancelled, so
/// the scene is published and its layer follows, a few frames behind; when the writes stop the
/// layer holds the last one.
#[test]
fn a_texture_written_every_frame_is_traced_a_few_frames_behind() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let solid = |c: [u8; 3]| srgb_image(64, 64, move |_, _| [c[0], c[1], c[2], 255]);
    let world = app.world_mut();
    let texture = world
        .resource_mut::<Assets<Image>>()
        .add(solid([255, 0, 0]));
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            base_color_texture: Some(texture.clone()),
            ..default()
        });
    let mesh = world
        .resource_mut::<Assets<Mesh>>()
        .add(Cuboid::new(1.0, 1.0, 1.0));
    world.spawn((Mesh3d(mesh), MeshMaterial3d(material)));
    let layer_colour = |app: &App| {
        let bvh = app.world().resource::<TracedGiScene>().bvh.clone()?;
        let mean = bvh.textures.mean(bvh.materials[0].base_color_texture);
        Some([mean.x, mean.y, mean.z].map(|v| (v * 255.0).round() as u8))
    };
    // Red and blue in turn, every frame, for 40 frames.
    let mut published = None;
    for frame in 0..40u32 {
        let c = if frame % 2 == 0 {
            [255, 0, 0]
        } else {
            [0, 0, 255]
        };
        *app.world_mut()
            .resource_mut::<Assets<Image>>()
            .get_mut(&texture)
            .unwrap() = solid(c);
        app.update();
        std::thread::sleep(std::time::Duration::from_millis(2));
        if let Some(colour) = layer_colour(&app) {
            // Always one of the texture's states, never white (no layer).
            assert!(colour == [255, 0, 0] || colour == [0, 0, 255], "{colour:?}");
            published.get_or_insert(frame);
        }
    }
    let published = published.expect("a scene published while its texture changes every frame");
    eprintln!("published at frame {published}");
    // Then green, and no more writes: the layer ends green.
    *app.world_mut()
        .resource_mut::<Assets<Image>>()
        .get_mut(&texture)
        .unwrap() = solid([0, 255, 0]);
    let frames = update_until(&mut app, 100, |app| layer_colour(app) == Some([0, 255, 0]));
    eprintln!("green after {frames} frames");
}
