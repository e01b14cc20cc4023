//! The method, per GI view and frame: near-field occlusion ([`near_field`]), the world-space
//! irradiance cache that carries light beyond one bounce ([`world_cache`]), the far field traced
//! against the scene ([`far_trace`]), its filter ([`filter`]), and the composition with Bevy's
//! image ([`composite`]). Each family has its plugin; their order in Bevy's `Core3d` schedule is
//! written here, once.

pub mod composite;
pub mod far_trace;
pub mod filter;
pub mod near_field;
pub mod world_cache;

use bevy::{
    core_pipeline::{
        core_3d::main_opaque_pass_3d,
        schedule::{Core3d, Core3dSystems},
    },
    pbr::deferred::deferred_lighting,
    prelude::*,
    render::RenderApp,
};

/// The method's passes and their frame order.
pub struct GiPlugin;

impl Plugin for GiPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins((
            near_field::NearFieldPlugin,
            world_cache::WorldCachePlugin,
            far_trace::FarTracePlugin,
            filter::FilterPlugin,
            composite::CompositePlugin,
        ));
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        // After the prepasses (depth, normals, G-buffer) and before the main pass: AO, then the
        // world cache's update, the far field and its filter; the composite adds to Bevy's
        // deferred lighting before the forward opaque pass draws over it. A family its plugin refused has no pipeline and
        // does not run.
        render_app.add_systems(
            Core3d,
            (
                (
                    near_field::near_field.run_if(
                        resource_exists::<near_field::hbao::HbaoPipeline>.or_else(
                            resource_exists::<near_field::ray_traced::RayTracedAoPipeline>,
                        ),
                    ),
                    world_cache::world_cache
                        .run_if(resource_exists::<world_cache::WorldCachePipeline>),
                    far_trace::far_trace.run_if(
                        resource_exists::<far_trace::FarTracePipeline>
                            .and_then(resource_exists::<world_cache::WorldCachePlaceholder>),
                    ),
                    filter::far_filter.run_if(resource_exists::<filter::FarFilterPipelines>),
                    far_trace::far_trace_unresolved.run_if(
                        resource_exists::<far_trace::UnresolvedTracePipeline>
                            .and_then(resource_exists::<world_cache::WorldCachePlaceholder>),
                    ),
                )
                    .chain()
                    .after(Core3dSystems::Prepass)
                    .before(Core3dSystems::MainPass),
                composite::composite
                    .run_if(resource_exists::<composite::CompositePipeline>)
                    .after(deferred_lighting)
                    .before(main_opaque_pass_3d)
                    .in_set(Core3dSystems::MainPass),
            ),
        );
    }
}
