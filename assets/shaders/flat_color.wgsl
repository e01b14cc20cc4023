// A flat, unlit colour: the custom material of `tests/materials.rs` and `examples/gltf_viewer`'s
// `--custom-material` wall, drawn by Bevy's forward pass.
#import bevy_pbr::forward_io::VertexOutput

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> color: vec4<f32>;

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    return color;
}
