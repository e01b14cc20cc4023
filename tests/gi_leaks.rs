//! No light leaks: a closed room of single-sided, zero-thickness walls with the sun outside gets
//! no indirect light inside, although the sunlit ground is right behind walls thinner than the
//! AO radius.

use bevy::{camera::RenderTarget, light::GlobalAmbientLight, prelude::*};
use bevy_traced_gi::{DebugView, TracedGi};
use harness::*;

#[test]
fn closed_room_with_the_sun_outside_stays_dark_inside() {
    let Some(mut app) = headless_app(None) else {
        return;
    };
    app.insert_resource(GlobalAmbientLight::NONE);
    let target = hdr_target(&mut app, UVec2::new(64, 48));
    let world = app.world_mut();
    let white = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    // Ground outside, lit by the sun.
    let ground = world
        .resource_mut::<Assets<Mesh>>()
        .add(Plane3d::default().mesh().size(100.0, 100.0));
    world.spawn((
        Mesh3d(ground),
        MeshMaterial3d(white.clone()),
        Transform::from_xyz(0.0, -0.001, 0.0),
    ));
    // A 4 × 3 × 4 m room of inward-facing planes, no thickness, sealed at the edges.
    let (w, h) = (2.0f32, 3.0f32);
    let plane = world
        .resource_mut::<Assets<Mesh>>()
        .add(Rectangle::new(2.0 * w, 2.0 * w));
    let walls = [
        Transform::from_xyz(0.0, 0.0, 0.0).looking_to(Vec3::NEG_Y, Vec3::Z), // floor, faces up
        Transform::from_xyz(0.0, h, 0.0).looking_to(Vec3::Y, Vec3::Z),       // ceiling, faces down
        Transform::from_xyz(0.0, h / 2.0, -w).looking_to(Vec3::NEG_Z, Vec3::Y),
        Transform::from_xyz(0.0, h / 2.0, w).looking_to(Vec3::Z, Vec3::Y),
        Transform::from_xyz(-w, h / 2.0, 0.0).looking_to(Vec3::NEG_X, Vec3::Y),
        Transform::from_xyz(w, h / 2.0, 0.0).looking_to(Vec3::X, Vec3::Y),
    ];
    for t in walls {
        world.spawn((Mesh3d(plane.clone()), MeshMaterial3d(white.clone()), t));
    }
    world.spawn((
        DirectionalLight {
            illuminance: 10_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(0.0, 10.0, 0.0).looking_at(Vec3::new(0.3, 0.0, 0.2), Vec3::Z),
    ));
    world.spawn((
        linear_hdr_camera(),
        RenderTarget::Image(target.clone().into()),
        // Inside, looking down at the floor and the foot of a wall.
        Transform::from_xyz(0.5, 1.5, 0.5).looking_at(Vec3::new(-w, 0.0, -w), Vec3::Y),
        TracedGi {
            debug_view: DebugView::IndirectOnly,
            rays_per_pixel: 16,
            ..default()
        },
    ));
    for _ in 0..10 {
        app.update();
    }
    let inside = capture(&mut app, &target);
    assert!(inside.all_finite());
    // Sunlit white ground outside would reflect about albedo/π · 10,000 lux · exposure ≈ 2.5.
    let leak = inside.brightest();
    eprintln!("brightest indirect light inside the sealed room: {leak}");
    assert!(leak < 1e-3, "light leaks into the sealed room: {leak}");
}
