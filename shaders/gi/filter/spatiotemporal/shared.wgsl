// What the spatiotemporal filter's passes share (src/gi/filter/spatiotemporal/mod.rs), after SVGF
// (Schied et al. 2017): its parameters, the guided texel the passes hand on, the surface tests
// and the reprojection through the previous view. Each pass is a file beside this one, as
// Bevy's `ssao/`: `temporal` reprojects each traced pixel's history and blends the new sample
// into it, keeping luminance moments for a variance estimate; `atrous` is one level of the
// variance-guided 5×5 à-trous filter; `upsample` brings the result to full resolution against
// the G-buffer (with `upsample_edges` for the pixels that need a closer look); and
// `unresolved_history` gathers the history of the pixels no traced pixel resolves. Irradiance
// stays unmultiplied by albedo throughout.
#define_import_path bevy_traced_gi::spatiotemporal

#import bevy_traced_gi::common::{settings, view, view_size, luminance, world_position, motion_vectors, previous_uv, gbuffer_texture}
#import bevy_traced_gi::scene::{octahedral_direction, encode_normal}

// src/gi/filter/spatiotemporal/mod.rs: SpatiotemporalUniform.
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

// Each entry point binds what it uses (src/gi/filter/spatiotemporal/mod.rs: one layout each):
// temporal: 0 the raw trace, 2, 3–6 last frame's history and this frame's, 8 its output;
// atrous: 2, 7 the level's input, 8 its output; upsample: 1 the filtered irradiance, 2, 3 (the
// lengths the debug view shows), 7 the last level's output, 9, 10 and 16 the unresolved pixels
// and their dispatch, 14 and 15 the edge pixels and theirs (`upsample_edges` and
// `upsample_debug`: all but 15); unresolved_history: 2, 9, 11–13. The bindings more than one
// pass's helpers read are here, the others in the pass's own file.
@group(1) @binding(2) var<uniform> params: SpatiotemporalParams;
// Guided texels (`Guided`): the temporal pass's output and each à-trous level's.
@group(1) @binding(7) var guided_in: texture_2d<u32>;
@group(1) @binding(8) var guided_out: texture_storage_2d<rgba32uint, write>;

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

// A full-resolution position (in pixels: a pixel's centre at + 0.5) in traced-texel
// coordinates, where traced texel t's centre (full-resolution t·scale + scale/2 + 0.5) is at t:
// its floor is the top-left of the 2×2 traced pixels around the position.
fn traced_coordinates(position: vec2<f32>) -> vec2<f32> {
    return (position - (f32(settings.trace_scale / 2u) + 0.5)) / f32(settings.trace_scale);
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


// Where the point `x` seen at full-resolution `pixel` was on screen last frame (uv): through
// the previous view (exact for anything static, however the camera moved), or, where Bevy's
// motion vector says the surface itself moved (`moving`), through the motion vector. Both in
// last frame's drawn pixels: the previous view is last frame's jittered projection under TAA,
// and `previous_uv` takes the jitter's change off the motion vector, so that a sub-pixel jitter
// is not taken for an object's motion. `seen`:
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
    let moved_uv = previous_uv(pixel);
    let moving = length((moved_uv - static_uv) * full) > OBJECT_MOTION_PIXELS + OBJECT_MOTION_FRACTION * length(motion * full);
    return PreviousPlace(select(static_uv, moved_uv, moving), moving, clip.w > 0.0);
}

// Last frame's history at the point `x` (normal `n`) seen at full-resolution `pixel`: the
// bilinear taps around where it was on screen (`previous_place`), each kept only if it saw the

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
