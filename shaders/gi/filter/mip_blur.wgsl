// The paper's filter: a mip chain of the far irradiance (each level a depth-aware 2×2 average,
// which blurs more with every level), then an edge-aware upsample from the coarsest level to
// full resolution: coarse texels whose depth differs from the pixel's get no weight, so light
// does not bleed across depth discontinuities. Alpha carries linear depth through the chain
// (0 = no surface).
#import bevy_traced_gi::common::{view_size, load_depth, is_sky, linear_depth}

@group(1) @binding(0) var source: texture_2d<f32>;
@group(1) @binding(1) var destination: texture_storage_2d<rgba16float, write>;

// Relative depth difference at which a coarse texel's weight falls to 1/e.
const DEPTH_SIGMA: f32 = 0.05;

@compute @workgroup_size(8, 8)
fn downsample(@builtin(global_invocation_id) id: vec3<u32>) {
    let out_size = textureDimensions(destination);
    if any(id.xy >= out_size) {
        return;
    }
    let in_size = textureDimensions(source);
    // A 2×2 block may straddle a depth edge: average only one surface's samples, so each coarse
    // texel's (irradiance, depth) pair belongs to one surface and the upsample can tell them
    // apart. The surface is the larger group: samples within DEPTH_SIGMA of the nearest one, or
    // the rest (ties keep the nearer).
    var samples: array<vec4<f32>, 4>;
    var nearest = 3.4e38;
    for (var k = 0u; k < 4u; k += 1u) {
        let p = min(id.xy * 2u + vec2(k & 1u, k >> 1u), in_size - 1u);
        samples[k] = textureLoad(source, vec2<i32>(p), 0);
        if samples[k].a > 0.0 {
            nearest = min(nearest, samples[k].a);
        }
    }
    var near_sum = vec4(0.0);
    var far_sum = vec4(0.0);
    var near_count = 0.0;
    var far_count = 0.0;
    for (var k = 0u; k < 4u; k += 1u) {
        let s = samples[k];
        // Sky texels (depth 0) do not take part.
        if s.a <= 0.0 {
            continue;
        }
        if s.a - nearest <= DEPTH_SIGMA * nearest {
            near_sum += s;
            near_count += 1.0;
        } else {
            far_sum += s;
            far_count += 1.0;
        }
    }
    var result = vec4(0.0);
    if near_count >= far_count && near_count > 0.0 {
        result = near_sum / near_count;
    } else if far_count > 0.0 {
        result = far_sum / far_count;
    }
    textureStore(destination, vec2<i32>(id.xy), result);
}

// `source` is the coarsest level; `destination` is full resolution.
@compute @workgroup_size(8, 8)
fn upsample(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = view_size();
    if any(id.xy >= size) {
        return;
    }
    let depth = load_depth(id.xy);
    if is_sky(depth) {
        textureStore(destination, vec2<i32>(id.xy), vec4(0.0));
        return;
    }
    let d = linear_depth(id.xy, depth);
    let coarse_size = textureDimensions(source);
    // Position of the pixel centre in coarse texels; blend the 4×4 texels around it with tent
    // weights (a blur one coarse texel wide) times depth similarity.
    let uv = (vec2<f32>(id.xy) + 0.5) / vec2<f32>(size) * vec2<f32>(coarse_size) - 0.5;
    let base = vec2<i32>(floor(uv)) - 1;
    var sum = vec3(0.0);
    var weight = 0.0;
    for (var y = 0; y < 4; y += 1) {
        for (var x = 0; x < 4; x += 1) {
            let t = clamp(base + vec2(x, y), vec2(0), vec2<i32>(coarse_size) - 1);
            let s = textureLoad(source, t, 0);
            if s.a <= 0.0 {
                continue;
            }
            let dist = abs(vec2<f32>(base + vec2(x, y)) - uv);
            let tent = max(0.0, 2.0 - dist.x) * max(0.0, 2.0 - dist.y);
            let similarity = exp(-abs(s.a - d) / (DEPTH_SIGMA * d));
            let w = tent * similarity;
            sum += s.rgb * w;
            weight += w;
        }
    }
    // No coarse texel at this depth (a thin object in front of a wall): keep the pixel unlit by
    // far light rather than borrow the wall's; AO and direct light still shade it.
    let irradiance = select(vec3(0.0), sum / weight, weight > 1e-4);
    textureStore(destination, vec2<i32>(id.xy), vec4(irradiance, d));
}
