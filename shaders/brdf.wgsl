// Cook-Torrance: GGX distribution, Smith-Schlick geometry (k = (r + 1)² / 8),
// Schlick Fresnel, plus energy-split Lambert diffuse with its 1/π.
//
// Clamps, all documented: perceptual roughness ≥ MIN_ROUGHNESS, so α² ≥ 1e-8
// and the GGX peak 1/(πα²) ≤ 3.2e7 stays finite in f32; n·v ≥ MIN_DOT at
// grazing view; the (n·l) of the specular denominator cancels against the
// cosine of the rendering equation, so n·l → 0 divides by nothing.

#define_import_path engine::brdf

const PI: f32 = 3.14159265358979;
const MIN_ROUGHNESS: f32 = 0.01;
const MIN_DOT: f32 = 1e-4;

fn d_ggx(n_dot_h: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    let d = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
    return a2 / (PI * d * d);
}

fn g1_schlick(n_dot_x: f32, k: f32) -> f32 {
    return n_dot_x / (n_dot_x * (1.0 - k) + k);
}

fn f_schlick(v_dot_h: f32, f0: vec3<f32>) -> vec3<f32> {
    return f0 + (vec3<f32>(1.0) - f0) * pow(1.0 - v_dot_h, 5.0);
}

// BRDF × (n·l) for unit vectors n, v, l: what one light's radiance is multiplied by.
fn cook_torrance(n: vec3<f32>, v: vec3<f32>, l: vec3<f32>, base: vec3<f32>, roughness_in: f32, metallic: f32) -> vec3<f32> {
    let n_dot_l = dot(n, l);
    if n_dot_l <= 0.0 {
        return vec3<f32>(0.0);
    }
    let roughness = clamp(roughness_in, MIN_ROUGHNESS, 1.0);
    let alpha = roughness * roughness;
    let n_dot_v = max(dot(n, v), MIN_DOT);
    let half_sum = v + l;
    var h = n;
    if dot(half_sum, half_sum) > 1e-12 {
        h = normalize(half_sum);
    }
    let n_dot_h = max(dot(n, h), 0.0);
    let v_dot_h = max(dot(v, h), 0.0);
    let f0 = mix(vec3<f32>(0.04), base, metallic);
    let f = f_schlick(v_dot_h, f0);
    let k = (roughness + 1.0) * (roughness + 1.0) / 8.0;
    let g = g1_schlick(n_dot_v, k) * g1_schlick(n_dot_l, k);
    // D·G·F / (4 (n·v)(n·l)) × (n·l)
    let specular = d_ggx(n_dot_h, alpha) * g * f / (4.0 * n_dot_v);
    let kd = (vec3<f32>(1.0) - f) * (1.0 - metallic);
    return kd * base / PI * n_dot_l + specular;
}
