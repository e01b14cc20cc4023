// Radiance leaving a ray's hit point towards the ray: diffuse reflection of Bevy's lights (in its
// photometric units, with its range falloff, each with a shadow ray) plus emission.
//
// Specialised on the scene's features (src/render/specialization.rs): DIRECTIONAL_LIGHTS, LOCAL_LIGHTS (point
// or spot), SPOT_LIGHTS, ANY_LIGHTS, SHADOWS, EMISSIVE; code for what a scene lacks is left out.
// The general pipeline defines them all.
// src/lighting/lights.rs fills the light list; `light_diffuse_irradiance` mirrors bevy_pbr's
// point/spot/directional lighting with Lambert in place of Burley.
#define_import_path bevy_traced_gi::hit_shading

#import bevy_traced_gi::common::{view, settings, sky_radiance, PI}
#import bevy_traced_gi::scene::{RayHit, Ray, Material, triangle_material, hit_material, hit_position, hit_shading_normal, hit_geometric_normal, surface_ray, trace_any, sample_texture, material_uv, triangle_uv, hit_uv}

const LIGHT_DIRECTIONAL: u32 = 0u;
const LIGHT_POINT: u32 = 1u;
const LIGHT_SPOT: u32 = 2u;

// src/lighting/lights.rs: GpuLight (64 bytes).
struct Light {
    // Directional: unit direction towards the light. Point and spot: position.
    position_or_direction: vec3<f32>,
    kind: u32,
    // Directional: colour × illuminance (lux). Point and spot: colour × intensity (lm / 4π sr).
    color: vec3<f32>,
    inverse_range_squared: f32,
    // Spot: unit direction the light points to, and Bevy's angular falloff scale and offset.
    spot_direction: vec3<f32>,
    spot_scale: f32,
    spot_offset: f32,
    radius: f32,
    casts_shadows: u32,
    _pad: u32,
}

@group(0) @binding(5) var<storage, read> lights: array<Light>;

// Shadow rays this invocation traced (the passes add them to the frame's ray counters).
var<private> shadow_rays: u32 = 0u;

// bevy_pbr::lighting::getDistanceAttenuation.
fn distance_attenuation(distance_squared: f32, inverse_range_squared: f32) -> f32 {
    let factor = distance_squared * inverse_range_squared;
    let smooth_factor = saturate(1.0 - factor * factor);
    return smooth_factor * smooth_factor / max(distance_squared, 0.0001);
}

// The surface a ray hit, each part computed once (a far-ray hit's shading, its lights' shadow
// rays and its world-cache lookup all use them, and each computation reads the triangle's
// vertices again): the point and its normals, on the side the ray arrived from (surfaces are
// shaded on both sides).
struct HitSurface {
    position: vec3<f32>,
    // Unit geometric normal, towards the ray's origin.
    geometric_normal: vec3<f32>,
    // The shading normal, flipped with the geometric one.
    normal: vec3<f32>,
}

fn hit_surface(hit: RayHit, ray: Ray) -> HitSurface {
    let g = hit_geometric_normal(hit);
    let side = select(1.0, -1.0, dot(g, ray.direction) > 0.0);
    return HitSurface(hit_position(hit), side * g, side * hit_shading_normal(hit));
}

// Irradiance (lux, before exposure) that light `i` casts on `surface` (at its shading normal), 0
// in its shadow.
fn light_irradiance(i: u32, surface: HitSurface) -> vec3<f32> {
    let p = surface.position;
    let n = surface.normal;
    let light = lights[i];
    var to_light: vec3<f32>;
    var distance = 3.4e38;
    var falloff = 1.0;
    if light.kind == LIGHT_DIRECTIONAL {
#ifdef DIRECTIONAL_LIGHTS
        to_light = light.position_or_direction;
#else
        return vec3(0.0);
#endif
    } else {
#ifdef LOCAL_LIGHTS
        let offset = light.position_or_direction - p;
        let d2 = dot(offset, offset);
        distance = sqrt(d2);
        to_light = offset / max(distance, 1e-20);
        falloff = distance_attenuation(d2, light.inverse_range_squared);
#ifdef SPOT_LIGHTS
        if light.kind == LIGHT_SPOT {
            let cd = dot(light.spot_direction, -to_light);
            let a = saturate(cd * light.spot_scale + light.spot_offset);
            falloff *= a * a;
        }
#endif
#else
        return vec3(0.0);
#endif
    }
    let n_dot_l = dot(n, to_light);
    if n_dot_l <= 0.0 || falloff <= 0.0 {
        return vec3(0.0);
    }
#ifdef SHADOWS
    if light.casts_shadows != 0u {
        // Stop short of the light's position (and its radius) so the light's own mesh, if any,
        // does not shadow it.
        let tmax = max(distance - light.radius, 0.0) * 0.9999;
        shadow_rays += 1u;
        if trace_any(surface_ray(p, surface.geometric_normal, to_light, tmax)) {
            return vec3(0.0);
        }
    }
#endif
    return light.color * (n_dot_l * falloff);
}

// Exposed radiance leaving `hit` back along `ray` (what Bevy would write for that surface's
// diffuse and emissive terms, before tonemapping).
fn hit_radiance(hit: RayHit, ray: Ray) -> vec3<f32> {
    return hit_reflected_light(hit, ray) + hit_emission(hit);
}

// Exposed radiance the hit surface reflects of Bevy's lights towards the ray.
fn hit_reflected_light(hit: RayHit, ray: Ray) -> vec3<f32> {
    return surface_reflected_light(hit, hit_surface(hit, ray));
}

// Exposed radiance the surface of `hit` reflects of Bevy's lights (nothing in a scene without
// any, whose albedo is then not read).
fn surface_reflected_light(hit: RayHit, surface: HitSurface) -> vec3<f32> {
#ifdef ANY_LIGHTS
    return reflected_light_at(hit, surface, vec3(0.0));
#else
    return vec3(0.0);
#endif
}

// Exposed radiance the surface of `hit` reflects of Bevy's lights and of `irradiance` (physical
// units: what the world cache holds) besides. With `irradiance` 0 it is exactly
// `hit_reflected_light`.
fn reflected_light_at(hit: RayHit, surface: HitSurface, irradiance: vec3<f32>) -> vec3<f32> {
    var total = irradiance;
#ifdef ANY_LIGHTS
    for (var i = 0u; i < settings.light_count; i += 1u) {
        total += light_irradiance(i, surface);
    }
#endif
    return hit_albedo(hit) / PI * total * view.exposure;
}

// Exposed radiance the surface of triangle `triangle` of `instance` emits (both sides) at
// barycentrics `b`: the material's emission times its emissive texture there.
fn emission(instance: u32, triangle: u32, b: vec2<f32>) -> vec3<f32> {
#ifdef EMISSIVE
    let material = triangle_material(instance, triangle);
#ifdef SCENE_UNTEXTURED
    let texture = vec3(1.0);
#else
    let texture = sample_texture(material.emissive_texture, material_uv(material, triangle_uv(triangle, b))).rgb;
#endif
    return material.emissive * texture * mix(1.0, view.exposure, material.emissive_exposure_weight);
#else
    return vec3(0.0);
#endif
}

fn hit_emission(hit: RayHit) -> vec3<f32> {
    return emission(hit.instance, hit.triangle, hit.barycentrics);
}

// Diffuse albedo of the hit surface: base colour × its texture there × (1 − metallic), as
// Bevy's diffuse term (src/ray_query/cpu.rs: hit_albedo).
fn hit_albedo(hit: RayHit) -> vec3<f32> {
    let material = hit_material(hit);
    // A scene without texture layers (SCENE_UNTEXTURED) reads no texture coordinates.
#ifdef SCENE_UNTEXTURED
    let texture = vec3(1.0);
#else
    let texture = sample_texture(material.base_color_texture, hit_uv(hit, material)).rgb;
#endif
    return material.base_color * texture * (1.0 - material.metallic);
}

// Radiance of the sky along a missed ray, exposed; nothing under a black sky (no SKY).
fn miss_radiance(direction: vec3<f32>) -> vec3<f32> {
#ifdef SKY
    return sky_radiance(direction) * view.exposure;
#else
    return vec3(0.0);
#endif
}
