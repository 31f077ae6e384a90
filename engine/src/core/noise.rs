//! CPU twins of the ripple's noise functions in `shaders/noise.wgsl`, written
//! with the same integer and f32 operations so both sides agree.
//!
//! The default is value noise on an integer lattice hashed with PCG (Jarzynski
//! and Olano, "Hash Functions for GPU Rendering", JCGT 2020): integer-exact on
//! any GPU, smooth, and as good at x = 10⁶ as at x = 0. The original's
//! `frac(sin(dot(p, c)) · 43758.5453)` is kept for comparison.

/// The PCG hash (one round of the PCG-RXS-M-XS output function).
pub fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// PCG of a 2-D lattice point, as `pcg(x + pcg(y))`.
pub fn pcg2(x: i32, y: i32) -> u32 {
    pcg((x as u32).wrapping_add(pcg(y as u32)))
}

/// A lattice point's value in [0, 1).
fn lattice(x: i32, y: i32) -> f32 {
    (pcg2(x, y) >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Smooth value noise in [0, 1): bilinear between lattice values with a
/// quintic fade, C² across cells.
pub fn value_noise(p: [f32; 2]) -> f32 {
    let cell = [p[0].floor(), p[1].floor()];
    let f = [p[0] - cell[0], p[1] - cell[1]];
    let fade = |t: f32| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let (u, v) = (fade(f[0]), fade(f[1]));
    let (x, y) = (cell[0] as i32, cell[1] as i32);
    let a = lattice(x, y);
    let b = lattice(x.wrapping_add(1), y);
    let c = lattice(x, y.wrapping_add(1));
    let d = lattice(x.wrapping_add(1), y.wrapping_add(1));
    let ab = a + (b - a) * u;
    let cd = c + (d - c) * u;
    ab + (cd - ab) * v
}

/// The original program's hash, `frac(sin(dot(p, (12.9898, 78.233))) · 43758.5453)`.
pub fn seed_hash(p: [f32; 2]) -> f32 {
    let s = (p[0] * 12.9898 + p[1] * 78.233).sin() * 43_758.547;
    s - s.floor()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pcg_matches_published_values() {
        // Reference values from an independent Python transcription of the
        // JCGT 2020 listing (arbitrary-precision ints masked to 32 bits).
        assert_eq!(pcg(0), 129_708_002);
        assert_eq!(pcg(1), 2_831_084_092);
        assert_eq!(pcg(12_345), 4_099_845_390);
    }

    #[test]
    fn value_noise_is_continuous_and_in_range() {
        let mut prev = value_noise([0.0, 0.3]);
        for i in 1..4000 {
            let x = i as f32 * 0.001;
            let v = value_noise([x, 0.3]);
            assert!((0.0..1.0).contains(&v), "noise {v} at {x} out of range");
            assert!((v - prev).abs() < 0.01, "jump of {} at x = {x}", (v - prev).abs());
            prev = v;
        }
    }

    #[test]
    fn value_noise_equals_lattice_values_at_lattice_points() {
        for (x, y) in [(0, 0), (3, -7), (-100, 250)] {
            assert_eq!(value_noise([x as f32, y as f32]), lattice(x, y));
        }
    }
}
