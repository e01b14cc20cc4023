//! How GI's warnings name what they are about: an asset by the path and label it was loaded
//! from (`scenes/hall.glb#Mesh3/Primitive0`), or as made in code; an entity by its `Name`. These
//! are the names a user knows, where an `AssetId` or an entity index would have to be chased.

use bevy::{asset::UntypedAssetId, prelude::*};

/// `kind "path#label"` for an asset loaded from a file (what `AssetServer` knows of it), or `a
/// kind made in code` for one added with `Assets::add` (or without an `AssetServer`): warnings
/// name the entity that shows it beside it.
pub fn describe_asset(
    kind: &str,
    id: impl Into<UntypedAssetId>,
    server: Option<&AssetServer>,
) -> String {
    let id = id.into();
    match server.and_then(|s| s.get_path(id)) {
        Some(path) => format!("{kind} \"{path}\""),
        None => format!("a {kind} made in code"),
    }
}

/// `entity "Name" (index v generation)` where the entity has a `Name`, else `entity index v
/// generation`.
pub fn describe_entity(entity: Entity, name: Option<&Name>) -> String {
    match name {
        Some(name) => format!("entity \"{name}\" ({entity})"),
        None => format!("entity {entity}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assets_made_in_code_say_so() {
        let mut meshes = Assets::<Mesh>::default();
        let id = meshes.add(Mesh::from(Cuboid::default())).id();
        let text = describe_asset("mesh", id, None);
        assert_eq!(text, "a mesh made in code");
        let entity = Entity::from_raw_u32(7).unwrap();
        assert_eq!(
            describe_entity(entity, Some(&Name::new("Lamp"))),
            format!("entity \"Lamp\" ({entity})")
        );
        assert_eq!(describe_entity(entity, None), format!("entity {entity}"));
    }
}
