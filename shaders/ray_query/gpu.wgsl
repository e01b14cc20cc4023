// Entry points of the headless ray-query API (src/ray_query/gpu.rs): one thread per ray, the
// scene's own queries from scene.wgsl, results read back as raw bits.
#import bevy_traced_gi::scene::{Ray, RayHit, trace_closest, trace_any, continue_ray, NO_HIT}

@group(0) @binding(0) var<storage, read> rays: array<Ray>;
// Two rows per ray: t bits, triangle in the triangle buffers (NO_HIT for a miss), barycentric u
// and v bits; then the instance.
@group(0) @binding(1) var<storage, read_write> hits: array<vec4<u32>>;

fn store_hit(i: u32, hit: RayHit) {
    hits[2u * i] = vec4(bitcast<u32>(hit.t), hit.triangle, bitcast<vec2<u32>>(hit.barycentrics));
    hits[2u * i + 1u] = vec4(hit.instance, 0u, 0u, 0u);
}

fn ray_index(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * 64u;
}

@compute @workgroup_size(64)
fn closest_hits(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = ray_index(id, groups);
    if i >= arrayLength(&rays) {
        return;
    }
    store_hit(i, trace_closest(rays[i]));
}

@compute @workgroup_size(64)
fn any_hits(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = ray_index(id, groups);
    if i >= arrayLength(&rays) {
        return;
    }
    hits[2u * i] = vec4(0u, select(NO_HIT, 0u, trace_any(rays[i])), 0u, 0u);
}

// Pairs: rays[2i] is traced; from its hit, a ray along rays[2i + 1].direction (origin ignored).
@compute @workgroup_size(64)
fn bounce_hits(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = ray_index(id, groups);
    if 2u * i >= arrayLength(&rays) {
        return;
    }
    let first = trace_closest(rays[2u * i]);
    store_hit(2u * i, first);
    var second = RayHit(0.0, NO_HIT, vec2(0.0), NO_HIT);
    if first.triangle != NO_HIT {
        let next = rays[2u * i + 1u];
        second = trace_closest(continue_ray(first, next.direction, next.tmax));
    }
    store_hit(2u * i + 1u, second);
}
