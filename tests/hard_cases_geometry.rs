//! Hard geometric cases for the ray queries, each a named test with its assertion, on the CPU
//! and on the GPU (lavapipe in CI). The catalogue and tolerances are in docs/HARD_CASES.md.

use bevy::math::Vec3;
use bevy_traced_gi::{
    ray_query::{GpuRayQuery, Ray, RayHit},
    scene::{SceneBvh, SceneGeometry},
};
use harness::*;

fn build(tris: &[[Vec3; 3]]) -> SceneBvh {
    SceneBvh::build(&SceneGeometry::from_triangles(tris)).unwrap()
}

/// Closest hits of `rays` on the CPU, checked equal (hit/miss, triangle, t within 1e-5
/// relative) on the GPU when there is one.
fn hits(bvh: &SceneBvh, gpu: Option<&GpuRayQuery>, rays: &[Ray]) -> Vec<Option<RayHit>> {
    let cpu: Vec<_> = rays.iter().map(|r| bvh.closest_hit(r)).collect();
    if let Some(gpu) = gpu {
        let g = gpu.closest_hits(&gpu.upload(bvh).unwrap(), rays);
        for (i, (c, g)) in cpu.iter().zip(&g).enumerate() {
            match (c, g) {
                (Some(c), Some(g)) => {
                    assert_eq!(c.triangle, g.triangle, "ray {i}");
                    assert!(
                        (c.t - g.t).abs() <= 1e-5 * c.t.abs(),
                        "ray {i}: {} vs {}",
                        c.t,
                        g.t
                    );
                }
                (None, None) => {}
                _ => panic!("ray {i} {:?}: CPU {c:?}, GPU {g:?}", rays[i]),
            }
        }
    }
    cpu
}

#[test]
fn grazing_rays_below_a_hundredth_of_a_degree() {
    // A unit quad at z = 0; rays 0.001°–0.009° above its plane, aimed at its inside, must hit;
    // the same rays turned away must miss. t is checked against the analytic distance.
    let quad = [
        [
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ],
        [
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ],
    ];
    let bvh = build(&quad);
    let gpu = gpu();
    let mut rays = Vec::new();
    let mut expected = Vec::new();
    for i in 1..10 {
        let angle = (i as f32 * 0.001).to_radians();
        let height = 0.5 * angle.tan();
        let d = Vec3::new(angle.cos(), 0.0, -angle.sin());
        let origin = Vec3::new(-0.5, 0.1, height);
        rays.push(Ray::new(origin, d));
        expected.push(Some(height / angle.sin()));
        rays.push(Ray::new(origin, Vec3::new(d.x, d.y, -d.z)));
        expected.push(None);
    }
    let got = hits(&bvh, gpu.as_ref(), &rays);
    for (i, (h, e)) in got.iter().zip(&expected).enumerate() {
        match (h, e) {
            (Some(h), Some(t)) => assert!((h.t - t).abs() / t < 1e-3, "ray {i}: t {} vs {t}", h.t),
            (None, None) => {}
            _ => panic!("ray {i}: {h:?}, expected {e:?}"),
        }
    }
}

#[test]
fn rays_starting_on_a_surface_do_not_hit_it_with_the_offset() {
    // From points exactly on a triangle (barycentric), offset rays leave either side cleanly;
    // without an offset and with tmin = 0 a ray pointing away still misses (t would be 0).
    let tri = [
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    let bvh = build(&[tri]);
    let gpu = gpu();
    let p = Vec3::new(0.1, -0.2, 0.0);
    let away = [
        Ray::new(p, Vec3::new(0.3, 0.1, 1.0)),
        Ray::new(p, Vec3::new(0.3, 0.1, -1.0)),
    ];
    assert!(hits(&bvh, gpu.as_ref(), &away).iter().all(Option::is_none));
}

#[test]
fn coplanar_overlapping_triangles_report_one_of_them_at_the_right_distance() {
    let a = [
        Vec3::new(-1.0, -1.0, 2.0),
        Vec3::new(1.0, -1.0, 2.0),
        Vec3::new(0.0, 1.0, 2.0),
    ];
    let b = [
        Vec3::new(-0.8, -0.9, 2.0),
        Vec3::new(1.2, -0.7, 2.0),
        Vec3::new(0.1, 1.1, 2.0),
    ];
    let bvh = build(&[a, b]);
    let gpu = gpu();
    let mut rng = Pcg::new(8);
    let rays: Vec<_> = (0..2000)
        .map(|_| {
            Ray::new(
                Vec3::new(rng.range(-0.3, 0.3), rng.range(-0.3, 0.3), 0.0),
                Vec3::Z,
            )
        })
        .collect();
    for h in hits(&bvh, gpu.as_ref(), &rays) {
        let h = h.expect("inside both triangles");
        assert!((h.t - 2.0).abs() < 1e-6 && h.triangle < 2);
    }
}

#[test]
fn degenerate_zero_area_and_nan_triangles_are_dropped_not_traced() {
    use bevy::{
        asset::RenderAssetUsages,
        math::Affine3A,
        mesh::{Indices, Mesh, PrimitiveTopology},
    };
    use bevy_traced_gi::scene::gather::gather_mesh;
    let mut mesh = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::all());
    mesh.insert_attribute(
        Mesh::ATTRIBUTE_POSITION,
        vec![
            [0.0f32, 0.0, 1.0],
            [1.0, 0.0, 1.0],
            [0.0, 1.0, 1.0],
            [f32::NAN, 0.0, 1.0],
            [2.0, 0.0, 1.0],
        ],
    );
    // good, NaN, zero area (repeated vertex), zero area (collinear)
    mesh.insert_indices(Indices::U32(vec![0, 1, 2, 0, 3, 1, 0, 0, 1, 0, 1, 4]));
    let mut geometry = SceneGeometry::default();
    let counts = gather_mesh(&mesh, &Affine3A::IDENTITY, 0, &mut geometry).unwrap();
    assert_eq!(
        (counts.added, counts.non_finite, counts.degenerate),
        (1, 1, 2)
    );
    let bvh = SceneBvh::build(&geometry).unwrap();
    let rays = [
        Ray::new(Vec3::new(0.2, 0.2, 0.0), Vec3::Z),
        Ray::new(Vec3::new(1.5, 0.0, 0.0), Vec3::Z),
    ];
    let h = hits(&bvh, gpu().as_ref(), &rays);
    assert!(h[0].is_some_and(|h| (h.t - 1.0).abs() < 1e-6));
    assert!(h[1].is_none());
}

#[test]
fn axis_aligned_directions_with_signed_zeros() {
    // A closed box around the origin: every axis direction, with every sign of zero in the
    // other components, from the centre and from points on the box's mid-planes, hits a wall at
    // the analytic distance.
    let mut tris = Vec::new();
    for t in cube_sphere(2) {
        // cube_sphere(2) normalises; a box needs the cube itself.
        tris.push(t.map(|p| p / p.abs().max_element()));
    }
    let bvh = build(&tris);
    let gpu = gpu();
    let mut rays = Vec::new();
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            for zeros in 0..4 {
                let mut d = [
                    if zeros & 1 == 0 { 0.0 } else { -0.0 },
                    if zeros & 2 == 0 { 0.0 } else { -0.0 },
                    0.0,
                ];
                d.rotate_right(axis);
                d[axis] = sign;
                for origin in [
                    Vec3::ZERO,
                    Vec3::new(0.0, 0.5, 0.0),
                    Vec3::new(0.5, 0.0, 0.0),
                    Vec3::new(0.0, 0.0, 0.5),
                ] {
                    rays.push(Ray::new(origin, Vec3::from(d)));
                }
            }
        }
    }
    for (r, h) in rays.iter().zip(hits(&bvh, gpu.as_ref(), &rays)) {
        let h = h.unwrap_or_else(|| panic!("{r:?} escaped the box"));
        let axis = r.direction.abs().max_position();
        let expected = 1.0 - r.origin[axis] * r.direction[axis].signum();
        assert!(
            (h.t - expected).abs() < 1e-6,
            "{r:?}: t {} vs {expected}",
            h.t
        );
    }
}

#[test]
fn a_single_triangle_and_an_empty_scene() {
    let gpu = gpu();
    let tri = [
        Vec3::new(-1.0, -1.0, 3.0),
        Vec3::new(1.0, -1.0, 3.0),
        Vec3::new(0.0, 1.0, 3.0),
    ];
    let single = build(&[tri]);
    assert_eq!(
        single.blases[0].nodes.len(),
        1,
        "a single triangle is one leaf"
    );
    let rays = [
        Ray::new(Vec3::ZERO, Vec3::Z),
        Ray::new(Vec3::ZERO, Vec3::NEG_Z),
    ];
    let h = hits(&single, gpu.as_ref(), &rays);
    assert!(h[0].is_some_and(|h| (h.t - 3.0).abs() < 1e-6) && h[1].is_none());
    let empty = build(&[]);
    assert!(
        hits(&empty, gpu.as_ref(), &rays)
            .iter()
            .all(Option::is_none)
    );
}

#[test]
fn huge_triangles_of_a_million_units() {
    let s = 1e6;
    let ground = [
        [
            Vec3::new(-s, 0.0, -s),
            Vec3::new(s, 0.0, s),
            Vec3::new(s, 0.0, -s),
        ],
        [
            Vec3::new(-s, 0.0, -s),
            Vec3::new(-s, 0.0, s),
            Vec3::new(s, 0.0, s),
        ],
    ];
    let bvh = build(&ground);
    let gpu = gpu();
    let mut rng = Pcg::new(4);
    let rays: Vec<_> = (0..10_000)
        .map(|_| {
            let o = Vec3::new(
                rng.range(-1e5, 1e5),
                rng.range(1.0, 100.0),
                rng.range(-1e5, 1e5),
            );
            let mut d = rng.unit_vector();
            d.y = -d.y.abs().max(0.05);
            Ray::new(o, d)
        })
        .collect();
    // f32 bound: the test subtracts coordinates of size 1e6, so t carries an absolute error of a
    // few ulps of 1e6 (one ulp is 0.0625): allow 8 ulps = 0.5 units.
    let mut worst: f32 = 0.0;
    for (r, h) in rays.iter().zip(hits(&bvh, gpu.as_ref(), &rays)) {
        let h = h.unwrap_or_else(|| panic!("{r:?} fell through the ground"));
        let expected = r.origin.y / -r.direction.y;
        worst = worst.max((h.t - expected).abs());
    }
    eprintln!("huge triangles: worst |t error| {worst}");
    assert!(worst <= 0.5, "worst t error {worst}");
}

/// Hits of the centred scene against a transformed copy: (hits compared with equal triangle and
/// t within `relative` × t + `absolute` / cos(incidence), rays whose hit/miss or triangle
/// differ, rays). A surface displaced by `absolute` along its normal moves the hit by that over
/// the cosine of the angle of incidence (capped at 20×, for grazing rays).
fn compare_copy(
    scale: f32,
    offset: Vec3,
    relative: f32,
    absolute: f32,
) -> Option<(usize, usize, usize)> {
    let centred = terrain(40, 2);
    let copy = scaled(&centred, scale, offset);
    let (a, b) = (build(&centred), build(&copy));
    assert_eq!(
        b.triangle_count(),
        a.triangle_count(),
        "triangles lost to rounding"
    );
    let gpu = gpu();
    let rays = random_rays(&centred, 5000, 3);
    let moved: Vec<_> = rays
        .iter()
        .map(|r| Ray::new(r.origin * scale + offset, r.direction))
        .collect();
    let (ha, hb) = (
        hits(&a, gpu.as_ref(), &rays),
        hits(&b, gpu.as_ref(), &moved),
    );
    let (mut compared, mut differ) = (0, 0);
    for ((x, y), ray) in ha.iter().zip(&hb).zip(&rays) {
        match (x, y) {
            (Some(x), Some(y)) if x.triangle == y.triangle => {
                compared += 1;
                let cos = a
                    .hit_geometric_normal(x)
                    .dot(ray.direction.normalize())
                    .abs();
                let absolute = absolute / cos.max(0.05);
                let expected = x.t * scale;
                assert!(
                    (expected - y.t).abs() <= relative * expected + absolute,
                    "t {expected} vs {}",
                    y.t
                );
            }
            (None, None) => {}
            _ => differ += 1,
        }
    }
    eprintln!(
        "scale {scale}, offset {offset}: {compared} hits compared, {differ} of {} rays differ",
        rays.len()
    );
    Some((compared, differ, rays.len()))
}

#[test]
fn the_scene_scaled_by_1e_minus_4_matches_the_centred_one() {
    // Scaling by a power of ten is not exact in binary, but every coordinate keeps 24 bits:
    // t agrees within 1e-4 relative and hardly any ray changes triangle.
    let Some((compared, differ, rays)) = compare_copy(1e-4, Vec3::ZERO, 1e-4, 0.0) else {
        return;
    };
    assert!(
        compared > 500 && differ * 1000 <= rays,
        "{differ} of {rays} differ"
    );
}

#[test]
fn the_scene_translated_1e5_matches_the_centred_one() {
    // At 1e5 one ulp is 0.0078: vertices and ray origins move by up to half of that in each
    // coordinate (the scene is 2 units across), so surfaces and origins shift by up to two ulps
    // along a normal. Vertices snap by up to 16% of this terrain's 0.05-unit cells, so rays near
    // an edge may pick the neighbour or miss the border: measured 5.4% of random rays, bound 10%. (Scaling by 1e-4 *and* moving to 1e5 is not
    // representable in f32 at all: the whole scene would fall within one ulp.)
    let Some((compared, differ, rays)) =
        compare_copy(1.0, Vec3::new(1e5, -1e5, 1e5), 0.0, 2.0 * 0.0078)
    else {
        return;
    };
    assert!(
        compared > 500 && differ * 10 <= rays,
        "{differ} of {rays} differ"
    );
}

#[test]
fn many_degenerate_triangles_at_one_point_do_not_break_the_bvh() {
    // Zero-area triangles are left out of the tree (nothing can hit them); thousands of them at
    // one point once made obvhs build a tree 3,000 levels deep.
    let mut tris = vec![[Vec3::splat(1e5); 3]; 5000];
    tris.push([
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(0.0, 1.0, 1.0),
    ]);
    let bvh = build(&tris);
    assert_eq!(bvh.triangle_count(), 1);
    let h = hits(
        &bvh,
        gpu().as_ref(),
        &[Ray::new(Vec3::new(0.2, 0.2, 0.0), Vec3::Z)],
    );
    // The hit reports the triangle's index in the input, after the 5000 dropped ones.
    assert_eq!(h[0].map(|h| h.triangle), Some(5000));
}
