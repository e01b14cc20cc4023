//! The generated glTF scenes load into the BVH and render with GI; a malformed or missing file
//! gives a clear error and the app keeps running.

use bevy::{
    asset::LoadState,
    camera::{Hdr, RenderTarget},
    gltf::GltfAssetLabel,
    prelude::*,
    world_serialization::WorldAssetRoot,
};
use bevy_traced_gi::{TracedGi, scene::TracedGiSceneStats};
use harness::example::{SceneLoad, report_scene_load_failures};
use harness::*;

fn app_loading(
    file: &str,
) -> Option<(
    App,
    Handle<Image>,
    Handle<bevy::world_serialization::WorldAsset>,
)> {
    let mut app = headless_app(None)?;
    app.insert_resource(SceneLoad {
        path: file.into(),
        error: None,
    })
    .add_systems(Update, report_scene_load_failures);
    let target = hdr_target(&mut app, UVec2::new(96, 64));
    let handle = app
        .world()
        .resource::<AssetServer>()
        .load(GltfAssetLabel::Scene(0).from_asset(file.to_string()));
    app.world_mut().spawn(WorldAssetRoot(handle.clone()));
    app.world_mut().spawn((
        Camera3d::default(),
        Hdr,
        Msaa::Off,
        TracedGi::default(),
        Transform::from_xyz(0.0, 2.5, 11.0).looking_at(Vec3::new(0.0, 2.0, 0.0), Vec3::Y),
        RenderTarget::Image(target.clone().into()),
    ));
    Some((app, target, handle))
}

#[test]
fn generated_scenes_load_into_the_bvh_and_render() {
    for (file, triangles) in [
        ("cornell_box.glb", 96),
        ("atrium.glb", 100_000),
        ("slats.glb", 1000),
    ] {
        let Some((mut app, target, _)) = app_loading(file) else {
            return;
        };
        update_until(&mut app, 600, |app| {
            app.world().resource::<TracedGiSceneStats>().triangles >= triangles
        });
        let image = capture(&mut app, &target);
        assert!(image.all_finite(), "{file}: NaN or Inf");
        assert!(image.mean_luminance() > 0.0, "{file}: black image");
        let stats = app.world().resource::<TracedGiSceneStats>().clone();
        eprintln!(
            "{file}: {} triangles, {} meshes",
            stats.triangles, stats.meshes
        );
        assert_eq!(app.world().resource::<SceneLoad>().error, None);
    }
}

#[test]
fn malformed_and_missing_files_give_an_error_and_the_app_runs_on() {
    for file in ["test/malformed.gltf", "no_such_file.glb"] {
        let Some((mut app, target, handle)) = app_loading(file) else {
            return;
        };
        update_until(&mut app, 300, |app| {
            app.world().resource::<SceneLoad>().error.is_some()
        });
        let error = app.world().resource::<SceneLoad>().error.clone().unwrap();
        eprintln!("{file}: {error}");
        assert!(
            error.contains("invalid glTF") || error.contains("not found"),
            "{file}: unclear error: {error}"
        );
        assert!(matches!(
            app.world().resource::<AssetServer>().load_state(&handle),
            LoadState::Failed(_)
        ));
        // The app keeps rendering (an empty scene: the sky).
        for _ in 0..5 {
            app.update();
        }
        assert!(capture(&mut app, &target).all_finite());
    }
}
