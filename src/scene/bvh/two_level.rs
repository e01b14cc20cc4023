//! The scene as rays see it: BLASes (one per mesh, in the mesh's own space) placed in the world by
//! instances, under a top-level BVH (TLAS) over the instances' world boxes.
//!
//! Moving an entity changes only its instance and the TLAS, which are rebuilt on the CPU in well
//! under a millisecond for a thousand instances; the BLASes, which hold the triangles, stay as
//! they are. A scene built flat ([`SceneBvh::build`]) is one BLAS in world space under one
//! identity instance (or a mesh's oriented parts, each under its rotation): the same traversal
//! traces both, and the flat build is what tests compare the two-level scene with.

use std::{sync::Arc, time::Duration};

use bevy::math::{Affine3A, DAffine3, Vec3};

use super::{
    Blas, BvhBuildError, BvhBuildSettings, GpuBvhNode, GpuMaterial, TLAS_MAX_DEPTH, bounded,
    materials_of,
    split::{Bounds, References},
    tree_depth,
};
use crate::scene::{geometry::SceneGeometry, textures::SceneTextures};

/// One placement of a BLAS in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneInstance {
    /// Index of the BLAS in [`SceneBvh::blases`].
    pub blas: u32,
    /// Object space → world space.
    pub world_from_object: Affine3A,
    /// World space → object space: `world_from_object` inverted in f64, so the ray transformed
    /// into object space is as precise as f32 allows.
    pub object_from_world: Affine3A,
    /// Added to the material index of each of the BLAS's triangles (Bevy gives a mesh entity
    /// one material: its BLAS's triangles all have index 0 and the entity's material is here).
    pub material_base: u32,
}

impl SceneInstance {
    /// BLAS `blas` placed by `world_from_object`, its triangles' materials offset by
    /// `material_base`. `None` when the transform cannot be inverted (a zero scale) or is not
    /// finite: no ray can hit such an instance.
    pub fn new(blas: u32, world_from_object: Affine3A, material_base: u32) -> Option<Self> {
        let double: DAffine3 = world_from_object.as_daffine3();
        let det = double.matrix3.determinant();
        if !(det.is_finite() && det != 0.0 && world_from_object.is_finite()) {
            return None;
        }
        let object_from_world = double.inverse().as_affine3a();
        object_from_world.is_finite().then_some(Self {
            blas,
            world_from_object,
            object_from_world,
            material_base,
        })
    }

    /// BLAS `blas`, one part of a mesh placed by `world_from_object`: placed by that transform
    /// times the part's frame ([`Blas::object_from_blas`]; the same transform for a mesh's own
    /// part, so it is not rounded twice).
    pub fn of_part(
        blas: u32,
        world_from_object: Affine3A,
        part: &Blas,
        material_base: u32,
    ) -> Option<Self> {
        if part.object_from_blas == bevy::math::Mat3::IDENTITY {
            Self::new(blas, world_from_object, material_base)
        } else {
            Self::new(
                blas,
                world_from_object * Affine3A::from_mat3(part.object_from_blas),
                material_base,
            )
        }
    }

    /// The identity instance of BLAS `blas` (a flat scene's one instance).
    pub fn identity(blas: u32) -> Self {
        Self {
            blas,
            world_from_object: Affine3A::IDENTITY,
            object_from_world: Affine3A::IDENTITY,
            material_base: 0,
        }
    }

    /// Turns an object-space normal into a world-space unit normal (by the inverse transpose,
    /// so it stays perpendicular to the surface under non-uniform scale).
    pub fn normal_to_world(&self, n: Vec3) -> Vec3 {
        (self.object_from_world.matrix3.transpose() * n).normalize()
    }
}

/// A scene ready to trace: BLASes, the instances that place them and the top-level BVH over
/// the instances, and the materials the instances refer to.
///
/// Traced on the CPU ([`SceneBvh::closest_hit`], [`SceneBvh::any_hit`]) and uploaded to GPU
/// storage buffers ([`crate::scene::gpu::GpuSceneBuffers`]) with the same algorithm.
#[derive(Clone, Debug)]
pub struct SceneBvh {
    /// The BLASes (shared, so a new TLAS costs no copy of any triangle).
    pub blases: Vec<Arc<Blas>>,
    /// The instances (at least one: an empty scene has one instance of an empty BLAS).
    pub instances: Vec<SceneInstance>,
    /// The TLAS over the instances' world boxes; the root is `tlas[0]`; each leaf holds one
    /// instance, whose index is the leaf's `first_index`.
    pub tlas: Vec<GpuBvhNode>,
    /// Levels of the TLAS (1 for a single instance), at most [`TLAS_MAX_DEPTH`].
    pub tlas_depth: u32,
    /// Materials (at least one, so the GPU buffer is never empty).
    pub materials: Vec<GpuMaterial>,
    /// Time the TLAS took to build.
    pub tlas_build_time: Duration,
    /// The layers of the materials' textures (shared: a new TLAS copies no texel).
    pub textures: Arc<SceneTextures>,
}

impl Default for SceneBvh {
    /// The empty scene.
    fn default() -> Self {
        Self::flat(Blas::empty(), vec![GpuMaterial::default()])
    }
}

impl SceneBvh {
    /// Builds `geometry` flat, with the default [`BvhBuildSettings`]: one BLAS in world space.
    pub fn build(geometry: &SceneGeometry) -> Result<Self, BvhBuildError> {
        Self::build_with(geometry, BvhBuildSettings::default())
    }

    /// Builds `geometry` flat with `settings`: its BLAS in world space, or its parts
    /// ([`Blas::build_parts`]), each under an instance that turns it back into world space.
    pub fn build_with(
        geometry: &SceneGeometry,
        settings: BvhBuildSettings,
    ) -> Result<Self, BvhBuildError> {
        let mut parts = Blas::build_parts(geometry, settings)?;
        if parts.len() == 1 {
            return Ok(Self::flat(parts.remove(0), materials_of(geometry)));
        }
        let instances = parts
            .iter()
            .enumerate()
            .map(|(i, part)| SceneInstance::of_part(i as u32, Affine3A::IDENTITY, part, 0))
            .collect::<Option<Vec<_>>>()
            .expect("a rotation can be inverted");
        Self::from_instances(
            parts.into_iter().map(Arc::new).collect(),
            instances,
            materials_of(geometry),
        )
    }

    /// One BLAS in world space, under one identity instance.
    pub fn flat(blas: Blas, materials: Vec<GpuMaterial>) -> Self {
        let root = blas.nodes[0];
        Self {
            blases: vec![Arc::new(blas)],
            instances: vec![SceneInstance::identity(0)],
            tlas: vec![GpuBvhNode {
                prim_count: 1,
                first_index: 0,
                ..root
            }],
            tlas_depth: 1,
            materials: if materials.is_empty() {
                vec![GpuMaterial::default()]
            } else {
                materials
            },
            tlas_build_time: Duration::ZERO,
            textures: Arc::default(),
        }
    }

    /// The scene of `instances` of `blases`, with the TLAS built over them. Without instances,
    /// the empty scene (one instance of an empty BLAS).
    pub fn from_instances(
        mut blases: Vec<Arc<Blas>>,
        mut instances: Vec<SceneInstance>,
        materials: Vec<GpuMaterial>,
    ) -> Result<Self, BvhBuildError> {
        let start = bevy::platform::time::Instant::now();
        if instances.is_empty() {
            blases.push(Arc::new(Blas::empty()));
            instances.push(SceneInstance::identity(blases.len() as u32 - 1));
        }
        let (tlas, tlas_depth) = build_tlas(&blases, &instances)?;
        Ok(Self {
            blases,
            instances,
            tlas,
            tlas_depth,
            materials: if materials.is_empty() {
                vec![GpuMaterial::default()]
            } else {
                materials
            },
            tlas_build_time: start.elapsed(),
            textures: Arc::default(),
        })
    }

    /// The BLAS of instance `instance`.
    pub fn blas_of(&self, instance: u32) -> &Blas {
        &self.blases[self.instances[instance as usize].blas as usize]
    }

    /// Levels a ray's traversal stack must follow: the TLAS's and the deepest BLAS's.
    pub fn depth(&self) -> u32 {
        self.tlas_depth + self.blases.iter().map(|b| b.depth).max().unwrap_or(0)
    }

    /// Distinct triangles the scene traces, counting each instance's own (the empty scene's
    /// placeholder does not count).
    pub fn triangle_count(&self) -> usize {
        let per_blas: Vec<usize> = self.blases.iter().map(|b| b.triangle_count()).collect();
        self.instances
            .iter()
            .map(|i| per_blas[i.blas as usize])
            .sum()
    }

    /// Triangles stored: each BLAS's once, however many instances place it.
    pub fn stored_triangle_count(&self) -> usize {
        self.blases.iter().map(|b| b.triangle_count()).sum()
    }

    /// Triangle references in the BLASes' leaves (split slivers count once per piece).
    pub fn reference_count(&self) -> usize {
        self.blases.iter().map(|b| b.reference_count()).sum()
    }

    /// Bytes the scene takes in GPU storage buffers (see [`crate::scene::gpu`] for the layout).
    pub fn gpu_bytes(&self) -> super::GpuSceneBytes {
        let mut bytes = super::GpuSceneBytes {
            nodes: std::mem::size_of_val(self.tlas.as_slice()) as u64,
            tables: crate::scene::layout::tables_bytes(self.instances.len(), self.materials.len()),
            ..Default::default()
        };
        for blas in &self.blases {
            let b = blas.gpu_bytes();
            bytes.nodes += b.nodes;
            bytes.triangles += b.triangles;
            bytes.shading += b.shading;
        }
        bytes
    }

    /// The scene with `textures` as its materials' texture layers.
    pub fn with_textures(self, textures: Arc<SceneTextures>) -> Self {
        Self { textures, ..self }
    }

    /// Whether any material reads a texture layer at hits (base colour or emission): without,
    /// hits need no texture coordinates.
    pub fn textured(&self) -> bool {
        let has_layer = |t: u32| (t & 0xffff) < self.textures.layers();
        self.materials
            .iter()
            .any(|m| has_layer(m.base_color_texture) || has_layer(m.emissive_texture))
    }

    /// Whether any material instance `i` shows is alpha-masked: only such instances' triangles
    /// are alpha-tested.
    pub fn instance_masked(&self, i: usize) -> bool {
        let instance = &self.instances[i];
        let count = self.blases[instance.blas as usize].material_count;
        (instance.material_base..instance.material_base + count)
            .any(|m| self.materials.get(m as usize).is_some_and(|m| m.masked()))
    }

    /// The scene's world box (the TLAS root's).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (Vec3::from(self.tlas[0].min), Vec3::from(self.tlas[0].max))
    }

    /// The world box of instance `i`: its BLAS's root box, transformed.
    pub fn instance_bounds(&self, i: usize) -> (Vec3, Vec3) {
        let b = instance_bounds(&self.blases, &self.instances[i]);
        (b.min, b.max)
    }
}

/// The world box of an instance: the 8 corners of its BLAS's root box, transformed.
fn instance_bounds(blases: &[Arc<Blas>], instance: &SceneInstance) -> Bounds {
    let root = blases[instance.blas as usize].nodes[0];
    let (min, max) = (Vec3::from(root.min), Vec3::from(root.max));
    (0..8).fold(Bounds::EMPTY, |b, corner| {
        let p = Vec3::new(
            if corner & 1 == 0 { min.x } else { max.x },
            if corner & 2 == 0 { min.y } else { max.y },
            if corner & 4 == 0 { min.z } else { max.z },
        );
        b.with_point(instance.world_from_object.transform_point3(p))
    })
}

/// The TLAS over the instances' world boxes: binned SAH top down, one instance per leaf, at
/// most [`TLAS_MAX_DEPTH`] levels (the leaf's `first_index` is the instance).
fn build_tlas(
    blases: &[Arc<Blas>],
    instances: &[SceneInstance],
) -> Result<(Vec<GpuBvhNode>, u32), BvhBuildError> {
    if instances.len() > 1 << (TLAS_MAX_DEPTH - 1) {
        return Err(BvhBuildError::TooManyInstances {
            instances: instances.len(),
        });
    }
    let refs = References {
        bounds: instances
            .iter()
            .map(|i| instance_bounds(blases, i))
            .collect(),
        triangle: (0..instances.len() as u32).collect(),
    };
    let tree = bounded::build_bounded(&refs, TLAS_MAX_DEPTH, 1);
    let mut nodes = tree.nodes;
    for node in &mut nodes {
        if node.prim_count > 0 {
            // The bounded builder splits down to single references within its depth.
            debug_assert_eq!(node.prim_count, 1);
            node.first_index = tree.leaf_references[node.first_index as usize];
        }
    }
    let depth = tree_depth(&nodes);
    Ok((nodes, depth))
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::Quat;

    fn unit_triangle() -> Blas {
        Blas::build(&SceneGeometry::from_triangles(&[[
            Vec3::ZERO,
            Vec3::X,
            Vec3::Y,
        ]]))
        .unwrap()
    }

    #[test]
    fn tlas_leaves_hold_each_instance_once_within_the_depth_bound() {
        let blases = vec![Arc::new(unit_triangle())];
        // Coincident instances (identical boxes and centroids) and spread ones.
        let mut instances: Vec<SceneInstance> =
            (0..3000).map(|_| SceneInstance::identity(0)).collect();
        instances.extend((0..3000).map(|i| {
            SceneInstance::new(0, Affine3A::from_translation(Vec3::splat(i as f32)), 0).unwrap()
        }));
        let scene = SceneBvh::from_instances(blases, instances, vec![]).unwrap();
        assert!(scene.tlas_depth <= TLAS_MAX_DEPTH, "{}", scene.tlas_depth);
        let mut seen = vec![0u32; scene.instances.len()];
        for node in scene.tlas.iter().filter(|n| n.prim_count > 0) {
            assert_eq!(node.prim_count, 1);
            seen[node.first_index as usize] += 1;
        }
        assert!(seen.iter().all(|&n| n == 1));
    }

    #[test]
    fn singular_transforms_make_no_instance_and_inverses_are_exact_enough() {
        assert!(SceneInstance::new(0, Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0)), 0).is_none());
        let t = Affine3A::from_scale_rotation_translation(
            Vec3::new(1e-3, -2.0, 5.0),
            Quat::from_euler(bevy::math::EulerRot::XYZ, 0.3, 1.1, -0.7),
            Vec3::new(1e4, -3.0, 7.0),
        );
        let i = SceneInstance::new(0, t, 0).unwrap();
        // The f32 inverse times the transform, in f64: the identity to f32 precision times the
        // condition number (5 / 10⁻³); a point at 10⁴ itself has only millimetres of precision,
        // which no inverse can restore.
        let product = i.object_from_world.as_daffine3() * t.as_daffine3();
        let linear_error = (product.matrix3 - bevy::math::DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(linear_error < 1.2e-7 * 5e3, "{linear_error}");
        assert!(
            product.translation.length() < 1e7 * 1e-7,
            "{}",
            product.translation
        );
    }
}
