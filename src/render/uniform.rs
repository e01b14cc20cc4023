//! The uniform every GI pass of a view reads (`TracedGiSettings` in `shaders/render/bindings.wgsl`),
//! written once per frame for all GI views.

use bevy::{
    camera::MainPassResolutionOverride,
    prelude::*,
    render::{
        camera::TemporalJitter,
        render_asset::RenderAssets,
        render_resource::{
            DynamicUniformBuffer, ShaderType, UniformBuffer, encase::internal::WriteInto,
        },
        renderer::{RenderDevice, RenderQueue},
        texture::GpuImage,
        view::ExtractedView,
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
    /// How far the view's sub-pixel jitter (TAA's `TemporalJitter`) moved the image since last
    /// frame, in UV: this frame's shift minus last frame's ([`jitter_uv`]); 0 without jitter.
    /// Bevy's motion vectors leave the jitter out, so where last frame's drawn image had a
    /// pixel's surface is its UV minus the motion vector minus this.
    pub jitter_delta_uv: Vec2,
}

/// The projection Bevy draws the view with this frame: the view's own, shifted by its
/// `TemporalJitter` where it has one (as Bevy's `prepare_view_uniforms` does, on the main
/// pass's resolution). The depth buffer and `view.world_from_clip` are in this projection.
pub fn drawn_clip_from_view(
    view: &ExtractedView,
    jitter: Option<&TemporalJitter>,
    resolution: Option<&MainPassResolutionOverride>,
) -> Mat4 {
    let mut clip_from_view = view.clip_from_view;
    if let Some(jitter) = jitter {
        let size = resolution.map_or(view.viewport.zw().as_vec2(), |r| r.0.as_vec2());
        jitter.jitter_projection(&mut clip_from_view, size);
    }
    clip_from_view
}

/// How far the jitter shifts the drawn image, in UV (x right, y down): the same for every
/// point of a perspective view (Bevy's orthographic jitter depends on the depth; this is its
/// shift at a view distance of 1).
pub fn jitter_uv(view: &ExtractedView, drawn_clip_from_view: Mat4) -> Vec2 {
    let uv = |clip: Vec4| Vec2::new(clip.x, -clip.y) / clip.w * 0.5;
    let point = Vec4::new(0.0, 0.0, -1.0, 1.0);
    uv(drawn_clip_from_view * point) - uv(view.clip_from_view * point)
}

/// A view's jitter last frame ([`jitter_uv`]), for [`TracedGiUniform::jitter_delta_uv`].
#[derive(Component, Clone, Copy)]
pub struct PreviousJitter(pub Vec2);

/// Per-view uniform buffer of all GI views.
#[derive(Resource, Default)]
pub struct TracedGiUniforms(pub DynamicUniformBuffer<TracedGiUniform>);

/// Offset of a view's [`TracedGiUniform`] in [`TracedGiUniforms`].
#[derive(Component)]
pub struct TracedGiUniformOffset(pub u32);

/// A GI view, with what its jitter needs: its TAA jitter, main-pass resolution and last jitter.
type GiViewJitter<'a> = (
    Entity,
    &'a ExtractedTracedGi,
    &'a ExtractedView,
    Option<&'a TemporalJitter>,
    Option<&'a MainPassResolutionOverride>,
    Option<&'a PreviousJitter>,
);

/// Writes each GI view's uniform.
#[allow(clippy::too_many_arguments)]
pub fn prepare_view_uniforms(
    mut commands: Commands,
    views: Query<GiViewJitter>,
    mut uniforms: ResMut<TracedGiUniforms>,
    lights: Res<GpuLights>,
    images: Res<RenderAssets<GpuImage>>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    mut frame: Local<u32>,
) {
    *frame = frame.wrapping_add(1);
    uniforms.0.clear();
    for (entity, gi, view, jitter, resolution, previous_jitter) in &views {
        let s = &gi.settings;
        let jitter = jitter_uv(view, drawn_clip_from_view(view, jitter, resolution));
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
            jitter_delta_uv: jitter - previous_jitter.map_or(jitter, |p| p.0),
        });
        commands
            .entity(entity)
            .insert((TracedGiUniformOffset(offset), PreviousJitter(jitter)));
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
