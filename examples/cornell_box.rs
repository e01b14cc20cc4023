//! The Cornell box (original dimensions and colours, in metres) with traced GI.
//!
//! `cargo run --example cornell_box` opens a window (G toggles GI, V cycles the debug views,
//! [ and ] change the rays per pixel, N switches the near field; the text shows each GI pass's
//! GPU time); with `-- --headless --frames 60 --screenshot out.png` it renders without a display
//! and saves the image (`--no-gi`, `--debug 0..5`, `--rays N` too). `--check` renders with GI on
//! and off and reports whether GI bleeds the red wall's colour onto the floor.
//!
//! The same example is the web build (`web/`, `web/build.sh`): in a browser with WebGPU the flags
//! come from the page's address (`index.html?check&rays=8`).

use bevy::prelude::*;
use bevy_traced_gi::scene::TracedGiSceneStats;
use harness::{
    cornell::spawn_cornell_box,
    example::{BleedingCheckPlugin, ExampleArgs, example_app, gi_camera},
};

fn main() {
    let args = ExampleArgs::parse();
    example_app(&args, "bevy_traced_gi: Cornell box")
        .add_plugins(BleedingCheckPlugin)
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
    if args.load_triangles > 0 {
        // A UV sphere has 2 × sectors × (stacks − 1) triangles; 50 m under the floor no GI ray
        // from the box reaches it, and the camera does not see it.
        let n = ((args.load_triangles as f32 / 2.0).sqrt().ceil() as u32).max(3);
        commands.spawn((
            Mesh3d(meshes.add(Sphere::new(0.5).mesh().uv(n, n + 1))),
            MeshMaterial3d(materials.add(StandardMaterial::default())),
            Transform::from_xyz(0.0, -50.0, -2.8),
        ));
    }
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
