//! Multi-bounce GI through the world cache (`src/gi/world_cache`): analytic furnaces and the
//! integrating sphere reach the sum of all bounces; light does not leak through a thin wall;
//! the cache follows a light switched off and on; expired cells give their slots to new ones;
//! an empty cache gives the one-bounce image exactly; the cache's memory and counters are
//! reported.

use bevy::{camera::RenderTarget, diagnostic::FrameCount, light::GlobalAmbientLight, prelude::*};
use bevy_traced_gi::{
    Bounces, DebugView, NearFieldSettings, TracedGi, WorldCacheSettings,
    render::stats::TracedGiStats,
};
use harness::*;

/// Bevy's default camera exposure (EV100 9.7).
fn default_exposure() -> f32 {
    2f32.powf(-9.7) / 1.2
}

/// Multi-bounce far irradiance as the analytic checks read it: raw (the filter adds nothing to
/// a constant), cosine rays only (exact where every direction sees the same radiance), no near
/// field (every far ray counts), and an update budget that covers every cell each frame (the
/// spheres' 20,000 cells are 5 frames of the default budget: their steady state is the same,
/// reached later).
fn raw_far(bounces: Bounces) -> TracedGi {
    TracedGi {
        debug_view: DebugView::RawFarIrradiance,
        sample_emitters: false,
        bounces,
        world_cache: WorldCacheSettings {
            updates_per_frame: 32_768,
            ..default()
        },
        near_field: NearFieldSettings {
            strength: 0.0,
            ..default()
        },
        ..default()
    }
}

/// The mean of an image's red channel (the analytic checks' grey light, unmapped).
fn mean_red(image: &Captured) -> f32 {
    image.pixels.iter().map(|p| p[0]).sum::<f32>() / image.pixels.len() as f32
}

/// A scene, a camera with `gi` looking at it, and the mean red channel of its image every
/// `every` frames up to `frames` (with the frame it was taken at).
fn means_over_frames(
    spawn: impl FnOnce(&mut World),
    camera: Transform,
    gi: TracedGi,
    frames: u32,
    every: u32,
) -> Option<(App, Vec<(u32, f32)>)> {
    let mut app = headless_app(None)?;
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, UVec2::new(32, 32));
    spawn(app.world_mut());
    app.world_mut().spawn((
        linear_hdr_camera(),
        RenderTarget::Image(target.clone().into()),
        camera,
        gi,
    ));
    let mut means = Vec::new();
    loop {
        let image = capture(&mut app, &target);
        let frame = app.world().resource::<FrameCount>().0;
        let mean = mean_red(&image);
        means.push((frame, mean));
        if frame >= frames {
            return Some((app, means));
        }
        for _ in 1..every {
            app.update();
        }
    }
}

/// The first frame from which every later mean is within `tolerance` of `expected`.
fn settled(means: &[(u32, f32)], expected: f32, tolerance: f32) -> Option<u32> {
    let last_out = means
        .iter()
        .rposition(|(_, m)| (m - expected).abs() > tolerance * expected);
    match last_out {
        None => means.first().map(|m| m.0),
        Some(i) => means.get(i + 1).map(|m| m.0),
    }
}

/// Analytic: in a closed sphere whose walls emit L with albedo a, all bounces together give
/// E/π = L / (1 − a): 1.0 at a = 0.5 and 2.5 at a = 0.8, where one bounce gives L(1 + a), 25%
/// and 64% low. The multi-bounce far field settles within 2% of it; the frames it takes to
/// get within 1% are logged (a cell's average of 32 samples closes the gap by α(1 − a) a
/// frame: slowest at a = 0.8).
#[test]
fn furnace_reaches_the_sum_of_all_bounces() {
    for (albedo, frames) in [(0.5f32, 120), (0.8, 480)] {
        let Some((_, means)) = means_over_frames(
            |world| spawn_furnace_with(world, Vec3::ZERO, albedo, 0.5),
            Transform::from_xyz(0.0, 0.0, 2.0).looking_at(Vec3::ZERO, Vec3::Y),
            raw_far(Bounces::Multi),
            frames,
            20,
        ) else {
            return;
        };
        let expected = 0.5 / (1.0 - albedo);
        let last = means.last().unwrap().1;
        eprintln!(
            "furnace a = {albedo}: E/π {last:.4} at frame {} (expected {expected:.4}, one bounce \
             {:.4}); settled within 2% from frame {:?}, 1% from {:?}; means {:?}",
            means.last().unwrap().0,
            0.5 * (1.0 + albedo),
            settled(&means, expected, 0.02),
            settled(&means, expected, 0.01),
            means
                .iter()
                .step_by(4)
                .map(|(f, m)| format!("{f}: {m:.3}"))
                .collect::<Vec<_>>()
        );
        assert!(
            settled(&means, expected, 0.02).is_some(),
            "a = {albedo}: {last} vs {expected}"
        );
    }
}

/// Cells expire: a cache with room for one furnace's cells serves a second furnace once the
/// camera has moved there, because the first one's cells, no longer looked up, give their slots
/// to the second's after their lifetime (no pass frees them: lookups take expired slots over).
/// Both reach the analytic E/π = L / (1 − a) within 2%, and together they held more live cells
/// than the cache has slots.
#[test]
fn expired_cells_give_their_slots_to_new_ones() {
    let slots = 1u32 << 15;
    let Some(mut app) = headless_app(None) else {
        return;
    };
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, UVec2::new(32, 32));
    let (first, second) = (Vec3::ZERO, Vec3::new(100.0, 0.0, 0.0));
    spawn_furnace_with(app.world_mut(), first, 0.5, 0.5);
    spawn_furnace_with(app.world_mut(), second, 0.5, 0.5);
    let look_at = |centre: Vec3| {
        Transform::from_translation(centre + Vec3::new(0.0, 0.0, 2.0)).looking_at(centre, Vec3::Y)
    };
    let camera = app
        .world_mut()
        .spawn((
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            look_at(first),
            TracedGi {
                world_cache: WorldCacheSettings {
                    slots,
                    lifetime: 16,
                    ..raw_far(Bounces::Multi).world_cache
                },
                ..raw_far(Bounces::Multi)
            },
        ))
        .id();
    let settle = |app: &mut App| {
        for _ in 0..160 {
            app.update();
        }
        let image = capture(app, &target);
        let mean = mean_red(&image);
        let cells = app
            .world()
            .resource::<TracedGiStats>()
            .last_frame()
            .world_cache_cells;
        (mean, cells)
    };
    let (first_mean, first_cells) = settle(&mut app);
    *app.world_mut().get_mut::<Transform>(camera).unwrap() = look_at(second);
    let (second_mean, second_cells) = settle(&mut app);
    eprintln!(
        "two furnaces, {slots} slots: E/π {first_mean:.4} with {first_cells} live cells, then          {second_mean:.4} with {second_cells} (expected 1.0, one bounce 0.75)"
    );
    assert!(
        first_cells + second_cells > u64::from(slots),
        "the furnaces fit side by side: {first_cells} + {second_cells} cells"
    );
    for mean in [first_mean, second_mean] {
        assert!(
            (mean - 1.0).abs() < 0.02,
            "{first_mean}, then {second_mean}"
        );
    }
}

/// A sphere of radius `r` turned inside out (its inside faces the centre), albedo `albedo`.
fn spawn_hollow_sphere(world: &mut World, r: f32, albedo: f32) {
    let mesh = world
        .resource_mut::<Assets<Mesh>>()
        .add(inside_out_sphere(r));
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            base_color: Color::linear_rgb(albedo, albedo, albedo),
            ..default()
        });
    world.spawn((Mesh3d(mesh), MeshMaterial3d(material)));
}

/// Analytic: an integrating sphere of radius R and albedo a with a point light of intensity I
/// (candela) at its centre: the walls get E = I / (R² (1 − a)) in all, I / R² of it direct, so
/// the far field (the indirect part) is E_d · a / (1 − a). The multi-bounce far field settles
/// within 3% of it.
#[test]
fn integrating_sphere_gets_i_over_r2_one_minus_a() {
    let (r, albedo, lumens) = (3.0f32, 0.5f32, 120_000.0f32);
    let candela = lumens / (4.0 * std::f32::consts::PI);
    let direct = candela / (r * r) * default_exposure();
    let expected_indirect = direct * albedo / (1.0 - albedo) / std::f32::consts::PI;
    let Some((_, means)) = means_over_frames(
        |world| {
            spawn_hollow_sphere(world, r, albedo);
            world.spawn((
                PointLight {
                    intensity: lumens,
                    range: 100.0,
                    radius: 0.0,
                    shadow_maps_enabled: false,
                    ..default()
                },
                Transform::IDENTITY,
            ));
        },
        Transform::from_xyz(0.0, 0.0, 1.0).looking_at(Vec3::new(0.0, -0.5, -3.0), Vec3::Y),
        raw_far(Bounces::Multi),
        160,
        20,
    ) else {
        return;
    };
    let last = means.last().unwrap().1;
    let total = direct / std::f32::consts::PI + last;
    let expected_total = direct / std::f32::consts::PI / (1.0 - albedo);
    eprintln!(
        "integrating sphere: indirect E/π {last:.4} (expected {expected_indirect:.4}); wall E/π \
         {total:.4} (expected I/(R²(1 − a))/π = {expected_total:.4}); settled within 3% from \
         frame {:?}",
        settled(&means, expected_indirect, 0.03)
    );
    assert!(
        settled(&means, expected_indirect, 0.03).is_some(),
        "indirect {last} vs {expected_indirect}"
    );
}

/// A closed box room of inner size `size` with its floor's centre at `at`, of six slabs 10 cm
/// thick.
fn spawn_room(world: &mut World, at: Vec3, size: Vec3, material: Handle<StandardMaterial>) {
    let t = 0.1;
    let h = size / 2.0;
    let slabs = [
        (Vec3::new(0.0, -t / 2.0, 0.0), Vec3::new(size.x, t, size.z)),
        (
            Vec3::new(0.0, size.y + t / 2.0, 0.0),
            Vec3::new(size.x, t, size.z),
        ),
        (
            Vec3::new(0.0, h.y, -h.z - t / 2.0),
            Vec3::new(size.x, size.y, t),
        ),
        (
            Vec3::new(0.0, h.y, h.z + t / 2.0),
            Vec3::new(size.x, size.y, t),
        ),
        (
            Vec3::new(-h.x - t / 2.0, h.y, 0.0),
            Vec3::new(t, size.y, size.z + 2.0 * t),
        ),
        (
            Vec3::new(h.x + t / 2.0, h.y, 0.0),
            Vec3::new(t, size.y, size.z + 2.0 * t),
        ),
    ];
    for (centre, extent) in slabs {
        let mesh = world
            .resource_mut::<Assets<Mesh>>()
            .add(Cuboid::from_size(extent));
        world.spawn((
            Mesh3d(mesh),
            MeshMaterial3d(material.clone()),
            Transform::from_translation(at + centre),
        ));
    }
}

fn white(world: &mut World) -> Handle<StandardMaterial> {
    world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            base_color: Color::linear_rgb(0.75, 0.75, 0.75),
            ..default()
        })
}

/// Leaks: a lit room and a dark room sharing a 5 cm wall (not on a cell boundary, so cells
/// straddle it). With one bounce nothing reaches the dark side; with the cache its indirect
/// light stays below 1% of the lit side's.
#[test]
fn a_thin_wall_keeps_the_dark_room_dark() {
    let spawn = |world: &mut World| {
        let material = white(world);
        // Lit room x in [-4, 0.07], dark room x in [0.12, 4.12]: the shared wall is x in
        // [0.07, 0.12], inside the finest cells [0, 0.15) on floor, ceiling and side walls.
        let floor = world
            .resource_mut::<Assets<Mesh>>()
            .add(Cuboid::new(8.3, 0.1, 4.2));
        let wall = world
            .resource_mut::<Assets<Mesh>>()
            .add(Cuboid::new(0.05, 3.0, 4.0));
        let side = world
            .resource_mut::<Assets<Mesh>>()
            .add(Cuboid::new(8.3, 3.0, 0.1));
        let end = world
            .resource_mut::<Assets<Mesh>>()
            .add(Cuboid::new(0.1, 3.0, 4.2));
        for (mesh, at) in [
            (floor.clone(), Vec3::new(0.06, -0.05, 0.0)),
            (floor, Vec3::new(0.06, 3.05, 0.0)),
            (wall, Vec3::new(0.095, 1.5, 0.0)),
            (side.clone(), Vec3::new(0.06, 1.5, -2.05)),
            (side, Vec3::new(0.06, 1.5, 2.05)),
            (end.clone(), Vec3::new(-4.05, 1.5, 0.0)),
            (end, Vec3::new(4.17, 1.5, 0.0)),
        ] {
            world.spawn((
                Mesh3d(mesh),
                MeshMaterial3d(material.clone()),
                Transform::from_translation(at),
            ));
        }
        world.spawn((
            PointLight {
                intensity: 400_000.0,
                range: 30.0,
                shadow_maps_enabled: true,
                ..default()
            },
            Transform::from_xyz(-2.0, 2.0, 0.0),
        ));
    };
    // Each camera looks at the shared wall and the floor along it, from its own room.
    let lit_camera =
        Transform::from_xyz(-2.5, 1.5, 0.0).looking_at(Vec3::new(0.0, 0.3, 0.0), Vec3::Y);
    let dark_camera =
        Transform::from_xyz(2.6, 1.5, 0.0).looking_at(Vec3::new(0.12, 0.3, 0.0), Vec3::Y);
    let run = |camera: Transform, bounces: Bounces| {
        let gi = TracedGi {
            debug_view: DebugView::FilteredFarIrradiance,
            bounces,
            ..default()
        };
        means_over_frames(spawn, camera, gi, 120, 40).map(|(_, m)| m.last().unwrap().1)
    };
    let Some(lit) = run(lit_camera, Bounces::Multi) else {
        return;
    };
    let dark = run(dark_camera, Bounces::Multi).unwrap();
    let dark_one_bounce = run(dark_camera, Bounces::One).unwrap();
    eprintln!(
        "leak: lit side E/π {lit:.5}, dark side {dark:.6} ({:.3}% of it); one bounce dark side \
         {dark_one_bounce:.6}",
        100.0 * dark / lit
    );
    assert!(lit > 0.0);
    assert_eq!(dark_one_bounce, 0.0, "one bounce reaches the dark side");
    assert!(dark < 0.01 * lit, "dark side {dark} vs lit {lit}");
}

/// A closed 4 × 3 × 4 m room of white walls lit by one point light, seen from inside.
fn lit_room(world: &mut World) {
    let material = white(world);
    spawn_room(world, Vec3::ZERO, Vec3::new(4.0, 3.0, 4.0), material);
    world.spawn((
        PointLight {
            intensity: 200_000.0,
            range: 20.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(1.0, 2.5, -1.0),
    ));
}

/// The mean luminance of `target` over `captures` captures.
fn mean_luminance_over(app: &mut App, target: &Handle<Image>, captures: u32) -> f32 {
    (0..captures)
        .map(|_| capture(app, target).mean_luminance())
        .sum::<f32>()
        / captures as f32
}

fn room_camera() -> Transform {
    Transform::from_xyz(-1.5, 1.4, 1.5).looking_at(Vec3::new(0.5, 0.8, -1.0), Vec3::Y)
}

/// An app showing the lit room through a camera with `gi`, rendering into a 48×32 target.
fn room_app(gi: TracedGi) -> Option<(App, Handle<Image>, Entity)> {
    let mut app = headless_app(None)?;
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, UVec2::new(48, 32));
    lit_room(app.world_mut());
    let camera = app
        .world_mut()
        .spawn((
            linear_hdr_camera(),
            RenderTarget::Image(target.clone().into()),
            room_camera(),
            gi,
        ))
        .id();
    Some((app, target, camera))
}

/// Lag: the cache follows its light. After the only light switches off, the indirect light
/// the far trace gathers (cache and first bounce, before the filter) is below 5% of its former
/// value within 60 frames; after it switches back on, within 10% of its steady state in 60
/// frames; and so is the filtered indirect light the user sees (the defaults' spatiotemporal
/// filter, whose history has a lag of its own).
#[test]
fn the_cache_follows_a_light_switched_off_and_on() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    app.insert_resource(GlobalAmbientLight::NONE);
    lit_room(app.world_mut());
    let targets: Vec<_> = [DebugView::RawFarIrradiance, DebugView::IndirectIrradiance]
        .into_iter()
        .map(|debug_view| {
            let target = hdr_target(&mut app, UVec2::new(48, 32));
            app.world_mut().spawn((
                linear_hdr_camera(),
                RenderTarget::Image(target.clone().into()),
                room_camera(),
                TracedGi {
                    debug_view,
                    ..default()
                },
            ));
            target
        })
        .collect();
    // Means of both views, averaged over `captures` captures, and the frame of the last.
    let means = |app: &mut App, captures: u32| {
        let mut sum = [0.0f32; 2];
        for _ in 0..captures {
            for (s, image) in sum.iter_mut().zip(capture_all(app, &targets)) {
                *s += image.mean_luminance() / captures as f32;
            }
        }
        (app.world().resource::<FrameCount>().0, sum)
    };
    for _ in 0..160 {
        app.update();
    }
    let (_, steady) = means(&mut app, 6);
    let switch = |app: &mut App, intensity: f32| {
        let mut lights = app.world_mut().query::<&mut PointLight>();
        for mut light in lights.iter_mut(app.world_mut()) {
            light.intensity = intensity;
        }
        app.world().resource::<FrameCount>().0
    };
    // Fractions of the steady state after a switch, until 60 frames have passed, and their mean
    // over the last captures (frames 50 to 60).
    let follow = |app: &mut App, since: u32| {
        let mut curve = Vec::new();
        let mut last = Vec::new();
        loop {
            let (frame, m) = means(app, 1);
            let fraction = [m[0] / steady[0], m[1] / steady[1]];
            curve.push((frame - since, fraction));
            if frame - since >= 50 {
                last.push(fraction);
            }
            if frame - since >= 60 {
                let n = last.len() as f32;
                let mean = |i: usize| last.iter().map(|f| f[i]).sum::<f32>() / n;
                return (curve, [mean(0), mean(1)]);
            }
        }
    };
    let off_at = switch(&mut app, 0.0);
    let (off, off_end) = follow(&mut app, off_at);
    let on_at = switch(&mut app, 200_000.0);
    let (on, on_end) = follow(&mut app, on_at);
    let show = |v: &[(u32, [f32; 2])]| {
        v.iter()
            .step_by(3)
            .map(|(f, r)| format!("{f}: {:.3}/{:.3}", r[0], r[1]))
            .collect::<Vec<_>>()
    };
    eprintln!(
        "lag (far field/filtered indirect, fractions of their steady states {steady:?}): after \
         switching off {:?}, frames 50-60 {off_end:?}; after switching on {:?}, frames 50-60 \
         {on_end:?}",
        show(&off),
        show(&on)
    );
    assert!(
        off_end[0] < 0.05,
        "switched off: {} after 60 frames",
        off_end[0]
    );
    assert!(
        (on_end[0] - 1.0).abs() < 0.1,
        "switched on: {} after 60 frames",
        on_end[0]
    );
    assert!(steady[1] > 0.0, "no filtered indirect light");
    assert!(
        off_end[1] < 0.05,
        "switched off: the filtered light at {} after 60 frames",
        off_end[1]
    );
    assert!(
        (on_end[1] - 1.0).abs() < 0.1,
        "switched on: the filtered light at {} after 60 frames",
        on_end[1]
    );
}

/// An empty cache changes nothing: with no updates (its cells stay 0) the multi-bounce far
/// field is the one-bounce one, bit for bit. The cache's memory is what the settings say
/// (16 MiB at the default 262,144 slots), and the stats count its live cells and updates.
#[test]
fn an_empty_cache_gives_the_one_bounce_image_exactly() {
    let render = |bounces: Bounces, updates: u32| {
        let (mut app, target, camera) = room_app(TracedGi {
            debug_view: DebugView::RawFarIrradiance,
            bounces,
            world_cache: WorldCacheSettings {
                updates_per_frame: updates,
                settling_updates_per_frame: updates,
                ..default()
            },
            ..default()
        })?;
        for _ in 0..20 {
            app.update();
        }
        let image = capture(&mut app, &target);
        let stats = app.world().resource::<TracedGiStats>().last_frame();
        let bytes = stats.view(camera).map(|v| v.world_cache_bytes);
        Some((
            image,
            bytes,
            stats.world_cache_cells,
            stats.world_cache_updates,
        ))
    };
    let budget = WorldCacheSettings::default().updates_per_frame;
    let Some((one, one_bytes, _, _)) = render(Bounces::One, budget) else {
        return;
    };
    let (empty, empty_bytes, empty_cells, empty_updates) = render(Bounces::Multi, 0).unwrap();
    let (full, full_bytes, cells, updates) = render(Bounces::Multi, budget).unwrap();
    let difference = one.max_difference(&empty);
    eprintln!(
        "empty cache: max difference from one bounce {difference}; with updates: mean {:.4} vs \
         {:.4}, {cells} live cells, {updates} updates a frame, {full_bytes:?} bytes",
        full.mean_luminance(),
        one.mean_luminance()
    );
    assert!(one.mean_luminance() > 0.0);
    assert_eq!(difference, 0.0, "an empty cache changed the image");
    assert_eq!(one_bytes, Some(0), "one bounce keeps no cache");
    let expected = WorldCacheSettings::default().bytes();
    assert_eq!(expected, 16 + 64 * 262_144);
    assert!(expected <= 16 * 1024 * 1024 + 16);
    assert_eq!(empty_bytes, Some(expected));
    assert_eq!(full_bytes, Some(expected));
    assert!(
        empty_cells > 0 && empty_updates == 0,
        "{empty_cells} cells, {empty_updates} updates"
    );
    assert!(
        cells > 0 && updates > 0 && updates <= 16_384,
        "{cells} cells, {updates} updates"
    );
    // The cache adds light: the room's second and later bounces.
    assert!(full.mean_luminance() > 1.2 * one.mean_luminance());
}

/// The settling budget: while the cache settles (from its start, and after a light change)
/// every live cell is updated each frame, up to `settling_updates_per_frame`, and then the
/// steady budget. With a steady budget of 64 updates, far below the room's live cells, the far
/// field is within 5% of its settled value 30 frames after the start with the settling budget;
/// without it (the same steady budget alone) each cell has had a sample or two by then and the
/// far field is short of its bounces. Moved geometry alone does not raise the budget.
#[test]
fn a_settling_cache_updates_every_live_cell_then_its_budget() {
    const BUDGET: u32 = 64;
    let run = |updates: u32, settling: u32| {
        let (mut app, target, _) = room_app(TracedGi {
            debug_view: DebugView::RawFarIrradiance,
            world_cache: WorldCacheSettings {
                updates_per_frame: updates,
                settling_updates_per_frame: settling,
                ..default()
            },
            ..default()
        })?;
        let updates_now = |app: &App| {
            app.world()
                .resource::<TracedGiStats>()
                .last_frame()
                .world_cache_updates
        };
        let mut most = 0;
        while app.world().resource::<FrameCount>().0 < 26 {
            app.update();
            most = most.max(updates_now(&app));
        }
        let early = mean_luminance_over(&mut app, &target, 4);
        while app.world().resource::<FrameCount>().0 < 200 {
            app.update();
        }
        let cells = app
            .world()
            .resource::<TracedGiStats>()
            .last_frame()
            .world_cache_cells;
        let late_updates = updates_now(&app);
        let late = mean_luminance_over(&mut app, &target, 4);
        // Then a wall moves a millimetre a frame: moved geometry alone keeps the steady budget.
        let mut moved_most = 0;
        for _ in 0..12 {
            let mut walls = app
                .world_mut()
                .query_filtered::<&mut Transform, With<Mesh3d>>();
            if let Some(mut wall) = walls.iter_mut(app.world_mut()).next() {
                wall.translation.x += 0.001;
            }
            app.update();
            moved_most = moved_most.max(updates_now(&app));
        }
        Some((early, late, most, late_updates, cells, moved_most))
    };
    // Settled: every cell updated every frame, 200 frames.
    let Some((_, settled, ..)) = run(32_768, 32_768) else {
        return;
    };
    let (with, _, with_most, with_late, cells, moved_most) = run(BUDGET, 16_384).unwrap();
    let (without, _, without_most, without_late, ..) = run(BUDGET, 0).unwrap();
    eprintln!(
        "{cells} live cells; settled far field {settled:.4}; at frame 30 with the settling \
         budget {with:.4} ({:.3}×; most updates a frame {with_most}, at frame 200 \
         {with_late}, a wall moving {moved_most}), without {without:.4} ({:.3}×; {without_most}, {without_late})",
        with / settled,
        without / settled
    );
    assert!(cells > 8 * u64::from(BUDGET), "{cells} live cells");
    // Settling: every live cell each frame; settled: the steady budget.
    assert!(
        with_most > 4 * u64::from(BUDGET),
        "{with_most} updates a frame"
    );
    assert_eq!(with_late, u64::from(BUDGET));
    assert_eq!(
        moved_most,
        u64::from(BUDGET),
        "moved geometry raised the budget"
    );
    assert!(without_most <= u64::from(BUDGET) && without_late == u64::from(BUDGET));
    assert!(
        (with / settled - 1.0).abs() < 0.05,
        "with the settling budget {:.3}× settled at frame 30",
        with / settled
    );
    assert!(
        without / settled < 0.95,
        "without it {:.3}× settled at frame 30",
        without / settled
    );
}

/// The cache runs only where it adds something: with multi-bounce in a room that reflects
/// light (and its debug view shows the cells' irradiance); not with one bounce, and not in a
/// room whose surfaces are all black (light reaches no second surface).
#[test]
fn the_cache_runs_only_where_light_can_bounce_twice() {
    let passes = |bounces: Bounces, black: bool| {
        let mut app = headless_app(None)?;
        app.insert_resource(GlobalAmbientLight::NONE);
        let target = hdr_target(&mut app, UVec2::new(32, 32));
        let world = app.world_mut();
        let material = if black {
            world
                .resource_mut::<Assets<StandardMaterial>>()
                .add(StandardMaterial {
                    base_color: Color::BLACK,
                    ..default()
                })
        } else {
            white(world)
        };
        spawn_room(world, Vec3::ZERO, Vec3::new(4.0, 3.0, 4.0), material);
        world.spawn((
            PointLight {
                intensity: 200_000.0,
                range: 20.0,
                ..default()
            },
            Transform::from_xyz(1.0, 2.5, -1.0),
        ));
        let camera = world
            .spawn((
                linear_hdr_camera(),
                RenderTarget::Image(target.clone().into()),
                room_camera(),
                TracedGi {
                    bounces,
                    debug_view: DebugView::WorldCache,
                    ..default()
                },
            ))
            .id();
        for _ in 0..20 {
            app.update();
        }
        let image = capture(&mut app, &target);
        let stats = app.world().resource::<TracedGiStats>().last_frame();
        Some((stats.passes_run(camera), image.mean_luminance()))
    };
    let Some((multi, shown)) = passes(Bounces::Multi, false) else {
        return;
    };
    let (one, shown_one) = passes(Bounces::One, false).unwrap();
    let (black, _) = passes(Bounces::Multi, true).unwrap();
    eprintln!(
        "passes: multi-bounce {multi:?} (cache view {shown:.4}), one bounce {one:?} ({shown_one}), \
         black room {black:?}"
    );
    assert!(multi.contains(&"world_cache") && multi.contains(&"far_trace"));
    assert!(shown > 0.0, "the cache's debug view is black");
    assert!(!one.contains(&"world_cache") && one.contains(&"far_trace"));
    assert_eq!(shown_one, 0.0, "one bounce shows a cache");
    assert!(!black.contains(&"world_cache") && black.contains(&"far_trace"));
}

/// The cache against the converged multi-bounce path tracer in the closed white room lit by a
/// point light (where one bounce misses most of the light): the mean of the indirect
/// irradiance within 5% of the reference's, with the defaults.
#[test]
fn a_closed_room_matches_the_multi_bounce_reference() {
    let Some((mut app, target, camera)) = room_app(TracedGi {
        debug_view: DebugView::IndirectIrradiance,
        ..default()
    }) else {
        return;
    };
    for _ in 0..160 {
        app.update();
    }
    let multi = mean_luminance_over(&mut app, &target, 6);
    app.world_mut().get_mut::<TracedGi>(camera).unwrap().bounces = Bounces::One;
    for _ in 0..60 {
        app.update();
    }
    let one = mean_luminance_over(&mut app, &target, 6);
    let samples = 256;
    app.world_mut()
        .entity_mut(camera)
        .insert(bevy_traced_gi::TracedGiReference {
            max_samples: samples,
            ..bevy_traced_gi::TracedGiReference::multi_bounce()
        });
    update_until(&mut app, 20_000, |app| {
        app.world()
            .resource::<bevy_traced_gi::TracedGiReferenceProgress>()
            .samples(camera)
            .is_some_and(|n| n >= samples)
    });
    let reference = mean_luminance_over(&mut app, &target, 1);
    eprintln!(
        "closed room: indirect irradiance mean, multi-bounce {multi:.4}, one bounce {one:.4}, \
         multi-bounce reference {reference:.4} (ratios {:.3}, {:.3})",
        multi / reference,
        one / reference
    );
    assert!(
        (multi / reference - 1.0).abs() < 0.05,
        "multi-bounce {multi} vs reference {reference}"
    );
    assert!(
        one < 0.8 * reference,
        "one bounce {one} vs reference {reference}"
    );
}
