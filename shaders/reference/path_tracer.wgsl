// The reference: a path-traced estimate of the indirect diffuse irradiance at every pixel, the
// quantity the method approximates, accumulated over frames. Full resolution, independent random
// numbers, no near/far split, no AO, no filter. Paths start at the G-buffer surface with
// cosine-weighted directions. Light arrives at each path vertex from Bevy's lights (shadow rays,
// the hit shading the far trace uses; not at the first vertex: that is Bevy's direct light), from
// emissive surfaces (sampled by area and by direction, combined with multiple importance
// sampling, power heuristic) and from the sky. `reference_bounces` vertices after the first at
// most, with Russian roulette from the third. One bounce is the method's own far-field quantity.
//
// Per pixel the accumulation holds (Σ E.rgb, samples) and (Σ luminance(E)², -, -, -), so the
// output carries the mean and the standard error of its luminance (src/reference/mod.rs).
#import bevy_traced_gi::common::{settings, view_size, luminance, load_depth, is_sky, surface_ray_origin, world_normal, cosine_direction, random_unit, hash, PI}
#import bevy_traced_gi::scene::{Ray, RayHit, trace_closest, trace_any, continue_ray, hit_position, geometric_normal, hit_geometric_normal, NO_HIT}
#import bevy_traced_gi::hit_shading::{hit_reflected_light, hit_albedo, emission, hit_emission, miss_radiance, shadow_rays}
#import bevy_traced_gi::emitters::{emitters, emitter_area_density, power_heuristic, pick_emitter, point_on_emitter, uniform_barycentrics}

@group(2) @binding(0) var<storage, read_write> accumulation: array<vec4<f32>>;
// Mean irradiance (exposed, as the far trace stores it) and the standard error of its luminance.
@group(2) @binding(1) var reference_out: texture_storage_2d<rgba32float, write>;

// @group(2) @binding(2): the emitter list (bevy_traced_gi::emitters).
// The frame's ray counters: [0] rays traced, [1] shadow rays (src/render/stats.rs reads them back).
@group(2) @binding(3) var<storage, read_write> ray_counters: array<atomic<u32>, 2>;

// src/reference/mod.rs: ReferenceUniform.
struct ReferenceParams {
    // Path vertices per path.
    bounces: u32,
    // Paths per pixel each dispatch adds (1, or 0 to only write the output).
    samples: u32,
    // Seed of the random numbers.
    seed: u32,
}
@group(2) @binding(4) var<uniform> params: ReferenceParams;
// Rays this invocation traced (closest-hit; shadow rays count in `shadow_rays`).
var<private> traced_rays: u32 = 0u;

// Bounces after which paths may end at random (unbiased: survivors are weighted up).
const ROULETTE_AFTER: u32 = 2u;

// Where a path vertex is: the G-buffer surface (first vertex) or a ray hit.
struct Vertex {
    at_hit: bool,
    hit: RayHit,
    origin: vec3<f32>,
    // Normal of the side paths leave on.
    normal: vec3<f32>,
}

fn leave(v: Vertex, direction: vec3<f32>, tmax: f32) -> Ray {
    if v.at_hit {
        return continue_ray(v.hit, direction, tmax);
    }
    return Ray(v.origin, 0.0, direction, tmax);
}

// One area sample of the emissive surfaces: irradiance at `v` (MIS-weighted against cosine
// sampling of the same directions).
fn sample_emitters(v: Vertex, rng: ptr<function, u32>) -> vec3<f32> {
#ifdef EMISSIVE
    if emitters.count == 0u {
        return vec3(0.0);
    }
    let emitter = pick_emitter(random_unit(rng));
    let b = uniform_barycentrics(vec2(random_unit(rng), random_unit(rng)));
    let y = point_on_emitter(emitter, b);
    var x = v.origin;
    if v.at_hit {
        x = hit_position(v.hit);
    }
    let offset = y - x;
    let d2 = dot(offset, offset);
    let d = sqrt(d2);
    let direction = offset / max(d, 1e-30);
    let cos_x = dot(v.normal, direction);
    let cos_y = abs(dot(geometric_normal(emitter.instance, emitter.triangle), direction));
    if cos_x <= 0.0 || cos_y <= 1e-6 || d <= 0.0 {
        return vec3(0.0);
    }
    shadow_rays += 1u;
    if trace_any(leave(v, direction, d * 0.9999)) {
        return vec3(0.0);
    }
    let light_pdf = emitter_area_density(emitter.instance, emitter.triangle) * d2 / cos_y;
    let weight = power_heuristic(light_pdf, cos_x / PI);
    return emission(emitter.instance, emitter.triangle, b) * cos_x / light_pdf * weight;
#else
    return vec3(0.0);
#endif
}

// One path's estimate of the irradiance at a surface point.
fn path_irradiance(origin: vec3<f32>, n: vec3<f32>, rng: ptr<function, u32>) -> vec3<f32> {
    var v = Vertex(false, RayHit(0.0, NO_HIT, vec2(0.0), NO_HIT), origin, n);
    var value = vec3(0.0);
    // Light arriving at the current vertex counts × beta × factor: factor is 1 at the first
    // vertex (its irradiance is the result) and albedo / π at later ones (what they reflect).
    var beta = vec3(1.0);
    var factor = vec3(1.0);
    for (var bounce = 0u; bounce < params.bounces; bounce += 1u) {
        value += beta * factor * sample_emitters(v, rng);
        let direction = cosine_direction(v.normal, vec2(random_unit(rng), random_unit(rng)));
        let ray = leave(v, direction, 3.4e38);
        let bsdf_pdf = max(dot(v.normal, direction), 0.0) / PI;
        // Cosine sampling: f · cos / pdf = f · π.
        beta *= factor * PI;
        let hit = trace_closest(ray);
        traced_rays += 1u;
        if hit.triangle == NO_HIT {
            value += beta * miss_radiance(direction);
            break;
        }
        let emitted = hit_emission(hit);
        if any(emitted > vec3(0.0)) {
            let cos_y = abs(dot(hit_geometric_normal(hit), direction));
            let light_pdf = emitter_area_density(hit.instance, hit.triangle) * hit.t * hit.t / max(cos_y, 1e-6);
            value += beta * emitted * power_heuristic(bsdf_pdf, light_pdf);
        }
        value += beta * hit_reflected_light(hit, ray);
        if bounce + 1u >= params.bounces {
            break;
        }
        factor = hit_albedo(hit) / PI;
        if bounce >= ROULETTE_AFTER {
            let carried = beta * factor * PI;
            let survive = min(max(carried.r, max(carried.g, carried.b)), 0.95);
            if random_unit(rng) >= survive {
                break;
            }
            beta /= survive;
        }
        if all(factor <= vec3(0.0)) {
            break;
        }
        // Leave around the geometric normal: directions sampled around an interpolated normal
        // could dip under the triangle and leave a closed surface (0.6% lost in the furnace).
        let side = hit_geometric_normal(hit);
        v = Vertex(true, hit, vec3(0.0), select(side, -side, dot(side, direction) > 0.0));
    }
    return value;
}

@compute @workgroup_size(8, 8)
fn reference(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = view_size();
    if any(id.xy >= size) {
        return;
    }
    let index = id.y * size.x + id.x;
    var sum = accumulation[2u * index];
    var squares = accumulation[2u * index + 1u];
    let depth = load_depth(id.xy);
    if !is_sky(depth) {
        let n = world_normal(id.xy);
        let origin = surface_ray_origin(id.xy, depth, n);
        // One path per dispatch (src/reference/mod.rs dispatches once per sample): bounded work
        // per dispatch. A fresh stream per pixel and sample: samples are independent across
        // frames too.
        if params.samples > 0u {
            var rng = hash(index ^ hash(u32(sum.w) + params.seed * 0x9e3779b9u));
            let e = path_irradiance(origin, n, &rng);
            sum += vec4(e, 1.0);
            squares.x += luminance(e) * luminance(e);
        }
        accumulation[2u * index] = sum;
        accumulation[2u * index + 1u] = squares;
    }
    let count = max(sum.w, 1.0);
    let mean = sum.rgb / count;
    // Unbiased sample variance of the luminance, then the standard error of its mean.
    let variance = max(squares.x - count * luminance(mean) * luminance(mean), 0.0) / max(count - 1.0, 1.0);
    textureStore(reference_out, vec2<i32>(id.xy), vec4(mean, sqrt(variance / count)));
    atomicAdd(&ray_counters[0], traced_rays);
    atomicAdd(&ray_counters[1], shadow_rays);
}
