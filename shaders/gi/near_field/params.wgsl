// What both near-field passes read: src/gi/near_field/mod.rs's NearFieldUniform, and their
// temporal accumulation (src/gi/near_field/history.rs).
#define_import_path bevy_traced_gi::near_field
#import bevy_traced_gi::common::{view_size, previous_uv, is_finite}

struct NearFieldParams {
    // World units.
    radius: f32,
    // 0 = off.
    strength: f32,
    // HBAO: screen-space directions and samples along each.
    directions: u32,
    steps: u32,
    // Ray-traced: rays per pixel.
    rays_per_pixel: u32,
    // 0 on the frame the view's history starts over (ResetGiHistory): nothing is reprojected.
    history_valid: u32,
}

// Each frame's estimate (HBAO's slices turned, the rays' sequence advanced) is averaged into
// the pixel's history: the mean of the frames so far, then a moving average of weight 1/16 once
// the stored count (4 bits) reaches this: a few slices or rays a frame, the noise of many, where
// the detail stays per pixel (what the composite takes from the near field).
const MAX_HISTORY_FRAMES: u32 = 15u;
// A history texel is the pixel's surface if its linear depth is within this fraction of the
// pixel's (after the motion vector: the camera's motion and the object's own). Last frame's
// depth, not this frame's point seen from last frame's view: a camera moving towards a surface
// faster than 5% of its distance a frame keeps no history there.
const HISTORY_DEPTH_TOLERANCE: f32 = 0.05;

// Where `pixel`'s surface was last frame (through Bevy's motion vector), maybe off screen.
fn history_pixel(pixel: vec2<u32>) -> vec2<i32> {
    return vec2<i32>(floor(previous_uv(pixel) * vec2<f32>(view_size())));
}

fn history_in_view(texel: vec2<i32>) -> bool {
    return all(texel >= vec2(0)) && all(texel < vec2<i32>(view_size()));
}

// A pixel's history, packed in 32 bits (WebGPU has no two-channel 16-bit storage format):
// visibility in bits 0–11 (unorm), frames in 12–15 (0: none), linear depth in 16–31 (fp16).
struct Accumulated {
    visibility: f32,
    packed: u32,
}

// This frame's `visibility` at linear depth `depth` blended into `previous` (the packed
// history at `history_pixel`, 0 where there is none): the mean of up to MAX_HISTORY_FRAMES
// frames (then weight 1/16) where the history saw the same surface, this frame's alone where not. A NaN or Inf
// estimate never enters the history.
fn accumulate(visibility: f32, depth: f32, previous: u32, history_valid: bool) -> Accumulated {
    let frames = (previous >> 12u) & 15u;
    let previous_depth = unpack2x16float(previous).y;
    let same = history_valid && frames > 0u && abs(previous_depth - depth) <= HISTORY_DEPTH_TOLERANCE * depth;
    let n = select(0u, frames, same);
    let old = f32(previous & 0xfffu) / 4095.0;
    if !is_finite(vec4(visibility)) {
        return Accumulated(select(1.0, old, same), select(0u, previous, same));
    }
    // old + (new − old) / (n + 1): exact where both agree (a flat floor stays 1).
    let blended = saturate(old + (visibility - old) / f32(n + 1u));
    let packed = u32(round(blended * 4095.0)) | (min(n + 1u, MAX_HISTORY_FRAMES) << 12u) | (pack2x16float(vec2(0.0, min(depth, 65504.0))) & 0xffff0000u);
    return Accumulated(blended, packed);
}
