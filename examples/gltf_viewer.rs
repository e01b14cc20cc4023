//! Views any glTF file with traced GI: `cargo run --example gltf_viewer -- assets/atrium.glb`.
//!
//! Fly camera: WASD (and Q/E down/up) to move, right mouse button held to look around, Shift to
//! go faster. G toggles GI, V cycles the debug views, [ and ] halve and double the rays per
//! pixel. The text shows the settings and each GI pass's GPU time. With `--headless --frames N
//! --screenshot out.png` it renders without a display. A missing or malformed file gives an
//! error on screen and in the log, and the app keeps running.

use std::path::Path;

use bevy::{
    asset::AssetPlugin, gltf::GltfAssetLabel, input::mouse::AccumulatedMouseMotion, prelude::*,
    world_serialization::WorldAssetRoot,
};
use bevy_traced_gi::scene::TracedGiScene;
use harness::example::{
    ExampleArgs, SceneLoad, example_app_with_assets, gi_camera, report_scene_load_failures,
};

fn main() {
    let args = ExampleArgs::parse();
    let file = args
        .positional
        .first()
        .cloned()
        .unwrap_or_else(|| "assets/atrium.glb".into());
    // Serve the file's own folder, so any path works, not only files under assets/.
    let path = Path::new(&file);
    let folder = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let folder = std::fs::canonicalize(folder).unwrap_or(folder.to_path_buf());
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let assets = AssetPlugin {
        file_path: folder.to_string_lossy().into_owned(),
        ..default()
    };
    example_app_with_assets(&args, "bevy_traced_gi: glTF viewer", assets)
        .insert_resource(SceneLoad {
            path: file.clone(),
            error: None,
        })
        .insert_resource(SceneFile(name))
        .add_systems(Startup, setup)
        .add_systems(
            Update,
            (report_scene_load_failures, frame_scene, fly_camera),
        )
        .run();
}

#[derive(Resource)]
struct SceneFile(String);

fn setup(
    args: Res<ExampleArgs>,
    file: Res<SceneFile>,
    asset_server: Res<AssetServer>,
    mut commands: Commands,
    mut images: ResMut<Assets<Image>>,
) {
    commands.spawn(WorldAssetRoot(
        asset_server.load(GltfAssetLabel::Scene(0).from_asset(file.0.clone())),
    ));
    commands.spawn((
        gi_camera(&args, &mut images),
        Transform::from_xyz(0.0, 2.5, 11.0).looking_at(Vec3::new(0.0, 2.0, 0.0), Vec3::Y),
    ));
}

/// Once the first BVH is built, frames the scene ([`harness::example::framing`]).
fn frame_scene(
    scene: Res<TracedGiScene>,
    mut framed: Local<bool>,
    mut cameras: Query<&mut Transform, With<Camera3d>>,
) {
    let Some(bvh) = scene
        .bvh
        .as_ref()
        .filter(|b| b.triangle_count() > 0 && !*framed)
    else {
        return;
    };
    for mut t in &mut cameras {
        *t = harness::example::framing(bvh);
    }
    *framed = true;
}

fn fly_camera(
    time: Res<Time>,
    keys: Option<Res<ButtonInput<KeyCode>>>,
    mouse: Option<Res<ButtonInput<MouseButton>>>,
    motion: Option<Res<AccumulatedMouseMotion>>,
    mut cameras: Query<&mut Transform, With<Camera3d>>,
) {
    let (Some(keys), Some(mouse), Some(motion)) = (keys, mouse, motion) else {
        return;
    };
    let Ok(mut t) = cameras.single_mut() else {
        return;
    };
    if mouse.pressed(MouseButton::Right) {
        let (mut yaw, mut pitch, _) = t.rotation.to_euler(EulerRot::YXZ);
        yaw -= motion.delta.x * 0.003;
        pitch = (pitch - motion.delta.y * 0.003).clamp(-1.5, 1.5);
        t.rotation = Quat::from_euler(EulerRot::YXZ, yaw, pitch, 0.0);
    }
    let mut v = Vec3::ZERO;
    for (key, dir) in [
        (KeyCode::KeyW, t.forward().as_vec3()),
        (KeyCode::KeyS, t.back().as_vec3()),
        (KeyCode::KeyA, t.left().as_vec3()),
        (KeyCode::KeyD, t.right().as_vec3()),
        (KeyCode::KeyE, Vec3::Y),
        (KeyCode::KeyQ, Vec3::NEG_Y),
    ] {
        if keys.pressed(key) {
            v += dir;
        }
    }
    let speed = if keys.pressed(KeyCode::ShiftLeft) {
        12.0
    } else {
        3.0
    };
    t.translation += v.normalize_or_zero() * speed * time.delta_secs();
}
