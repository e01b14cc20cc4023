//! The near field: horizon-based ambient occlusion from the depth buffer (`shaders/gi/hbao.wgsl`).

use bevy::{
    prelude::*,
    render::{
        GpuResourceAppExt, Render, RenderApp,
        render_resource::{
            BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            CachedComputePipelineId, PipelineCache, ShaderStages, ShaderType, StorageTextureAccess,
            binding_types::{texture_storage_2d, uniform_buffer},
        },
        renderer::{RenderContext, ViewQuery},
    },
};

use crate::{
    render::{
        GiPrepareSystems,
        bindings::common_layout,
        check_support,
        pass::{Dispatch, GiView, StorageNeeds, queue_compute, run_compute},
        specialization::ViewFeatures,
        stats::TracedGiStats,
        textures::AO_FORMAT,
        uniform::{PassParams, PassUniform, prepare_pass_params},
        view::ExtractedTracedGi,
    },
    shaders,
};

/// The near field ([`crate::HbaoSettings`]): its shader and pipeline.
pub struct HbaoPlugin;

impl Plugin for HbaoPlugin {
    fn build(&self, app: &mut App) {
        shaders::hbao::register(app);
    }

    fn finish(&self, app: &mut App) {
        if check_support(app, "HBAO", HbaoPipeline::storage_needs()) {
            app.sub_app_mut(RenderApp)
                .init_gpu_resource::<HbaoPipeline>()
                .add_systems(
                    Render,
                    prepare_pass_params::<HbaoUniform>.in_set(GiPrepareSystems::Views),
                );
        }
    }
}

/// `@group(1)`: the AO output and the pass's parameters.
fn hbao_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_hbao",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                texture_storage_2d(AO_FORMAT, StorageTextureAccess::WriteOnly),
                uniform_buffer::<HbaoUniform>(false),
            ),
        ),
    )
}

/// HBAO's parameters (`HbaoParams` in `shaders/gi/hbao.wgsl`).
#[derive(Clone, Copy, Debug, ShaderType)]
pub struct HbaoUniform {
    /// Radius, world units.
    pub radius: f32,
    /// Directions.
    pub directions: u32,
    /// Steps per direction.
    pub steps: u32,
    /// Strength (0 = off).
    pub strength: f32,
}

impl PassUniform for HbaoUniform {
    fn for_view(gi: &ExtractedTracedGi, _: &ViewFeatures) -> Self {
        let hbao = &gi.settings.hbao;
        Self {
            radius: hbao.radius.max(1e-6),
            directions: hbao.directions.clamp(1, 32),
            steps: hbao.steps.clamp(1, 32),
            strength: hbao.strength.max(0.0),
        }
    }
}

/// The HBAO pipeline.
#[derive(Resource)]
pub struct HbaoPipeline {
    /// `@group(1)`: the AO output.
    pub layout: BindGroupLayoutDescriptor,
    /// The compute pipeline.
    pub id: CachedComputePipelineId,
}

impl HbaoPipeline {
    /// Storage bindings of its pipeline (the common group and its own).
    pub fn storage_needs() -> StorageNeeds {
        StorageNeeds::of(&[common_layout(), hbao_layout()], ShaderStages::COMPUTE)
    }
}

impl FromWorld for HbaoPipeline {
    fn from_world(world: &mut World) -> Self {
        let layout = hbao_layout();
        let shader = shaders::hbao::load(world);
        let id = queue_compute(
            world,
            "traced_gi_hbao",
            std::slice::from_ref(&layout),
            shader,
            "hbao",
        );
        Self { layout, id }
    }
}

/// Runs HBAO for a GI view (timed as `render/traced_gi/hbao`).
pub fn hbao(
    view: ViewQuery<(GiView, &PassParams<HbaoUniform>)>,
    pipeline: Res<HbaoPipeline>,
    pipeline_cache: Res<PipelineCache>,
    stats: Res<TracedGiStats>,
    mut ctx: RenderContext,
) {
    let (view, params) = view.into_inner();
    if !view.features.hbao {
        return;
    }
    let (Some(compute), Some(params)) = (
        pipeline_cache.get_compute_pipeline(pipeline.id),
        params.0.binding(),
    ) else {
        return;
    };
    let ao = &view.textures.ao;
    let output = ctx.render_device().create_bind_group(
        "traced_gi_hbao",
        &pipeline_cache.get_bind_group_layout(&pipeline.layout),
        &BindGroupEntries::sequential((&ao.default_view, params)),
    );
    let size = ao.texture.size();
    run_compute(
        &mut ctx,
        "hbao",
        &view,
        &[Dispatch {
            pipeline: compute,
            groups: vec![&output],
            threads: UVec2::new(size.width, size.height),
        }],
        &stats,
        None,
    );
}
