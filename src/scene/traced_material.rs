//! Which material types GI traces, and what rays see of them: the [`TracedMaterial`] trait, the
//! [`TracedMaterialPlugin`] that registers a type (as Bevy's `MaterialPlugin` registers it for
//! drawing), and the components that leave an entity out of GI ([`NotTraced`]) or trace a
//! stand-in mesh in its place ([`TracedMesh3d`]).
//!
//! Each registered type's plugin keeps two maps of [`TracedMaterials`] current: which material
//! asset each mesh entity shows, and what rays see of each of those assets (a [`TracedSurface`]).
//! The scene's tracking ([`super::tracking`]) reads only these maps, whatever the types: a mesh
//! entity found in neither (its material type not registered, or no material at all) is traced
//! as an opaque occluder of [`UNREGISTERED_ALBEDO`], with one warning per material type.

use std::{any::TypeId, marker::PhantomData};

use bevy::{
    asset::{AssetEvent, AssetEventSystems, Assets, Handle, UntypedAssetId},
    color::{Color, LinearRgba},
    ecs::entity::EntityHashMap,
    image::Image,
    math::Affine2,
    mesh::{Mesh, UvChannel},
    pbr::{ExtendedMaterial, Material, MaterialExtension, MeshMaterial3d, StandardMaterial},
    platform::collections::HashMap,
    prelude::*,
};

/// What a ray sees of a material where it hits: the inputs of diffuse GI. Rays shade every hit
/// as a Lambertian surface of `base_color × (1 − metallic)` that emits `emissive` (Bevy's units:
/// `emissive` is in nits, scaled by the camera's exposure as Bevy scales it, weighted by
/// `emissive_exposure_weight`), cut where alpha is below the cutoff of `alpha_mode`.
///
/// Textures are read through `UV_0` (the only UV set rays carry): one read through another
/// channel is folded into its factor by the texture's mean colour.
#[derive(Clone, Debug, PartialEq)]
pub struct TracedSurface {
    /// Base colour (albedo), multiplied by `base_color_texture` where it has one.
    pub base_color: Color,
    /// Base colour texture (sRGB), with alpha for masked and blended materials.
    pub base_color_texture: Option<Handle<Image>>,
    /// The UV set `base_color_texture` is read through.
    pub base_color_channel: UvChannel,
    /// Emitted radiance, multiplied by `emissive_texture` where it has one.
    pub emissive: LinearRgba,
    /// Emission texture.
    pub emissive_texture: Option<Handle<Image>>,
    /// The UV set `emissive_texture` is read through.
    pub emissive_channel: UvChannel,
    /// As `StandardMaterial::emissive_exposure_weight`.
    pub emissive_exposure_weight: f32,
    /// Metalness in 0..=1: metals reflect no diffuse light (GI traces diffuse light only).
    pub metallic: f32,
    /// Where rays pass: opaque, masked at a cutoff, or blended (cut at one half).
    pub alpha_mode: AlphaMode,
    /// The transform of texture coordinates, as `StandardMaterial::uv_transform`.
    pub uv_transform: Affine2,
}

/// The albedo GI gives a mesh whose material it cannot read (its type not registered with a
/// [`TracedMaterialPlugin`], or no material): a mid grey that blocks light and reflects half
/// of it, rather than a hole through which light leaks.
pub const UNREGISTERED_ALBEDO: f32 = 0.5;

impl TracedSurface {
    /// The stand-in for a material GI cannot read: opaque, [`UNREGISTERED_ALBEDO`], no emission.
    pub fn unregistered() -> Self {
        Self {
            base_color: Color::linear_rgb(
                UNREGISTERED_ALBEDO,
                UNREGISTERED_ALBEDO,
                UNREGISTERED_ALBEDO,
            ),
            ..default()
        }
    }

    /// The textures it reads.
    pub fn textures(&self) -> impl Iterator<Item = &Handle<Image>> {
        [&self.base_color_texture, &self.emissive_texture]
            .into_iter()
            .flatten()
    }
}

impl Default for TracedSurface {
    /// White, opaque, dielectric and dark: `StandardMaterial::default()`'s surface.
    fn default() -> Self {
        Self::from(&StandardMaterial::default())
    }
}

impl From<&StandardMaterial> for TracedSurface {
    fn from(m: &StandardMaterial) -> Self {
        Self {
            base_color: m.base_color,
            base_color_texture: m.base_color_texture.clone(),
            base_color_channel: m.base_color_channel.clone(),
            emissive: m.emissive,
            emissive_texture: m.emissive_texture.clone(),
            emissive_channel: m.emissive_channel.clone(),
            emissive_exposure_weight: m.emissive_exposure_weight,
            metallic: m.metallic,
            alpha_mode: m.alpha_mode,
            uv_transform: m.uv_transform,
        }
    }
}

/// A material GI can trace: what rays see of it at a hit. Implement it for your own material
/// and add [`TracedMaterialPlugin::<YourMaterial>`](TracedMaterialPlugin) beside Bevy's
/// `MaterialPlugin`; its meshes then block, reflect and emit light in GI as its
/// [`TracedSurface`] says.
///
/// ```no_run
/// use bevy::{pbr::MaterialPlugin, prelude::*, render::render_resource::AsBindGroup,
///     shader::ShaderRef};
/// use bevy_traced_gi::{TracedMaterial, TracedMaterialPlugin, TracedSurface};
///
/// /// A flat-shaded material with its own shader.
/// #[derive(Asset, TypePath, AsBindGroup, Clone)]
/// struct Toon {
///     #[uniform(0)]
///     color: LinearRgba,
/// }
///
/// impl Material for Toon {
///     fn fragment_shader() -> ShaderRef {
///         "shaders/toon.wgsl".into()
///     }
/// }
///
/// impl TracedMaterial for Toon {
///     fn traced_surface(&self) -> TracedSurface {
///         // Rays see it as a diffuse surface of its colour.
///         TracedSurface {
///             base_color: self.color.into(),
///             ..default()
///         }
///     }
/// }
///
/// let mut app = App::new();
/// app.add_plugins((
///     MaterialPlugin::<Toon>::default(),
///     TracedMaterialPlugin::<Toon>::default(),
/// ));
/// ```
///
/// `StandardMaterial` is registered by the GI plugin itself. An
/// `ExtendedMaterial<StandardMaterial, E>` implements it for every extension `E` (rays see its
/// base: an extension's shader changes are not traced); register each one you use.
pub trait TracedMaterial: Material {
    /// What rays see of this material.
    fn traced_surface(&self) -> TracedSurface;
}

impl TracedMaterial for StandardMaterial {
    fn traced_surface(&self) -> TracedSurface {
        TracedSurface::from(self)
    }
}

impl<E: MaterialExtension> TracedMaterial for ExtendedMaterial<StandardMaterial, E> {
    /// The base material's surface: the extension's shading is not traced.
    fn traced_surface(&self) -> TracedSurface {
        TracedSurface::from(&self.base)
    }
}

/// Leaves an entity out of GI's scene: rays pass through it, and it neither blocks, reflects
/// nor emits light for GI (Bevy still draws it, and GI still lights it). For what GI should
/// not see: particles, glass, a first-person weapon, a gizmo-like helper.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
#[reflect(Component, Default, Debug, PartialEq)]
pub struct NotTraced;

/// A mesh GI traces in the entity's place instead of its [`Mesh3d`]: a low-poly stand-in for a
/// detailed mesh, placed by the entity's transform (so it moves with the entity) and shaded
/// with the entity's material. An entity with a `TracedMesh3d` and no `Mesh3d` is traced but
/// not drawn (an invisible occluder). A stand-in is traced rigidly: a skinned entity's
/// stand-in does not follow its joints.
#[derive(Component, Clone, Debug, Default, PartialEq, Eq, Reflect)]
#[reflect(Component, Default, Debug, PartialEq)]
pub struct TracedMesh3d(pub Handle<Mesh>);

/// The material of each traced mesh entity and what rays see of each material asset, kept by
/// the [`TracedMaterialPlugin`]s (main world).
#[derive(Resource, Default, Debug)]
pub struct TracedMaterials {
    /// The material asset each mesh entity shows, for entities whose material type is
    /// registered.
    pub of_entity: EntityHashMap<UntypedAssetId>,
    /// What rays see of each loaded material asset of a registered type.
    pub surfaces: HashMap<UntypedAssetId, TracedSurface>,
    /// Material assets added, changed or removed since the scene last looked.
    pub changed_assets: Vec<UntypedAssetId>,
    /// An entity's material changed (set, replaced or removed) since the scene last looked.
    pub entities_changed: bool,
}

/// Where the [`TracedMaterialPlugin`]s update [`TracedMaterials`]: in `PostUpdate`, after the
/// asset events and before the scene's tracking reads them.
#[derive(SystemSet, Clone, Debug, PartialEq, Eq, Hash)]
pub struct TracedMaterialSystems;

/// Registers the material type `M` with GI: its meshes are traced with what
/// [`TracedMaterial::traced_surface`] says. Costs nothing per frame while no entity uses `M`.
pub struct TracedMaterialPlugin<M: TracedMaterial>(PhantomData<fn() -> M>);

impl<M: TracedMaterial> Default for TracedMaterialPlugin<M> {
    fn default() -> Self {
        Self(PhantomData)
    }
}

impl<M: TracedMaterial> Plugin for TracedMaterialPlugin<M> {
    fn build(&self, app: &mut App) {
        app.init_resource::<TracedMaterials>()
            .configure_sets(PostUpdate, TracedMaterialSystems.after(AssetEventSystems))
            .add_systems(
                PostUpdate,
                track_material::<M>.in_set(TracedMaterialSystems),
            );
    }
}

/// Keeps [`TracedMaterials`] current for the material type `M`.
fn track_material<M: TracedMaterial>(
    mut traced: ResMut<TracedMaterials>,
    changed: Query<(Entity, &MeshMaterial3d<M>), Changed<MeshMaterial3d<M>>>,
    mut removed: RemovedComponents<MeshMaterial3d<M>>,
    mut events: MessageReader<AssetEvent<M>>,
    assets: Res<Assets<M>>,
) {
    let traced = &mut *traced;
    for entity in removed.read() {
        // Only if it still shows an `M` (not a material of another type put in its place).
        if traced
            .of_entity
            .get(&entity)
            .is_some_and(|id| id.type_id() == TypeId::of::<M>())
        {
            traced.of_entity.remove(&entity);
            traced.entities_changed = true;
        }
    }
    for (entity, material) in &changed {
        let id = material.id();
        traced.of_entity.insert(entity, id.untyped());
        traced.entities_changed = true;
        if let Some(asset) = assets.get(id) {
            traced
                .surfaces
                .entry(id.untyped())
                .or_insert_with(|| asset.traced_surface());
        }
    }
    for event in events.read() {
        match *event {
            AssetEvent::Added { id }
            | AssetEvent::Modified { id }
            | AssetEvent::LoadedWithDependencies { id } => {
                if let Some(asset) = assets.get(id) {
                    traced.surfaces.insert(id.untyped(), asset.traced_surface());
                    traced.changed_assets.push(id.untyped());
                }
            }
            AssetEvent::Removed { id } => {
                traced.surfaces.remove(&id.untyped());
                traced.changed_assets.push(id.untyped());
            }
            AssetEvent::Unused { .. } => {}
        }
    }
}
