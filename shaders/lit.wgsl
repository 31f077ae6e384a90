// Lit pass: every light (ambient, Lambert, Cook-Torrance) with its own shadow
// map, and the water-like ripple on the normal. Writes linear colour: the
// target is sRGB (or float), so there is no gamma by hand.
//
// The pipeline's constants, set per pipeline (engine::render::lit::LitKey):
// RIPPLE = false is the ripple-free variant, chosen per material; NOISE_KIND
// picks the ripple's noise (0 value noise, 1 the original's hash);
// SHADOW_FILTER the shadow map filter (0, 1, 3 or 5: see lights.wgsl).

#import engine::object::{objects, VertexIn}
#import engine::lights::{MAX_LIGHTS, view, lights, shadow_visibility}
#import engine::noise::ripple_noise
#import engine::brdf::cook_torrance

override RIPPLE: bool = true;
override NOISE_KIND: u32 = 0u;
override SHADOW_FILTER: u32 = 1u;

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
    let world = object.world_from_local * vec4<f32>(in.position, 1.0);
    var out: VertexOut;
    out.clip = view.clip_from_world * world;
    out.world = world.xyz;
    out.normal = (object.normal_from_local * vec4<f32>(in.normal, 0.0)).xyz;
    out.base_color = object.base_color.rgb;
    out.roughness_metallic = vec2<f32>(object.roughness, object.metallic);
    return out;
}

fn safe_normalize(v: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    let len2 = dot(v, v);
    if len2 > 1e-20 {
        return v * inverseSqrt(len2);
    }
    return fallback;
}

// n + (sin(x·f + phase + noise), 0, sin(z·f + phase + noise)) · amplitude, renormalised.
fn ripple_normal(n: vec3<f32>, world: vec3<f32>) -> vec3<f32> {
    let noise = ripple_noise(world.xz * view.noise_scale, NOISE_KIND);
    let rx = sin(world.x * view.ripple_frequency + view.ripple_phase + noise) * view.ripple_amplitude;
    let rz = sin(world.z * view.ripple_frequency + view.ripple_phase + noise) * view.ripple_amplitude;
    return safe_normalize(n + vec3<f32>(rx, 0.0, rz), n);
}

@fragment
fn fs_lit(in: VertexOut) -> @location(0) vec4<f32> {
    var n = safe_normalize(in.normal, vec3<f32>(0.0, 1.0, 0.0));
    if RIPPLE {
        n = ripple_normal(n, in.world);
    }
    let v = safe_normalize(view.eye.xyz - in.world, n);
    let base = in.base_color;
    var color = vec3<f32>(0.0);
    let count = min(view.light_count, MAX_LIGHTS);
    for (var i = 0u; i < count; i++) {
        let light = lights.items[i];
        let l = safe_normalize(light.position.xyz - in.world, n);
        color += light.ambient.rgb * base;
        let direct = cook_torrance(n, v, l, base, in.roughness_metallic.x, in.roughness_metallic.y) * light.radiance.rgb;
        color += direct * shadow_visibility(light, in.world, SHADOW_FILTER);
    }
    return vec4<f32>(color, 1.0);
}
