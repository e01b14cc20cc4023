// The scene as the GPU traces it: BVH nodes, triangles in BVH order, shading data and materials
// (layouts: src/scene/bvh.rs), and the ray queries over them. src/ray_query/cpu.rs is the same
// algorithm in Rust, step for step: change both together (tests/ray_query_parity.rs checks them).
//
// Import with braces and use names unqualified: the headless ray-query API assembles this file
// by concatenation, without Bevy's shader composer.
#define_import_path bevy_traced_gi::scene

struct BvhNode {
    min: vec3<f32>,
    // Triangles in a leaf; 0 for an inner node.
    prim_count: u32,
    max: vec3<f32>,
    // Inner node: first of two adjacent children. Leaf: first triangle.
    first_index: u32,
}

struct TriangleShading {
    // Per-vertex normals, octahedral in two snorm16.
    normals: array<u32, 3>,
    material: u32,
}

struct Material {
    base_color: vec3<f32>,
    metallic: f32,
    emissive: vec3<f32>,
    emissive_exposure_weight: f32,
}

@group(1) @binding(0) var<storage, read> bvh_nodes: array<BvhNode>;
// Nine floats per triangle (vertices a, b, c): vec3 arrays would pad each vertex to 16 bytes.
@group(1) @binding(1) var<storage, read> triangle_positions: array<f32>;
@group(1) @binding(2) var<storage, read> triangle_shading: array<TriangleShading>;
@group(1) @binding(3) var<storage, read> materials: array<Material>;

// Entries in the traversal stack: one per BVH level (SceneBvh::build bounds every tree to
// MAX_DEPTH = this many levels, src/scene/bvh/bounded.rs).
const TRAVERSAL_STACK_SIZE: u32 = 64u;
const NO_HIT: u32 = 0xffffffffu;
// Box far planes are pushed out by 2·gamma(3) so rounding cannot lose rays through exact box
// corners and edges (PBRT 4, 6.8.2). gamma(3) = 3u / (1 - 3u), u = 2^-24.
const BOX_FAR_PAD: f32 = 1.0000004;
// Stand-in for 1/0 on axes the ray does not move along: finite, so 0·(1/d) never makes a NaN.
const HUGE_INV_DIR: f32 = 1e30;

struct Ray {
    origin: vec3<f32>,
    // Hits count for t in (tmin, tmax), t in units of |direction|.
    tmin: f32,
    direction: vec3<f32>,
    tmax: f32,
}

struct RayHit {
    t: f32,
    // Triangle in BVH order (an index into triangle_shading); NO_HIT for a miss.
    triangle: u32,
    // Weights of vertices b and c; a's is 1 - u - v.
    barycentrics: vec2<f32>,
}

fn triangle_vertex(triangle: u32, vertex: u32) -> vec3<f32> {
    let i = triangle * 9u + vertex * 3u;
    return vec3(triangle_positions[i], triangle_positions[i + 1u], triangle_positions[i + 2u]);
}

// What the watertight test precomputes per ray (Woop, Benthin, Wald, JCGT 2013): the axis the
// ray moves along most (kz) becomes "depth", the other two are sheared so the ray runs along it.
struct WatertightRay {
    origin: vec3<f32>,
    kx: u32,
    ky: u32,
    kz: u32,
    shear: vec3<f32>,
}

fn max_axis(v: vec3<f32>) -> u32 {
    if v.x >= v.y && v.x >= v.z { return 0u; }
    if v.y >= v.z { return 1u; }
    return 2u;
}

fn watertight_ray(ray: Ray) -> WatertightRay {
    let kz = max_axis(abs(ray.direction));
    var kx = (kz + 1u) % 3u;
    var ky = (kx + 1u) % 3u;
    // Keep the winding: swap when looking down the negative axis.
    if ray.direction[kz] < 0.0 {
        let k = kx;
        kx = ky;
        ky = k;
    }
    let dz = ray.direction[kz];
    let shear = vec3(ray.direction[kx] / dz, ray.direction[ky] / dz, 1.0 / dz);
    return WatertightRay(ray.origin, kx, ky, kz, shear);
}

// 2D edge function p × q. Both triangles that share an edge compute it from the same operands in
// the same order (the lexicographically smaller point first, then negate), so the two results
// are exact negatives even where a compiler fuses the products into FMAs.
fn edge_function(p: vec2<f32>, q: vec2<f32>) -> f32 {
    if p.x < q.x || (p.x == q.x && p.y < q.y) {
        return p.x * q.y - p.y * q.x;
    }
    return -(q.x * p.y - q.y * p.x);
}

// Watertight ray/triangle test. Returns (t, u, v) with t > 0 only for a hit in (tmin, tmax).
// A ray exactly through a shared edge or vertex hits every triangle around it (double hits are
// harmless): without f64 there is no tie-breaking fallback, and none is needed for coverage.
fn intersect_triangle(ray: WatertightRay, triangle: u32, tmin: f32, tmax: f32) -> vec3<f32> {
    let a = triangle_vertex(triangle, 0u) - ray.origin;
    let b = triangle_vertex(triangle, 1u) - ray.origin;
    let c = triangle_vertex(triangle, 2u) - ray.origin;
    let a2 = vec2(a[ray.kx] - ray.shear.x * a[ray.kz], a[ray.ky] - ray.shear.y * a[ray.kz]);
    let b2 = vec2(b[ray.kx] - ray.shear.x * b[ray.kz], b[ray.ky] - ray.shear.y * b[ray.kz]);
    let c2 = vec2(c[ray.kx] - ray.shear.x * c[ray.kz], c[ray.ky] - ray.shear.y * c[ray.kz]);
    let u = edge_function(c2, b2);
    let v = edge_function(a2, c2);
    let w = edge_function(b2, a2);
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return vec3(-1.0);
    }
    let det = u + v + w;
    if det == 0.0 {
        return vec3(-1.0);
    }
    let depth = u * (ray.shear.z * a[ray.kz]) + v * (ray.shear.z * b[ray.kz]) + w * (ray.shear.z * c[ray.kz]);
    let t = depth / det;
    if !(t > tmin && t < tmax) {
        return vec3(-1.0);
    }
    return vec3(t, v / det, w / det);
}

// Slab test; returns the entry distance, or -1 when the box is missed within [tmin, tmax].
fn intersect_box(node: BvhNode, origin: vec3<f32>, inv_dir: vec3<f32>, tmin: f32, tmax: f32) -> f32 {
    let t0 = (node.min - origin) * inv_dir;
    let t1 = (node.max - origin) * inv_dir;
    let near = min(t0, t1);
    let far = max(t0, t1);
    let t_near = max(max(near.x, near.y), max(near.z, tmin));
    let t_far = min(min(far.x, far.y), far.z) * BOX_FAR_PAD;
    if t_near <= min(t_far, tmax) {
        return t_near;
    }
    return -1.0;
}

fn safe_inverse(d: f32) -> f32 {
    if abs(d) < 1e-30 {
        return select(HUGE_INV_DIR, -HUGE_INV_DIR, (bitcast<u32>(d) >> 31u) == 1u);
    }
    return 1.0 / d;
}

// Walks the BVH nearest child first. any_hit stops at the first hit (shadow rays); otherwise the
// closest hit in (tmin, tmax) is returned. The root's box is not tested: its children's are.
fn traverse(ray: Ray, any_hit: bool) -> RayHit {
    var hit = RayHit(ray.tmax, NO_HIT, vec2(0.0));
    if all(ray.direction == vec3(0.0)) {
        return hit;
    }
    let wray = watertight_ray(ray);
    let inv_dir = vec3(safe_inverse(ray.direction.x), safe_inverse(ray.direction.y), safe_inverse(ray.direction.z));
    var stack: array<u32, TRAVERSAL_STACK_SIZE>;
    var stack_size = 0u;
    var node_index = 0u;
    loop {
        let node = bvh_nodes[node_index];
        if node.prim_count == 0u {
            let left = node.first_index;
            let right = left + 1u;
            let t_left = intersect_box(bvh_nodes[left], ray.origin, inv_dir, ray.tmin, hit.t);
            let t_right = intersect_box(bvh_nodes[right], ray.origin, inv_dir, ray.tmin, hit.t);
            if t_left >= 0.0 && t_right >= 0.0 {
                let near_is_left = t_left <= t_right;
                node_index = select(right, left, near_is_left);
                stack[stack_size] = select(left, right, near_is_left);
                stack_size += 1u;
                continue;
            }
            if t_left >= 0.0 {
                node_index = left;
                continue;
            }
            if t_right >= 0.0 {
                node_index = right;
                continue;
            }
        } else {
            for (var i = 0u; i < node.prim_count; i += 1u) {
                let triangle = node.first_index + i;
                let tuv = intersect_triangle(wray, triangle, ray.tmin, hit.t);
                if tuv.x > 0.0 {
                    hit = RayHit(tuv.x, triangle, tuv.yz);
                    if any_hit {
                        return hit;
                    }
                }
            }
        }
        if stack_size == 0u {
            break;
        }
        stack_size -= 1u;
        node_index = stack[stack_size];
    }
    return hit;
}

// Closest hit in (ray.tmin, ray.tmax); hit.triangle == NO_HIT for a miss.
fn trace_closest(ray: Ray) -> RayHit {
    return traverse(ray, false);
}

// Whether anything lies in (ray.tmin, ray.tmax): for shadow rays.
fn trace_any(ray: Ray) -> bool {
    return traverse(ray, true).triangle != NO_HIT;
}

// Hit point from barycentrics: more precise than origin + t·direction (Wächter & Binder).
fn hit_position(hit: RayHit) -> vec3<f32> {
    let a = triangle_vertex(hit.triangle, 0u);
    let b = triangle_vertex(hit.triangle, 1u);
    let c = triangle_vertex(hit.triangle, 2u);
    return a + hit.barycentrics.x * (b - a) + hit.barycentrics.y * (c - a);
}

// Unit normal of the triangle's plane (counter-clockwise front).
fn triangle_geometric_normal(triangle: u32) -> vec3<f32> {
    let a = triangle_vertex(triangle, 0u);
    return normalize(cross(triangle_vertex(triangle, 1u) - a, triangle_vertex(triangle, 2u) - a));
}

fn decode_normal(packed: u32) -> vec3<f32> {
    let e = unpack2x16snorm(packed);
    var n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    let t = max(-n.z, 0.0);
    n.x += select(t, -t, n.x >= 0.0);
    n.y += select(t, -t, n.y >= 0.0);
    return normalize(n);
}

// Interpolated vertex normal at a hit.
fn hit_shading_normal(hit: RayHit) -> vec3<f32> {
    let s = triangle_shading[hit.triangle];
    let w = vec3(1.0 - hit.barycentrics.x - hit.barycentrics.y, hit.barycentrics);
    let n = w.x * decode_normal(s.normals[0]) + w.y * decode_normal(s.normals[1]) + w.z * decode_normal(s.normals[2]);
    return normalize(n);
}

// A ray leaving `hit` along `direction`, from the hit point moved off the surface to the side
// `direction` points to: tmin = 0, so nothing at all is lost near the surface.
fn continue_ray(hit: RayHit, direction: vec3<f32>, tmax: f32) -> Ray {
    let n = triangle_geometric_normal(hit.triangle);
    let side = select(-1.0, 1.0, dot(n, direction) >= 0.0);
    return Ray(offset_ray_origin(hit_position(hit), side * n), 0.0, direction, tmax);
}

// Moves a point off a surface along the geometric normal `n` (pointing to the side the new ray
// leaves on) by a few ulps of its coordinates, so the new ray, with tmin = 0, cannot hit the
// surface it starts on at any scale (Wächter & Binder, Ray Tracing Gems ch. 6).
fn offset_ray_origin(p: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    // Near the origin ulps are tiny: move by a fixed distance instead.
    let origin = 1.0 / 32.0;
    let float_scale = 1.0 / 65536.0;
    let int_scale = 256.0;
    let of_i = vec3<i32>(int_scale * n);
    let p_i = bitcast<vec3<f32>>(bitcast<vec3<i32>>(p) + select(of_i, -of_i, p < vec3(0.0)));
    return select(p_i, p + float_scale * n, abs(p) < vec3(origin));
}
