//! The WGSL sources in `shaders/`, and how the headless path assembles them without Bevy.

/// `shaders/scene.wgsl`: scene bindings and ray queries (`bevy_traced_gi::scene`).
pub(crate) const SCENE: &str = include_str!("../shaders/scene.wgsl");
/// `shaders/ray_query.wgsl`: entry points of the headless ray-query API.
pub(crate) const RAY_QUERY: &str = include_str!("../shaders/ray_query.wgsl");

/// Joins import modules and an entry shader, last, into one WGSL source for plain wgpu.
///
/// Bevy's composer resolves `#import` in the plugin; here the modules are simply concatenated,
/// which works because our shaders import with braces and use the names unqualified. Directives
/// are single lines.
pub(crate) fn compose_standalone(sources: &[&str]) -> String {
    sources
        .iter()
        .flat_map(|s| s.lines())
        .filter(|l| {
            let l = l.trim_start();
            !(l.starts_with("#define_import_path") || l.starts_with("#import"))
        })
        .collect::<Vec<_>>()
        .join("\n")
}
