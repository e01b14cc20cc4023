//! What every GI pass of a view shares, and the plugin that prepares it each frame: extraction
//! ([`view`]), which passes run and what they are specialised on ([`specialization`]), the
//! view's textures ([`textures`]), its uniform ([`uniform`]) and `@group(0)` ([`bindings`]), how
//! a compute pass is encoded and timed ([`pass`], and [`pass_timing`] where only pass boundaries
//! can be timed, as on WebGPU), and what GI did ([`stats`]); those two read the GPU's results
//! back through `readback`.

pub mod bindings;
pub mod pass;
pub mod pass_timing;
mod readback;
pub mod specialization;
pub mod stats;
pub mod textures;
pub mod uniform;
pub mod view;

use bevy::{
    ecs::entity::EntityHashSet,
    pbr::{DefaultOpaqueRendererMethod, extract_ambient_light},
    prelude::*,
    render::{
        ExtractSchedule, GpuResourceAppExt, Render, RenderApp, RenderStartup, RenderSystems,
        diagnostic::RenderDiagnosticsPlugin, renderer::RenderDevice,
    },
};

use crate::{lighting::LightingSystems, scene::SceneUploadSystems, settings::TracedGi, shaders};

/// The order of the shared preparation in `RenderSystems::PrepareResources`.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GiPrepareSystems {
    /// Each view's [`specialization::ViewFeatures`] are decided (after the light lists).
    Features,
    /// Each view's textures and uniform (after the features, which the uniform reads).
    Views,
}

/// The shared render-world preparation of every GI view, the frame stats, and GI's defaults
/// for the app (deferred rendering, per-pass GPU timings).
pub struct GiRenderPlugin;

impl Plugin for GiRenderPlugin {
    fn build(&self, app: &mut App) {
        shaders::render_libraries(app);
        stats::build(app);
        app.init_resource::<pass_timing::PassTimings>()
            .add_systems(Last, pass_timing::publish_pass_timings);
        let timings = app.world().resource::<pass_timing::PassTimings>().clone();
        if !app.is_plugin_added::<RenderDiagnosticsPlugin>() {
            app.add_plugins(RenderDiagnosticsPlugin);
        }
        app.register_type::<TracedGi>()
            .register_type::<crate::settings::ResetGiHistory>()
            .insert_resource(DefaultOpaqueRendererMethod::deferred())
            .add_systems(PostUpdate, warn_about_camera_setup);
        let stats = app.world().resource::<stats::TracedGiStats>().clone();
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        render_app
            .insert_resource(stats)
            .insert_resource(timings)
            .add_systems(RenderStartup, pass_timing::init_pass_timestamps)
            .init_resource::<view::GiSupport>()
            .init_resource::<uniform::TracedGiUniforms>()
            .init_resource::<uniform::PassUniformUploads>()
            .configure_sets(
                Render,
                (GiPrepareSystems::Features, GiPrepareSystems::Views)
                    .chain()
                    .after(LightingSystems)
                    .after(SceneUploadSystems)
                    .in_set(RenderSystems::PrepareResources),
            )
            .add_systems(
                ExtractSchedule,
                (view::extract_traced_gi, view::clear_history_resets)
                    .chain()
                    .after(extract_ambient_light),
            )
            .add_systems(
                Render,
                (
                    drop_stale_views
                        .in_set(RenderSystems::PrepareResources)
                        .before(GiPrepareSystems::Features),
                    (specialization::prepare_view_features, stats::record_views)
                        .chain()
                        .in_set(GiPrepareSystems::Features),
                    (
                        textures::prepare_view_textures,
                        textures::prepare_unresolved_pixels,
                        uniform::prepare_view_uniforms,
                    )
                        .in_set(GiPrepareSystems::Views),
                    bindings::prepare_traced_gi_bind_groups
                        .in_set(RenderSystems::PrepareBindGroups),
                    stats::begin_frame.in_set(RenderSystems::PrepareAssets),
                    (stats::end_frame, pass_timing::resolve_pass_timestamps)
                        .chain()
                        .in_set(RenderSystems::Cleanup),
                ),
            );
    }

    fn finish(&self, app: &mut App) {
        if let Some(render_app) = app.get_sub_app_mut(RenderApp) {
            render_app.init_gpu_resource::<stats::RayCounters>();
        }
    }
}

/// Checks a pass family's storage needs against the adapter, once, in its plugin's `finish`:
/// the first family that does not fit turns GI off with one warning naming what it lacked.
/// Returns whether the family fits.
pub fn check_support(app: &mut App, family: &str, needs: pass::StorageNeeds) -> bool {
    let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
        return false;
    };
    let limits = render_app.world().resource::<RenderDevice>().limits();
    let Some(refusal) = needs.refusal(&limits) else {
        return true;
    };
    let mut support = render_app.world_mut().resource_mut::<view::GiSupport>();
    if support.refused.is_none() {
        warn!("traced GI is off: {family} {refusal}");
        support.refused = Some(format!("{family} {refusal}"));
    }
    false
}

/// What a view's GI owns: it goes when the view's GI does (no [`view::ExtractedTracedGi`]).
type ViewGiState = (
    textures::TracedGiViewTextures,
    bindings::TracedGiViewBindGroup,
    uniform::TracedGiUniformOffset,
    specialization::ViewFeatures,
);

/// Removes the GI state of views whose GI went off this frame.
fn drop_stale_views(
    mut commands: Commands,
    stale: Query<
        Entity,
        (
            With<textures::TracedGiViewTextures>,
            Without<view::ExtractedTracedGi>,
        ),
    >,
) {
    for entity in &stale {
        commands.entity(entity).remove::<ViewGiState>();
    }
}

/// A GI camera as its setup warning names it.
type GiCameraSetup<'a> = (Entity, Option<&'a Name>, &'a TracedGi, Option<&'a Msaa>);

/// Warns once per camera about settings GI cannot work with.
fn warn_about_camera_setup(
    cameras: Query<GiCameraSetup, Changed<TracedGi>>,
    mut warned: Local<EntityHashSet>,
) {
    for (entity, name, gi, msaa) in &cameras {
        if gi.enabled && msaa.is_none_or(|m| *m != Msaa::Off) && warned.insert(entity) {
            warn!(
                "traced GI: the camera {} needs Msaa::Off (deferred rendering has no MSAA); \
                 insert it on the camera, or GI will not run for it",
                crate::scene::describe::describe_entity(entity, name)
            );
        }
    }
}
