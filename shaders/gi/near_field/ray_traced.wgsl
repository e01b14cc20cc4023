// Ray-traced near-field occlusion: from every pixel's G-buffer surface, cosine-weighted rays
// of the near field's radius against the scene's BVH; visibility = 1 − strength × (share of
// them blocked). Its expectation is the cosine-weighted share of the hemisphere not blocked
// within the radius: the quantity HBAO estimates from the depth buffer and the composite
// multiplies the far irradiance by. Output at full resolution, in [0, 1] (1 = unoccluded).
#import bevy_traced_gi::common::{settings, view_size, load_depth, is_sky, surface_ray_origin, world_normal, r2_sample, cosine_direction, hash}
#import bevy_traced_gi::scene::{Ray, trace_any}
#import bevy_traced_gi::near_field::NearFieldParams

@group(2) @binding(0) var ao_out: texture_storage_2d<r32float, write>;

@group(2) @binding(1) var<uniform> params: NearFieldParams;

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
    textureStore(ao_out, vec2<i32>(pixel), vec4(visibility));
}
