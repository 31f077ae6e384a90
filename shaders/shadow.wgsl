// Shadow pass: depth only, rendered once per shadow-casting light with that
// light's orthographic clip_from_world (selected by a dynamic offset).
// Meshes: vs_shadow, depth from the rasteriser, biased by the pipeline.
// Exact spheres: vs_shadow_sphere / fs_shadow_sphere, a hexagon around the
// sphere across the light's axis at its nearest depth, each texel's ray along
// the axis ray-cast, the exact depth written with the pipeline's bias
// (CONSTANT_BIAS, SLOPE_BIAS: the rasteriser's bias does not apply to a
// written depth).
// Rust twin: GpuShadowView.

#import engine::object::{objects, VertexIn, QuadIn, object_matrix, sphere_of, HIDDEN, COLLAPSED}
#import engine::sphere::polygon_corner

// Constant bias in units of the depth's resolution at its exponent (D32 float:
// 2^(e − 23)), and slope-scaled bias: what wgpu's DepthBiasState does to a
// rasterised depth.
override CONSTANT_BIAS: f32 = 0.0;
override SLOPE_BIAS: f32 = 0.0;

struct ShadowView {
    clip_from_world: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> shadow_view: ShadowView;

@vertex
fn vs_shadow(in: VertexIn) -> @builtin(position) vec4<f32> {
    return shadow_view.clip_from_world * object_matrix(objects[in.slot]) * vec4<f32>(in.position, 1.0);
}

// Row `i` of the light's matrix: the world direction along which its x (0),
// y (1) or depth (2) grows, scaled.
fn light_row(i: u32) -> vec3<f32> {
    let m = shadow_view.clip_from_world;
    return vec3<f32>(m[0][i], m[1][i], m[2][i]);
}

struct SphereOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) @interpolate(flat) centre_radius: vec4<f32>,
}

// A corner of the hexagon around the circle of radius r across the light's axis, at the sphere's
// nearest depth (not before the box's near plane).
@vertex
fn vs_shadow_sphere(in: QuadIn) -> SphereOut {
    var out: SphereOut;
    if (in.slot & HIDDEN) != 0u {
        out.clip = COLLAPSED;
        return out;
    }
    let sphere = sphere_of(objects[in.slot]);
    let centre = sphere.xyz;
    let radius = sphere.w;
    let corner = polygon_corner(in.index);
    let world = centre + (normalize(light_row(0u)) * corner.x + normalize(light_row(1u)) * corner.y) * radius
        - normalize(light_row(2u)) * radius;
    out.clip = shadow_view.clip_from_world * vec4<f32>(world, 1.0);
    out.clip.z = max(out.clip.z, 0.0);
    out.world = world;
    out.centre_radius = sphere;
    return out;
}

#ifdef EARLY_DEPTH_TEST
@early_depth_test(greater_equal)
#endif
@fragment
fn fs_shadow_sphere(in: SphereOut) -> @builtin(frag_depth) f32 {
    let centre = in.centre_radius.xyz;
    let radius = in.centre_radius.w;
    let axis = normalize(light_row(2u));
    // The texel's ray along the axis, from the polygon: its offset from the axis
    // through the centre, and how far behind the polygon it meets the sphere.
    let across = in.world - (centre - axis * radius);
    let off2 = dot(across, across);
    let behind = radius - sqrt(max(radius * radius - off2, 0.0));
    let hit = in.world + axis * behind;
    let depth = (shadow_view.clip_from_world * vec4<f32>(hit, 1.0)).z;
    let slope = max(abs(dpdx(depth)), abs(dpdy(depth)));
    if off2 > radius * radius {
        discard;
    }
    let unit = exp2(floor(log2(max(depth, 1e-30))) - 23.0);
    return clamp(depth + CONSTANT_BIAS * unit + SLOPE_BIAS * slope, 0.0, 1.0);
}
