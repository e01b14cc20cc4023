// Ray-traced near-field occlusion: from every pixel's G-buffer surface, cosine-weighted rays
// of the near field's radius against the scene's BVH; visibility = 1 − strength × (share of
// them blocked). Its expectation is the cosine-weighted share of the hemisphere not blocked
// within the radius: the quantity HBAO estimates from the depth buffer and the composite
// takes the detail of. Each frame's rays continue the pixel's sequence, and the estimate is
// averaged into its history (bevy_traced_gi::near_field::accumulate). Output at full
// resolution, in [0, 1] (1 = unoccluded).
#import bevy_traced_gi::common::{settings, view_size, load_depth, is_sky, surface_ray_origin, world_normal, linear_depth, r2_sample, cosine_direction, hash}
#import bevy_traced_gi::scene::{Ray, trace_any}
#import bevy_traced_gi::near_field::{NearFieldParams, accumulate, history_pixel, history_in_view}

@group(2) @binding(0) var ao_out: texture_storage_2d<r32float, write>;

@group(2) @binding(1) var<uniform> params: NearFieldParams;
// Last frame's history and this frame's (src/gi/near_field/history.rs).
@group(2) @binding(2) var ao_history: texture_2d<u32>;
@group(2) @binding(3) var history_out: texture_storage_2d<r32uint, write>;

@compute @workgroup_size(8, 8)
fn ray_traced_ao(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = view_size();
    if any(id.xy >= size) {
        return;
    }
    let pixel = id.xy;
    let depth = load_depth(pixel);
    if is_sky(depth) || params.strength <= 0.0 {
        textureStore(ao_out, vec2<i32>(pixel), vec4(1.0));
        textureStore(history_out, vec2<i32>(pixel), vec4(0u));
        return;
    }
    let n = world_normal(pixel);
    let origin = surface_ray_origin(pixel, depth, n);
    // Its own sequence, decorrelated from the far rays the same pixel traces.
    let seed = hash(hash(pixel.x ^ 0x5bd1e995u) + pixel.y);
    let count = max(params.rays_per_pixel, 1u);
    var blocked = 0u;
    for (var i = 0u; i < count; i += 1u) {
        let u = r2_sample(settings.frame * count + i, seed);
        if trace_any(Ray(origin, 0.0, cosine_direction(n, u), params.radius)) {
            blocked += 1u;
        }
    }
    let visibility = saturate(1.0 - params.strength * f32(blocked) / f32(count));
    let history_texel = history_pixel(pixel);
    var previous = 0u;
    if history_in_view(history_texel) {
        previous = textureLoad(ao_history, history_texel, 0).r;
    }
    let result = accumulate(visibility, linear_depth(pixel, depth), previous, params.history_valid != 0u);
    textureStore(ao_out, vec2<i32>(pixel), vec4(result.visibility));
    textureStore(history_out, vec2<i32>(pixel), vec4(result.packed));
}
