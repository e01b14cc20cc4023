use bevy::math::Vec3;
use bevy_traced_gi::scene::{SceneBvh, SceneGeometry};
use harness::*;
use std::time::Instant;

fn trace(bvh: &SceneBvh, rays: &[bevy_traced_gi::ray_query::Ray]) -> f64 {
    let t = Instant::now();
    let _ = rays.iter().filter(|r| bvh.closest_hit(r).is_some()).count();
    rays.len() as f64 / t.elapsed().as_secs_f64() / 1e3
}

#[test]
fn poor() {
    let planks = |two: bool| {
        let mut tris = Vec::new();
        for i in 0..5000 {
            let x0 = i as f32 * 0.02;
            let (a, b, c, d) = (
                Vec3::new(x0, 0.0, -2.0),
                Vec3::new(x0 + 0.02, 0.0, -2.0),
                Vec3::new(x0 + 0.02, 0.0, 2.0),
                Vec3::new(x0, 0.0, 2.0),
            );
            tris.push([a, b, c]);
            tris.push([a, c, d]);
            if two {
                let up = Vec3::Y * 2.0;
                tris.push([a + up, c + up, b + up]);
                tris.push([a + up, d + up, c + up]);
            }
        }
        tris
    };
    let scenes: Vec<(&str, Vec<[Vec3; 3]>)> = vec![
        ("height 100k", terrain(224, 9)),
        ("height 1M", terrain(707, 9)),
        ("sphere 300k", cube_sphere(160)),
        ("nested", nested(&cube_sphere(8), 100, 1.05)),
        ("coincident", vec![[Vec3::ZERO, Vec3::X, Vec3::Y]; 10_000]),
        ("planks", planks(false)),
        ("double planks", planks(true)),
    ];
    for (name, tris) in scenes {
        let g = SceneGeometry::from_triangles(&tris);
        let rays = random_rays(&tris, 20_000, 3);
        let t = Instant::now();
        let b = SceneBvh::build(&g).unwrap();
        println!(
            "{name:>14}: build {:.1} ms, {:.1} krays/s, depth {}, depth_before {}",
            t.elapsed().as_secs_f64() * 1e3,
            trace(&b, &rays),
            b.blases[0].depth,
            b.blases[0].depth_repair.depth_before
        );
    }
}
