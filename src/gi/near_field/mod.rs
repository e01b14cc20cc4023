//! The near field: the share of each pixel's hemisphere not blocked within the radius
//! ([`crate::NearFieldSettings`]), from the depth buffer ([`hbao`]) or traced against the scene
//! ([`ray_traced`]). Both write the view's AO texture at full resolution; the composite
//! multiplies the far irradiance by its detail under the trace's resolution (a pixel's AO over
//! the mean of its traced block's).

pub mod hbao;
pub mod history;
pub mod ray_traced;

use bevy::{
    prelude::*,
    render::{
        GpuResourceAppExt, Render, RenderApp,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, PipelineCache,
            ShaderStages, ShaderType, StorageTextureAccess, TextureSampleType,
            binding_types::{texture_2d, texture_storage_2d, uniform_buffer},
        },
        renderer::{RenderContext, ViewQuery},
    },
};

use crate::{
    NearFieldOcclusion,
    render::{
        GiPrepareSystems, check_support,
        pass::PassRecorder,
        pass::{Dispatch, GiView, Threads, run_compute},
        specialization::ViewFeatures,
        textures::{AO_FORMAT, NEAR_FIELD_HISTORY_FORMAT},
        uniform::{PassParams, PassUniform, prepare_pass_params},
        view::ExtractedTracedGi,
    },
    scene::GpuScene,
    shaders,
};

use self::{
    hbao::HbaoPipeline,
    history::{NearFieldHistory, prepare_near_field_history},
    ray_traced::RayTracedAoPipeline,
};

/// The near field's shaders and pipelines (each refused alone where an adapter cannot run it).
pub struct NearFieldPlugin;

impl Plugin for NearFieldPlugin {
    fn build(&self, app: &mut App) {
        shaders::near_field_library(app);
        shaders::hbao::register(app);
        shaders::ray_traced_ao::register(app);
    }

    fn finish(&self, app: &mut App) {
        let hbao = check_support(app, "HBAO", HbaoPipeline::storage_needs());
        let needs = RayTracedAoPipeline::storage_needs(GpuScene::default().layout);
        let ray_traced = check_support(app, "ray-traced AO", needs);
        // Neither (or no render app at all): the near field does not run.
        if !(hbao || ray_traced) {
            return;
        }
        let render_app = app.sub_app_mut(RenderApp);
        if hbao {
            render_app.init_gpu_resource::<HbaoPipeline>();
        }
        if ray_traced {
            render_app.init_gpu_resource::<RayTracedAoPipeline>();
        }
        render_app.add_systems(
            Render,
            (
                prepare_pass_params::<NearFieldUniform>,
                prepare_near_field_history,
            )
                .in_set(GiPrepareSystems::Views),
        );
    }
}

/// Both pipelines' own group: the AO output, the near field's parameters, and last frame's and
/// this frame's history ([`history`]).
fn output_layout(label: &'static str) -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        label,
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                texture_storage_2d(AO_FORMAT, StorageTextureAccess::WriteOnly),
                uniform_buffer::<NearFieldUniform>(false),
                texture_2d(TextureSampleType::Uint),
                texture_storage_2d(NEAR_FIELD_HISTORY_FORMAT, StorageTextureAccess::WriteOnly),
            ),
        ),
    )
}

/// The near field's parameters (`NearFieldParams` in `shaders/gi/near_field/params.wgsl`).
#[derive(Clone, Copy, Debug, ShaderType)]
pub struct NearFieldUniform {
    /// Radius, world units.
    pub radius: f32,
    /// Strength (0 = off).
    pub strength: f32,
    /// HBAO: screen-space directions.
    pub directions: u32,
    /// HBAO: steps per direction.
    pub steps: u32,
    /// Ray-traced: rays per pixel.
    pub rays_per_pixel: u32,
    /// 0 on the frame the view's history starts over ([`crate::ResetGiHistory`]).
    pub history_valid: u32,
}

impl PassUniform for NearFieldUniform {
    fn for_view(gi: &ExtractedTracedGi, _: &ViewFeatures) -> Self {
        let near = &gi.settings.near_field;
        let (directions, steps, rays_per_pixel) = match near.occlusion {
            NearFieldOcclusion::Hbao { directions, steps } => {
                (directions.clamp(1, 32), steps.clamp(1, 32), 0)
            }
            NearFieldOcclusion::RayTraced { rays_per_pixel } => (
                0,
                0,
                rays_per_pixel.clamp(1, NearFieldOcclusion::MAX_RAYS_PER_PIXEL),
            ),
        };
        Self {
            radius: near.radius.max(1e-6),
            strength: near.strength.max(0.0),
            directions,
            steps,
            rays_per_pixel,
            history_valid: !gi.reset_history as u32,
        }
    }
}

/// Computes a GI view's near field (timed as `render/traced_gi/hbao` or
/// `render/traced_gi/ray_traced_ao`). Ray-traced occlusion needs the scene on the GPU: without
/// it (over the adapter's limits) nothing traces, as the far field does not either.
pub fn near_field(
    view: ViewQuery<(GiView, &PassParams<NearFieldUniform>, &NearFieldHistory)>,
    hbao: Option<Res<HbaoPipeline>>,
    ray_traced: Option<Res<RayTracedAoPipeline>>,
    pipeline_cache: Res<PipelineCache>,
    scene: Res<GpuScene>,
    recorder: PassRecorder,
    mut ctx: RenderContext,
) {
    let (view, params, history) = view.into_inner();
    let Some(params) = params.0.binding() else {
        return;
    };
    if !view.features.near_field {
        return;
    }
    // Which pipeline, and the groups it binds before its own (the scene, for rays).
    let (name, layout, id, scene_group) = match view.gi.settings.near_field.occlusion {
        NearFieldOcclusion::Hbao { .. } => {
            let Some(p) = hbao.as_deref() else { return };
            ("hbao", &p.layout, p.id, None)
        }
        NearFieldOcclusion::RayTraced { .. } => {
            let (Some(p), Some(group)) = (ray_traced.as_deref(), scene.bound.as_ref()) else {
                return;
            };
            ("ray_traced_ao", &p.layout, p.id, Some(group))
        }
    };
    let Some(compute) = pipeline_cache.get_compute_pipeline(id) else {
        return;
    };
    let ao = &view.textures.ao;
    let output = ctx.render_device().create_bind_group(
        format!("traced_gi_{name}").as_str(),
        &pipeline_cache.get_bind_group_layout(layout),
        &BindGroupEntries::sequential((
            &ao.default_view,
            params,
            history.textures.read(),
            history.textures.write(),
        )),
    );
    let size = ao.texture.size();
    let dispatch = Dispatch {
        pipeline: compute,
        groups: scene_group.into_iter().chain([&output]).collect(),
        threads: Threads::Grid(UVec2::new(size.width, size.height)),
    };
    run_compute(&mut ctx, name, &view, &[dispatch], &recorder, None);
}
