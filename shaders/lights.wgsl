// The view, the lights and their shadow maps, and the seed's shadow rule.
// Rust twins: GpuView, GpuLight, GpuLights.

#define_import_path engine::lights

// Size of the lights buffer (Rust: gpu_types::MAX_LIGHTS).
const MAX_LIGHTS: u32 = 16u;

struct View {
    clip_from_world: mat4x4<f32>,
    eye: vec4<f32>,
    ripple_amplitude: f32,
    ripple_frequency: f32,
    // (time * speed) mod 2π, reduced in f64 on the CPU: no large time reaches the GPU.
    ripple_phase: f32,
    noise_scale: f32,
    // Lights in use; entries of `lights` past it are ignored. (Read from here,
    // not from the lights buffer itself: a loop bounded by a value of the
    // buffer it indexes made lavapipe leak about 1 MB a frame.)
    light_count: u32,
    shadow_factor: f32,
    pad_a: u32,
    pad_b: u32,
}

struct Light {
    // Orthographic clip_from_world of its whole shadow box (unused when shadow_layer == -1).
    clip_from_world: mat4x4<f32>,
    // The shadow map's: the box narrowed across the light's axis to the
    // bounds of the casters inside it, so the map's texels go where shadows
    // can fall. Outside that rectangle (but inside the box) nothing casts.
    map_from_world: mat4x4<f32>,
    position: vec4<f32>,
    // colour × intensity.
    radiance: vec4<f32>,
    // colour × ambient fraction.
    ambient: vec4<f32>,
    // >= 0: layer in shadow_maps; -1: casts no shadow; -2: casts, but no
    // caster or receiver is inside its box, so no map was rendered and only
    // the outside-the-box rule applies.
    shadow_layer: i32,
    pad_a: u32,
    pad_b: u32,
    pad_c: u32,
}

@group(0) @binding(0) var<uniform> view: View;
// All lights in one buffer, bound as a uniform: on llvmpipe the fragment
// loop over a storage binding made the lit pass 2.2× slower (docs/performance.md).
struct Lights {
    items: array<Light, MAX_LIGHTS>,
}

@group(0) @binding(1) var<uniform> lights: Lights;
@group(0) @binding(2) var shadow_maps: texture_depth_2d_array;
@group(0) @binding(3) var shadow_sampler: sampler_comparison;

// Fraction of the filter's taps around `uv` that are lit. `filter_kind` is the
// ShadowFilter (the caller's pipeline constant): 0 one texel (a comparison
// sample at the texel's centre, where the bilinear weights are 1, 0, 0, 0),
// 1 one hardware 2 × 2 comparison, 3 or 5: an n × n grid of hardware
// comparisons one texel apart.
fn shadow_lit_fraction(layer: i32, uv: vec2<f32>, depth: f32, filter_kind: u32) -> f32 {
    let size = vec2<f32>(textureDimensions(shadow_maps));
    if filter_kind == 0u {
        let centre = (clamp(floor(uv * size), vec2<f32>(0.0), size - 1.0) + 0.5) / size;
        return textureSampleCompareLevel(shadow_maps, shadow_sampler, centre, layer, depth);
    }
    if filter_kind == 1u {
        return textureSampleCompareLevel(shadow_maps, shadow_sampler, uv, layer, depth);
    }
    let radius = i32(filter_kind / 2u);
    var sum = 0.0;
    for (var y = -radius; y <= radius; y++) {
        for (var x = -radius; x <= radius; x++) {
            let offset = vec2<f32>(f32(x), f32(y)) / size;
            sum += textureSampleCompareLevel(shadow_maps, shadow_sampler, uv + offset, layer, depth);
        }
    }
    let taps = f32((2 * radius + 1) * (2 * radius + 1));
    return sum / taps;
}

// How much of `light`'s direct contribution reaches `world`: 1 when lit,
// view.shadow_factor in shadow. As the seed document says, a point outside the
// light's box (x, y outside [0, 1] or depth outside [0, 1]) counts as in
// shadow. Inside, where the map covers (the casters' rectangle), the map is
// sampled with `filter_kind` (see shadow_lit_fraction); elsewhere in the box
// no caster can reach, so the point is lit.
fn shadow_visibility(light: Light, world: vec3<f32>, filter_kind: u32) -> f32 {
    if light.shadow_layer == -1 {
        return 1.0;
    }
    let clip = light.clip_from_world * vec4<f32>(world, 1.0);
    let ndc = clip.xyz / clip.w;
    let uv = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    let inside = all(uv >= vec2<f32>(0.0)) && all(uv <= vec2<f32>(1.0)) && ndc.z >= 0.0 && ndc.z <= 1.0;
    if !inside {
        return view.shadow_factor;
    }
    if light.shadow_layer < 0 {
        return 1.0;
    }
    let map = light.map_from_world * vec4<f32>(world, 1.0);
    let map_uv = vec2<f32>(map.x * 0.5 + 0.5, 0.5 - map.y * 0.5);
    if any(map_uv < vec2<f32>(0.0)) || any(map_uv > vec2<f32>(1.0)) {
        return 1.0;
    }
    let lit = shadow_lit_fraction(light.shadow_layer, map_uv, map.z, filter_kind);
    return mix(view.shadow_factor, 1.0, lit);
}
