//! GI with the materials and entities of a real game: a wall of an `ExtendedMaterial` (Bevy's
//! usual way to customise `StandardMaterial`, here with a striped shader), a wall of a custom
//! `Material` of its own shader registered with GI through `TracedMaterial`, a detailed sphere
//! GI traces as a low-poly stand-in (`TracedMesh3d`), and a glass-like pane GI leaves out
//! (`NotTraced`).
//!
//! `cargo run --example custom_materials` opens a window (G toggles GI, V cycles the debug
//! views); with
//! `-- --headless --frames 60 --screenshot out.png` it renders without a display.

use std::f32::consts::FRAC_PI_2;

use bevy::{
    pbr::{ExtendedMaterial, MaterialExtension, MaterialPlugin},
    prelude::*,
    render::render_resource::AsBindGroup,
    shader::ShaderRef,
};
use bevy_traced_gi::{
    NotTraced, TracedMaterial, TracedMaterialPlugin, TracedMesh3d, TracedSurface,
};
use harness::example::{ExampleArgs, example_app, gi_camera};

/// A `StandardMaterial` drawn with stripes (`assets/shaders/stripes_extension.wgsl`). GI sees
/// its base: `ExtendedMaterial<StandardMaterial, _>` implements `TracedMaterial` already.
#[derive(Asset, AsBindGroup, Reflect, Debug, Clone, Default)]
struct Stripes {}

impl MaterialExtension for Stripes {
    fn fragment_shader() -> ShaderRef {
        "shaders/stripes_extension.wgsl".into()
    }

    fn deferred_fragment_shader() -> ShaderRef {
        "shaders/stripes_extension.wgsl".into()
    }
}

type StripedMaterial = ExtendedMaterial<StandardMaterial, Stripes>;

/// A flat, unlit colour (`assets/shaders/flat_color.wgsl`), with what rays see of it.
#[derive(Asset, TypePath, AsBindGroup, Clone)]
struct FlatColor {
    #[uniform(0)]
    color: LinearRgba,
}

impl Material for FlatColor {
    fn fragment_shader() -> ShaderRef {
        "shaders/flat_color.wgsl".into()
    }
}

impl TracedMaterial for FlatColor {
    fn traced_surface(&self) -> TracedSurface {
        // Rays see a diffuse surface of its colour.
        TracedSurface {
            base_color: self.color.into(),
            ..default()
        }
    }
}

fn main() {
    let args = ExampleArgs::parse();
    example_app(&args, "bevy_traced_gi: custom materials")
        .add_plugins((
            // Each material type: drawn by Bevy's plugin, traced by GI's.
            MaterialPlugin::<StripedMaterial>::default(),
            TracedMaterialPlugin::<StripedMaterial>::default(),
            MaterialPlugin::<FlatColor>::default(),
            TracedMaterialPlugin::<FlatColor>::default(),
        ))
        .add_systems(Startup, setup)
        .run();
}

fn setup(
    args: Res<ExampleArgs>,
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut standard: ResMut<Assets<StandardMaterial>>,
    mut striped: ResMut<Assets<StripedMaterial>>,
    mut flat: ResMut<Assets<FlatColor>>,
    mut images: ResMut<Assets<Image>>,
) {
    let white = standard.add(Color::srgb(0.8, 0.8, 0.8));
    let slab = meshes.add(Cuboid::new(4.0, 0.1, 4.0));
    // Floor, ceiling and back wall; the right side is open to the sun.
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
    // The left wall: a striped red `ExtendedMaterial`; GI bleeds its base red onto the floor.
    commands.spawn((
        Mesh3d(slab.clone()),
        MeshMaterial3d(striped.add(ExtendedMaterial {
            base: StandardMaterial::from(Color::srgb(0.8, 0.1, 0.1)),
            extension: Stripes {},
        })),
        Transform::from_xyz(-2.0, 1.5, 0.0).with_rotation(Quat::from_rotation_z(FRAC_PI_2)),
        Name::new("striped wall"),
    ));
    // A green block of the custom material: it casts GI's indirect shadow and bleeds green.
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.8, 1.2, 0.8))),
        MeshMaterial3d(flat.add(FlatColor {
            color: LinearRgba::rgb(0.1, 0.6, 0.15),
        })),
        Transform::from_xyz(0.6, 0.65, -0.8),
        Name::new("custom-material block"),
    ));
    // A detailed sphere GI traces as a 12-triangle box in its place.
    commands.spawn((
        Mesh3d(meshes.add(Sphere::new(0.4).mesh().ico(6).unwrap())),
        TracedMesh3d(meshes.add(Cuboid::new(0.7, 0.7, 0.7))),
        MeshMaterial3d(white.clone()),
        Transform::from_xyz(-0.8, 0.45, 0.4),
        Name::new("sphere traced as a box"),
    ));
    // A pane GI leaves out: light passes it as if it were glass.
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.05, 1.5, 1.5))),
        MeshMaterial3d(standard.add(StandardMaterial {
            base_color: Color::srgba(0.6, 0.8, 1.0, 0.3),
            alpha_mode: AlphaMode::Blend,
            ..default()
        })),
        Transform::from_xyz(1.2, 0.8, 0.6),
        NotTraced,
        Name::new("pane GI leaves out"),
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 20_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(3.0, 2.5, 1.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        gi_camera(&args, &mut images),
        Transform::from_xyz(0.0, 1.5, 5.5).looking_at(Vec3::new(0.0, 1.2, 0.0), Vec3::Y),
    ));
}
