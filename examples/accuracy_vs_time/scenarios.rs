//! What a static sweep does not show: flicker over static frames, error while the camera moves,
//! and lag after a light changes.

use bevy::prelude::*;
use bevy_traced_gi::{
    DebugView,
    metrics::{LinearImage, relative_rmse, tonemapped},
};

use crate::bench::{Bench, Config, Truth};

/// Frames the flicker is measured over.
pub const FLICKER_FRAMES: usize = 32;
/// Frames between the poses of the camera path (where it is measured).
pub const FRAMES_PER_POSE: u32 = 8;
/// Poses the camera arrives at (and is measured at) after its start.
pub const POSES: u32 = 6;
/// Camera path: its step per frame, as a fraction of the scene's largest extent, and its turn
/// per frame (degrees).
const STEP_PER_FRAME: f32 = 0.0025;
const TURN_PER_FRAME_DEGREES: f32 = 0.25;
/// Frames measured after the light changes.
pub const LIGHT_FRAMES: u32 = 60;
/// Within this factor of the steady-state error counts as caught up.
pub const LAG_FACTOR: f64 = 1.1;

/// Mean |Iₜ − Iₜ₋₁| / mean I of the tonemapped final image over [`FLICKER_FRAMES`] static
/// frames of `config`, after it settles.
pub fn flicker(bench: &mut Bench, config: &Config) -> f64 {
    bench.settle(config);
    let mut previous = tonemapped(&bench.capture(DebugView::Final));
    let mut sum = 0.0;
    for _ in 0..FLICKER_FRAMES {
        let image = tonemapped(&bench.capture(DebugView::Final));
        sum += mean_abs_difference(&image, &previous) / mean(&image).max(1e-9);
        previous = image;
    }
    sum / FLICKER_FRAMES as f64
}

fn mean(image: &LinearImage) -> f64 {
    image
        .pixels
        .iter()
        .map(|p| f64::from(p.x + p.y + p.z) / 3.0)
        .sum::<f64>()
        / image.pixels.len().max(1) as f64
}

fn mean_abs_difference(a: &LinearImage, b: &LinearImage) -> f64 {
    a.pixels
        .iter()
        .zip(&b.pixels)
        .map(|(a, b)| f64::from((*a - *b).abs().element_sum()) / 3.0)
        .sum::<f64>()
        / a.pixels.len().max(1) as f64
}

/// The camera path: from the start pose, a fixed step sideways and a fixed turn per frame.
pub fn pose(bench: &Bench, frame: u32) -> Transform {
    let start = bench.start;
    let f = frame as f32;
    let step = STEP_PER_FRAME * bench.extent * f;
    let mut pose = start;
    pose.translation += start.right() * step;
    pose.rotate_y(-(TURN_PER_FRAME_DEGREES * f).to_radians());
    pose
}

/// The step per frame of the camera path, in metres, and its turn, in degrees.
pub fn path_description(bench: &Bench) -> String {
    format!(
        "{:.3} m sideways and {TURN_PER_FRAME_DEGREES}° of turn per frame, measured every \
         {FRAMES_PER_POSE} frames at {POSES} poses",
        STEP_PER_FRAME * bench.extent
    )
}

/// The references at each arrival pose of the path (`samples` paths per pixel each).
pub fn pose_references(bench: &mut Bench, samples: u32) -> Vec<Truth> {
    let truths = (1..=POSES)
        .map(|p| {
            let at = pose(bench, p * FRAMES_PER_POSE);
            bench.set_pose(at);
            bench.reference(&format!("pose {p}"), samples)
        })
        .collect();
    bench.set_pose(bench.start);
    truths
}

/// `config` settled at the start pose, then moved along the path: the relative RMSE of the
/// indirect irradiance on the frame the camera arrives at each pose.
pub fn moving_camera(bench: &mut Bench, config: &Config, truths: &[Truth]) -> Vec<f64> {
    bench.set_pose(bench.start);
    bench.gi().debug_view = DebugView::IndirectIrradiance;
    bench.settle(config);
    let mut errors = Vec::new();
    for frame in 1..=POSES * FRAMES_PER_POSE {
        let at = pose(bench, frame);
        bench.set_pose(at);
        if frame % FRAMES_PER_POSE == 0 {
            let image = bench.capture(DebugView::IndirectIrradiance);
            let truth = &truths[(frame / FRAMES_PER_POSE - 1) as usize];
            errors.push(relative_rmse(&image, &truth.irradiance));
        } else {
            bench.app.update();
        }
    }
    bench.set_pose(bench.start);
    errors
}

/// `config` settled at each pose of the path (the camera still): the error the moving camera's
/// arrival frames would show if the motion cost nothing, and the image it is measured on.
pub fn settled_at_poses(
    bench: &mut Bench,
    config: &Config,
    truths: &[Truth],
) -> Vec<(f64, LinearImage)> {
    let settled = (1..=POSES)
        .zip(truths)
        .map(|(p, truth)| {
            let at = pose(bench, p * FRAMES_PER_POSE);
            bench.set_pose(at);
            let error = bench.measure(truth, config).relative_rmse;
            (error, bench.capture(DebugView::IndirectIrradiance))
        })
        .collect();
    bench.set_pose(bench.start);
    settled
}

/// A change of the scene's lighting, and how to undo it.
pub enum LightStep {
    /// Point and spot lights moved sideways (their original transforms kept).
    Moved(Vec<(Entity, Transform)>),
    /// Directional lights turned about the vertical.
    Turned(Vec<(Entity, Transform)>),
    /// No punctual lights: every emissive material dimmed (their original emission kept).
    Dimmed(Vec<(AssetId<StandardMaterial>, LinearRgba)>),
}

/// Sideways move of point and spot lights, as a fraction of the scene's extent.
const LIGHT_MOVE: f32 = 0.15;
/// Turn of directional lights (degrees).
const LIGHT_TURN_DEGREES: f32 = 20.0;
/// What emitters are dimmed to where the scene has no punctual lights.
const EMITTER_DIMMING: f32 = 0.25;

impl LightStep {
    /// Changes the lighting: moves point/spot lights, else turns the sun, else dims emitters.
    pub fn apply(bench: &mut Bench) -> Self {
        let extent = bench.extent;
        let world = bench.app.world_mut();
        let mut local = world
            .query_filtered::<(Entity, &mut Transform), Or<(With<PointLight>, With<SpotLight>)>>();
        let moved: Vec<(Entity, Transform)> = local
            .iter_mut(world)
            .map(|(e, mut t)| {
                let old = *t;
                t.translation.x += LIGHT_MOVE * extent;
                (e, old)
            })
            .collect();
        if !moved.is_empty() {
            return Self::Moved(moved);
        }
        let mut sun = world.query_filtered::<(Entity, &mut Transform), With<DirectionalLight>>();
        let turned: Vec<(Entity, Transform)> = sun
            .iter_mut(world)
            .map(|(e, mut t)| {
                let old = *t;
                t.rotate(Quat::from_rotation_y(LIGHT_TURN_DEGREES.to_radians()));
                (e, old)
            })
            .collect();
        if !turned.is_empty() {
            return Self::Turned(turned);
        }
        let mut materials = world.resource_mut::<Assets<StandardMaterial>>();
        let ids: Vec<_> = materials.ids().collect();
        let mut dimmed = Vec::new();
        for id in ids {
            if let Some(mut m) = materials.get_mut(id)
                && m.emissive.to_vec3().max_element() > 0.0
            {
                dimmed.push((id, m.emissive));
                m.emissive *= EMITTER_DIMMING;
            }
        }
        Self::Dimmed(dimmed)
    }

    pub fn undo(self, bench: &mut Bench) {
        let world = bench.app.world_mut();
        match self {
            Self::Moved(saved) | Self::Turned(saved) => {
                for (e, t) in saved {
                    *world.get_mut::<Transform>(e).unwrap() = t;
                }
            }
            Self::Dimmed(saved) => {
                let mut materials = world.resource_mut::<Assets<StandardMaterial>>();
                for (id, emissive) in saved {
                    if let Some(mut m) = materials.get_mut(id) {
                        m.emissive = emissive;
                    }
                }
            }
        }
    }

    pub fn describe(&self, extent: f32) -> String {
        match self {
            Self::Moved(l) => format!(
                "{} point/spot light(s) moved {:.2} m sideways",
                l.len(),
                LIGHT_MOVE * extent
            ),
            Self::Turned(l) => format!(
                "{} directional light(s) turned {LIGHT_TURN_DEGREES}° about the vertical",
                l.len()
            ),
            Self::Dimmed(m) => format!(
                "{} emissive material(s) dimmed to {EMITTER_DIMMING} (no punctual lights)",
                m.len()
            ),
        }
    }
}

/// The reference after the light step (then undone).
pub fn light_step_reference(bench: &mut Bench, samples: u32) -> (Truth, String) {
    let step = LightStep::apply(bench);
    let description = step.describe(bench.extent);
    let truth = bench.reference("light step", samples);
    step.undo(bench);
    bench.app.update();
    (truth, description)
}

/// Frames from the change to where the steady state is measured: past the world cache's ramp
/// (its cap is back at 32 samples 78 samples after a change) and the history's 32 frames.
pub const STEADY_AFTER: u32 = 128;
/// Frames the steady state is the mean error of (one frame's error is as noisy as the lag's
/// 1.1× is wide).
pub const STEADY_FRAMES: u32 = 16;

/// The light-step response of a configuration over the rounds: settled, the light changed,
/// then the error against the changed scene's reference on each of [`LIGHT_FRAMES`] frames,
/// and its steady state (the mean error of [`STEADY_FRAMES`] frames from [`STEADY_AFTER`]),
/// each the mean over the rounds; and each round's own lag.
pub struct LightResponse {
    pub errors: Vec<f64>,
    pub steady: f64,
    pub round_lags: Vec<Option<usize>>,
}

impl LightResponse {
    /// The mean of the rounds' responses, keeping each round's lag.
    fn mean(rounds: &[Round]) -> Self {
        let n = rounds.len().max(1) as f64;
        let errors = (0..LIGHT_FRAMES as usize)
            .map(|f| rounds.iter().map(|r| r.errors[f]).sum::<f64>() / n)
            .collect();
        Self {
            errors,
            steady: rounds.iter().map(|r| r.steady).sum::<f64>() / n,
            round_lags: rounds.iter().map(|r| lag(&r.errors, r.steady)).collect(),
        }
    }

    pub fn peak(&self) -> f64 {
        self.errors.iter().copied().fold(0.0, f64::max)
    }

    /// Peak, steady state and lag in words (what the report and `--light-step` print).
    pub fn summary(&self) -> String {
        let frames = |l: Option<usize>| l.map_or("—".to_string(), |l| l.to_string());
        format!(
            "peak {:.3}, steady {:.3}, within {LAG_FACTOR}× from frame {} (mean of {} rounds;              the rounds' own: {}; —: not within {LIGHT_FRAMES} frames)",
            self.peak(),
            self.steady,
            frames(self.lag()),
            self.round_lags.len(),
            self.round_lags
                .iter()
                .map(|&l| frames(l))
                .collect::<Vec<_>>()
                .join(", ")
        )
    }

    /// Frames after the change from which the mean error stays within [`LAG_FACTOR`] × the
    /// mean steady state.
    pub fn lag(&self) -> Option<usize> {
        lag(&self.errors, self.steady)
    }
}

/// Frames after the change from which `errors` stay within [`LAG_FACTOR`] × `steady`.
fn lag(errors: &[f64], steady: f64) -> Option<usize> {
    let limit = LAG_FACTOR * steady;
    match errors.iter().rposition(|&e| e > limit) {
        None => Some(1),
        Some(i) if i + 1 < errors.len() => Some(i + 2),
        Some(_) => None,
    }
}

/// One round's light step: the error per frame and the steady state.
struct Round {
    errors: Vec<f64>,
    steady: f64,
}

/// The light-step responses of `configs`, measured in `rounds` rounds (alternating order, as
/// the timing is).
pub fn light_responses(
    bench: &mut Bench,
    configs: &[Config],
    after: &Truth,
    rounds: u32,
) -> Vec<LightResponse> {
    let mut measured: Vec<Vec<Round>> = configs.iter().map(|_| Vec::new()).collect();
    for round in 0..rounds {
        let mut order: Vec<usize> = (0..configs.len()).collect();
        if round % 2 == 1 {
            order.reverse();
        }
        for i in order {
            measured[i].push(light_round(bench, &configs[i], after));
        }
    }
    measured.iter().map(|r| LightResponse::mean(r)).collect()
}

fn light_round(bench: &mut Bench, config: &Config, after: &Truth) -> Round {
    bench.gi().debug_view = DebugView::IndirectIrradiance;
    bench.settle(config);
    let step = LightStep::apply(bench);
    let error = |bench: &mut Bench| {
        let image = bench.capture(DebugView::IndirectIrradiance);
        relative_rmse(&image, &after.irradiance)
    };
    let errors: Vec<f64> = (0..LIGHT_FRAMES).map(|_| error(bench)).collect();
    for _ in LIGHT_FRAMES..STEADY_AFTER {
        bench.app.update();
    }
    let steady = (0..STEADY_FRAMES).map(|_| error(bench)).sum::<f64>() / f64::from(STEADY_FRAMES);
    step.undo(bench);
    bench.app.update();
    Round { errors, steady }
}
