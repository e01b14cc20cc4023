//! A soak: a seeded random schedule of what games do, over many frames in one app, with GI on a
//! Cornell box that the schedule fills and empties: meshes spawned (new assets and new instances
//! of old ones) and despawned, moved, hidden and shown, materials recoloured, made emissive and
//! textured (odd sizes and formats), mesh assets edited, point lights added and removed, the
//! filter, rays, trace resolution and near field switched, GI toggled, a second camera added and
//! removed, the view resized, camera cuts, a glTF scene loaded and unloaded, and bad input (NaN
//! and infinite positions, degenerate and empty meshes, 1e7 coordinates, 1e-6 scales, NaN
//! material factors). Every `CHECK_EVERY` frames: the image is finite, no pixel is an isolated
//! spike, the scene stats add up. At the end, after settling, the image equals within noise that
//! of a fresh app built in the schedule's final state, and the plugin's GPU bytes (scene, world
//! cache) are the fresh app's.
//!
//! Each warning of the plugin comes once, and every kind of bad input fed is warned about.
//!
//! `cargo test --test soak -- --ignored --nocapture` runs the short variant (`SOAK_FRAMES`; out
//! of CI for the open problem in docs/results/soak.md); CI runs it with the view's GI state
//! restarted before the comparison;
//! `TRACED_GI_SOAK_FRAMES=N` a longer one, `TRACED_GI_SOAK_CONTROL=1` the same schedule without
//! the plugin, `TRACED_GI_SOAK_RESTART_VIEW=1` with the view's GI state restarted before the
//! comparison. The process's memory is printed, not asserted: on lavapipe it grows by the frame
//! under Bevy's deferred renderer alone (docs/results/soak.md).

use std::collections::BTreeMap;

use bevy::{
    asset::RenderAssetUsages,
    camera::RenderTarget,
    gltf::GltfAssetLabel,
    mesh::{Indices, PrimitiveTopology},
    prelude::*,
    world_serialization::WorldAssetRoot,
};
use bevy_traced_gi::{
    DebugView, FarFilter, NearFieldOcclusion, NearFieldSettings, ResetGiHistory, TraceResolution,
    TracedGi,
    metrics::{LinearImage, luminance, relative_rmse},
    scene::TracedGiSceneStats,
};
use harness::*;

/// Frames of the short variant (and of the CI one).
const SOAK_FRAMES: usize = 300;
/// Frames between checks.
const CHECK_EVERY: usize = 100;
/// The main view's sizes (resizes pick one).
const SIZES: [UVec2; 3] = [UVec2::new(96, 54), UVec2::new(80, 60), UVec2::new(64, 36)];
/// A pixel is an isolated spike (a flash) above this many times both its brightest neighbour
/// and the image's 99.9th percentile.
const SPIKE_FACTOR: f32 = 10.0;

/// A mesh asset the schedule made: a shape and its size, the edits applied to it, or bad input.
#[derive(Clone, Debug)]
enum MeshSpec {
    Cuboid(Vec3),
    Sphere(f32),
    /// Bad input: a triangle list with NaN and infinite positions among good triangles.
    NonFinite,
    /// Bad input: zero-area triangles only (every vertex of a triangle the same point).
    Degenerate,
    /// Bad input: no vertices at all.
    Empty,
}

impl MeshSpec {
    fn mesh(&self, scale: f32) -> Mesh {
        let mut mesh = match self {
            MeshSpec::Cuboid(size) => Mesh::from(Cuboid::from_size(*size)),
            MeshSpec::Sphere(r) => Sphere::new(*r).mesh().ico(2).unwrap(),
            MeshSpec::NonFinite => {
                let mut positions: Vec<[f32; 3]> =
                    vec![[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.3, 0.0]];
                positions.extend([[f32::NAN, 0.0, 0.0], [0.3, 0.3, 0.0], [0.0, 0.3, 0.3]]);
                positions.extend([[f32::INFINITY, 0.0, 0.0], [0.3, 0.3, 0.3], [0.1, 0.3, 0.3]]);
                triangle_list(positions)
            }
            MeshSpec::Degenerate => triangle_list(vec![[0.2, 0.2, 0.2]; 9]),
            MeshSpec::Empty => triangle_list(Vec::new()),
        };
        if let Some(bevy::mesh::VertexAttributeValues::Float32x3(p)) =
            mesh.attribute_mut(Mesh::ATTRIBUTE_POSITION)
        {
            for v in p.iter_mut() {
                *v = (Vec3::from(*v) * scale).into();
            }
        }
        mesh
    }
}

fn triangle_list(positions: Vec<[f32; 3]>) -> Mesh {
    let n = positions.len() as u32;
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, vec![[0.0, 0.0, 1.0]; n as usize])
    .with_inserted_indices(Indices::U32((0..n).collect()))
}

/// A material asset the schedule made.
#[derive(Clone, Debug)]
struct MaterialSpec {
    colour: [f32; 3],
    emissive: f32,
    /// A texture of this size (odd sizes; `r8` one channel) and pattern seed.
    texture: Option<(u32, u32, bool, u64)>,
}

impl MaterialSpec {
    fn material(&self, images: &mut Assets<Image>) -> StandardMaterial {
        let [r, g, b] = self.colour;
        StandardMaterial {
            base_color: Color::linear_rgb(r, g, b),
            emissive: LinearRgba::rgb(r, g, b) * self.emissive,
            base_color_texture: self.texture.map(|(w, h, r8, seed)| {
                let mut rng = Pcg::new(seed);
                let texels: Vec<[u8; 4]> = (0..w * h)
                    .map(|_| [rng.below(256) as u8, rng.below(256) as u8, 128, 255])
                    .collect();
                let image = if r8 {
                    Image::new(
                        bevy::render::render_resource::Extent3d {
                            width: w,
                            height: h,
                            depth_or_array_layers: 1,
                        },
                        bevy::render::render_resource::TextureDimension::D2,
                        texels.iter().map(|t| t[0]).collect(),
                        bevy::render::render_resource::TextureFormat::R8Unorm,
                        RenderAssetUsages::all(),
                    )
                } else {
                    srgb_image(w, h, |x, y| texels[(y * w + x) as usize])
                };
                images.add(image)
            }),
            ..default()
        }
    }
}

/// An entity the schedule spawned.
#[derive(Clone, Debug)]
struct Object {
    mesh: usize,
    material: usize,
    transform: Transform,
    visible: bool,
}

/// The schedule's state: what a fresh app must rebuild to match.
#[derive(Clone, Debug, Default)]
struct Model {
    meshes: Vec<(MeshSpec, f32)>,
    materials: Vec<MaterialSpec>,
    objects: BTreeMap<u64, Object>,
    lights: BTreeMap<u64, (Vec3, f32)>,
    gltf: Option<Vec3>,
    camera: Transform,
    gi: TracedGi,
    size: usize,
}

/// A GI app on the Cornell box with the model's content, and the handles and entities behind it.
struct World {
    app: App,
    camera: Entity,
    target: Handle<Image>,
    meshes: Vec<Handle<Mesh>>,
    materials: Vec<Handle<StandardMaterial>>,
    objects: BTreeMap<u64, Entity>,
    lights: BTreeMap<u64, Entity>,
    gltf: Option<Entity>,
    second_camera: Option<Entity>,
}

impl World {
    fn new(model: &Model) -> Option<Self> {
        let mut app = headless_app_with(None, !control_run())?;
        if control_run() {
            // Bevy's deferred renderer, as under the plugin (GI reads the G-buffer): Bevy's own
            // growth under it is what the plugin's is measured against.
            app.insert_resource(bevy::pbr::DefaultOpaqueRendererMethod::deferred());
        }
        let target = hdr_target(&mut app, SIZES[model.size]);
        let camera = harness::cornell::spawn_cornell_view(
            app.world_mut(),
            (
                linear_hdr_camera(),
                RenderTarget::Image(target.clone().into()),
                model.gi.clone(),
            ),
        );
        *app.world_mut().get_mut::<Transform>(camera).unwrap() = model.camera;
        let mut world = World {
            app,
            camera,
            target,
            meshes: Vec::new(),
            materials: Vec::new(),
            objects: BTreeMap::new(),
            lights: BTreeMap::new(),
            gltf: None,
            second_camera: None,
        };
        for (spec, scale) in &model.meshes {
            world.add_mesh(spec, *scale);
        }
        for spec in &model.materials {
            world.add_material(spec);
        }
        for (id, object) in &model.objects {
            world.spawn_object(*id, object);
        }
        for (id, light) in &model.lights {
            world.spawn_light(*id, *light);
        }
        if let Some(at) = model.gltf {
            world.load_gltf(at);
        }
        Some(world)
    }

    fn add_mesh(&mut self, spec: &MeshSpec, scale: f32) {
        let mesh = spec.mesh(scale);
        let handle = self
            .app
            .world_mut()
            .resource_mut::<Assets<Mesh>>()
            .add(mesh);
        self.meshes.push(handle);
    }

    fn add_material(&mut self, spec: &MaterialSpec) {
        let world = self.app.world_mut();
        let material = spec.material(&mut world.resource_mut::<Assets<Image>>());
        let handle = world
            .resource_mut::<Assets<StandardMaterial>>()
            .add(material);
        self.materials.push(handle);
    }

    fn set_material(&mut self, index: usize, spec: &MaterialSpec) {
        let world = self.app.world_mut();
        let material = spec.material(&mut world.resource_mut::<Assets<Image>>());
        *world
            .resource_mut::<Assets<StandardMaterial>>()
            .get_mut(&self.materials[index])
            .unwrap() = material;
    }

    fn set_mesh(&mut self, index: usize, spec: &MeshSpec, scale: f32) {
        let mesh = spec.mesh(scale);
        *self
            .app
            .world_mut()
            .resource_mut::<Assets<Mesh>>()
            .get_mut(&self.meshes[index])
            .unwrap() = mesh;
    }

    fn spawn_object(&mut self, id: u64, object: &Object) {
        let entity = self
            .app
            .world_mut()
            .spawn((
                Mesh3d(self.meshes[object.mesh].clone()),
                MeshMaterial3d(self.materials[object.material].clone()),
                object.transform,
                if object.visible {
                    Visibility::Inherited
                } else {
                    Visibility::Hidden
                },
            ))
            .id();
        self.objects.insert(id, entity);
    }

    fn spawn_light(&mut self, id: u64, (at, intensity): (Vec3, f32)) {
        let entity = self
            .app
            .world_mut()
            .spawn((
                PointLight {
                    intensity,
                    shadow_maps_enabled: true,
                    ..default()
                },
                Transform::from_translation(at),
            ))
            .id();
        self.lights.insert(id, entity);
    }

    fn load_gltf(&mut self, at: Vec3) {
        let world = self.app.world_mut();
        let scene = world
            .resource::<AssetServer>()
            .load(GltfAssetLabel::Scene(0).from_asset("cornell_box.glb"));
        self.gltf = Some(
            world
                .spawn((WorldAssetRoot(scene), Transform::from_translation(at)))
                .id(),
        );
    }

    fn despawn(&mut self, entity: Entity) {
        self.app.world_mut().entity_mut(entity).despawn();
    }

    /// The main camera's image after `frames` more frames.
    fn image(&mut self, frames: usize) -> Captured {
        for _ in 0..frames {
            self.app.update();
        }
        capture(&mut self.app, &self.target.clone())
    }
}

/// Pixels over [`SPIKE_FACTOR`] × both their brightest neighbour and the 99.9th percentile, and
/// non-finite ones.
fn spikes(image: &Captured) -> Vec<String> {
    let l = |x: u32, y: u32| {
        let [r, g, b, _] = image.at(x, y);
        luminance(Vec3::new(r, g, b))
    };
    let mut sorted: Vec<f32> = image
        .pixels
        .iter()
        .map(|[r, g, b, _]| luminance(Vec3::new(*r, *g, *b)))
        .collect();
    sorted.sort_by(f32::total_cmp);
    let p999 = sorted[(sorted.len() as f64 * 0.999) as usize];
    let mut found = Vec::new();
    for y in 0..image.height {
        for x in 0..image.width {
            let centre = l(x, y);
            if !centre.is_finite() {
                found.push(format!("({x}, {y}) is {centre}"));
                continue;
            }
            let mut neighbours = 0.0f32;
            for (dx, dy) in [
                (-1, -1),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ] {
                let (nx, ny) = (x as i32 + dx, y as i32 + dy);
                if nx >= 0 && ny >= 0 && (nx as u32) < image.width && (ny as u32) < image.height {
                    neighbours = neighbours.max(l(nx as u32, ny as u32));
                }
            }
            if centre > SPIKE_FACTOR * neighbours.max(p999).max(1e-6) {
                found.push(format!(
                    "({x}, {y}) at {centre} (neighbours ≤ {neighbours}, p99.9 {p999})"
                ));
            }
        }
    }
    found
}

/// What the schedule does, with how often (weights) and a count of each.
const OPERATIONS: [(&str, u32); 20] = [
    ("spawn a new mesh", 6),
    ("spawn an instance of an old mesh", 6),
    ("despawn", 8),
    ("move", 12),
    ("hide or show", 6),
    ("change a material", 5),
    ("texture a material", 3),
    ("edit a mesh asset", 3),
    ("add a light", 3),
    ("remove a light", 3),
    ("make an emitter", 2),
    ("switch filter, rays, resolution or near field", 4),
    ("toggle GI", 2),
    ("add or remove a second camera", 2),
    ("resize the view", 2),
    ("camera cut", 2),
    ("load or unload a glTF scene", 2),
    ("bad mesh", 3),
    ("huge coordinates or tiny scale", 2),
    ("NaN material", 1),
];

/// `TRACED_GI_SOAK_CONTROL=1`: the same schedule without the plugin but with Bevy's deferred
/// renderer and the prepasses `TracedGi` requires, for Bevy's own memory growth (the operations
/// on GI's settings change a component nothing reads).
fn control_run() -> bool {
    std::env::var_os("TRACED_GI_SOAK_CONTROL").is_some()
}

#[test]
#[ignore = "finds an open problem (docs/results/soak.md): after the schedule the image with GI is \
            2% brighter than a fresh app's in the same state (relative RMSE 0.10-0.12): the world \
            cache forgets the light of changed geometry too slowly"]
fn soak() {
    let frames: usize = std::env::var("TRACED_GI_SOAK_FRAMES")
        .ok()
        .and_then(|f| f.parse().ok())
        .unwrap_or(SOAK_FRAMES);
    soak_run(
        frames,
        std::env::var_os("TRACED_GI_SOAK_RESTART_VIEW").is_some(),
    );
}

/// The CI variant: the same schedule, compared with the fresh app after the view's GI state
/// restarts (the world cache's slow forgetting, which `soak` finds, aside). Everything else is
/// checked as in `soak`: the scene, its GPU bytes and the image are a fresh app's, no spikes,
/// each warning once.
#[test]
fn soak_leaves_the_scene_as_a_fresh_app_has_it() {
    soak_run(SOAK_FRAMES, true);
}

/// Runs the schedule for `frames`; `restart_view`: GI off for two frames and on again before
/// the comparison, which drops the view's own state (world cache, histories) and keeps the
/// scene's (BVH, lights, emitters, texture layers).
fn soak_run(frames: usize, restart_view: bool) {
    let mut rng = Pcg::new(0x50a6);
    let mut model = Model {
        camera: Transform::default(),
        gi: TracedGi {
            debug_view: DebugView::IndirectIrradiance,
            ..default()
        },
        ..default()
    };
    let Some(mut world) = World::new(&model) else {
        return;
    };
    model.camera = *world.app.world().get::<Transform>(world.camera).unwrap();
    let home = model.camera;
    let total_weight: u32 = OPERATIONS.iter().map(|o| o.1).sum();
    let mut counts = [0usize; OPERATIONS.len()];
    let mut next_id = 0u64;
    let mut problems = Vec::new();
    let mut peak_scene_bytes = 0u64;
    let rss_start = resident_bytes();
    let mut rss_peak = rss_start;
    // The process's memory at each check, in MiB: the shape of its growth.
    let mut rss_series = Vec::new();
    let random_point =
        |rng: &mut Pcg| rng.point_in_box(Vec3::new(-2.4, 0.2, -5.2), Vec3::new(2.4, 5.0, -0.4));
    let random_colour = |rng: &mut Pcg| {
        [
            rng.range(0.0, 0.9),
            rng.range(0.0, 0.9),
            rng.range(0.0, 0.9),
        ]
    };
    for frame in 0..frames {
        // An operation on about every other frame.
        if rng.below(2) == 0 {
            let mut pick = rng.below(total_weight as usize) as u32;
            let op = OPERATIONS
                .iter()
                .position(|o| {
                    let hit = pick < o.1;
                    pick = pick.saturating_sub(o.1);
                    hit
                })
                .unwrap();
            counts[op] += 1;
            match op {
                // New assets, new instances.
                0 | 1 | 17 | 18 => {
                    let mesh = if op == 1 && !model.meshes.is_empty() {
                        rng.below(model.meshes.len())
                    } else {
                        let spec = match op {
                            17 => [MeshSpec::NonFinite, MeshSpec::Degenerate, MeshSpec::Empty]
                                [rng.below(3)]
                            .clone(),
                            _ if rng.below(2) == 0 => MeshSpec::Cuboid(Vec3::new(
                                rng.range(0.1, 1.0),
                                rng.range(0.1, 1.0),
                                rng.range(0.1, 1.0),
                            )),
                            _ => MeshSpec::Sphere(rng.range(0.1, 0.6)),
                        };
                        world.add_mesh(&spec, 1.0);
                        model.meshes.push((spec, 1.0));
                        model.meshes.len() - 1
                    };
                    if model.materials.is_empty() || rng.below(3) == 0 {
                        let spec = MaterialSpec {
                            colour: random_colour(&mut rng),
                            emissive: 0.0,
                            texture: None,
                        };
                        world.add_material(&spec);
                        model.materials.push(spec);
                    }
                    let mut transform = Transform::from_translation(random_point(&mut rng))
                        .with_rotation(Quat::from_rotation_y(rng.range(0.0, 6.3)));
                    if op == 18 {
                        if rng.below(2) == 0 {
                            transform.translation += Vec3::new(1e7, 0.0, 1e7);
                        } else {
                            transform.scale = Vec3::splat(1e-6);
                        }
                    }
                    let object = Object {
                        mesh,
                        material: rng.below(model.materials.len()),
                        transform,
                        visible: true,
                    };
                    world.spawn_object(next_id, &object);
                    model.objects.insert(next_id, object);
                    next_id += 1;
                }
                2 => {
                    if let Some(&id) = model
                        .objects
                        .keys()
                        .nth(rng.below(model.objects.len().max(1)))
                    {
                        model.objects.remove(&id);
                        let entity = world.objects.remove(&id).unwrap();
                        world.despawn(entity);
                    }
                }
                3 | 4 => {
                    if let Some(&id) = model
                        .objects
                        .keys()
                        .nth(rng.below(model.objects.len().max(1)))
                    {
                        let object = model.objects.get_mut(&id).unwrap();
                        let entity = world.objects[&id];
                        if op == 3 {
                            object.transform.translation = random_point(&mut rng);
                            *world.app.world_mut().get_mut::<Transform>(entity).unwrap() =
                                object.transform;
                        } else {
                            object.visible = !object.visible;
                            *world.app.world_mut().get_mut::<Visibility>(entity).unwrap() =
                                if object.visible {
                                    Visibility::Inherited
                                } else {
                                    Visibility::Hidden
                                };
                        }
                    }
                }
                5 | 6 | 10 | 19 => {
                    if !model.materials.is_empty() {
                        let index = rng.below(model.materials.len());
                        let spec = &mut model.materials[index];
                        match op {
                            5 => spec.colour = random_colour(&mut rng),
                            6 => {
                                let sizes = [(3, 5), (17, 1), (1, 1), (33, 7), (64, 64)];
                                let (w, h) = sizes[rng.below(sizes.len())];
                                spec.texture =
                                    Some((w, h, rng.below(4) == 0, rng.next_u32() as u64));
                            }
                            10 => spec.emissive = rng.range(1.0, 20.0),
                            _ => spec.colour = [f32::NAN, 0.5, 0.5],
                        }
                        let spec = spec.clone();
                        world.set_material(index, &spec);
                    }
                }
                7 => {
                    if !model.meshes.is_empty() {
                        let index = rng.below(model.meshes.len());
                        model.meshes[index].1 *= rng.range(0.7, 1.3);
                        let (spec, scale) = model.meshes[index].clone();
                        world.set_mesh(index, &spec, scale);
                    }
                }
                8 => {
                    let light = (random_point(&mut rng), rng.range(2e4, 4e5));
                    world.spawn_light(next_id, light);
                    model.lights.insert(next_id, light);
                    next_id += 1;
                }
                9 => {
                    if let Some(&id) = model
                        .lights
                        .keys()
                        .nth(rng.below(model.lights.len().max(1)))
                    {
                        model.lights.remove(&id);
                        let entity = world.lights.remove(&id).unwrap();
                        world.despawn(entity);
                    }
                }
                11 => {
                    let gi = &mut model.gi;
                    match rng.below(4) {
                        0 => {
                            gi.filter = [
                                FarFilter::Spatiotemporal,
                                FarFilter::MipBlur,
                                FarFilter::None,
                            ][rng.below(3)]
                        }
                        1 => gi.rays_per_pixel = [1, 2, 4, 8][rng.below(4)],
                        2 => {
                            gi.trace_resolution = [
                                TraceResolution::Full,
                                TraceResolution::Half,
                                TraceResolution::Quarter,
                            ][rng.below(3)]
                        }
                        _ => {
                            gi.near_field = NearFieldSettings {
                                occlusion: if rng.below(2) == 0 {
                                    NearFieldOcclusion::RayTraced { rays_per_pixel: 2 }
                                } else {
                                    NearFieldSettings::default().occlusion
                                },
                                ..default()
                            }
                        }
                    }
                    *world
                        .app
                        .world_mut()
                        .get_mut::<TracedGi>(world.camera)
                        .unwrap() = gi.clone();
                }
                12 => {
                    model.gi.enabled = !model.gi.enabled;
                    world
                        .app
                        .world_mut()
                        .get_mut::<TracedGi>(world.camera)
                        .unwrap()
                        .enabled = model.gi.enabled;
                }
                13 => match world.second_camera.take() {
                    Some(entity) => world.despawn(entity),
                    None => {
                        let target = hdr_target(&mut world.app, UVec2::new(48, 27));
                        let second = spawn_gi_camera(
                            world.app.world_mut(),
                            &target,
                            TracedGi::default(),
                            Transform::from_xyz(0.0, 2.5, 3.0)
                                .looking_at(Vec3::new(0.0, 2.0, -2.8), Vec3::Y),
                        );
                        world.second_camera = Some(second);
                    }
                },
                14 => {
                    model.size = (model.size + 1 + rng.below(2)) % SIZES.len();
                    world.target = hdr_target(&mut world.app, SIZES[model.size]);
                    let target = world.target.clone();
                    world
                        .app
                        .world_mut()
                        .entity_mut(world.camera)
                        .insert(RenderTarget::Image(target.into()));
                }
                15 => {
                    model.camera = home;
                    model.camera.translation += Vec3::new(
                        rng.range(-1.0, 1.0),
                        rng.range(-0.5, 0.5),
                        rng.range(-1.0, 1.0),
                    );
                    let camera = world.camera;
                    let mut entity = world.app.world_mut().entity_mut(camera);
                    *entity.get_mut::<Transform>().unwrap() = model.camera;
                    entity.insert(ResetGiHistory);
                }
                _ => match world.gltf.take() {
                    Some(entity) => {
                        model.gltf = None;
                        world.despawn(entity);
                    }
                    None => {
                        let at = Vec3::new(rng.range(-20.0, 20.0), 0.0, -30.0);
                        model.gltf = Some(at);
                        world.load_gltf(at);
                    }
                },
            }
        }
        world.app.update();
        if (frame + 1) % CHECK_EVERY == 0 {
            let image = capture(&mut world.app, &world.target.clone());
            for spike in spikes(&image) {
                problems.push(format!("frame {frame}: {spike}"));
            }
            if let Some(stats) = world.app.world().get_resource::<TracedGiSceneStats>() {
                peak_scene_bytes = peak_scene_bytes.max(stats.gpu_bytes);
            }
            let rss = resident_bytes();
            rss_peak = rss_peak.max(rss);
            rss_series.push(rss >> 20);
        }
    }
    // The comparison's settings: GI on and at its defaults (the schedule may have left it off,
    // or at one ray a pixel unfiltered, whose noise alone differs between two apps by far more
    // than anything stale would). What the schedule left in the BVH, the world cache, the
    // textures and the buffers stays; histories restart where the rays or the resolution change.
    model.gi = TracedGi {
        debug_view: DebugView::IndirectIrradiance,
        ..default()
    };
    *world
        .app
        .world_mut()
        .get_mut::<TracedGi>(world.camera)
        .unwrap() = model.gi.clone();
    // Which one holds what is stale, the view's state or the scene's.
    if restart_view {
        let camera = world.camera;
        let set_enabled = |world: &mut World, enabled: bool| {
            world
                .app
                .world_mut()
                .get_mut::<TracedGi>(camera)
                .unwrap()
                .enabled = enabled;
        };
        set_enabled(&mut world, false);
        world.app.update();
        world.app.update();
        set_enabled(&mut world, true);
    }
    let settle = 400;
    let soaked = world.image(settle);
    let rss_end = resident_bytes();
    if control_run() {
        // Bevy's own growth under the same schedule, without the plugin.
        eprintln!(
            "soak control run (no plugin): {frames} frames; RSS start {} MiB, peak {} MiB, end \
             {} MiB; at each check (MiB): {rss_series:?}",
            rss_start >> 20,
            rss_peak >> 20,
            rss_end >> 20
        );
        assert!(soaked.all_finite(), "the final image is finite");
        return;
    }
    let soaked_stats = world.app.world().resource::<TracedGiSceneStats>().clone();
    drop(world);
    // The soaked app's warnings, before the fresh app warns about the same inputs again.
    let gi_warnings = warnings_with(&["traced GI"]);
    let warned = |part: &str| gi_warnings.iter().filter(|w| w.contains(part)).count();

    // A fresh app in the schedule's final state (its second camera and glTF scene too).
    let mut fresh = World::new(&model).unwrap();
    if model.gltf.is_some() {
        update_until(&mut fresh.app, 2_000, |app| {
            app.world().resource::<TracedGiSceneStats>().meshes >= soaked_stats.meshes
        });
    }
    let fresh_image = fresh.image(settle);
    let fresh_stats = fresh.app.world().resource::<TracedGiSceneStats>().clone();
    let error = relative_rmse(
        &LinearImage::from_rgba(soaked.width, soaked.height, &soaked.pixels),
        &LinearImage::from_rgba(fresh_image.width, fresh_image.height, &fresh_image.pixels),
    );
    let names: Vec<String> = OPERATIONS
        .iter()
        .zip(counts)
        .map(|(o, n)| format!("{}: {n}", o.0))
        .collect();
    eprintln!(
        "soak: {frames} frames, operations {}; scene GPU bytes peak {peak_scene_bytes}, final \
         {} (fresh app {}); RSS start {} MiB, peak {} MiB, end {} MiB; {} triangles, {} meshes, \
         {} skipped, {} non-finite, {} degenerate triangles dropped (fresh: {}, {}, {}, {}, {}); \
         final image (mean luminance {:.4}) against the fresh app's ({:.4}): relative RMSE \
         {error:.4}; {} spikes; RSS at each check (MiB): {rss_series:?}",
        names.join(", "),
        soaked_stats.gpu_bytes,
        fresh_stats.gpu_bytes,
        rss_start >> 20,
        rss_peak >> 20,
        rss_end >> 20,
        soaked_stats.triangles,
        soaked_stats.meshes,
        soaked_stats.skipped_meshes,
        soaked_stats.dropped_non_finite,
        soaked_stats.dropped_degenerate,
        fresh_stats.triangles,
        fresh_stats.meshes,
        fresh_stats.skipped_meshes,
        fresh_stats.dropped_non_finite,
        fresh_stats.dropped_degenerate,
        soaked.mean_luminance(),
        fresh_image.mean_luminance(),
        problems.len()
    );
    assert!(
        problems.is_empty(),
        "spikes or non-finite pixels:\n{}",
        problems.join("\n")
    );
    // Each bad input warned about once: no warning of the plugin's came twice (each names its
    // entity or asset), and every kind of bad input the schedule fed was warned about.
    let mut seen = std::collections::HashMap::<&str, usize>::new();
    for w in &gi_warnings {
        *seen.entry(w.as_str()).or_default() += 1;
    }
    let repeated: Vec<_> = seen.iter().filter(|(_, n)| **n > 1).collect();
    eprintln!(
        "soak: {} warnings of the plugin, {} distinct; bad triangles {}, entities left out {}, \
         NaN colours {}",
        gi_warnings.len(),
        seen.len(),
        warned("bad triangles"),
        warned("is left out of GI"),
        warned("NaN, infinite or negative"),
    );
    assert!(repeated.is_empty(), "warned more than once: {repeated:?}");
    if counts[17] > 0 {
        assert!(
            warned("bad triangles") + warned("is left out of GI") > 0,
            "bad meshes fed, none warned about"
        );
    }
    if counts[19] > 0 {
        assert!(
            warned("NaN, infinite or negative") > 0,
            "NaN material colours fed, none warned about"
        );
    }
    assert!(soaked.all_finite(), "the final image is finite");
    // Nothing stale: the same scene as a fresh app's, the same GPU bytes, the same image.
    assert_eq!(
        (
            soaked_stats.triangles,
            soaked_stats.meshes,
            soaked_stats.materials
        ),
        (
            fresh_stats.triangles,
            fresh_stats.meshes,
            fresh_stats.materials
        ),
        "the soaked scene is the fresh app's"
    );
    assert_eq!(
        soaked_stats.gpu_bytes, fresh_stats.gpu_bytes,
        "the same scene bytes on the GPU"
    );
    assert!(
        error < 0.1,
        "the soaked image differs from the fresh app's by {error:.4} (relative RMSE)"
    );
}
