// The scene as the GPU traces it: the TLAS over instances and the BLASes (each mesh's BVH nodes,
// triangles in BVH order and shading data, in the mesh's space), and the tables: the instances
// that place BLASes in the world, and materials (layouts: src/scene/layout.rs, src/scene/gpu.rs);
// the materials' texture layers (src/scene/textures.rs); and the ray queries over them, which
// pass through alpha-masked triangles where their alpha is below the cutoff. src/ray_query/cpu.rs is the same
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
    // Texture coordinates of vertex a, and b's and c's less a's as two half floats each.
    uv_a: vec2<f32>,
    uv_deltas: array<u32, 2>,
}

struct Material {
    base_color: vec3<f32>,
    metallic: f32,
    emissive: vec3<f32>,
    emissive_exposure_weight: f32,
    // uv' = uv_transform · uv + uv_offset (Bevy's uv_transform).
    uv_transform: mat2x2<f32>,
    uv_offset: vec2<f32>,
    // Texture references: layer in the low 16 bits (NO_TEXTURE for none), wrap modes along u
    // and v in the 2 bits above each.
    base_color_texture: u32,
    emissive_texture: u32,
    alpha: f32,
    // Rays pass where alpha is below it (0: opaque).
    alpha_cutoff: f32,
    // The emissive texture's mean luminance factor (1 without one): what emitters are picked by.
    emissive_texture_mean: f32,
}

struct Instance {
    // Rows of the 3×4 affine matrices.
    world_from_object: mat3x4<f32>,
    object_from_world: mat3x4<f32>,
    // Where its BLAS starts: indices inside a BLAS are relative to these.
    node_base: u32,
    triangle_base: u32,
    material_base: u32,
}

// The TLAS's nodes (from 0, in room kept for it), then every BLAS's, one after the other.
@group(1) @binding(0) var<storage, read> scene_nodes: array<BvhNode>;
// Nine floats per triangle (vertices a, b, c): vec3 arrays would pad each vertex to 16 bytes.
@group(1) @binding(1) var<storage, read> triangle_positions: array<f32>;
@group(1) @binding(2) var<storage, read> triangle_shading: array<TriangleShading>;
// Rows of 16 bytes: a header (TLAS nodes, first instance row, first material row, instances),
// then instances (7 rows each) and materials (5). One buffer for both because WebGPU allows 8
// storage buffers per stage and the reference needs every one.
@group(1) @binding(3) var<storage, read> scene_tables: array<vec4<u32>>;
// The materials' textures, one TEXTURE_LAYER_SIZE² layer each, sRGB (read as linear colour).
@group(1) @binding(4) var scene_textures: texture_2d_array<f32>;

// src/scene/textures.rs: TEXTURE_LAYER_SIZE; src/scene/layout.rs: NO_TEXTURE.
const TEXTURE_LAYER_SIZE: i32 = 64;
const NO_TEXTURE: u32 = 0xffffu;
const WRAP_REPEAT: u32 = 1u;
const WRAP_MIRROR: u32 = 2u;

// Entries in the traversal stack: a path through the TLAS and one through a BLAS at once
// (TLAS_MAX_DEPTH + MAX_DEPTH levels in src/scene/bvh/mod.rs, bounded by their builders).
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
    // Triangle in the triangle buffers (an index into triangle_shading); NO_HIT for a miss.
    triangle: u32,
    // Weights of vertices b and c; a's is 1 - u - v.
    barycentrics: vec2<f32>,
    // The instance hit.
    instance: u32,
}

// First row of instance `index` in the tables (7 rows each: world_from_object, object_from_world,
// then the bases).
fn instance_row(index: u32) -> u32 {
    return scene_tables[0].y + 7u * index;
}

fn instance_record(index: u32) -> Instance {
    let row = instance_row(index);
    let rows = array(scene_tables[row], scene_tables[row + 1u], scene_tables[row + 2u], scene_tables[row + 3u], scene_tables[row + 4u], scene_tables[row + 5u]);
    let bases = scene_tables[row + 6u];
    return Instance(
        mat3x4(bitcast<vec4<f32>>(rows[0]), bitcast<vec4<f32>>(rows[1]), bitcast<vec4<f32>>(rows[2])),
        mat3x4(bitcast<vec4<f32>>(rows[3]), bitcast<vec4<f32>>(rows[4]), bitcast<vec4<f32>>(rows[5])),
        bases.x,
        bases.y,
        bases.z,
    );
}

fn material(index: u32) -> Material {
    let row = scene_tables[0].z + 5u * index;
    let a = bitcast<vec4<f32>>(scene_tables[row]);
    let b = bitcast<vec4<f32>>(scene_tables[row + 1u]);
    let c = bitcast<vec4<f32>>(scene_tables[row + 2u]);
    let d = scene_tables[row + 3u];
    let e = bitcast<vec4<f32>>(scene_tables[row + 4u]);
    return Material(a.xyz, a.w, b.xyz, b.w, mat2x2(c.xy, c.zw), bitcast<vec2<f32>>(d.xy), d.z, d.w, e.x, e.y, e.z);
}

// Texel `i` of a row of TEXTURE_LAYER_SIZE wrapped into it (src/scene/textures.rs: TextureWrap).
fn wrap_texel(i: i32, mode: u32) -> i32 {
    let n = TEXTURE_LAYER_SIZE;
    if mode == WRAP_REPEAT {
        return ((i % n) + n) % n;
    }
    if mode == WRAP_MIRROR {
        let m = ((i % (2 * n)) + 2 * n) % (2 * n);
        return select(m, 2 * n - 1 - m, m >= n);
    }
    return clamp(i, 0, n - 1);
}

fn texel(texture: u32, x: i32, y: i32) -> vec4<f32> {
    let at = vec2(wrap_texel(x, (texture >> 16u) & 3u), wrap_texel(y, (texture >> 18u) & 3u));
    return textureLoad(scene_textures, at, i32(texture & 0xffffu), 0);
}

// A texture coordinate in texels, finite and within what an i32 holds (NaN reads texel 0).
fn texel_coordinate(uv: vec2<f32>) -> vec2<f32> {
    let x = uv * f32(TEXTURE_LAYER_SIZE);
    return select(vec2(0.0), x, abs(x) < vec2(1e7));
}

// Whether `texture` names a layer the array holds (else it reads as white, opaque).
fn has_layer(texture: u32) -> bool {
    let layer = texture & 0xffffu;
    return layer != NO_TEXTURE && layer < textureNumLayers(scene_textures);
}

// Linear RGBA of `texture` at `uv`, bilinear between texel centres; white without a texture.
fn sample_texture(texture: u32, uv: vec2<f32>) -> vec4<f32> {
    if !has_layer(texture) {
        return vec4(1.0);
    }
    let p = texel_coordinate(uv) - 0.5;
    let i = floor(p);
    let f = p - i;
    let x = i32(i.x);
    let y = i32(i.y);
    let top = mix(texel(texture, x, y), texel(texture, x + 1, y), f.x);
    let bottom = mix(texel(texture, x, y + 1), texel(texture, x + 1, y + 1), f.x);
    return mix(top, bottom, f.y);
}

// Alpha of the texel `uv` falls in (the alpha test's); 1 without a texture.
fn texture_alpha(texture: u32, uv: vec2<f32>) -> f32 {
    if !has_layer(texture) {
        return 1.0;
    }
    let i = floor(texel_coordinate(uv));
    return texel(texture, i32(i.x), i32(i.y)).a;
}

// Texture coordinates on triangle `triangle` at barycentrics `b` (weights of vertices b and c).
fn triangle_uv(triangle: u32, b: vec2<f32>) -> vec2<f32> {
    let s = triangle_shading[triangle];
    return s.uv_a + b.x * unpack2x16float(s.uv_deltas[0]) + b.y * unpack2x16float(s.uv_deltas[1]);
}

fn material_uv(m: Material, uv: vec2<f32>) -> vec2<f32> {
    return m.uv_transform * uv + m.uv_offset;
}

// Whether a ray passes through triangle `triangle` (of an instance with material base
// `material_base`) at barycentrics `b`: its material is masked and its alpha there below the
// cutoff (src/ray_query/cpu.rs: passes_through).
fn passes_through(material_base: u32, triangle: u32, b: vec2<f32>) -> bool {
    let m = material(material_base + triangle_shading[triangle].material);
    if m.alpha_cutoff <= 0.0 {
        return false;
    }
    let uv = material_uv(m, triangle_uv(triangle, b));
    return m.alpha * texture_alpha(m.base_color_texture, uv) < m.alpha_cutoff;
}

// m · (p, 1), row by row (src/ray_query/cpu.rs: transform_point).
fn transform_point(m: mat3x4<f32>, p: vec3<f32>) -> vec3<f32> {
    return vec3(
        m[0].x * p.x + m[0].y * p.y + m[0].z * p.z + m[0].w,
        m[1].x * p.x + m[1].y * p.y + m[1].z * p.z + m[1].w,
        m[2].x * p.x + m[2].y * p.y + m[2].z * p.z + m[2].w,
    );
}

// m · (d, 0), row by row.
fn transform_vector(m: mat3x4<f32>, d: vec3<f32>) -> vec3<f32> {
    return vec3(
        m[0].x * d.x + m[0].y * d.y + m[0].z * d.z,
        m[1].x * d.x + m[1].y * d.y + m[1].z * d.z,
        m[2].x * d.x + m[2].y * d.y + m[2].z * d.z,
    );
}

// An object-space normal in world space: by the inverse transpose (object_from_world's
// transpose), so it stays perpendicular to the surface under non-uniform scale.
fn normal_to_world(instance: Instance, n: vec3<f32>) -> vec3<f32> {
    let m = instance.object_from_world;
    return normalize(vec3(
        m[0].x * n.x + m[1].x * n.y + m[2].x * n.z,
        m[0].y * n.x + m[1].y * n.y + m[2].y * n.z,
        m[0].z * n.x + m[1].z * n.y + m[2].z * n.z,
    ));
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

fn inverse_direction(d: vec3<f32>) -> vec3<f32> {
    return vec3(safe_inverse(d.x), safe_inverse(d.y), safe_inverse(d.z));
}

// Walks the TLAS and, from each instance it reaches, that instance's BLAS with the ray in object
// space (not normalised, so t stays the world's), nearest child first, on one stack. any_hit
// stops at the first hit (shadow rays); otherwise the closest hit in (tmin, tmax) is returned.
// Root boxes are not tested: their children's are (a TLAS leaf's box is its BLAS's root's).
fn traverse(ray: Ray, any_hit: bool) -> RayHit {
    var hit = RayHit(ray.tmax, NO_HIT, vec2(0.0), NO_HIT);
    if all(ray.direction == vec3(0.0)) {
        return hit;
    }
    let world_inv_dir = inverse_direction(ray.direction);
    var origin = ray.origin;
    var inv_dir = world_inv_dir;
    // Set up for each instance's object space as the ray enters its BLAS.
    var wray: WatertightRay;
    var stack: array<u32, TRAVERSAL_STACK_SIZE>;
    var stack_size = 0u;
    var node_index = 0u;
    // The BLAS being walked: its instance, where its nodes and triangles start, and the stack
    // size when it was entered (popping below it returns to the TLAS).
    var in_blas = false;
    var instance = 0u;
    var node_base = 0u;
    var triangle_base = 0u;
    var material_base = 0u;
    // Whether the BLAS's triangles are alpha-tested (the instance shows a masked material).
    var masked = false;
    var blas_stack_base = 0u;
    loop {
        // The TLAS's nodes start the buffer (node_base 0), each BLAS's at its base.
        let node = scene_nodes[node_base + node_index];
        if node.prim_count == 0u {
            let left = node.first_index;
            let right = left + 1u;
            let t_left = intersect_box(scene_nodes[node_base + left], origin, inv_dir, ray.tmin, hit.t);
            let t_right = intersect_box(scene_nodes[node_base + right], origin, inv_dir, ray.tmin, hit.t);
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
        } else if in_blas {
            for (var i = 0u; i < node.prim_count; i += 1u) {
                let triangle = triangle_base + node.first_index + i;
                let tuv = intersect_triangle(wray, triangle, ray.tmin, hit.t);
                if tuv.x > 0.0 {
                    // Left out of pipelines specialised on a scene without masks (SCENE_OPAQUE).
#ifndef SCENE_OPAQUE
                    if masked && passes_through(material_base, triangle, tuv.yz) {
                        continue;
                    }
#endif
                    hit = RayHit(tuv.x, triangle, tuv.yz, instance);
                    if any_hit {
                        return hit;
                    }
                }
            }
        } else {
            // A TLAS leaf: enter its instance's BLAS at the root, the ray in object space.
            instance = node.first_index;
            // Only what entering needs: the inverse transform and where the BLAS starts.
            let row = instance_row(instance);
            let object_from_world = mat3x4(bitcast<vec4<f32>>(scene_tables[row + 3u]), bitcast<vec4<f32>>(scene_tables[row + 4u]), bitcast<vec4<f32>>(scene_tables[row + 5u]));
            let bases = scene_tables[row + 6u];
            let object_ray = Ray(transform_point(object_from_world, ray.origin), ray.tmin, transform_vector(object_from_world, ray.direction), ray.tmax);
            origin = object_ray.origin;
            inv_dir = inverse_direction(object_ray.direction);
            wray = watertight_ray(object_ray);
            node_base = bases.x;
            triangle_base = bases.y;
            material_base = bases.z;
            masked = bases.w != 0u;
            in_blas = true;
            blas_stack_base = stack_size;
            node_index = 0u;
            continue;
        }
        if in_blas && stack_size == blas_stack_base {
            // The BLAS is done: back to the world's ray and the TLAS (which tests no triangle,
            // so the watertight set-up can wait for the next instance).
            in_blas = false;
            node_base = 0u;
            origin = ray.origin;
            inv_dir = world_inv_dir;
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

// Hit point from object-space barycentrics, then placed in the world: more precise than
// origin + t·direction (Wächter & Binder).
fn hit_position(hit: RayHit) -> vec3<f32> {
    let a = triangle_vertex(hit.triangle, 0u);
    let b = triangle_vertex(hit.triangle, 1u);
    let c = triangle_vertex(hit.triangle, 2u);
    return transform_point(instance_record(hit.instance).world_from_object, a + hit.barycentrics.x * (b - a) + hit.barycentrics.y * (c - a));
}

// A triangle's vertex in world space, placed by `instance`.
fn world_triangle_vertex(instance: u32, triangle: u32, vertex: u32) -> vec3<f32> {
    return transform_point(instance_record(instance).world_from_object, triangle_vertex(triangle, vertex));
}

// Unit normal of a triangle's plane in world space: the object-space counter-clockwise normal,
// by the inverse transpose (a mirroring instance keeps the side its mesh's normals are on).
fn geometric_normal(instance: u32, triangle: u32) -> vec3<f32> {
    let a = triangle_vertex(triangle, 0u);
    return normal_to_world(instance_record(instance), cross(triangle_vertex(triangle, 1u) - a, triangle_vertex(triangle, 2u) - a));
}

fn hit_geometric_normal(hit: RayHit) -> vec3<f32> {
    return geometric_normal(hit.instance, hit.triangle);
}

// The material of an instance's triangle.
fn triangle_material(instance: u32, triangle: u32) -> Material {
    return material(instance_record(instance).material_base + triangle_shading[triangle].material);
}

fn hit_material(hit: RayHit) -> Material {
    return triangle_material(hit.instance, hit.triangle);
}

// The hit material's texture coordinates at `hit` (its uv_transform applied).
fn hit_uv(hit: RayHit, m: Material) -> vec2<f32> {
    return material_uv(m, triangle_uv(hit.triangle, hit.barycentrics));
}

// The octahedral map of a unit vector onto [-1, 1]² and back: the scene's vertex normals
// (`encode_normal` in src/scene/bvh), the world cache's cell normals and the spatiotemporal
// filter's guides all use it.
fn octahedral(n: vec3<f32>) -> vec2<f32> {
    let o = n.xy / (abs(n.x) + abs(n.y) + abs(n.z));
    let folded = (1.0 - abs(o.yx)) * select(vec2(-1.0), vec2(1.0), o >= vec2(0.0));
    return select(o, folded, n.z < 0.0);
}

fn from_octahedral(e: vec2<f32>) -> vec3<f32> {
    return normalize(octahedral_direction(e));
}

// The direction an octahedral code stands for, of length between 1/√3 and 1: `from_octahedral`
// without its normalisation, for weights that can do without the square root
// (shaders/gi/filter/spatiotemporal/shared.wgsl: normal_similarity).
fn octahedral_direction(e: vec2<f32>) -> vec3<f32> {
    var n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    let t = max(-n.z, 0.0);
    n.x += select(t, -t, n.x >= 0.0);
    n.y += select(t, -t, n.y >= 0.0);
    return n;
}

// A unit vector as two snorm16, octahedral.
fn encode_normal(n: vec3<f32>) -> u32 {
    return pack2x16snorm(octahedral(n));
}

fn decode_normal(packed: u32) -> vec3<f32> {
    return from_octahedral(unpack2x16snorm(packed));
}

// Interpolated vertex normal at a hit, in world space.
fn hit_shading_normal(hit: RayHit) -> vec3<f32> {
    let s = triangle_shading[hit.triangle];
    let w = vec3(1.0 - hit.barycentrics.x - hit.barycentrics.y, hit.barycentrics);
    let n = w.x * decode_normal(s.normals[0]) + w.y * decode_normal(s.normals[1]) + w.z * decode_normal(s.normals[2]);
    return normal_to_world(instance_record(hit.instance), n);
}

// A ray leaving `hit` along `direction`, from the hit point moved off the surface to the side
// `direction` points to: tmin = 0, so nothing at all is lost near the surface.
fn continue_ray(hit: RayHit, direction: vec3<f32>, tmax: f32) -> Ray {
    return surface_ray(hit_position(hit), hit_geometric_normal(hit), direction, tmax);
}

// A ray leaving the surface at `p` (unit geometric normal `g`, either side) along `direction`,
// as `continue_ray`, for a caller that has the point and normal already.
fn surface_ray(p: vec3<f32>, g: vec3<f32>, direction: vec3<f32>, tmax: f32) -> Ray {
    let side = select(-1.0, 1.0, dot(g, direction) >= 0.0);
    return Ray(offset_ray_origin(p, side * g), 0.0, direction, tmax);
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
