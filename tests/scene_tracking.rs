//! The plugin keeps the scene BVH current in a real (headless) Bevy app: one build for a static
//! scene, one rebuild per change, bad meshes counted and skipped, oversized scenes refused.

use bevy::{
    asset::RenderAssetUsages,
    mesh::{Indices, PrimitiveTopology},
    prelude::*,
    render::{RenderApp, settings::WgpuLimits},
};
use bevy_traced_gi::scene::{GpuScene, TracedGiScene, TracedGiSceneStats};
use harness::*;

fn stats(app: &App) -> TracedGiSceneStats {
    app.world().resource::<TracedGiSceneStats>().clone()
}

fn gpu_scene(app: &App) -> (u64, bool, Option<String>) {
    let gpu = app.sub_app(RenderApp).world().resource::<GpuScene>();
    (
        gpu.uploads,
        gpu.bound.is_some(),
        gpu.error.as_ref().map(|e| e.to_string()),
    )
}

fn spawn_box(app: &mut App, at: Vec3) -> Entity {
    let world = app.world_mut();
    let mesh = world
        .resource_mut::<Assets<Mesh>>()
        .add(Cuboid::new(1.0, 1.0, 1.0));
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::from_color(Color::srgb(0.8, 0.2, 0.2)));
    world
        .spawn((
            Mesh3d(mesh),
            MeshMaterial3d(material),
            Transform::from_translation(at),
        ))
        .id()
}

fn wait_for_builds(app: &mut App, builds: u64) {
    update_until(app, 500, |app| stats(app).bvh_builds >= builds);
    // One more frame extracts the new BVH and uploads it.
    app.update();
}

#[test]
fn scene_bvh_follows_the_app() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let moved = spawn_box(&mut app, Vec3::ZERO);
    spawn_box(&mut app, Vec3::new(2.0, 0.0, 0.0));
    let plane = app
        .world_mut()
        .resource_mut::<Assets<Mesh>>()
        .add(Plane3d::default().mesh().size(10.0, 10.0));
    let white = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    app.world_mut().spawn((
        Mesh3d(plane),
        MeshMaterial3d(white),
        Transform::from_xyz(0.0, -0.5, 0.0),
    ));

    // A static scene: one build over 100 frames, uploaded once.
    wait_for_builds(&mut app, 1);
    for _ in 0..100 {
        app.update();
    }
    let s = stats(&app);
    assert_eq!(s.bvh_builds, 1, "{s:?}");
    assert_eq!(s.triangles, 2 * 12 + 2);
    assert_eq!((s.meshes, s.materials), (3, 3));
    assert_eq!(gpu_scene(&app), (1, true, None));
    let scene = app.world().resource::<TracedGiScene>().clone();
    let bvh = scene.bvh.as_ref().unwrap();
    // The scene is traceable: a ray down through the first box hits its top at y = 0.5.
    let hit = bvh
        .closest_hit(&bevy_traced_gi::ray_query::Ray::new(
            Vec3::new(0.1, 5.0, 0.1),
            Vec3::NEG_Y,
        ))
        .unwrap();
    assert!((hit.t - 4.5).abs() < 1e-5);

    // Moving one entity: exactly one rebuild.
    app.world_mut()
        .entity_mut(moved)
        .get_mut::<Transform>()
        .unwrap()
        .translation
        .z = 3.0;
    wait_for_builds(&mut app, 2);
    for _ in 0..30 {
        app.update();
    }
    assert_eq!(stats(&app).bvh_builds, 2);
    assert_eq!(gpu_scene(&app).0, 2);
    let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
    assert!(
        bvh.closest_hit(&bevy_traced_gi::ray_query::Ray::new(
            Vec3::new(0.1, 5.0, 3.1),
            Vec3::NEG_Y
        ))
        .is_some_and(|h| (h.t - 4.5).abs() < 1e-5)
    );

    // Hiding an entity is a change too.
    app.world_mut().entity_mut(moved).insert(Visibility::Hidden);
    wait_for_builds(&mut app, 3);
    assert_eq!(stats(&app).triangles, 12 + 2);

    // Bad input: NaN and zero-area triangles are dropped and counted, a line mesh and a mesh
    // whose data went to the GPU are skipped whole; the app keeps running.
    let mut bad = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::all());
    bad.insert_attribute(
        Mesh::ATTRIBUTE_POSITION,
        vec![
            [0.0f32, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [f32::NAN, 0.0, 0.0],
        ],
    );
    bad.insert_indices(Indices::U16(vec![0, 1, 2, 0, 3, 1, 0, 0, 1, 1, 2, 3]));
    let lines = Mesh::new(PrimitiveTopology::LineList, RenderAssetUsages::all())
        .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, vec![[0.0f32; 3], [1.0, 1.0, 1.0]]);
    let mut gpu_only = Mesh::from(Cuboid::default());
    gpu_only.asset_usage = RenderAssetUsages::RENDER_WORLD;
    let world = app.world_mut();
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let (bad, lines, gpu_only) = (meshes.add(bad), meshes.add(lines), meshes.add(gpu_only));
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    // Let the GPU-only mesh reach the render world (its CPU data is dropped then).
    for _ in 0..3 {
        app.update();
    }
    for mesh in [bad, lines, gpu_only] {
        app.world_mut().spawn((
            Mesh3d(mesh),
            MeshMaterial3d(material.clone()),
            Transform::default(),
        ));
    }
    let before = stats(&app).bvh_builds;
    wait_for_builds(&mut app, before + 1);
    let s = stats(&app);
    assert_eq!(
        (s.dropped_non_finite, s.dropped_degenerate, s.skipped_meshes),
        (2, 1, 2),
        "{s:?}"
    );
    assert_eq!(s.triangles, 12 + 2 + 1);
    for _ in 0..10 {
        app.update();
    }
}

#[test]
fn a_scene_over_the_adapters_buffer_limit_turns_gi_off() {
    // An adapter that binds at most 1 MiB per storage buffer (enough for Bevy's own buffers here):
    // a 40,000-triangle mesh (1.44 MB of vertices) cannot be bound.
    let limits = WgpuLimits {
        max_storage_buffer_binding_size: 1 << 20,
        ..WgpuLimits::default()
    };
    let Some(mut app) = headless_app(Some(limits)) else {
        return;
    };
    let sphere = app
        .world_mut()
        .resource_mut::<Assets<Mesh>>()
        .add(Sphere::new(1.0).mesh().uv(200, 100));
    let material = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    app.world_mut().spawn((
        Mesh3d(sphere),
        MeshMaterial3d(material),
        Transform::default(),
    ));
    wait_for_builds(&mut app, 1);
    for _ in 0..5 {
        app.update();
    }
    let (uploads, bound, error) = gpu_scene(&app);
    assert_eq!((uploads, bound), (0, false));
    let error = error.expect("an error saying why GI is off");
    assert!(
        error.contains("triangle buffer") && error.contains("1048576"),
        "{error}"
    );
}

/// The plugin registers `shaders/scene/traversal.wgsl` with Bevy's shader composer: a compute shader that
/// imports it (the headless API's own entry points) compiles through Bevy's pipeline cache.
#[test]
fn bevy_composes_shaders_that_import_the_scene_module() {
    use bevy::render::render_resource::{
        BindGroupLayoutDescriptor, BindGroupLayoutEntries, CachedPipelineState,
        ComputePipelineDescriptor, PipelineCache, ShaderStages,
        binding_types::{storage_buffer_read_only_sized, storage_buffer_sized},
    };
    use bevy::shader::ShaderCacheError;
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let shader = app
        .world_mut()
        .resource_mut::<Assets<Shader>>()
        .add(Shader::from_wgsl(
            include_str!("../shaders/ray_query/gpu.wgsl"),
            "tests/ray_query.wgsl",
        ));
    let rays = BindGroupLayoutDescriptor::new(
        "rays",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                storage_buffer_read_only_sized(false, None),
                storage_buffer_sized(false, None),
            ),
        ),
    );
    let scene = app
        .sub_app(RenderApp)
        .world()
        .resource::<GpuScene>()
        .layout
        .clone();
    let id = app
        .sub_app(RenderApp)
        .world()
        .resource::<PipelineCache>()
        .queue_compute_pipeline(ComputePipelineDescriptor {
            label: Some("scene import probe".into()),
            layout: vec![rays, scene],
            shader,
            entry_point: Some("closest_hits".into()),
            ..default()
        });
    update_until(&mut app, 200, |app| {
        let cache = app.sub_app(RenderApp).world().resource::<PipelineCache>();
        match cache.get_compute_pipeline_state(id) {
            CachedPipelineState::Ok(_) => true,
            // The embedded module loads asynchronously; the cache retries when it arrives.
            CachedPipelineState::Err(ShaderCacheError::ShaderImportNotYetAvailable) => false,
            CachedPipelineState::Err(e) => panic!("Bevy could not compose the shader: {e}"),
            _ => false,
        }
    });
}

/// Bevy's own round primitives at a high resolution: their caps fan out from one rim vertex,
/// which obvhs alone built as a chain deeper than the traversal stack (a 4,096-segment `Circle`
/// was refused and GI kept no BVH). Each one glowing over a floor must light it through GI, and
/// the scene must keep rebuilding as it changes.
#[test]
fn bevy_circle_cylinder_and_cone_at_resolution_4096_get_gi() {
    use bevy::{camera::RenderTarget, light::GlobalAmbientLight};
    use bevy_traced_gi::{DebugView, TracedGi};
    let Some(mut app) = headless_app(None) else {
        return;
    };
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, UVec2::new(48, 32));
    let world = app.world_mut();
    let floor = world
        .resource_mut::<Assets<Mesh>>()
        .add(Plane3d::default().mesh().size(20.0, 20.0));
    let white = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    world.spawn((Mesh3d(floor), MeshMaterial3d(white)));
    world.spawn((
        linear_hdr_camera(),
        RenderTarget::Image(target.clone().into()),
        Transform::from_xyz(0.0, 4.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
        TracedGi {
            debug_view: DebugView::IndirectOnly,
            ..default()
        },
    ));
    let moved = spawn_box(&mut app, Vec3::new(-3.0, 0.5, -3.0));
    let glow = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            base_color: Color::BLACK,
            emissive: LinearRgba::rgb(5.0, 5.0, 5.0),
            ..default()
        });
    let circle: Mesh = Circle::new(0.5).mesh().resolution(4096).into();
    let cylinder: Mesh = Cylinder::new(0.3, 1.0).mesh().resolution(4096).into();
    let cone: Mesh = Cone::new(0.4, 1.0).mesh().resolution(4096).into();
    let primitives = [
        // The circle faces +Z: turned to face the floor.
        (
            "Circle",
            circle,
            Transform::from_xyz(0.0, 1.0, 0.0).looking_to(Vec3::Y, Vec3::Z),
        ),
        ("Cylinder", cylinder, Transform::from_xyz(0.0, 1.0, 0.0)),
        ("Cone", cone, Transform::from_xyz(0.0, 1.0, 0.0)),
    ];

    wait_for_builds(&mut app, 1);
    let base_triangles = stats(&app).triangles;
    let dark = capture(&mut app, &target).mean_luminance();
    let box_top = |app: &App, x: f32| {
        let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
        let ray = bevy_traced_gi::ray_query::Ray::new(Vec3::new(x + 0.1, 5.0, -2.9), Vec3::NEG_Y);
        bvh.closest_hit(&ray)
            .is_some_and(|h| (h.t - 4.0).abs() < 1e-4)
    };
    for (step, (name, mesh, transform)) in primitives.into_iter().enumerate() {
        let mesh = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
        let entity = app
            .world_mut()
            .spawn((Mesh3d(mesh), MeshMaterial3d(glow.clone()), transform))
            .id();
        update_until(&mut app, 500, |app| stats(app).triangles > base_triangles);
        app.update();
        let s = stats(&app);
        assert_eq!(s.last_error, None, "{name}");
        let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
        assert!(bvh.depth <= bevy_traced_gi::scene::bvh::MAX_DEPTH, "{name}");
        for _ in 0..5 {
            app.update();
        }
        let lit = capture(&mut app, &target);
        assert!(lit.all_finite(), "{name}");
        eprintln!(
            "{name} (4096): {} triangles in the scene, BVH depth {}, floor's indirect light {} (dark: {dark})",
            s.triangles,
            bvh.depth,
            lit.mean_luminance()
        );
        assert!(
            lit.mean_luminance() > 0.01 && lit.mean_luminance() > 100.0 * dark,
            "{name}: its light is not traced ({} vs {dark} without it)",
            lit.mean_luminance()
        );

        // The rest of the scene keeps updating: the moved box is where it went in a new BVH.
        let x = step as f32 * 2.0 - 2.0;
        app.world_mut()
            .entity_mut(moved)
            .get_mut::<Transform>()
            .unwrap()
            .translation
            .x = x;
        let builds = stats(&app).bvh_builds;
        update_until(&mut app, 500, |app| box_top(app, x));
        assert!(stats(&app).bvh_builds > builds, "{name}");
        assert_eq!(stats(&app).last_error, None, "{name}");
        app.world_mut().entity_mut(entity).despawn();
        update_until(&mut app, 500, |app| stats(app).triangles == base_triangles);
    }
}
