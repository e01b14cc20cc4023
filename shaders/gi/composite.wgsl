// Adds albedo × AO detail × filtered far irradiance / π to Bevy's lit image (additive blending),
// or replaces the image with one of the paper's figure-2 debug views (no blending). The far
// trace shades every hit, near ones too, so its irradiance already holds the occlusion it
// resolves; the near field adds only what is under the trace's resolution: each pixel's
// visibility over the mean visibility of its traced block's pixels on its surface. Taken here,
// after the filter, a near field's error that spans more than a block (HBAO's depth-buffer
// guesses beside a column) cancels; divided into the trace's output before the filter, as it
// was, the filter mixed blocks of different means and such errors came through whole (the
// atrium's indirect irradiance 0.19 relative RMSE with HBAO, 0.10 without a near field).
#import bevy_traced_gi::common::{settings, load_depth, is_sky, linear_depth, view_size, diffuse_albedo, DEBUG_RAW_FAR, DEBUG_FILTERED_FAR, DEBUG_AO, DEBUG_INDIRECT_IRRADIANCE, DEBUG_STANDARD_ERROR, DEBUG_HISTORY_LENGTH, DEBUG_FAR_DEVIATION, DEBUG_WORLD_CACHE, PI}
#import bevy_core_pipeline::fullscreen_vertex_shader::FullscreenVertexOutput

@group(1) @binding(0) var ao_texture: texture_2d<f32>;
@group(1) @binding(1) var raw_far_texture: texture_2d<f32>;
@group(1) @binding(2) var filtered_far_texture: texture_2d<f32>;

// src/gi/composite/mod.rs: CompositeUniform.
struct CompositeParams {
    // src/settings.rs: DebugView::shader_index.
    debug_view: u32,
    // Scale of the indirect term.
    intensity: f32,
    // HBAO strength: 0 means no AO texture was written (visibility 1).
    ao_strength: f32,
    // 1 when the filtered texture holds the filter's output.
    filtered: u32,
    // 1 when the far field was traced this frame; 0 when nothing gives it light (it is 0 then).
    far_field: u32,
}
@group(1) @binding(3) var<uniform> params: CompositeParams;

// A block's mean visibility is at least this: in a crevice the near field sees almost nothing
// open, and the quotient would be a spike.
const MIN_VISIBILITY: f32 = 0.1;
// Full-resolution pixels belong to a pixel's surface within this fraction of its linear depth
// (as the spatiotemporal filter's neighbourhood).
const SAME_SURFACE_DEPTH: f32 = 0.05;

// The near field's detail at `pixel` of visibility `visibility`: over the mean visibility of
// the pixels of its traced block on its surface (1 at full trace resolution).
fn near_field_detail(pixel: vec2<u32>, visibility: f32) -> f32 {
    let scale = settings.trace_scale;
    let full_size = view_size();
    let depth = linear_depth(pixel, load_depth(pixel));
    let first = pixel / scale * scale;
    var sum = 0.0;
    var count = 0.0;
    for (var y = 0u; y < scale; y += 1u) {
        for (var x = 0u; x < scale; x += 1u) {
            let p = first + vec2(x, y);
            if any(p >= full_size) {
                continue;
            }
            let d = load_depth(p);
            if is_sky(d) || abs(linear_depth(p, d) - depth) > SAME_SURFACE_DEPTH * depth {
                continue;
            }
            sum += textureLoad(ao_texture, vec2<i32>(p), 0).r;
            count += 1.0;
        }
    }
    let mean = min(sum / max(count, 1.0), 1.0);
    // Written so that NaN, which fails every comparison, takes the floor too.
    return visibility / select(MIN_VISIBILITY, mean, mean > MIN_VISIBILITY);
}

@fragment
fn composite(in: FullscreenVertexOutput) -> @location(0) vec4<f32> {
    let pixel = vec2<u32>(in.position.xy);
    if is_sky(load_depth(pixel)) {
        return vec4(0.0);
    }
    // The reference (full resolution, bound as raw and filtered) has no AO: it traces occlusion.
#ifdef INDIRECT_OVERRIDE
    let reference = true;
#else
    let reference = false;
#endif
    // At strength 0 the near field's texture is not written (or holds 1): visibility 1.
    let no_near_field = reference || params.ao_strength <= 0.0;
    let visibility = select(textureLoad(ao_texture, vec2<i32>(pixel), 0).r, 1.0, no_near_field);
    var ao = 1.0;
    if !no_near_field {
        ao = near_field_detail(pixel, visibility);
    }
    let trace_pixel = select(pixel / settings.trace_scale, pixel, reference);
    let raw_texel = textureLoad(raw_far_texture, vec2<i32>(trace_pixel), 0);
    // Nothing traced (nothing gives the far field light): it is 0, the textures are not written.
    let traced = params.far_field != 0u;
    let raw = select(vec3(0.0), raw_texel.rgb, traced);
    // Without a filter the raw irradiance is bound in both places.
    let filtered_texel = textureLoad(filtered_far_texture, vec2<i32>(pixel), 0);
    let use_filtered = params.filtered != 0u && !reference && traced;
    let filtered = select(raw, filtered_texel.rgb, use_filtered);
    // A pixel that no traced pixel stood for was traced on its own (negative alpha:
    // shaders/gi/far_trace.wgsl, far_trace_unresolved): its irradiance holds its occlusion, and
    // it has no traced block to add the near field's detail to.
    if use_filtered && filtered_texel.a < 0.0 {
        ao = 1.0;
    }
    let albedo = diffuse_albedo(pixel);
    switch params.debug_view {
        // The far trace writes the world cache's irradiance in place of its own for this view.
        case DEBUG_RAW_FAR, DEBUG_WORLD_CACHE: {
            return vec4(raw / PI, 1.0);
        }
        case DEBUG_FILTERED_FAR: {
            return vec4(filtered / PI, 1.0);
        }
        case DEBUG_AO: {
            return vec4(vec3(visibility), 1.0);
        }
        case DEBUG_INDIRECT_IRRADIANCE: {
            return vec4(ao * filtered / PI * params.intensity, 1.0);
        }
        case DEBUG_STANDARD_ERROR: {
            // Only the reference knows its error (alpha of its output); the method shows black.
            return vec4(vec3(select(0.0, raw_texel.a / PI, reference && traced)), 1.0);
        }
        // The spatiotemporal filter writes these in place of the irradiance (black otherwise).
        case DEBUG_HISTORY_LENGTH: {
            return vec4(select(vec3(0.0), filtered, params.filtered != 0u && traced), 1.0);
        }
        case DEBUG_FAR_DEVIATION: {
            return vec4(select(vec3(0.0), filtered / PI, params.filtered != 0u && traced), 1.0);
        }
        default: {
            return vec4(albedo * ao * filtered / PI * params.intensity, 1.0);
        }
    }
}
