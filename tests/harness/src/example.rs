//! What every example shares: command-line flags (on the web: the page address's query), a
//! windowed or headless app, the overlay with the GI settings and pass timings, the
//! screenshot-then-exit that lets examples run on a machine without a display, and `--check`,
//! the colour-bleeding self-check the web CI reads from the page.

use std::path::PathBuf;

use crate::{
    Captured,
    cornell::{FLOOR_BY_RED_WALL, redness},
};
use bevy::{
    app::ScheduleRunnerPlugin,
    camera::{Hdr, RenderTarget, ShadowLodOrigin},
    diagnostic::{DiagnosticPath, DiagnosticsStore},
    prelude::*,
    render::{
        render_resource::TextureFormat,
        view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk},
    },
};
use bevy_traced_gi::{
    DebugView, FarFilter, NearFieldOcclusion, TracedGi, TracedGiPlugin,
    render::stats::TracedGiStats, scene::TracedGiSceneStats,
};

/// What the command line asked for: `--headless`, `--frames N`, `--screenshot PATH`,
/// `--size WxH`, `--no-gi`, `--debug VIEW` (an index into `DebugView::ALL`), `--rays N`,
/// `--check`, `--load-triangles N`, and positional arguments (`--help` lists them). On the web
/// the same flags come from the page's address: `?check&rays=8` is `--check --rays 8`.
#[derive(Resource, Clone, Debug)]
pub struct ExampleArgs {
    pub headless: bool,
    pub check: bool,
    pub load_triangles: u32,
    pub gi: bool,
    pub debug_view: DebugView,
    pub rays: Option<u32>,
    pub filter: Option<FarFilter>,
    pub frames: Option<u32>,
    pub screenshot: Option<PathBuf>,
    pub size: UVec2,
    pub positional: Vec<String>,
}

// The flags as `argh` reads them (its doc comments are the `--help` text); `ExampleArgs` is what
// the examples use.
#[derive(argh::FromArgs)]
/// A bevy_traced_gi example: a window, or with --headless an image rendered without a display.
struct Flags {
    /// render into an image without a window (and exit after --frames, 60 by default)
    #[argh(switch)]
    headless: bool,
    /// check (Cornell box) that GI bleeds colour: render with GI on and off, compare the
    /// floor by the red wall and report PASS or FAIL (exits natively; on the web, in the title)
    #[argh(switch)]
    check: bool,
    /// add a sphere of about N triangles out of sight, below the Cornell box's floor: what the
    /// scene BVH's build of a large scene costs (reported by --check)
    #[argh(option, default = "0")]
    load_triangles: u32,
    /// start with GI off (G toggles it in a window)
    #[argh(switch)]
    no_gi: bool,
    /// debug view: an index into DebugView::ALL (0 final, 1 direct only, 2 raw far irradiance, …)
    #[argh(option, default = "0")]
    debug: usize,
    /// far rays per traced pixel
    #[argh(option)]
    rays: Option<u32>,
    /// the far filter: none, mip-blur or spatiotemporal (default: TracedGi's)
    #[argh(option, from_str_fn(parse_filter))]
    filter: Option<FarFilter>,
    /// frames to render before the screenshot and exit
    #[argh(option)]
    frames: Option<u32>,
    /// where to save a screenshot (PNG) after the frames
    #[argh(option)]
    screenshot: Option<PathBuf>,
    /// view size, WxH (default 640x360)
    #[argh(option, default = "UVec2::new(640, 360)", from_str_fn(parse_size))]
    size: UVec2,
    /// positional arguments (a glTF file for the viewer)
    #[argh(positional)]
    positional: Vec<String>,
}

/// `none`, `mip-blur` or `spatiotemporal` → a filter (`--filter`).
pub fn parse_filter(value: &str) -> Result<FarFilter, String> {
    match value {
        "none" => Ok(FarFilter::None),
        "mip-blur" => Ok(FarFilter::MipBlur),
        "spatiotemporal" => Ok(FarFilter::Spatiotemporal),
        _ => Err(format!(
            "filter `{value}` is none, mip-blur or spatiotemporal"
        )),
    }
}

/// `WxH` → a size (`--size`).
pub fn parse_size(value: &str) -> Result<UVec2, String> {
    let (w, h) = value
        .split_once('x')
        .ok_or_else(|| format!("size `{value}` is not WxH"))?;
    let parse = |v: &str| v.parse::<u32>().map_err(|e| format!("size `{value}`: {e}"));
    Ok(UVec2::new(parse(w)?, parse(h)?))
}

impl ExampleArgs {
    /// The command line's flags (`--help` lists them).
    pub fn parse() -> Self {
        #[cfg(not(target_arch = "wasm32"))]
        let flags: Flags = argh::from_env();
        #[cfg(target_arch = "wasm32")]
        let flags = flags_from_address();
        ExampleArgs {
            headless: flags.headless,
            check: flags.check,
            load_triangles: flags.load_triangles,
            gi: !flags.no_gi,
            debug_view: DebugView::ALL[flags.debug.min(DebugView::ALL.len() - 1)],
            rays: flags.rays,
            filter: flags.filter,
            frames: flags.frames,
            screenshot: flags.screenshot,
            size: flags.size,
            positional: flags.positional,
        }
    }
}

/// The flags in the page address's query: `?a&b=1` is `--a --b 1`; flags it does not know are
/// reported in the log and the defaults used.
#[cfg(target_arch = "wasm32")]
fn flags_from_address() -> Flags {
    use argh::FromArgs;
    let query = web_sys::window()
        .and_then(|w| w.location().search().ok())
        .unwrap_or_default();
    let args: Vec<String> = query
        .trim_start_matches('?')
        .split('&')
        .filter(|pair| !pair.is_empty())
        .flat_map(|pair| match pair.split_once('=') {
            Some((key, value)) => vec![format!("--{key}"), value.to_string()],
            None => vec![format!("--{pair}")],
        })
        .collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    Flags::from_args(&["example"], &args).unwrap_or_else(|e| {
        error!("the page address's flags {args:?}: {}", e.output);
        Flags::from_args(&["example"], &[]).expect("no flags parse")
    })
}

/// An app with a window, or (`--headless`) one that renders into an image and exits.
pub fn example_app(args: &ExampleArgs, title: &str) -> App {
    example_app_with_assets(args, title, AssetPlugin::default())
}

/// [`example_app`] reading assets through `assets` (e.g. from another folder).
pub fn example_app_with_assets(args: &ExampleArgs, title: &str, assets: AssetPlugin) -> App {
    let mut app = App::new();
    if args.headless {
        app.add_plugins(crate::headless_plugins(default(), assets))
            .add_plugins(ScheduleRunnerPlugin::run_loop(std::time::Duration::ZERO));
    } else {
        app.add_plugins(
            DefaultPlugins
                .set(WindowPlugin {
                    primary_window: Some(Window {
                        title: title.into(),
                        resolution: (args.size.x, args.size.y).into(),
                        // On the web: the page's `<canvas id="bevy">` (`web/index.html`).
                        canvas: Some("#bevy".into()),
                        ..default()
                    }),
                    ..default()
                })
                .set(assets),
        );
    }
    app.insert_resource(args.clone())
        .add_plugins(TracedGiPlugin)
        .add_systems(Startup, spawn_overlay)
        .add_systems(Update, (screenshot_and_exit, gi_keys, update_overlay));
    app
}

/// The GI settings the flags ask for.
pub fn traced_gi(args: &ExampleArgs) -> TracedGi {
    TracedGi {
        enabled: args.gi,
        debug_view: args.debug_view,
        rays_per_pixel: args.rays.unwrap_or(TracedGi::default().rays_per_pixel),
        filter: args.filter.unwrap_or_default(),
        ..default()
    }
}

/// A camera ready for GI: HDR, no MSAA (deferred), the flags' settings. It is the shadows' LOD
/// origin too: headless it renders to an image, and without the marker Bevy warns each run
/// that no camera renders to a window.
pub fn gi_camera(args: &ExampleArgs, images: &mut Assets<Image>) -> impl Bundle {
    (
        Camera3d::default(),
        Hdr,
        Msaa::Off,
        traced_gi(args),
        render_target(args, images).unwrap_or_default(),
        ShadowLodOrigin,
    )
}

/// G toggles GI, V cycles the debug views, [ and ] halve and double the rays per pixel, N
/// switches the near field between HBAO and ray-traced occlusion (4 rays per pixel).
fn gi_keys(keys: Option<Res<ButtonInput<KeyCode>>>, mut cameras: Query<&mut TracedGi>) {
    let Some(keys) = keys else { return };
    for mut gi in &mut cameras {
        if keys.just_pressed(KeyCode::KeyN) {
            gi.near_field.occlusion = match gi.near_field.occlusion {
                NearFieldOcclusion::Hbao { .. } => {
                    NearFieldOcclusion::RayTraced { rays_per_pixel: 4 }
                }
                NearFieldOcclusion::RayTraced { .. } => NearFieldOcclusion::default(),
            };
        }
        if keys.just_pressed(KeyCode::KeyG) {
            gi.enabled = !gi.enabled;
        }
        if keys.just_pressed(KeyCode::KeyV) {
            gi.debug_view = gi.debug_view.next();
        }
        if keys.just_pressed(KeyCode::BracketLeft) {
            gi.rays_per_pixel = (gi.rays_per_pixel / 2).max(1);
        }
        if keys.just_pressed(KeyCode::BracketRight) {
            gi.rays_per_pixel = (gi.rays_per_pixel * 2).min(TracedGi::MAX_RAYS_PER_PIXEL);
        }
    }
}

/// Where cameras render: the window, or a target image in headless mode.
pub fn render_target(args: &ExampleArgs, images: &mut Assets<Image>) -> Option<RenderTarget> {
    args.headless.then(|| {
        let mut image = Image::new_target_texture(
            args.size.x,
            args.size.y,
            TextureFormat::Rgba8UnormSrgb,
            None,
        );
        image.texture_descriptor.usage |= bevy::render::render_resource::TextureUsages::COPY_SRC;
        RenderTarget::Image(images.add(image).into())
    })
}

/// After `--frames` frames (default 60 headless): take the screenshot if asked, then exit once
/// it is saved.
fn screenshot_and_exit(
    mut frame: Local<u32>,
    args: Res<ExampleArgs>,
    cameras: Query<&RenderTarget, With<Camera3d>>,
    mut commands: Commands,
    mut exit: MessageWriter<AppExit>,
) {
    *frame += 1;
    if args.check {
        // The check decides when to capture and exit.
        return;
    }
    let Some(frames) = args.frames.or(args.headless.then_some(60)) else {
        return;
    };
    if *frame == frames {
        match (&args.screenshot, cameras.iter().next()) {
            (Some(path), Some(target)) => {
                let shot = match target {
                    RenderTarget::Image(image) => Screenshot::image(image.handle.clone()),
                    _ => Screenshot::primary_window(),
                };
                commands.spawn(shot).observe(save_to_disk(path.clone()));
            }
            _ => {
                exit.write(AppExit::Success);
            }
        }
    }
    // Give the screenshot a few frames to be read back and written.
    if args.screenshot.is_some() && *frame == frames + 10 {
        exit.write(AppExit::Success);
    }
}

/// A glTF file the app loads, and what became of it.
#[derive(Resource, Clone, Debug, Default)]
pub struct SceneLoad {
    /// The path as given.
    pub path: String,
    /// Why it could not be loaded (missing, malformed, unsupported), once known.
    pub error: Option<String>,
}

/// Turns failed glTF loads into one clear error in the log and in [`SceneLoad`] (shown on screen
/// by the viewer); the app keeps running with whatever else it has.
pub fn report_scene_load_failures(
    mut failures: MessageReader<bevy::asset::AssetLoadFailedEvent<bevy::gltf::Gltf>>,
    mut scene_failures: MessageReader<
        bevy::asset::AssetLoadFailedEvent<bevy::world_serialization::WorldAsset>,
    >,
    mut load: ResMut<SceneLoad>,
) {
    let errors = failures
        .read()
        .map(|f| f.error.to_string())
        .chain(scene_failures.read().map(|f| f.error.to_string()));
    for error in errors {
        if load.error.is_none() {
            error!("could not load glTF scene '{}': {error}", load.path);
            load.error = Some(error);
        }
    }
}

/// A view of a scene from its BVH bounds: inside them, near one end of the longest horizontal
/// axis at a fifth of the height, looking along that axis.
pub fn framing(bvh: &bevy_traced_gi::scene::SceneBvh) -> Transform {
    let (min, max) = bvh.bounds();
    let (center, extent) = ((min + max) / 2.0, max - min);
    let along = if extent.x >= extent.z {
        Vec3::X * extent.x
    } else {
        Vec3::Z * extent.z
    };
    let eye = center + along * 0.4 - Vec3::Y * extent.y * 0.3;
    let target = center - along * 0.1 - Vec3::Y * extent.y * 0.1;
    Transform::from_translation(eye).looking_at(target, Vec3::Y)
}

/// The overlay's text (windowed examples only).
#[derive(Component)]
pub struct Overlay;

fn spawn_overlay(args: Res<ExampleArgs>, mut commands: Commands) {
    if args.headless {
        return;
    }
    commands.spawn((
        Overlay,
        Text::new(""),
        TextFont {
            font_size: FontSize::Px(14.0),
            ..default()
        },
        Node {
            position_type: PositionType::Absolute,
            top: px(8),
            left: px(8),
            ..default()
        },
    ));
}

/// The GPU time of one GI pass, smoothed (`render/traced_gi/<pass>/elapsed_gpu`), where the
/// adapter has timestamp queries.
pub fn pass_gpu_ms(diagnostics: &DiagnosticsStore, pass: &str) -> Option<f64> {
    diagnostics
        .get(&DiagnosticPath::new(format!(
            "render/traced_gi/{pass}/elapsed_gpu"
        )))
        .and_then(|d| d.smoothed())
}

/// The overlay: the scene, the GI settings and their keys, what the scene has, the rays traced
/// and each GI pass's GPU time.
fn update_overlay(
    gi: Query<(Entity, &TracedGi)>,
    gi_stats: Res<TracedGiStats>,
    stats: Res<TracedGiSceneStats>,
    load: Option<Res<SceneLoad>>,
    diagnostics: Res<DiagnosticsStore>,
    mut text: Query<&mut Text, With<Overlay>>,
) {
    let (Ok((camera, gi)), Ok(mut text)) = (gi.single(), text.single_mut()) else {
        return;
    };
    let mut s = match load.as_ref().and_then(|l| l.error.as_ref().map(|e| (l, e))) {
        Some((load, e)) => format!("could not load {}: {e}\n", load.path),
        None => format!(
            "{}{} triangles, {} BVH builds\n",
            load.map(|l| format!("{}: ", l.path)).unwrap_or_default(),
            stats.triangles,
            stats.bvh_builds
        ),
    };
    s += &format!(
        "GI {} (G) | view {:?} (V) | {} rays/px ([ ]) | trace {:?} | filter {:?} | near field {:?} (N)\n",
        if gi.enabled { "on" } else { "off" },
        gi.debug_view,
        gi.clamped_rays_per_pixel(),
        gi.trace_resolution,
        gi.filter,
        gi.near_field.occlusion
    );
    let frame = gi_stats.last_frame();
    if let Some(view) = frame.view(camera) {
        s += &format!(
            "scene has: {} | {} rays, {} shadow rays per frame | passes: {}\n",
            view.features.names().join(", "),
            frame.rays,
            frame.shadow_rays,
            frame.passes_run(camera).join(", ")
        );
        if !view.far_field_traced {
            s += "far field: nothing gives light (no lights, emission or sky): not traced, 0\n";
        }
    }
    let near_field = match gi.near_field.occlusion {
        NearFieldOcclusion::Hbao { .. } => "hbao",
        NearFieldOcclusion::RayTraced { .. } => "ray_traced_ao",
    };
    for pass in [near_field, "far_trace", "far_filter", "composite"] {
        s += &match pass_gpu_ms(&diagnostics, pass) {
            Some(ms) => format!("{pass}: {ms:.2} ms GPU\n"),
            None => {
                format!("{pass}: no GPU timing (adapter lacks timestamp queries, or not run)\n")
            }
        };
    }
    text.0 = s;
}

/// `--check` on the Cornell box ([`bleeding_check`]).
pub struct BleedingCheckPlugin;

impl Plugin for BleedingCheckPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<BleedingCheck>()
            .add_systems(Update, bleeding_check);
    }
}

/// Where `--check` is: frames since the scene's BVH arrived, and what it has captured.
#[derive(Resource, Default)]
struct BleedingCheck {
    /// Frames since the app started (the check gives up after [`CHECK_GIVE_UP_FRAMES`]).
    all_frames: u32,
    frames: u32,
    stage: CheckStage,
    /// The GI-on capture, the passes that ran for it and its frame's rays.
    on: Option<(Captured, Vec<&'static str>, u64)>,
    off: Option<Captured>,
}

#[derive(Default, PartialEq, Eq, Clone, Copy, Debug)]
enum CheckStage {
    /// Rendering with GI on until the filter has settled.
    #[default]
    Settling,
    /// Waiting for the GI-on screenshot.
    CapturingOn,
    /// Rendering with GI off for a few frames.
    SwitchingOff,
    /// Waiting for the GI-off screenshot.
    CapturingOff,
    /// Reported.
    Done,
}

/// Frames after which the check reports FAIL if it has not finished (no BVH, no capture).
const CHECK_GIVE_UP_FRAMES: u32 = 3000;

/// Frames the check renders with GI off before its capture (the composite switches at once;
/// a few frames let any pipelined frame drain).
const CHECK_OFF_FRAMES: u32 = 8;

/// `--check`: after `--frames` frames (30 by default) with the scene's BVH built, captures the
/// view with GI on, then with GI off, and compares the floor beside the red wall: GI must redden
/// it (redness R/(G+B), on over off, > 1.05, as `tests/gi_cornell.rs` asks), the image must not be
/// black, and the far trace must have run. Reports one line starting `TRACED_GI_CHECK PASS` or
/// `TRACED_GI_CHECK FAIL`: in the log, natively on stdout (and the exit code), on the web also as
/// the page's title, where `web/check.py` reads it. GI is switched back on afterwards.
#[allow(clippy::too_many_arguments)]
fn bleeding_check(
    args: Res<ExampleArgs>,
    mut check: ResMut<BleedingCheck>,
    scene: Res<TracedGiSceneStats>,
    gi_stats: Res<TracedGiStats>,
    frames: Res<bevy::diagnostic::FrameCount>,
    diagnostics: Res<DiagnosticsStore>,
    adapter: Option<Res<bevy::render::renderer::RenderAdapterInfo>>,
    mut cameras: Query<(
        Entity,
        &Camera,
        &GlobalTransform,
        &RenderTarget,
        &mut TracedGi,
    )>,
    mut commands: Commands,
    mut exit: MessageWriter<AppExit>,
) {
    if !args.check || check.stage == CheckStage::Done {
        return;
    }
    check.all_frames += 1;
    if check.all_frames > CHECK_GIVE_UP_FRAMES {
        let stage = std::mem::replace(&mut check.stage, CheckStage::Done);
        report_check(&format!(
            "TRACED_GI_CHECK FAIL not finished after {CHECK_GIVE_UP_FRAMES} frames (stage \
             {stage:?}, {} BVH builds)",
            scene.bvh_builds
        ));
        #[cfg(not(target_arch = "wasm32"))]
        exit.write(AppExit::error());
        return;
    }
    if scene.bvh_builds == 0 {
        return;
    }
    let Ok((camera, cam, transform, target, mut gi)) = cameras.single_mut() else {
        return;
    };
    check.frames += 1;
    let screenshot = || match target {
        RenderTarget::Image(image) => Screenshot::image(image.handle.clone()),
        _ => Screenshot::primary_window(),
    };
    match check.stage {
        CheckStage::Settling if check.frames >= args.frames.unwrap_or(30) => {
            let frame = gi_stats.last_frame();
            check.on = None;
            let (passes, rays) = (frame.passes_run(camera), frame.rays);
            commands.spawn(screenshot()).observe(
                move |captured: On<ScreenshotCaptured>, mut check: ResMut<BleedingCheck>| {
                    check.on = Some((Captured::of(captured.image.clone()), passes.clone(), rays));
                },
            );
            check.stage = CheckStage::CapturingOn;
        }
        CheckStage::CapturingOn if check.on.is_some() => {
            gi.enabled = false;
            check.frames = 0;
            check.stage = CheckStage::SwitchingOff;
        }
        CheckStage::SwitchingOff if check.frames >= CHECK_OFF_FRAMES => {
            commands.spawn(screenshot()).observe(
                |captured: On<ScreenshotCaptured>, mut check: ResMut<BleedingCheck>| {
                    check.off = Some(Captured::of(captured.image.clone()));
                },
            );
            check.stage = CheckStage::CapturingOff;
        }
        CheckStage::CapturingOff if check.off.is_some() => {
            gi.enabled = true;
            check.stage = CheckStage::Done;
            let (Some((on, passes, rays)), Some(off)) = (check.on.take(), check.off.take()) else {
                return;
            };
            let pixel = cam
                .world_to_viewport(transform, FLOOR_BY_RED_WALL)
                .ok()
                .zip(cam.logical_viewport_size())
                .map(|(p, size)| (p * on.width as f32 / size.x).as_uvec2());
            let adapter = adapter
                .map(|a| format!("{} ({:?})", a.name, a.backend))
                .unwrap_or_default();
            let gpu_ms: Vec<String> = ["far_trace", "far_filter", "composite"]
                .iter()
                .filter_map(|p| pass_gpu_ms(&diagnostics, p).map(|ms| format!("{p}={ms:.2}ms")))
                .collect();
            let (result, detail) = match pixel {
                None => (
                    false,
                    "the floor by the red wall is not in view".to_string(),
                ),
                Some(p) => {
                    let (red_on, red_off) = (
                        redness(on.mean_rgb(p.x, p.y, 2)),
                        redness(off.mean_rgb(p.x, p.y, 2)),
                    );
                    let bleeding = red_on / red_off.max(1e-6);
                    let luminance = on.mean_luminance();
                    let traced = passes.contains(&"far_trace") && rays > 0;
                    let verdict = if !bleeding.is_finite() || bleeding <= 1.05 {
                        Err(format!("no colour bleeding (ratio {bleeding:.3} ≤ 1.05)"))
                    } else if !luminance.is_finite() || luminance <= 0.01 {
                        Err(format!(
                            "the image is black (mean luminance {luminance:.4})"
                        ))
                    } else if !traced {
                        Err(format!(
                            "the far trace did not run (passes {passes:?}, {rays} rays)"
                        ))
                    } else {
                        Ok(())
                    };
                    let measured = format!(
                        "bleeding={bleeding:.3} (floor redness {red_on:.3} with GI, {red_off:.3} without) \
                         mean_luminance={luminance:.3} rays_per_frame={rays} passes={} gpu[{}]",
                        passes.join(","),
                        gpu_ms.join(" ")
                    );
                    match verdict {
                        Ok(()) => (true, measured),
                        Err(why) => (false, format!("{why}; {measured}")),
                    }
                }
            };
            let line = format!(
                "TRACED_GI_CHECK {} adapter=\"{adapter}\" size={}x{} frames={} {detail} \
                 scene_triangles={} gather_ms={:.1} bvh_build_ms={:.1} \
                 bvh_longest_frame_block_ms={:.1}",
                if result { "PASS" } else { "FAIL" },
                on.width,
                on.height,
                frames.0,
                scene.triangles,
                scene.last_gather_ms,
                scene.last_build_ms,
                scene.last_build_blocking_ms,
            );
            report_check(&line);
            #[cfg(not(target_arch = "wasm32"))]
            exit.write(if result {
                AppExit::Success
            } else {
                AppExit::error()
            });
            #[cfg(target_arch = "wasm32")]
            let _ = &mut exit;
        }
        _ => {}
    }
}

/// The check's line: in the log, on stdout natively, in the page's title on the web.
fn report_check(line: &str) {
    info!("{line}");
    #[cfg(not(target_arch = "wasm32"))]
    println!("{line}");
    #[cfg(target_arch = "wasm32")]
    if let Some(document) = web_sys::window().and_then(|w| w.document()) {
        document.set_title(line);
    }
}
