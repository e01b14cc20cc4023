//! The reference renderer: it agrees with an independent CPU estimate within their standard
//! errors, its own standard error at 4096 paths per pixel is below 1%, multi-bounce converges to
//! the white furnace's π·L / (1 − a), and the method's unfiltered error falls as 1/√N against it.

use bevy::{
    camera::{Exposure, RenderTarget},
    light::GlobalAmbientLight,
    prelude::*,
    render::RenderApp,
};
use bevy_traced_gi::{
    Bounces, DebugView, FarFilter, NearFieldSettings, TraceResolution, TracedGi, TracedGiReference,
    TracedGiReferenceProgress,
    lighting::lights::GpuLights,
    metrics::{LinearImage, log_log_slope, relative_rmse},
    reference::cpu::{CpuReference, luminance},
    scene::TracedGiScene,
};
use harness::*;

const SIZE: UVec2 = UVec2::new(64, 36);
const PI: f32 = std::f32::consts::PI;

struct Scene {
    app: App,
    camera: Entity,
    target: Handle<Image>,
}

/// The Cornell box under a known sky, seen by a GI camera with `reference`.
fn cornell(reference: TracedGiReference) -> Option<Scene> {
    let mut app = headless_app(None)?;
    app.insert_resource(GlobalAmbientLight {
        color: Color::WHITE,
        brightness: 400.0,
        ..default()
    });
    let target = hdr_target(&mut app, SIZE);
    let world = app.world_mut();
    let camera = harness::cornell::spawn_cornell_view(
        world,
        (
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            TracedGi {
                debug_view: DebugView::RawFarIrradiance,
                ..default()
            },
            reference,
        ),
    );
    Some(Scene {
        app,
        camera,
        target,
    })
}

/// Renders until the camera's reference has `samples` paths per pixel.
fn converge(scene: &mut Scene, samples: u32) {
    let camera = scene.camera;
    let frames = update_until(&mut scene.app, 2000, |app| {
        let progress = app.world().resource::<TracedGiReferenceProgress>();
        progress.samples(camera).is_some_and(|s| s >= samples)
    });
    eprintln!("{samples} paths per pixel after {frames} frames");
}

/// The camera's `view`, times π: irradiance (or its standard error), exposed.
fn irradiance(scene: &mut Scene, view: DebugView) -> LinearImage {
    scene
        .app
        .world_mut()
        .get_mut::<TracedGi>(scene.camera)
        .unwrap()
        .debug_view = view;
    let image = capture(&mut scene.app, &scene.target);
    let mut linear = LinearImage::from_rgba(image.width, image.height, &image.pixels);
    linear.pixels.iter_mut().for_each(|p| *p *= PI);
    linear
}

/// Pixels well inside a flat surface (their neighbours hit the same plane) and where rays leave
/// it, by tracing the camera's primary rays on the CPU.
fn interior_pixels(scene: &mut Scene) -> Vec<(UVec2, Vec3, Vec3)> {
    let world = scene.app.world_mut();
    let bvh = world.resource::<TracedGiScene>().bvh.clone().unwrap();
    let mut cameras = world.query::<(&Camera, &GlobalTransform)>();
    let (camera, at) = cameras.get(world, scene.camera).unwrap();
    let primary = |x: f32, y: f32| {
        let ray = camera.viewport_to_world(at, Vec2::new(x, y)).ok()?;
        let query = bevy_traced_gi::ray_query::Ray::new(ray.origin, *ray.direction);
        let hit = bvh.closest_hit(&query)?;
        let n = bvh.hit_geometric_normal(&hit);
        let n = if n.dot(*ray.direction) > 0.0 { -n } else { n };
        Some((bvh.hit_position(&hit), n))
    };
    let mut pixels = Vec::new();
    for y in 1..SIZE.y - 1 {
        for x in 1..SIZE.x - 1 {
            let (fx, fy) = (x as f32 + 0.5, y as f32 + 0.5);
            let Some((p, n)) = primary(fx, fy) else {
                continue;
            };
            let flat = [(-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)]
                .iter()
                .all(|(dx, dy)| {
                    primary(fx + dx, fy + dy)
                        .is_some_and(|(q, m)| m.dot(n) > 0.9999 && (q - p).dot(n).abs() < 1e-3)
                });
            if flat {
                let distance = at.translation().distance(p);
                // Where shaders/render/bindings.wgsl's surface_ray_origin starts rays.
                pixels.push((UVec2::new(x, y), p + n * (1e-3 * distance + 1e-4), n));
            }
        }
    }
    pixels
}

/// The GPU reference against the CPU estimate, pixel by pixel, in units of their combined
/// standard error. Returns the fraction of pixels beyond 3 standard errors.
fn compare_with_cpu(scene: &mut Scene, bounces: u32, samples: u32) -> f64 {
    let mean = irradiance(scene, DebugView::RawFarIrradiance);
    let error = irradiance(scene, DebugView::StandardError);
    let mut pixels = interior_pixels(scene);
    // At most 300, spread over the image.
    let keep = pixels.len().div_ceil(300);
    pixels = pixels.into_iter().step_by(keep).collect();
    let world = scene.app.world();
    let bvh = world.resource::<TracedGiScene>().bvh.clone().unwrap();
    let ambient = world.resource::<GlobalAmbientLight>();
    let sky = ambient.color.to_linear().to_vec3() * ambient.brightness;
    let exposure = world
        .get::<Exposure>(scene.camera)
        .copied()
        .unwrap_or_default()
        .exposure();
    let lights = scene
        .app
        .sub_app(RenderApp)
        .world()
        .resource::<GpuLights>()
        .lights
        .clone();
    assert!(
        !lights.is_empty() && pixels.len() >= 200,
        "{} pixels",
        pixels.len()
    );
    let cpu = CpuReference {
        bvh: &bvh,
        lights: &lights,
        sky_radiance: sky,
        exposure,
        bounces,
    };
    let estimates: Vec<_> = std::thread::scope(|s| {
        let halves: Vec<_> = pixels
            .chunks(pixels.len().div_ceil(2))
            .map(|chunk| {
                s.spawn(move || {
                    chunk
                        .iter()
                        .map(|(pixel, origin, n)| {
                            let seed = (pixel.y * SIZE.x + pixel.x) as u64 + 1;
                            (*pixel, cpu.irradiance(*origin, *n, samples, seed))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        halves.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let (mut beyond, mut sum_z, mut sum_z2) = (0usize, 0.0f64, 0.0f64);
    for (pixel, cpu) in &estimates {
        let i = (pixel.y * SIZE.x + pixel.x) as usize;
        let gpu = luminance(mean.pixels[i]);
        let sigma = (cpu.standard_error.powi(2) + error.pixels[i].x.powi(2)).sqrt();
        let z = ((luminance(cpu.mean) - gpu) / sigma.max(1e-12)) as f64;
        beyond += (z.abs() > 3.0) as usize;
        sum_z += z;
        sum_z2 += z * z;
    }
    let n = estimates.len() as f64;
    let fraction = beyond as f64 / n;
    eprintln!(
        "{bounces} bounce(s), {samples} paths: {n} pixels, mean z {:.3}, mean z² {:.3}, {:.2}% beyond 3σ",
        sum_z / n,
        sum_z2 / n,
        100.0 * fraction
    );
    // z is standard normal when the two agree: mean z² near 1 (a wrong mean or a wrong
    // standard error would move it), and its mean within 3 of its own standard error 1/√n.
    assert!((sum_z2 / n - 1.0).abs() < 0.35, "mean z² {}", sum_z2 / n);
    assert!((sum_z / n).abs() < 3.0 / n.sqrt(), "mean z {}", sum_z / n);
    fraction
}

/// One bounce at its default sample count, on the Cornell box (one converged reference serves
/// three checks):
/// 1. its own standard error is below 1% of its mean, averaged over pixels;
/// 2. it agrees with the CPU estimate pixel by pixel within 3 standard errors (all but a normal
///    distribution's share);
/// 3. against it, the method's unfiltered far field (full resolution, no AO) has a relative RMSE
///    that falls with rays per pixel N as N^−½, within 25%.
#[test]
fn one_bounce_reference() {
    let samples = TracedGiReference::DEFAULT_MAX_SAMPLES;
    let Some(mut scene) = cornell(TracedGiReference::one_bounce()) else {
        return;
    };
    converge(&mut scene, samples);
    let mean = irradiance(&mut scene, DebugView::RawFarIrradiance);
    let error = irradiance(&mut scene, DebugView::StandardError);
    let relative: Vec<f32> = mean
        .pixels
        .iter()
        .zip(&error.pixels)
        .filter(|(m, _)| luminance(**m) > 0.0)
        .map(|(m, e)| e.x / luminance(*m))
        .collect();
    let average = relative.iter().sum::<f32>() / relative.len() as f32;
    eprintln!(
        "reference standard error: {:.3}% relative on average over {} pixels",
        100.0 * average,
        relative.len()
    );
    assert!(average < 0.01, "{average}");
    let beyond = compare_with_cpu(&mut scene, 1, 4096);
    assert!(beyond <= 0.02, "{beyond}");
    method_error_falls_as_one_over_sqrt_n(scene, mean, error);
}

/// Many bounces: the same agreement with the CPU's path tracer.
#[test]
fn multi_bounce_reference_agrees_with_cpu() {
    let Some(mut scene) = cornell(TracedGiReference {
        max_samples: 1024,
        ..TracedGiReference::multi_bounce()
    }) else {
        return;
    };
    converge(&mut scene, 1024);
    let beyond = compare_with_cpu(&mut scene, TracedGiReference::MAX_BOUNCES, 1024);
    assert!(beyond <= 0.02, "{beyond}");
}

/// Analytic: inside the white furnace (albedo a = 0.8, emission L = 0.5) one bounce gives
/// E/π = L exactly and all bounces L / (1 − a) = 2.5.
#[test]
fn multi_bounce_white_furnace() {
    for (reference, expected) in [
        (TracedGiReference::one_bounce(), 0.5),
        (TracedGiReference::multi_bounce(), 2.5),
    ] {
        let Some(mut app) = headless_app(None) else {
            return;
        };
        app.insert_resource(GlobalAmbientLight::NONE);
        let target = hdr_target(&mut app, UVec2::new(32, 32));
        let world = app.world_mut();
        spawn_furnace(world, Vec3::ZERO);
        let camera = world
            .spawn((
                linear_hdr_camera(),
                RenderTarget::Image(target.clone().into()),
                Transform::from_xyz(0.0, 0.0, 2.0).looking_at(Vec3::ZERO, Vec3::Y),
                TracedGi {
                    debug_view: DebugView::RawFarIrradiance,
                    ..default()
                },
                TracedGiReference {
                    max_samples: 512,
                    ..reference
                },
            ))
            .id();
        let mut scene = Scene {
            app,
            camera,
            target,
        };
        converge(&mut scene, 512);
        let mean = irradiance(&mut scene, DebugView::RawFarIrradiance);
        let error = irradiance(&mut scene, DebugView::StandardError);
        let n = mean.pixels.len() as f32;
        let average = mean.pixels.iter().map(|p| p.x / PI).sum::<f32>() / n;
        // Pixels are independent: the average's standard error is theirs / √n.
        let sigma = error.pixels.iter().map(|p| p.x / PI).sum::<f32>() / n / n.sqrt();
        eprintln!(
            "furnace, {} bounces: E/π = {average:.4} ± {sigma:.4}, expected {expected}",
            reference.bounces
        );
        assert!(
            (average - expected).abs() < 3.0 * sigma + 0.002 * expected,
            "{average} vs {expected}"
        );
    }
}

/// The method's unfiltered error against a converged one-bounce `reference` of the same view.
fn method_error_falls_as_one_over_sqrt_n(
    mut scene: Scene,
    reference: LinearImage,
    reference_error: LinearImage,
) {
    // The reference's own noise, relative, to take out of the measured error in quadrature.
    let noise = (reference_error
        .pixels
        .iter()
        .map(|e| 3.0 * e.x * e.x)
        .sum::<f32>()
        / reference
            .pixels
            .iter()
            .map(|r| r.length_squared())
            .sum::<f32>()) as f64;
    let world = scene.app.world_mut();
    world.entity_mut(scene.camera).remove::<TracedGiReference>();
    *world.get_mut::<TracedGi>(scene.camera).unwrap() = TracedGi {
        trace_resolution: TraceResolution::Full,
        filter: FarFilter::None,
        near_field: NearFieldSettings {
            strength: 0.0,
            ..default()
        },
        debug_view: DebugView::RawFarIrradiance,
        // The one-bounce reference is what one bounce estimates.
        bounces: Bounces::One,
        ..default()
    };
    let mut points = Vec::new();
    for rays in [1, 2, 4, 8, 16, 32] {
        scene
            .app
            .world_mut()
            .get_mut::<TracedGi>(scene.camera)
            .unwrap()
            .rays_per_pixel = rays;
        let image = irradiance(&mut scene, DebugView::RawFarIrradiance);
        let error = (relative_rmse(&image, &reference).powi(2) - noise)
            .max(0.0)
            .sqrt();
        eprintln!("{rays} rays per pixel: relative RMSE {error:.4}");
        points.push((rays as f64, error));
    }
    let slope = log_log_slope(&points);
    eprintln!(
        "slope {slope:.3} (1/√N: -0.5); reference noise {:.4}",
        noise.sqrt()
    );
    assert!((slope + 0.5).abs() <= 0.125, "slope {slope}");
}
