// The spatiotemporal filter's upsample to full resolution against the G-buffer (shared.wgsl
// beside it says what the passes do): `upsample` at every pixel, `upsample_edges` over the
// pixels it lists for a closer look, `upsample_debug` in the filter's debug views.
#import bevy_traced_gi::common::{settings, view, load_depth, is_sky, world_position, world_normal, linear_depth}
#import bevy_traced_gi::spatiotemporal::{params, guided_in, load_guided, traced_coordinates, normal_similarity, plane_lattice, lattice_distance, power_16, beside_emitter, PLANE_TOLERANCE, NORMAL_TOLERANCE}

@group(1) @binding(1) var destination: texture_storage_2d<rgba16float, write>;
// rgb: accumulated irradiance; a: history length in frames.
@group(1) @binding(3) var irradiance_history: texture_2d<f32>;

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

// A pixel is unresolved where no traced pixel knows its light: its surface is further than this
// (plane distance over camera distance) from every traced pixel among the 4×4 around it with a
// similar normal (a surface narrower than the trace's spacing: the 1 cm rim of a ceiling light,
// a thin pole before a wall), or it lies beside an emitter (`beside_emitter`).
const UNRESOLVED_PLANE_DISTANCE: f32 = 4.0 * PLANE_TOLERANCE;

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
    let f = traced_coordinates(vec2<f32>(pixel) + 0.5);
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
        let f = traced_coordinates(vec2<f32>(pixel) + 0.5);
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
