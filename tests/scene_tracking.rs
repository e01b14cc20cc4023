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
    // A move rebuilds the TLAS only: no BLAS is built or uploaded again.
    assert_eq!(stats(&app).blas_builds, 3, "two boxes and the plane");
    assert_eq!(gpu_scene(&app).0, 1);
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
        // A TLAS path and a BLAS path together within the traversal stack.
        assert!(
            bvh.depth() <= bevy_traced_gi::scene::bvh::TRAVERSAL_STACK_SIZE as u32,
            "{name}"
        );
        for _ in 0..5 {
            app.update();
        }
        let lit = capture(&mut app, &target);
        assert!(lit.all_finite(), "{name}");
        eprintln!(
            "{name} (4096): {} triangles in the scene, BVH depth {}, floor's indirect light {} (dark: {dark})",
            s.triangles,
            bvh.depth(),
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

/// What the render world has uploaded: (BLAS uploads, all bytes, BLAS bytes, generation bound).
fn uploads(app: &App) -> (u64, u64, u64, u64) {
    let gpu = app.sub_app(RenderApp).world().resource::<GpuScene>();
    (
        gpu.uploads,
        gpu.uploaded_bytes,
        gpu.uploaded_blas_bytes,
        gpu.generation,
    )
}

/// Two levels at work: in a scene of 100 meshes, moving one entity builds no BLAS and uploads
/// only the tables (TLAS, instances, materials: bytes counted exactly); editing one mesh asset
/// rebuilds exactly its BLAS, and 10 entities showing one mesh share one BLAS.
#[test]
fn moving_uploads_only_the_tables_and_an_edit_rebuilds_one_blas() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let world = app.world_mut();
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    let mut entities = Vec::new();
    let mut handles = Vec::new();
    for i in 0..100 {
        let mesh = world
            .resource_mut::<Assets<Mesh>>()
            .add(Sphere::new(0.3 + i as f32 * 0.001).mesh().uv(24, 12));
        handles.push(mesh.clone());
        let at = Vec3::new((i % 10) as f32, 0.0, (i / 10) as f32);
        entities.push(
            world
                .spawn((
                    Mesh3d(mesh),
                    MeshMaterial3d(material.clone()),
                    Transform::from_translation(at),
                ))
                .id(),
        );
    }
    // Ten more entities showing the first mesh.
    for i in 0..10 {
        world.spawn((
            Mesh3d(handles[0].clone()),
            MeshMaterial3d(material.clone()),
            Transform::from_xyz(i as f32, 3.0, 0.0),
        ));
    }
    wait_for_builds(&mut app, 1);
    for _ in 0..5 {
        app.update();
    }
    let s = stats(&app);
    assert_eq!(
        (s.meshes, s.blases, s.blas_builds),
        (110, 100, 100),
        "{s:?}"
    );
    assert_eq!(s.triangles, 110 * 24 * 12 * 2 - 110 * 2 * 24, "{s:?}");
    assert_eq!(s.stored_triangles * 110, s.triangles * 100);
    // GPU memory per stored triangle, instances and tables included: at most 112 bytes (96
    // before texture coordinates joined the shading data: 16 bytes more).
    let per_triangle = s.gpu_bytes as f64 / s.stored_triangles as f64;
    assert!(per_triangle <= 112.0, "{per_triangle} bytes per triangle");
    let (blas_uploads, bytes, blas_bytes, _) = uploads(&app);
    assert_eq!(blas_uploads, 1);
    let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
    // What a move writes: the tables and the TLAS's nodes.
    let table_bytes = bvh.gpu_bytes().tables + 32 * bvh.tlas.len() as u64;
    assert_eq!(
        blas_bytes,
        bvh.gpu_bytes().total() - table_bytes,
        "one BLAS upload"
    );
    eprintln!(
        "110 instances of 100 meshes: {blas_bytes} bytes of BLASes, {table_bytes} bytes of \
         tables and TLAS, {per_triangle:.1} bytes per stored triangle"
    );

    // Move one entity.
    let builds = s.bvh_builds;
    app.world_mut()
        .get_mut::<Transform>(entities[37])
        .unwrap()
        .translation
        .y = 2.0;
    app.update();
    let moved = stats(&app);
    assert_eq!(
        moved.bvh_builds,
        builds + 1,
        "the TLAS is rebuilt in the frame of the move"
    );
    assert_eq!(moved.blas_builds, 100, "no BLAS is built for a move");
    let (blas_uploads_after, bytes_after, blas_bytes_after, generation) = uploads(&app);
    assert_eq!(
        generation,
        app.world().resource::<TracedGiScene>().generation,
        "the frame of the move traces the moved scene"
    );
    assert_eq!(
        (blas_uploads_after, blas_bytes_after),
        (blas_uploads, blas_bytes)
    );
    assert_eq!(
        bytes_after - bytes,
        table_bytes,
        "only the tables are uploaded"
    );
    eprintln!(
        "moving one entity: TLAS built in {:.3} ms, {} bytes uploaded",
        moved.last_tlas_ms,
        bytes_after - bytes
    );

    // Hide the only entity showing mesh 37, then show it again: instances change, BLASes not.
    for visibility in [Visibility::Hidden, Visibility::Inherited] {
        app.world_mut().entity_mut(entities[37]).insert(visibility);
        app.update();
        app.update();
        assert_eq!(
            stats(&app).meshes,
            if visibility == Visibility::Hidden {
                109
            } else {
                110
            }
        );
        assert_eq!(stats(&app).blases, 100, "a hidden mesh keeps its BLAS");
        let (uploads_now, _, blas_bytes_now, _) = uploads(&app);
        assert_eq!((uploads_now, blas_bytes_now), (blas_uploads, blas_bytes));
    }

    // Edit one mesh asset: its BLAS alone is rebuilt and the BLASes uploaded once more.
    *app.world_mut()
        .resource_mut::<Assets<Mesh>>()
        .get_mut(&handles[5])
        .unwrap() = Sphere::new(0.35).mesh().uv(32, 16);
    update_until(&mut app, 500, |app| stats(app).blas_builds > 100);
    for _ in 0..10 {
        app.update();
    }
    let edited = stats(&app);
    assert_eq!(edited.blas_builds, 101, "{edited:?}");
    assert_eq!(edited.blases, 100);
    assert_eq!(uploads(&app).0, blas_uploads + 1);
}

/// GI traces a moved occluder in the frame after the move: an emissive panel lights the floor
/// under it until a slab is moved between them.
#[test]
fn gi_sees_a_moved_occluder_in_the_next_frame() {
    use bevy_traced_gi::{DebugView, FarFilter, TracedGi};
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let target = hdr_target(&mut app, UVec2::new(64, 48));
    let world = app.world_mut();
    let mut meshes = world.resource_mut::<Assets<Mesh>>();
    let floor = meshes.add(Plane3d::default().mesh().size(20.0, 20.0));
    let panel = meshes.add(Plane3d::new(Vec3::NEG_Y, Vec2::splat(0.5)).mesh());
    let slab = meshes.add(Cuboid::new(1.4, 0.05, 1.4));
    let mut materials = world.resource_mut::<Assets<StandardMaterial>>();
    let white = materials.add(StandardMaterial::default());
    let glow = materials.add(StandardMaterial {
        base_color: Color::BLACK,
        emissive: LinearRgba::rgb(20.0, 20.0, 20.0),
        ..default()
    });
    world.spawn((Mesh3d(floor), MeshMaterial3d(white.clone())));
    world.spawn((
        Mesh3d(panel),
        MeshMaterial3d(glow),
        Transform::from_xyz(0.0, 1.0, 0.0),
    ));
    let occluder = world
        .spawn((
            Mesh3d(slab),
            MeshMaterial3d(white),
            Transform::from_xyz(8.0, 0.5, 0.0),
        ))
        .id();
    let camera = spawn_gi_camera(
        world,
        &target,
        TracedGi {
            // No history: each frame shows what it traced.
            filter: FarFilter::None,
            debug_view: DebugView::RawFarIrradiance,
            ..default()
        },
        Transform::from_xyz(0.0, 1.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    );
    wait_for_builds(&mut app, 1);
    for _ in 0..5 {
        app.update();
    }
    let pixel = viewport_pixel(&mut app, camera, Vec3::new(0.0, 0.0, 0.2)).unwrap();
    let floor_light = |app: &mut App| {
        let c = capture(app, &target);
        let [r, g, b] = c.mean_rgb(pixel.x, pixel.y, 2);
        (r + g + b) / 3.0
    };
    let lit = floor_light(&mut app);
    app.world_mut()
        .get_mut::<Transform>(occluder)
        .unwrap()
        .translation = Vec3::new(0.0, 0.5, 0.0);
    app.update();
    assert_eq!(
        uploads(&app).3,
        app.world().resource::<TracedGiScene>().generation,
        "the frame after the move traces the moved scene"
    );
    let shadowed = floor_light(&mut app);
    eprintln!("floor under the panel: {lit} lit, {shadowed} with the slab moved between");
    assert!(lit > 0.05, "{lit}");
    assert!(shadowed < 0.1 * lit, "{shadowed} vs {lit}");
}

/// A mesh of parallel slivers (the sliver box: three groups of diagonal strips) in an app is
/// traced in oriented parts: one entity, four BLASes, placed by the entity's transform; moving
/// the entity moves every part with it in the next scene, and from inside no ray escapes.
#[test]
fn a_mesh_of_parallel_slivers_is_traced_in_parts_that_move_with_it() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    let tris = sliver_box(600);
    let mut mesh = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::all());
    mesh.insert_attribute(
        Mesh::ATTRIBUTE_POSITION,
        tris.iter()
            .flatten()
            .map(|v| v.to_array())
            .collect::<Vec<_>>(),
    );
    let world = app.world_mut();
    let mesh = world.resource_mut::<Assets<Mesh>>().add(mesh);
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    let entity = world
        .spawn((
            Mesh3d(mesh),
            MeshMaterial3d(material),
            Transform::from_xyz(5.0, 0.0, 0.0).with_rotation(Quat::from_rotation_y(0.3)),
        ))
        .id();
    wait_for_builds(&mut app, 1);
    let s = stats(&app);
    assert_eq!(s.last_error, None);
    assert_eq!((s.meshes, s.blases), (1, 4), "{s:?}");
    assert_eq!(s.triangles, tris.len());
    let escapes = |app: &App, centre: Vec3| {
        let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
        assert_eq!(bvh.instances.len(), 4);
        rays_from(centre + Vec3::new(0.1, 0.2, -0.3), 20_000, 3)
            .iter()
            .filter(|r| {
                // The box is 2 wide: a hit further than 2√3 is not the box around the origin.
                bvh.closest_hit(r).is_none_or(|h| h.t > 3.5)
            })
            .count()
    };
    assert_eq!(escapes(&app, Vec3::new(5.0, 0.0, 0.0)), 0);
    app.world_mut()
        .entity_mut(entity)
        .get_mut::<Transform>()
        .unwrap()
        .translation = Vec3::new(-5.0, 1.0, 0.0);
    let builds = stats(&app).blas_builds;
    app.update();
    app.update();
    assert_eq!(stats(&app).blas_builds, builds, "a move builds no BLAS");
    assert_eq!(escapes(&app, Vec3::new(-5.0, 1.0, 0.0)), 0);
    assert!(
        escapes(&app, Vec3::new(5.0, 0.0, 0.0)) > 19_000,
        "the old place is empty"
    );
}
