//! Which effects a view's scene calls for, and the shader defs that leave out the rest.
//!
//! Each frame, per GI view, [`prepare_view_features`] reads what the render world already has
//! (the light list, the scene's emitter list built once per BVH, the sky): no scan of the scene. The trace pipelines (`far_trace`, `reference`) are specialised
//! on the set ([`SceneFeatures::shader_defs`]), so a scene without point lights runs no point-light
//! code, without emissive materials no emission lookups, under a black sky no miss shading; with
//! nothing that gives light the far field is not traced at all.

use bevy::{prelude::*, shader::ShaderDefVal};

use super::view::{ExtractedTracedGi, IndirectOverride};
use crate::{
    lighting::{
        emitters::SceneEmitters,
        lights::{GpuLight, GpuLights},
    },
    scene::GpuScene,
    settings::{Bounces, DebugView},
};

/// The effects present in a view's scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
pub struct SceneFeatures {
    /// At least one directional light.
    pub directional_lights: bool,
    /// At least one point light.
    pub point_lights: bool,
    /// At least one spot light.
    pub spot_lights: bool,
    /// At least one light casts shadows (shadow rays are traced for it).
    pub shadows: bool,
    /// At least one material in the scene emits light.
    pub emissive: bool,
    /// The sky (ambient light or environment map) is not black.
    pub environment: bool,
    /// At least one material reads a texture layer at hits (base colour or emission).
    pub textures: bool,
    /// At least one material is alpha-masked (rays test its texels' alpha).
    pub alpha_masks: bool,
    /// The scene changed this frame (a new BVH arrived on the GPU).
    pub moved: bool,
}

impl SceneFeatures {
    /// Every effect: what the general, unspecialised pipelines handle.
    pub const GENERAL: Self = Self {
        directional_lights: true,
        point_lights: true,
        spot_lights: true,
        shadows: true,
        emissive: true,
        environment: true,
        textures: true,
        alpha_masks: true,
        moved: false,
    };

    /// Whether anything gives the far field light: without lights, emission and sky it is 0
    /// everywhere and is not traced.
    pub fn far_field(&self) -> bool {
        self.directional_lights
            || self.point_lights
            || self.spot_lights
            || self.emissive
            || self.environment
    }

    /// The part that shapes the trace shaders (the pipeline key): `moved` does not.
    pub fn shading_key(&self) -> Self {
        Self {
            moved: false,
            ..*self
        }
    }

    /// Shader defs of `shaders/render/hit_shading.wgsl`, `shaders/gi/far_trace.wgsl` and
    /// `shaders/reference/path_tracer.wgsl`.
    pub fn shader_defs(&self) -> Vec<ShaderDefVal> {
        let mut defs = Vec::new();
        let mut def = |on: bool, name: &str| {
            if on {
                defs.push(ShaderDefVal::from(name));
            }
        };
        def(self.directional_lights, "DIRECTIONAL_LIGHTS");
        def(self.point_lights || self.spot_lights, "LOCAL_LIGHTS");
        def(self.spot_lights, "SPOT_LIGHTS");
        def(
            self.directional_lights || self.point_lights || self.spot_lights,
            "ANY_LIGHTS",
        );
        def(self.shadows, "SHADOWS");
        def(self.emissive, "EMISSIVE");
        def(self.environment, "SKY");
        // These two leave code out where they are set, so that a pipeline given no defs (the
        // passes not specialised on the scene, the headless API) reads textures and masks.
        def(!self.textures, "SCENE_UNTEXTURED");
        def(!self.alpha_masks, "SCENE_OPAQUE");
        defs
    }

    /// The names of the effects present, for logs and overlays.
    pub fn names(&self) -> Vec<&'static str> {
        [
            (self.directional_lights, "directional"),
            (self.point_lights, "point"),
            (self.spot_lights, "spot"),
            (self.shadows, "shadows"),
            (self.emissive, "emissive"),
            (self.environment, "sky"),
            (self.textures, "textures"),
            (self.alpha_masks, "alpha masks"),
            (self.moved, "moved"),
        ]
        .into_iter()
        .filter_map(|(on, name)| on.then_some(name))
        .collect()
    }
}

/// A GI view's scene features (render world), what its passes specialise on, and which of the
/// skippable passes run this frame: the one place that decides.
#[derive(Component, Clone, Copy, Debug)]
pub struct ViewFeatures {
    /// What the scene has.
    pub present: SceneFeatures,
    /// What the trace pipelines are specialised on: `present`, or [`SceneFeatures::GENERAL`] for
    /// a camera with `TracedGi::specialize` off.
    pub pipeline: SceneFeatures,
    /// Whether anything can light the far field (always, without specialisation): when not, it
    /// is exactly 0 and nothing traces it.
    pub lit: bool,
    /// Another renderer takes the method's place on this view ([`IndirectOverride`]).
    pub replaced: bool,
    /// The far trace and its filter run this frame.
    pub far_trace: bool,
    /// The near field runs this frame: not at strength 0, where the composite takes
    /// visibility 1.
    pub near_field: bool,
    /// The far trace reads a world cache, updated this frame: with [`Bounces::Multi`], where the
    /// far field is traced and some surface reflects light (a scene of black or metal surfaces
    /// bounces nothing a second time).
    pub world_cache: bool,
}

/// What a scene's materials have that the passes specialise on ([`prepare_view_features`] finds
/// it once per scene).
#[derive(Clone, Copy, Debug, Default)]
pub struct SceneMaterials {
    /// Some material reflects diffusely (a second bounce has something to bounce off).
    pub reflective: bool,
    /// Some material reads a texture layer.
    pub textures: bool,
    /// Some material is alpha-masked.
    pub alpha_masks: bool,
}

/// Works out each GI view's [`ViewFeatures`].
pub fn prepare_view_features(
    mut commands: Commands,
    views: Query<(Entity, &ExtractedTracedGi, Has<IndirectOverride>)>,
    lights: Res<GpuLights>,
    gpu_scene: Res<GpuScene>,
    emitters: Res<SceneEmitters>,
    mut last_generation: Local<Option<u64>>,
    mut materials: Local<Option<(u64, SceneMaterials)>>,
) {
    let moved = last_generation.is_some_and(|g| g != gpu_scene.generation);
    *last_generation = Some(gpu_scene.generation);
    // What the bound scene's materials have, found once per scene.
    if materials
        .as_ref()
        .is_none_or(|(g, _)| *g != gpu_scene.generation)
    {
        let found = gpu_scene
            .bound_scene
            .as_ref()
            .map_or(SceneMaterials::default(), |s| SceneMaterials {
                reflective: s
                    .materials
                    .iter()
                    .any(|m| m.metallic < 1.0 && m.base_color.iter().any(|c| *c > 0.0)),
                textures: s.textured(),
                alpha_masks: s.materials.iter().any(|m| m.masked()),
            });
        *materials = Some((gpu_scene.generation, found));
    }
    let SceneMaterials {
        reflective,
        textures,
        alpha_masks,
    } = materials.map(|(_, m)| m).unwrap_or_default();
    // The scene's emissive triangles are listed once per BVH (for light sampling): emission is
    // present when that list is not empty.
    let emissive = emitters.count() > 0;
    let has = |kind: u32| lights.lights.iter().any(|l| l.kind == kind);
    for (entity, gi, replaced) in &views {
        let environment = gi.sky_radiance.max_element() > 0.0
            || gi.environment.is_some_and(|e| e.intensity > 0.0);
        let present = SceneFeatures {
            directional_lights: has(GpuLight::DIRECTIONAL),
            point_lights: has(GpuLight::POINT),
            spot_lights: has(GpuLight::SPOT),
            shadows: lights.lights.iter().any(|l| l.casts_shadows != 0),
            emissive,
            environment,
            textures,
            alpha_masks,
            moved,
        };
        let specialize = gi.settings.specialize;
        let lit = !specialize || present.far_field();
        let far_trace = lit && !replaced && gi.settings.debug_view != DebugView::AmbientOcclusion;
        commands.entity(entity).insert(ViewFeatures {
            present,
            pipeline: if specialize {
                present.shading_key()
            } else {
                SceneFeatures::GENERAL
            },
            lit,
            replaced,
            // The AO view shows the near field alone: nothing of the far field is traced for it.
            far_trace,
            world_cache: far_trace
                && gi.settings.bounces == Bounces::Multi
                && (reflective || !specialize),
            // Occlusion of nothing is nothing: without far light (or at strength 0) the AO
            // term multiplies 0, unless the AO view shows it.
            near_field: !replaced
                && (!specialize
                    || (gi.settings.near_field.strength > 0.0
                        && (lit || gi.settings.debug_view == DebugView::AmbientOcclusion))),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defs_follow_the_features() {
        let sun = SceneFeatures {
            directional_lights: true,
            shadows: true,
            ..default()
        };
        let defs: Vec<String> = sun
            .shader_defs()
            .iter()
            .map(|d| match d {
                ShaderDefVal::Bool(name, _) => name.clone(),
                other => format!("{other:?}"),
            })
            .collect();
        // Without textures or masks, the defs that leave their code out.
        assert_eq!(
            defs,
            [
                "DIRECTIONAL_LIGHTS",
                "ANY_LIGHTS",
                "SHADOWS",
                "SCENE_UNTEXTURED",
                "SCENE_OPAQUE"
            ]
        );
        assert!(sun.far_field());
        assert!(!SceneFeatures::default().far_field());
        // The general pipelines: every effect's code, nothing left out.
        let general: Vec<String> = SceneFeatures::GENERAL
            .shader_defs()
            .iter()
            .map(|d| format!("{d:?}"))
            .collect();
        assert_eq!(general.len(), 7, "{general:?}");
        assert!(!general.iter().any(|d| d.contains("SCENE_")), "{general:?}");
    }
}
