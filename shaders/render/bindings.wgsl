// What every GI pass of a view shares: the view, the settings, and the G-buffer inputs
// (@group(0), one bind group per view: src/render/bindings.rs), with their decoding and sampling helpers.
#define_import_path bevy_traced_gi::common

#import bevy_render::view::View

// src/render/uniform.rs: TracedGiUniform, what every pass of a view shares (each pass family
// binds its own parameters in its own group).
struct TracedGiSettings {
    // Full-resolution pixels per traced pixel along each axis: 1, 2 or 4.
    trace_scale: u32,
    light_count: u32,
    frame: u32,
    // Radiance of the uniform sky seen by rays that miss (the view's ambient light), physical
    // units; used when the view has no environment map.
    sky_radiance: vec3<f32>,
    // The view's EnvironmentMapLight intensity, 0 without one.
    environment_intensity: f32,
    // World direction → cubemap direction (Bevy's: the inverse of the light's rotation).
    environment_rotation: mat3x3<f32>,
    // This frame's sub-pixel jitter (TAA) minus last frame's, in UV; 0 without jitter.
    jitter_delta_uv: vec2<f32>,
}

// Debug views (src/settings.rs: DebugView).
const DEBUG_FINAL: u32 = 0u;
const DEBUG_DIRECT_ONLY: u32 = 1u;
const DEBUG_RAW_FAR: u32 = 2u;
const DEBUG_FILTERED_FAR: u32 = 3u;
const DEBUG_AO: u32 = 4u;
const DEBUG_INDIRECT_ONLY: u32 = 5u;
const DEBUG_INDIRECT_IRRADIANCE: u32 = 6u;
const DEBUG_STANDARD_ERROR: u32 = 7u;
const DEBUG_HISTORY_LENGTH: u32 = 8u;
const DEBUG_FAR_DEVIATION: u32 = 9u;
const DEBUG_WORLD_CACHE: u32 = 10u;

const PI: f32 = 3.141592653589793;

@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var<uniform> settings: TracedGiSettings;
// Reverse-Z: 0 is the far plane (sky).
@group(0) @binding(2) var depth_texture: texture_depth_2d;
// World normal × 0.5 + 0.5.
@group(0) @binding(3) var normal_texture: texture_2d<f32>;
@group(0) @binding(4) var gbuffer_texture: texture_2d<u32>;
// The view's EnvironmentMapLight diffuse map (a black fallback without one).
@group(0) @binding(6) var environment_map: texture_cube<f32>;
@group(0) @binding(7) var environment_sampler: sampler;
// Bevy's motion vectors: this frame's UV minus last frame's, of the surface at each pixel (the
// camera's motion and the object's own).
@group(0) @binding(8) var motion_vectors: texture_2d<f32>;

// Where the surface seen at `pixel` was in last frame's image (UV), by Bevy's motion vector.
// Bevy leaves TAA's sub-pixel jitter out of its motion vectors (both ends unjittered), while
// each frame's image is drawn jittered: the jitter's change since last frame is taken off too,
// so that the UV is in last frame's drawn pixels, where the histories are.
fn previous_uv(pixel: vec2<u32>) -> vec2<f32> {
    return (vec2<f32>(pixel) + 0.5) / vec2<f32>(view_size()) - textureLoad(motion_vectors, pixel, 0).xy - settings.jitter_delta_uv;
}

// Radiance (physical units) seen by a ray that leaves the scene along `direction`: the view's
// environment map sampled as Bevy samples it for diffuse light (its diffuse map is pre-filtered,
// so this blurs a non-uniform sky once more; a uniform one is exact), else the ambient light.
fn sky_radiance(direction: vec3<f32>) -> vec3<f32> {
    if settings.environment_intensity <= 0.0 {
        return settings.sky_radiance;
    }
    var d = settings.environment_rotation * direction;
    // Cube maps are left-handed: Bevy negates z too.
    d.z = -d.z;
    return textureSampleLevel(environment_map, environment_sampler, d, 0.0).rgb * settings.environment_intensity;
}

fn view_size() -> vec2<u32> {
    return textureDimensions(depth_texture);
}

// NaN or ±Inf, by the exponent bits (comparisons with NaN may be folded away by compilers).
fn is_finite(v: vec4<f32>) -> bool {
    let exponent = bitcast<vec4<u32>>(v) & vec4(0x7f800000u);
    return all(exponent != vec4(0x7f800000u));
}

fn load_depth(pixel: vec2<u32>) -> f32 {
    return textureLoad(depth_texture, vec2<i32>(pixel), 0);
}

fn is_sky(depth: f32) -> bool {
    return depth <= 0.0;
}

// NDC of a pixel centre and its depth. (The view size's reciprocal, not a division: in a loop
// over taps it is computed once; the filter's plane tests call this per tap.)
fn pixel_ndc(pixel: vec2<u32>, depth: f32) -> vec3<f32> {
    let uv = (vec2<f32>(pixel) + 0.5) * (1.0 / vec2<f32>(view_size()));
    return vec3(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, depth);
}

fn world_position(pixel: vec2<u32>, depth: f32) -> vec3<f32> {
    let p = view.world_from_clip * vec4(pixel_ndc(pixel, depth), 1.0);
    return p.xyz / p.w;
}

fn view_position(pixel: vec2<u32>, depth: f32) -> vec3<f32> {
    let p = view.view_from_clip * vec4(pixel_ndc(pixel, depth), 1.0);
    return p.xyz / p.w;
}

// Distance in front of the camera (positive), for depth-aware filtering.
fn linear_depth(pixel: vec2<u32>, depth: f32) -> f32 {
    return -view_position(pixel, depth).z;
}

// Where rays leave the G-buffer surface at a pixel of normal `n`. The position is only as exact
// as the depth buffer: lift it off the surface by a distance that grows with the distance to the
// camera.
fn surface_ray_origin(pixel: vec2<u32>, depth: f32, n: vec3<f32>) -> vec3<f32> {
    let p = world_position(pixel, depth);
    let lift = 1e-3 * length(p - view.world_position) + 1e-4;
    return p + n * lift;
}

fn world_normal(pixel: vec2<u32>) -> vec3<f32> {
    let n = textureLoad(normal_texture, vec2<i32>(pixel), 0).xyz * 2.0 - 1.0;
    return normalize(n);
}

// Diffuse albedo (base colour × (1 − metallic)) from Bevy's deferred G-buffer, whose red channel
// packs pow(base_color, 1/2.2) and blue channel's second byte the metallic factor.
fn diffuse_albedo(pixel: vec2<u32>) -> vec3<f32> {
    let g = textureLoad(gbuffer_texture, vec2<i32>(pixel), 0);
    let base = pow(unpack4x8unorm(g.r).rgb, vec3(2.2));
    let metallic = unpack4x8unorm(g.b).g;
    return base * (1.0 - metallic);
}

// Rec. 709 luminance (src/metrics.rs: luminance is the same).
fn luminance(c: vec3<f32>) -> f32 {
    return dot(c, vec3(0.2126, 0.7152, 0.0722));
}

// PCG hash (Jarzynski & Olano 2020): decorrelates pixels and frames.
fn hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn hash_to_unit(v: u32) -> f32 {
    return f32(hash(v) >> 8u) / 16777216.0;
}

// Independent uniform random numbers in [0, 1): PCG-RXS-M-XS 32 (O'Neill 2014), a full-period
// LCG whose state is permuted on output. Plain Monte Carlo, for the reference (whose error must
// fall as 1/√N and be estimable from its samples).
fn random_unit(state: ptr<function, u32>) -> f32 {
    let old = *state;
    *state = old * 747796405u + 2891336453u;
    let word = ((old >> ((old >> 28u) + 4u)) ^ old) * 277803737u;
    return f32(((word >> 22u) ^ word) >> 8u) / 16777216.0;
}

// Sample `index` of the R2 low-discrepancy sequence (Roberts 2018), shifted per pixel
// (Cranley–Patterson rotation) so neighbouring pixels' errors are uncorrelated.
fn r2_sample(index: u32, pixel_seed: u32) -> vec2<f32> {
    let shift = vec2(hash_to_unit(pixel_seed), hash_to_unit(pixel_seed ^ 0x9e3779b9u));
    let alpha = vec2(0.7548776662466927, 0.5698402909980532);
    return fract(shift + f32(index) * alpha);
}

// Orthonormal basis around a unit normal (Duff et al. 2017).
fn tangent_frame(n: vec3<f32>) -> mat3x3<f32> {
    let s = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    let t = vec3(1.0 + s * n.x * n.x * a, s * b, -s * n.x);
    let bt = vec3(b, s + n.y * n.y * a, -n.y);
    return mat3x3(t, bt, n);
}

// Cosine-weighted direction on the hemisphere around n (pdf cos θ / π).
fn cosine_direction(n: vec3<f32>, u: vec2<f32>) -> vec3<f32> {
    let r = sqrt(u.x);
    let phi = 2.0 * PI * u.y;
    let local = vec3(r * cos(phi), r * sin(phi), sqrt(max(0.0, 1.0 - u.x)));
    return normalize(tangent_frame(n) * local);
}
