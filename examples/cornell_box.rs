//! The Cornell box (original dimensions and colours, in metres) with traced GI.
//!
//! `cargo run --example cornell_box` opens a window (G toggles GI, V cycles the debug views,
//! [ and ] change the rays per pixel); with `-- --headless --frames 60 --screenshot out.png` it
//! renders without a display and saves the image (`--no-gi`, `--debug 0..5`, `--rays N` too).

use bevy::prelude::*;
use bevy_traced_gi::scene::TracedGiSceneStats;
use harness::{
    cornell::spawn_cornell_box,
    example::{ExampleArgs, example_app, gi_camera},
};

fn main() {
    let args = ExampleArgs::parse();
    example_app(&args, "bevy_traced_gi: Cornell box")
        .add_systems(Startup, setup)
        .add_systems(Update, report_scene)
        .run();
}

fn setup(
    args: Res<ExampleArgs>,
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut images: ResMut<Assets<Image>>,
) {
    let (camera, projection) = spawn_cornell_box(&mut commands, &mut meshes, &mut materials);
    commands.spawn((gi_camera(&args, &mut images), camera, projection));
}

fn report_scene(stats: Res<TracedGiSceneStats>) {
    if stats.is_changed() && stats.bvh_builds > 0 {
        info!(
            "scene BVH #{}: {} triangles, {} meshes, {} materials, {:.1} ms, {} bytes on the GPU",
            stats.bvh_builds,
            stats.triangles,
            stats.meshes,
            stats.materials,
            stats.last_build_ms,
            stats.gpu_bytes
        );
    }
}
