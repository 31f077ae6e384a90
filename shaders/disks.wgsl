// Shadow disks: the exact spheres' shadow-map depths rasterised in compute,
// then merged into each layer's depth map.
//   disks: one workgroup per exact sphere of a job (a shadow layer's run of
//          instances; the workgroup's y is the job), its threads over the
//          texels of the sphere's square; each texel whose centre's ray along
//          the light's axis hits the sphere keeps the nearest biased depth,
//          with an atomic on the depth's complement (cleared: no caster).
//          What fs_shadow_sphere writes, the same bias included: the slope
//          from the texel's quad partners, as a fragment's dpdx and dpdy.
//   vs_merge / fs_merge: a triangle over a layer, each texel's kept depth
//          written. COVER off: after the layer's clear and meshes, through
//          the depth test, a texel with none discarded. COVER on: first in
//          the pass, in place of the clear, untested, a texel with none
//          given the clear's 1.0; the meshes then test against it.
// A texel's depth in an orthographic map is the centre's minus the depth
// scale times the height of the sphere over the disk's plane there.
// Rust twins: engine::render::gpu_types::GpuDiskJob, GpuMergeView.

#import engine::object::{objects, sphere_of, HIDDEN}

struct DiskJob {
    // The layer's clip_from_world (shadow.wgsl's ShadowView).
    clip_from_world: mat4x4<f32>,
    // Its instances: count from first.
    first: u32,
    count: u32,
    // Its layer, and the maps' side in texels.
    layer: u32,
    size: u32,
    // The pipeline's bias (ShadowSettings): constant, in units of the
    // depth's resolution at its exponent, and slope-scaled.
    constant_bias: f32,
    slope_bias: f32,
    // 1 when neither bias is negative, so a biased depth is never nearer
    // than the unbiased one.
    bias_only_deeper: u32,
}

@group(0) @binding(0) var<storage, read> jobs: array<DiskJob>;
// Per layer, size² words: the complement of the nearest depth's bits.
@group(0) @binding(1) var<storage, read_write> depths: array<atomic<u32>>;
@group(0) @binding(2) var<storage, read> instances: array<u32>;

// Threads per workgroup (Rust: shadow_disks::WORKGROUP_SIZE).
const WORKGROUP_SIZE: u32 = 64u;

// A texel's depth, `off2` the squared distance (world units) of its centre
// from the axis through the sphere's centre; past the rim, the rim's.
fn depth_at(centre_depth: f32, depth_scale: f32, radius: f32, off2: f32) -> f32 {
    return centre_depth - depth_scale * sqrt(max(radius * radius - off2, 0.0));
}

@compute @workgroup_size(64, 1, 1)
fn disks(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let job = jobs[group.y];
    for (var i = group.x; i < job.count; i += groups.x) {
        let slot = instances[job.first + i];
        if (slot & HIDDEN) == 0u {
            disk(job, sphere_of(objects[slot]), t);
        }
    }
}

fn disk(job: DiskJob, sphere: vec4<f32>, t: u32) {
    let m = job.clip_from_world;
    let clip = m * vec4<f32>(sphere.xyz, 1.0);
    let radius = sphere.w;
    // NDC per world unit across the axis (x, y) and along it (depth).
    let per_unit = vec3<f32>(
        length(vec3<f32>(m[0][0], m[1][0], m[2][0])),
        length(vec3<f32>(m[0][1], m[1][1], m[2][1])),
        length(vec3<f32>(m[0][2], m[1][2], m[2][2])),
    );
    // fs_shadow_sphere's polygon lies at the nearest depth: past the far
    // plane it is clipped whole.
    if !(radius > 0.0) || clip.z - per_unit.z * radius > 1.0 {
        return;
    }
    let size = f32(job.size);
    // The centre in texels (y down), the radius in texels per axis.
    let centre = vec2<f32>(clip.x * 0.5 + 0.5, 0.5 - clip.y * 0.5) * size;
    let reach = radius * per_unit.xy * 0.5 * size;
    let lo = vec2<i32>(max(ceil(centre - reach - 0.5), vec2<f32>(0.0)));
    let hi = vec2<i32>(min(floor(centre + reach - 0.5), vec2<f32>(size - 1.0)));
    if hi.x < lo.x || hi.y < lo.y {
        return;
    }
    let width = u32(hi.x - lo.x + 1);
    let texels = width * u32(hi.y - lo.y + 1);
    // World units per texel across the axis.
    let step = 2.0 / (size * per_unit.xy);
    let r2 = radius * radius;
    let base = job.layer * job.size * job.size;
    // Thread t's texel (x, y) of the square, advanced by WORKGROUP_SIZE
    // texels each turn without a division.
    let advance = vec2<u32>(WORKGROUP_SIZE % width, WORKGROUP_SIZE / width);
    var at = vec2<u32>(t % width, t / width);
    for (var k = t; k < texels; k += WORKGROUP_SIZE) {
        let x = lo.x + i32(at.x);
        let y = lo.y + i32(at.y);
        at += advance;
        if at.x >= width {
            at += vec2<u32>(0u, 1u);
            at.x -= width;
        }
        // The texel centre's offset from the axis, in world units.
        let off = (vec2<f32>(f32(x), f32(y)) + 0.5 - centre) * step * vec2<f32>(1.0, -1.0);
        let off2 = dot(off, off);
        if off2 > r2 {
            continue;
        }
        let depth = depth_at(clip.z, per_unit.z, radius, off2);
        let texel = base + u32(y) * job.size + u32(x);
        let kept = atomicLoad(&depths[texel]);
        // A texel already as near as the unbiased depth stays (the bias only
        // pushes deeper, when it is not negative): no bias to compute.
        if job.bias_only_deeper != 0u && kept >= ~bitcast<u32>(clamp(depth, 0.0, 1.0)) {
            continue;
        }
        // The quad partners' depths (x ^ 1, y ^ 1), as dpdx and dpdy see them.
        let dx = select(step.x, -step.x, (x & 1) == 1);
        let dy = select(-step.y, step.y, (y & 1) == 1);
        let ox = off + vec2<f32>(dx, 0.0);
        let oy = off + vec2<f32>(0.0, dy);
        let slope = max(
            abs(depth_at(clip.z, per_unit.z, radius, dot(ox, ox)) - depth),
            abs(depth_at(clip.z, per_unit.z, radius, dot(oy, oy)) - depth),
        );
        let unit = exp2(floor(log2(max(depth, 1e-30))) - 23.0);
        let biased = clamp(depth + job.constant_bias * unit + job.slope_bias * slope, 0.0, 1.0);
        let stored = ~bitcast<u32>(biased);
        // Most texels are already nearer: a plain read spares the atomic.
        if kept < stored {
            atomicMax(&depths[texel], stored);
        }
    }
}

struct MergeView {
    layer: u32,
    size: u32,
    pad_a: u32,
    pad_b: u32,
}

@group(0) @binding(3) var<uniform> merge_view: MergeView;
@group(0) @binding(4) var<storage, read> kept: array<u32>;

// Whether the merge stands in for the layer's clear (MergeStart::Cover).
override COVER: bool = false;

// A triangle over the whole layer.
@vertex
fn vs_merge(@builtin(vertex_index) index: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((index << 1u) & 2u), f32(index & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

@fragment
fn fs_merge(@builtin(position) at: vec4<f32>) -> @builtin(frag_depth) f32 {
    let texel = vec2<u32>(at.xy);
    let stored = kept[merge_view.layer * merge_view.size * merge_view.size + texel.y * merge_view.size + texel.x];
    if stored == 0u {
        if COVER {
            // No disk: what the pass's clear would have left.
            return 1.0;
        }
        discard;
    }
    return bitcast<f32>(~stored);
}
