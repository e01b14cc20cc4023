//! An animated character under GI: the skinned, morph-targeted arm Blender's glTF exporter wrote
//! (`assets/blender_arm.glb`, from `assets/sources/blender_arm.py`) waves beside a wall, its
//! animation played by Bevy's `AnimationPlayer`. GI traces the arm as Bevy draws it each frame:
//! its indirect shadow on the wall and floor and its orange bounce follow the arm, and the
//! forearm's morph target thickens it in the traced scene too.
//!
//! `cargo run --example animated_character` opens a window (G toggles GI, V cycles the debug
//! views); with `-- --headless --frames 60 --screenshot out.png` it renders without a display.

use std::time::Duration;

use bevy::{
    light::GlobalAmbientLight, prelude::*, time::TimeUpdateStrategy,
    world_serialization::WorldAssetRoot,
};
use bevy_traced_gi::scene::TracedGiSceneStats;
use harness::example::{ExampleArgs, example_app, gi_camera};

const ARM: &str = "blender_arm.glb";

/// The animation graph with the glTF's "Wave" clip, built once the file has loaded.
#[derive(Resource)]
struct Wave {
    graph: Handle<AnimationGraph>,
    node: AnimationNodeIndex,
}

fn main() {
    let args = ExampleArgs::parse();
    let mut app = example_app(&args, "bevy_traced_gi: an animated character");
    if args.headless {
        // Frames of 1/60 s whatever they take to render, so that `--frames N` shows the wave
        // N/60 s in (60: the arm at its lowest).
        app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / 60.0,
        )));
    }
    app.add_systems(Startup, setup)
        .add_systems(Update, (play_wave, report))
        .run();
}

fn setup(
    args: Res<ExampleArgs>,
    mut commands: Commands,
    server: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    mut images: ResMut<Assets<Image>>,
) {
    let white = materials.add(Color::srgb(0.8, 0.8, 0.8));
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(6.0, 6.0))),
        MeshMaterial3d(white.clone()),
    ));
    // The wall behind the arm, which takes its indirect shadow and its orange bounce.
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(4.0, 3.0, 0.1))),
        MeshMaterial3d(white),
        Transform::from_xyz(0.0, 1.5, -0.05),
    ));
    commands.spawn((
        WorldAssetRoot(server.load(GltfAssetLabel::Scene(0).from_asset(ARM))),
        Transform::from_xyz(-0.3, 0.0, 0.35),
    ));
    let (graph, node) =
        AnimationGraph::from_clip(server.load(GltfAssetLabel::Animation(0).from_asset(ARM)));
    commands.insert_resource(Wave {
        graph: graphs.add(graph),
        node,
    });
    commands.spawn((
        DirectionalLight {
            illuminance: 10_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::default().looking_to(Vec3::new(0.4, -1.0, -0.6), Vec3::Y),
    ));
    commands.insert_resource(GlobalAmbientLight {
        color: Color::WHITE,
        brightness: 300.0,
        ..default()
    });
    commands.spawn((
        gi_camera(&args, &mut images),
        Transform::from_xyz(0.3, 1.1, 3.4).looking_at(Vec3::new(0.2, 0.8, 0.0), Vec3::Y),
    ));
}

/// Starts the wave on the glTF's `AnimationPlayer` once the scene has spawned it, looping.
fn play_wave(
    mut commands: Commands,
    wave: Res<Wave>,
    mut players: Query<(Entity, &mut AnimationPlayer), Added<AnimationPlayer>>,
) {
    for (entity, mut player) in &mut players {
        let mut transitions = AnimationTransitions::new();
        transitions
            .play(&mut player, wave.node, Duration::ZERO)
            .repeat();
        commands
            .entity(entity)
            .insert((AnimationGraphHandle(wave.graph.clone()), transitions));
    }
}

/// Says once that GI traces the arm posed (and how much its refits cost).
fn report(
    stats: Res<TracedGiSceneStats>,
    players: Query<(), With<AnimationPlayer>>,
    mut said: Local<bool>,
) {
    if !*said && stats.deform_refits > 10 && !players.is_empty() {
        *said = true;
        info!(
            "GI traces {} posed mesh(es): {} refits, {} rebuilds, the last refit {:.2} ms",
            stats.deformed_meshes, stats.deform_refits, stats.deform_rebuilds, stats.last_deform_ms
        );
    }
}
