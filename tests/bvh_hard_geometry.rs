//! Geometry that makes BVH builders produce chains or useless boxes: fans around one vertex,
//! coincident copies, nested scaled copies, long thin slivers. Every one builds within the
//! traversal stack, traces with no ray escaping from inside where it is closed, and gives the
//! same hits on the GPU as on the CPU, ray for ray.

use bevy::math::Vec3;
use bevy_traced_gi::{
    ray_query::Ray,
    scene::{
        SceneBvh, SceneGeometry,
        bvh::{BvhBuildSettings, MAX_DEPTH, SlicedBuild, SliverSplitting},
    },
};
use harness::{parity::compare, *};

/// What obvhs's tree alone would have been: no sliver splitting, no rebuilt subtrees.
fn obvhs_depth(tris: &[[Vec3; 3]]) -> u32 {
    let settings = BvhBuildSettings {
        slivers: SliverSplitting::OFF,
        rebuild_degenerate: false,
        ..Default::default()
    };
    let bvh = SceneBvh::build_with(&SceneGeometry::from_triangles(tris), settings).unwrap();
    bvh.blases[0].depth_repair.depth_before
}

/// Builds `tris`, checks the depth bound and that every triangle is in the tree, and, where a
/// GPU is, that it agrees with the CPU on random rays around the mesh.
fn check(name: &str, tris: &[[Vec3; 3]]) -> SceneBvh {
    let bvh = SceneBvh::build(&SceneGeometry::from_triangles(tris)).unwrap();
    let deepest = bvh.blases.iter().max_by_key(|b| b.depth).unwrap();
    eprintln!(
        "{name}: {} triangles, obvhs depth {}, depth {} ({:?}), {} boxes, {} parts",
        tris.len(),
        obvhs_depth(tris),
        deepest.depth,
        deepest.depth_repair,
        bvh.reference_count(),
        bvh.blases.len()
    );
    assert!(
        deepest.depth <= MAX_DEPTH,
        "{name}: depth {}",
        deepest.depth
    );
    assert_eq!(bvh.triangle_count(), tris.len(), "{name}");
    if let Some(gpu) = gpu() {
        let rays = random_rays(tris, 20_000, 3);
        let p = compare(&bvh, &gpu, &rays);
        eprintln!("{name}: GPU vs CPU {p:?}");
        assert!(p.hits > 1000, "{name}: {p:?}");
        assert!(p.edge_ties <= 20, "{name}: {p:?}");
    }
    bvh
}

/// Rays from `inside` a closed mesh: every one hits it, on the CPU and the GPU.
fn check_closed(name: &str, bvh: &SceneBvh, inside: Vec3, count: usize) {
    check_all_hit(name, bvh, &rays_from(inside, count, 5));
}

/// Every one of `rays` hits, on the CPU and the GPU.
fn check_all_hit(name: &str, bvh: &SceneBvh, rays: &[Ray]) {
    let cpu_escapes = rays.iter().filter(|r| bvh.closest_hit(r).is_none()).count();
    assert_eq!(cpu_escapes, 0, "{name}: rays escaped on the CPU");
    if let Some(gpu) = gpu() {
        let scene = gpu.upload(bvh).unwrap();
        let gpu_escapes = gpu
            .closest_hits(&scene, rays)
            .iter()
            .filter(|h| h.is_none())
            .count();
        assert_eq!(gpu_escapes, 0, "{name}: rays escaped on the GPU");
    }
}

#[test]
fn fans_around_one_vertex_build_and_trace() {
    for n in [1_000, 3_000, 10_000] {
        let fan = centre_fan(n);
        check(&format!("centre fan {n}"), &fan);
        // Closed: n side triangles fanning from the apex, a base fanning from a rim vertex.
        let cone = fan_cone(n);
        let bvh = check(&format!("fan cone {n}"), &cone);
        check_closed(
            &format!("fan cone {n}"),
            &bvh,
            Vec3::new(0.01, 0.3, 0.02),
            50_000,
        );
    }
    // Without the repair the fans are chains past the traversal stack (what the issue measured).
    assert!(obvhs_depth(&centre_fan(10_000)) > MAX_DEPTH);
    assert!(obvhs_depth(&fan_cone(3_000)) > MAX_DEPTH);
}

#[test]
fn coincident_copies_build_and_trace() {
    let tri = [
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    let copies = vec![tri; 10_000];
    assert!(obvhs_depth(&copies) > MAX_DEPTH);
    let bvh = check("10,000 coincident triangles", &copies);
    let hit = bvh.closest_hit(&Ray::new(Vec3::new(0.0, 0.0, 1.0), Vec3::NEG_Z));
    assert!(hit.is_some_and(|h| (h.t - 1.0).abs() < 1e-6));
    // Coincident copies of a closed mesh: still closed.
    let spheres: Vec<[Vec3; 3]> = (0..200).flat_map(|_| cube_sphere(4)).collect();
    let bvh = check("200 coincident spheres", &spheres);
    check_closed(
        "200 coincident spheres",
        &bvh,
        Vec3::new(0.1, -0.2, 0.05),
        20_000,
    );
}

#[test]
fn nested_scaled_copies_build_and_trace() {
    let nest = nested(&cube_sphere(6), 100, 1.05);
    let bvh = check("100 nested spheres", &nest);
    check_closed(
        "100 nested spheres",
        &bvh,
        Vec3::new(0.01, 0.02, -0.03),
        50_000,
    );
    // From between shells 40 and 41 (radii 1.05^40 and 1.05^41, flat triangles within 3% inside
    // them): every ray hits one of those two, nothing further out or in.
    let shell = 1.05f32.powi(40);
    for ray in rays_from(Vec3::new(shell * 1.01, 0.0, 0.0), 5_000, 8) {
        let hit = bvh.closest_hit(&ray).expect("inside the outer shells");
        let radius = (ray.origin + ray.direction * hit.t).length();
        assert!(
            radius > 0.96 * shell && radius < 1.0501 * shell,
            "{ray:?} hit at radius {radius}"
        );
    }
}

/// Sliver splitting alone (oriented parts off): every piece refers to the whole triangle, so
/// the hits are bit for bit the unsplit tree's.
#[test]
fn split_slivers_find_exactly_the_hits_of_the_unsplit_tree() {
    let tris = sliver_box(600);
    let geometry = SceneGeometry::from_triangles(&tris);
    let unsplit = SceneBvh::build_with(
        &geometry,
        BvhBuildSettings {
            slivers: SliverSplitting::OFF,
            ..Default::default()
        },
    )
    .unwrap();
    let bvh = SceneBvh::build_with(&geometry, splitting_only()).unwrap();
    assert_eq!(bvh.blases.len(), 1);
    assert!(
        bvh.reference_count() >= 2 * tris.len(),
        "slivers are split: {} boxes for {} triangles",
        bvh.reference_count(),
        tris.len()
    );
    let rays = random_rays(&tris, 20_000, 9);
    for ray in &rays {
        let (a, b) = (unsplit.closest_hit(ray), bvh.closest_hit(ray));
        assert_eq!(a.is_some(), b.is_some(), "{ray:?}: {a:?} vs {b:?}");
        if let (Some(a), Some(b)) = (a, b) {
            assert!(a.triangle == b.triangle || edge_distance(a.barycentrics) < 1e-5);
            assert_eq!(a.t, b.t, "{ray:?}");
        }
        assert_eq!(unsplit.any_hit(ray), bvh.any_hit(ray), "{ray:?}");
    }
    // The box is closed, and its pieces' boxes leave no gap for a ray to slip through.
    check_closed("split sliver box", &bvh, Vec3::new(0.1, 0.2, -0.3), 100_000);
}

fn splitting_only() -> BvhBuildSettings {
    BvhBuildSettings {
        slivers: SliverSplitting {
            oriented_parts: false,
            ..Default::default()
        },
        ..Default::default()
    }
}

/// The default build gives the sliver box's three groups of parallel slivers a frame each:
/// the same hits as the unsplit tree up to rounding (the same triangle but at shared edges; t
/// as close to the exact distance of the face's plane as the unsplit tree's), GPU = CPU, and its
/// seams (the box's edges and corners, where triangles of two or three frames meet) let no ray
/// through, also rays aimed exactly at their vertices.
#[test]
fn oriented_parts_trace_slivers_in_their_frames() {
    let k = 600;
    let tris = sliver_box(k);
    let unsplit = SceneBvh::build_with(
        &SceneGeometry::from_triangles(&tris),
        BvhBuildSettings {
            slivers: SliverSplitting::OFF,
            ..Default::default()
        },
    )
    .unwrap();
    let bvh = check("sliver box", &tris);
    assert_eq!(bvh.blases.len(), 4, "three oriented parts and the rest");
    assert!(
        bvh.reference_count() < 4 * tris.len(),
        "{} boxes for {} triangles",
        bvh.reference_count(),
        tris.len()
    );
    let rays = random_rays(&tris, 20_000, 9);
    // The distance to the hit face's plane, in f64: the faces lie exactly on x, y, z = ±1.
    let exact = |ray: &Ray, triangle: u32| {
        let [a, b, c] = tris[triangle as usize];
        let axis = (b - a).cross(c - a).abs().max_position();
        (a[axis] as f64 - ray.origin[axis] as f64) / ray.direction[axis] as f64
    };
    let (mut other_triangle, mut error_unsplit, mut error_oriented) = (0, 0.0f64, 0.0f64);
    for ray in &rays {
        let (a, b) = (unsplit.closest_hit(ray), bvh.closest_hit(ray));
        assert_eq!(a.is_some(), b.is_some(), "{ray:?}: {a:?} vs {b:?}");
        if let (Some(a), Some(b)) = (a, b) {
            error_unsplit = error_unsplit.max((a.t as f64 - exact(ray, a.triangle)).abs());
            error_oriented = error_oriented.max((b.t as f64 - exact(ray, b.triangle)).abs());
            other_triangle += (a.triangle != b.triangle) as usize;
        }
        assert_eq!(unsplit.any_hit(ray), bvh.any_hit(ray), "{ray:?}");
    }
    eprintln!(
        "largest t error against the face's plane: unsplit {error_unsplit:.2e}, oriented \
         {error_oriented:.2e}; {other_triangle} hits on a neighbouring triangle"
    );
    // A sliver's t is found to about its aspect ratio (1,200) times f32's precision; the box is
    // 2 wide, so the error bound is about 1.4e-4 in either frame.
    assert!(error_oriented < 1.5e-4, "{error_oriented}");
    // Neighbouring slivers are 1/600 of the box apart: a hit a hair from their shared edge may
    // land on either side.
    assert!(
        other_triangle <= 20,
        "{other_triangle} hits on another triangle"
    );
    check_closed(
        "oriented sliver box",
        &bvh,
        Vec3::new(0.1, 0.2, -0.3),
        100_000,
    );
    // At the seams: every vertex on the box's edges and corners, and points between them, from
    // three points inside.
    let mut targets = Vec::new();
    for j in 0..=2 * k {
        let s = j as f32 / k as f32 - 1.0;
        for (a, b) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
            targets.extend([Vec3::new(s, a, b), Vec3::new(a, s, b), Vec3::new(a, b, s)]);
        }
    }
    let seam_rays: Vec<Ray> = [
        Vec3::new(0.1, 0.2, -0.3),
        Vec3::new(-0.7, 0.6, 0.5),
        Vec3::new(0.9, -0.9, 0.9),
    ]
    .into_iter()
    .flat_map(|o| {
        targets
            .iter()
            .map(move |&t| Ray::new(o, (t - o).normalize()))
    })
    .collect();
    assert!(seam_rays.len() > 40_000);
    check_all_hit("oriented sliver box seams", &bvh, &seam_rays);
}

/// The web's build (in slices of bounded work, one per frame) gives a tree as shallow as the
/// stack needs that finds the same closest hits as the whole build: on ordinary and coincident
/// geometry (chunks built by PLOC and the depth repair) and on slivers and a fan (by the bounded
/// SAH builder); at a zero budget each step does one bounded unit of work.
#[test]
fn a_sliced_build_finds_the_hits_of_the_whole_build() {
    let quad = [
        Vec3::new(-4.0, -1.0, 0.0),
        Vec3::new(-3.0, -1.0, 0.0),
        Vec3::new(-3.0, 1.0, 0.0),
    ];
    let mut ordinary = cube_sphere(64);
    ordinary.extend(std::iter::repeat_n(quad, 2000));
    check_sliced("sphere and coincident copies", &ordinary);
    let mut slivers = sliver_box(200);
    slivers.extend(scaled(&centre_fan(3000), 0.5, Vec3::new(3.0, 0.0, 0.0)));
    check_sliced("sliver box and fan", &slivers);
}

fn check_sliced(name: &str, tris: &[[Vec3; 3]]) {
    let geometry = SceneGeometry::from_triangles(tris);
    // The sliced build makes no oriented parts.
    let whole = SceneBvh::build_with(&geometry, splitting_only()).unwrap();
    let chunk = 2048;
    let mut build = SlicedBuild::new(geometry, BvhBuildSettings::default(), chunk);
    let sliced = loop {
        if let Some(result) = build.step(std::time::Duration::ZERO) {
            break SceneBvh::flat(result.unwrap(), vec![]);
        }
        assert!(build.steps() < 10_000, "{name}: the build does not finish");
    };
    let chunks = whole.reference_count().div_ceil(chunk) as u32;
    eprintln!(
        "{name}: {} triangles, {} boxes: whole build depth {}, sliced depth {} in {} steps \
         ({chunks} chunks), longest step {:?} of {:?} (whole build {:?})",
        tris.len(),
        whole.reference_count(),
        whole.blases[0].depth,
        sliced.blases[0].depth,
        build.steps(),
        build.longest_step(),
        build.worked(),
        whole.blases[0].build_time,
    );
    // At a zero budget a step is one unit of work: every chunk its own, and the linear passes
    // (traceable triangles, counting and emitting boxes, Morton codes, GPU arrays) and the sort.
    assert!(
        build.steps() >= chunks + 6,
        "{name}: {} steps for {chunks} chunks",
        build.steps()
    );
    let depth = sliced.blases[0].depth;
    assert!(depth <= MAX_DEPTH, "{name}: depth {depth}");
    assert_eq!(sliced.triangle_count(), whole.triangle_count(), "{name}");
    assert_eq!(sliced.reference_count(), whole.reference_count(), "{name}");

    let rays = random_rays(tris, 50_000, 17);
    let mut hits = 0;
    for ray in &rays {
        let (a, b) = (whole.closest_hit(ray), sliced.closest_hit(ray));
        assert_eq!(a.is_some(), b.is_some(), "{name}: {ray:?}: {a:?} vs {b:?}");
        if let (Some(a), Some(b)) = (a, b) {
            hits += 1;
            // Coincident copies tie exactly: any of them is the closest.
            let same_place = tris[a.triangle as usize] == tris[b.triangle as usize];
            assert!(
                a.triangle == b.triangle || same_place || edge_distance(a.barycentrics) < 1e-5,
                "{name}: {ray:?}: {a:?} vs {b:?}"
            );
            assert_eq!(a.t, b.t, "{name}: {ray:?}");
        }
        assert_eq!(whole.any_hit(ray), sliced.any_hit(ray), "{name}: {ray:?}");
    }
    eprintln!(
        "{name}: {hits} of {} rays hit, the same in both trees",
        rays.len()
    );
    assert!(hits > 2_000, "{name}: {hits} hits");
    if let Some(gpu) = gpu() {
        let p = compare(&sliced, &gpu, &rays[..20_000]);
        eprintln!("{name}, sliced: GPU vs CPU {p:?}");
        assert!(p.edge_ties <= 20, "{name}: {p:?}");
    }
}

/// The surface-area heuristic's cost of a BLAS (inner nodes 3, leaves one per triangle, each by
/// its area over the root's).
fn sah_cost(blas: &bevy_traced_gi::scene::Blas) -> f64 {
    let area = |n: &bevy_traced_gi::scene::bvh::GpuBvhNode| {
        let e = (Vec3::from(n.max) - Vec3::from(n.min)).max(Vec3::ZERO);
        (e.x * e.y + e.y * e.z + e.z * e.x) as f64
    };
    let cost: f64 = blas
        .nodes
        .iter()
        .map(|n| {
            area(n)
                * if n.prim_count > 0 {
                    n.prim_count as f64
                } else {
                    3.0
                }
        })
        .sum();
    cost / area(&blas.nodes[0])
}

/// Where PLOC builds a poor tree (two parallel layers of long boards: its clusters merge across
/// the gap) the build notices it on a sample and builds top-down by SAH instead; an ordinary
/// mesh keeps PLOC's tree as it was.
#[test]
fn parallel_layers_get_the_sah_tree_and_ordinary_meshes_keep_ploc() {
    let ploc_only = BvhBuildSettings {
        rebuild_degenerate: false,
        ..Default::default()
    };
    let boards = SceneGeometry::from_triangles(&layered_boards(5000));
    let default = SceneBvh::build(&boards).unwrap();
    let ploc = SceneBvh::build_with(&boards, ploc_only).unwrap();
    let (cost, ploc_cost) = (sah_cost(&default.blases[0]), sah_cost(&ploc.blases[0]));
    eprintln!("layered boards: SAH cost {cost:.1}, PLOC's {ploc_cost:.1}");
    assert!(cost * 4.0 < ploc_cost, "{cost} vs PLOC's {ploc_cost}");
    check("layered boards", &layered_boards(5000));

    let terrain = SceneGeometry::from_triangles(&terrain(100, 4));
    let (default, ploc) = (
        SceneBvh::build(&terrain).unwrap(),
        SceneBvh::build_with(&terrain, ploc_only).unwrap(),
    );
    assert_eq!(
        default.blases[0].nodes, ploc.blases[0].nodes,
        "a height field keeps PLOC's tree"
    );
}
