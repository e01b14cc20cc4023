// The world-space irradiance cache (src/gi/world_cache/mod.rs): a hash grid of cells, each the
// irradiance a small patch of surface gets from everything the hit shading does not sample
// itself (the sky, emitters, and light bounced any number of times), in physical units. Far-ray
// hits read it (`world_cache_irradiance`), which creates the cell where there is none and keeps
// it alive; the update pass gathers a ray per live cell and frame; the blend pass averages and
// frees (`shaders/gi/world_cache/update.wgsl`, through the functions here: naga_oil gives a
// shader that names an imported global holding atomics a second copy of it, whose binding then
// collides). Passes that use it bind it at @group(2) @binding(4) and its parameters at
// @binding(5).
//
// A cell's key is its position quantised by a cell size that doubles with the distance from the
// camera (level of detail; short rays read finer cells), the level, and the dominant axis of the
// surface's normal (the two sides of a wall are different cells). Slots are found by open addressing: PROBES slots from
// the key's hash, each holding a 32-bit checksum of the key (0: empty).
#define_import_path bevy_traced_gi::world_cache

#import bevy_traced_gi::common::{view, hash}
#import bevy_traced_gi::scene::{RayHit, Ray, hit_position, hit_geometric_normal, offset_ray_origin, decode_normal}

// src/gi/world_cache/mod.rs: WorldCacheUniform.
struct WorldCacheParams {
    // Edge of the finest cells.
    cell_size: f32,
    // Cells double in size each time the distance from the camera passes (2^k − 1) × this.
    lod_distance: f32,
    // Frames a cell lives unless looked up.
    lifetime: u32,
    // The most samples a cell's average holds this frame (fewer after the scene's light changed).
    history_cap: u32,
    // Cells updated at most this frame.
    updates_per_frame: u32,
    // Rays per updated cell.
    rays_per_update: u32,
    // Where this frame's scan for cells to update starts: the budget goes round the slots.
    first_slot: u32,
    _padding: u32,
}

// One slot, 64 bytes (src/settings.rs: WorldCacheSettings::BYTES_PER_SLOT).
struct WorldCacheCell {
    // Checksum of the key; 0 when the slot is free.
    checksum: atomic<u32>,
    // Frames left to live: set to `lifetime` by a lookup, lowered by the blend pass, 0 free.
    life: atomic<u32>,
    // READY once the blend pass has seen the cell (its origin is written), SAMPLED when the
    // update pass left a new sample.
    state: u32,
    // The normal the cell's rays are cosine-distributed about (octahedral snorm16 × 2).
    normal: u32,
    // Where the cell's rays start: the point whose lookup created it, moved off its surface.
    origin: vec3<f32>,
    // Samples in the average (up to the history cap).
    history: f32,
    // The cached irradiance (physical units, as Bevy's lights are before exposure).
    irradiance: vec3<f32>,
    _pad0: u32,
    // This frame's sample, from the update pass to the blend pass.
    sample: vec3<f32>,
    _pad1: u32,
}

struct WorldCache {
    // Cells the update pass has claimed this frame (the blend pass zeroes it).
    update_tickets: atomic<u32>,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
    cells: array<WorldCacheCell>,
}

const CELL_READY: u32 = 1u;
const CELL_SAMPLED: u32 = 2u;
// Irradiance kept finite whatever the lights.
const MAX_IRRADIANCE: f32 = 1e9;
// Slots tried for a key before the lookup gives up (the cache is too full there).
const PROBES: u32 = 8u;
const MAX_LEVEL: u32 = 15u;
// Levels finer than the finest cell, for short rays (cells down to cell_size / 2).
const FINE_LEVELS: u32 = 1u;

@group(2) @binding(4) var<storage, read_write> irradiance_cache: WorldCache;
@group(2) @binding(5) var<uniform> world_cache_params: WorldCacheParams;

fn world_cache_slots() -> u32 {
    return arrayLength(&irradiance_cache.cells);
}

// The update pass's slot for thread `thread` (the scan starts further each frame) and whether
// that cell is to be updated: alive, its origin written, and within this frame's budget.
fn slot_to_update(thread: u32) -> u32 {
    return (thread + world_cache_params.first_slot) & (world_cache_slots() - 1u);
}

fn claim_update(slot: u32) -> bool {
    if atomicLoad(&irradiance_cache.cells[slot].life) == 0u || (irradiance_cache.cells[slot].state & CELL_READY) == 0u {
        return false;
    }
    return atomicAdd(&irradiance_cache.update_tickets, 1u) < world_cache_params.updates_per_frame;
}

fn rays_per_update() -> u32 {
    return max(world_cache_params.rays_per_update, 1u);
}

// The cell's key (its checksum).
fn cell_key(slot: u32) -> u32 {
    return atomicLoad(&irradiance_cache.cells[slot].checksum);
}

// Where the cell's rays start, and the normal they are cosine-distributed about.
fn cell_origin(slot: u32) -> vec3<f32> {
    return irradiance_cache.cells[slot].origin;
}

fn cell_normal(slot: u32) -> vec3<f32> {
    return decode_normal(irradiance_cache.cells[slot].normal);
}

// Leaves this frame's sample (irradiance, physical units) for the blend. NaN fails every
// comparison: such a sample (or a negative one) never enters the average.
fn store_cell_sample(slot: u32, irradiance: vec3<f32>) {
    if all(irradiance >= vec3(0.0)) {
        irradiance_cache.cells[slot].sample = min(irradiance, vec3(MAX_IRRADIANCE));
        irradiance_cache.cells[slot].state = CELL_READY | CELL_SAMPLED;
    }
}

// The blend pass's work on one slot: ages the cell (freeing it when nothing looked it up for
// its lifetime) and folds its sample into its average. Returns whether the cell lives on.
fn blend_cell(slot: u32) -> bool {
    if slot == 0u {
        atomicStore(&irradiance_cache.update_tickets, 0u);
    }
    let life = atomicLoad(&irradiance_cache.cells[slot].life);
    if life == 0u {
        return false;
    }
    if life == 1u {
        atomicStore(&irradiance_cache.cells[slot].life, 0u);
        atomicStore(&irradiance_cache.cells[slot].checksum, 0u);
        irradiance_cache.cells[slot].state = 0u;
        irradiance_cache.cells[slot].history = 0.0;
        irradiance_cache.cells[slot].irradiance = vec3(0.0);
        return false;
    }
    atomicStore(&irradiance_cache.cells[slot].life, life - 1u);
    let cell_state = irradiance_cache.cells[slot].state;
    irradiance_cache.cells[slot].state = CELL_READY;
    if (cell_state & CELL_SAMPLED) == 0u {
        return true;
    }
    // The average of the last `history` samples. The weight depends on nothing but the count:
    // a weight that grew where a sample stood out (a test of each cell's recent samples against
    // its average) made the average lean towards bright samples where they are rare, +15% in a
    // closed room lit by a point light. Changed light is known to the CPU, which caps the
    // history for every cell (`history_cap`).
    let history = min(irradiance_cache.cells[slot].history + 1.0, f32(max(world_cache_params.history_cap, 1u)));
    irradiance_cache.cells[slot].history = history;
    irradiance_cache.cells[slot].irradiance = mix(irradiance_cache.cells[slot].irradiance, irradiance_cache.cells[slot].sample, 1.0 / history);
    return true;
}

// 0 for ±x, 2 for ±y, 4 for ±z, +1 for the negative side: stable on flat, axis-aligned surfaces
// (a rounding of the normal would flicker between buckets on a floor).
fn normal_bucket(n: vec3<f32>) -> u32 {
    let a = abs(n);
    var axis = 2u;
    if a.x >= a.y && a.x >= a.z {
        axis = 0u;
    } else if a.y >= a.z {
        axis = 1u;
    }
    return axis * 2u + select(0u, 1u, n[axis] < 0.0);
}

// Octahedral encoding as snorm16 × 2, as the scene's vertex normals are (decoded by the scene's
// `decode_normal`).
fn encode_normal(n: vec3<f32>) -> u32 {
    let o = n.xy / (abs(n.x) + abs(n.y) + abs(n.z));
    let folded = (1.0 - abs(o.yx)) * select(vec2(-1.0), vec2(1.0), o >= vec2(0.0));
    return pack2x16snorm(select(o, folded, n.z < 0.0));
}

// The level of detail at `p`: cells of cell_size × 2^level, level = ⌊log2(1 + d / lod_distance)⌋.
fn cell_level(p: vec3<f32>) -> u32 {
    let d = length(p - view.world_position);
    let level = floor(log2(1.0 + d / max(world_cache_params.lod_distance, 1e-6)));
    return u32(clamp(level, 0.0, f32(MAX_LEVEL)));
}

// The irradiance cached for the surface at `hit` seen along `ray` (normal `n`, facing the ray),
// physical units; 0 where the cell is new (or the cache too full to hold it). Creates the cell
// where there is none and keeps it alive.
fn world_cache_irradiance(hit: RayHit, ray: Ray, n: vec3<f32>) -> vec3<f32> {
    let g = hit_geometric_normal(hit);
    let side = select(-1.0, 1.0, dot(g, n) >= 0.0);
    return world_cache_irradiance_at(hit_position(hit), n, side * normalize(g), hit.t * length(ray.direction));
}

// The irradiance cached for the surface at `p` (shading normal `n`, geometric normal `g` on the
// same side) reached by a ray of length `ray_length`. A ray shorter than the cell it lands in
// reads a cell no longer than itself (down to half the finest: FINE_LEVELS levels below
// it): light that only short rays see (between a lamp and the ceiling it hangs under, in a
// corner, on a thin wall's far side) stays in small cells that only short rays read, instead of
// entering the cell that the open surface beside it shares (solari's rule, taken finer).
fn world_cache_irradiance_at(p: vec3<f32>, n: vec3<f32>, g: vec3<f32>, ray_length: f32) -> vec3<f32> {
    // Levels from -FINE_LEVELS (cells of cell_size / 2) up.
    var level = i32(cell_level(p));
    if ray_length < world_cache_params.cell_size * exp2(f32(level)) {
        let finer = ceil(log2(world_cache_params.cell_size / max(ray_length, 1e-30)));
        level = -i32(clamp(finer, 0.0, f32(FINE_LEVELS)));
    }
    let size = world_cache_params.cell_size * exp2(f32(level));
    let cell = bitcast<vec3<u32>>(vec3<i32>(floor(p / size)));
    let tag = u32(level + i32(FINE_LEVELS)) * 8u + normal_bucket(n);
    let home = hash(cell.x ^ hash(cell.y ^ hash(cell.z ^ hash(tag))));
    // An independent hash of the same key: two keys that share a slot are told apart by it.
    let checksum = max(hash((cell.x * 73856093u) ^ (cell.y * 19349663u) ^ (cell.z * 83492791u) ^ hash(tag + 0x68bc21ebu)), 1u);
    let mask = world_cache_slots() - 1u;
    for (var i = 0u; i < PROBES; i += 1u) {
        let slot = (home + i) & mask;
        // Most lookups find their cell alive: read first, and write (claim a free slot, extend
        // the life) only where needed, as atomic writes cost far more than reads.
        var found = atomicLoad(&irradiance_cache.cells[slot].checksum);
        if found == 0u {
            let claimed = atomicCompareExchangeWeak(&irradiance_cache.cells[slot].checksum, 0u, checksum);
            if claimed.exchanged {
                // New: where its rays will start (its state stays 0 until the blend pass has
                // run after this write, so no update reads the origin half-written).
                irradiance_cache.cells[slot].origin = offset_ray_origin(p, g);
                irradiance_cache.cells[slot].normal = encode_normal(n);
                atomicMax(&irradiance_cache.cells[slot].life, world_cache_params.lifetime);
                return vec3(0.0);
            }
            found = claimed.old_value;
        }
        if found == checksum {
            if atomicLoad(&irradiance_cache.cells[slot].life) < world_cache_params.lifetime {
                atomicMax(&irradiance_cache.cells[slot].life, world_cache_params.lifetime);
            }
            return irradiance_cache.cells[slot].irradiance;
        }
    }
    return vec3(0.0);
}
