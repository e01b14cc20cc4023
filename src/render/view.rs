//! What each GI camera brings into the render world: its settings and sky, extracted each frame,
//! with Bevy's own ambient light turned off for it; and the slot through which another renderer
//! (the reference) takes the method's place on a view.

use bevy::{
    light::{AmbientLight, EnvironmentMapLight, GlobalAmbientLight},
    prelude::*,
    render::{Extract, render_resource::TextureView, sync_world::RenderEntity},
};

use crate::{
    lighting::sky::EnvironmentDiffuseForGi,
    scene::GpuScene,
    settings::{ResetGiHistory, TracedGi},
};

/// A GI camera's settings in the render world, with what extraction adds to them.
#[derive(Component, Clone, Debug)]
pub struct ExtractedTracedGi {
    /// The camera's settings.
    pub settings: TracedGi,
    /// Radiance of the uniform sky (the view's ambient light: colour × brightness).
    pub sky_radiance: Vec3,
    /// The view's `EnvironmentMapLight`.
    pub environment: Option<ViewEnvironment>,
    /// The camera asked for its temporal history to start over this frame
    /// ([`crate::settings::ResetGiHistory`]).
    pub reset_history: bool,
}

/// A GI view's `EnvironmentMapLight` as the far trace samples it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewEnvironment {
    /// The diffuse map (the camera's own, held aside while Bevy sees a black one).
    pub diffuse: AssetId<Image>,
    /// Its intensity.
    pub intensity: f32,
    /// Its rotation.
    pub rotation: Quat,
}

/// Something takes the method's place on this view (the reference renderer): the method's
/// passes skip it and the composite reads `irradiance` in place of the far field, with no AO.
/// Inserted at extraction by the plugin that replaces the method, filled in its prepare.
#[derive(Component, Clone, Default)]
pub struct IndirectOverride {
    /// Irradiance to compose, full resolution (`None` until it exists: nothing is composed).
    pub irradiance: Option<TextureView>,
}

/// Marks a camera whose Bevy ambient light we zeroed: with GI on, the traced sky replaces it.
#[derive(Component)]
pub struct AmbientSuppressed;

/// What extraction reads of a camera.
type GiCamera = (
    RenderEntity,
    &'static Camera,
    Option<&'static TracedGi>,
    Option<&'static AmbientLight>,
    Option<&'static EnvironmentMapLight>,
    Option<&'static EnvironmentDiffuseForGi>,
    Has<ResetGiHistory>,
);

/// Why GI cannot run on this adapter (render world), decided once when the plugins finish; GI
/// stays off for every camera while it is set.
#[derive(Resource, Default, Clone, Debug)]
pub struct GiSupport {
    /// The first refusal: which pass family, and what it lacked.
    pub refused: Option<String>,
}

/// Whether a camera's GI runs this frame: the one condition every extraction uses. A scene the
/// adapter cannot hold, or an adapter a pass family refused, turns GI off whole (Bevy's ambient
/// light stays on then).
pub fn gi_is_on(
    camera: &Camera,
    gi: Option<&TracedGi>,
    scene: Option<&GpuScene>,
    support: &GiSupport,
) -> bool {
    scene.is_none_or(|s| s.error.is_none())
        && support.refused.is_none()
        && camera.is_active
        && gi.is_some_and(|g| g.enabled)
}

/// Copies every 3D camera's GI state into the render world. With GI on, Bevy's own ambient light
/// is turned off for that view (`AmbientLight { brightness: 0 }`), so the sky is not counted
/// twice; it is restored when GI goes off.
pub fn extract_traced_gi(
    mut commands: Commands,
    cameras: Extract<Query<GiCamera, With<Camera3d>>>,
    global_ambient: Extract<Res<GlobalAmbientLight>>,
    suppressed: Query<(), With<AmbientSuppressed>>,
    scene: Option<Res<GpuScene>>,
    support: Res<GiSupport>,
) {
    for (entity, camera, gi, ambient, environment, held_diffuse, reset_history) in &cameras {
        let on = gi_is_on(camera, gi, scene.as_deref(), &support);
        let mut target = commands.entity(entity);
        if on {
            let (color, brightness) = match ambient {
                Some(a) => (a.color, a.brightness),
                None => (global_ambient.color, global_ambient.brightness),
            };
            target.insert((
                ExtractedTracedGi {
                    settings: gi.unwrap().clone(),
                    sky_radiance: color.to_linear().to_vec3() * brightness,
                    // The camera's own diffuse map (held aside while Bevy sees a black one).
                    environment: environment.map(|e| ViewEnvironment {
                        diffuse: held_diffuse.map_or(e.diffuse_map.id(), |h| h.0.id()),
                        intensity: e.intensity,
                        rotation: e.rotation,
                    }),
                    reset_history,
                },
                AmbientLight {
                    brightness: 0.0,
                    ..default()
                },
                AmbientSuppressed,
            ));
        } else {
            // What the view's GI owned goes with it (`super::drop_stale_views`).
            target.remove::<ExtractedTracedGi>();
            if suppressed.contains(entity) {
                target.remove::<AmbientSuppressed>();
                // Bevy's extraction re-inserts the camera's own AmbientLight each frame, if any.
                if ambient.is_none() {
                    target.remove::<AmbientLight>();
                }
            }
        }
    }
}

/// Removes [`ResetGiHistory`] from the main world once it is extracted (after
/// [`extract_traced_gi`], as Bevy's TAA clears its `reset`): it asks for one reset, not one per
/// frame.
pub fn clear_history_resets(mut main_world: ResMut<bevy::render::MainWorld>) {
    let resets: Vec<Entity> = main_world
        .query_filtered::<Entity, With<ResetGiHistory>>()
        .iter(&main_world)
        .collect();
    for entity in resets {
        main_world.entity_mut(entity).remove::<ResetGiHistory>();
    }
}
