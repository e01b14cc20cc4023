//! What every example shares: command-line flags, a windowed or headless app, and the
//! screenshot-then-exit that lets examples run on a machine without a display.

use std::path::PathBuf;

use bevy::{
    app::ScheduleRunnerPlugin,
    camera::{Hdr, RenderTarget},
    prelude::*,
    render::{
        render_resource::TextureFormat,
        view::screenshot::{Screenshot, save_to_disk},
    },
};
use bevy_traced_gi::{DebugView, FarFilter, NearFieldOcclusion, TracedGi, TracedGiPlugin};

/// What the command line asked for: `--headless`, `--frames N`, `--screenshot PATH`,
/// `--size WxH`, `--no-gi`, `--debug VIEW` (an index into `DebugView::ALL`), `--rays N`, and
/// positional arguments (`--help` lists them).
#[derive(Resource, Clone, Debug)]
pub struct ExampleArgs {
    pub headless: bool,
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
        let flags: Flags = argh::from_env();
        ExampleArgs {
            headless: flags.headless,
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
                        ..default()
                    }),
                    ..default()
                })
                .set(assets),
        );
    }
    app.insert_resource(args.clone())
        .add_plugins(TracedGiPlugin)
        .add_systems(Update, (screenshot_and_exit, gi_keys));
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

/// A camera ready for GI: HDR, no MSAA (deferred), the flags' settings.
pub fn gi_camera(args: &ExampleArgs, images: &mut Assets<Image>) -> impl Bundle {
    (
        Camera3d::default(),
        Hdr,
        Msaa::Off,
        traced_gi(args),
        render_target(args, images).unwrap_or_default(),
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
    let root = bvh.nodes[0];
    let (min, max) = (Vec3::from(root.min), Vec3::from(root.max));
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
