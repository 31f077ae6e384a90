// Lit pass: every light (ambient, Lambert, Cook-Torrance) with its own shadow
// map, and the water-like ripple on the normal. Writes linear colour: the
// target is sRGB (or float), so there is no gamma by hand.
//
// The pipeline's constants, set per pipeline (engine::render::lit::LitKey):
// RIPPLE = false is the ripple-free variant, chosen per material; NOISE_KIND
// picks the ripple's noise (0 value noise, 1 the original's hash);
// SHADOW_FILTER the shadow map filter (0, 1, 3 or 5: see lights.wgsl);
// SAMPLES the MSAA samples of the target, for the exact spheres' coverage.
//
// Two geometries share the shading: meshes (vs_lit, fs_lit) and exact
// spheres (vs_lit_sphere, fs_lit_sphere), ray-cast over a bounding hexagon with
// the hit point, normal and depth of the true sphere, and a coverage mask per
// MSAA sample (written as the sample mask with the SAMPLE_MASK def, else as
// alpha for alpha to coverage). With the EARLY_DEPTH_TEST shader def (the adapter has
// SHADER_EARLY_DEPTH_TEST), the written depth is declared greater or equal
// to the hexagon's, so the depth test can still run before the shader.

#import engine::object::{objects, VertexIn, QuadIn, normal_to_world, object_matrix, object_factors, sphere_of, HIDDEN, COLLAPSED}
#import engine::lights::view
#import engine::shading::shade_surface
#import engine::sphere::{polygon_corner, perspective_bound_point, ray_sphere, sample_offset}

override RIPPLE: bool = true;
override NOISE_KIND: u32 = 0u;
override SHADOW_FILTER: u32 = 1u;
override SAMPLES: u32 = 1u;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // The object's material, read once per vertex rather than per fragment.
    @location(2) @interpolate(flat) base_color: vec3<f32>,
    @location(3) @interpolate(flat) roughness_metallic: vec2<f32>,
}

@vertex
fn vs_lit(in: VertexIn) -> VertexOut {
    let object = objects[in.slot];
    let m = object_matrix(object);
    let world = m * vec4<f32>(in.position, 1.0);
    var out: VertexOut;
    out.clip = view.clip_from_world * world;
    out.world = world.xyz;
    out.normal = normal_to_world(m, in.normal);
    out.base_color = object.base_color;
    out.roughness_metallic = object_factors(object);
    return out;
}

// Every light's contribution at `world` (engine::shading), with this
// pipeline's ripple variant, noise and shadow filter.
fn shade(world: vec3<f32>, normal: vec3<f32>, base: vec3<f32>, roughness_metallic: vec2<f32>) -> vec3<f32> {
    return shade_surface(world, normal, base, roughness_metallic, RIPPLE, NOISE_KIND, SHADOW_FILTER);
}

@fragment
fn fs_lit(in: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(shade(in.world, in.normal, in.base_color, in.roughness_metallic), 1.0);
}

struct SphereOut {
    @builtin(position) clip: vec4<f32>,
    // The point of the bounding polygon: the ray from the eye goes through it.
    @location(0) world: vec3<f32>,
    @location(1) @interpolate(flat) centre_radius: vec4<f32>,
    @location(2) @interpolate(flat) base_color: vec3<f32>,
    @location(3) @interpolate(flat) roughness_metallic: vec2<f32>,
}

// One corner of the sphere's bounding polygon (engine::sphere::SIDES). The
// object's matrix is the sphere's: its translation the centre, its (uniform)
// scale the radius.
@vertex
fn vs_lit_sphere(in: QuadIn) -> SphereOut {
    var out: SphereOut;
    if (in.slot & HIDDEN) != 0u {
        out.clip = COLLAPSED;
        return out;
    }
    let object = objects[in.slot];
    let sphere = sphere_of(object);
    let world = perspective_bound_point(view.eye.xyz, sphere.xyz, sphere.w, polygon_corner(in.index));
    out.clip = view.clip_from_world * vec4<f32>(world, 1.0);
    out.world = world;
    out.centre_radius = sphere;
    out.base_color = object.base_color;
    out.roughness_metallic = object_factors(object);
    return out;
}

struct SphereFragment {
    // Alpha: 1 with a sample mask; without one, the fraction of samples whose
    // ray hits (for alpha to coverage).
    @location(0) color: vec4<f32>,
    @builtin(frag_depth) depth: f32,
#ifdef SAMPLE_MASK
    // The samples whose own ray hits the sphere: anti-aliased silhouettes
    // under MSAA at one shading per pixel.
    @builtin(sample_mask) mask: u32,
#endif
}

// Casts the ray of each MSAA sample (its position from the polygon point's
// screen derivatives) where the pixel is near the silhouette, and shades the
// hit of the pixel centre's ray, or of the first sample's that hits when the
// centre's misses.
#ifdef EARLY_DEPTH_TEST
@early_depth_test(greater_equal)
#endif
@fragment
fn fs_lit_sphere(in: SphereOut) -> SphereFragment {
    let eye = view.eye.xyz;
    let step_x = dpdx(in.world);
    let step_y = dpdy(in.world);
    let centre = in.centre_radius.xyz;
    let radius = in.centre_radius.w;
    var dir = normalize(in.world - eye);
    var t = ray_sphere(eye, dir, centre, radius);
    var mask = select(0u, 1u, t > 0.0);
    // Well inside the silhouette every sample's ray hits as the centre's
    // does: a sample's ray leaves the centre's by at most its offset over
    // the polygon point's distance, so passes the sphere's centre at most that
    // angle times the centre's distance farther out (with 5 % and 1 % to
    // spare). There the samples' own casts are skipped.
    let oc = eye - centre;
    let miss = length(oc - dot(oc, dir) * dir);
    let spread = (length(step_x) + length(step_y)) * 0.5 / length(in.world - eye) * length(oc);
    let inside = t > 0.0 && miss + 1.05 * spread < 0.99 * radius;
    if SAMPLES > 1u && inside {
        let n = min(SAMPLES, 32u);
        mask = select((1u << n) - 1u, 0xffffffffu, n == 32u);
    } else if SAMPLES > 1u {
        mask = 0u;
        for (var i = 0u; i < min(SAMPLES, 32u); i++) {
            let offset = sample_offset(SAMPLES, i);
            let sample_dir = normalize(in.world + step_x * offset.x + step_y * offset.y - eye);
            let sample_t = ray_sphere(eye, sample_dir, centre, radius);
            if sample_t > 0.0 {
                mask |= 1u << i;
                if t <= 0.0 {
                    t = sample_t;
                    dir = sample_dir;
                }
            }
        }
    }
    if mask == 0u || t <= 0.0 {
        discard;
    }
    let hit = eye + dir * t;
    let clip = view.clip_from_world * vec4<f32>(hit, 1.0);
    var out: SphereFragment;
    out.depth = clip.z / clip.w;
    let colour = shade(hit, (hit - centre) / radius, in.base_color, in.roughness_metallic);
#ifdef SAMPLE_MASK
    // The mask says which samples are covered; each of them is opaque.
    out.mask = mask;
    out.color = vec4<f32>(colour, 1.0);
#else
    // Alpha to coverage turns the alpha into the mask (the pipeline writes
    // colour only, so the target's alpha stays opaque).
    out.color = vec4<f32>(colour, f32(countOneBits(mask)) / f32(max(SAMPLES, 1u)));
#endif
    return out;
}
