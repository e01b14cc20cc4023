//! With GI on, the sky reaches surfaces through the traced far field (and its occlusion), so
//! Bevy must not add the camera's environment-map diffuse light as well. This keeps a GI camera's
//! `EnvironmentMapLight` diffuse map aside for the far trace and gives Bevy a black one; the
//! specular map is untouched. Turning GI off (or removing `TracedGi`) restores it.

use bevy::{
    asset::RenderAssetUsages,
    light::EnvironmentMapLight,
    prelude::*,
    render::render_resource::{
        Extent3d, TextureDimension, TextureFormat, TextureViewDescriptor, TextureViewDimension,
    },
};

use crate::settings::TracedGi;

/// A GI camera's own environment diffuse map, held while GI is on.
#[derive(Component, Clone, Debug)]
pub struct EnvironmentDiffuseForGi(pub Handle<Image>);

/// The black cubemap Bevy sees as a GI camera's environment diffuse map.
#[derive(Resource, Clone)]
pub struct BlackCubemap(pub Handle<Image>);

impl FromWorld for BlackCubemap {
    fn from_world(world: &mut World) -> Self {
        let mut image = Image::new_fill(
            Extent3d {
                width: 1,
                height: 1,
                depth_or_array_layers: 6,
            },
            TextureDimension::D2,
            &[0; 8],
            TextureFormat::Rgba16Float,
            RenderAssetUsages::RENDER_WORLD,
        );
        image.texture_view_descriptor = Some(TextureViewDescriptor {
            dimension: Some(TextureViewDimension::Cube),
            ..default()
        });
        Self(world.resource_mut::<Assets<Image>>().add(image))
    }
}

/// Moves environment diffuse maps between Bevy and the far trace as GI turns on and off.
pub fn hand_environment_diffuse_to_gi(
    mut commands: Commands,
    black: Res<BlackCubemap>,
    mut cameras: Query<(
        Entity,
        Option<&TracedGi>,
        &mut EnvironmentMapLight,
        Option<&EnvironmentDiffuseForGi>,
    )>,
) {
    for (entity, gi, mut environment, held) in &mut cameras {
        let on = gi.is_some_and(|g| g.enabled);
        let shown_black = environment.diffuse_map == black.0;
        match (on, held) {
            // GI on, or the app set a new diffuse map while it was on: hold it, show black.
            (true, _) if !shown_black => {
                let own = std::mem::replace(&mut environment.diffuse_map, black.0.clone());
                commands.entity(entity).insert(EnvironmentDiffuseForGi(own));
            }
            (false, Some(held)) => {
                if shown_black {
                    environment.diffuse_map = held.0.clone();
                }
                commands.entity(entity).remove::<EnvironmentDiffuseForGi>();
            }
            _ => {}
        }
    }
}
