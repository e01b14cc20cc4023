// One level of the spatiotemporal filter's variance-guided à-trous filter (shared.wgsl beside
// it says what the passes do): a pipeline per level, the step between taps a shader constant.
#import bevy_traced_gi::common::{settings, luminance, is_sky, world_position}
#import bevy_traced_gi::spatiotemporal::{params, guided_out, Guided, load_guided, store_guided, NEAR_EMITTER_BIT, normal_similarity, traced_pixel, plane_lattice, lattice_distance, power_64, PLANE_TOLERANCE}

#ifdef ATROUS_STEP
const STEP: i32 = #{ATROUS_STEP};
#else
const STEP: i32 = 1;
#endif

// The B3-spline weights 1/16, 1/4, 3/8, 1/4, 1/16 of tap i (a select, not an array: a private
// array indexed in a loop may live in memory rather than registers).
fn b3_spline(i: i32) -> f32 {
    return select(select(1.0 / 16.0, 1.0 / 4.0, abs(i - 2) == 1), 3.0 / 8.0, i == 2);
}

// One level of the à-trous filter: 5×5 B3-spline taps STEP traced pixels apart, weighted by
// distance from the pixel's plane, normal similarity and luminance difference over the pixel's
// standard deviation (carried through the levels as a standard deviation).
@compute @workgroup_size(8, 8)
fn atrous(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = textureDimensions(guided_out);
    if any(id.xy >= size) {
        return;
    }
    let texel = vec2<i32>(id.xy);
    var c = load_guided(texel);
    if is_sky(c.depth) {
        // Nothing to filter; the mark of an emitter passed on (the sky beside a lamp).
        textureStore(guided_out, texel, vec4(0u, select(0u, NEAR_EMITTER_BIT, c.near_emitter), 0u, 0u));
        return;
    }
    // The centre's normal unit length (its plane and `normal_similarity` need it), once a pixel.
    c.normal = normalize(c.normal);
    let origin = traced_pixel(texel);
    let plane = plane_lattice(world_position(origin, c.depth), c.normal, vec2<f32>(origin), f32(STEP * i32(settings.trace_scale)));
    let l = luminance(c.irradiance);
    let inverse_luminance_scale = 1.0 / (params.luminance_sigma * c.deviation + 1e-4 * l + 1e-6);
    var sum = vec3(0.0);
    var variance = 0.0;
    var weight = 0.0;
    for (var y = 0; y < 5; y += 1) {
        for (var x = 0; x < 5; x += 1) {
            let t = texel + vec2(x - 2, y - 2) * STEP;
            if any(t < vec2(0)) || any(t >= vec2<i32>(size)) {
                continue;
            }
            let q = load_guided(t);
            if is_sky(q.depth) {
                continue;
            }
            // exp(−plane / tolerance) · exp(−|Δluminance| / scale) · max(n·n', 0)^128, with one
            // exponential and the power by squaring: these are most of the pass's arithmetic.
            let off_plane = lattice_distance(plane, vec2(f32(x - 2), f32(y - 2)), q.depth) / PLANE_TOLERANCE;
            let stop = exp(-(off_plane + abs(luminance(q.irradiance) - l) * inverse_luminance_scale));
            let w = b3_spline(x) * b3_spline(y) * stop * power_64(normal_similarity(c.normal, q.normal));
            sum += q.irradiance * w;
            variance += w * w * q.deviation * q.deviation;
            weight += w;
        }
    }
    // The centre always counts (its weights are 1 but for the rounding of its normal and its
    // plane test), so weight > 0.
    store_guided(texel, Guided(sum / weight, sqrt(variance) / weight, c.depth, c.normal, c.near_emitter));
}
