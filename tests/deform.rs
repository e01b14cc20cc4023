//! Animated meshes traced as Bevy draws them. A skinned, morphed arm posed away from its bind
//! pose: its BLAS (refit from the bind pose's) holds the positions an independent linear-blend
//! skinning gives, and rays against it hit what rays against a fresh build of those positions
//! hit, on the CPU and on lavapipe; its GI on a wall and floor is that of a static mesh baked in
//! the same pose, for two poses that differ from each other, with the arm made in code, the arm
//! Blender's glTF exporter wrote (`assets/blender_arm.glb`) and the same arm as the code's,
//! generated as glTF (`assets/skinned_arm.glb`); a still arm costs no refit.

use bevy::{
    mesh::{
        morph::{MeshMorphWeights, MorphWeights},
        skinning::SkinnedMesh,
    },
    prelude::*,
};
use bevy_traced_gi::{
    metrics::luminance,
    scene::{Blas, SceneBvh, SceneGeometry, TracedGiScene, TracedGiSceneStats},
};
use harness::{skinned::*, *};

const SIZE: UVec2 = UVec2::new(96, 54);
/// Frames whose raw far irradiance is averaged.
const FRAMES: usize = 16;
/// Radiance of the uniform sky.
const SKY: f32 = 300.0;
/// Where the arm's root stands: in front of the wall (z = 0), on the floor.
const ROOT: Vec3 = Vec3::new(0.0, 0.0, 0.35);

/// A pose of the arm: the root joint's and the elbow's turn about +Z (towards the viewer), and
/// the forearm's morph weight.
#[derive(Clone, Copy, Debug)]
struct ArmPose {
    upper: f32,
    fore: f32,
    flex: f32,
}

/// Raised: straight up, the forearm thickened.
const RAISED: ArmPose = ArmPose {
    upper: 0.0,
    fore: 0.0,
    flex: 1.0,
};
/// Lowered to the viewer's right: the upper arm 60° off the vertical, the forearm 70° further.
const LOWERED: ArmPose = ArmPose {
    upper: -60f32.to_radians(),
    fore: -70f32.to_radians(),
    flex: 0.0,
};

fn pose_joints(world: &mut World, [upper, fore]: [Entity; 2], pose: ArmPose, arm: Entity) {
    world.get_mut::<Transform>(upper).unwrap().rotation = Quat::from_rotation_z(pose.upper);
    world.get_mut::<Transform>(fore).unwrap().rotation = Quat::from_rotation_z(pose.fore);
    if let Some(mut weights) = world.get_mut::<MeshMorphWeights>(arm) {
        *weights = MeshMorphWeights::Value {
            weights: vec![pose.flex],
        };
    }
}

/// An app with GI and nothing in it yet.
fn app() -> Option<App> {
    headless_gi_app_with(|_| {})
}

/// Frames until the scene has a BVH with `deformed` posed meshes whose refits number at least
/// `refits`.
fn settle_deformed(app: &mut App, deformed: usize, refits: u64) {
    update_until(app, 300, |app| {
        let stats = app.world().resource::<TracedGiSceneStats>();
        app.world().resource::<TracedGiScene>().bvh.is_some()
            && stats.deformed_meshes == deformed
            && stats.deform_refits >= refits
    });
}

#[test]
fn a_posed_arm_traces_as_a_build_of_its_posed_triangles_on_the_cpu_and_the_gpu() {
    let Some(mut app) = app() else {
        return;
    };
    let world = app.world_mut();
    let mesh = arm_mesh(12, 33);
    let handle = world.resource_mut::<Assets<Mesh>>().add(mesh.clone());
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    let (joints, arm) = spawn_arm(world, handle, material, Transform::from_translation(ROOT));
    settle_deformed(&mut app, 1, 0);
    let built = app.world().resource::<TracedGiSceneStats>().clone();
    assert_eq!(
        built.deform_refits, 0,
        "in its bind pose it is built, not refit"
    );
    // Posed: the BLAS is refit (not rebuilt: the first build's sizes stay).
    pose_joints(app.world_mut(), joints, LOWERED, arm);
    settle_deformed(&mut app, 1, 1);
    pose_joints(
        app.world_mut(),
        joints,
        ArmPose {
            flex: 1.0,
            ..LOWERED
        },
        arm,
    );
    settle_deformed(&mut app, 1, 2);
    for _ in 0..2 {
        app.update();
    }
    let stats = app.world().resource::<TracedGiSceneStats>().clone();
    assert_eq!(stats.deformed_meshes, 1);
    assert_eq!(stats.meshes, 1);
    let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
    assert_eq!(bvh.instances.len(), 1);
    let blas = bvh.blas_of(0).clone();

    // The posed positions are an independent skinning's (Mat4s, morph first), in world space.
    let world = app.world_mut();
    let skin = world.get::<SkinnedMesh>(arm).unwrap().clone();
    let matrices = joint_matrices(world, &skin);
    let baked = bake_pose(&mesh, &matrices, &[1.0]);
    let expected = mesh_triangles(&baked);
    let mut posed = vec![[Vec3::ZERO; 3]; expected.len()];
    for (k, &source) in blas.source_triangle.iter().enumerate() {
        posed[source as usize] = blas.triangles[k].vertices.map(Vec3::from);
    }
    let mut largest = 0.0f32;
    let mut moved = 0.0f32;
    let bind = mesh_triangles(&mesh);
    for ((got, want), bind) in posed.iter().zip(&expected).zip(&bind) {
        for k in 0..3 {
            largest = largest.max(got[k].distance(want[k]));
            moved = moved.max(got[k].distance(bind[k] + ROOT));
        }
    }
    eprintln!("posed vertices: largest difference {largest:e} m; moved up to {moved:.2} m");
    assert!(largest < 1e-5, "{largest}");
    assert!(moved > 1.0, "the pose moved the arm far from its bind pose");

    // Rays against the refit BLAS hit what rays against a fresh build of its triangles hit.
    let fresh = SceneBvh::flat(
        Blas::build(&SceneGeometry::from_triangles(&posed)).unwrap(),
        bvh.materials.clone(),
    );
    let rays = random_rays(&posed, 100_000, 7);
    let reference: Vec<_> = rays.iter().map(|r| fresh.closest_hit(r)).collect();
    let agree = |a: Option<bevy_traced_gi::ray_query::RayHit>,
                 b: Option<bevy_traced_gi::ray_query::RayHit>| match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a.triangle == b.triangle || (a.t - b.t).abs() <= 1e-5 * a.t.max(1.0),
        _ => false,
    };
    let hits = reference.iter().filter(|h| h.is_some()).count();
    assert!(hits > 10_000, "{hits} of the rays hit the arm");
    let cpu_disagree = rays
        .iter()
        .zip(&reference)
        .filter(|(r, want)| !agree(bvh.closest_hit(r), **want))
        .count();
    eprintln!(
        "CPU: {hits} of {} rays hit; {cpu_disagree} disagree",
        rays.len()
    );
    assert_eq!(cpu_disagree, 0);
    let Some(gpu) = gpu() else {
        return;
    };
    let scene = gpu.upload(&bvh).unwrap();
    let gpu_hits = gpu.closest_hits(&scene, &rays);
    let gpu_disagree = gpu_hits
        .iter()
        .zip(&reference)
        .filter(|(got, want)| !agree(**got, **want))
        .count();
    eprintln!("GPU: {gpu_disagree} of {} rays disagree", rays.len());
    assert_eq!(gpu_disagree, 0);

    // Still: no refit, whatever the frames.
    let refits = stats.deform_refits;
    for _ in 0..5 {
        app.update();
    }
    let still = app.world().resource::<TracedGiSceneStats>();
    assert_eq!(still.deform_refits, refits);
    assert_eq!(still.deforming_meshes, 0);
    assert_eq!(still.last_deform_ms, 0.0);
}

/// How the arm gets into the scene.
enum Arm {
    /// [`arm_mesh`], skinned, posed after its first build.
    Skinned,
    /// A glTF file of `assets/` (its joints named "Upper" and "Fore", a morph weight on
    /// its `MorphWeights`), skinned, posed after its first build.
    Gltf(&'static str),
    /// A static mesh (an arm baked in its pose) and its material.
    Baked(Box<(Mesh, StandardMaterial)>),
}

/// The name of the entity named `name`.
fn named(world: &mut World, name: &str) -> Entity {
    world
        .query::<(Entity, &Name)>()
        .iter(world)
        .find(|(_, n)| n.as_str() == name)
        .map(|(e, _)| e)
        .unwrap_or_else(|| panic!("no entity {name}"))
}

/// A white floor and wall under a uniform sky and the sun, the arm in front of the wall in
/// `pose`, seen from the front: the raw far irradiance, averaged; for a skinned arm also the
/// arm baked in the pose (from its mesh, its joints' transforms and its morph weight, by the
/// harness's own skinning) with its material.
fn arm_image(arm: Arm, pose: ArmPose) -> Option<(Captured, Option<(Mesh, StandardMaterial)>)> {
    let mut app = app()?;
    let target = hdr_target(&mut app, SIZE);
    arm_stage(&mut app, &target, raw_far_field(), SKY);
    let world = app.world_mut();
    let orange = StandardMaterial {
        base_color: Color::srgb(0.9, 0.45, 0.1),
        perceptual_roughness: 0.8,
        ..default()
    };
    let skinned = match arm {
        Arm::Skinned => {
            let material = world.resource_mut::<Assets<StandardMaterial>>().add(orange);
            let mesh = world.resource_mut::<Assets<Mesh>>().add(arm_mesh(12, 33));
            let (joints, entity) =
                spawn_arm(world, mesh, material, Transform::from_translation(ROOT));
            settle_deformed(&mut app, 1, 0);
            pose_joints(app.world_mut(), joints, pose, entity);
            true
        }
        Arm::Gltf(file) => {
            let scene = world
                .resource::<AssetServer>()
                .load(GltfAssetLabel::Scene(0).from_asset(file));
            world.spawn((
                bevy::world_serialization::WorldAssetRoot(scene),
                Transform::from_translation(ROOT),
            ));
            settle_deformed(&mut app, 1, 0);
            let world = app.world_mut();
            let (upper, fore) = (named(world, "Upper"), named(world, "Fore"));
            world.get_mut::<Transform>(upper).unwrap().rotation = Quat::from_rotation_z(pose.upper);
            world.get_mut::<Transform>(fore).unwrap().rotation = Quat::from_rotation_z(pose.fore);
            for mut weights in world.query::<&mut MorphWeights>().iter_mut(world) {
                weights.weights_mut()[0] = pose.flex;
            }
            true
        }
        Arm::Baked(baked) => {
            let (mesh, material) = *baked;
            let mesh = world.resource_mut::<Assets<Mesh>>().add(mesh);
            let material = world
                .resource_mut::<Assets<StandardMaterial>>()
                .add(material);
            world.spawn((Mesh3d(mesh), MeshMaterial3d(material)));
            settle_deformed(&mut app, 0, 0);
            false
        }
    };
    if skinned {
        settle_deformed(&mut app, 1, 1);
    }
    for _ in 0..6 {
        app.update();
    }
    let image = mean_capture(&mut app, &target, FRAMES);
    if !skinned {
        return Some((image, None));
    }
    let world = app.world_mut();
    let (mesh, material, skin) = world
        .query::<(&Mesh3d, &MeshMaterial3d<StandardMaterial>, &SkinnedMesh)>()
        .single(world)
        .map(|(m, mat, s)| (m.0.clone(), mat.0.clone(), s.clone()))
        .unwrap();
    let matrices = joint_matrices(world, &skin);
    let mesh = world.resource::<Assets<Mesh>>().get(&mesh).unwrap().clone();
    let material = world
        .resource::<Assets<StandardMaterial>>()
        .get(&material)
        .unwrap()
        .clone();
    Some((
        image,
        Some((bake_pose(&mesh, &matrices, &[pose.flex]), material)),
    ))
}

/// The skinned arm's image in `pose` and that of the same arm baked in it.
fn skinned_and_baked(arm: Arm, pose: ArmPose) -> Option<(Captured, Captured)> {
    let (image, baked) = arm_image(arm, pose)?;
    let (mesh, material) = baked.unwrap();
    let (baked_image, _) = arm_image(Arm::Baked(Box::new((mesh, material))), pose)?;
    Some((image, baked_image))
}

/// Mean luminance of each 16 × 9-pixel block.
fn blocks(image: &Captured) -> Vec<f32> {
    let (bw, bh) = (16, 9);
    let mut out = Vec::new();
    for by in 0..image.height / bh {
        for bx in 0..image.width / bw {
            let mut sum = 0.0;
            for y in by * bh..(by + 1) * bh {
                for x in bx * bw..(bx + 1) * bw {
                    let p = image.pixels[(y * image.width + x) as usize];
                    sum += luminance(Vec3::new(p[0], p[1], p[2]));
                }
            }
            out.push(sum / (bw * bh) as f32);
        }
    }
    out
}

/// The largest relative difference of two images' blocks (relative to the blocks' mean).
fn block_difference(a: &Captured, b: &Captured) -> f32 {
    let (a, b) = (blocks(a), blocks(b));
    let mean = b.iter().sum::<f32>() / b.len() as f32;
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs() / y.max(0.25 * mean))
        .fold(0.0, f32::max)
}

/// Skinned vs baked in each of two poses (each within 2% block for block), and the poses far
/// apart: the GI of the posed arm is that of the arm in its pose, not of another.
fn check_poses(arm: impl Fn() -> Arm, what: &str) {
    let Some((raised, raised_baked)) = skinned_and_baked(arm(), RAISED) else {
        return;
    };
    let (lowered, lowered_baked) = skinned_and_baked(arm(), LOWERED).unwrap();
    let same_raised = block_difference(&raised, &raised_baked);
    let same_lowered = block_difference(&lowered, &lowered_baked);
    let poses_apart = block_difference(&lowered, &raised_baked);
    eprintln!(
        "{what}: largest block difference, skinned vs baked: raised and flexed \
         {same_raised:.4}, lowered {same_lowered:.4}; lowered vs raised {poses_apart:.4}"
    );
    assert!(same_raised <= 0.02, "{same_raised}");
    assert!(same_lowered <= 0.02, "{same_lowered}");
    // The test can tell the poses apart: GI traced in the wrong pose would fail it.
    assert!(poses_apart > 0.1, "{poses_apart}");
}

#[test]
fn a_posed_arm_shadows_the_wall_as_a_static_mesh_in_that_pose_does() {
    check_poses(|| Arm::Skinned, "the arm made in code");
}

#[test]
fn blenders_skinned_and_morphed_arm_renders_as_baked_in_its_pose() {
    check_poses(|| Arm::Gltf("blender_arm.glb"), "Blender's arm");
}

#[test]
fn the_generated_gltf_arm_renders_as_baked_in_its_pose() {
    check_poses(|| Arm::Gltf("skinned_arm.glb"), "the generated glTF arm");
}

#[test]
fn refits_and_rebuilds_stay_in_place_and_arms_sharing_a_mesh_pose_apart() {
    let Some(mut app) = app() else {
        return;
    };
    let world = app.world_mut();
    let mesh = world.resource_mut::<Assets<Mesh>>().add(arm_mesh(12, 33));
    let floor = world
        .resource_mut::<Assets<Mesh>>()
        .add(Plane3d::default().mesh().size(8.0, 8.0));
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    world.spawn((Mesh3d(floor), MeshMaterial3d(material.clone())));
    let left = spawn_arm(
        world,
        mesh.clone(),
        material.clone(),
        Transform::from_xyz(-1.0, 0.0, 0.0),
    );
    let right = spawn_arm(world, mesh, material, Transform::from_xyz(1.0, 0.0, 0.0));
    settle_deformed(&mut app, 2, 0);
    let generation = app.world().resource::<TracedGiScene>().blas_generation;
    let gpu = |app: &App| {
        let gpu = app
            .sub_app(bevy::render::RenderApp)
            .world()
            .resource::<bevy_traced_gi::scene::GpuScene>();
        (gpu.uploads, gpu.uploaded_blas_bytes)
    };
    let (uploads, blas_bytes) = gpu(&app);

    // One mesh, two poses: two BLASes, each in its own pose.
    pose_joints(app.world_mut(), left.0, LOWERED, left.1);
    pose_joints(app.world_mut(), right.0, RAISED, right.1);
    settle_deformed(&mut app, 2, 2);
    app.update();
    let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
    let tips: Vec<f32> = (0..bvh.instances.len() as u32)
        .map(|i| {
            let blas = bvh.blas_of(i);
            blas.triangles
                .iter()
                .flat_map(|t| t.vertices)
                .map(|v| v[1])
                .fold(f32::MIN, f32::max)
        })
        .collect();
    eprintln!("highest point of each instance: {tips:?}");
    // The floor at 0, the lowered arm no higher than its elbow, the raised one at its full
    // 1.6 m.
    assert!(tips.iter().any(|&y| y < 1.0 && y > 0.3), "{tips:?}");
    assert!(tips.iter().any(|&y| y > 1.59), "{tips:?}");

    // Waving hard until a rebuild lands: every refit and the rebuild go into their place.
    let mut frame = 0;
    update_until(&mut app, 400, |app| {
        frame += 1;
        let pose = if frame % 2 == 0 {
            LOWERED
        } else {
            ArmPose {
                upper: 1.2,
                fore: 1.9,
                flex: 0.5,
            }
        };
        pose_joints(app.world_mut(), left.0, pose, left.1);
        app.world().resource::<TracedGiSceneStats>().deform_rebuilds >= 1
    });
    for _ in 0..3 {
        app.update();
    }
    let stats = app.world().resource::<TracedGiSceneStats>().clone();
    let (uploads_after, blas_bytes_after) = gpu(&app);
    eprintln!(
        "{} refits, {} rebuilds; {} BLAS bytes written in place",
        stats.deform_refits,
        stats.deform_rebuilds,
        blas_bytes_after - blas_bytes
    );
    assert_eq!(
        app.world().resource::<TracedGiScene>().blas_generation,
        generation,
        "no new set of BLASes"
    );
    assert_eq!(uploads_after, uploads, "no upload of every BLAS");
    assert!(blas_bytes_after > blas_bytes);

    // A hidden arm that moves costs nothing until it is shown, then it is refit.
    app.world_mut()
        .entity_mut(right.1)
        .insert(Visibility::Hidden);
    app.update();
    let refits = app.world().resource::<TracedGiSceneStats>().deform_refits;
    pose_joints(app.world_mut(), right.0, LOWERED, right.1);
    for _ in 0..3 {
        app.update();
    }
    let hidden = app.world().resource::<TracedGiSceneStats>().clone();
    assert_eq!(hidden.deform_refits, refits);
    assert_eq!(hidden.deformed_meshes, 1);
    app.world_mut()
        .entity_mut(right.1)
        .insert(Visibility::Visible);
    app.update();
    let shown = app.world().resource::<TracedGiSceneStats>().clone();
    assert_eq!(shown.deform_refits, refits + 1);
    assert_eq!(shown.deforming_meshes, 1);
}
