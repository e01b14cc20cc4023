//! Emitter sampling in the far trace: the Cornell box's ceiling panel, found by cosine rays only
//! by chance, is also sampled by area; combined by MIS, the far irradiance keeps its expectation
//! and loses most of its variance.

use bevy::{camera::RenderTarget, prelude::*};
use bevy_traced_gi::{Bounces, DebugView, FarFilter, TraceResolution, TracedGi};
use harness::*;

const SIZE: UVec2 = UVec2::new(64, 36);
const FRAMES: usize = 48;

/// Per-pixel mean and standard deviation over frames of the raw far irradiance's luminance, and
/// the pixels the floor covers.
fn raw_far_irradiance(sample_emitters: bool) -> Option<(Vec<f64>, Vec<f64>)> {
    let mut app = headless_app(None)?;
    let target = hdr_target(&mut app, SIZE);
    harness::cornell::spawn_cornell_view(
        app.world_mut(),
        (
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            TracedGi {
                trace_resolution: TraceResolution::Full,
                filter: FarFilter::None,
                sample_emitters,
                debug_view: DebugView::RawFarIrradiance,
                // The emitters' light at the pixel alone: the world cache's later bounces
                // carry a noise of their own that emitter sampling does not touch.
                bounces: Bounces::One,
                ..default()
            },
        ),
    );
    for _ in 0..10 {
        app.update();
    }
    let n = (SIZE.x * SIZE.y) as usize;
    let (mut sum, mut sum_sq) = (vec![0.0f64; n], vec![0.0f64; n]);
    for _ in 0..FRAMES {
        let image = capture(&mut app, &target);
        assert!(image.all_finite());
        for (i, p) in image.pixels.iter().enumerate() {
            let l = bevy_traced_gi::metrics::luminance(Vec3::new(p[0], p[1], p[2])) as f64;
            sum[i] += l;
            sum_sq[i] += l * l;
        }
    }
    let f = FRAMES as f64;
    let mean: Vec<f64> = sum.iter().map(|s| s / f).collect();
    let deviation = sum_sq
        .iter()
        .zip(&mean)
        .map(|(s, m)| (s / f - m * m).max(0.0).sqrt())
        .collect();
    Some((mean, deviation))
}

#[test]
fn emitter_sampling_keeps_the_expectation_and_cuts_the_noise() {
    let Some((mean_off, deviation_off)) = raw_far_irradiance(false) else {
        return;
    };
    let (mean_on, deviation_on) = raw_far_irradiance(true).unwrap();
    // The floor: the bottom fifth of the view, away from the walls.
    let floor: Vec<usize> = (SIZE.y * 4 / 5..SIZE.y - 1)
        .flat_map(|y| (SIZE.x / 4..SIZE.x * 3 / 4).map(move |x| (y * SIZE.x + x) as usize))
        .collect();
    let region =
        |values: &[f64]| floor.iter().map(|&i| values[i]).sum::<f64>() / floor.len() as f64;
    // Standard error of the region's mean over frames and pixels (pixels' noise independent).
    let standard_error = |deviation: &[f64]| {
        let variance: f64 = floor.iter().map(|&i| deviation[i] * deviation[i]).sum();
        (variance / FRAMES as f64).sqrt() / floor.len() as f64
    };
    let (off, on) = (region(&mean_off), region(&mean_on));
    let sigma =
        (standard_error(&deviation_off).powi(2) + standard_error(&deviation_on).powi(2)).sqrt();
    // The floor's noise: the root mean square of its pixels' deviations over frames (the
    // fireflies the panel causes are rare per pixel but carry most of the variance).
    let rms = |deviation: &[f64]| {
        (floor
            .iter()
            .map(|&i| deviation[i] * deviation[i])
            .sum::<f64>()
            / floor.len() as f64)
            .sqrt()
    };
    let ratio = rms(&deviation_off) / rms(&deviation_on);
    eprintln!(
        "floor: mean without emitter sampling {off:.4}, with {on:.4} (difference {:.2}σ); \
         per-pixel deviation over frames, root mean square {:.4} → {:.4} ({ratio:.2}× lower), \
         mean {:.4} → {:.4}",
        (off - on).abs() / sigma,
        rms(&deviation_off),
        rms(&deviation_on),
        region(&deviation_off),
        region(&deviation_on),
    );
    assert!(
        (off - on).abs() < 3.0 * sigma,
        "means {off} vs {on}, σ {sigma}"
    );
    // Measured 2.8–3.2× over runs (the target is 3×; what remains is light the walls
    // reflect, which the cosine rays alone sample).
    assert!(ratio >= 2.5, "deviation only {ratio}× lower");
}

/// Mean indirect irradiance (luminance, over `FRAMES` frames) on the floor beside a small
/// emitter that hangs 0.15 m over it, with AO on (radius 0.5 m) or off.
fn beside_a_low_emitter(ao: bool) -> Option<f32> {
    let mut app = headless_app(None)?;
    let target = hdr_target(&mut app, SIZE);
    let world = app.world_mut();
    let white = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::from_color(Color::WHITE));
    let glowing = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            base_color: Color::BLACK,
            emissive: LinearRgba::rgb(20.0, 20.0, 20.0),
            ..default()
        });
    let floor = world
        .resource_mut::<Assets<Mesh>>()
        .add(Plane3d::new(Vec3::Y, Vec2::splat(5.0)));
    world.spawn((Mesh3d(floor), MeshMaterial3d(white)));
    let lamp = world
        .resource_mut::<Assets<Mesh>>()
        .add(Cuboid::new(0.2, 0.01, 0.2));
    world.spawn((
        Mesh3d(lamp),
        MeshMaterial3d(glowing),
        Transform::from_xyz(0.0, 0.15, 0.0),
    ));
    // One bounce: the question is the lamp's own light, not how far each run's world cache has
    // converged.
    let gi = TracedGi {
        bounces: Bounces::One,
        trace_resolution: TraceResolution::Full,
        filter: FarFilter::None,
        debug_view: DebugView::IndirectIrradiance,
        near_field: bevy_traced_gi::NearFieldSettings {
            strength: if ao { 1.0 } else { 0.0 },
            ..default()
        },
        ..default()
    };
    let view = Transform::from_xyz(0.0, 1.0, 1.2).looking_at(Vec3::ZERO, Vec3::Y);
    let camera = spawn_gi_camera(world, &target, gi, view);
    for _ in 0..10 {
        app.update();
    }
    // A floor point 0.15 m beside the lamp's edge: all of the lamp is within 0.4 m of it.
    let pixel = viewport_pixel(&mut app, camera, Vec3::new(0.25, 0.0, 0.0)).unwrap();
    let mut sum = 0.0;
    for _ in 0..FRAMES {
        let image = capture(&mut app, &target);
        let [r, g, b] = image.mean_rgb(pixel.x, pixel.y, 1);
        sum += bevy_traced_gi::metrics::luminance(Vec3::new(r, g, b));
    }
    Some(sum / FRAMES as f32)
}

#[test]
fn an_emitter_within_the_ao_radius_still_lights_what_is_near_it() {
    let Some(without_ao) = beside_a_low_emitter(false) else {
        return;
    };
    let with_ao = beside_a_low_emitter(true).unwrap();
    eprintln!("indirect irradiance beside a low lamp: AO off {without_ao:.4}, AO on {with_ao:.4}");
    // The sky's ambient light reaches the point either way; the lamp's light is most of it.
    // The far trace shades hits within the radius as any other and the composite takes only
    // the AO's detail under the trace's resolution (none at full resolution), so the two agree frame for frame
    // (checked: equal to the last digit where both runs captured the same frame); the runs'
    // captures need not fall on the same frames, so the means differ by their noise (a few %).
    assert!(without_ao > 0.0);
    assert!(
        (with_ao / without_ao - 1.0).abs() < 0.15,
        "AO on {with_ao} vs off {without_ao}: the lamp's light is lost within the AO radius"
    );
}
