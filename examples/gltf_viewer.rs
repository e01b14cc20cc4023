//! Views any glTF file with traced GI: `cargo run --example gltf_viewer -- assets/atrium.glb`.
//!
//! Fly camera: WASD (and Q/E down/up) to move, right mouse button held to look around, Shift to
//! go faster. G toggles GI, V cycles the debug views, [ and ] halve and double the rays per
//! pixel. The text shows the settings and each GI pass's GPU time. With `--headless --frames N
//! --screenshot out.png` it renders without a display. A missing or malformed file gives an
//! error on screen and in the log, and the app keeps running.

use std::path::Path;

use bevy::{
    asset::AssetPlugin,
    diagnostic::{DiagnosticPath, DiagnosticsStore},
    gltf::GltfAssetLabel,
    input::mouse::AccumulatedMouseMotion,
    prelude::*,
    world_serialization::WorldAssetRoot,
};
use bevy_traced_gi::{
    NearFieldOcclusion, TracedGi,
    render::stats::TracedGiStats,
    scene::{TracedGiScene, TracedGiSceneStats},
};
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
            (report_scene_load_failures, frame_scene, fly_camera, overlay),
        )
        .run();
}

#[derive(Resource)]
struct SceneFile(String);

#[derive(Component)]
struct Overlay;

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
    if !args.headless {
        commands.spawn((
            Overlay,
            Text::new(""),
            TextFont {
                font_size: FontSize::Px(14.0),
                ..default()
            },
            Node {
                position_type: PositionType::Absolute,
                top: px(8),
                left: px(8),
                ..default()
            },
        ));
    }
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

fn overlay(
    gi: Query<(Entity, &TracedGi)>,
    gi_stats: Res<TracedGiStats>,
    stats: Res<TracedGiSceneStats>,
    load: Res<SceneLoad>,
    diagnostics: Res<DiagnosticsStore>,
    mut text: Query<&mut Text, With<Overlay>>,
) {
    let (Ok((camera, gi)), Ok(mut text)) = (gi.single(), text.single_mut()) else {
        return;
    };
    let mut s = match &load.error {
        Some(e) => format!("could not load {}: {e}\n", load.path),
        None => format!(
            "{}: {} triangles, {} BVH builds\n",
            load.path, stats.triangles, stats.bvh_builds
        ),
    };
    s += &format!(
        "GI {} (G) | view {:?} (V) | {} rays/px ([ ]) | trace {:?} | filter {:?} | near field {:?} (N)\n",
        if gi.enabled { "on" } else { "off" },
        gi.debug_view,
        gi.clamped_rays_per_pixel(),
        gi.trace_resolution,
        gi.filter,
        gi.near_field.occlusion
    );
    let frame = gi_stats.last_frame();
    if let Some(view) = frame.view(camera) {
        s += &format!(
            "scene has: {} | {} rays, {} shadow rays per frame | passes: {}\n",
            view.features.names().join(", "),
            frame.rays,
            frame.shadow_rays,
            frame.passes_run(camera).join(", ")
        );
        if !view.far_field_traced {
            s += "far field: nothing gives light (no lights, emission or sky): not traced, 0\n";
        }
    }
    let near_field = match gi.near_field.occlusion {
        NearFieldOcclusion::Hbao { .. } => "hbao",
        NearFieldOcclusion::RayTraced { .. } => "ray_traced_ao",
    };
    for pass in [near_field, "far_trace", "far_filter", "composite"] {
        let gpu = diagnostics
            .get(&DiagnosticPath::new(format!(
                "render/traced_gi/{pass}/elapsed_gpu"
            )))
            .and_then(|d| d.smoothed());
        s += &match gpu {
            Some(ms) => format!("{pass}: {ms:.2} ms GPU\n"),
            None => {
                format!("{pass}: no GPU timing (adapter lacks timestamp queries, or not run)\n")
            }
        };
    }
    text.0 = s;
}
