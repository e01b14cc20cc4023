//! The Cornell box (original dimensions and colours, in metres), shared by the `cornell_box`
//! example and the tests that render it.

use bevy::prelude::*;

/// Reflectances of the original box's materials (Cornell University, measured data, averaged).
const WHITE: Color = Color::linear_rgb(0.725, 0.71, 0.68);
const RED: Color = Color::linear_rgb(0.63, 0.065, 0.05);
const GREEN: Color = Color::linear_rgb(0.14, 0.45, 0.091);

/// Room size: 5.56 m wide, 5.49 m high, 5.59 m deep; its open side faces +z.
pub const SIZE: Vec3 = Vec3::new(5.56, 5.49, 5.59);

/// The floor 0.25 m from the red wall, halfway in: where GI's colour bleeding shows.
pub const FLOOR_BY_RED_WALL: Vec3 = Vec3::new(-SIZE.x / 2.0 + 0.25, 0.0, -SIZE.z / 2.0);

/// How red a linear colour is: R / (G + B).
pub fn redness([r, g, b]: [f32; 3]) -> f32 {
    r / (g + b).max(1e-6)
}

/// Spawns the box, its blocks and lights; returns where the original camera stands.
pub fn spawn_cornell_box(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
) -> (Transform, Projection) {
    let mut material = |c: Color| {
        materials.add(StandardMaterial {
            base_color: c,
            perceptual_roughness: 1.0,
            ..default()
        })
    };
    let (white, red, green) = (material(WHITE), material(RED), material(GREEN));
    let (w, h, d) = (SIZE.x, SIZE.y, SIZE.z);
    let wall = 0.02;
    let mut slab = |size: Vec3, at: Vec3, m: &Handle<StandardMaterial>| {
        commands.spawn((
            Mesh3d(meshes.add(Cuboid::from_size(size))),
            MeshMaterial3d(m.clone()),
            Transform::from_translation(at),
        ));
    };
    slab(
        Vec3::new(w, wall, d),
        Vec3::new(0.0, -wall / 2.0, -d / 2.0),
        &white,
    ); // floor
    slab(
        Vec3::new(w, wall, d),
        Vec3::new(0.0, h + wall / 2.0, -d / 2.0),
        &white,
    ); // ceiling
    slab(
        Vec3::new(w, h, wall),
        Vec3::new(0.0, h / 2.0, -d - wall / 2.0),
        &white,
    ); // back
    slab(
        Vec3::new(wall, h, d),
        Vec3::new(-w / 2.0 - wall / 2.0, h / 2.0, -d / 2.0),
        &red,
    ); // left
    slab(
        Vec3::new(wall, h, d),
        Vec3::new(w / 2.0 + wall / 2.0, h / 2.0, -d / 2.0),
        &green,
    ); // right

    // The two blocks: 1.65 m cubes, the tall one 3.30 m high, turned as in the original.
    let mut block = |size: Vec3, at: Vec3, angle: f32| {
        commands.spawn((
            Mesh3d(meshes.add(Cuboid::from_size(size))),
            MeshMaterial3d(white.clone()),
            Transform::from_translation(at + Vec3::Y * size.y / 2.0)
                .with_rotation(Quat::from_rotation_y(angle)),
        ));
    };
    block(Vec3::splat(1.65), Vec3::new(0.95, 0.0, -1.7), -0.29);
    block(
        Vec3::new(1.65, 3.30, 1.65),
        Vec3::new(-0.9, 0.0, -3.7),
        0.29,
    );

    // The ceiling light: a 1.30 × 1.05 m emissive panel, plus a point light just below it.
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(1.30, 0.01, 1.05))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::BLACK,
            // The original's radiance (17, 12, 4), shown as is (emissive_exposure_weight 0).
            emissive: LinearRgba::rgb(17.0, 12.0, 4.0),
            ..default()
        })),
        Transform::from_xyz(0.0, h - 0.006, -d / 2.0),
    ));
    commands.spawn((
        PointLight {
            intensity: 400_000.0,
            range: 20.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(0.0, h - 0.3, -d / 2.0),
    ));

    (
        Transform::from_xyz(0.0, h / 2.0, 8.0).looking_at(Vec3::new(0.0, h / 2.0, 0.0), Vec3::Y),
        Projection::Perspective(PerspectiveProjection {
            fov: 39.3f32.to_radians(),
            ..default()
        }),
    )
}

/// [`spawn_cornell_box`] straight into a world (tests build their apps by hand).
pub fn spawn_cornell_box_in(world: &mut World) -> (Transform, Projection) {
    world
        .run_system_cached(
            |mut commands: Commands,
             mut meshes: ResMut<Assets<Mesh>>,
             mut materials: ResMut<Assets<StandardMaterial>>| {
                spawn_cornell_box(&mut commands, &mut meshes, &mut materials)
            },
        )
        .expect("the Cornell box spawns")
}

/// [`spawn_cornell_box_in`] plus a camera (`camera`: its other components) where the original's
/// stands.
pub fn spawn_cornell_view(world: &mut World, camera: impl Bundle) -> Entity {
    let (transform, projection) = spawn_cornell_box_in(world);
    world.spawn((transform, projection, camera)).id()
}
