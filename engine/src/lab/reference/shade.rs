//! The lit pass's shading in f64: the same Cook-Torrance (GGX, Smith-Schlick,
//! Schlick) and Lambert split as `shaders/brdf.wgsl`, the same ripple as
//! `shaders/lit.wgsl`, and the same lattice value noise as
//! `shaders/noise.wgsl` (the PCG lattice is integer-exact, so only the
//! interpolation differs, by f32 rounding). The clamps are the shader's, so a
//! difference between the two renderers is the GPU path's approximation
//! (tessellation, interpolated normals, shadow maps, MSAA), not a different model.

use glam::DVec3;

use crate::core::components::NoiseKind;
use crate::core::noise::pcg2;

/// The shader's lower clamp on perceptual roughness.
pub const MIN_ROUGHNESS: f64 = 0.01;
/// The shader's lower clamp on n·v.
pub const MIN_DOT: f64 = 1e-4;

fn d_ggx(n_dot_h: f64, alpha: f64) -> f64 {
    let a2 = alpha * alpha;
    let d = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
    a2 / (std::f64::consts::PI * d * d)
}

fn g1_schlick(n_dot_x: f64, k: f64) -> f64 {
    n_dot_x / (n_dot_x * (1.0 - k) + k)
}

/// BRDF × (n·l) for unit `n`, `v`, `l`: what one light's radiance is multiplied by.
pub fn cook_torrance(n: DVec3, v: DVec3, l: DVec3, base: DVec3, roughness: f64, metallic: f64) -> DVec3 {
    let n_dot_l = n.dot(l);
    if n_dot_l <= 0.0 {
        return DVec3::ZERO;
    }
    let roughness = roughness.clamp(MIN_ROUGHNESS, 1.0);
    let alpha = roughness * roughness;
    let n_dot_v = n.dot(v).max(MIN_DOT);
    let half_sum = v + l;
    let h = if half_sum.length_squared() > 1e-12 {
        half_sum.normalize()
    } else {
        n
    };
    let n_dot_h = n.dot(h).max(0.0);
    let v_dot_h = v.dot(h).max(0.0);
    let f0 = DVec3::splat(0.04).lerp(base, metallic);
    let f = f0 + (DVec3::ONE - f0) * (1.0 - v_dot_h).powi(5);
    let k = (roughness + 1.0) * (roughness + 1.0) / 8.0;
    let g = g1_schlick(n_dot_v, k) * g1_schlick(n_dot_l, k);
    let specular = f * (d_ggx(n_dot_h, alpha) * g / (4.0 * n_dot_v));
    let kd = (DVec3::ONE - f) * (1.0 - metallic);
    kd * base / std::f64::consts::PI * n_dot_l + specular
}

fn lattice(x: i64, y: i64) -> f64 {
    // The shader hashes the i32 bit pattern; the same wrap here.
    (pcg2(x as i32, y as i32) >> 8) as f64 / 16_777_216.0
}

/// Lattice value noise with the quintic fade, in f64.
pub fn value_noise(x: f64, y: f64) -> f64 {
    let (cx, cy) = (x.floor(), y.floor());
    let fade = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let (u, v) = (fade(x - cx), fade(y - cy));
    let (ix, iy) = (cx as i64, cy as i64);
    let a = lattice(ix, iy);
    let b = lattice(ix + 1, iy);
    let c = lattice(ix, iy + 1);
    let d = lattice(ix + 1, iy + 1);
    let ab = a + (b - a) * u;
    let cd = c + (d - c) * u;
    ab + (cd - ab) * v
}

/// The ripple's parameters, with the phase already reduced (as the GPU gets it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RippleParams {
    /// Normal perturbation strength (0: none).
    pub amplitude: f64,
    /// Radians per world unit.
    pub frequency: f64,
    /// `(t · speed) mod 2π`.
    pub phase: f64,
    /// World to lattice units.
    pub noise_scale: f64,
    /// Which noise.
    pub noise: NoiseKind,
}

/// The rippled normal at world point `p` (the shader's `ripple_normal`).
pub fn ripple_normal(n: DVec3, p: DVec3, r: &RippleParams) -> DVec3 {
    let (nx, nz) = (p.x * r.noise_scale, p.z * r.noise_scale);
    let noise = match r.noise {
        NoiseKind::Value => value_noise(nx, nz),
        // The seed's hash has no f64 twin that agrees with f32; evaluated like the CPU twin.
        NoiseKind::SeedHash => f64::from(crate::core::noise::seed_hash([nx as f32, nz as f32])),
    };
    let rx = (p.x * r.frequency + r.phase + noise).sin() * r.amplitude;
    let rz = (p.z * r.frequency + r.phase + noise).sin() * r.amplitude;
    let m = n + DVec3::new(rx, 0.0, rz);
    if m.length_squared() > 1e-20 { m.normalize() } else { n }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_noise_matches_the_f32_twin() {
        for i in 0..2000 {
            let (x, y) = (f64::from(i) * 0.173 - 170.0, f64::from(i) * -0.091 + 33.0);
            let a = value_noise(x, y);
            let b = f64::from(crate::core::noise::value_noise([x as f32, y as f32]));
            assert!((a - b).abs() < 1e-4, "({x}, {y}): {a} vs {b}");
        }
    }

    #[test]
    fn lambert_only_is_base_over_pi_times_cosine() {
        // Roughness 1, dielectric, light at 60° from the normal, view along it:
        // diffuse (1 − F)·base/π·cos with F from Schlick at v·h.
        let n = DVec3::Y;
        let l = DVec3::new(60f64.to_radians().sin(), 60f64.to_radians().cos(), 0.0);
        let v = DVec3::Y;
        let got = cook_torrance(n, v, l, DVec3::ONE, 1.0, 0.0);
        let h = (v + l).normalize();
        let f = 0.04 + 0.96 * (1.0 - v.dot(h)).powi(5);
        let diffuse = (1.0 - f) / std::f64::consts::PI * 0.5;
        assert!(got.x > diffuse, "the specular lobe adds something");
        assert!(
            got.x - diffuse < 0.05,
            "at roughness 1 the specular lobe is small: {}",
            got.x - diffuse
        );
    }
}
