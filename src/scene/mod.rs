//! What the scene becomes on the GPU: gathering Bevy meshes into triangles ([`gather`]), a BVH
//! per mesh (BLAS) placed by instances under a top-level BVH ([`bvh`]) in the GPU's layout
//! ([`layout`]), the systems that keep it current as the app changes ([`tracking`]), and its
//! storage buffers ([`gpu`], [`upload`]). Skinned and morphed meshes are posed as Bevy draws them
//! ([`deform`]) and their BLASes refit each frame they move.

pub mod bvh;
pub mod deform;
pub mod describe;
pub mod gather;
pub mod geometry;
pub mod gpu;
pub mod layout;
pub mod materials;
mod mesh_copy;
pub mod textures;
pub mod traced_material;
pub mod tracking;
pub mod upload;

use bevy::{
    asset::AssetEventSystems,
    camera::visibility::VisibilitySystems,
    prelude::*,
    render::{Render, RenderApp, RenderSystems, extract_resource::ExtractResourcePlugin},
    transform::TransformSystems,
};

pub use bvh::{Blas, SceneBvh, SceneInstance};
pub use geometry::SceneGeometry;
pub use tracking::{TracedGiScene, TracedGiSceneStats};
pub use upload::GpuScene;

/// The render-world system that uploads a new BVH (GI's preparation runs after it).
#[derive(SystemSet, Clone, Debug, PartialEq, Eq, Hash)]
pub struct SceneUploadSystems;

/// Keeps a BVH of every visible `Mesh3d` current, on the CPU ([`TracedGiScene`]) and in GPU
/// storage buffers ([`GpuScene`] in the render world), shaded by its material where its type is
/// registered ([`traced_material`]; `StandardMaterial` is, by this plugin).
pub struct SceneBvhPlugin;

impl Plugin for SceneBvhPlugin {
    fn build(&self, app: &mut App) {
        // `#import bevy_traced_gi::scene::{..}` for every pass that traces rays.
        crate::shaders::scene_library(app);
        use tracking::{
            SceneBuildState, detect_scene_changes, finish_blas_builds, start_blas_builds,
            update_deformed_meshes, update_scene_tlas,
        };
        if !app.is_plugin_added::<traced_material::TracedMaterialPlugin<StandardMaterial>>() {
            app.add_plugins(traced_material::TracedMaterialPlugin::<StandardMaterial>::default());
        }
        app.register_type::<traced_material::NotTraced>()
            .register_type::<traced_material::TracedMesh3d>()
            .init_resource::<TracedGiScene>()
            .init_resource::<TracedGiSceneStats>()
            .init_resource::<SceneBuildState>()
            .add_plugins(ExtractResourcePlugin::<TracedGiScene>::default())
            .add_systems(
                PostUpdate,
                (
                    detect_scene_changes,
                    start_blas_builds,
                    finish_blas_builds,
                    update_deformed_meshes,
                    update_scene_tlas,
                )
                    .chain()
                    .after(TransformSystems::Propagate)
                    .after(VisibilitySystems::VisibilityPropagate)
                    .after(traced_material::TracedMaterialSystems)
                    // Asset events of this frame are written in PostUpdate: read them this frame.
                    .after(AssetEventSystems),
            );
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        render_app.init_resource::<GpuScene>().add_systems(
            Render,
            upload::upload_scene
                .in_set(SceneUploadSystems)
                .in_set(RenderSystems::PrepareResources),
        );
    }

    fn finish(&self, app: &mut App) {
        // Images with Bevy's default sampler wrap as the app's `ImagePlugin` says (every plugin
        // is built by now, whatever the order they were added in).
        let Some(default_sampler) = app
            .get_added_plugins::<bevy::image::ImagePlugin>()
            .first()
            .map(|p| p.default_sampler.clone())
        else {
            return;
        };
        app.world_mut()
            .resource_mut::<tracking::SceneBuildState>()
            .default_wrap = textures::TextureWrap::of_descriptor(&default_sampler);
    }
}
