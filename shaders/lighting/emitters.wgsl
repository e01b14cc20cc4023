// The scene's emissive triangles as a list to sample (src/lighting/emitters.rs builds it):
// a triangle is picked with probability ∝ area × luminance of its emission, then a point on it
// uniformly, so a point y on emitter t has area density luminance_t / Σ area × luminance. Passes
// that sample emitters bind the list at @group(2) @binding(2) (the far trace, the reference).
#define_import_path bevy_traced_gi::emitters

#import bevy_traced_gi::common::luminance
#import bevy_traced_gi::scene::{triangle_material, world_triangle_vertex}

struct Emitter {
    // The instance and its triangle (in the triangle buffers).
    instance: u32,
    triangle: u32,
    // Cumulative probability up to and including this one (the last is 1).
    cdf: f32,
}

struct Emitters {
    count: u32,
    // Σ area × luminance(emissive) × emissive_texture_mean.
    total_weight: f32,
    entries: array<Emitter>,
}

@group(2) @binding(2) var<storage, read> emitters: Emitters;

// Probability density per unit area of sampling a point on emissive triangle `triangle` of
// `instance` (src/scene/layout.rs: GpuMaterial::emitted_luminance).
fn emitter_area_density(instance: u32, triangle: u32) -> f32 {
    let m = triangle_material(instance, triangle);
    return luminance(m.emissive) * m.emissive_texture_mean / emitters.total_weight;
}

// The power heuristic (β = 2) weight of a strategy of density `a` against one of density `b`.
fn power_heuristic(a: f32, b: f32) -> f32 {
    return a * a / max(a * a + b * b, 1e-30);
}

// The emitter whose cumulative probability interval holds `u` (binary search); call only when
// `emitters.count > 0`.
fn pick_emitter(u: f32) -> Emitter {
    var lo = 0u;
    var hi = emitters.count - 1u;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if emitters.entries[mid].cdf <= u {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return emitters.entries[lo];
}

// Barycentrics (weights of vertices b and c) of a uniform point on a triangle, from two
// uniform numbers.
fn uniform_barycentrics(u: vec2<f32>) -> vec2<f32> {
    let su = sqrt(u.x);
    return vec2(su * (1.0 - u.y), su * u.y);
}

// The point of barycentrics `b` on an emitter's triangle, in world space.
fn point_on_emitter(e: Emitter, b: vec2<f32>) -> vec3<f32> {
    return world_triangle_vertex(e.instance, e.triangle, 0u) * (1.0 - b.x - b.y) + world_triangle_vertex(e.instance, e.triangle, 1u) * b.x + world_triangle_vertex(e.instance, e.triangle, 2u) * b.y;
}
