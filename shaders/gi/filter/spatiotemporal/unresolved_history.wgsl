// The history of the pixels the upsample could not resolve (shared.wgsl beside it says what the
// passes do), gathered for the far trace's own rays at those pixels, with the bound that keeps a
// firefly of those rays out of the image.
#import bevy_traced_gi::common::{settings, view, view_size, luminance, load_depth, world_position, linear_depth, is_finite}
#import bevy_traced_gi::spatiotemporal::{params, guided_in, load_guided, traced_coordinates, previous_place, PLANE_TOLERANCE, MOVING_DEPTH_TOLERANCE}

@group(1) @binding(9) var<storage, read_write> unresolved_count: atomic<u32>;
// unresolved_history: the list as the upsample wrote it (binding 11), the filtered irradiance
// (12: an unresolved pixel's own irradiance where the upsample left it, from last frame) and the
// entries' history it gathers from there (13).
@group(1) @binding(11) var unresolved_entries: texture_2d<u32>;
@group(1) @binding(12) var kept_filtered: texture_2d<f32>;
@group(1) @binding(13) var unresolved_history_out: texture_storage_2d<rgba16float, write>;

// An unresolved pixel's light changes within a pixel (a rim, the glow beside an emitter's edge):
// a history from a point a fraction of a pixel away is off by more than the pixel's noise. So
// the point must have been within this many pixels of last frame's pixel centre (as it is, to
// rounding, for a still camera and a still surface); a moving camera traces such pixels afresh.
const UNRESOLVED_REPROJECTION_PIXELS: f32 = 0.1;

// The unresolved pixels' trace writes the filtered image itself, past the temporal pass's
// firefly clamp: it is bounded here as that clamp bounds a traced pixel. A new estimate may be at
// most this many times as bright as the brightest of the 4×4 traced pixels around the pixel (the
// filter's output, the upsample's taps), or as its own history (kajiya's bound in ReSTIR
// validation, as the temporal pass's steady clamp): its light differs from theirs (a rim, the glow
// beside an emitter), but not by orders of magnitude.
const FIREFLY_FACTOR: f32 = 10.0;
// fp16 tops out at 65504.
const MAX_STORED: f32 = 60000.0;

// FIREFLY_FACTOR × the luminance of the brightest traced pixel among the 4×4 around `pixel`.
fn neighbours_bound(pixel: vec2<u32>) -> f32 {
    let trace_size = vec2<i32>(textureDimensions(guided_in));
    let base = vec2<i32>(floor(traced_coordinates(vec2<f32>(pixel) + 0.5)));
    var brightest = 0.0;
    for (var y = -1; y <= 2; y += 1) {
        for (var x = -1; x <= 2; x += 1) {
            let t = base + vec2(x, y);
            if all(t >= vec2(0)) && all(t < trace_size) {
                brightest = max(brightest, luminance(load_guided(t).irradiance));
            }
        }
    }
    return min(FIREFLY_FACTOR * brightest, MAX_STORED);
}

// An unresolved pixel's history is what its own trace wrote last frame into the filtered
// irradiance (negative alpha: minus its linear depth), at the pixel where its surface was then:
// there the upsample left it, if that pixel is unresolved this frame too; else the upsample
// wrote it this frame (alpha ≥ 0: no history). It is the same surface if last frame's depth
// there is this point's depth in last frame's view within PLANE_TOLERANCE (of a moving
// surface: its depth now, within MOVING_DEPTH_TOLERANCE). For each entry of this frame's list,
// into the entry's texel of `unresolved_history_out`, which the far trace blends its new rays
// into: its history (exposure-rescaled) or none (0), and in alpha the bound on its new estimate's
// luminance (`neighbours_bound`, and FIREFLY_FACTOR × its history's), signed: 1 + the bound where
// it has a history, −(1 + the bound) where not.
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
    var history = vec3(0.0);
    var kept_history = false;
    let packed = textureLoad(unresolved_entries, vec2(id.x, id.y + 1u), 0).r;
    let pixel = vec2(packed & 0xffffu, packed >> 16u);
    let depth = load_depth(pixel);
    let x = world_position(pixel, depth);
    let place = previous_place(x, pixel);
    let at = place.uv * vec2<f32>(view_size());
    // Centred but for TAA's jitter: each frame a jittered pixel sees another point of its
    // footprint, which TAA averages; the history is then the pixel's own from last frame.
    let centred = all(abs(fract(at + settings.jitter_delta_uv * vec2<f32>(view_size())) - 0.5) <= vec2(UNRESOLVED_REPROJECTION_PIXELS));
    if params.history_valid != 0u && place.seen && centred && all(place.uv >= vec2(0.0)) && all(place.uv < vec2(1.0)) {
        let was = min(vec2<u32>(at), view_size() - 1u);
        let kept = textureLoad(kept_filtered, was, 0);
        let expected = select(dot(params.previous_depth_from_world, vec4(x, 1.0)), linear_depth(pixel, depth), place.moving);
        let tolerance = select(PLANE_TOLERANCE, MOVING_DEPTH_TOLERANCE, place.moving);
        if kept.a < 0.0 && abs(-kept.a - expected) <= tolerance * expected && is_finite(kept) {
            history = kept.rgb * params.exposure_ratio;
            kept_history = true;
        }
    }
    let bound = min(max(neighbours_bound(pixel), FIREFLY_FACTOR * luminance(history)), MAX_STORED);
    textureStore(unresolved_history_out, id.xy, vec4(history, select(-1.0, 1.0, kept_history) * (1.0 + bound)));
}
