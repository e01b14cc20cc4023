//! What every example shares: command-line flags, a windowed or headless app, and the
//! screenshot-then-exit that lets examples run on a machine without a display.
#![allow(dead_code)]

use std::path::PathBuf;

use bevy::{
    app::ScheduleRunnerPlugin,
    camera::RenderTarget,
    prelude::*,
    render::{
        RenderPlugin,
        render_resource::TextureFormat,
        view::screenshot::{Screenshot, save_to_disk},
    },
    window::ExitCondition,
    winit::WinitPlugin,
};

/// `--headless`, `--frames N`, `--screenshot PATH`, `--size WxH`, and positional arguments.
#[derive(Resource, Clone, Debug)]
pub struct ExampleArgs {
    pub headless: bool,
    pub frames: Option<u32>,
    pub screenshot: Option<PathBuf>,
    pub size: UVec2,
    pub positional: Vec<String>,
}

impl ExampleArgs {
    pub fn parse() -> Self {
        let mut args = ExampleArgs {
            headless: false,
            frames: None,
            screenshot: None,
            size: UVec2::new(640, 360),
            positional: Vec::new(),
        };
        let mut it = std::env::args().skip(1);
        while let Some(a) = it.next() {
            match a.as_str() {
                "--headless" => args.headless = true,
                "--frames" => args.frames = it.next().and_then(|v| v.parse().ok()),
                "--screenshot" => args.screenshot = it.next().map(PathBuf::from),
                "--size" => {
                    if let Some((w, h)) = it.next().as_deref().and_then(|v| v.split_once('x')) {
                        args.size = UVec2::new(w.parse().unwrap_or(640), h.parse().unwrap_or(360));
                    }
                }
                _ => args.positional.push(a),
            }
        }
        args
    }
}

/// An app with a window, or (`--headless`) one that renders into an image and exits.
pub fn example_app(args: &ExampleArgs, title: &str) -> App {
    let mut app = App::new();
    let render = RenderPlugin {
        synchronous_pipeline_compilation: args.headless,
        ..default()
    };
    if args.headless {
        app.add_plugins(
            DefaultPlugins
                .set(WindowPlugin {
                    primary_window: None,
                    exit_condition: ExitCondition::DontExit,
                    ..default()
                })
                .set(render)
                .disable::<WinitPlugin>(),
        )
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
                .set(render),
        );
    }
    app.insert_resource(args.clone())
        .add_systems(Update, screenshot_and_exit);
    app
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
