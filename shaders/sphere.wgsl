// Exact spheres: what the lit and shadow passes share to draw a sphere
// ray-cast over one bounding hexagon instead of a tessellated mesh. Used by
// lit.wgsl (perspective rays from the eye) and shadow.wgsl (orthographic rays
// along the light's axis).

#define_import_path engine::sphere

// Sides of the polygon drawn around each exact sphere (Rust twin:
// engine::render::exact::SIDES). Its area over the circle it circumscribes
// is (SIDES / π) tan(π / SIDES): 1.27 for a square, 1.10 for a hexagon.
// The fragments outside the sphere are the costliest (every MSAA sample's
// ray is cast before they are discarded): on the H200, hexagons took the
// crowded cloud of 10 000 spheres from 7.90 to 7.35 ms a frame, octagons
// no further, with half again the vertices (docs/performance.md).
// Without a sample mask (GL) a square (SIDES_ALPHA_TO_COVERAGE): alpha to
// coverage picks its samples by the alpha, not by where they lie, and the
// polygon's edge must leave them all to it.
#ifdef SAMPLE_MASK
const SIDES: u32 = 6u;
#else
const SIDES: u32 = 4u;
#endif

// Vertex `index` (0 .. 3 (SIDES − 2): a fan of triangles) of the regular
// SIDES-gon that circumscribes the unit circle, a ten-thousandth outside it
// against rounding. SIDES = 4 would be the square [-1, 1]².
fn polygon_corner(index: u32) -> vec2<f32> {
    let triangle = index / 3u;
    let j = index % 3u;
    let k = select(0u, triangle + j, j > 0u);
    let step = 6.28318530717959 / f32(SIDES);
    let angle = (f32(k) + 0.5) * step;
    return vec2<f32>(cos(angle), sin(angle)) * (1.0001 / cos(0.5 * step));
}

// A unit vector perpendicular to the unit vector `f`.
fn perpendicular(f: vec3<f32>) -> vec3<f32> {
    let helper = select(vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(1.0, 0.0, 0.0), abs(f.y) > 0.9);
    return normalize(cross(helper, f));
}

// Margin on the bounding polygons' size against rounding.
const BOUND_MARGIN: f32 = 1.001;

// Point `corner` (a polygon_corner) of the polygon that bounds the sphere
// (`centre`, `radius`) seen from `eye`, outside it: the polygon lies in the
// plane tangent to the sphere at its point nearest the eye and circumscribes
// the circle in which the silhouette cone (half-angle asin(r / d)) crosses
// that plane. Every ray from the eye that hits the sphere crosses the
// polygon, so the polygon covers the exact perspective silhouette; and it
// crosses it before the sphere (the sphere lies beyond its tangent plane),
// so the polygon's depth is never behind the hit's: the depth the fragment
// writes is greater or equal.
fn perspective_bound_point(eye: vec3<f32>, centre: vec3<f32>, radius: f32, corner: vec2<f32>) -> vec3<f32> {
    let axis = centre - eye;
    let d = length(axis);
    let f = axis / d;
    let near = d - radius;
    // tan of the cone's half-angle: r / √(d² − r²), with d² − r² as (d − r)(d + r).
    let half = near * radius / sqrt(max(near * (d + radius), 1e-30)) * BOUND_MARGIN;
    let u = perpendicular(f);
    let v = cross(f, u);
    return eye + f * near + (u * corner.x + v * corner.y) * half;
}

// Distance along the unit ray (`origin`, `dir`) to its first hit with the
// sphere (`centre`, `radius`) in front of the origin, or -1 when it misses
// (or starts inside). Stable in f32: the discriminant is taken from the
// ray's closest approach, r² − |q|², not b² − c, and the near root as c / q
// (Haines et al., "Precision improvements for ray/sphere intersection",
// Ray Tracing Gems, 2019).
fn ray_sphere(origin: vec3<f32>, dir: vec3<f32>, centre: vec3<f32>, radius: f32) -> f32 {
    let oc = origin - centre;
    let b = dot(oc, dir);
    let closest = oc - b * dir;
    let h = radius * radius - dot(closest, closest);
    let c = dot(oc, oc) - radius * radius;
    if h < 0.0 || b >= 0.0 || c <= 0.0 {
        return -1.0;
    }
    return c / (sqrt(h) - b);
}

// Offset from the pixel centre of sample `index` of `count` (y down, pixels):
// the standard sample positions of Vulkan (standardSampleLocations) and D3D.
// An unknown count gives the centre.
fn sample_offset(count: u32, index: u32) -> vec2<f32> {
    if count == 2u {
        var two = array<vec2<f32>, 2>(vec2<f32>(4.0, 4.0), vec2<f32>(-4.0, -4.0));
        return two[index] / 16.0;
    }
    if count == 4u {
        var four = array<vec2<f32>, 4>(
            vec2<f32>(-2.0, -6.0), vec2<f32>(6.0, -2.0), vec2<f32>(-6.0, 2.0), vec2<f32>(2.0, 6.0),
        );
        return four[index] / 16.0;
    }
    if count == 8u {
        var eight = array<vec2<f32>, 8>(
            vec2<f32>(1.0, -3.0), vec2<f32>(-1.0, 3.0), vec2<f32>(5.0, 1.0), vec2<f32>(-3.0, -5.0),
            vec2<f32>(-5.0, 5.0), vec2<f32>(-7.0, -1.0), vec2<f32>(3.0, 7.0), vec2<f32>(7.0, -7.0),
        );
        return eight[index] / 16.0;
    }
    if count == 16u {
        var sixteen = array<vec2<f32>, 16>(
            vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, -3.0), vec2<f32>(-3.0, 2.0), vec2<f32>(4.0, -1.0),
            vec2<f32>(-5.0, -2.0), vec2<f32>(2.0, 5.0), vec2<f32>(5.0, 3.0), vec2<f32>(3.0, -5.0),
            vec2<f32>(-2.0, 6.0), vec2<f32>(0.0, -7.0), vec2<f32>(-4.0, -6.0), vec2<f32>(-6.0, 4.0),
            vec2<f32>(-8.0, 0.0), vec2<f32>(7.0, -4.0), vec2<f32>(6.0, 7.0), vec2<f32>(-7.0, -8.0),
        );
        return sixteen[index] / 16.0;
    }
    return vec2<f32>(0.0);
}
