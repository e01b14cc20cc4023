//! GI's time on an opaque scene without textures: the textures benchmark's sunlit room with
//! plain colours, at 320×180 with the defaults. What an A/B of two builds compares (the build
//! before texture coordinates and alpha masks against this one: `benches/ab_opaque.py`), so it
//! uses only what both have. `cargo bench --bench opaque_scene` (`--profile dev` to reuse the
//! tests' build; `-- --blocks N`).
//!
//! Prints one line per block, `gi_ms <ms>`: the median wall time of a frame with the GPU drained
//! with GI on less the same with GI off, measured one after the other (on a CPU adapter the pass
//! timestamps land where the driver synchronises, not where the passes ran); then
//! `rays_scaling <ratio>`, GI at 8 rays over GI at 4 over the blocks, to check that what is
//! measured grows with the work.

use bevy::{camera::RenderTarget, prelude::*};
use bevy_traced_gi::TracedGi;
use harness::*;

/// Median wall time of a frame with the GPU drained, over `frames` frames.
fn measure(app: &mut App, frames: usize) -> f64 {
    median((0..frames).map(|_| drained_frame_ms(app)).collect()).unwrap_or(0.0)
}

/// GI's ms with `rays` rays per pixel: GI on less GI off.
fn gi_ms(app: &mut App, camera: Entity, rays: u32, frames: usize) -> f64 {
    let mut on_off = [0.0; 2];
    for (k, enabled) in [false, true].into_iter().enumerate() {
        let mut gi = app.world_mut().get_mut::<TracedGi>(camera).unwrap();
        gi.enabled = enabled;
        gi.rays_per_pixel = rays;
        // Warm-up: the last setting's frames drain.
        for _ in 0..4 {
            app.update();
        }
        on_off[k] = measure(app, frames);
    }
    on_off[1] - on_off[0]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let blocks = args
        .iter()
        .position(|a| a == "--blocks")
        .and_then(|i| args.get(i + 1)?.parse().ok())
        .unwrap_or(5);
    let frames = 16;
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let target = hdr_target(&mut app, UVec2::new(320, 180));
    let world = app.world_mut();
    let colours = [
        Color::srgb_u8(180, 180, 180),
        Color::srgb_u8(215, 150, 145),
        Color::srgb_u8(150, 160, 210),
        Color::srgb_u8(130, 180, 70),
    ];
    let materials: Vec<_> = colours
        .into_iter()
        .map(|c| {
            world
                .resource_mut::<Assets<StandardMaterial>>()
                .add(StandardMaterial::from_color(c))
        })
        .collect();
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let floor = meshes.add(Plane3d::default().mesh().size(10.0, 10.0));
    let wall = meshes.add(Rectangle::new(10.0, 4.0));
    let cube = meshes.add(Cuboid::new(1.0, 1.0, 1.0));
    world.spawn((Mesh3d(floor), MeshMaterial3d(materials[0].clone())));
    for (k, (x, z, turn)) in [(0.0, -5.0, 0.0), (-5.0, 0.0, 0.5), (5.0, 0.0, -0.5)]
        .into_iter()
        .enumerate()
    {
        world.spawn((
            Mesh3d(wall.clone()),
            MeshMaterial3d(materials[1 + k].clone()),
            Transform::from_xyz(x, 2.0, z)
                .with_rotation(Quat::from_rotation_y(turn * std::f32::consts::PI)),
        ));
    }
    for i in 0..12 {
        let (x, z) = ((i % 4) as f32 * 2.0 - 3.0, (i / 4) as f32 * 2.0 - 2.0);
        world.spawn((
            Mesh3d(cube.clone()),
            MeshMaterial3d(materials[i % 4].clone()),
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
    let mut scaling = Vec::new();
    for _ in 0..blocks {
        let four = gi_ms(&mut app, camera, 4, frames);
        println!("gi_ms {four:.3}");
        scaling.push(gi_ms(&mut app, camera, 8, frames) / four);
    }
    println!("rays_scaling {:.3}", median(scaling).unwrap_or(f64::NAN));
}
