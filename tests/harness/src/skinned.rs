//! A skinned and morphed arm made in code, and linear-blend skinning done independently of the
//! library (with `Mat4`s, as Bevy's vertex shader does it) to bake a pose into a static mesh:
//! what the deformation tests and benchmark compare GI's posed BLASes with.

use bevy::{
    asset::RenderAssetUsages,
    math::{Mat3, Mat4, Vec3, Vec4},
    mesh::{
        Indices, Mesh, PrimitiveTopology, VertexAttributeValues,
        morph::{MeshMorphWeights, MorphAttributes},
        skinning::{SkinnedMesh, SkinnedMeshInverseBindposes},
    },
    prelude::*,
};

/// Length of the arm and height of its elbow (the second joint) in the bind pose.
pub const ARM_LENGTH: f32 = 1.6;
pub const ELBOW: f32 = 0.8;
/// Radius of its tube.
pub const ARM_RADIUS: f32 = 0.08;

/// A closed tube along +Y from 0 to [`ARM_LENGTH`] of `sides` sides and `rings` rings, skinned
/// to two joints (the root, and the elbow at [`ELBOW`]; weights blend linearly over
/// 0.65–0.95 m), with one morph target that thickens the forearm (above 0.9 m) by half.
/// `2 × sides × (rings - 1) + 2 × sides` triangles.
pub fn arm_mesh(sides: u32, rings: u32) -> Mesh {
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut joints = Vec::new();
    let mut weights = Vec::new();
    let mut morph = Vec::new();
    let weight_of = |y: f32| ((y - 0.65) / 0.3).clamp(0.0, 1.0);
    for r in 0..rings {
        let y = ARM_LENGTH * r as f32 / (rings - 1) as f32;
        for s in 0..sides {
            let a = std::f32::consts::TAU * s as f32 / sides as f32;
            let radial = Vec3::new(a.cos(), 0.0, -a.sin());
            positions.push((radial * ARM_RADIUS + Vec3::Y * y).to_array());
            normals.push(radial.to_array());
            let w = weight_of(y);
            joints.push([0u16, 1, 0, 0]);
            weights.push([1.0 - w, w, 0.0, 0.0]);
            let thicken = if y > 0.9 {
                radial * ARM_RADIUS * 0.5
            } else {
                Vec3::ZERO
            };
            morph.push(MorphAttributes::new(thicken, Vec3::ZERO, Vec3::ZERO));
        }
    }
    let mut indices = Vec::new();
    for r in 0..rings - 1 {
        for s in 0..sides {
            let (a, b) = (r * sides + s, r * sides + (s + 1) % sides);
            let (c, d) = (a + sides, b + sides);
            // Counter-clockwise seen from outside.
            indices.extend([a, b, d, a, d, c]);
        }
    }
    // Caps: a centre vertex each.
    for (ring, y, normal, w) in [
        (0, 0.0, -Vec3::Y, 0.0),
        (rings - 1, ARM_LENGTH, Vec3::Y, 1.0),
    ] {
        let centre = positions.len() as u32;
        positions.push([0.0, y, 0.0]);
        normals.push(normal.to_array());
        joints.push([0, 1, 0, 0]);
        weights.push([1.0 - w, w, 0.0, 0.0]);
        morph.push(MorphAttributes::default());
        for s in 0..sides {
            let (a, b) = (ring * sides + s, ring * sides + (s + 1) % sides);
            if ring == 0 {
                indices.extend([centre, b, a]);
            } else {
                indices.extend([centre, a, b]);
            }
        }
    }
    let mut mesh = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::all());
    mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, positions);
    mesh.insert_attribute(Mesh::ATTRIBUTE_NORMAL, normals);
    mesh.insert_attribute(
        Mesh::ATTRIBUTE_JOINT_INDEX,
        VertexAttributeValues::Uint16x4(joints),
    );
    mesh.insert_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, weights);
    mesh.insert_indices(Indices::U32(indices));
    mesh.set_morph_targets(morph);
    mesh
}

/// The arm's joints and the skinned mesh entity showing `mesh` with `material`, its root joint
/// at `root`: `[upper, fore]` and the mesh entity. The mesh entity has
/// `MeshMorphWeights::Value` with the forearm's morph weight at 0.
pub fn spawn_arm(
    world: &mut World,
    mesh: Handle<Mesh>,
    material: Handle<StandardMaterial>,
    root: Transform,
) -> ([Entity; 2], Entity) {
    let upper = world.spawn((root, Name::new("Upper"))).id();
    let fore = world
        .spawn((
            Transform::from_xyz(0.0, ELBOW, 0.0),
            ChildOf(upper),
            Name::new("Fore"),
        ))
        .id();
    let inverse_bindposes = world
        .resource_mut::<Assets<SkinnedMeshInverseBindposes>>()
        .add(vec![
            Mat4::IDENTITY,
            Mat4::from_translation(Vec3::new(0.0, -ELBOW, 0.0)),
        ]);
    let arm = world
        .spawn((
            Mesh3d(mesh),
            MeshMorphWeights::Value { weights: vec![0.0] },
            MeshMaterial3d(material),
            SkinnedMesh {
                inverse_bindposes,
                joints: vec![upper, fore],
            },
            // Bevy culls by the mesh's bind-pose box: a posed arm may leave it.
            bevy::camera::visibility::NoFrustumCulling,
            Name::new("arm"),
        ))
        .id();
    ([upper, fore], arm)
}

/// The joint matrices of `skin` now (joint `GlobalTransform` × inverse bind pose).
pub fn joint_matrices(world: &mut World, skin: &SkinnedMesh) -> Vec<Mat4> {
    let inverse = world
        .resource::<Assets<SkinnedMeshInverseBindposes>>()
        .get(&skin.inverse_bindposes)
        .expect("inverse bind poses")
        .to_vec();
    skin.joints
        .iter()
        .zip(inverse)
        .map(|(&joint, inverse)| {
            Mat4::from(world.get::<GlobalTransform>(joint).expect("joint").affine()) * inverse
        })
        .collect()
}

/// `mesh` posed by `joints` (empty: not skinned) and morph `weights`, baked into a static mesh
/// of the same triangles: morph displacements added, then Σ weight × joint matrix applied to
/// the position and the inverse transpose of its 3×3 part to the normal. No skin or morph
/// targets are left on it.
pub fn bake_pose(mesh: &Mesh, joints: &[Mat4], weights: &[f32]) -> Mesh {
    let Some(VertexAttributeValues::Float32x3(positions)) =
        mesh.attribute(Mesh::ATTRIBUTE_POSITION)
    else {
        panic!("positions");
    };
    let n = positions.len();
    let mut positions: Vec<Vec3> = positions.iter().map(|&p| Vec3::from(p)).collect();
    let mut normals: Vec<Vec3> = match mesh.attribute(Mesh::ATTRIBUTE_NORMAL) {
        Some(VertexAttributeValues::Float32x3(v)) => v.iter().map(|&v| Vec3::from(v)).collect(),
        _ => vec![Vec3::Y; n],
    };
    if let Some(targets) = mesh.morph_targets() {
        for (t, &w) in weights.iter().enumerate() {
            for v in 0..n {
                let d = targets[t * n + v];
                positions[v] += w * d.position;
                normals[v] += w * d.normal;
            }
        }
    }
    if !joints.is_empty() {
        let Some(VertexAttributeValues::Uint16x4(indices)) =
            mesh.attribute(Mesh::ATTRIBUTE_JOINT_INDEX)
        else {
            panic!("joint indices");
        };
        let Some(VertexAttributeValues::Float32x4(joint_weights)) =
            mesh.attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT)
        else {
            panic!("joint weights");
        };
        for v in 0..n {
            let m: Mat4 = (0..4)
                .map(|k| joints[indices[v][k] as usize] * joint_weights[v][k])
                .fold(Mat4::ZERO, |a, b| a + b);
            let p = m * Vec4::from((positions[v], 1.0));
            positions[v] = p.truncate();
            normals[v] = (Mat3::from_mat4(m).inverse().transpose() * normals[v]).normalize();
        }
    }
    let mut baked = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::all());
    baked.insert_attribute(
        Mesh::ATTRIBUTE_POSITION,
        positions.iter().map(|p| p.to_array()).collect::<Vec<_>>(),
    );
    baked.insert_attribute(
        Mesh::ATTRIBUTE_NORMAL,
        normals.iter().map(|p| p.to_array()).collect::<Vec<_>>(),
    );
    if let Some(uv) = mesh.attribute(Mesh::ATTRIBUTE_UV_0) {
        baked.insert_attribute(Mesh::ATTRIBUTE_UV_0, uv.clone());
    }
    if let Some(indices) = mesh.indices() {
        baked.insert_indices(indices.clone());
    }
    baked
}

/// The arm tests' and benchmark's stage: a white 8 m floor and a 4 × 3 m wall at z = 0 facing
/// +z, under a uniform sky of radiance `sky` and the sun from the front left, and a GI camera
/// with `gi` rendering into `target` that looks at the wall from 3.2 m. Returns the white
/// material.
pub fn arm_stage(
    app: &mut App,
    target: &Handle<Image>,
    gi: bevy_traced_gi::TracedGi,
    sky: f32,
) -> Handle<StandardMaterial> {
    app.insert_resource(bevy::light::GlobalAmbientLight {
        color: Color::WHITE,
        brightness: sky,
        ..default()
    });
    let world = app.world_mut();
    crate::spawn_gi_camera(
        world,
        target,
        gi,
        Transform::from_xyz(0.3, 1.0, 3.2).looking_at(Vec3::new(0.3, 0.8, 0.0), Vec3::Y),
    );
    let white = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let floor = meshes.add(Plane3d::default().mesh().size(8.0, 8.0));
    let wall = meshes.add(Cuboid::new(4.0, 3.0, 0.1));
    world.spawn((Mesh3d(floor), MeshMaterial3d(white.clone())));
    world.spawn((
        Mesh3d(wall),
        MeshMaterial3d(white.clone()),
        Transform::from_xyz(0.0, 1.5, -0.05),
    ));
    world.spawn((
        DirectionalLight {
            illuminance: 10_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::default().looking_to(Vec3::new(0.4, -1.0, -0.6), Vec3::Y),
    ));
    white
}
