//! Every WGSL source of `shaders/` (which mirrors `src/`), registered and loaded from this one
//! file so asset paths climb out of `src/` once; and how the headless path assembles sources
//! without Bevy.

use bevy::prelude::*;

// The sources the headless ray-query API (native only) assembles itself.
/// `shaders/scene/traversal.wgsl`: scene bindings and ray queries (`bevy_traced_gi::scene`).
#[cfg(not(target_arch = "wasm32"))]
pub(crate) const SCENE: &str = include_str!("../shaders/scene/traversal.wgsl");
/// `shaders/ray_query/gpu.wgsl`: entry points of the headless ray-query API.
#[cfg(not(target_arch = "wasm32"))]
pub(crate) const RAY_QUERY: &str = include_str!("../shaders/ray_query/gpu.wgsl");

/// The scene module every tracing pass imports (`#import bevy_traced_gi::scene::{..}`).
pub(crate) fn scene_library(app: &mut App) {
    bevy::shader::load_shader_library!(app, "../shaders/scene/traversal.wgsl");
}

/// The modules every GI pass imports: `bevy_traced_gi::common` (`@group(0)`) and
/// `bevy_traced_gi::hit_shading`.
pub(crate) fn render_libraries(app: &mut App) {
    bevy::shader::load_shader_library!(app, "../shaders/render/bindings.wgsl");
    bevy::shader::load_shader_library!(app, "../shaders/render/hit_shading.wgsl");
}

/// The emitter list's module (`bevy_traced_gi::emitters`), for passes that sample emitters.
pub(crate) fn lighting_library(app: &mut App) {
    bevy::shader::load_shader_library!(app, "../shaders/lighting/emitters.wgsl");
}

/// The world cache's cells and lookup (`bevy_traced_gi::world_cache`), for the far trace and
/// the cache's own passes.
pub(crate) fn world_cache_library(app: &mut App) {
    bevy::shader::load_shader_library!(app, "../shaders/gi/world_cache/cache.wgsl");
}

/// What the spatiotemporal filter's passes share (`bevy_traced_gi::spatiotemporal`).
pub(crate) fn spatiotemporal_library(app: &mut App) {
    bevy::shader::load_shader_library!(app, "../shaders/gi/filter/spatiotemporal/shared.wgsl");
}

/// The near field's parameters (`bevy_traced_gi::near_field`), for both of its passes.
pub(crate) fn near_field_library(app: &mut App) {
    bevy::shader::load_shader_library!(app, "../shaders/gi/near_field/params.wgsl");
}

/// A pass's shader: `register` in its plugin's `build`, `load` where its pipeline is made.
macro_rules! pass_shader {
    ($(#[$doc:meta])* $name:ident, $path:literal) => {
        $(#[$doc])*
        pub(crate) mod $name {
            use bevy::{
                asset::{embedded_asset, load_embedded_asset},
                prelude::*,
            };

            /// Embeds the shader in the app.
            pub(crate) fn register(app: &mut App) {
                embedded_asset!(app, $path);
            }

            /// The shader's handle.
            pub(crate) fn load(world: &World) -> Handle<Shader> {
                load_embedded_asset!(world, $path)
            }
        }
    };
}

pass_shader!(
    /// `shaders/gi/near_field/hbao.wgsl`.
    hbao,
    "../shaders/gi/near_field/hbao.wgsl"
);
pass_shader!(
    /// `shaders/gi/near_field/ray_traced.wgsl`.
    ray_traced_ao,
    "../shaders/gi/near_field/ray_traced.wgsl"
);
pass_shader!(
    /// `shaders/gi/far_trace.wgsl`.
    far_trace,
    "../shaders/gi/far_trace.wgsl"
);
pass_shader!(
    /// `shaders/gi/world_cache/update.wgsl`.
    world_cache_update,
    "../shaders/gi/world_cache/update.wgsl"
);
pass_shader!(
    /// `shaders/gi/filter/mip_blur.wgsl`.
    mip_blur,
    "../shaders/gi/filter/mip_blur.wgsl"
);
pass_shader!(
    /// `shaders/gi/filter/spatiotemporal/temporal.wgsl`.
    spatiotemporal_temporal,
    "../shaders/gi/filter/spatiotemporal/temporal.wgsl"
);
pass_shader!(
    /// `shaders/gi/filter/spatiotemporal/atrous.wgsl`.
    spatiotemporal_atrous,
    "../shaders/gi/filter/spatiotemporal/atrous.wgsl"
);
pass_shader!(
    /// `shaders/gi/filter/spatiotemporal/upsample.wgsl`.
    spatiotemporal_upsample,
    "../shaders/gi/filter/spatiotemporal/upsample.wgsl"
);
pass_shader!(
    /// `shaders/gi/filter/spatiotemporal/unresolved_history.wgsl`.
    spatiotemporal_unresolved_history,
    "../shaders/gi/filter/spatiotemporal/unresolved_history.wgsl"
);
pass_shader!(
    /// `shaders/gi/composite.wgsl`.
    composite,
    "../shaders/gi/composite.wgsl"
);
pass_shader!(
    /// `shaders/reference/path_tracer.wgsl`.
    path_tracer,
    "../shaders/reference/path_tracer.wgsl"
);

/// Joins import modules and an entry shader, last, into one WGSL source for plain wgpu.
///
/// Bevy's composer resolves `#import` in the plugin; here the modules are simply concatenated,
/// which works because our shaders import with braces and use the names unqualified. Directives
/// are single lines.
#[cfg(not(target_arch = "wasm32"))]
pub(crate) fn compose_standalone(sources: &[&str]) -> String {
    // `#ifdef`/`#ifndef` blocks are resolved with no def set: `#ifdef X` keeps its `#else`
    // side, `#ifndef X` its own. The modules assembled here use only the negative defs
    // (`SCENE_OPAQUE`: code they remove is kept, as in the general pipelines); a positive
    // `#ifdef` would lose its code here, and `#if` expressions are not read.
    let mut kept = Vec::new();
    // Per open block: whether its current side is kept.
    let mut blocks: Vec<bool> = Vec::new();
    for line in sources.iter().flat_map(|s| s.lines()) {
        let directive = line.trim_start();
        if directive.starts_with("#define_import_path") || directive.starts_with("#import") {
            continue;
        }
        if directive.starts_with("#ifdef") {
            blocks.push(false);
        } else if directive.starts_with("#ifndef") {
            blocks.push(true);
        } else if directive.starts_with("#else") {
            if let Some(side) = blocks.last_mut() {
                *side = !*side;
            }
        } else if directive.starts_with("#endif") {
            blocks.pop();
        } else if blocks.iter().all(|&on| on) {
            kept.push(line);
        }
    }
    kept.join("\n")
}
