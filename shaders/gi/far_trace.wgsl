// Far-field irradiance: per traced pixel, a few cosine-weighted rays from the G-buffer surface,
// radiance at their hits (or the sky), irradiance E = π · mean(L) stored unmultiplied by the
// pixel's albedo, exposed as Bevy's HDR target is. Alpha holds the pixel's linear depth for the
// edge-aware filter (0 for sky pixels, which are not traced).
#import bevy_traced_gi::common::{settings, view_size, load_depth, is_sky, surface_ray_origin, world_normal, linear_depth, r2_sample, cosine_direction, hash, PI}
#import bevy_traced_gi::scene::{Ray, trace_closest, NO_HIT}
#import bevy_traced_gi::hit_shading::{hit_radiance, miss_radiance, shadow_rays}

@group(2) @binding(0) var far_irradiance_out: texture_storage_2d<rgba16float, write>;
// The frame's ray counters: [0] rays traced, [1] shadow rays (src/render/stats.rs reads them back).
@group(2) @binding(1) var<storage, read_write> ray_counters: array<atomic<u32>, 2>;

// src/gi/far_trace/mod.rs: FarTraceUniform.
struct FarTraceParams {
    rays_per_pixel: u32,
    // Far rays blocked closer than this are left out of the far average: the AO term owns
    // occlusion within its radius.
    far_tmin: f32,
}
@group(2) @binding(2) var<uniform> params: FarTraceParams;

// fp16 tops out at 65504: keep stored irradiance finite however bright the lights.
const MAX_STORED: f32 = 60000.0;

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
    let origin = surface_ray_origin(pixel, depth, n);
    let seed = hash(pixel.x + hash(pixel.y));
    var sum = vec3(0.0);
    var far_rays = 0u;
    let count = max(params.rays_per_pixel, 1u);
    for (var i = 0u; i < count; i += 1u) {
        let u = r2_sample(settings.frame * count + i, seed);
        let ray = Ray(origin, 0.0, cosine_direction(n, u), 3.4e38);
        let hit = trace_closest(ray);
        if hit.triangle == NO_HIT {
            sum += miss_radiance(ray.direction);
        } else if hit.t < params.far_tmin {
            // Blocked within the AO radius: AO accounts for this direction, so it is left out of
            // the far average rather than counted dark twice (or traced through, which leaks
            // light through walls thinner than the radius).
            continue;
        } else {
            sum += hit_radiance(hit, ray);
        }
        far_rays += 1u;
    }
    // Cosine-weighted mean radiance of the directions not blocked nearby, times π: the
    // irradiance the pixel would get if those directions filled its hemisphere; the composite
    // multiplies by AO for the blocked share. With every ray blocked there is no far light.
    let irradiance = min(PI * sum / f32(max(far_rays, 1u)), vec3(MAX_STORED));
    atomicAdd(&ray_counters[0], count);
    atomicAdd(&ray_counters[1], shadow_rays);
    textureStore(far_irradiance_out, vec2<i32>(id.xy), vec4(irradiance, linear_depth(pixel, depth)));
}
