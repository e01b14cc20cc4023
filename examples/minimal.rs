//! The least an app needs for traced GI: the plugin, a camera with `TracedGi`, and a scene.
//!
//! A white room open to one side, a red wall and a sun: with GI the floor by the wall turns
//! pink and the shadowed corners are lit by the light the walls reflect.
//!
//! `cargo run --example minimal` opens a window; G toggles GI.

use std::f32::consts::FRAC_PI_2;

use bevy::{camera::Hdr, prelude::*};
use bevy_traced_gi::{TracedGi, TracedGiPlugin};

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, TracedGiPlugin))
        .add_systems(Startup, setup)
        .add_systems(Update, toggle_gi)
        .run();
}

fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let white = materials.add(Color::srgb(0.8, 0.8, 0.8));
    let red = materials.add(Color::srgb(0.8, 0.1, 0.1));
    let slab = meshes.add(Cuboid::new(4.0, 0.1, 4.0));
    // Floor, ceiling, back wall, and a red wall on the left; the right side is open.
    commands.spawn((Mesh3d(slab.clone()), MeshMaterial3d(white.clone())));
    commands.spawn((
        Mesh3d(slab.clone()),
        MeshMaterial3d(white.clone()),
        Transform::from_xyz(0.0, 3.0, 0.0),
    ));
    commands.spawn((
        Mesh3d(slab.clone()),
        MeshMaterial3d(white.clone()),
        Transform::from_xyz(0.0, 1.5, -2.0).with_rotation(Quat::from_rotation_x(FRAC_PI_2)),
    ));
    commands.spawn((
        Mesh3d(slab),
        MeshMaterial3d(red),
        Transform::from_xyz(-2.0, 1.5, 0.0).with_rotation(Quat::from_rotation_z(FRAC_PI_2)),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.8, 1.2, 0.8))),
        MeshMaterial3d(white),
        Transform::from_xyz(0.4, 0.65, -0.6),
    ));
    // The sun comes in through the open side.
    commands.spawn((
        DirectionalLight {
            illuminance: 20_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(3.0, 2.5, 1.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    // GI reads Bevy's G-buffer: an HDR camera without MSAA (TracedGi adds the prepasses).
    commands.spawn((
        Camera3d::default(),
        Hdr,
        Msaa::Off,
        TracedGi::default(),
        Transform::from_xyz(0.0, 1.5, 5.5).looking_at(Vec3::new(0.0, 1.2, 0.0), Vec3::Y),
    ));
}

fn toggle_gi(keys: Res<ButtonInput<KeyCode>>, mut cameras: Query<&mut TracedGi>) {
    if keys.just_pressed(KeyCode::KeyG) {
        for mut gi in &mut cameras {
            gi.enabled = !gi.enabled;
        }
    }
}
