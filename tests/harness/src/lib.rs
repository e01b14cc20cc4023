//! The one harness the tests, benchmarks and examples share (a dev-only crate, never a
//! dependency of the library): procedural meshes and random rays, a GPU or a headless Bevy app
//! that skips locally and fails under CI without an adapter, screenshots read back as linear
//! pixels, the Cornell box and other test scenes, and the examples' flags and app.

pub mod cornell;
pub mod example;
pub mod feature_scene;
// GPU/CPU parity needs the headless ray-query API (native only).
#[cfg(not(target_arch = "wasm32"))]
pub mod parity;
pub mod skinned;

use bevy::math::{Vec2, Vec3};
#[cfg(not(target_arch = "wasm32"))]
use bevy_traced_gi::ray_query::GpuRayQuery;
use bevy_traced_gi::ray_query::Ray;

/// A small, fast, seedable generator (PCG32): tests must be reproducible without extra crates.
pub struct Pcg(u64);

impl Pcg {
    pub fn new(seed: u64) -> Self {
        let mut p = Pcg(seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407));
        p.next_u32();
        p
    }
    pub fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }
    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 / (1u32 << 24) as f32
    }
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u32() as u64 * n as u64) >> 32) as usize
    }
    /// Uniform on the unit sphere.
    pub fn unit_vector(&mut self) -> Vec3 {
        let z = self.range(-1.0, 1.0);
        let a = self.range(0.0, std::f32::consts::TAU);
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * a.cos(), r * a.sin(), z)
    }
    pub fn point_in_box(&mut self, min: Vec3, max: Vec3) -> Vec3 {
        Vec3::new(
            self.range(min.x, max.x),
            self.range(min.y, max.y),
            self.range(min.z, max.z),
        )
    }
    /// A direction along one or two axes, with +0.0 and -0.0 in the other components.
    pub fn axis_direction(&mut self) -> Vec3 {
        let mut d = [0.0f32; 3];
        for c in d.iter_mut() {
            if self.f32() < 0.5 {
                *c = -*c; // -0.0
            }
        }
        let axis = self.below(3);
        d[axis] = if self.f32() < 0.5 { 1.0 } else { -1.0 };
        if self.f32() < 0.3 {
            let other = (axis + 1 + self.below(2)) % 3;
            d[other] = if self.f32() < 0.5 { 0.5 } else { -0.5 };
        }
        Vec3::from(d)
    }
}

/// A closed sphere of radius 1 made by projecting a subdivided cube: `6 · 2 · n²` triangles.
/// Every vertex is computed from integer grid coordinates by one function, so vertices shared
/// along the cube's seams are bit-identical and the mesh is closed in floating point too.
pub fn cube_sphere(n: u32) -> Vec<[Vec3; 3]> {
    let vertex = |i: i32, j: i32, k: i32| {
        let n = n as f32;
        Vec3::new(
            2.0 * i as f32 / n - 1.0,
            2.0 * j as f32 / n - 1.0,
            2.0 * k as f32 / n - 1.0,
        )
        .normalize()
    };
    let n = n as i32;
    let mut tris = Vec::with_capacity((12 * n * n) as usize);
    // Each face: the fixed axis, its value (0 or n), and whether to flip winding (outward normals).
    for axis in 0..3 {
        for side in [0, n] {
            for a in 0..n {
                for b in 0..n {
                    let p = |da: i32, db: i32| {
                        let mut c = [0; 3];
                        c[axis] = side;
                        c[(axis + 1) % 3] = a + da;
                        c[(axis + 2) % 3] = b + db;
                        vertex(c[0], c[1], c[2])
                    };
                    let (p00, p10, p11, p01) = (p(0, 0), p(1, 0), p(1, 1), p(0, 1));
                    if side == n {
                        tris.push([p00, p10, p11]);
                        tris.push([p00, p11, p01]);
                    } else {
                        tris.push([p00, p11, p10]);
                        tris.push([p00, p01, p11]);
                    }
                }
            }
        }
    }
    tris
}

/// A bumpy height field over [-1, 1]² (y up): `2 · n²` triangles, with shared vertices.
pub fn terrain(n: u32, seed: u64) -> Vec<[Vec3; 3]> {
    let mut rng = Pcg::new(seed);
    let phases: Vec<f32> = (0..8)
        .map(|_| rng.range(0.0, std::f32::consts::TAU))
        .collect();
    let height = |x: f32, z: f32| {
        let mut h = 0.0;
        for (o, p) in phases.iter().enumerate() {
            let f = 1.5 * (o + 1) as f32;
            h += 0.15 / (o + 1) as f32 * ((f * x + p).sin() * (f * 1.3 * z - p).cos());
        }
        h
    };
    let vertex = |i: u32, j: u32| {
        let x = 2.0 * i as f32 / n as f32 - 1.0;
        let z = 2.0 * j as f32 / n as f32 - 1.0;
        Vec3::new(x, height(x, z), z)
    };
    let mut tris = Vec::with_capacity((2 * n * n) as usize);
    for i in 0..n {
        for j in 0..n {
            let (a, b, c, d) = (
                vertex(i, j),
                vertex(i + 1, j),
                vertex(i + 1, j + 1),
                vertex(i, j + 1),
            );
            tris.push([a, c, b]);
            tris.push([a, d, c]);
        }
    }
    tris
}

/// A closed box [-1, 1]³ whose faces are cut along their anti-diagonals into `k` strips each
/// way: `6 · (4k − 2)` long thin triangles lying diagonally to the axes, whose boxes overlap
/// almost entirely (the hard case for a BVH). Every face edge has the same `k + 1` vertices,
/// computed from integer coordinates, so the box is closed in floating point.
pub fn sliver_box(k: u32) -> Vec<[Vec3; 3]> {
    let ki = k as i32;
    let vertex = |c: [i32; 3]| Vec3::from(c.map(|c| 2.0 * c as f32 / k as f32 - 1.0));
    let mut tris = Vec::with_capacity(6 * (4 * k as usize));
    for axis in 0..3 {
        for side in [0, ki] {
            let p = |u: i32, v: i32| {
                let mut c = [0; 3];
                c[axis] = side;
                c[(axis + 1) % 3] = u;
                c[(axis + 2) % 3] = v;
                vertex(c)
            };
            for i in 0..ki {
                // Lower-left half: strip between the lines u + v = i and u + v = i + 1.
                let (b0, b1, l0, l1) = (p(i, 0), p(i + 1, 0), p(0, i), p(0, i + 1));
                tris.push([b0, b1, l1]);
                if i > 0 {
                    tris.push([b0, l1, l0]);
                }
                // Upper-right half: between u + v = k + i and u + v = k + i + 1.
                let (r0, r1, t0, t1) = (p(ki, i), p(ki, i + 1), p(i, ki), p(i + 1, ki));
                tris.push([r0, r1, t0]);
                if i + 1 < ki {
                    tris.push([r1, t1, t0]);
                }
            }
        }
    }
    tris
}

/// Two parallel layers of `n` long boards (4 × 0.02, side by side along x): a floor at y = 0
/// facing up and a ceiling at y = 2 facing down, as a room's planked floor and ceiling.
pub fn layered_boards(n: u32) -> Vec<[Vec3; 3]> {
    let mut tris = Vec::with_capacity(4 * n as usize);
    for i in 0..n {
        let x = i as f32 * 0.02;
        let corner = |dx: f32, z: f32| Vec3::new(x + dx, 0.0, z);
        let (a, b, c, d) = (
            corner(0.0, -2.0),
            corner(0.02, -2.0),
            corner(0.02, 2.0),
            corner(0.0, 2.0),
        );
        tris.extend([[a, b, c], [a, c, d]]);
        let up = Vec3::Y * 2.0;
        tris.extend([[a + up, c + up, b + up], [a + up, d + up, c + up]]);
    }
    tris
}

/// A flat disc of `n` triangles fanning out from its centre (radius 1, in the xz plane).
pub fn centre_fan(n: u32) -> Vec<[Vec3; 3]> {
    let rim = rim(n, 1.0);
    (0..n as usize)
        .map(|j| [Vec3::ZERO, rim[j], rim[(j + 1) % n as usize]])
        .collect()
}

/// A closed cone: `n` side triangles fanning out from the apex, and its base as a fan of
/// `n − 2` triangles from one rim vertex (as Bevy's `Circle`, `Cylinder` and `Cone` caps are).
/// Rim vertices are computed once, so the cone is closed in floating point.
pub fn fan_cone(n: u32) -> Vec<[Vec3; 3]> {
    let rim = rim(n, 1.0);
    let apex = Vec3::new(0.0, 1.0, 0.0);
    let n = n as usize;
    let mut tris: Vec<[Vec3; 3]> = (0..n).map(|j| [apex, rim[(j + 1) % n], rim[j]]).collect();
    tris.extend((1..n - 1).map(|j| [rim[0], rim[j], rim[j + 1]]));
    tris
}

fn rim(n: u32, radius: f32) -> Vec<Vec3> {
    (0..n)
        .map(|j| {
            let a = std::f32::consts::TAU * j as f32 / n as f32;
            Vec3::new(radius * a.cos(), 0.0, radius * a.sin())
        })
        .collect()
}

/// `copies` copies of `tris` scaled about the origin by `ratio^i`, `i = 0..copies`: a nested set.
pub fn nested(tris: &[[Vec3; 3]], copies: u32, ratio: f32) -> Vec<[Vec3; 3]> {
    (0..copies)
        .flat_map(|i| scaled(tris, ratio.powi(i as i32), Vec3::ZERO))
        .collect()
}

/// The triangles of a Bevy triangle-list mesh (e.g. one of its primitives' meshes).
pub fn mesh_triangles(mesh: &bevy::mesh::Mesh) -> Vec<[Vec3; 3]> {
    use bevy::mesh::{Mesh, VertexAttributeValues};
    let Some(VertexAttributeValues::Float32x3(positions)) =
        mesh.attribute(Mesh::ATTRIBUTE_POSITION)
    else {
        panic!("mesh without Float32x3 positions")
    };
    let indices: Vec<usize> = match mesh.indices() {
        Some(i) => i.iter().collect(),
        None => (0..positions.len()).collect(),
    };
    indices
        .chunks_exact(3)
        .map(|t| {
            t.iter()
                .map(|&i| Vec3::from(positions[i]))
                .collect::<Vec<_>>()
        })
        .map(|v| [v[0], v[1], v[2]])
        .collect()
}

/// Rays from `origin` in `count` random directions: from inside a closed mesh, none may escape.
pub fn rays_from(origin: Vec3, count: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Pcg::new(seed);
    (0..count)
        .map(|_| Ray::new(origin, rng.unit_vector()))
        .collect()
}

/// `count` rays: origins inside and around the bounding box of `tris`, random directions, and
/// one in ten along axes with ±0.0 components.
pub fn random_rays(tris: &[[Vec3; 3]], count: usize, seed: u64) -> Vec<Ray> {
    let (min, max) = bounds(tris);
    let extent = max - min;
    let mut rng = Pcg::new(seed);
    (0..count)
        .map(|i| {
            let origin = if i % 2 == 0 {
                rng.point_in_box(min, max)
            } else {
                rng.point_in_box(min - extent, max + extent)
            };
            let direction = if i % 10 == 0 {
                rng.axis_direction()
            } else {
                rng.unit_vector()
            };
            Ray::new(origin, direction)
        })
        .collect()
}

pub fn bounds(tris: &[[Vec3; 3]]) -> (Vec3, Vec3) {
    tris.iter().flatten().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    )
}

/// Transforms every vertex by `p · scale + offset`.
pub fn scaled(tris: &[[Vec3; 3]], scale: f32, offset: Vec3) -> Vec<[Vec3; 3]> {
    tris.iter().map(|t| t.map(|p| p * scale + offset)).collect()
}

/// The smallest barycentric coordinate of a hit: 0 on an edge.
pub fn edge_distance(b: Vec2) -> f32 {
    b.x.min(b.y).min(1.0 - b.x - b.y)
}

/// The GPU a benchmark measures, with its adapter printed first (or that there is none).
#[cfg(not(target_arch = "wasm32"))]
pub fn bench_gpu() -> Option<GpuRayQuery> {
    let gpu = GpuRayQuery::new().ok();
    match &gpu {
        Some(g) => println!(
            "adapter: {} ({:?}, {})",
            g.adapter_info().name,
            g.adapter_info().backend,
            g.adapter_info().driver_info
        ),
        None => println!("adapter: none (GPU columns empty)"),
    }
    gpu
}

/// A GPU for ray queries. Under CI (`CI=true`) a missing adapter fails the test; locally the
/// test is skipped with a note on installing lavapipe.
#[cfg(not(target_arch = "wasm32"))]
pub fn gpu() -> Option<GpuRayQuery> {
    match GpuRayQuery::new() {
        Ok(g) => {
            eprintln!(
                "adapter: {} ({:?})",
                g.adapter_info().name,
                g.adapter_info().backend
            );
            Some(g)
        }
        Err(e) if std::env::var("CI").as_deref() == Ok("true") => {
            panic!("CI=true but no GPU adapter: {e}")
        }
        Err(e) => {
            eprintln!(
                "SKIPPED: {e}. Install lavapipe (apt-get install mesa-vulkan-drivers) to run GPU tests."
            );
            None
        }
    }
}

/// A Bevy app that renders without a window (lavapipe in CI), with `TracedGiPlugin`.
/// `limits` constrains the device, to play a weak adapter.
pub fn headless_app(limits: Option<bevy::render::settings::WgpuLimits>) -> Option<bevy::app::App> {
    headless_app_with(limits, true)
}

/// Like [`headless_app`]; without `TracedGiPlugin` when `with_gi` is false (plain Bevy).
pub fn headless_app_with(
    limits: Option<bevy::render::settings::WgpuLimits>,
    with_gi: bool,
) -> Option<bevy::app::App> {
    headless_app_serving(limits, with_gi, bevy::asset::AssetPlugin::default())
}

/// Like [`headless_app_with`], loading assets through `assets` (e.g. from another folder).
pub fn headless_app_serving(
    limits: Option<bevy::render::settings::WgpuLimits>,
    with_gi: bool,
    assets: bevy::asset::AssetPlugin,
) -> Option<bevy::app::App> {
    let settings = bevy::render::settings::WgpuSettings {
        constrained_limits: limits,
        ..Default::default()
    };
    headless_app_on(settings, with_gi, assets)
}

/// Like [`headless_app_serving`] on a device Bevy opens with `settings` (e.g. WebGPU's limits and
/// features only).
pub fn headless_app_on(
    settings: bevy::render::settings::WgpuSettings,
    with_gi: bool,
    assets: bevy::asset::AssetPlugin,
) -> Option<bevy::app::App> {
    headless_app_building(settings, with_gi, assets, |_| {})
}

/// A headless GI app (as [`headless_app`]) to which `build` adds what it needs before the app
/// finishes: plugins (material types, Bevy's auto exposure) and resources.
pub fn headless_gi_app_with(build: impl FnOnce(&mut bevy::app::App)) -> Option<bevy::app::App> {
    headless_app_building(
        Default::default(),
        true,
        bevy::asset::AssetPlugin::default(),
        build,
    )
}

fn headless_app_building(
    settings: bevy::render::settings::WgpuSettings,
    with_gi: bool,
    assets: bevy::asset::AssetPlugin,
    build: impl FnOnce(&mut bevy::app::App),
) -> Option<bevy::app::App> {
    use bevy::render::settings::RenderCreation;
    // Bevy's renderer panics without an adapter: ask wgpu first, and skip or fail like GPU tests.
    #[cfg(not(target_arch = "wasm32"))]
    gpu()?;
    let mut app = bevy::app::App::new();
    let render = RenderCreation::Automatic(Box::new(settings));
    let plugins = headless_plugins(render, assets);
    // Keep the render world in this app, where tests can read it (the web has no pipelining).
    #[cfg(not(target_arch = "wasm32"))]
    let plugins = plugins.disable::<bevy::render::pipelined_rendering::PipelinedRenderingPlugin>();
    app.add_plugins(plugins);
    if with_gi {
        app.add_plugins(bevy_traced_gi::TracedGiPlugin);
    }
    build(&mut app);
    app.finish();
    app.cleanup();
    Some(app)
}

/// Bevy's default plugins without a window or a display, what every headless app here starts
/// from (tests, benchmarks and `--headless` examples): no primary window, no exit when there is
/// none, no winit, and pipelines compiled synchronously so that the first frames already render.
pub fn headless_plugins(
    render_creation: bevy::render::settings::RenderCreation,
    assets: bevy::asset::AssetPlugin,
) -> bevy::app::PluginGroupBuilder {
    use bevy::{
        log::LogPlugin, prelude::*, render::RenderPlugin, window::ExitCondition, winit::WinitPlugin,
    };
    DefaultPlugins
        .set(LogPlugin {
            custom_layer: |_| Some(Box::new(WarningCapture)),
            ..default()
        })
        .set(WindowPlugin {
            primary_window: None,
            exit_condition: ExitCondition::DontExit,
            ..default()
        })
        .set(RenderPlugin {
            render_creation,
            synchronous_pipeline_compilation: true,
            ..default()
        })
        .set(assets)
        .disable::<WinitPlugin>()
}

/// Warnings and errors logged in this process since it started (by every app in it: tests of one
/// binary run in parallel, so look for text only your test's warning has).
static WARNINGS: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());

/// The warnings and errors logged so far that contain every one of `parts`.
pub fn warnings_with(parts: &[&str]) -> Vec<String> {
    WARNINGS
        .lock()
        .unwrap()
        .iter()
        .filter(|w| parts.iter().all(|p| w.contains(p)))
        .cloned()
        .collect()
}

/// How many warnings or errors logged so far contain every one of `parts`.
pub fn warnings_containing(parts: &[&str]) -> usize {
    warnings_with(parts).len()
}

/// Keeps the message of every warning and error in [`WARNINGS`] (a layer of Bevy's log
/// subscriber, which the first app of a process installs).
struct WarningCapture;

impl<S: bevy::log::tracing::Subscriber> bevy::log::tracing_subscriber::Layer<S> for WarningCapture {
    fn on_event(
        &self,
        event: &bevy::log::tracing::Event<'_>,
        _: bevy::log::tracing_subscriber::layer::Context<'_, S>,
    ) {
        use bevy::log::tracing::{Level, field::Visit};
        struct Message(String);
        impl Visit for Message {
            fn record_debug(
                &mut self,
                field: &bevy::log::tracing::field::Field,
                value: &dyn std::fmt::Debug,
            ) {
                if field.name() == "message" {
                    self.0 = format!("{value:?}");
                }
            }
        }
        if *event.metadata().level() <= Level::WARN {
            let mut message = Message(String::new());
            event.record(&mut message);
            WARNINGS.lock().unwrap().push(message.0);
        }
    }
}

/// Runs `app` until `done` holds (panics after `max_frames`); returns the frames it took.
pub fn update_until(
    app: &mut bevy::app::App,
    max_frames: usize,
    mut done: impl FnMut(&mut bevy::app::App) -> bool,
) -> usize {
    for frame in 0..max_frames {
        if done(app) {
            return frame;
        }
        app.update();
        // BVH builds run on the task pool: give them a moment without spinning frames.
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    panic!("condition not reached in {max_frames} frames");
}

/// An sRGB RGBA8 image of `w` × `h` texels from a function of the texel, on the CPU and the GPU
/// (as a texture a material reads).
pub fn srgb_image(w: u32, h: u32, texel: impl Fn(u32, u32) -> [u8; 4]) -> bevy::image::Image {
    use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
    let data = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .flat_map(|(x, y)| texel(x, y))
        .collect();
    bevy::image::Image::new(
        Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba8UnormSrgb,
        bevy::asset::RenderAssetUsages::all(),
    )
}

/// A render target the tests can read back: linear HDR (`Rgba16Float`), `size` pixels.
pub fn hdr_target(
    app: &mut bevy::app::App,
    size: bevy::math::UVec2,
) -> bevy::asset::Handle<bevy::image::Image> {
    use bevy::render::render_resource::{TextureFormat, TextureUsages};
    let mut image =
        bevy::image::Image::new_target_texture(size.x, size.y, TextureFormat::Rgba16Float, None);
    image.texture_descriptor.usage |= TextureUsages::COPY_SRC;
    app.world_mut()
        .resource_mut::<bevy::asset::Assets<bevy::image::Image>>()
        .add(image)
}

/// Renders until a screenshot of `target` is back; returns its pixels as linear RGBA, row-major.
pub fn capture(
    app: &mut bevy::app::App,
    target: &bevy::asset::Handle<bevy::image::Image>,
) -> Captured {
    capture_all(app, std::slice::from_ref(target)).remove(0)
}

/// What the CPU reference (`reference::cpu::CpuReference`) traces of `app`'s scene: its BVH and
/// the light list the GPU reads.
pub fn traced_scene_and_lights(
    app: &bevy::app::App,
) -> (
    std::sync::Arc<bevy_traced_gi::scene::SceneBvh>,
    Vec<bevy_traced_gi::lighting::lights::GpuLight>,
) {
    let bvh = app
        .world()
        .resource::<bevy_traced_gi::scene::TracedGiScene>()
        .bvh
        .clone()
        .expect("a scene BVH");
    let lights = app
        .sub_app(bevy::render::RenderApp)
        .world()
        .resource::<bevy_traced_gi::lighting::lights::GpuLights>()
        .lights
        .clone();
    (bvh, lights)
}

/// GI showing one bounce of its far field alone: unfiltered, at full resolution, 32 rays a
/// pixel, no near field (the `RawFarIrradiance` view, E/π).
pub fn raw_far_field() -> bevy_traced_gi::TracedGi {
    use bevy_traced_gi::*;
    TracedGi {
        trace_resolution: TraceResolution::Full,
        filter: FarFilter::None,
        bounces: Bounces::One,
        rays_per_pixel: 32,
        near_field: NearFieldSettings {
            strength: 0.0,
            ..Default::default()
        },
        debug_view: DebugView::RawFarIrradiance,
        ..Default::default()
    }
}

/// The mean of `frames` consecutive captures of `target` (each checked finite): the noise of a
/// Monte Carlo image averaged down.
pub fn mean_capture(
    app: &mut bevy::app::App,
    target: &bevy::asset::Handle<bevy::image::Image>,
    frames: usize,
) -> Captured {
    let mut mean = capture(app, target);
    assert!(mean.all_finite());
    for _ in 1..frames {
        let next = capture(app, target);
        assert!(next.all_finite());
        for (m, p) in mean.pixels.iter_mut().zip(&next.pixels) {
            for c in 0..4 {
                m[c] += p[c];
            }
        }
    }
    for m in &mut mean.pixels {
        *m = m.map(|v| v / frames.max(1) as f32);
    }
    mean
}

/// Screenshots of several targets taken in the same frame.
pub fn capture_all(
    app: &mut bevy::app::App,
    targets: &[bevy::asset::Handle<bevy::image::Image>],
) -> Vec<Captured> {
    use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};
    use std::sync::{Arc, Mutex};
    let slots: Vec<Arc<Mutex<Option<bevy::image::Image>>>> =
        targets.iter().map(|_| Arc::default()).collect();
    for (target, slot) in targets.iter().zip(&slots) {
        let write = slot.clone();
        app.world_mut()
            .spawn(Screenshot::image(target.clone()))
            .observe(move |shot: bevy::ecs::observer::On<ScreenshotCaptured>| {
                *write.lock().unwrap() = Some(shot.image.clone());
            });
    }
    update_until(app, 100, |_| {
        slots.iter().all(|s| s.lock().unwrap().is_some())
    });
    slots
        .iter()
        .map(|slot| Captured::of(slot.lock().unwrap().take().unwrap()))
        .collect()
}

impl Captured {
    /// The pixels of a captured image as linear RGBA (any format Bevy reads).
    pub fn of(image: bevy::image::Image) -> Self {
        let (w, h) = (image.width(), image.height());
        let mut pixels = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let c = image
                    .get_color_at(x, y)
                    .expect("readable pixel")
                    .to_linear();
                pixels.push([c.red, c.green, c.blue, c.alpha]);
            }
        }
        Captured {
            width: w,
            height: h,
            pixels,
        }
    }
}

/// Pixels read back from a render target.
pub struct Captured {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 4]>,
}

impl Captured {
    pub fn at(&self, x: u32, y: u32) -> [f32; 4] {
        self.pixels[(y * self.width + x) as usize]
    }
    /// Mean RGB over the square of half-width `r` around (x, y).
    pub fn mean_rgb(&self, x: u32, y: u32, r: u32) -> [f32; 3] {
        let mut s = [0.0; 3];
        let mut n = 0.0;
        for yy in y.saturating_sub(r)..=(y + r).min(self.height - 1) {
            for xx in x.saturating_sub(r)..=(x + r).min(self.width - 1) {
                let p = self.at(xx, yy);
                for c in 0..3 {
                    s[c] += p[c];
                }
                n += 1.0;
            }
        }
        s.map(|v| v / n)
    }
    /// The largest colour channel of any pixel.
    pub fn brightest(&self) -> f32 {
        self.pixels
            .iter()
            .map(|p| p[0].max(p[1]).max(p[2]))
            .fold(0.0, f32::max)
    }
    pub fn all_finite(&self) -> bool {
        self.pixels.iter().flatten().all(|v| v.is_finite())
    }
    pub fn max_difference(&self, other: &Captured) -> f32 {
        self.pixels
            .iter()
            .zip(&other.pixels)
            .flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).abs()))
            .fold(0.0, f32::max)
    }
    pub fn mean_luminance(&self) -> f32 {
        self.pixels
            .iter()
            .map(|p| bevy_traced_gi::metrics::luminance(bevy::math::Vec3::new(p[0], p[1], p[2])))
            .sum::<f32>()
            / self.pixels.len() as f32
    }
}

/// Resident memory of this process. On lavapipe GPU textures and buffers live in host memory,
/// so a leak of them shows here.
pub fn resident_bytes() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: u64 = statm
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    pages * 4096
}

/// A camera whose output the tests can read as linear radiance: HDR, no MSAA (deferred), no
/// tonemapping. Add a `RenderTarget` and a transform.
pub fn linear_hdr_camera() -> impl bevy::prelude::Bundle {
    use bevy::{
        camera::{Hdr, ShadowLodOrigin},
        core_pipeline::tonemapping::Tonemapping,
        prelude::*,
    };
    // The shadows' LOD origin: it renders to an image, and without the marker Bevy warns that
    // no camera renders to a window.
    (
        Camera3d::default(),
        Hdr,
        Msaa::Off,
        Tonemapping::None,
        ShadowLodOrigin,
    )
}

/// A [`linear_hdr_camera`] with `gi` at `transform`, rendering into `target`.
pub fn spawn_gi_camera(
    world: &mut bevy::prelude::World,
    target: &bevy::asset::Handle<bevy::image::Image>,
    gi: bevy_traced_gi::TracedGi,
    transform: bevy::prelude::Transform,
) -> bevy::prelude::Entity {
    world
        .spawn((
            linear_hdr_camera(),
            bevy::camera::RenderTarget::Image(target.clone().into()),
            gi,
            transform,
        ))
        .id()
}

/// The pixel of `camera`'s view where the world point `at` is (after a frame has placed the
/// camera), or `None` off screen.
pub fn viewport_pixel(
    app: &mut bevy::app::App,
    camera: bevy::prelude::Entity,
    at: bevy::math::Vec3,
) -> Option<bevy::math::UVec2> {
    use bevy::prelude::*;
    let (view, transform) = app
        .world_mut()
        .query::<(&Camera, &GlobalTransform)>()
        .get(app.world(), camera)
        .ok()?;
    let p = view.world_to_viewport(transform, at).ok()?;
    Some(UVec2::new(p.x as u32, p.y as u32))
}

/// An icosphere of radius `r` (subdivision 4) turned inside out: its faces and normals face the
/// centre, so a camera inside sees them.
pub fn inside_out_sphere(r: f32) -> bevy::mesh::Mesh {
    use bevy::{mesh::Indices, prelude::*};
    let mut sphere = Sphere::new(r).mesh().ico(4).unwrap();
    if let Some(Indices::U32(i)) = sphere.indices_mut() {
        i.chunks_exact_mut(3).for_each(|t| t.swap(1, 2));
    }
    if let Some(bevy::mesh::VertexAttributeValues::Float32x3(n)) =
        sphere.attribute_mut(Mesh::ATTRIBUTE_NORMAL)
    {
        n.iter_mut().for_each(|v| *v = v.map(|c| -c));
    }
    sphere
}

/// The white furnace: a closed sphere of radius 5 around `at`, turned inside out (the camera
/// inside sees its faces), albedo 0.8, emitting exposed radiance 0.5 (emissive_exposure_weight
/// 0: shown as is). One bounce gives E = π·0.5 everywhere inside; all bounces π·0.5 / (1 − 0.8).
pub fn spawn_furnace(world: &mut bevy::prelude::World, at: bevy::math::Vec3) {
    spawn_furnace_with(world, at, 0.8, 0.5);
}

/// [`spawn_furnace`] with its albedo and emitted radiance: all bounces give E/π = emission /
/// (1 − albedo).
pub fn spawn_furnace_with(
    world: &mut bevy::prelude::World,
    at: bevy::math::Vec3,
    albedo: f32,
    emission: f32,
) {
    use bevy::prelude::*;
    let sphere = inside_out_sphere(5.0);
    let sphere = world.resource_mut::<Assets<Mesh>>().add(sphere);
    let glowing = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            base_color: Color::linear_rgb(albedo, albedo, albedo),
            emissive: LinearRgba::rgb(emission, emission, emission),
            ..default()
        });
    world.spawn((
        Mesh3d(sphere),
        MeshMaterial3d(glowing),
        Transform::from_translation(at),
    ));
}

/// Runs one frame and waits until the GPU has finished it; returns the wall time in ms. On a CPU
/// adapter (lavapipe), whose timestamps land where it synchronises rather than where a pass's
/// work is done, this is the robust measure of what a frame costs.
pub fn drained_frame_ms(app: &mut bevy::app::App) -> f64 {
    use bevy::render::{RenderApp, render_resource::PollType, renderer::RenderDevice};
    let start = std::time::Instant::now();
    app.update();
    let device = app.sub_app(RenderApp).world().resource::<RenderDevice>();
    let _ = device.poll(PollType::Wait {
        submission_index: None,
        timeout: None,
    });
    start.elapsed().as_secs_f64() * 1000.0
}

/// Median and range of measurements, `median (min–max)`, as the benchmarks print them.
pub fn median_and_range(values: &mut [f64]) -> String {
    values.sort_by(f64::total_cmp);
    format!(
        "{:.2} ({:.2}–{:.2})",
        values[values.len() / 2],
        values[0],
        values[values.len() - 1]
    )
}

/// The median of `values` (the upper one of an even count); `None` when empty.
pub fn median(mut values: Vec<f64>) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    (!values.is_empty()).then(|| values[values.len() / 2])
}
