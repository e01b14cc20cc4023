//! No frame flashes: over many cold starts (GI off for a frame and on, the world cache empty
//! too) and camera cuts (`ResetGiHistory`) of the emissive room and the Cornell box, no pixel of
//! any frame's indirect irradiance exceeds 10× the larger of its converged value and the converged
//! image's 99.9th percentile. (The accuracy benchmark once read a relative RMSE of 319 at frame 8
//! of the emissive room's cold start: one pixel at the filter's 60,000 cap for a frame. The
//! temporal pass rescaled a history gone nearly black by the light it was pulled to, and the
//! ratio overflowed: see `DARK_HISTORY` in `shaders/gi/filter/spatiotemporal/temporal.wgsl`.)

use std::sync::{Arc, Mutex};

use bevy::{
    asset::AssetPlugin,
    camera::RenderTarget,
    gltf::GltfAssetLabel,
    prelude::*,
    render::view::screenshot::{Screenshot, ScreenshotCaptured},
    world_serialization::WorldAssetRoot,
};
use bevy_traced_gi::{
    DebugView, ResetGiHistory, TracedGi, metrics::luminance, scene::TracedGiScene,
};
use harness::*;

/// The accuracy benchmark's size (the unresolved pixels' count depends on it).
const SIZE: UVec2 = UVec2::new(320, 180);
/// Frames after each restart whose every image is checked.
const FRAMES_AFTER_RESTART: usize = 16;
/// A flash: a pixel brighter than this many times the larger of its converged luminance and the
/// converged image's 99.9th percentile.
const FLASH_FACTOR: f32 = 10.0;

/// A GI camera showing the indirect irradiance (AO × filtered far field, before albedo) on
/// `scene` (`None`: the Cornell box; else a glTF file in `assets/`, framed as the accuracy
/// benchmark frames it).
fn app_on(scene: Option<&str>) -> Option<(App, Entity, Handle<Image>)> {
    let mut app = headless_app_serving(None, true, AssetPlugin::default())?;
    let target = hdr_target(&mut app, SIZE);
    let camera = (
        linear_hdr_camera(),
        RenderTarget::Image(target.clone().into()),
        TracedGi {
            debug_view: DebugView::IndirectIrradiance,
            ..default()
        },
    );
    let world = app.world_mut();
    let camera = match scene {
        None => harness::cornell::spawn_cornell_view(world, camera),
        Some(file) => {
            let scene = world
                .resource::<AssetServer>()
                .load(GltfAssetLabel::Scene(0).from_asset(file.to_string()));
            world.spawn(WorldAssetRoot(scene));
            world.spawn(camera).id()
        }
    };
    update_until(&mut app, 10_000, |app| {
        app.world()
            .resource::<TracedGiScene>()
            .bvh
            .as_ref()
            .is_some_and(|b| b.triangle_count() > 0)
    });
    if scene.is_some() {
        let bvh = app.world().resource::<TracedGiScene>().bvh.clone().unwrap();
        *app.world_mut().get_mut::<Transform>(camera).unwrap() = harness::example::framing(&bvh);
    }
    Some((app, camera, target))
}

/// The worst pixel of an image against the converged one: its luminance over the larger of the
/// converged luminance there and the converged image's 99.9th percentile (a NaN is infinitely
/// bad), with the pixel, its luminance and colour.
struct Worst {
    ratio: f32,
    at: UVec2,
    luminance: f32,
    rgb: [f32; 3],
}

fn worst_pixel(image: &Captured, converged: &Converged) -> Worst {
    let mut worst = Worst {
        ratio: 0.0,
        at: UVec2::ZERO,
        luminance: 0.0,
        rgb: [0.0; 3],
    };
    for y in 0..image.height {
        for x in 0..image.width {
            let [r, g, b, _] = image.at(x, y);
            let l = luminance(Vec3::new(r, g, b));
            let floor = converged.luminance[(y * image.width + x) as usize].max(converged.p999);
            let ratio = if l.is_nan() { f32::INFINITY } else { l / floor };
            if ratio > worst.ratio {
                worst = Worst {
                    ratio,
                    at: UVec2::new(x, y),
                    luminance: l,
                    rgb: [r, g, b],
                };
            }
        }
    }
    worst
}

/// Renders `frames` frames, a screenshot of each; returns each image's worst pixel against the
/// converged image, in frame order.
fn worst_pixels(
    app: &mut App,
    target: &Handle<Image>,
    converged: &Arc<Converged>,
    frames: usize,
) -> Vec<Worst> {
    let shots: Arc<Mutex<Vec<(usize, Worst)>>> = Arc::default();
    for frame in 0..frames {
        let (write, converged) = (shots.clone(), converged.clone());
        app.world_mut()
            .spawn(Screenshot::image(target.clone()))
            .observe(move |shot: On<ScreenshotCaptured>| {
                let worst = worst_pixel(&Captured::of(shot.image.clone()), &converged);
                write.lock().unwrap().push((frame, worst));
            });
        app.update();
    }
    update_until(app, 100, |_| shots.lock().unwrap().len() == frames);
    let mut shots = std::mem::take(&mut *shots.lock().unwrap());
    shots.sort_by_key(|s| s.0);
    shots.into_iter().map(|s| s.1).collect()
}

/// The converged image's luminance per pixel and its 99.9th percentile.
struct Converged {
    luminance: Vec<f32>,
    p999: f32,
}

fn converged(app: &mut App, target: &Handle<Image>) -> Converged {
    for _ in 0..64 {
        app.update();
    }
    let image = capture(app, target);
    let luminance: Vec<f32> = image
        .pixels
        .iter()
        .map(|[r, g, b, _]| luminance(Vec3::new(*r, *g, *b)))
        .collect();
    let mut sorted = luminance.clone();
    sorted.sort_by(f32::total_cmp);
    let p999 = sorted[(sorted.len() as f64 * 0.999) as usize];
    Converged { luminance, p999 }
}

/// Restarts the view `rounds` times (cold starts and camera cuts in turn); returns every frame
/// with a pixel over the bound, the converged image's 99.9th percentile and the worst ratio seen.
fn flashes(scene: Option<&str>, rounds: usize) -> Option<(Vec<String>, f32, f32)> {
    let (mut app, camera, target) = app_on(scene)?;
    let converged = Arc::new(converged(&mut app, &target));
    assert!(
        converged.p999 > 0.0,
        "the converged image has indirect light (GI ran)"
    );
    let mut found = Vec::new();
    let mut worst_ratio = 0.0f32;
    for round in 0..rounds {
        let cold = round % 2 == 0;
        if cold {
            app.world_mut().get_mut::<TracedGi>(camera).unwrap().enabled = false;
            app.update();
            app.world_mut().get_mut::<TracedGi>(camera).unwrap().enabled = true;
        } else {
            app.world_mut().entity_mut(camera).insert(ResetGiHistory);
        }
        let worst = worst_pixels(&mut app, &target, &converged, FRAMES_AFTER_RESTART);
        for (frame, w) in worst.into_iter().enumerate() {
            worst_ratio = worst_ratio.max(w.ratio);
            if w.ratio > FLASH_FACTOR {
                found.push(format!(
                    "{} {round}, frame {frame}: luminance {} at {} {:?}, {:.1}× its bound",
                    if cold { "cold start" } else { "camera cut" },
                    w.luminance,
                    w.at,
                    w.rgb,
                    w.ratio
                ));
            }
        }
    }
    Some((found, converged.p999, worst_ratio))
}

#[test]
fn cold_starts_and_camera_cuts_never_flash() {
    let rounds: usize = std::env::var("TRACED_GI_FLASH_ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(12);
    let mut all = Vec::new();
    for scene in [Some("emissive_room.glb"), None] {
        let name = scene.unwrap_or("Cornell box");
        let Some((found, p999, worst)) = flashes(scene, rounds) else {
            return;
        };
        eprintln!(
            "{name}: {rounds} restarts × {FRAMES_AFTER_RESTART} frames; the brightest pixel against \
             the larger of its converged luminance and the converged 99.9th percentile ({p999:.4}): \
             {worst:.2}× (a flash: over {FLASH_FACTOR}×); {} flashes",
            found.len()
        );
        all.extend(found.into_iter().map(|f| format!("{name}: {f}")));
    }
    assert!(
        all.is_empty(),
        "frames brighter than the bound:\n{}",
        all.join("\n")
    );
}
