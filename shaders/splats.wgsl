// Splats: the lit pass's exact spheres rasterised and shaded in compute,
// then merged into the multisampled target by one triangle.
//   splat_count: a thread per exact sphere of a job (a lit run of
//          instances; the dispatch's y is the job) counts the TILE × TILE
//          tiles of the sphere's bounding rectangle, summed over spheres.
//   splat_plan: the same threads split each sphere's tiles into chunks of
//          TILES_PER_CHUNK tiles, or more where the tiles in all would not
//          fit the pool: the sphere's own entry holds chunk 0, the pool the
//          others. So a sphere that fills the view is walked by thousands
//          of workgroups, not by one.
//   splat_args: the walks' indirect dispatch, one workgroup per entry.
//   splat_walk, IDS_PASS off: a workgroup per entry, its threads over the
//          pixels of its chunk's tiles; each MSAA sample whose own ray hits
//          the sphere keeps the nearest depth with an atomic on the depth's
//          complement (cleared: nothing). A sphere that covers a whole
//          screen tile keeps its farthest depth for the tile: a sphere
//          wholly behind that skips the tile, rays and all.
//   splat_walk, IDS_PASS on: the same walk again; a sample whose kept
//          depth is its own (to two units in the last place) takes the
//          sphere's id.
//   splat_shade: a thread per pixel shades each sphere its samples hold
//          once, at the pixel centre's hit (or the first such sample's,
//          where the centre's ray misses), as fs_lit_sphere does, and keeps
//          the mean colour over the held samples, their mask and the nearest
//          depth.
//   vs_splat_merge / fs_splat_merge: a triangle over the target, first in
//          the lit pass, writes each pixel's colour to its held samples (the
//          sample mask), at its depth: through the depth test after the
//          pass's clear, or untested where it covers (MergeStart::Cover).
//          The resolve then averages exactly what per-sphere fragments
//          would have left in the samples.
//   vs_splat_background / fs_splat_background: where the merge covers, a
//          second triangle writes the clear colour (the blend constant) and
//          the far depth to the samples no sphere holds. The two stand in
//          for the pass's clear, writing each sample once.
// Every sample casts its own ray: its coverage and its depth are its own.
// Rust twins: engine::render::gpu_types::GpuSplatJob, GpuSplatView.

#import engine::object::{objects, object_factors, sphere_of, HIDDEN}
#import engine::lights::view
#import engine::shading::shade_surface
#import engine::sphere::{perspective_bound_point, ray_sphere, sample_offset}

override NOISE_KIND: u32 = 0u;
override SHADOW_FILTER: u32 = 1u;
override SAMPLES: u32 = 1u;
// The walk's pass: false keeps each sample's nearest depth, true the id of
// the sphere whose depth it kept.
override IDS_PASS: bool = false;

struct SplatJob {
    // Its instances: count from first.
    first: u32,
    count: u32,
    // 1: the ripple variant.
    ripple: u32,
    // Its first sphere's own entry: the spheres of the jobs before it.
    base: u32,
}

struct SplatView {
    // The (unnormalised) direction of the ray through the target's top-left
    // corner, and its change per pixel rightwards and downwards.
    corner: vec4<f32>,
    step_x: vec4<f32>,
    step_y: vec4<f32>,
    // The target in pixels.
    width: u32,
    height: u32,
    // The jobs' spheres (their own entries come first), and the entries of
    // the pool after them.
    spheres: u32,
    pool: u32,
}

@group(2) @binding(0) var<storage, read> jobs: array<SplatJob>;
@group(2) @binding(1) var<uniform> splat_view: SplatView;
@group(2) @binding(2) var<storage, read> instances: array<u32>;
// Per sample, (y · width + x) · SAMPLES + s: the complement of the nearest
// depth's bits, and the id of the sphere there ((slot + 1) | ripple << 31).
@group(2) @binding(3) var<storage, read_write> depths: array<atomic<u32>>;
@group(2) @binding(4) var<storage, read_write> ids: array<atomic<u32>>;
// Per pixel p, two entries: at 2p the colour's and the depth's bits, at
// 2p + 1 the sample mask (0: no sphere).
@group(2) @binding(5) var<storage, read_write> shaded: array<vec4<u32>>;
@group(2) @binding(6) var<storage, read> merged: array<vec4<u32>>;
// Per entry: (the sphere's index in `instances`, its job, its chunk, its
// sphere's chunks; 0 chunks: nothing to walk).
@group(2) @binding(7) var<storage, read_write> entries: array<vec4<u32>>;
// Per screen tile (row-major, TILE × TILE pixels): the complement of the
// farthest depth of the nearest sphere that covers every sample of the tile
// (0: none yet). A sphere wholly behind it is hidden in the whole tile.
@group(2) @binding(8) var<storage, read_write> tile_far: array<atomic<u32>>;
// [0]: the pool's entries taken; [1]: the spheres' tiles in all; [4..7]:
// the walks' indirect dispatch. In
// its own group, bound for the plan and its dispatch only: the walks read
// it as their indirect dispatch.
@group(3) @binding(0) var<storage, read_write> plan: array<atomic<u32>>;

// Threads per workgroup of the plan and the walks (Rust: lit_splats::WORKGROUP_SIZE).
const WORKGROUP_SIZE: u32 = 64u;
// A tile's side in pixels: a walk's 64 threads take 4 rows of it each.
const TILE: u32 = 16u;
// Tiles a chunk takes at least: 8 took the crowd of 10 000's walks from
// 1.31 to 1.15 ms on the H100 against 2 (fewer, longer workgroups).
const TILES_PER_CHUNK: u32 = 8u;
// Workgroups along x of the walks' dispatch (Rust: lit_splats::WALK_GROUPS_X).
const WALK_GROUPS_X: u32 = 32768u;
// Kept depths this many units in the last place from a sample's own are its
// own: the two walks may round the same depth apart.
const SAME_DEPTH_ULPS: u32 = 2u;
// A tile's occluder this many units in the last place nearer than a
// sphere's nearest point hides the sphere there (against rounding).
const HIDDEN_ULPS: u32 = 8u;
const RIPPLE_BIT: u32 = 0x80000000u;

// The unit ray direction through the point `p` (pixels, y down) of the target.
fn ray_dir(p: vec2<f32>) -> vec3<f32> {
    return normalize(splat_view.corner.xyz + splat_view.step_x.xyz * p.x + splat_view.step_y.xyz * p.y);
}

fn depth_of(hit: vec3<f32>) -> f32 {
    let clip = view.clip_from_world * vec4<f32>(hit, 1.0);
    return clip.z / clip.w;
}

// The pixels (x0, y0, x1, y1, inclusive) any of whose samples may see the
// sphere: the projection of the square that bounds the tangent-plane circle
// of perspective_bound_point. Empty (x1 < x0) when it is not in front.
fn pixel_rect(sphere: vec4<f32>) -> vec4<i32> {
    let size = vec2<f32>(f32(splat_view.width), f32(splat_view.height));
    var lo = vec2<f32>(1e30);
    var hi = vec2<f32>(-1e30);
    for (var c = 0u; c < 4u; c++) {
        let corner = vec2<f32>(select(-1.0001, 1.0001, (c & 1u) != 0u), select(-1.0001, 1.0001, (c & 2u) != 0u));
        let clip = view.clip_from_world * vec4<f32>(perspective_bound_point(view.eye.xyz, sphere.xyz, sphere.w, corner), 1.0);
        if !(clip.w > 0.0) {
            return vec4<i32>(0, 0, -1, -1);
        }
        let ndc = clip.xy / clip.w;
        let p = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5) * size;
        lo = min(lo, p);
        hi = max(hi, p);
    }
    let a = clamp(floor(lo), vec2<f32>(0.0), size);
    let b = clamp(floor(hi), vec2<f32>(-1.0), size - 1.0);
    return vec4<i32>(vec2<i32>(a), vec2<i32>(b));
}

// The depth sample `s` of pixel `pixel` sees on the sphere, or -1 when its
// own ray misses. Every sample casts its own ray, so two spheres that cut
// into each other meet where each sample sees the nearer (a fragment's one
// depth a pixel moves that curve by up to a pixel).
fn sample_depth(sphere: vec4<f32>, pixel: vec2<f32>, s: u32) -> f32 {
    let dir = ray_dir(pixel + 0.5 + sample_offset(SAMPLES, s));
    let t = ray_sphere(view.eye.xyz, dir, sphere.xyz, sphere.w);
    if t <= 0.0 {
        return -1.0;
    }
    return depth_of(view.eye.xyz + dir * t);
}

// The screen's TILE × TILE tiles that the rectangle touches: across, and in
// all (the first is the one holding the rectangle's top-left pixel).
fn tile_grid(rect: vec4<i32>) -> vec2<u32> {
    let across = u32(rect.z) / TILE - u32(rect.x) / TILE + 1u;
    let down = u32(rect.w) / TILE - u32(rect.y) / TILE + 1u;
    return vec2<u32>(across, across * down);
}

// Whether every sample of the screen tile at `origin` (pixels) sees the
// sphere: the tile's corners (clamped to the target) see it, and its
// silhouette, an ellipse, is convex.
fn covers_tile(sphere: vec4<f32>, origin: vec2<u32>) -> bool {
    let far = min(origin + TILE, vec2<u32>(splat_view.width, splat_view.height));
    let lo = vec2<f32>(origin);
    let hi = vec2<f32>(far);
    for (var c = 0u; c < 4u; c++) {
        let p = vec2<f32>(select(lo.x, hi.x, (c & 1u) != 0u), select(lo.y, hi.y, (c & 2u) != 0u));
        if ray_sphere(view.eye.xyz, ray_dir(p), sphere.xyz, sphere.w) <= 0.0 {
            return false;
        }
    }
    return true;
}

// Sphere i of `job`'s tiles: 0 when hidden, degenerate or out of view.
fn sphere_tiles(job: SplatJob, i: u32) -> u32 {
    let slot = instances[job.first + i];
    if (slot & HIDDEN) != 0u {
        return 0u;
    }
    let sphere = sphere_of(objects[slot]);
    if !(sphere.w > 0.0) {
        return 0u;
    }
    let rect = pixel_rect(sphere);
    if rect.z < rect.x || rect.w < rect.y {
        return 0u;
    }
    return tile_grid(rect).y;
}

var<workgroup> group_sum: atomic<u32>;
var<workgroup> group_base: u32;

// Every sphere's tiles, summed into plan[1] (a workgroup's sum at a time).
@compute @workgroup_size(64, 1, 1)
fn splat_count(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let job = jobs[group.y];
    let stride = groups.x * WORKGROUP_SIZE;
    for (var start = group.x * WORKGROUP_SIZE; start < job.count; start += stride) {
        if t == 0u {
            atomicStore(&group_sum, 0u);
        }
        workgroupBarrier();
        let i = start + t;
        if i < job.count {
            atomicAdd(&group_sum, sphere_tiles(job, i));
        }
        workgroupBarrier();
        if t == 0u {
            atomicAdd(&plan[1], atomicLoad(&group_sum));
        }
    }
}

// Each sphere's chunks: its tiles over the chunk size, which grows past
// TILES_PER_CHUNK when the view's tiles in all would not fit the pool, so
// they always fit. Its own entry takes chunk 0, the pool the others (a
// workgroup's at a time).
@compute @workgroup_size(64, 1, 1)
fn splat_plan(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let job = jobs[group.y];
    let all_tiles = atomicLoad(&plan[1]);
    let chunk = max(TILES_PER_CHUNK, (all_tiles + splat_view.pool - 1u) / max(splat_view.pool, 1u));
    let stride = groups.x * WORKGROUP_SIZE;
    for (var start = group.x * WORKGROUP_SIZE; start < job.count; start += stride) {
        if t == 0u {
            atomicStore(&group_sum, 0u);
        }
        workgroupBarrier();
        let i = start + t;
        var tiles = 0u;
        if i < job.count {
            tiles = sphere_tiles(job, i);
        }
        let extra = select(0u, (tiles + chunk - 1u) / chunk - 1u, tiles > 0u);
        let local = atomicAdd(&group_sum, extra);
        workgroupBarrier();
        if t == 0u {
            group_base = atomicAdd(&plan[0], atomicLoad(&group_sum));
        }
        let base = workgroupUniformLoad(&group_base);
        if i < job.count {
            // The own entries follow the pool's.
            let own = splat_view.pool + job.base + i;
            if tiles == 0u {
                entries[own] = vec4<u32>(0u);
            } else {
                let first = base + local;
                // The pool holds every chunk by construction; should rounding
                // ever overrun it, the sphere takes fewer, larger chunks.
                let got = min(extra, splat_view.pool - min(first, splat_view.pool));
                let chunks = 1u + got;
                entries[own] = vec4<u32>(job.first + i, group.y, 0u, chunks);
                for (var c = 1u; c < chunks; c++) {
                    entries[first + c - 1u] = vec4<u32>(job.first + i, group.y, c, chunks);
                }
            }
        }
        workgroupBarrier();
    }
}

// The walks take the pool's entries first (those of the large spheres),
// then each sphere's own.
@compute @workgroup_size(1, 1, 1)
fn splat_args() {
    let taken = min(atomicLoad(&plan[0]), splat_view.pool);
    entries[splat_view.pool + splat_view.spheres] = vec4<u32>(taken, 0u, 0u, 0u);
    let total = taken + splat_view.spheres;
    atomicStore(&plan[4], min(total, WALK_GROUPS_X));
    atomicStore(&plan[5], (total + WALK_GROUPS_X - 1u) / WALK_GROUPS_X);
    atomicStore(&plan[6], 1u);
}

// Walks entry `e`'s chunk: each of its tiles' pixels' samples, thread t
// taking 4 rows of a tile. The depth pass keeps the nearest depth, the ids
// pass the id of the sphere whose depth was kept.
fn walk(e: u32, t: u32, ids_pass: bool) {
    // The pool's entries taken, then the own ones; the dispatch rounds up.
    let taken = entries[splat_view.pool + splat_view.spheres].x;
    if e >= taken + splat_view.spheres {
        return;
    }
    let entry = entries[select(splat_view.pool + e - taken, e, e < taken)];
    if entry.w == 0u {
        return;
    }
    let slot = instances[entry.x];
    let sphere = sphere_of(objects[slot]);
    let rect = pixel_rect(sphere);
    if rect.z < rect.x || rect.w < rect.y {
        return;
    }
    let grid = tile_grid(rect);
    let id = (slot + 1u) | select(0u, RIPPLE_BIT, jobs[entry.y].ripple != 0u);
    let lane = vec2<u32>(t % TILE, t / TILE);
    // The sphere's nearest and farthest depths: a perspective depth grows
    // with the distance along the view's axis (the ray through its centre).
    let size = vec2<f32>(f32(splat_view.width), f32(splat_view.height));
    let forward = ray_dir(size * 0.5);
    let near_key = ~bitcast<u32>(clamp(depth_of(sphere.xyz - forward * sphere.w), 0.0, 1.0));
    let far_key = ~bitcast<u32>(clamp(depth_of(sphere.xyz + forward * sphere.w), 0.0, 1.0));
    let hidden_past = max(near_key, near_key + HIDDEN_ULPS);
    let tiles_across = (splat_view.width + TILE - 1u) / TILE;
    let first_tile = vec2<u32>(u32(rect.x), u32(rect.y)) / TILE;
    for (var k = entry.z; k < grid.y; k += entry.w) {
        let tile = first_tile + vec2<u32>(k % grid.x, k / grid.x);
        let origin = tile * TILE;
        let screen_tile = tile.y * tiles_across + tile.x;
        // A nearer sphere covers the whole tile: nothing here to write.
        if atomicLoad(&tile_far[screen_tile]) > hidden_past {
            continue;
        }
        if !ids_pass && t == 0u && covers_tile(sphere, origin) {
            atomicMax(&tile_far[screen_tile], far_key);
        }
        for (var row = 0u; row < TILE; row += WORKGROUP_SIZE / TILE) {
            let x = origin.x + lane.x;
            let y = origin.y + lane.y + row;
            if x < u32(rect.x) || y < u32(rect.y) || x > u32(rect.z) || y > u32(rect.w) {
                continue;
            }
            let pixel = vec2<f32>(f32(x), f32(y));
            let base = (y * splat_view.width + x) * SAMPLES;
            for (var s = 0u; s < SAMPLES; s++) {
                // The ray first: a sample it misses reads nothing.
                let depth = sample_depth(sphere, pixel, s);
                if !(depth >= 0.0 && depth < 1.0) {
                    continue;
                }
                let kept = atomicLoad(&depths[base + s]);
                let mine = ~bitcast<u32>(depth);
                if ids_pass {
                    // kept ≥ mine once every sphere's depth is in.
                    if kept - mine <= SAME_DEPTH_ULPS {
                        atomicMax(&ids[base + s], id);
                    }
                } else if kept < mine {
                    // Most samples are already nearer: a plain read spares the atomic.
                    atomicMax(&depths[base + s], mine);
                }
            }
        }
    }
}

// The depths' walk with IDS_PASS off, the ids' with it on.
@compute @workgroup_size(64, 1, 1)
fn splat_walk(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    walk(group.y * groups.x + group.x, t, IDS_PASS);
}

// Threads per side of the shading's square workgroups (Rust: lit_splats::SHADE_TILE).
const SHADE_TILE: u32 = 8u;

@compute @workgroup_size(8, 8, 1)
fn splat_shade(@builtin(global_invocation_id) g: vec3<u32>) {
    if g.x >= splat_view.width || g.y >= splat_view.height {
        return;
    }
    let pixel = g.y * splat_view.width + g.x;
    let base = pixel * SAMPLES;
    var held = 0u;
    var nearest = 0u;
    for (var s = 0u; s < SAMPLES; s++) {
        if atomicLoad(&ids[base + s]) != 0u {
            held |= 1u << s;
            nearest = max(nearest, atomicLoad(&depths[base + s]));
        }
    }
    if held == 0u {
        shaded[2u * pixel + 1u] = vec4<u32>(0u);
        return;
    }
    let eye = view.eye.xyz;
    let p = vec2<f32>(g.xy) + 0.5;
    let centre_dir = ray_dir(p);
    var colour = vec3<f32>(0.0);
    var left = held;
    while left != 0u {
        let first = firstTrailingBit(left);
        let id = atomicLoad(&ids[base + first]);
        var same = 0u;
        for (var s = first; s < SAMPLES; s++) {
            if atomicLoad(&ids[base + s]) == id {
                same |= 1u << s;
            }
        }
        left &= ~same;
        let object = objects[(id & ~RIPPLE_BIT) - 1u];
        let sphere = sphere_of(object);
        var dir = centre_dir;
        var t = ray_sphere(eye, dir, sphere.xyz, sphere.w);
        if t <= 0.0 {
            dir = ray_dir(p + sample_offset(SAMPLES, first));
            t = ray_sphere(eye, dir, sphere.xyz, sphere.w);
        }
        // The sample's own ray hit in the walks; rounding aside, its closest approach.
        t = select(t, dot(sphere.xyz - eye, dir), t <= 0.0);
        let hit = eye + dir * t;
        let rm = object_factors(object);
        let ripple = (id & RIPPLE_BIT) != 0u;
        let c = shade_surface(hit, (hit - sphere.xyz) / sphere.w, object.base_color, rm, ripple, NOISE_KIND, SHADOW_FILTER);
        colour += c * f32(countOneBits(same));
    }
    colour /= f32(countOneBits(held));
    shaded[2u * pixel] = vec4<u32>(bitcast<vec3<u32>>(colour), ~nearest);
    shaded[2u * pixel + 1u] = vec4<u32>(held, 0u, 0u, 0u);
}

// Vertex `index` of a triangle over the whole target, at NDC depth `depth`.
fn over_target(index: u32, depth: f32) -> vec4<f32> {
    let uv = vec2<f32>(f32((index << 1u) & 2u), f32(index & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, depth, 1.0);
}

// A triangle over the whole target (its fragments write their own depth).
@vertex
fn vs_splat_merge(@builtin(vertex_index) index: u32) -> @builtin(position) vec4<f32> {
    return over_target(index, 0.0);
}

struct MergeFragment {
    @location(0) color: vec4<f32>,
    @builtin(frag_depth) depth: f32,
#ifdef SAMPLE_MASK
    @builtin(sample_mask) mask: u32,
#endif
}

// The samples a pixel has, as a mask.
fn all_samples() -> u32 {
    return 0xffffffffu >> (32u - SAMPLES);
}

@fragment
fn fs_splat_merge(@builtin(position) at: vec4<f32>) -> MergeFragment {
    let texel = vec2<u32>(at.xy);
    let pixel = texel.y * splat_view.width + texel.x;
    let held = merged[2u * pixel + 1u].x;
    if held == 0u {
        discard;
    }
    let v = merged[2u * pixel];
    var out: MergeFragment;
    out.color = vec4<f32>(bitcast<vec3<f32>>(v.xyz), 1.0);
#ifdef SAMPLE_MASK
    out.mask = held;
#endif
    out.depth = bitcast<f32>(v.w);
    return out;
}

// A triangle over the whole target, at the far plane (the clear's depth).
@vertex
fn vs_splat_background(@builtin(vertex_index) index: u32) -> @builtin(position) vec4<f32> {
    return over_target(index, 1.0);
}

struct BackgroundFragment {
    // Blended to the clear colour: the pipeline's blend takes the constant.
    @location(0) color: vec4<f32>,
#ifdef SAMPLE_MASK
    @builtin(sample_mask) mask: u32,
#endif
}

@fragment
fn fs_splat_background(@builtin(position) at: vec4<f32>) -> BackgroundFragment {
    let texel = vec2<u32>(at.xy);
    let held = merged[2u * (texel.y * splat_view.width + texel.x) + 1u].x;
    let rest = ~held & all_samples();
    if rest == 0u {
        discard;
    }
    var out: BackgroundFragment;
    out.color = vec4<f32>(1.0);
#ifdef SAMPLE_MASK
    out.mask = rest;
#endif
    return out;
}
