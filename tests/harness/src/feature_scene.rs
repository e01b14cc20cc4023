//! A small scene with any subset of GI's features (lights by kind, shadows, emission, sky), for
//! the specialisation tests and benchmark.

use bevy::{light::GlobalAmbientLight, prelude::*};

/// What a test scene has.
#[derive(Clone, Copy)]
pub struct Has {
    pub directional: bool,
    pub point: bool,
    pub spot: bool,
    pub shadows: bool,
    pub emissive: bool,
    pub sky: bool,
}

pub const ALL: Has = Has {
    directional: true,
    point: true,
    spot: true,
    shadows: true,
    emissive: true,
    sky: true,
};

pub const NOTHING: Has = Has {
    directional: false,
    point: false,
    spot: false,
    shadows: false,
    emissive: false,
    sky: false,
};

/// A floor, a wall and two boxes (one glowing if `emissive`) under the lights `has` asks for.
pub fn spawn_scene(world: &mut World, has: Has) {
    world.insert_resource(if has.sky {
        GlobalAmbientLight {
            color: Color::srgb(0.6, 0.7, 1.0),
            brightness: 2000.0,
            ..default()
        }
    } else {
        GlobalAmbientLight::NONE
    });
    let mut mesh = |m: Mesh| world.resource_mut::<Assets<Mesh>>().add(m);
    let floor = mesh(Plane3d::default().mesh().size(20.0, 20.0).into());
    let wall = mesh(Cuboid::new(8.0, 4.0, 0.2).into());
    let cube = mesh(Cuboid::new(1.0, 1.0, 1.0).into());
    let mut material =
        |m: StandardMaterial| world.resource_mut::<Assets<StandardMaterial>>().add(m);
    let white = material(StandardMaterial::from_color(Color::srgb(0.8, 0.8, 0.8)));
    let red = material(StandardMaterial::from_color(Color::srgb(0.9, 0.1, 0.1)));
    let glow = material(StandardMaterial {
        base_color: Color::BLACK,
        emissive: if has.emissive {
            LinearRgba::rgb(20.0, 12.0, 4.0)
        } else {
            LinearRgba::BLACK
        },
        ..default()
    });
    world.spawn((Mesh3d(floor), MeshMaterial3d(white.clone())));
    world.spawn((
        Mesh3d(wall),
        MeshMaterial3d(red),
        Transform::from_xyz(0.0, 2.0, -2.0),
    ));
    world.spawn((
        Mesh3d(cube.clone()),
        MeshMaterial3d(white),
        Transform::from_xyz(-1.0, 0.5, 0.0),
    ));
    world.spawn((
        Mesh3d(cube),
        MeshMaterial3d(glow),
        Transform::from_xyz(1.5, 0.5, -0.5),
    ));
    if has.directional {
        world.spawn((
            DirectionalLight {
                illuminance: 20_000.0,
                shadow_maps_enabled: has.shadows,
                ..default()
            },
            Transform::from_xyz(3.0, 6.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
        ));
    }
    if has.point {
        world.spawn((
            PointLight {
                intensity: 200_000.0,
                range: 20.0,
                shadow_maps_enabled: has.shadows,
                ..default()
            },
            Transform::from_xyz(-2.0, 2.5, 1.0),
        ));
    }
    if has.spot {
        world.spawn((
            SpotLight {
                intensity: 400_000.0,
                range: 20.0,
                shadow_maps_enabled: has.shadows,
                outer_angle: 0.6,
                inner_angle: 0.4,
                ..default()
            },
            Transform::from_xyz(2.0, 3.0, 2.0).looking_at(Vec3::new(0.0, 0.0, -1.0), Vec3::Y),
        ));
    }
}
