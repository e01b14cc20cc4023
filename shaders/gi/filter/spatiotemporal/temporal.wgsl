// The spatiotemporal filter's temporal pass (shared.wgsl beside it says what the passes do):
// each traced pixel's history reprojected through the previous view, the new sample clamped and
// blended into it, luminance moments for the variance the à-trous levels are guided by.
#import bevy_traced_gi::common::{settings, view, view_size, luminance, load_depth, is_sky, world_position, world_normal, pixel_ndc, is_finite}
#import bevy_traced_gi::scene::{octahedral, octahedral_direction}
#import bevy_traced_gi::spatiotemporal::{params, guided_out, Guided, store_guided, NEAR_EMITTER_BIT, normal_similarity, traced_pixel, plane_distance, previous_place, traced_coordinates, block_has_emitter, PLANE_TOLERANCE, NORMAL_TOLERANCE, MOVING_DEPTH_TOLERANCE}

@group(1) @binding(0) var source: texture_2d<f32>;
// rgb: accumulated irradiance; a: history length in frames.
@group(1) @binding(3) var irradiance_history: texture_2d<f32>;
// x, y: luminance mean and mean square; z: the pixel's depth (NDC); w: its normal, packed.
@group(1) @binding(4) var moments_history: texture_2d<f32>;
@group(1) @binding(5) var irradiance_out: texture_storage_2d<rgba32float, write>;
@group(1) @binding(6) var moments_out: texture_storage_2d<rgba32float, write>;

// Below this many frames the temporal variance is unreliable: a spatial estimate replaces it,
// and the firefly clamp uses the neighbours instead of the history.
const SHORT_HISTORY: f32 = 4.0;
// The luminance moments follow the recent samples faster than the irradiance history does
// (α at least this, as SVGF's): their variance is the recent samples' spread.
const MOMENTS_ALPHA: f32 = 0.2;
// fp16 tops out at 65504.
const MAX_STORED: f32 = 60000.0;
// A history this much darker than the light it is pulled to holds nothing to keep: it starts
// over rather than being rescaled. Rescaling it would divide by a luminance near f32's smallest
// (a history gone nearly black while the world cache filled after a cold start): the ratio then
// overflowed to infinity, or, with denormals flushed, outgrew the channels the luminance had
// lost, and MAX_STORED turned the pixel into a one-frame white flash (the accuracy benchmark's
// relative RMSE of 319 at frame 8 of the emissive room's cold start).
const DARK_HISTORY: f32 = 1e-6;
// A light switched on or off where the samples are too noisy for the neighbourhood clip (a dark
// history under new light: the spread then reaches below 0): the history is off by more than
// this factor from both the pixel's fast mean and its neighbours' mean.
const LAG_RATIO: f32 = 2.0;

// Octahedral normal in 2 × 12 bits: an integer below 2^24, exact in an f32 texel.
fn pack_normal(n: vec3<f32>) -> f32 {
    let q = vec2<u32>(round(clamp(octahedral(n) * 0.5 + 0.5, vec2(0.0), vec2(1.0)) * 4095.0));
    return f32(q.x * 4096u + q.y);
}

// The packed normal's direction (not unit length: `octahedral_direction`).
fn unpack_normal(packed: f32) -> vec3<f32> {
    let bits = u32(packed);
    return octahedral_direction(vec2(f32(bits / 4096u), f32(bits % 4096u)) / 4095.0 * 2.0 - 1.0);
}


struct History {
    irradiance: vec3<f32>,
    moments: vec2<f32>,
    frames: f32,
}

// same surface, renormalised over those kept.
fn reproject(x: vec3<f32>, n: vec3<f32>, pixel: vec2<u32>, size: vec2<u32>) -> History {
    var none = History(vec3(0.0), vec2(0.0), 0.0);
    if params.history_valid == 0u {
        return none;
    }
    let place = previous_place(x, pixel);
    if !place.seen {
        return none;
    }
    let uv = place.uv;
    let moving = place.moving;
    let distance = length(x - view.world_position);
    let f = traced_coordinates(uv * vec2<f32>(view_size()));
    let base = vec2<i32>(floor(f));
    let fraction = f - floor(f);
    var sum = History(vec3(0.0), vec2(0.0), 0.0);
    var weight = 0.0;
    for (var k = 0u; k < 4u; k += 1u) {
        let o = vec2(i32(k & 1u), i32(k >> 1u));
        let t = base + o;
        if any(t < vec2(0)) || any(t >= vec2<i32>(size)) {
            continue;
        }
        let guide = textureLoad(moments_history, t, 0);
        // Depth 0: sky, or no history written there.
        if guide.z <= 0.0 || !is_finite(guide) {
            continue;
        }
        let was = params.previous_world_from_clip * vec4(pixel_ndc(traced_pixel(t), guide.z), 1.0);
        let p = was.xyz / was.w;
        let same_place = select(
            plane_distance(x, n, p) <= PLANE_TOLERANCE,
            abs(length(p - view.world_position) - distance) <= MOVING_DEPTH_TOLERANCE * distance,
            moving
        );
        if !same_place || normal_similarity(n, unpack_normal(guide.w)) < NORMAL_TOLERANCE {
            continue;
        }
        let w = select(1.0 - fraction.x, fraction.x, o.x == 1) * select(1.0 - fraction.y, fraction.y, o.y == 1);
        let h = textureLoad(irradiance_history, t, 0);
        if w <= 0.0 || !is_finite(h) {
            continue;
        }
        sum.irradiance += h.rgb * w;
        sum.moments += guide.xy * w;
        sum.frames += h.a * w;
        weight += w;
    }
    if weight < 1e-3 {
        return none;
    }
    let r = params.exposure_ratio;
    return History(sum.irradiance / weight * r, sum.moments / weight * vec2(r, r * r), sum.frames / weight);
}

// The raw samples around a traced pixel on its own surface (linear depth within 5%): the
// brightest of its 8 neighbours and their mean (the pixel left out), and the mean and variance
// of the luminance of all 9.
struct Neighbourhood {
    brightest: f32,
    others: f32,
    mean: f32,
    variance: f32,
}

fn neighbourhood(texel: vec2<i32>, size: vec2<u32>, depth: f32) -> Neighbourhood {
    var brightest = 0.0;
    var others = 0.0;
    var others_count = 0.0;
    var sum = 0.0;
    var sum_sq = 0.0;
    var count = 0.0;
    for (var y = -1; y <= 1; y += 1) {
        for (var x = -1; x <= 1; x += 1) {
            let t = clamp(texel + vec2(x, y), vec2(0), vec2<i32>(size) - 1);
            let s = textureLoad(source, t, 0);
            if s.a <= 0.0 || abs(s.a - depth) > 0.05 * depth || !is_finite(s) {
                continue;
            }
            let l = luminance(s.rgb);
            if x != 0 || y != 0 {
                brightest = max(brightest, l);
                others += l;
                others_count += 1.0;
            }
            sum += l;
            sum_sq += l * l;
            count += 1.0;
        }
    }
    let mean = sum / max(count, 1.0);
    return Neighbourhood(brightest, select(mean, others / max(others_count, 1.0), others_count > 0.0), mean, max(sum_sq / max(count, 1.0) - mean * mean, 0.0));
}

// A light that moved, went out or changed its colour shifts each pixel's samples by less than
// their noise at a few rays a pixel: no pixel can tell on its own, and its history would follow
// at α = 1/max_history (an e-fold per 32 frames). Over the workgroup's 8×8 block of traced
// pixels, the mean of the pixels' fast means (the moments' mean, α ≥ MOMENTS_ALPHA, this frame's
// sample in) holds 64 pixels' recent samples: where it is off the block's mean history by more
// than BLOCK_CHANGE_SIGMAS of its own noise and by more than BLOCK_CHANGE_FRACTION, the light
// there changed, and the block's histories are shortened to follow it (as the neighbourhood clip
// shortens one pixel's) until they agree again. Only pixels with a steady history take part:
// their moments are meaningful, and a disocclusion is not a change of light. (The histories hold
// clamped samples and the moments raw ones, a bias the fraction leaves room for.)
const BLOCK_CHANGE_SIGMAS: f32 = 4.0;
const BLOCK_CHANGE_FRACTION: f32 = 0.1;
// A block with fewer pixels taking part (mostly sky, or new) is not tested.
const BLOCK_MIN_PIXELS: f32 = 16.0;

var<workgroup> block_sums: array<vec4<f32>, 64>;

// The sum of every thread's `v` over the 8×8 workgroup, which every thread gets, so it must be
// reached by all of the group's threads: the first thread of each row sums its row into the
// row's first entry, then every thread sums the 8 rows. Two barriers, where a tree takes seven
// (on a CPU adapter each barrier splits the shader into another loop over the threads).
fn workgroup_sum(local: u32, v: vec4<f32>) -> vec4<f32> {
    block_sums[local] = v;
    workgroupBarrier();
    if local % 8u == 0u {
        var row = v;
        for (var i = 1u; i < 8u; i += 1u) {
            row += block_sums[local + i];
        }
        block_sums[local] = row;
    }
    workgroupBarrier();
    var sum = vec4(0.0);
    for (var row = 0u; row < 64u; row += 8u) {
        sum += block_sums[row];
    }
    return sum;
}

@compute @workgroup_size(8, 8)
fn temporal(@builtin(global_invocation_id) id: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let size = textureDimensions(guided_out);
    let texel = vec2<i32>(id.xy);
    let pixel = traced_pixel(texel);
    let depth = load_depth(pixel);
    // Every thread goes as far as its block's test (it has barriers); those off the texture or
    // on the sky with nothing to add to it.
    let inside = all(id.xy < size);
    let surface = inside && !is_sky(depth);
    var n = vec3(0.0, 0.0, 1.0);
    var history = History(vec3(0.0), vec2(0.0), 0.0);
    var raw = vec4(0.0);
    var around = Neighbourhood(0.0, 0.0, 0.0, 0.0);
    if surface {
        n = world_normal(pixel);
        history = reproject(world_position(pixel, depth), n, pixel, size);
        raw = textureLoad(source, texel, 0);
        around = neighbourhood(texel, size, raw.a);
    }
    let sample_ok = surface && is_finite(raw);
    var new_sample = raw.rgb;
    // The moments take the sample as traced: were they fed clamped samples, their deviation
    // would shrink and the clamp would tighten on itself until rare light never got in.
    let l = select(0.0, luminance(new_sample), sample_ok);
    let history_sigma = sqrt(max(history.moments.y - history.moments.x * history.moments.x, 0.0));
    let steady = history.frames >= SHORT_HISTORY;
    // The pixel's recent samples (the fast mean of its moments) and that mean's noise.
    let fast = mix(history.moments.x, l, MOMENTS_ALPHA);
    let fast_noise = history_sigma * sqrt(MOMENTS_ALPHA / (2.0 - MOMENTS_ALPHA));
    let block = workgroup_sum(local, select(
        vec4(0.0),
        vec4(fast, luminance(history.irradiance), fast_noise * fast_noise, 1.0),
        sample_ok && steady
    ));
    let light_changed = block.w >= BLOCK_MIN_PIXELS
        && abs(block.x - block.y) > max(BLOCK_CHANGE_SIGMAS * sqrt(block.z), BLOCK_CHANGE_FRACTION * block.y);
    if !inside {
        return;
    }
#ifdef EMISSIVE
    let near_emitter = block_has_emitter(vec2<u32>(texel) * settings.trace_scale);
#else
    let near_emitter = false;
#endif
    if !surface {
        textureStore(guided_out, texel, vec4(0u, select(0u, NEAR_EMITTER_BIT, near_emitter), 0u, 0u));
        textureStore(irradiance_out, texel, vec4(0.0));
        textureStore(moments_out, texel, vec4(0.0));
        return;
    }

    // Fireflies: cap the new sample before it enters the history (a fresh one too) at the
    // brightest of its neighbours or, with a steady history, at its mean + 4σ or 10× its
    // irradiance (kajiya's bound in ReSTIR validation) if higher: rare light is not a firefly,
    // and light its neighbours see too is never held back.
    if params.firefly_clamp != 0u && sample_ok {
        var cap = around.brightest;
        if steady {
            cap = max(cap, max(history.moments.x + 4.0 * history_sigma, 10.0 * luminance(history.irradiance)));
        }
        if l > cap {
            new_sample *= cap / l;
        }
    }

    var irradiance = history.irradiance;
    var moments = history.moments;
    var frames = history.frames;
    if sample_ok {
        // Lag (a light moved or went out, an object left, the sky arrived): besides the block's
        // test (`light_changed`), the history must lie within the spread of the samples around
        // the pixel, else it is pulled into it and shortened so that it follows quickly (the
        // neighbourhood clip of TAA). Where the samples are noisy the spread is wide and the
        // history keeps accumulating.
        let history_l = luminance(irradiance);
        // The spread: of this frame's neighbours, or of the pixel's recent samples if wider (a
        // 3×3 neighbourhood of a few rays each rarely holds the rare bright paths that its mean
        // owes much to).
        let spread = 3.0 * max(sqrt(around.variance), history_sigma);
        let lo = around.mean - spread;
        let hi = around.mean + spread;
        // Where that spread is too wide to tell (a light switched on over a dark history, or
        // off under a bright one, with few rays a pixel), the pixel's recent samples (the fast
        // mean of its moments) and its neighbours' this frame must both put the history off by
        // more than LAG_RATIO, and by more than the fast mean's own noise: a firefly moves one
        // of the two, not both, since the neighbours' mean leaves the pixel out.
        let low = min(fast, around.others);
        let high = max(fast, around.others);
        let changed = abs(history_l - fast) > 3.0 * fast_noise && (LAG_RATIO * history_l < low || history_l > LAG_RATIO * high);
        if frames > 0.0 && (history_l < lo || history_l > hi || changed) {
            let pulled_to = select(clamp(history_l, lo, hi), clamp(history_l, low, high), changed);
            if history_l > max(DARK_HISTORY * pulled_to, 1e-30) {
                irradiance *= pulled_to / history_l;
                frames = min(frames, SHORT_HISTORY - 1.0);
            } else {
                // Dark history under light: nothing to rescale, start over.
                frames = 0.0;
            }
        }
        if light_changed {
            frames = min(frames, SHORT_HISTORY - 1.0);
        }
        frames = min(floor(frames + 0.5) + 1.0, f32(params.max_history));
        let alpha = 1.0 / frames;
        moments = mix(moments, vec2(l, l * l), max(alpha, MOMENTS_ALPHA));
        irradiance = mix(irradiance, new_sample, alpha);
    }
    // A sample that is not a number leaves the history as it was (or empty).
    irradiance = min(max(irradiance, vec3(0.0)), vec3(MAX_STORED));
    let variance = select(around.variance * SHORT_HISTORY / max(frames, 1.0), max(moments.y - moments.x * moments.x, 0.0), frames >= SHORT_HISTORY);
    store_guided(texel, Guided(irradiance, min(sqrt(variance), MAX_STORED), depth, n, near_emitter));
    textureStore(irradiance_out, texel, vec4(irradiance, frames));
    textureStore(moments_out, texel, vec4(moments, depth, pack_normal(n)));
}
