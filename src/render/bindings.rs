//! `@group(0)` of every GI pass (`shaders/render/bindings.wgsl`, `hit_shading.wgsl` beside it):
//! the view, the GI uniform, the G-buffer inputs (depth, normals, G-buffer, motion vectors), the
//! light list and the environment map, one bind group per view.

use bevy::{
    core_pipeline::prepass::ViewPrepassTextures,
    prelude::*,
    render::{
        render_asset::RenderAssets,
        render_resource::{
            BindGroup, BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
            PipelineCache, SamplerBindingType, ShaderStages, TextureSampleType,
            binding_types::{
                sampler, storage_buffer_read_only_sized, texture_2d, texture_cube,
                texture_depth_2d, uniform_buffer,
            },
        },
        renderer::RenderDevice,
        texture::{FallbackImage, GpuImage},
        view::{ViewUniform, ViewUniforms},
    },
};

use super::{
    uniform::{TracedGiUniform, TracedGiUniforms},
    view::ExtractedTracedGi,
};
use crate::lighting::lights::GpuLights;

/// Layout of `@group(0)` in `shaders/render/bindings.wgsl` and `hit_shading.wgsl`.
pub fn common_layout() -> BindGroupLayoutDescriptor {
    BindGroupLayoutDescriptor::new(
        "traced_gi_common",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE | ShaderStages::FRAGMENT,
            (
                uniform_buffer::<ViewUniform>(true),
                uniform_buffer::<TracedGiUniform>(true),
                texture_depth_2d(),
                texture_2d(TextureSampleType::Float { filterable: false }),
                texture_2d(TextureSampleType::Uint),
                storage_buffer_read_only_sized(false, None),
                texture_cube(TextureSampleType::Float { filterable: true }),
                sampler(SamplerBindingType::Filtering),
                texture_2d(TextureSampleType::Float { filterable: false }),
            ),
        ),
    )
}

/// A view's `@group(0)`.
#[derive(Component)]
pub struct TracedGiViewBindGroup(pub BindGroup);

/// Builds each GI view's common bind group.
#[allow(clippy::too_many_arguments)]
pub fn prepare_traced_gi_bind_groups(
    mut commands: Commands,
    views: Query<(Entity, &ViewPrepassTextures, &ExtractedTracedGi)>,
    images: Res<RenderAssets<GpuImage>>,
    fallback: Res<FallbackImage>,
    view_uniforms: Res<ViewUniforms>,
    uniforms: Res<TracedGiUniforms>,
    lights: Res<GpuLights>,
    device: Res<RenderDevice>,
    pipeline_cache: Res<PipelineCache>,
) {
    let (Some(view_binding), Some(settings_binding), Some(lights_buffer)) = (
        view_uniforms.uniforms.binding(),
        uniforms.0.binding(),
        lights.buffer.as_ref(),
    ) else {
        return;
    };
    let layout = pipeline_cache.get_bind_group_layout(&common_layout());
    for (entity, prepass, gi) in &views {
        let environment = gi
            .environment
            .and_then(|e| images.get(e.diffuse))
            .unwrap_or(&fallback.cube);
        // All four prepasses are required by `TracedGi`; a view without them (its first frame)
        // has no GI yet.
        let (Some(depth), Some(normal), Some(gbuffer), Some(motion_vectors)) = (
            prepass.depth_view(),
            prepass.normal_view(),
            prepass.deferred_view(),
            prepass.motion_vectors_view(),
        ) else {
            continue;
        };
        let bind_group = device.create_bind_group(
            "traced_gi_common",
            &layout,
            &BindGroupEntries::sequential((
                view_binding.clone(),
                settings_binding.clone(),
                depth,
                normal,
                gbuffer,
                lights_buffer.as_entire_binding(),
                &environment.texture_view,
                &environment.sampler,
                motion_vectors,
            )),
        );
        commands
            .entity(entity)
            .insert(TracedGiViewBindGroup(bind_group));
    }
}
