//! The method, per GI view and frame: near-field occlusion ([`near_field`]), the far field traced
//! against the scene ([`far_trace`]), its filter ([`filter`]), and the composition with Bevy's
//! image ([`composite`]). Each family has its plugin; their order in Bevy's `Core3d` schedule is
//! written here, once.

pub mod composite;
pub mod far_trace;
pub mod filter;
pub mod near_field;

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
            far_trace::FarTracePlugin,
            filter::FilterPlugin,
            composite::CompositePlugin,
        ));
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        // After the prepasses (depth, normals, G-buffer) and before the main pass: AO, then the
        // far field and its filter; the composite adds to Bevy's deferred lighting before the
        // forward opaque pass draws over it. A family its plugin refused has no pipeline and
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
                    far_trace::far_trace.run_if(resource_exists::<far_trace::FarTracePipeline>),
                    filter::far_filter.run_if(resource_exists::<filter::FarFilterPipelines>),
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
