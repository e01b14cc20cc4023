// The world cache's two passes each frame, before the far trace (src/gi/world_cache/mod.rs), one
// thread per update of the budget (`updates_per_frame`): `update` traces cosine rays from cells
// of last frame's list of live cells, each hit returning its emission and its reflection of
// Bevy's lights (with shadow rays) and of the cache itself, so every frame carries light one
// bounce further; `blend` folds each sample into its cell's average and carries the live cells
// over to this frame's list (the cells' layout and rules: shaders/gi/world_cache/cache.wgsl).
#import bevy_traced_gi::common::{view, settings, cosine_direction, hash, random_unit, PI}
#import bevy_traced_gi::scene::{Ray, trace_closest, NO_HIT}
#import bevy_traced_gi::hit_shading::{reflected_light_at, hit_surface, hit_emission, miss_radiance}
#import bevy_traced_gi::world_cache::{world_cache_irradiance, live_cells_last_frame, cell_to_update, carry_live_cells, NO_SLOT, rays_per_update, cell_key, cell_origin, cell_normal, store_cell_sample, blend_cell}

// The frame's counters (src/render/stats.rs): rays, shadow rays, cells updated, live cells.
@group(2) @binding(1) var<storage, read_write> ray_counters: array<atomic<u32>, 4>;

// The thread's index: the passes run one thread per update in rows of 256
// (src/gi/world_cache/mod.rs: world_cache).
fn thread_index(id: vec3<u32>) -> u32 {
    return id.x + id.y * 256u;
}

@compute @workgroup_size(8, 8)
fn update(@builtin(global_invocation_id) id: vec3<u32>) {
    let slot = cell_to_update(thread_index(id));
    if slot == NO_SLOT {
        return;
    }
    let origin = cell_origin(slot);
    let n = cell_normal(slot);
    // Seeded by the cell's key, not its slot: which slot a key lands in depends on which lookup
    // claimed one first, and the image must not.
    var state = hash(cell_key(slot) ^ hash(settings.frame * 0x9e3779b9u));
    var sum = vec3(0.0);
    let count = rays_per_update();
    for (var i = 0u; i < count; i += 1u) {
        let u = vec2(random_unit(&state), random_unit(&state));
        let ray = Ray(origin, 0.0, cosine_direction(n, u), 3.4e38);
        let hit = trace_closest(ray);
        if hit.triangle == NO_HIT {
            sum += miss_radiance(ray.direction);
        } else {
            let surface = hit_surface(hit, ray);
            let cached = world_cache_irradiance(surface, hit.t * length(ray.direction));
            sum += hit_emission(hit) + reflected_light_at(hit, surface, cached);
        }
    }
    // E = π · mean radiance of cosine-distributed directions, back to physical units.
    store_cell_sample(slot, PI * sum / f32(count) / max(view.exposure, 1e-30));
    // Counted as cells updated (`rays` and `shadow_rays` are the far trace's and the
    // reference's).
    atomicAdd(&ray_counters[2], 1u);
}

@compute @workgroup_size(8, 8)
fn blend(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let thread = thread_index(id);
    if thread == 0u {
        atomicAdd(&ray_counters[3], live_cells_last_frame());
    }
    let slot = cell_to_update(thread);
    if slot != NO_SLOT {
        blend_cell(slot);
    }
    carry_live_cells(thread, groups.x * groups.y * 64u);
}
