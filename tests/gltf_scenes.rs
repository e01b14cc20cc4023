//! The generated glTF scenes, and one written by Blender's exporter, load into the BVH and
//! render with GI; a malformed or missing file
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

/// `file` loaded until its scene has `layers` texture layers, rendered once (finite, not black):
/// the app and its scene's stats.
fn rendered_with_layers(file: &str, layers: u32) -> Option<(App, TracedGiSceneStats)> {
    let (mut app, target, _) = app_loading(file)?;
    update_until(&mut app, 600, |app| {
        app.world().resource::<TracedGiSceneStats>().texture_layers >= layers
    });
    let image = capture(&mut app, &target);
    assert!(image.all_finite() && image.mean_luminance() > 0.0, "{file}");
    let stats = app.world().resource::<TracedGiSceneStats>().clone();
    Some((app, stats))
}

/// Instances whose triangles are alpha-tested (they show a masked material).
fn masked_instances(bvh: &bevy_traced_gi::scene::SceneBvh) -> usize {
    (0..bvh.instances.len())
        .filter(|&i| bvh.instance_masked(i))
        .count()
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
            "{file}: {} triangles, {} meshes, {} wound against their normals",
            stats.triangles, stats.meshes, stats.wound_against_normals
        );
        assert_eq!(app.world().resource::<SceneLoad>().error, None);
        // What Bevy draws is what rays hit: no triangle faces away from its normals (the
        // atrium's arches did, 1,536 of them, so Bevy culled the arches the tracer saw).
        assert_eq!(stats.wound_against_normals, 0, "{file}");
    }
}

#[test]
fn a_textured_gltf_traces_its_textures_transform_and_alpha_mask() {
    // Three textures: the checker floor, the sign's emission and the fence's mask.
    let Some((app, stats)) = rendered_with_layers("textured_yard.glb", 3) else {
        return;
    };
    assert_eq!(
        (
            stats.texture_layers,
            stats.texture_bytes,
            stats.textures_over_cap
        ),
        (3, 3 * 64 * 64 * 4, 0),
        "{stats:?}"
    );
    let bvh = app
        .world()
        .resource::<bevy_traced_gi::scene::TracedGiScene>()
        .bvh
        .clone()
        .unwrap();
    let textured = |m: &&bevy_traced_gi::scene::layout::GpuMaterial| m.base_color_texture != 0xffff;
    // The floor: KHR_texture_transform's scale 4 and the sampler's repeat (bits 16–19: 1, 1).
    assert!(
        bvh.materials.iter().filter(textured).any(|m| m.uv_transform == [4.0, 0.0, 0.0, 4.0]
            && m.base_color_texture >> 16 == 0b0101),
        "{:?}",
        bvh.materials
    );
    // The fence: alphaMode MASK with its cutoff, on the instance that shows it only.
    assert!(bvh.materials.iter().any(|m| m.alpha_cutoff == 0.5));
    assert_eq!(masked_instances(&bvh), 1);
    // The sign glows through its emissive texture: its mean is what emitters are picked by.
    assert!(
        bvh.materials
            .iter()
            .any(|m| m.emissive_texture != 0xffff && m.emissive_texture_mean < 0.5)
    );
    assert_eq!(app.world().resource::<SceneLoad>().error, None);
}

/// `blender_courtyard.glb`, written by Blender's own glTF exporter (`assets/sources/`): its
/// Mapping nodes' KHR_texture_transform (scale and offset, a quarter turn), its samplers'
/// repeat and clamp, the leaf card's MASK, the sign's emission texture with its strength and the
/// sun arrive in the scene GI traces, and it renders.
#[test]
fn a_gltf_from_blenders_exporter_traces_its_textures() {
    let file = "blender_courtyard.glb";
    let document = gltf::Gltf::open(format!("{}/assets/{file}", env!("CARGO_MANIFEST_DIR")))
        .expect("the asset parses");
    let generator = document
        .as_json()
        .asset
        .generator
        .clone()
        .unwrap_or_default();
    assert!(
        generator.starts_with("Khronos glTF Blender I/O"),
        "{generator}"
    );
    // Four textures: the floor's tiles, the wall's stripes, the sign's ring and the leaves.
    let Some((mut app, stats)) = rendered_with_layers(file, 4) else {
        return;
    };
    assert_eq!(
        (stats.meshes, stats.texture_layers, stats.textures_over_cap),
        (5, 4, 0),
        "{stats:?}"
    );
    let bvh = app
        .world()
        .resource::<bevy_traced_gi::scene::TracedGiScene>()
        .bvh
        .clone()
        .unwrap();
    let near = |a: [f32; 4], b: [f32; 4]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5);
    let wrap = |m: &bevy_traced_gi::scene::layout::GpuMaterial| m.base_color_texture >> 16;
    // The floor: scale 5 (tiles of 2 m), glTF's default sampler repeating (bits 16–19: 1, 1).
    assert!(
        bvh.materials
            .iter()
            .any(|m| near(m.uv_transform, [5.0, 0.0, 0.0, 5.0]) && wrap(m) == 0b0101),
        "{:?}",
        bvh.materials
    );
    // The wall: a quarter turn, clamped (bits 0).
    assert!(
        bvh.materials.iter().any(|m| m.base_color_texture != 0xffff
            && (near(m.uv_transform, [0.0, -1.0, 1.0, 0.0])
                || near(m.uv_transform, [0.0, 1.0, -1.0, 0.0]))
            && wrap(m) == 0),
        "{:?}",
        bvh.materials
    );
    // The leaf card: MASK at glTF's default cutoff, on its own instance.
    assert!(bvh.materials.iter().any(|m| m.alpha_cutoff == 0.5));
    assert_eq!(masked_instances(&bvh), 1);
    // The sign: emissive factor 1 × strength 4 through a texture lit on about a third of it.
    assert!(
        bvh.materials.iter().any(|m| m.emissive_texture != 0xffff
            && (m.emissive[1] - 4.0).abs() < 1e-3
            && (0.1..0.5).contains(&m.emissive_texture_mean)),
        "{:?}",
        bvh.materials
    );
    let mut suns = app.world_mut().query::<&DirectionalLight>();
    assert_eq!(suns.iter(app.world()).count(), 1);
    assert_eq!(app.world().resource::<SceneLoad>().error, None);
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
