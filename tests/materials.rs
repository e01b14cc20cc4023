//! GI sees every material the game draws. A wall of `ExtendedMaterial<StandardMaterial, _>` and
//! one of a custom registered material block and colour light exactly as the same wall of
//! `StandardMaterial` does, on lavapipe and in the CPU reference; a wall whose material type is
//! not registered still blocks light (no leak) and is warned about once; a registered type no
//! entity uses changes nothing. `NotTraced` leaves an entity out of the BVH, and a
//! `TracedMesh3d` stand-in is what rays hit, in the entity's place, following it.

use bevy::{
    camera::Exposure,
    light::GlobalAmbientLight,
    pbr::{ExtendedMaterial, MaterialExtension, MaterialPlugin},
    prelude::*,
    render::render_resource::AsBindGroup,
    shader::ShaderRef,
};
use bevy_traced_gi::{
    NotTraced, TracedMaterial, TracedMaterialPlugin, TracedMesh3d, TracedSurface,
    metrics::luminance,
    ray_query::Ray,
    reference::cpu::CpuReference,
    scene::{SceneInstance, TracedGiScene, TracedGiSceneStats, layout::GpuMaterial},
};
use harness::*;

const SIZE: UVec2 = UVec2::new(96, 54);
/// Frames whose raw far irradiance is averaged.
const FRAMES: usize = 16;
/// The wall's colour, in every variant.
const WALL_RED: LinearRgba = LinearRgba::rgb(0.8, 0.1, 0.1);

/// A material extension that changes nothing of how its base is drawn (the usual start of a
/// game's customised `StandardMaterial`).
#[derive(Asset, AsBindGroup, Reflect, Debug, Clone, Default)]
struct Tint {
    #[uniform(100)]
    strength: f32,
}

impl MaterialExtension for Tint {}

type TintedStandard = ExtendedMaterial<StandardMaterial, Tint>;

/// A custom material with its own (unlit, forward) shader, registered with GI.
#[derive(Asset, TypePath, AsBindGroup, Clone)]
struct FlatColor {
    #[uniform(0)]
    color: LinearRgba,
}

impl Material for FlatColor {
    fn fragment_shader() -> ShaderRef {
        "shaders/flat_color.wgsl".into()
    }
}

impl TracedMaterial for FlatColor {
    fn traced_surface(&self) -> TracedSurface {
        TracedSurface {
            base_color: self.color.into(),
            ..default()
        }
    }
}

/// The same material, never registered with GI.
#[derive(Asset, TypePath, AsBindGroup, Clone)]
struct UnregisteredFlatColor {
    #[uniform(0)]
    color: LinearRgba,
}

impl Material for UnregisteredFlatColor {
    fn fragment_shader() -> ShaderRef {
        "shaders/flat_color.wgsl".into()
    }
}

/// A registered material type no entity of these tests uses.
#[derive(Asset, TypePath, AsBindGroup, Clone)]
struct UnusedMaterial {
    #[uniform(0)]
    color: LinearRgba,
}

impl Material for UnusedMaterial {
    fn fragment_shader() -> ShaderRef {
        "shaders/flat_color.wgsl".into()
    }
}

impl TracedMaterial for UnusedMaterial {
    fn traced_surface(&self) -> TracedSurface {
        TracedSurface {
            base_color: self.color.into(),
            ..default()
        }
    }
}

/// What the wall of [`wall_scene`] is made of.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Wall {
    Standard,
    /// `StandardMaterial`, in an app where an unused material type is registered with GI.
    StandardBesideUnusedType,
    Extended,
    Custom,
    Unregistered,
    None,
}

/// Floor points in front of the wall (its sunlit side) and behind it.
const FRONT: Vec3 = Vec3::new(0.0, 0.0, 0.35);
const BEHIND: Vec3 = Vec3::new(0.0, 0.0, -0.35);

/// Radiance of the uniform sky (Bevy's ambient light, which GI traces as its sky).
const SKY: f32 = 300.0;

/// A white floor and a 4 × 1.2 m wall across it at z = 0 under a uniform sky, the sun on the
/// wall's +z side (its back is unlit), seen from above; the wall's material as `wall` says. In
/// front of the wall the floor sees the wall's sunlit face (its colour bleeds there); behind it,
/// the wall hides a wedge of the sky.
fn wall_scene(wall: Wall) -> Option<(App, Handle<Image>, Entity)> {
    let mut app = headless_gi_app_with(|app| {
        app.add_plugins((
            MaterialPlugin::<TintedStandard>::default(),
            TracedMaterialPlugin::<TintedStandard>::default(),
            MaterialPlugin::<FlatColor>::default(),
            TracedMaterialPlugin::<FlatColor>::default(),
            MaterialPlugin::<UnregisteredFlatColor>::default(),
        ));
        if wall == Wall::StandardBesideUnusedType {
            app.add_plugins((
                MaterialPlugin::<UnusedMaterial>::default(),
                TracedMaterialPlugin::<UnusedMaterial>::default(),
            ));
        }
    })?;
    app.insert_resource(GlobalAmbientLight {
        color: Color::WHITE,
        brightness: SKY,
        ..default()
    });
    let target = hdr_target(&mut app, SIZE);
    let camera = spawn_gi_camera(
        app.world_mut(),
        &target,
        raw_far_field(),
        Transform::from_xyz(0.0, 4.0, 0.0).looking_at(Vec3::ZERO, Vec3::NEG_Z),
    );
    let world = app.world_mut();
    let red = StandardMaterial {
        base_color: WALL_RED.into(),
        ..default()
    };
    let white = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let floor = meshes.add(Plane3d::default().mesh().size(12.0, 12.0));
    let slab = meshes.add(Cuboid::new(4.0, 1.2, 0.1));
    world.spawn((Mesh3d(floor), MeshMaterial3d(white), Transform::default()));
    let place = (
        Mesh3d(slab),
        Transform::from_xyz(0.0, 0.6, 0.0),
        Name::new("wall"),
    );
    match wall {
        Wall::Standard | Wall::StandardBesideUnusedType => {
            let m = world.resource_mut::<Assets<StandardMaterial>>().add(red);
            world.spawn((place, MeshMaterial3d(m)));
        }
        Wall::Extended => {
            let m = world
                .resource_mut::<Assets<TintedStandard>>()
                .add(ExtendedMaterial {
                    base: red,
                    extension: Tint { strength: 1.0 },
                });
            world.spawn((place, MeshMaterial3d(m)));
        }
        Wall::Custom => {
            let m = world
                .resource_mut::<Assets<FlatColor>>()
                .add(FlatColor { color: WALL_RED });
            world.spawn((place, MeshMaterial3d(m)));
        }
        Wall::Unregistered => {
            let m = world
                .resource_mut::<Assets<UnregisteredFlatColor>>()
                .add(UnregisteredFlatColor { color: WALL_RED });
            world.spawn((place, MeshMaterial3d(m)));
        }
        Wall::None => {}
    }
    world.spawn((
        DirectionalLight {
            illuminance: 10_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::default().looking_to(Vec3::new(0.0, -1.0, -0.8), Vec3::Y),
    ));
    Some((app, target, camera))
}

/// The mean of `FRAMES` captures once the scene is built and the view settled.
fn settled_mean(app: &mut App, target: &Handle<Image>) -> Captured {
    update_until(app, 200, |app| {
        app.world().resource::<TracedGiScene>().bvh.is_some()
    });
    for _ in 0..4 {
        app.update();
    }
    mean_capture(app, target, FRAMES)
}

/// What a variant gives: the far irradiance (E/π) in front of and behind the wall, on lavapipe
/// and in the CPU reference, and its raw image.
#[derive(Debug)]
struct Measured {
    gpu_front: Vec3,
    gpu_behind: Vec3,
    cpu_front: Vec3,
    cpu_behind: Vec3,
    /// The traced scene's materials and instances.
    materials: Vec<GpuMaterial>,
    instances: Vec<SceneInstance>,
    stats: TracedGiSceneStats,
}

fn measure(wall: Wall) -> Option<Measured> {
    let (mut app, target, camera) = wall_scene(wall)?;
    let image = settled_mean(&mut app, &target);
    let at = |app: &mut App, p: Vec3| {
        let pixel = viewport_pixel(app, camera, p).expect("point on screen");
        Vec3::from_array(image.mean_rgb(pixel.x, pixel.y, 3))
    };
    let (gpu_front, gpu_behind) = (at(&mut app, FRONT), at(&mut app, BEHIND));
    let (bvh, lights) = traced_scene_and_lights(&app);
    let cpu = CpuReference {
        bvh: &bvh,
        lights: &lights,
        sky_radiance: Vec3::splat(SKY),
        exposure: Exposure::default().exposure(),
        bounces: 1,
    };
    let reference = |p: Vec3, seed| {
        cpu.irradiance(p + Vec3::Y * 1e-3, Vec3::Y, 4096, seed).mean / std::f32::consts::PI
    };
    Some(Measured {
        gpu_front,
        gpu_behind,
        cpu_front: reference(FRONT, 1),
        cpu_behind: reference(BEHIND, 2),
        materials: bvh.materials.clone(),
        instances: bvh.instances.clone(),
        stats: app.world().resource::<TracedGiSceneStats>().clone(),
    })
}

fn relative(a: Vec3, b: Vec3) -> f32 {
    (luminance(a) - luminance(b)).abs() / luminance(b).max(1e-9)
}

/// Red over green and blue: how much of the red wall's colour a point gets.
fn redness(c: Vec3) -> f32 {
    c.x / (c.y + c.z).max(1e-9)
}

#[test]
fn registered_materials_block_and_colour_light_as_standard_material_does() {
    let Some(standard) = measure(Wall::Standard) else {
        return;
    };
    let beside_unused = measure(Wall::StandardBesideUnusedType).unwrap();
    let extended = measure(Wall::Extended).unwrap();
    let custom = measure(Wall::Custom).unwrap();
    eprintln!(
        "StandardMaterial wall: behind {:?}, in front {:?}; CPU behind {:?}, in front {:?}",
        standard.gpu_behind, standard.gpu_front, standard.cpu_behind, standard.cpu_front
    );
    // The wall reddens the floor in front and the floor behind it sees the sky (the test's
    // premise).
    assert!(
        redness(standard.gpu_front) > 0.7,
        "{:?}",
        standard.gpu_front
    );
    assert!(luminance(standard.gpu_behind) > 0.0);
    for (name, other) in [("extended", &extended), ("custom", &custom)] {
        eprintln!(
            "{name}: behind {:?} (standard {:?}), in front {:?} (standard {:?}); CPU behind \
             {:?} (standard {:?})",
            other.gpu_behind,
            standard.gpu_behind,
            other.gpu_front,
            standard.gpu_front,
            other.cpu_behind,
            standard.cpu_behind
        );
        for (what, got, want, bound) in [
            (
                "behind, lavapipe",
                other.gpu_behind,
                standard.gpu_behind,
                0.01,
            ),
            (
                "behind, CPU reference",
                other.cpu_behind,
                standard.cpu_behind,
                0.01,
            ),
            (
                "in front, lavapipe",
                other.gpu_front,
                standard.gpu_front,
                0.02,
            ),
            (
                "in front, CPU reference",
                other.cpu_front,
                standard.cpu_front,
                0.02,
            ),
        ] {
            let error = relative(got, want);
            assert!(error <= bound, "{name} wall, {what}: {got} vs {want}");
            let colour = (redness(got) - redness(want)).abs() / redness(want);
            assert!(colour <= 0.02, "{name} wall, {what}: red {got} vs {want}");
        }
        assert_eq!(other.stats.unregistered_material_meshes, 0);
        // Rays see the very same scene: materials and instances bit for bit.
        assert_eq!(other.materials, standard.materials, "{name}");
        assert_eq!(other.instances, standard.instances, "{name}");
    }
    // A registered type no entity uses: the same scene (its materials listed in another
    // order: the app's archetypes differ), built as often, the same bytes on the GPU, and the
    // same image (within the noise of frames drawn with other random numbers: the frame the
    // BVH is ready in varies from run to run).
    let sorted = |m: &[GpuMaterial]| {
        let mut m: Vec<String> = m.iter().map(|m| format!("{m:?}")).collect();
        m.sort();
        m
    };
    assert_eq!(
        sorted(&beside_unused.materials),
        sorted(&standard.materials)
    );
    assert_eq!(beside_unused.instances.len(), standard.instances.len());
    for (got, want) in [
        (beside_unused.stats.gpu_bytes, standard.stats.gpu_bytes),
        (beside_unused.stats.bvh_builds, standard.stats.bvh_builds),
        (
            beside_unused.stats.materials as u64,
            standard.stats.materials as u64,
        ),
    ] {
        assert_eq!(
            got, want,
            "{:?} vs {:?}",
            beside_unused.stats, standard.stats
        );
    }
    assert!(relative(beside_unused.gpu_behind, standard.gpu_behind) < 0.01);
    assert!(relative(beside_unused.gpu_front, standard.gpu_front) < 0.01);
}

#[test]
fn a_wall_of_an_unregistered_material_blocks_light_and_warns_once() {
    let Some(unregistered) = measure(Wall::Unregistered) else {
        return;
    };
    let standard = measure(Wall::Standard).unwrap();
    let open = measure(Wall::None).unwrap();
    eprintln!(
        "behind the wall: {:?} unregistered material, {:?} StandardMaterial, {:?} no wall; in \
         front: {:?}, {:?}, {:?}",
        unregistered.gpu_behind,
        standard.gpu_behind,
        open.gpu_behind,
        unregistered.gpu_front,
        standard.gpu_front,
        open.gpu_front
    );
    assert_eq!(unregistered.stats.unregistered_material_meshes, 1);
    assert_eq!(unregistered.stats.meshes, 2);
    // It hides the sky from the floor behind it as the traced wall does (its back face is unlit
    // either way), where without a wall that floor sees all of the sky.
    assert!(
        luminance(open.gpu_behind) > 1.3 * luminance(standard.gpu_behind),
        "the premise: the wall hides light from the floor behind it"
    );
    assert!(
        relative(unregistered.gpu_behind, standard.gpu_behind) < 0.05,
        "light leaks through the unregistered wall"
    );
    assert!(relative(unregistered.cpu_behind, standard.cpu_behind) < 0.05);
    // Grey, not red: GI cannot read its colour.
    assert!(redness(unregistered.gpu_front) < 0.6 * redness(standard.gpu_front));
    // One warning naming the type, over all the frames.
    assert_eq!(
        warnings_containing(&["UnregisteredFlatColor", "not registered"]),
        1
    );
}

#[test]
fn opted_out_entities_are_not_traced_and_stand_ins_are_where_their_entity_is() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let world = app.world_mut();
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let detailed = meshes.add(Sphere::new(1.0).mesh().ico(8).unwrap());
    let stand_in = meshes.add(Cuboid::new(1.0, 1.0, 1.0));
    let backdrop = meshes.add(Rectangle::new(40.0, 40.0));
    let detailed_triangles = mesh_triangles(&Sphere::new(1.0).mesh().ico(8).unwrap()).len();
    let green = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            base_color: Color::linear_rgb(0.1, 0.7, 0.2),
            ..default()
        });
    // Left out: a detailed sphere at the origin.
    world.spawn((
        Mesh3d(detailed.clone()),
        MeshMaterial3d(green.clone()),
        Transform::default(),
        NotTraced,
    ));
    // Drawn as the sphere, traced as a unit cube, at x = 5.
    let proxied = world
        .spawn((
            Mesh3d(detailed),
            TracedMesh3d(stand_in),
            MeshMaterial3d(green),
            Transform::from_xyz(5.0, 0.0, 0.0),
        ))
        .id();
    // A backdrop without any material, 10 m behind: traced grey.
    world.spawn((
        Mesh3d(backdrop),
        Transform::from_xyz(0.0, 0.0, -10.0),
        Name::new("materialless backdrop"),
    ));
    update_until(&mut app, 200, |app| {
        app.world().resource::<TracedGiScene>().bvh.is_some()
    });
    let stats = app.world().resource::<TracedGiSceneStats>().clone();
    assert_eq!(stats.meshes, 2, "{stats:?}");
    assert_eq!(stats.proxy_meshes, 1);
    assert_eq!(stats.unregistered_material_meshes, 1);
    // The cube's 12 and the backdrop's 2: the sphere is in neither entity's BVH.
    assert_eq!(stats.triangles, 12 + 2, "{stats:?}");
    assert!(detailed_triangles > 1000);
    assert_eq!(
        warnings_containing(&["materialless backdrop", "has no material"]),
        1
    );
    let toward = |app: &App, x: f32| {
        let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
        let ray = Ray::new(Vec3::new(x, 0.0, 10.0), Vec3::NEG_Z);
        bvh.closest_hit(&ray).map(|hit| {
            let albedo = bvh.hit_albedo(&hit);
            (hit.t, albedo)
        })
    };
    // Through the left-out sphere to the backdrop (20 m), grey: 0.5.
    let (t, albedo) = toward(&app, 0.0).expect("the backdrop");
    assert!((t - 20.0).abs() < 1e-3, "{t}");
    assert!(
        (albedo - Vec3::splat(0.5)).abs().max_element() < 1e-5,
        "{albedo}"
    );
    // The stand-in's face (9.5 m), not the sphere's (9 m), in the entity's material.
    let (t, albedo) = toward(&app, 5.0).expect("the stand-in");
    assert!((t - 9.5).abs() < 1e-3, "{t}");
    assert!((albedo - Vec3::new(0.1, 0.7, 0.2)).abs().max_element() < 1e-5);
    // It follows its entity.
    app.world_mut()
        .get_mut::<Transform>(proxied)
        .unwrap()
        .translation
        .x = 8.0;
    update_until(&mut app, 50, |app| {
        toward(app, 8.0).is_some_and(|(t, _)| (t - 9.5).abs() < 1e-3)
    });
    assert!((toward(&app, 5.0).unwrap().0 - 20.0).abs() < 1e-3);
    // Opting back in traces the sphere (its front at 9 m).
    let mut opted_out = app.world_mut().query_filtered::<Entity, With<NotTraced>>();
    let left_out = opted_out.single(app.world()).unwrap();
    app.world_mut().entity_mut(left_out).remove::<NotTraced>();
    update_until(&mut app, 200, |app| {
        toward(app, 0.0).is_some_and(|(t, _)| (t - 9.0).abs() < 1e-2)
    });
}
