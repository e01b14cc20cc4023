// Horizon-based ambient occlusion from the depth buffer, normals from the prepass: the horizon
// search of Bavoil & Sainz (2008) with the exact cosine-weighted integral of the visible arc
// between each slice's two horizons (Jimenez et al. 2016, "ground-truth" AO), and occluders
// counted only within the radius: for a height field that the depth buffer sees, it estimates
// the same quantity as the ray-traced near field (the cosine-weighted share of the hemisphere
// not blocked within the radius). Each frame turns the slices (and shifts the steps) by the
// golden ratio, and the estimate is averaged into the pixel's history
// (bevy_traced_gi::near_field::accumulate). Output: visibility in [0, 1] (1 = unoccluded), full
// resolution.
#import bevy_traced_gi::common::{settings, view, view_size, load_depth, is_sky, view_position, world_normal, hash_to_unit, PI}
#import bevy_traced_gi::near_field::{NearFieldParams, accumulate, history_pixel, history_in_view}

@group(1) @binding(0) var ao_out: texture_storage_2d<r32float, write>;

@group(1) @binding(1) var<uniform> params: NearFieldParams;
// Last frame's history and this frame's (src/gi/near_field/history.rs).
@group(1) @binding(2) var ao_history: texture_2d<u32>;
@group(1) @binding(3) var history_out: texture_storage_2d<r32uint, write>;

// XeGTAO's arc cosine approximation (error under 0.007 rad): a square root and two FMAs.
fn fast_acos(x: f32) -> f32 {
    let a = abs(x);
    let r = (0.5 * PI - 0.156583 * a) * sqrt(max(1.0 - a, 0.0));
    return select(PI - r, r, x >= 0.0);
}

// 4 × the cosine-weighted measure of the arc from the view vector to the horizon at angle h
// (cosine cos_h, sine sin_h), for a projected normal at an angle of cosine cos_n and sine
// sin_n (Jimenez et al. 2016, eq. 10): cos n + 2h sin n − cos(2h − n), that last cosine by the
// double-angle identities.
fn visible_arc(h: f32, cos_h: f32, sin_h: f32, cos_n: f32, sin_n: f32) -> f32 {
    let cos_2h_n = (2.0 * cos_h * cos_h - 1.0) * cos_n + 2.0 * sin_h * cos_h * sin_n;
    return cos_n + 2.0 * h * sin_n - cos_2h_n;
}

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
        textureStore(history_out, vec2<i32>(pixel), vec4(0u));
        return;
    }
    let p = view_position(pixel, depth);
    let history_texel = history_pixel(pixel);
    var previous = 0u;
    if history_in_view(history_texel) {
        previous = textureLoad(ao_history, history_texel, 0).r;
    }
    let result = accumulate(horizon_visibility(pixel, p, size), -p.z, previous, params.history_valid != 0u);
    textureStore(ao_out, vec2<i32>(pixel), vec4(result.visibility));
    textureStore(history_out, vec2<i32>(pixel), vec4(result.packed));
}

// This frame's estimate at `pixel` (view position `p`).
fn horizon_visibility(pixel: vec2<u32>, p: vec3<f32>, size: vec2<u32>) -> f32 {
    let n = normalize((view.view_from_world * vec4(world_normal(pixel), 0.0)).xyz);
    let radius = params.radius;
    // Pixels per view-space unit at this depth: clip_from_view[1][1] is cot(fov/2) for a
    // perspective projection (divide by depth), 2/height for an orthographic one (w = 1).
    let orthographic = view.clip_from_view[3][3] == 1.0;
    let pixels_per_unit = view.clip_from_view[1][1] * 0.5 * f32(size.y) / select(max(-p.z, 1e-6), 1.0, orthographic);
    let radius_pixels = radius * pixels_per_unit;
    if radius_pixels < 1.0 {
        return 1.0;
    }
    // Per pixel a rotation and a step offset, turned each frame by a golden-ratio step (R2's
    // constants) so that the history averages evenly spread slices.
    let seed = pixel.x * 73856093u ^ pixel.y * 19349663u;
    let turn_of_frame = f32(settings.frame & 1023u);
    let rotation = fract(hash_to_unit(seed) + turn_of_frame * 0.7548776662466927) * PI;
    let jitter = fract(hash_to_unit(seed ^ 0x68bc21ebu) + turn_of_frame * 0.5698402909980532);
    let steps = max(params.steps, 1u);
    // Directions come in opposite pairs: the two sides of a slice through the view vector.
    let slices = max((params.directions + 1u) / 2u, 1u);
    let step_pixels = radius_pixels / f32(steps);
    let to_camera = select(normalize(-p), vec3(0.0, 0.0, 1.0), orthographic);
    // Occluders must stand this far above the tangent plane (sine of the elevation): depth
    // reconstruction must not darken flat surfaces.
    let bias = 0.03;
    // The visible arcs' sum, and what it would be with nothing above the tangent plane: their
    // ratio is exactly 1 on open surfaces, where the few slices' sum alone is only 1 on average.
    var visibility = 0.0;
    var open_sum = 0.0;
    // No transcendental per slice but the fast arc cosine: the slices' directions by rotation,
    // the arcs' cosines by double-angle identities (what is left per pixel is mostly samples).
    var dir = vec2(cos(rotation), sin(rotation));
    let turn = vec2(cos(PI / f32(slices)), sin(PI / f32(slices)));
    for (var slice = 0u; slice < slices; slice += 1u) {
        if slice > 0u {
            dir = vec2(dir.x * turn.x - dir.y * turn.y, dir.x * turn.y + dir.y * turn.x);
        }
        // Screen y grows downwards, view y upwards.
        let direction = vec3(dir.x, -dir.y, 0.0);
        let ortho = direction - dot(direction, to_camera) * to_camera;
        let axis = normalize(cross(ortho, to_camera));
        let projected = n - axis * dot(n, axis);
        let projected_length = length(projected);
        if projected_length < 1e-6 {
            continue;
        }
        let cos_n = saturate(dot(projected, to_camera) / projected_length);
        let sign_n = select(-1.0, 1.0, dot(ortho, projected) >= 0.0);
        let angle_n = sign_n * fast_acos(cos_n);
        let sin_n = sign_n * sqrt(max(1.0 - cos_n * cos_n, 0.0));
        // Each side's highest occluder within the radius, as the cosine of its angle from the
        // view vector; the tangent plane by default (cos(n ± π/2) = ∓sin n).
        var horizon_cos = vec2(-sin_n, sin_n);
        for (var side = 0u; side < 2u; side += 1u) {
            let sign = select(-1.0, 1.0, side == 0u);
            for (var s = 0u; s < steps; s += 1u) {
                let offset = sign * dir * ((f32(s) + jitter) * step_pixels + 1.0);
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
                let inv_l = inverseSqrt(l2);
                if dot(n, v) * inv_l > bias {
                    horizon_cos[side] = max(horizon_cos[side], dot(v, to_camera) * inv_l);
                }
            }
        }
        // Horizon angles from the view vector (h1 on this side, h0 < 0 on the other), clamped to
        // the hemisphere around the normal against the fast arc cosine's error.
        let h1 = angle_n + min(fast_acos(horizon_cos.x) - angle_n, 0.5 * PI);
        let h0 = angle_n + max(-fast_acos(horizon_cos.y) - angle_n, -0.5 * PI);
        let arc0 = visible_arc(h0, horizon_cos.y, -sqrt(max(1.0 - horizon_cos.y * horizon_cos.y, 0.0)), cos_n, sin_n);
        let arc1 = visible_arc(h1, horizon_cos.x, sqrt(max(1.0 - horizon_cos.x * horizon_cos.x, 0.0)), cos_n, sin_n);
        visibility += projected_length * 0.25 * (arc0 + arc1);
        // The same arcs at the tangent plane (cos n + n sin n, up to the fast arc cosine's
        // error, which so cancels): open surfaces get exactly 1.
        let open1 = angle_n + min(fast_acos(-sin_n) - angle_n, 0.5 * PI);
        let open0 = angle_n + max(-fast_acos(sin_n) - angle_n, -0.5 * PI);
        let open = visible_arc(open0, sin_n, -cos_n, cos_n, sin_n) + visible_arc(open1, -sin_n, cos_n, cos_n, sin_n);
        open_sum += projected_length * 0.25 * open;
    }
    // No slice with a projected normal (one slice a frame, edge on): nothing measured.
    if open_sum < 1e-6 {
        return 1.0;
    }
    visibility /= open_sum;
    return saturate(1.0 - params.strength * (1.0 - visibility));
}
