// The surface shading both lit geometries share: every light's ambient,
// Cook-Torrance direct and shadowed contribution, with the water-like
// ripple on the normal. Used by lit.wgsl (fragments: meshes and exact
// spheres) and splats.wgsl (exact spheres shaded in compute); each passes
// its own pipeline constants, which the driver folds.

#define_import_path engine::shading

#import engine::lights::{MAX_LIGHTS, view, lights, shadow_visibility}
#import engine::noise::ripple_noise
#import engine::brdf::cook_torrance

fn safe_normalize(v: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    let len2 = dot(v, v);
    if len2 > 1e-20 {
        return v * inverseSqrt(len2);
    }
    return fallback;
}

// n + (sin(x·f + phase + noise), 0, sin(z·f + phase + noise)) · amplitude,
// renormalised; `noise_kind` picks the noise (engine::noise).
fn ripple_normal(n: vec3<f32>, world: vec3<f32>, noise_kind: u32) -> vec3<f32> {
    let noise = ripple_noise(world.xz * view.noise_scale, noise_kind);
    let rx = sin(world.x * view.ripple_frequency + view.ripple_phase + noise) * view.ripple_amplitude;
    let rz = sin(world.z * view.ripple_frequency + view.ripple_phase + noise) * view.ripple_amplitude;
    return safe_normalize(n + vec3<f32>(rx, 0.0, rz), n);
}

// Every light's ambient, direct and shadowed contribution at `world` with
// geometric normal `normal` (rippled when `ripple`), seen from the eye;
// `shadow_filter` is the ShadowFilter (engine::lights::shadow_lit_fraction).
fn shade_surface(
    world: vec3<f32>,
    normal: vec3<f32>,
    base: vec3<f32>,
    roughness_metallic: vec2<f32>,
    ripple: bool,
    noise_kind: u32,
    shadow_filter: u32,
) -> vec3<f32> {
    var n = safe_normalize(normal, vec3<f32>(0.0, 1.0, 0.0));
    if ripple {
        n = ripple_normal(n, world, noise_kind);
    }
    let v = safe_normalize(view.eye.xyz - world, n);
    var color = vec3<f32>(0.0);
    let count = min(view.light_count, MAX_LIGHTS);
    for (var i = 0u; i < count; i++) {
        let light = lights.items[i];
        let l = safe_normalize(light.position.xyz - world, n);
        color += light.ambient.rgb * base;
        let direct = cook_torrance(n, v, l, base, roughness_metallic.x, roughness_metallic.y) * light.radiance.rgb;
        color += direct * shadow_visibility(light, world, shadow_filter);
    }
    return color;
}
