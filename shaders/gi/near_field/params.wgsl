// What both near-field passes read: src/gi/near_field/mod.rs's NearFieldUniform.
#define_import_path bevy_traced_gi::near_field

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
}
