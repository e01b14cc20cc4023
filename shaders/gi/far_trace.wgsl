// Far-field irradiance: per traced pixel, a few cosine-weighted rays from the G-buffer surface,
// radiance at their hits (or the sky), irradiance E = π · mean(L) stored unmultiplied by the
// pixel's albedo, exposed as Bevy's HDR target is. Where the scene has emissive surfaces, as many
// points on them are sampled by area × luminance, with a shadow ray each, and combined with the
// cosine rays' hits on them by multiple importance sampling (power heuristic), so that small
// emitters the cosine rays rarely find are not left to chance. Alpha holds the pixel's linear
// depth for the edge-aware filter (0 for sky pixels, which are not traced). With WORLD_CACHE
// (multi-bounce), a hit also reflects the irradiance the world cache holds for it: the light
// that reached it after any number of bounces, so the pixel gets them all.
//
// Hits close by are shaded as any other (the paper takes occluders within the AO radius as
// black; a sunlit wall beside a floor is not), so E is the whole hemisphere's irradiance,
// occlusion included. The near field only adds the detail a traced pixel does not resolve
// (shaders/gi/composite.wgsl, near_field_detail: visibility over its traced block's mean).
#import bevy_traced_gi::common::{view, settings, world_position, view_size, load_depth, is_sky, is_finite, luminance, surface_ray_origin, world_normal, linear_depth, r2_sample, cosine_direction, hash, hash_to_unit, PI}
#import bevy_traced_gi::scene::{Ray, RayHit, trace_closest, trace_any, geometric_normal, NO_HIT}
#import bevy_traced_gi::hit_shading::{HitSurface, hit_surface, reflected_light_at, surface_reflected_light, emission, hit_emission, miss_radiance, shadow_rays}
#import bevy_traced_gi::world_cache::{world_cache_irradiance, world_cache_irradiance_at}
#import bevy_traced_gi::emitters::{emitters, emitter_area_density, power_heuristic, pick_emitter, point_on_emitter, uniform_barycentrics}

@group(2) @binding(0) var far_irradiance_out: texture_storage_2d<rgba16float, write>;
// The frame's ray counters: [0] rays traced, [1] shadow rays (src/render/stats.rs reads them back).
@group(2) @binding(1) var<storage, read_write> ray_counters: array<atomic<u32>, 4>;

// src/gi/far_trace/mod.rs: FarTraceUniform.
struct FarTraceParams {
    rays_per_pixel: u32,
    // 1 when emitters are sampled too (src/settings.rs: TracedGi::sample_emitters).
    sample_emitters: u32,
    // 1 to write the world cache's irradiance at each pixel's surface instead of tracing
    // (src/settings.rs: DebugView::WorldCache).
    show_world_cache: u32,
}
// @group(2) @binding(2): the emitter list (bevy_traced_gi::emitters).
@group(2) @binding(3) var<uniform> params: FarTraceParams;
// @group(2) @binding(4) and (5): the view's world cache and its parameters
// (bevy_traced_gi::world_cache), read with WORLD_CACHE only.
// far_trace_unresolved's: the pixels whose light no traced pixel knows, as the filter's upsample
// listed them (src/render/textures.rs: UnresolvedPixels): their count in texel (0, 0), then
// x | y << 16 from the second row on, in order. Its output (binding 0) is then the filtered
// irradiance, at full resolution.
@group(2) @binding(6) var unresolved_list: texture_2d<u32>;
// Each entry's history, in its texel a row up from its list texel: irradiance, and in alpha the
// bound on its new estimate's luminance, positive where it has a history
// (shaders/gi/filter/spatiotemporal/unresolved_history.wgsl).
@group(2) @binding(7) var unresolved_history: texture_2d<f32>;
// An unresolved pixel has no neighbours to average with: with its history it traces the view's
// rays and blends them in at UNRESOLVED_HISTORY_ALPHA (a moving average of about
// 2 / α − 1 = 7 frames' rays); without (new on screen, or after a reset) this many times the
// view's rays (up to MAX_UNRESOLVED_RAYS), few as such pixels are. The average keeps no count of
// frames (the filtered irradiance's alpha holds the depth): a new pixel's extra rays stand in
// for its first frames.
const UNRESOLVED_RAYS_FACTOR: u32 = 4u;
const MAX_UNRESOLVED_RAYS: u32 = 64u;
const UNRESOLVED_HISTORY_ALPHA: f32 = 0.25;
// fp16 tops out at 65504: keep stored irradiance finite however bright the lights.
const MAX_STORED: f32 = 60000.0;

// Sample `index` of the R3 low-discrepancy sequence (Roberts 2018), shifted per pixel.
fn r3_sample(index: u32, pixel_seed: u32) -> vec3<f32> {
    let shift = vec3(hash_to_unit(pixel_seed), hash_to_unit(pixel_seed ^ 0x9e3779b9u), hash_to_unit(pixel_seed ^ 0x7f4a7c15u));
    let alpha = vec3(0.8191725133961645, 0.6710436067037893, 0.5497004779019703);
    return fract(shift + f32(index) * alpha);
}

// Exposed radiance a far ray's hit reflects: of Bevy's lights, and with WORLD_CACHE of the
// irradiance cached for the hit's surface.
fn far_hit_reflected_light(hit: RayHit, surface: HitSurface, ray: Ray) -> vec3<f32> {
#ifdef WORLD_CACHE
    return reflected_light_at(hit, surface, world_cache_irradiance(surface, hit.t * length(ray.direction)));
#else
    return surface_reflected_light(hit, surface);
#endif
}

// The cosine rays' MIS weight on the emission of `hit` (its `surface`) along `direction` from a
// surface of normal `n` (1 without emitter sampling).
fn cosine_weight(hit: RayHit, surface: HitSurface, n: vec3<f32>, direction: vec3<f32>) -> f32 {
#ifdef EMISSIVE
    if emitters.count == 0u || params.sample_emitters == 0u {
        return 1.0;
    }
    let t = hit.t;
    let cos_y = abs(dot(surface.geometric_normal, direction));
    let light_pdf = emitter_area_density(hit.instance, hit.triangle) * t * t / max(cos_y, 1e-6);
    return power_heuristic(max(dot(n, direction), 0.0) / PI, light_pdf);
#else
    return 1.0;
#endif
}

// One area sample of the emitters seen from `origin` (normal `n`): L·cos/pdf, MIS-weighted.
fn emitter_sample(origin: vec3<f32>, n: vec3<f32>, pick: f32, u: vec2<f32>) -> vec3<f32> {
    let emitter = pick_emitter(pick);
    let b = uniform_barycentrics(u);
    let offset = point_on_emitter(emitter, b) - origin;
    let d = length(offset);
    let direction = offset / max(d, 1e-30);
    let cos_x = dot(n, direction);
    let cos_y = abs(dot(geometric_normal(emitter.instance, emitter.triangle), direction));
    if cos_x <= 0.0 || cos_y <= 1e-6 {
        return vec3(0.0);
    }
    shadow_rays += 1u;
    // Stop short of the emitter by more than the error of intersecting it: a thousandth of the
    // distance, and a few ulps of its coordinates (far from the origin they are millimetres).
    let y = origin + offset;
    let margin = 1e-3 * d + 5e-7 * max(abs(y.x), max(abs(y.y), abs(y.z)));
    if d <= margin || trace_any(Ray(origin, 0.0, direction, d - margin)) {
        return vec3(0.0);
    }
    let light_pdf = emitter_area_density(emitter.instance, emitter.triangle) * d * d / cos_y;
    return emission(emitter.instance, emitter.triangle, b) * cos_x / light_pdf * power_heuristic(light_pdf, cos_x / PI);
}

@compute @workgroup_size(8, 8)
fn far_trace(@builtin(global_invocation_id) id: vec3<u32>) {
    let out_size = textureDimensions(far_irradiance_out);
    if any(id.xy >= out_size) {
        return;
    }
    let scale = settings.trace_scale;
    let full_size = view_size();
    let pixel = min(id.xy * scale + scale / 2u, full_size - 1u);
    let depth = load_depth(pixel);
    if is_sky(depth) {
        textureStore(far_irradiance_out, vec2<i32>(id.xy), vec4(0.0));
        return;
    }
    let n = world_normal(pixel);
    if params.show_world_cache != 0u {
        // The cache's view: its irradiance at the pixel's surface (black without a cache).
#ifdef WORLD_CACHE
        let cached = world_cache_irradiance_at(world_position(pixel, depth), n, n, 3.4e38);
#else
        let cached = vec3(0.0);
#endif
        textureStore(far_irradiance_out, vec2<i32>(id.xy), vec4(min(cached * view.exposure, vec3(MAX_STORED)), linear_depth(pixel, depth)));
        return;
    }
    let irradiance = pixel_irradiance(pixel, depth, n, max(params.rays_per_pixel, 1u));
    textureStore(far_irradiance_out, vec2<i32>(id.xy), vec4(irradiance, linear_depth(pixel, depth)));
}

// A sample that is not a number (or infinite) counts as 0: the `min` with MAX_STORED below
// would otherwise store an infinite one, and maybe a NaN one (WGSL leaves `min` of a NaN to the
// implementation; a CPU driver returns the other operand), as a finite 60,000.
fn finite_or_zero(v: vec3<f32>) -> vec3<f32> {
    return select(vec3(0.0), v, is_finite(vec4(v, 0.0)));
}

// The far irradiance at full-resolution `pixel` (NDC depth `depth`, normal `n`) from `count`
// cosine rays (and as many emitter samples), exposed, counted in the ray counters.
fn pixel_irradiance(pixel: vec2<u32>, depth: f32, n: vec3<f32>, count: u32) -> vec3<f32> {
    let origin = surface_ray_origin(pixel, depth, n);
    let seed = hash(pixel.x + hash(pixel.y));
    var sum = vec3(0.0);
    for (var i = 0u; i < count; i += 1u) {
        let u = r2_sample(settings.frame * count + i, seed);
        let ray = Ray(origin, 0.0, cosine_direction(n, u), 3.4e38);
        let hit = trace_closest(ray);
        var radiance = vec3(0.0);
        if hit.triangle == NO_HIT {
            radiance = miss_radiance(ray.direction);
        } else {
            let surface = hit_surface(hit, ray);
            radiance = far_hit_reflected_light(hit, surface, ray) + hit_emission(hit) * cosine_weight(hit, surface, n, ray.direction);
        }
        sum += finite_or_zero(radiance);
    }
    // The emitters' share: one area sample per cosine ray, its estimate L·cos/pdf weighted
    // against the cosine rays'; × 1/π so that the sum is of the same kind (E = π · sum / rays).
#ifdef EMISSIVE
    if emitters.count > 0u && params.sample_emitters != 0u {
        let light_seed = hash(seed ^ 0x68bc21ebu);
        for (var i = 0u; i < count; i += 1u) {
            // Which emitter and where on it, from one 3D sequence: two independent sequences
            // would correlate the choice with the point and bias the estimate.
            let u = r3_sample(settings.frame * count + i, light_seed);
            sum += finite_or_zero(emitter_sample(origin, n, u.x, u.yz) / PI);
        }
    }
#endif
    atomicAdd(&ray_counters[0], count);
    atomicAdd(&ray_counters[1], shadow_rays);
    // Cosine-weighted mean radiance times π.
    return min(PI * sum / f32(count), vec3(MAX_STORED));
}

// The pixels of the view's list of unresolved pixels, each traced on its own at full resolution
// into the filtered irradiance (after the filter's upsample), with its own history. Alpha: minus
// the linear depth, which tells the composite that the pixel's irradiance is its own (its
// occlusion included, no near-field detail to add) and the next frame where it has a history.
@compute @workgroup_size(8, 8)
fn far_trace_unresolved(@builtin(global_invocation_id) id: vec3<u32>) {
    // Thread (x, y) takes texel (x, y + 1): entry y · width + x.
    let size = textureDimensions(unresolved_list);
    let at = vec2(id.x, id.y + 1u);
    if any(at >= size) || id.y * size.x + id.x >= textureLoad(unresolved_list, vec2(0u), 0).r {
        return;
    }
    let packed = textureLoad(unresolved_list, at, 0).r;
    let pixel = vec2(packed & 0xffffu, packed >> 16u);
    let depth = load_depth(pixel);
    let history = textureLoad(unresolved_history, id.xy, 0);
    let kept = history.a > 0.0;
    // The bound on the new estimate's luminance (the filter's firefly clamp does not reach these
    // pixels): 1 + the bound, negated without a history (unresolved_history.wgsl).
    let bound = select(MAX_STORED, abs(history.a) - 1.0, history.a != 0.0);
    let rays = max(params.rays_per_pixel, 1u);
    let count = select(min(rays * UNRESOLVED_RAYS_FACTOR, MAX_UNRESOLVED_RAYS), rays, kept);
    var irradiance = pixel_irradiance(pixel, depth, world_normal(pixel), count);
    let l = luminance(irradiance);
    if l > bound {
        irradiance *= bound / l;
    }
    if !is_finite(vec4(irradiance, 0.0)) {
        // Not a number: the history stays as it was (or the pixel dark for a frame).
        irradiance = select(vec3(0.0), history.rgb, kept);
    } else if kept {
        irradiance = mix(history.rgb, irradiance, UNRESOLVED_HISTORY_ALPHA);
    }
    textureStore(far_irradiance_out, vec2<i32>(pixel), vec4(irradiance, -linear_depth(pixel, depth)));
}
