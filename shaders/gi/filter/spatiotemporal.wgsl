// The spatiotemporal filter of the far irradiance (src/gi/filter/spatiotemporal.rs), after SVGF
// (Schied et al. 2017): `temporal` reprojects each traced pixel's history through the previous
// view and blends the new sample into it, keeping luminance moments for a variance estimate;
// `atrous` is one level of the variance-guided 5×5 à-trous filter; `upsample` brings the result
// to full resolution against the G-buffer (with `upsample_edges` for the pixels that need a
// closer look). Irradiance stays unmultiplied by albedo throughout.
#import bevy_traced_gi::common::{settings, view, view_size, luminance, load_depth, is_sky, world_position, world_normal, linear_depth, pixel_ndc, motion_vectors, is_finite, gbuffer_texture}
#import bevy_traced_gi::scene::{octahedral, octahedral_direction, encode_normal}

// src/gi/filter/spatiotemporal.rs: SpatiotemporalUniform.
struct SpatiotemporalParams {
    previous_clip_from_world: mat4x4<f32>,
    previous_world_from_clip: mat4x4<f32>,
    previous_depth_from_world: vec4<f32>,
    exposure_ratio: f32,
    history_valid: u32,
    max_history: u32,
    firefly_clamp: u32,
    luminance_sigma: f32,
    // What the upsample writes: 0 irradiance, 1 history length / max_history, 2 deviation.
    output: u32,
}

// Each entry point binds what it uses (src/gi/filter/spatiotemporal.rs: one layout each).
// temporal: 0 the raw trace, 2, 3–6 last frame's history and this frame's, 8 its output;
// atrous: 2, 7 the level's input, 8 its output; upsample: 1 the filtered irradiance, 2, 3 (the
// lengths the debug view shows), 7 the last level's output, 9, 10 and 16 the unresolved pixels
// and their dispatch, 14 and 15 the edge pixels and theirs (`upsample_edges` and
// `upsample_debug`: all but 15).
@group(1) @binding(0) var source: texture_2d<f32>;
@group(1) @binding(1) var destination: texture_storage_2d<rgba16float, write>;
@group(1) @binding(2) var<uniform> params: SpatiotemporalParams;
// rgb: accumulated irradiance; a: history length in frames.
@group(1) @binding(3) var irradiance_history: texture_2d<f32>;
// x, y: luminance mean and mean square; z: the pixel's depth (NDC); w: its normal, packed.
@group(1) @binding(4) var moments_history: texture_2d<f32>;
@group(1) @binding(5) var irradiance_out: texture_storage_2d<rgba32float, write>;
@group(1) @binding(6) var moments_out: texture_storage_2d<rgba32float, write>;
// Guided texels (`Guided`): the temporal pass's output and each à-trous level's.
@group(1) @binding(7) var guided_in: texture_2d<u32>;
@group(1) @binding(8) var guided_out: texture_storage_2d<rgba32uint, write>;

// The view's list of unresolved pixels (src/render/textures.rs: UnresolvedPixels): the
// upsample's pixels whose light no traced pixel around them knows, counted in binding 9, x | y <<
// 16 in the texels of binding 10 from its second row on, in order (the far trace reads them).
@group(1) @binding(9) var<storage, read_write> unresolved_count: atomic<u32>;
@group(1) @binding(10) var unresolved_list: texture_storage_2d<r32uint, write>;
// The workgroups (8 × 8) of the indirect dispatches over the list's entries: a row of them per 8
// rows of the list, counted as the entries are listed (x and z are set with the list's reset).
struct UnresolvedDispatch {
    x: u32,
    rows: atomic<u32>,
    z: u32,
}
@group(1) @binding(16) var<storage, read_write> unresolved_dispatch: UnresolvedDispatch;
// unresolved_history: the list as the upsample wrote it (binding 11), the filtered irradiance
// (12: an unresolved pixel's own irradiance where the upsample left it, from last frame) and the
// entries' history it gathers from there (13).
@group(1) @binding(11) var unresolved_entries: texture_2d<u32>;
@group(1) @binding(12) var kept_filtered: texture_2d<f32>;
@group(1) @binding(13) var unresolved_history_out: texture_storage_2d<rgba16float, write>;

// A history texel is the same surface if it lies within this fraction of the camera distance
// of the pixel's plane and its normal is within ~25° (SVGF's tests, in plane-distance form): a
// cosine of 0.9, held as the squared cosine `normal_similarity` gives.
const PLANE_TOLERANCE: f32 = 0.01;
const NORMAL_TOLERANCE: f32 = 0.9 * 0.9;
// On a moving object, where last frame's point of the surface is not known in world space: the
// same surface if its distance from the camera is within this fraction of the pixel's (and the
// normal test).
const MOVING_DEPTH_TOLERANCE: f32 = 0.03;
// A motion vector further than this from the camera's own reprojection is an object's motion:
// a twentieth of a pixel, plus 1% of the vector for its fp16 rounding. (An object coming
// straight at the camera's centre moves on no axis of the screen: it is not told apart.)
const OBJECT_MOTION_PIXELS: f32 = 0.05;
const OBJECT_MOTION_FRACTION: f32 = 0.01;
// Below this many frames the temporal variance is unreliable: a spatial estimate replaces it,
// and the firefly clamp uses the neighbours instead of the history.
const SHORT_HISTORY: f32 = 4.0;
// The luminance moments follow the recent samples faster than the irradiance history does
// (α at least this, as SVGF's): their variance is the recent samples' spread.
const MOMENTS_ALPHA: f32 = 0.2;
// fp16 tops out at 65504.
const MAX_STORED: f32 = 60000.0;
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

// A traced pixel as the à-trous levels and the upsample read it: its filtered irradiance and
// standard deviation with the surface that guides their weights, all in one texel, so that a
// tap is one load (three when the surface came from the depth and normal textures: the loads
// were most of the filter's time). Irradiance and deviation in fp16 pairs, the NDC depth as
// f32 bits (0: sky), the normal octahedral in 2 × 16 bits; the deviation's sign bit (it is never
// negative) holds `near_emitter`.
struct Guided {
    irradiance: vec3<f32>,
    deviation: f32,
    depth: f32,
    // The normal's direction, not unit length as loaded (`load_guided`): the taps weigh it
    // with `normal_similarity`, which needs no square root.
    normal: vec3<f32>,
    // Whether an emitter is among the full-resolution pixels the traced pixel stands for
    // (`block_has_emitter`; only with EMISSIVE).
    near_emitter: bool,
}

const NEAR_EMITTER_BIT: u32 = 0x80000000u;

fn store_guided(texel: vec2<i32>, g: Guided) {
    textureStore(guided_out, texel, vec4(
        pack2x16float(g.irradiance.rg),
        pack2x16float(vec2(g.irradiance.b, g.deviation)) | select(0u, NEAR_EMITTER_BIT, g.near_emitter),
        bitcast<u32>(g.depth),
        encode_normal(g.normal),
    ));
}

fn load_guided(texel: vec2<i32>) -> Guided {
    let t = textureLoad(guided_in, texel, 0);
    let rg = unpack2x16float(t.x);
    let b_deviation = unpack2x16float(t.y & ~NEAR_EMITTER_BIT);
    return Guided(vec3(rg, b_deviation.x), b_deviation.y, bitcast<f32>(t.z), octahedral_direction(unpack2x16snorm(t.w)), (t.y & NEAR_EMITTER_BIT) != 0u);
}

// max(n · m / |m|, 0)², the squared cosine between unit `n` and a direction `m` (0 where they
// face apart): the normal weights' max(cos, 0)^k are its powers k / 2. The taps' normals are
// directions (`octahedral_direction`): their normalisation, a square root and a division per
// tap, is the one division here.
fn normal_similarity(n: vec3<f32>, m: vec3<f32>) -> f32 {
    let c = dot(n, m);
    return select(0.0, c * c / dot(m, m), c > 0.0);
}

// The full-resolution pixel a traced pixel stands for (as the far trace picks it).
fn traced_pixel(texel: vec2<i32>) -> vec2<u32> {
    let scale = settings.trace_scale;
    return min(vec2<u32>(texel) * scale + scale / 2u, view_size() - 1u);
}

// Distance of `p` from the plane through `x` with normal `n`, relative to x's distance from
// the camera (so the tolerance is the same near and far).
fn plane_distance(x: vec3<f32>, n: vec3<f32>, p: vec3<f32>) -> f32 {
    return abs(dot(n, p - x)) / max(length(x - view.world_position), 1e-4);
}

// The same distance for the traced pixels of one lattice, `spacing` full-resolution pixels
// apart with the pixel `origin` at offset (0, 0), against one plane (through `x`, normal `n`).
// A point p seen at NDC (u, v, d) is world_from_clip · (u, v, d, 1) over its w, so the plane's
// n·p − n·x over x's distance from the camera is a·(u, v, d, 1) / w·(u, v, d, 1), with a = (n,
// −n·x) · world_from_clip / distance and w that matrix's last row; and on the lattice (u, v) is
// linear in the point's offset o, so each of the two is (a·(u₀, v₀, 0, 1), a.x du/do, a.y dv/do,
// a.z) · (1, o, d): fixed per plane but for o and d. Three products a tap for each dot product,
// instead of the tap's world position (or its pixel and NDC): the à-trous taps (a lattice STEP
// traced pixels apart) and the upsample's (the 4×4 around the pixel). (A traced pixel is at t ·
// scale + scale / 2 here, also in the last column or row of a view whose size is not a multiple
// of the trace scale, which `traced_pixel` clamps to the view's edge: there its plane distance
// is taken less than scale / 2 pixels from where it was traced. The temporal pass's
// reprojection keeps `plane_distance`: it needs each history texel's position anyway, for the
// moving-surface test, and sees it through last frame's projection.)
struct PlaneLattice {
    along: vec4<f32>,
    w: vec4<f32>,
}

fn plane_lattice(x: vec3<f32>, n: vec3<f32>, origin: vec2<f32>, spacing: f32) -> PlaneLattice {
    let along = vec4(n, -dot(n, x)) * (1.0 / max(length(x - view.world_position), 1e-4)) * view.world_from_clip;
    let w = vec4(0.0, 0.0, 0.0, 1.0) * view.world_from_clip;
    let inverse_size = 1.0 / vec2<f32>(view_size());
    let uv = (origin + 0.5) * inverse_size;
    let o = vec4(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, 0.0, 1.0);
    let step = vec2(2.0, -2.0) * spacing * inverse_size;
    return PlaneLattice(vec4(dot(along, o), along.xy * step, along.z), vec4(dot(w, o), w.xy * step, w.z));
}

// plane_distance of the lattice's point at `offset` (in lattice steps) and NDC `depth`.
fn lattice_distance(lattice: PlaneLattice, offset: vec2<f32>, depth: f32) -> f32 {
    let q = vec4(1.0, offset, depth);
    return abs(dot(lattice.along, q) / dot(lattice.w, q));
}

struct History {
    irradiance: vec3<f32>,
    moments: vec2<f32>,
    frames: f32,
}

// Where the point `x` seen at full-resolution `pixel` was on screen last frame (uv): through
// the previous view (exact for anything static, however the camera moved), or, where Bevy's
// motion vector says the surface itself moved (`moving`), through the motion vector. `seen`:
// whether it was in front of the previous camera (else there is no telling).
struct PreviousPlace {
    uv: vec2<f32>,
    moving: bool,
    seen: bool,
}

fn previous_place(x: vec3<f32>, pixel: vec2<u32>) -> PreviousPlace {
    let clip = params.previous_clip_from_world * vec4(x, 1.0);
    let ndc = clip.xy / clip.w;
    let static_uv = vec2(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    let full = vec2<f32>(view_size());
    let motion = textureLoad(motion_vectors, pixel, 0).xy;
    let moved_uv = (vec2<f32>(pixel) + 0.5) / full - motion;
    let moving = length((moved_uv - static_uv) * full) > OBJECT_MOTION_PIXELS + OBJECT_MOTION_FRACTION * length(motion * full);
    return PreviousPlace(select(static_uv, moved_uv, moving), moving, clip.w > 0.0);
}

// Last frame's history at the point `x` (normal `n`) seen at full-resolution `pixel`: the
// bilinear taps around where it was on screen (`previous_place`), each kept only if it saw the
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
    // Traced texel t's centre is at full-resolution position t·scale + scale/2 + 0.5.
    let scale = f32(settings.trace_scale);
    let f = (uv * vec2<f32>(view_size()) - (f32(settings.trace_scale / 2u) + 0.5)) / scale;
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
            if history_l > 0.0 {
                let pulled_to = select(clamp(history_l, lo, hi), clamp(history_l, low, high), changed);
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

// s^16 and s^64 by squaring (four and six products; `pow` is a logarithm and an exponential):
// of a squared cosine (`normal_similarity`), the cosine's 32nd and 128th powers.
fn power_16(s: f32) -> f32 {
    let s2 = s * s;
    let s4 = s2 * s2;
    let s8 = s4 * s4;
    return s8 * s8;
}

fn power_64(s: f32) -> f32 {
    let s16 = power_16(s);
    let s32 = s16 * s16;
    return s32 * s32;
}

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

// A pixel is unresolved where no traced pixel knows its light: its surface is further than this
// (plane distance over camera distance) from every traced pixel among the 4×4 around it with a
// similar normal (a surface narrower than the trace's spacing: the 1 cm rim of a ceiling light,
// a thin pole before a wall), or it lies beside an emitter (`beside_emitter`).
const UNRESOLVED_PLANE_DISTANCE: f32 = 4.0 * PLANE_TOLERANCE;

// Whether `pixel` is not emissive and a pixel beside it (left, right, above, below) is: the light
// of an emitter's edge on the surface beside it (the ceiling around a lamp's rim) falls off
// within a pixel, which no traced pixel a step away sees. Emission from Bevy's deferred G-buffer
// (its green channel, RGB9E5).
fn beside_emitter(pixel: vec2<u32>) -> bool {
    if emissive_at(pixel) {
        return false;
    }
    let size = view_size();
    return (pixel.x > 0u && emissive_at(pixel - vec2(1u, 0u)))
        || (pixel.x + 1u < size.x && emissive_at(pixel + vec2(1u, 0u)))
        || (pixel.y > 0u && emissive_at(pixel - vec2(0u, 1u)))
        || (pixel.y + 1u < size.y && emissive_at(pixel + vec2(0u, 1u)));
}

// An RGB9E5 emission is 0 exactly where its three mantissas are (whatever the exponent). Only
// with EMISSIVE (the view's scene has emitters: else no pixel is emissive).
fn emissive_at(pixel: vec2<u32>) -> bool {
    return (textureLoad(gbuffer_texture, vec2<i32>(pixel), 0).g & 0x07ffffffu) != 0u;
}

// Whether any of the trace_scale × trace_scale full-resolution pixels from `corner` on (a traced
// pixel's block) is emissive: the temporal pass marks its guided texel so (`near_emitter`). A
// full-resolution pixel's four neighbours lie in the blocks of the 2×2 traced pixels the
// upsample weighs (they span 2·scale pixels from at least scale / 2 before the pixel), so where
// none of those is marked, no neighbour is emissive and `beside_emitter` need not be asked: a
// load per full-resolution pixel here instead of its five there.
fn block_has_emitter(corner: vec2<u32>) -> bool {
    let end = min(corner + settings.trace_scale, view_size());
    var found = false;
    for (var y = corner.y; y < end.y; y += 1u) {
        for (var x = corner.x; x < end.x; x += 1u) {
            found = found || emissive_at(vec2(x, y));
        }
    }
    return found;
}

// The upsample's list of the pixels it looks at closer (`upsample_edges`), with their count,
// and the workgroups of the indirect dispatch over them (64 entries each). Two buffers, since
// WebGPU lets no dispatch use one buffer for its workgroups and bind it as storage: the closer
// look binds the list alone.
struct EdgeList {
    count: atomic<u32>,
    // x | y << 16.
    entries: array<u32>,
}

struct EdgeDispatch {
    workgroups: atomic<u32>,
    workgroups_y: u32,
    workgroups_z: u32,
}

@group(1) @binding(14) var<storage, read_write> edges: EdgeList;
@group(1) @binding(15) var<storage, read_write> edge_dispatch: EdgeDispatch;

const EDGE_WORKGROUP: u32 = 64u;

// Lists `pixel` for `upsample_edges`; false where the list is full.
fn list_edge(pixel: vec2<u32>) -> bool {
    let entry = atomicAdd(&edges.count, 1u);
    if entry >= arrayLength(&edges.entries) {
        return false;
    }
    edges.entries[entry] = pixel.x | (pixel.y << 16u);
    if entry % EDGE_WORKGROUP == 0u {
        atomicAdd(&edge_dispatch.workgroups, 1u);
    }
    return true;
}

// What `upsample_at` found for a pixel: the texel to store, or that the pixel is left to the
// closer look (`closer_look`) or to its own trace (`unresolved`), unwritten.
struct Upsampled {
    texel: vec4<f32>,
    closer_look: bool,
    unresolved: bool,
}

// Joint bilateral upsample at one full-resolution pixel: the 2×2 traced pixels around it,
// bilinear weights times plane-distance and normal similarity against the pixel's own surface;
// where none is on that surface, the traced pixel nearest its plane among the 4×4 (NRD's
// "nearest Z"). An unresolved pixel (where that is not on it either, or beside an emitter) is
// listed for the far trace to trace on its own (`far_trace_unresolved`), and left unwritten
// (but where the list is full).
//
// In two passes, since the closer look is most of the reads but needed at few pixels: the
// `upsample` (every pixel, `closer` false) weighs the 2×2 and lists for `upsample_edges`
// (`closer` true) the pixels where none of them is on the pixel's surface or an emitter is near
// (`near_emitter`); those finish there, the others here. (A pass that holds the search cannot
// skip it on a driver that runs branches masked, as lavapipe does: its reads cost every pixel.
// Where the list is full, a pixel takes the 2×2's nearest and no emitter test.) `closer` is a
// constant at each call: each entry point compiles only its own half.
fn upsample_at(pixel: vec2<u32>, closer: bool) -> Upsampled {
    var result = Upsampled(vec4(0.0), false, false);
    let depth = load_depth(pixel);
    if is_sky(depth) {
        return result;
    }
    let x = world_position(pixel, depth);
    let n = world_normal(pixel);
    let trace_size = vec2<i32>(textureDimensions(guided_in));
    let scale = f32(settings.trace_scale);
    let f = (vec2<f32>(pixel) + 0.5 - (f32(settings.trace_scale / 2u) + 0.5)) / scale;
    let base = vec2<i32>(floor(f));
    let fraction = f - floor(f);
    // The traced pixels around, offsets from `base` (which may lie a texel off the view).
    let plane = plane_lattice(x, n, vec2<f32>(base) * scale + f32(settings.trace_scale / 2u), scale);
    var sum = vec3(0.0);
    var weight = 0.0;
    var near_emitter = false;
    // The 2×2's nearest to the pixel's plane with a similar normal, where the 4×4 search
    // starts (so that it need not load them again).
    var nearest_distance = 3.4e38;
    var nearest = vec3(0.0);
    for (var k = 0; k < 4; k += 1) {
        let o = vec2(k & 1, k >> 1u);
        let t = base + o;
        if any(t < vec2(0)) || any(t >= trace_size) {
            continue;
        }
        let s = load_guided(t);
        near_emitter = near_emitter || s.near_emitter;
        if is_sky(s.depth) {
            continue;
        }
        let bilinear = select(1.0 - fraction.x, fraction.x, o.x == 1) * select(1.0 - fraction.y, fraction.y, o.y == 1);
        let dist = lattice_distance(plane, vec2<f32>(o), s.depth);
        let similarity = normal_similarity(n, s.normal);
        let w = (bilinear + 1e-3) * exp(-dist / PLANE_TOLERANCE) * power_16(similarity);
        sum += s.irradiance * w;
        weight += w;
        if similarity >= NORMAL_TOLERANCE && dist < nearest_distance {
            nearest_distance = dist;
            nearest = s.irradiance;
        }
    }
    var irradiance = sum / max(weight, 1e-30);
    // None of the 2×2 on this surface (an edge a traced pixel does not see).
    let unseen = weight <= 1e-4;
    // (No unresolved pixels at full resolution, where each pixel is traced and has its history.)
    let lists = settings.trace_scale > 1u;
    if !closer {
        result.closer_look = unseen || (lists && near_emitter);
        if unseen {
            irradiance = nearest;
        }
    } else {
        var unresolved_surface = false;
        if unseen {
            // The one nearest the pixel's plane with a similar normal among the 4×4 around it,
            // the 2×2 already known.
            for (var y = -1; y <= 2; y += 1) {
                for (var xo = -1; xo <= 2; xo += 1) {
                    if (y == 0 || y == 1) && (xo == 0 || xo == 1) {
                        continue;
                    }
                    let t = base + vec2(xo, y);
                    if any(t < vec2(0)) || any(t >= trace_size) {
                        continue;
                    }
                    let s = load_guided(t);
                    if is_sky(s.depth) {
                        continue;
                    }
                    let dist = lattice_distance(plane, vec2(f32(xo), f32(y)), s.depth);
                    if normal_similarity(n, s.normal) >= NORMAL_TOLERANCE && dist < nearest_distance {
                        nearest_distance = dist;
                        nearest = s.irradiance;
                    }
                }
            }
            irradiance = nearest;
            unresolved_surface = nearest_distance > UNRESOLVED_PLANE_DISTANCE;
        }
#ifdef EMISSIVE
        let unresolved = unresolved_surface || (near_emitter && beside_emitter(pixel));
#else
        let unresolved = unresolved_surface;
#endif
        if lists && unresolved {
            let entry = atomicAdd(&unresolved_count, 1u);
            let width = textureDimensions(unresolved_list).x;
            let at = vec2(entry % width, 1u + entry / width);
            if at.y < textureDimensions(unresolved_list).y {
                textureStore(unresolved_list, at, vec4(pixel.x | (pixel.y << 16u)));
                if entry % (width * 8u) == 0u {
                    atomicAdd(&unresolved_dispatch.rows, 1u);
                }
                // Left as it is: what the pixel's own trace wrote last frame, its history
                // (`unresolved_history`). The trace writes it this frame.
                result.unresolved = true;
            }
        }
    }
    result.texel = vec4(irradiance, linear_depth(pixel, depth));
    return result;
}

@compute @workgroup_size(8, 8)
fn upsample(@builtin(global_invocation_id) id: vec3<u32>) {
    if any(id.xy >= textureDimensions(destination)) {
        return;
    }
    let result = upsample_at(id.xy, false);
    if !(result.closer_look && list_edge(id.xy)) {
        textureStore(destination, vec2<i32>(id.xy), result.texel);
    }
}

// The upsample in the debug views (`params.output`): at each pixel the nearest traced pixel's
// history length (over max_history) or standard deviation, instead of the irradiance, and no
// pixel listed (the far trace would overwrite it with irradiance).
@compute @workgroup_size(8, 8)
fn upsample_debug(@builtin(global_invocation_id) id: vec3<u32>) {
    let pixel = id.xy;
    if any(pixel >= textureDimensions(destination)) {
        return;
    }
    let depth = load_depth(pixel);
    var texel = vec4(0.0);
    if !is_sky(depth) {
        let f = (vec2<f32>(pixel) + 0.5 - (f32(settings.trace_scale / 2u) + 0.5)) / f32(settings.trace_scale);
        let t = clamp(vec2<i32>(round(f)), vec2(0), vec2<i32>(textureDimensions(guided_in)) - 1);
        let history_share = textureLoad(irradiance_history, t, 0).a / f32(params.max_history);
        let deviation = load_guided(t).deviation;
        texel = vec4(vec3(select(deviation, history_share, params.output == 1u)), linear_depth(pixel, depth));
    }
    textureStore(destination, vec2<i32>(pixel), texel);
}

// The pixels the upsample listed (an indirect dispatch: a workgroup per 64 entries).
@compute @workgroup_size(64)
fn upsample_edges(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= min(atomicLoad(&edges.count), arrayLength(&edges.entries)) {
        return;
    }
    let packed = edges.entries[id.x];
    let pixel = vec2(packed & 0xffffu, packed >> 16u);
    let result = upsample_at(pixel, true);
    if !result.unresolved {
        textureStore(destination, vec2<i32>(pixel), result.texel);
    }
}

// An unresolved pixel's light changes within a pixel (a rim, the glow beside an emitter's edge):
// a history from a point a fraction of a pixel away is off by more than the pixel's noise. So
// the point must have been within this many pixels of last frame's pixel centre (as it is, to
// rounding, for a still camera and a still surface); a moving camera traces such pixels afresh.
const UNRESOLVED_REPROJECTION_PIXELS: f32 = 0.1;

// An unresolved pixel's history is what its own trace wrote last frame into the filtered
// irradiance (negative alpha: minus its linear depth), at the pixel where its surface was then:
// there the upsample left it, if that pixel is unresolved this frame too; else the upsample
// wrote it this frame (alpha ≥ 0: no history). It is the same surface if last frame's depth
// there is this point's depth in last frame's view within PLANE_TOLERANCE (of a moving
// surface: its depth now, within MOVING_DEPTH_TOLERANCE). For each entry of this frame's list,
// its history (exposure-rescaled, alpha 1) or none (0), into the entry's texel of
// `unresolved_history_out`, which the far trace blends its new rays into.
@compute @workgroup_size(8, 8)
fn unresolved_history(@builtin(global_invocation_id) id: vec3<u32>) {
    let texels = textureDimensions(unresolved_history_out);
    if any(id.xy >= texels) {
        return;
    }
    let entry = id.y * texels.x + id.x;
    if entry >= atomicLoad(&unresolved_count) {
        return;
    }
    var history = vec4(0.0);
    let packed = textureLoad(unresolved_entries, vec2(id.x, id.y + 1u), 0).r;
    let pixel = vec2(packed & 0xffffu, packed >> 16u);
    let depth = load_depth(pixel);
    let x = world_position(pixel, depth);
    let place = previous_place(x, pixel);
    let at = place.uv * vec2<f32>(view_size());
    let centred = all(abs(fract(at) - 0.5) <= vec2(UNRESOLVED_REPROJECTION_PIXELS));
    if params.history_valid != 0u && place.seen && centred && all(place.uv >= vec2(0.0)) && all(place.uv < vec2(1.0)) {
        let was = min(vec2<u32>(at), view_size() - 1u);
        let kept = textureLoad(kept_filtered, was, 0);
        let expected = select(dot(params.previous_depth_from_world, vec4(x, 1.0)), linear_depth(pixel, depth), place.moving);
        let tolerance = select(PLANE_TOLERANCE, MOVING_DEPTH_TOLERANCE, place.moving);
        if kept.a < 0.0 && abs(-kept.a - expected) <= tolerance * expected && is_finite(kept) {
            history = vec4(kept.rgb * params.exposure_ratio, 1.0);
        }
    }
    textureStore(unresolved_history_out, id.xy, history);
}
