// Occlusion culling of exact spheres on the GPU: the test of
// engine::render::occlusion (read its module comment for why it is
// conservative), one thread per exact sphere of a culled pass, every culled
// pass of the frame in one dispatch (workgroup y: the pass).
//   cover: each sphere lowers, with an atomic, the key of the tiles inside
//          the two rectangles inscribed in its disk through the centre.
//   test:  each sphere whose bounding rectangle lies on tiles all nearer than
//          its threshold gets HIDDEN set in its instance slot, every other
//          its flag cleared; the vertex shaders collapse a hidden sphere's
//          polygon. Each pass's hidden spheres are counted in tiles[its view].
//   tally, offsets, pack: where the pass draws indirectly, each run's
//          unhidden slots copied, in order, to the front of the same range
//          of `packed`, and the run's instance count written into `draws`
//          (a stable compaction: per block of 256 a count, then each run's
//          blocks scanned, then each block's slots scattered).
// A tile holds the bitwise complement of the ordered key (see `ordered`) and
// keeps the greatest, so a cleared buffer (zeros) means "nothing covers it".
// Rust twin: engine::render::gpu_types::GpuCullView, built by
// engine::render::occlusion::CullView::gpu.

#import engine::object::{objects, sphere_of, HIDDEN}

struct CullView {
    clip_from_world: mat4x4<f32>,
    // xyz the eye; w 1 for a perspective pass, 0 for an orthographic one.
    eye: vec4<f32>,
    // A perspective pass's view axes (unit, xyz).
    right: vec4<f32>,
    up: vec4<f32>,
    forward: vec4<f32>,
    // (scale x, offset x, scale y, offset y): ndc = scale · tan + offset.
    tan_to_ndc: vec4<f32>,
    // NDC half-extent per world unit across the axis, at key 1.
    across_x: f32,
    across_y: f32,
    // Key units per world unit along the axis.
    key_per_unit: f32,
    // NDC depth: a + b / key (perspective) or the key (orthographic).
    depth_a: f32,
    depth_b: f32,
    // Shadow bias (an orthographic pass): constant, slope, the map's texels.
    bias_constant: f32,
    bias_slope: f32,
    bias_texels: u32,
    columns: u32,
    rows: u32,
    // Its grid's first tile in `tiles`.
    first_tile: u32,
    // Its exact spheres: count0 instances from first0, then count1 from first1.
    count: u32,
    first0: u32,
    count0: u32,
    first1: u32,
    count1: u32,
    // Its first block sum in `blocks` (pack).
    first_block: u32,
}

@group(0) @binding(0) var<storage, read> views: array<CullView>;
// The first MAX_PASSES words: each pass's hidden spheres, counted; then the
// passes' grids (CullView::first_tile).
@group(0) @binding(1) var<storage, read_write> tiles: array<atomic<u32>>;
@group(0) @binding(2) var<storage, read_write> instances: array<u32>;
// The unhidden slots of each run, packed to the front of its range.
@group(0) @binding(3) var<storage, read_write> packed: array<u32>;
// Per view, a count and then an offset per block of its runs.
@group(0) @binding(4) var<storage, read_write> blocks: array<u32>;
// Per view and run, an indirect draw's (vertex count, instance count,
// first vertex, first instance); the CPU writes it, `offsets` the count.
@group(0) @binding(5) var<storage, read_write> draws: array<u32>;

// Fractions of the disk through the centre counted as covered (Rust:
// LIT_DISK, SHADOW_DISK) and the cross's rectangles (OcclusionGrid::cover).
const LIT_DISK: f32 = 0.98;
const SHADOW_DISK: f32 = 0.9;
const WIDE: f32 = 0.851;
const NARROW: f32 = 0.526;

// A key as a u32 in the float's order (negative below positive).
fn ordered(key: f32) -> u32 {
    let bits = bitcast<u32>(key);
    return select(bits | 0x80000000u, ~bits, (bits & 0x80000000u) != 0u);
}

fn perspective(v: CullView) -> bool {
    return v.eye.w > 0.5;
}

fn depth_at(v: CullView, key: f32) -> f32 {
    return select(key, v.depth_a + v.depth_b / key, perspective(v));
}

// How far apart two keys near `key` must be for the depth buffer to hold them apart.
fn margin(v: CullView, key: f32, radius: f32) -> f32 {
    let slope = select(1.0, abs(v.depth_b / (key * key)), perspective(v));
    let step = 8.0 / 16777216.0 / max(slope, 1e-30);
    return max(step, 1e-5 * abs(key)) + 1e-6 + 1e-3 * radius * v.key_per_unit;
}

fn grid(v: CullView) -> vec2<f32> {
    return vec2<f32>(f32(v.columns), f32(v.rows));
}

fn tile_at(v: CullView, ndc: vec2<f32>) -> vec2<f32> {
    return (ndc + 1.0) * 0.5 * grid(v);
}

fn tiles_across(v: CullView, length: f32, scale: f32) -> vec2<f32> {
    return vec2<f32>(v.across_x, v.across_y) * (length / scale) * 0.5 * grid(v);
}

// What the grid needs of one sphere.
struct Footprint {
    // Whether it takes part (in front of the eye, on the grid, finite).
    valid: bool,
    // The rectangle of tiles its silhouette may touch: centre, half-sizes.
    touched_centre: vec2<f32>,
    touched_radii: vec2<f32>,
    threshold: u32,
    // The ellipse of tiles it surely covers, when `covers`, and their key.
    covers: bool,
    cover_centre: vec2<f32>,
    cover_radii: vec2<f32>,
    cover_key: u32,
}

// The NDC rectangle (lo, hi) of a perspective silhouette, per axis from the
// two planes through the eye tangent to the sphere; `ok` false when the eye
// is inside it or a tangent plane is behind.
struct Bounds {
    ok: bool,
    lo: vec2<f32>,
    hi: vec2<f32>,
}

fn perspective_bounds(v: CullView, centre: vec3<f32>, radius: f32) -> Bounds {
    let d = centre - v.eye.xyz;
    let z = dot(d, v.forward.xyz);
    let r = radius * 1.001;
    let xs = vec2<f32>(dot(d, v.right.xyz), dot(d, v.up.xyz));
    let scales = vec2<f32>(v.tan_to_ndc.x, v.tan_to_ndc.z);
    let offsets = vec2<f32>(v.tan_to_ndc.y, v.tan_to_ndc.w);
    var out: Bounds;
    out.ok = true;
    for (var axis = 0u; axis < 2u; axis++) {
        let x = xs[axis];
        let l2 = x * x + z * z - r * r;
        if !(l2 > 0.0) {
            out.ok = false;
            return out;
        }
        let l = sqrt(l2);
        let top = z * l - x * r;
        let bottom = z * l + x * r;
        if !(top > 0.0) || !(bottom > 0.0) {
            out.ok = false;
            return out;
        }
        out.hi[axis] = scales[axis] * (x * l + r * z) / top + offsets[axis];
        out.lo[axis] = scales[axis] * (x * l - r * z) / bottom + offsets[axis];
    }
    return out;
}

fn footprint(v: CullView, centre: vec3<f32>, radius: f32) -> Footprint {
    var f: Footprint;
    f.valid = false;
    f.covers = false;
    let clip = v.clip_from_world * vec4<f32>(centre, 1.0);
    let persp = perspective(v);
    let key = select(clip.z, clip.w, persp);
    let near = key - radius * v.key_per_unit;
    let scale = select(1.0, clip.w, persp);
    if !(radius > 0.0) || !(near > 0.0) || !(scale > 0.0) || !(depth_at(v, near) >= 1e-6) {
        return f;
    }
    let centre_ndc = clip.xy / scale;
    if persp {
        let b = perspective_bounds(v, centre, radius);
        if !b.ok {
            return f;
        }
        let lo = tile_at(v, b.lo);
        let hi = tile_at(v, b.hi);
        f.touched_centre = (lo + hi) * 0.5;
        f.touched_radii = (hi - lo) * 0.5 + 1e-3;
    } else {
        f.touched_centre = tile_at(v, centre_ndc);
        f.touched_radii = tiles_across(v, radius * 1.001, 1.0) + 1e-3;
    }
    let lo = f.touched_centre - f.touched_radii;
    let hi = f.touched_centre + f.touched_radii;
    if !(hi.x > 0.0 && hi.y > 0.0 && lo.x < f32(v.columns) && lo.y < f32(v.rows)) {
        return f;
    }
    f.valid = true;
    f.threshold = ordered(near - margin(v, near, radius));
    // The disk it surely covers, and the key no written depth there exceeds.
    var disk = LIT_DISK * radius;
    var cover_key = key;
    if !persp {
        let texel = 2.0 / (f32(v.bias_texels) * min(v.across_x, v.across_y));
        let rho = min(SHADOW_DISK * radius, 0.98 * radius - 2.0 * texel);
        let reach = rho + 2.0 * texel;
        if !(rho > 0.0) {
            return f;
        }
        let front = sqrt(radius * radius - rho * rho);
        let slope = reach / sqrt(radius * radius - reach * reach) * texel * v.key_per_unit;
        let bias_key = v.bias_constant / 8388608.0 + v.bias_slope * slope;
        disk = rho;
        cover_key = key - front * v.key_per_unit + bias_key;
    }
    if !(depth_at(v, cover_key) <= 1.0 - 1e-6) {
        return f;
    }
    f.covers = true;
    f.cover_centre = tile_at(v, centre_ndc);
    f.cover_radii = tiles_across(v, disk, scale) - 1e-3;
    f.cover_key = ordered(cover_key);
    return f;
}

// Integer tile bounds, saturated to the grid.
fn clamped(x: f32, most: u32) -> u32 {
    return u32(clamp(x, 0.0, f32(most)));
}

// The instance index of a pass's `i`-th exact sphere.
fn instance_of(v: CullView, i: u32) -> u32 {
    return select(v.first1 + (i - v.count0), v.first0 + i, i < v.count0);
}

// Threads per workgroup (Rust: gpu_occlusion::WORKGROUP_SIZE). A pass with
// more spheres than the dispatch's threads loops over them with that stride.
const WORKGROUP_SIZE: u32 = 64u;

@compute @workgroup_size(64, 1, 1)
fn cover(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let v = views[id.y];
    for (var i = id.x; i < v.count; i += groups.x * WORKGROUP_SIZE) {
        cover_one(v, i);
    }
}

fn cover_one(v: CullView, i: u32) {
    let slot = instances[instance_of(v, i)] & ~HIDDEN;
    let sphere = sphere_of(objects[slot]);
    let f = footprint(v, sphere.xyz, sphere.w);
    if !f.valid || !f.covers {
        return;
    }
    let stored = ~f.cover_key;
    for (var k = 0u; k < 2u; k++) {
        let half = f.cover_radii * select(vec2<f32>(NARROW, WIDE), vec2<f32>(WIDE, NARROW), k == 0u);
        let lo = ceil(f.cover_centre - half);
        let hi = floor(f.cover_centre + half);
        let x0 = clamped(lo.x, v.columns);
        let x1 = clamped(hi.x, v.columns);
        let y0 = clamped(lo.y, v.rows);
        let y1 = clamped(hi.y, v.rows);
        for (var y = y0; y < y1; y++) {
            let row = v.first_tile + y * v.columns;
            for (var x = x0; x < x1; x++) {
                atomicMax(&tiles[row + x], stored);
            }
        }
    }
}

@compute @workgroup_size(64, 1, 1)
fn test(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let v = views[id.y];
    for (var i = id.x; i < v.count; i += groups.x * WORKGROUP_SIZE) {
        test_one(v, id.y, i);
    }
}

fn test_one(v: CullView, view_index: u32, i: u32) {
    let at = instance_of(v, i);
    let slot = instances[at] & ~HIDDEN;
    let sphere = sphere_of(objects[slot]);
    let f = footprint(v, sphere.xyz, sphere.w);
    var hide = f.valid;
    if hide {
        let x0 = clamped(floor(f.touched_centre.x - f.touched_radii.x), v.columns);
        let x1 = clamped(ceil(f.touched_centre.x + f.touched_radii.x), v.columns);
        let y0 = clamped(floor(f.touched_centre.y - f.touched_radii.y), v.rows);
        let y1 = clamped(ceil(f.touched_centre.y + f.touched_radii.y), v.rows);
        hide = x0 < x1 && y0 < y1;
        // Hidden when every tile's key is below the threshold: its stored
        // complement above the threshold's.
        let floor_stored = ~f.threshold;
        for (var y = y0; y < y1 && hide; y++) {
            let row = v.first_tile + y * v.columns;
            for (var x = x0; x < x1; x++) {
                if atomicLoad(&tiles[row + x]) <= floor_stored {
                    hide = false;
                    break;
                }
            }
        }
    }
    instances[at] = select(slot, slot | HIDDEN, hide);
    if hide {
        atomicAdd(&tiles[view_index], 1u);
    }
}

// Slots per block of the compaction (Rust: gpu_occlusion::PACK_BLOCK).
const PACK_BLOCK: u32 = 256u;

var<workgroup> shown: atomic<u32>;
var<workgroup> sums: array<u32, 256>;

fn blocks_of(count: u32) -> u32 {
    return (count + PACK_BLOCK - 1u) / PACK_BLOCK;
}

// Block b of a view (run 0's blocks, then run 1's): its run, and the index
// in the run of its thread t's slot.
struct BlockSlot {
    run: u32,
    index: u32,
    // Whether that slot exists and is not hidden.
    shown: bool,
    slot: u32,
}

fn block_slot(v: CullView, b: u32, t: u32) -> BlockSlot {
    let blocks0 = blocks_of(v.count0);
    var out: BlockSlot;
    out.run = select(1u, 0u, b < blocks0);
    let first_block = select(blocks0, 0u, out.run == 0u);
    out.index = (b - first_block) * PACK_BLOCK + t;
    let count = select(v.count1, v.count0, out.run == 0u);
    let first = select(v.first1, v.first0, out.run == 0u);
    out.shown = false;
    if b < blocks0 + blocks_of(v.count1) && out.index < count {
        out.slot = instances[first + out.index];
        out.shown = (out.slot & HIDDEN) == 0u;
    }
    return out;
}

// Workgroup (block, view): the block's unhidden slots, counted.
@compute @workgroup_size(256, 1, 1)
fn tally(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let v = views[group.y];
    let s = block_slot(v, group.x, t);
    if t == 0u {
        atomicStore(&shown, 0u);
    }
    workgroupBarrier();
    if s.shown {
        atomicAdd(&shown, 1u);
    }
    workgroupBarrier();
    if t == 0u && group.x < blocks_of(v.count0) + blocks_of(v.count1) {
        blocks[v.first_block + group.x] = atomicLoad(&shown);
    }
}

// Inclusive prefix sums of `sums` across the workgroup, in place.
fn scan_sums(t: u32) {
    for (var step = 1u; step < PACK_BLOCK; step <<= 1u) {
        var add = 0u;
        if t >= step {
            add = sums[t - step];
        }
        workgroupBarrier();
        sums[t] += add;
        workgroupBarrier();
    }
}

// Workgroup (0, view): each run's block counts turned into the offsets of
// the blocks in the run, and the run's unhidden slots into its draw.
@compute @workgroup_size(256, 1, 1)
fn offsets(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let v = views[group.y];
    let blocks0 = blocks_of(v.count0);
    for (var run = 0u; run < 2u; run++) {
        let start = v.first_block + select(blocks0, 0u, run == 0u);
        let n = blocks_of(select(v.count1, v.count0, run == 0u));
        // Thread t sums its own stretch of `per` blocks.
        let per = (n + PACK_BLOCK - 1u) / PACK_BLOCK;
        let lo = min(t * per, n);
        let hi = min(lo + per, n);
        var own = 0u;
        for (var b = lo; b < hi; b++) {
            own += blocks[start + b];
        }
        sums[t] = own;
        workgroupBarrier();
        scan_sums(t);
        var offset = sums[t] - own;
        for (var b = lo; b < hi; b++) {
            let count = blocks[start + b];
            blocks[start + b] = offset;
            offset += count;
        }
        if t == PACK_BLOCK - 1u {
            draws[(group.y * 2u + run) * 4u + 1u] = sums[t];
        }
        workgroupBarrier();
    }
}

// Workgroup (block, view): the block's unhidden slots written, in order,
// after the slots of the run's earlier blocks.
@compute @workgroup_size(256, 1, 1)
fn pack(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let v = views[group.y];
    let s = block_slot(v, group.x, t);
    sums[t] = u32(s.shown);
    workgroupBarrier();
    scan_sums(t);
    if s.shown {
        let first = select(v.first1, v.first0, s.run == 0u);
        packed[first + blocks[v.first_block + group.x] + sums[t] - 1u] = s.slot;
    }
}
