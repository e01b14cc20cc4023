//! The uniform every GI pass of a view reads (`TracedGiSettings` in `shaders/render/bindings.wgsl`),
//! written once per frame for all GI views.

use bevy::{
    prelude::*,
    render::{
        render_asset::RenderAssets,
        render_resource::{
            DynamicUniformBuffer, ShaderType, UniformBuffer, encase::internal::WriteInto,
        },
        renderer::{RenderDevice, RenderQueue},
        texture::GpuImage,
    },
};

use super::{specialization::ViewFeatures, view::ExtractedTracedGi};
use crate::lighting::lights::GpuLights;

/// The uniform of `shaders/render/bindings.wgsl` (`TracedGiSettings`).
#[derive(Clone, Copy, Debug, Default, ShaderType)]
pub struct TracedGiUniform {
    /// View pixels per traced pixel along each axis.
    pub trace_scale: u32,
    /// Entries of the light list.
    pub light_count: u32,
    /// Frame counter: the ray sequence advances with it.
    pub frame: u32,
    /// Radiance of the sky seen by rays that miss, physical units (without an environment map).
    pub sky_radiance: Vec3,
    /// The view's `EnvironmentMapLight` intensity; 0 without one (or before it loads).
    pub environment_intensity: f32,
    /// World direction → cubemap direction.
    pub environment_rotation: Mat3,
}

/// Per-view uniform buffer of all GI views.
#[derive(Resource, Default)]
pub struct TracedGiUniforms(pub DynamicUniformBuffer<TracedGiUniform>);

/// Offset of a view's [`TracedGiUniform`] in [`TracedGiUniforms`].
#[derive(Component)]
pub struct TracedGiUniformOffset(pub u32);

/// Writes each GI view's uniform.
#[allow(clippy::too_many_arguments)]
pub fn prepare_view_uniforms(
    mut commands: Commands,
    views: Query<(Entity, &ExtractedTracedGi)>,
    mut uniforms: ResMut<TracedGiUniforms>,
    lights: Res<GpuLights>,
    images: Res<RenderAssets<GpuImage>>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    mut frame: Local<u32>,
) {
    *frame = frame.wrapping_add(1);
    uniforms.0.clear();
    for (entity, gi) in &views {
        let s = &gi.settings;
        // An environment map counts once its image is on the GPU.
        let (environment_intensity, environment_rotation) = match gi.environment {
            Some(e) if images.get(e.diffuse).is_some() => {
                (e.intensity.max(0.0), Mat3::from_quat(e.rotation.inverse()))
            }
            _ => (0.0, Mat3::IDENTITY),
        };
        let offset = uniforms.0.push(&TracedGiUniform {
            trace_scale: s.trace_resolution.scale(),
            light_count: lights.count(),
            frame: *frame,
            sky_radiance: gi.sky_radiance,
            environment_intensity,
            environment_rotation,
        });
        commands
            .entity(entity)
            .insert(TracedGiUniformOffset(offset));
    }
    uniforms.0.write_buffer(&device, &queue);
}

/// A pass family's own parameters, one uniform per view, bound in the family's own group: each
/// pass's knobs live with the pass, and a new pass edits neither [`TracedGiUniform`] nor
/// `shaders/render/bindings.wgsl`.
pub trait PassUniform: ShaderType + WriteInto + Clone + Send + Sync + 'static {
    /// This frame's parameters for a view.
    fn for_view(gi: &ExtractedTracedGi, features: &ViewFeatures) -> Self;
}

/// Bytes all [`PassParams`] have written since the app started (what the frame stats take
/// differences of).
#[derive(Resource, Default)]
pub struct PassUniformUploads(pub std::sync::atomic::AtomicU64);

/// A view's [`PassUniform`] of type `T`, on the GPU.
#[derive(Component)]
pub struct PassParams<T: PassUniform>(pub UniformBuffer<T>);

/// Writes each GI view's `T` (and drops it from views whose GI went off). Runs in
/// [`super::GiPrepareSystems::Views`], after the view's features are known.
pub fn prepare_pass_params<T: PassUniform>(
    mut commands: Commands,
    mut views: Query<(
        Entity,
        &ExtractedTracedGi,
        &ViewFeatures,
        Option<&mut PassParams<T>>,
    )>,
    stale: Query<Entity, (With<PassParams<T>>, Without<ExtractedTracedGi>)>,
    uploads: Res<PassUniformUploads>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    for entity in &stale {
        commands.entity(entity).remove::<PassParams<T>>();
    }
    for (entity, gi, features, params) in &mut views {
        let value = T::for_view(gi, features);
        uploads
            .0
            .fetch_add(T::min_size().get(), std::sync::atomic::Ordering::Relaxed);
        match params {
            Some(mut params) => {
                params.0.set(value);
                params.0.write_buffer(&device, &queue);
            }
            None => {
                let mut buffer = UniformBuffer::from(value);
                buffer.write_buffer(&device, &queue);
                commands.entity(entity).insert(PassParams(buffer));
            }
        }
    }
}
