// The world-space irradiance cache (src/gi/world_cache/mod.rs): a hash grid of cells, each the
// irradiance a small patch of surface gets from everything the hit shading does not sample
// itself (the sky, emitters, and light bounced any number of times), in physical units. Far-ray
// hits read it (`world_cache_irradiance`), which creates the cell where there is none and stamps
// it with the frame. Each frame builds a list of the live cells: those looked up in the frame,
// and those of last frame's list that have not expired (the blend pass carries them over). The
// next frame's update pass gathers rays for a budget of that list's cells and its blend pass
// folds them in (`shaders/gi/world_cache/update.wgsl`, through the functions here: naga_oil
// gives a shader that names an imported global holding atomics a second copy of it, whose
// binding then collides). No pass visits every slot: the work follows the live cells, not the
// cache's size. Passes that use it bind it at @group(2) @binding(4) and its parameters at
// @binding(5).
//
// A cell's key is its position quantised by a cell size that doubles with the distance from the
// camera (level of detail; short rays read finer cells), the level, and the dominant axis of the
// surface's normal (the two sides of a wall are different cells). Slots are found by open
// addressing: PROBES slots from the key's hash, each holding a 32-bit checksum of the key (0:
// never used). A cell not looked up for `lifetime` frames is expired: it leaves the list, and its
// slot goes to the next key that probes it and finds no cell of its own.
#define_import_path bevy_traced_gi::world_cache

#import bevy_traced_gi::common::{view, hash}
#import bevy_traced_gi::scene::{offset_ray_origin, encode_normal, decode_normal}
#import bevy_traced_gi::hit_shading::HitSurface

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
    // The cache's frame count: its parity picks the list of live cells that this frame builds
    // (the other is last frame's, which this frame updates), and lookups stamp it.
    frame: u32,
    // Where in last frame's list this frame's updates start: the budget goes round the list.
    first_update: u32,
}

// One slot, 64 bytes (src/settings.rs: WorldCacheSettings::BYTES_PER_SLOT). Row k of the buffer
// also holds entry k of the two lists of live cells (`live_even`, `live_odd`), which belong to
// no cell: a list holds at most one entry per slot.
struct WorldCacheCell {
    // Checksum of the key; 0 when the slot was never used.
    checksum: atomic<u32>,
    // The last frame that looked the cell up, plus one (0: never).
    last_seen: atomic<u32>,
    // The last frame whose list of live cells holds the slot, plus one (an entry each).
    listed: atomic<u32>,
    // The normal the cell's rays are cosine-distributed about (octahedral snorm16 × 2).
    normal: u32,
    // Where the cell's rays start: the point whose lookup created it, moved off its surface.
    origin: vec3<f32>,
    // Samples in the average (up to the history cap).
    history: f32,
    // The cached irradiance (physical units, as Bevy's lights are before exposure).
    irradiance: vec3<f32>,
    // Entry k of the list of live cells that even frames build.
    live_even: u32,
    // This frame's sample, from the update pass to the blend pass (negative: rejected).
    sample: vec3<f32>,
    // Entry k of the list odd frames build.
    live_odd: u32,
}

struct WorldCache {
    // Lengths of the two lists of live cells (even and odd frames). The CPU zeroes the one a
    // frame builds before the frame (src/gi/world_cache/mod.rs: prepare_world_caches).
    live: array<atomic<u32>, 2>,
    _pad0: u32,
    _pad1: u32,
    cells: array<WorldCacheCell>,
}

// No slot.
const NO_SLOT: u32 = 0xffffffffu;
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

// The list of live cells this frame builds: 0 (even frames) or 1 (odd); last frame's is the
// other, which this frame updates.
fn this_frame_list() -> u32 {
    return world_cache_params.frame & 1u;
}

// Cells in last frame's list of live cells.
fn live_cells_last_frame() -> u32 {
    return min(atomicLoad(&irradiance_cache.live[this_frame_list() ^ 1u]), world_cache_slots());
}

// Entry `entry` of last frame's list.
fn live_cell_last_frame(entry: u32) -> u32 {
    if this_frame_list() == 0u {
        return irradiance_cache.cells[entry].live_odd;
    }
    return irradiance_cache.cells[entry].live_even;
}

// The cell the update pass's thread `thread` updates this frame, or NO_SLOT: up to the budget,
// the entries of last frame's list from `first_update` on, round the list. The blend pass's
// thread of the same index blends the same cell.
fn cell_to_update(thread: u32) -> u32 {
    let count = live_cells_last_frame();
    if thread >= min(count, world_cache_params.updates_per_frame) {
        return NO_SLOT;
    }
    return live_cell_last_frame((world_cache_params.first_update % count + thread) % count);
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
// comparison: such a sample (or a negative one) is left as -1, which the blend skips.
fn store_cell_sample(slot: u32, irradiance: vec3<f32>) {
    let valid = all(irradiance >= vec3(0.0));
    irradiance_cache.cells[slot].sample = select(vec3(-1.0), min(irradiance, vec3(MAX_IRRADIANCE)), valid);
}

// The blend pass's work on the cell the update's thread of the same index sampled: folds the
// sample into the cell's average.
fn blend_cell(slot: u32) {
    if irradiance_cache.cells[slot].sample.x < 0.0 {
        return;
    }
    // The average of the last `history` samples. The weight depends on nothing but the count:
    // a weight that grew where a sample stood out (a test of each cell's recent samples against
    // its average) made the average lean towards bright samples where they are rare, +15% in a
    // closed room lit by a point light. Changed light is known to the CPU, which caps the
    // history for every cell (`history_cap`).
    let history = min(irradiance_cache.cells[slot].history + 1.0, f32(max(world_cache_params.history_cap, 1u)));
    irradiance_cache.cells[slot].history = history;
    irradiance_cache.cells[slot].irradiance = mix(irradiance_cache.cells[slot].irradiance, irradiance_cache.cells[slot].sample, 1.0 / history);
}

// This frame's stamp: the frame plus one, as 0 stands for never.
fn frame_stamp() -> u32 {
    return world_cache_params.frame + 1u;
}

// Adds the slot to this frame's list of live cells, once.
fn list_cell(slot: u32) {
    let stamp = frame_stamp();
    if atomicLoad(&irradiance_cache.cells[slot].listed) == stamp || atomicExchange(&irradiance_cache.cells[slot].listed, stamp) == stamp {
        return;
    }
    let list = this_frame_list();
    let entry = atomicAdd(&irradiance_cache.live[list], 1u);
    if entry >= world_cache_slots() {
        return;
    }
    if list == 0u {
        irradiance_cache.cells[entry].live_even = slot;
    } else {
        irradiance_cache.cells[entry].live_odd = slot;
    }
}

// Stamps the cell with this frame (its life starts over) and lists it. The stamp is read first:
// most lookups find it set, and atomic writes cost far more than reads.
fn touch_cell(slot: u32) {
    let stamp = frame_stamp();
    if atomicLoad(&irradiance_cache.cells[slot].last_seen) == stamp {
        return;
    }
    atomicStore(&irradiance_cache.cells[slot].last_seen, stamp);
    list_cell(slot);
}

// The blend pass's thread `thread` of `threads` carries the entries `thread`, `thread + threads`…
// of last frame's list over to this frame's, but for the cells that expire by the next frame:
// a slot that a lookup may take over (and rewrite) is then in no list that a frame updates.
fn carry_live_cells(thread: u32, threads: u32) {
    let count = live_cells_last_frame();
    for (var entry = thread; entry < count; entry += threads) {
        let slot = live_cell_last_frame(entry);
        if !expired(atomicLoad(&irradiance_cache.cells[slot].last_seen), 1u) {
            list_cell(slot);
        }
    }
}

// Whether a cell last looked up at stamp `seen` has gone more than its lifetime without a lookup
// `frames_ahead` frames from now (then its slot may be taken over).
fn expired(seen: u32, frames_ahead: u32) -> bool {
    let since = frame_stamp() + frames_ahead - seen;
    return since > max(world_cache_params.lifetime, 1u);
}

// Takes the slot whose stamp was `seen` (0: never used; or expired) for this frame's lookup:
// the stamp is exchanged first, so of the lookups that saw the slot free one wins, and no other
// takes it again this frame.
fn claim_slot(slot: u32, seen: u32) -> bool {
    return atomicCompareExchangeWeak(&irradiance_cache.cells[slot].last_seen, seen, frame_stamp()).exchanged;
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

// The level of detail at `p`: cells of cell_size × 2^level, level = ⌊log2(1 + d / lod_distance)⌋.
fn cell_level(p: vec3<f32>) -> u32 {
    let d = length(p - view.world_position);
    let level = floor(log2(1.0 + d / max(world_cache_params.lod_distance, 1e-6)));
    return u32(clamp(level, 0.0, f32(MAX_LEVEL)));
}

// The irradiance cached for a ray's hit `surface`, reached by a ray of length `ray_length`,
// physical units; 0 where the cell is new (or the cache too full to hold it). Creates the cell
// where there is none and keeps it alive.
fn world_cache_irradiance(surface: HitSurface, ray_length: f32) -> vec3<f32> {
    // The geometric normal on the shading normal's side: the side the cell's rays leave from.
    let side = select(-1.0, 1.0, dot(surface.geometric_normal, surface.normal) >= 0.0);
    return world_cache_irradiance_at(surface.position, surface.normal, side * surface.geometric_normal, ray_length);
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
    // The key's cell, if any, is among its probes before the first never-used slot (slots are
    // never emptied, only taken over). Most lookups find it at the first probe; the others note
    // the first slot they could take (never used, or expired) and claim it after the search, so
    // a key never gets a second cell while its first still lives further on.
    var free = NO_SLOT;
    var free_seen = 0u;
    for (var i = 0u; i < PROBES; i += 1u) {
        let slot = (home + i) & mask;
        let found = atomicLoad(&irradiance_cache.cells[slot].checksum);
        if found == checksum {
            // (Back after its lifetime or not, the cell keeps its average: light changes cut
            // every cell's history.)
            touch_cell(slot);
            return irradiance_cache.cells[slot].irradiance;
        }
        if found == 0u {
            // Never used, unless another lookup is taking it now (it stamps the slot first).
            if free == NO_SLOT && atomicLoad(&irradiance_cache.cells[slot].last_seen) == 0u {
                free = slot;
                free_seen = 0u;
            }
            break;
        }
        if free == NO_SLOT {
            let seen = atomicLoad(&irradiance_cache.cells[slot].last_seen);
            if expired(seen, 0u) {
                free = slot;
                free_seen = seen;
            }
        }
    }
    if free == NO_SLOT || !claim_slot(free, free_seen) {
        // The cache is full here, or another lookup took the slot first: this lookup reads no
        // cache (the next frame's finds the cell, or a slot).
        return vec3(0.0);
    }
    // New: the key, then where its rays will start. No pass updates the cell before the next
    // frame (it is in no list a frame updates until this frame's), when these writes are done.
    atomicStore(&irradiance_cache.cells[free].checksum, checksum);
    irradiance_cache.cells[free].origin = offset_ray_origin(p, g);
    irradiance_cache.cells[free].normal = encode_normal(n);
    irradiance_cache.cells[free].history = 0.0;
    irradiance_cache.cells[free].irradiance = vec3(0.0);
    list_cell(free);
    return vec3(0.0);
}
