//! Real-time diffuse global illumination for Bevy on ordinary triangle meshes, without hardware
//! ray tracing.
//!
//! Add [`TracedGiPlugin`] to the app and [`TracedGi`] to a 3D camera (with `Msaa::Off`). Each
//! frame, for that camera:
//! 1. [`hbao`] computes horizon-based ambient occlusion from the depth buffer (the near field);
//! 2. [`far_trace`] traces a few cosine-weighted rays per pixel from the G-buffer against a BVH
//!    that [obvhs](https://docs.rs/obvhs) builds on the CPU ([`scene`]) and stores the incident
//!    irradiance, not multiplied by albedo (the far field);
//! 3. [`far_filter`] blurs it with a mip chain and an edge-aware upsample;
//! 4. [`composite`] adds albedo × AO × filtered irradiance / π to Bevy's direct lighting.
//!
//! [`reference`](mod@reference) replaces the method on a camera with a converged path-traced reference of the
//! same quantity, to judge its error on your own scene.
//!
//! [`ray_query`] traces rays against the same scene on the CPU or on any wgpu adapter, without
//! an `App`.
#![warn(missing_docs)]

pub mod composite;
pub mod environment;
pub mod far_filter;
pub mod far_trace;
pub mod features;
pub mod hbao;
pub mod pass;
pub mod ray_query;
pub mod reference;
pub mod scene;
pub mod settings;
mod shaders;
pub mod stats;
pub mod view;

use bevy::{
    core_pipeline::{
        core_3d::main_opaque_pass_3d,
        schedule::{Core3d, Core3dSystems},
    },
    ecs::entity::EntityHashSet,
    pbr::{DefaultOpaqueRendererMethod, deferred::deferred_lighting, extract_ambient_light},
    prelude::*,
    render::{
        ExtractSchedule, GpuResourceAppExt, Render, RenderApp, RenderSystems,
        diagnostic::RenderDiagnosticsPlugin,
        render_resource::{SpecializedComputePipelines, SpecializedRenderPipelines},
        renderer::RenderDevice,
    },
    shader::load_shader_library,
};

pub use reference::{TracedGiReference, TracedGiReferenceProgress};
pub use settings::{DebugView, FarFilter, HbaoSettings, TraceResolution, TracedGi};

/// Adds traced global illumination to an app: cameras with [`TracedGi`] get it.
///
/// The plugin makes deferred the default opaque renderer method (GI reads Bevy's G-buffer), adds
/// `RenderDiagnosticsPlugin` for per-pass GPU timings (`render/traced_gi/<pass>/elapsed_gpu` in
/// `DiagnosticsStore`), and keeps the scene BVH current (see [`scene`]).
#[derive(Default)]
pub struct TracedGiPlugin;

/// Storage textures a GI pass writes at most, and storage buffers it reads at most (the scene's
/// four and the light list): adapters below either get no GI, with one warning.
const STORAGE_TEXTURES_NEEDED: u32 = 1;
const STORAGE_BUFFERS_NEEDED: u32 = scene::gpu::SCENE_STORAGE_BUFFERS + 2;

impl Plugin for TracedGiPlugin {
    fn build(&self, app: &mut App) {
        load_shader_library!(app, "../shaders/common.wgsl");
        load_shader_library!(app, "../shaders/hit_shading.wgsl");
        hbao::register_shader(app);
        far_trace::register_shader(app);
        far_filter::register_shader(app);
        composite::register_shader(app);
        reference::register_shader(app);
        reference::build(app);
        stats::build(app);
        if !app.is_plugin_added::<RenderDiagnosticsPlugin>() {
            app.add_plugins(RenderDiagnosticsPlugin);
        }
        app.register_type::<TracedGi>()
            .insert_resource(DefaultOpaqueRendererMethod::deferred())
            .init_resource::<environment::BlackCubemap>()
            .add_plugins(scene::SceneBvhPlugin)
            .add_systems(
                PostUpdate,
                (
                    warn_about_camera_setup,
                    environment::hand_environment_diffuse_to_gi,
                ),
            );
    }

    fn finish(&self, app: &mut App) {
        let progress = app
            .world()
            .resource::<reference::TracedGiReferenceProgress>()
            .clone();
        let stats = app.world().resource::<stats::TracedGiStats>().clone();
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        let limits = render_app.world().resource::<RenderDevice>().limits();
        if limits.max_storage_textures_per_shader_stage < STORAGE_TEXTURES_NEEDED
            || limits.max_storage_buffers_per_shader_stage < STORAGE_BUFFERS_NEEDED
        {
            warn!(
                "traced GI is off: the adapter allows {} storage textures and {} storage buffers \
                 per shader stage; GI needs {STORAGE_TEXTURES_NEEDED} and {STORAGE_BUFFERS_NEEDED}",
                limits.max_storage_textures_per_shader_stage,
                limits.max_storage_buffers_per_shader_stage
            );
            return;
        }
        render_app
            .init_resource::<scene::lights::GpuLights>()
            .init_resource::<view::TracedGiUniforms>()
            .init_resource::<reference::ReferenceEmitters>()
            .insert_resource(progress)
            .insert_resource(stats)
            .init_resource::<SpecializedComputePipelines<far_trace::FarTracePipeline>>()
            .init_resource::<SpecializedComputePipelines<reference::ReferencePipeline>>()
            .init_gpu_resource::<stats::RayCounters>()
            .init_resource::<SpecializedRenderPipelines<composite::CompositePipeline>>()
            .init_gpu_resource::<hbao::HbaoPipeline>()
            .init_gpu_resource::<far_trace::FarTracePipeline>()
            .init_gpu_resource::<far_filter::FarFilterPipelines>()
            .init_gpu_resource::<composite::CompositePipeline>()
            .init_gpu_resource::<reference::ReferencePipeline>()
            .add_systems(
                ExtractSchedule,
                view::extract_traced_gi.after(extract_ambient_light),
            )
            .add_systems(
                Render,
                (
                    (
                        scene::lights::prepare_gpu_lights,
                        reference::prepare_reference_emitters,
                        features::prepare_view_features,
                        reference::prepare_reference,
                        view::prepare_traced_gi_views,
                    )
                        .chain()
                        .in_set(RenderSystems::PrepareResources),
                    composite::prepare_composite_pipelines.in_set(RenderSystems::Prepare),
                    far_trace::prepare_far_trace_pipelines.in_set(RenderSystems::PrepareBindGroups),
                    stats::begin_frame.in_set(RenderSystems::PrepareAssets),
                    stats::end_frame.in_set(RenderSystems::Cleanup),
                    view::prepare_traced_gi_bind_groups.in_set(RenderSystems::PrepareBindGroups),
                ),
            )
            .add_systems(
                Core3d,
                (
                    (
                        hbao::hbao,
                        far_trace::far_trace,
                        far_filter::far_filter,
                        reference::reference,
                    )
                        .chain()
                        .after(Core3dSystems::Prepass)
                        .before(Core3dSystems::MainPass),
                    composite::composite
                        .after(deferred_lighting)
                        .before(main_opaque_pass_3d)
                        .in_set(Core3dSystems::MainPass),
                ),
            );
    }
}

/// Warns once per camera about settings GI cannot work with.
fn warn_about_camera_setup(
    cameras: Query<(Entity, &TracedGi, Option<&Msaa>), Changed<TracedGi>>,
    mut warned: Local<EntityHashSet>,
) {
    for (entity, gi, msaa) in &cameras {
        if gi.enabled && msaa.is_none_or(|m| *m != Msaa::Off) && warned.insert(entity) {
            warn!(
                "traced GI: camera {entity} needs Msaa::Off (deferred rendering has no MSAA); \
                 insert it on the camera, or GI will not run for it"
            );
        }
    }
}
