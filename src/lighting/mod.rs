//! What gives the scene light, as the GI passes read it: Bevy's lights as a GPU list
//! ([`lights`]), the scene's emissive triangles ([`emitters`]) and the sky a GI camera's rays
//! see where they miss ([`sky`]).

pub mod emitters;
pub mod lights;
pub mod sky;

use bevy::{
    prelude::*,
    render::{Render, RenderApp, RenderSystems},
};

/// The render-world systems that keep the light list and the emitter list current.
#[derive(SystemSet, Clone, Debug, PartialEq, Eq, Hash)]
pub struct LightingSystems;

/// Keeps the light list, the emitter list and the GI cameras' sky current.
pub struct LightingPlugin;

impl Plugin for LightingPlugin {
    fn build(&self, app: &mut App) {
        crate::shaders::lighting_library(app);
        app.init_resource::<sky::BlackCubemap>()
            .add_systems(PostUpdate, sky::hand_environment_diffuse_to_gi);
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        render_app
            .init_resource::<lights::GpuLights>()
            .init_resource::<emitters::SceneEmitters>()
            .add_systems(
                Render,
                (
                    lights::prepare_gpu_lights,
                    // The emitters of the scene the upload has just bound.
                    emitters::prepare_scene_emitters.after(crate::scene::SceneUploadSystems),
                )
                    .in_set(LightingSystems)
                    .in_set(RenderSystems::PrepareResources),
            );
    }
}
