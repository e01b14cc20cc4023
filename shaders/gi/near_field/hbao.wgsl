// Horizon-based ambient occlusion from the depth buffer (Bavoil & Sainz 2008), normals from the
// prepass. Output: visibility in [0, 1] (1 = unoccluded) at full resolution.
#import bevy_traced_gi::common::{view, view_size, load_depth, is_sky, view_position, world_normal, hash_to_unit, PI}

@group(1) @binding(0) var ao_out: texture_storage_2d<r32float, write>;

// src/gi/near_field/mod.rs: NearFieldUniform.
struct NearFieldParams {
    // World units.
    radius: f32,
    // 0 = off.
    strength: f32,
    directions: u32,
    steps: u32,
    rays_per_pixel: u32,
}
@group(1) @binding(1) var<uniform> params: NearFieldParams;

@compute @workgroup_size(8, 8)
fn hbao(@builtin(global_invocation_id) id: vec3<u32>) {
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
    let p = view_position(pixel, depth);
    let n = normalize((view.view_from_world * vec4(world_normal(pixel), 0.0)).xyz);
    let radius = params.radius;
    // Pixels per view-space unit at this depth: clip_from_view[1][1] is cot(fov/2) for a
    // perspective projection (divide by depth), 2/height for an orthographic one (w = 1).
    let orthographic = view.clip_from_view[3][3] == 1.0;
    let pixels_per_unit = view.clip_from_view[1][1] * 0.5 * f32(size.y) / select(max(-p.z, 1e-6), 1.0, orthographic);
    let radius_pixels = radius * pixels_per_unit;
    if radius_pixels < 1.0 {
        textureStore(ao_out, vec2<i32>(pixel), vec4(1.0));
        return;
    }
    let seed = pixel.x * 73856093u ^ pixel.y * 19349663u;
    let rotation = hash_to_unit(seed) * 2.0 * PI;
    let jitter = hash_to_unit(seed ^ 0x68bc21ebu);
    let steps = max(params.steps, 1u);
    let directions = max(params.directions, 1u);
    let step_pixels = radius_pixels / f32(steps);
    // Horizons start just above the tangent plane: flat surfaces must stay unoccluded.
    let bias = 0.1;
    var occlusion = 0.0;
    for (var d = 0u; d < directions; d += 1u) {
        let angle = rotation + f32(d) * 2.0 * PI / f32(directions);
        let dir = vec2(cos(angle), sin(angle));
        var horizon = bias;
        for (var s = 0u; s < steps; s += 1u) {
            let offset = dir * (f32(s) + jitter) * step_pixels + dir;
            let sample_pixel = vec2<i32>(vec2<f32>(pixel) + 0.5 + offset);
            if any(sample_pixel < vec2(0)) || any(sample_pixel >= vec2<i32>(size)) {
                break;
            }
            let sample_depth = load_depth(vec2<u32>(sample_pixel));
            if is_sky(sample_depth) {
                continue;
            }
            let v = view_position(vec2<u32>(sample_pixel), sample_depth) - p;
            let l2 = dot(v, v);
            if l2 > radius * radius || l2 < 1e-12 {
                continue;
            }
            // Sine of the sample's elevation above the tangent plane.
            let elevation = dot(n, v) * inverseSqrt(l2);
            if elevation > horizon {
                occlusion += (elevation - horizon) * (1.0 - l2 / (radius * radius));
                horizon = elevation;
            }
        }
    }
    let visibility = saturate(1.0 - params.strength * occlusion / f32(directions));
    textureStore(ao_out, vec2<i32>(pixel), vec4(visibility));
}
