//! A small scene with any subset of GI's features (lights by kind, shadows, emission, sky,
//! textures, alpha masks), for the specialisation tests and benchmark.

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
    /// A box's base colour is a checker texture (and the wall's, where it is masked, has holes).
    pub textured: bool,
    /// The wall is alpha-masked (with holes where it is also textured).
    pub masked: bool,
}

pub const ALL: Has = Has {
    directional: true,
    point: true,
    spot: true,
    shadows: true,
    emissive: true,
    sky: true,
    textured: true,
    masked: true,
};

pub const NOTHING: Has = Has {
    directional: false,
    point: false,
    spot: false,
    shadows: false,
    emissive: false,
    sky: false,
    textured: false,
    masked: false,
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
    let mut image = |i: Image| world.resource_mut::<Assets<Image>>().add(i);
    let checker = has.textured.then(|| {
        image(crate::srgb_image(16, 16, |x, y| {
            if (x / 4 + y / 4).is_multiple_of(2) {
                [230, 230, 230, 255]
            } else {
                [40, 90, 200, 255]
            }
        }))
    });
    // Vertical slits, a quarter of the wall, where light passes.
    let holes = (has.textured && has.masked).then(|| {
        image(crate::srgb_image(16, 4, |x, _| {
            [230, 40, 30, if x % 4 == 0 { 0 } else { 255 }]
        }))
    });
    let mut material =
        |m: StandardMaterial| world.resource_mut::<Assets<StandardMaterial>>().add(m);
    let white = material(StandardMaterial::from_color(Color::srgb(0.8, 0.8, 0.8)));
    let textured_white = material(StandardMaterial {
        base_color: Color::srgb(0.8, 0.8, 0.8),
        base_color_texture: checker,
        ..default()
    });
    let red = material(StandardMaterial {
        base_color: Color::srgb(0.9, 0.1, 0.1),
        base_color_texture: holes,
        alpha_mode: if has.masked {
            AlphaMode::Mask(0.5)
        } else {
            AlphaMode::Opaque
        },
        ..default()
    });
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
        MeshMaterial3d(textured_white),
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
