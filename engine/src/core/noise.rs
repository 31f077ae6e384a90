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

    /// χ² of `values` (each in [0, 1)) over `buckets` equal bins.
    fn chi_square(values: impl Iterator<Item = f64>, buckets: usize) -> (f64, usize) {
        let mut counts = vec![0u64; buckets];
        let mut n = 0;
        for v in values {
            counts[((v * buckets as f64) as usize).min(buckets - 1)] += 1;
            n += 1;
        }
        let expected = n as f64 / buckets as f64;
        (
            counts.iter().map(|&c| (c as f64 - expected).powi(2) / expected).sum(),
            n,
        )
    }

    // 255 degrees of freedom: mean 255, sd 22.6; 350 is beyond p = 10⁻⁴.
    const CHI2_LIMIT_255: f64 = 350.0;

    #[test]
    fn pcg_output_is_uniform_by_chi_square() {
        let (chi2, n) = chi_square((0u32..1 << 18).map(|i| f64::from(pcg(i)) / 4_294_967_296.0), 256);
        assert!(chi2 < CHI2_LIMIT_255, "χ² = {chi2:.1} over {n} sequential inputs");
        // Low bits too: the hash must not leave them patterned.
        let (chi2, _) = chi_square((0u32..1 << 18).map(|i| f64::from(pcg(i) & 0xff) / 256.0), 256);
        assert!(chi2 < CHI2_LIMIT_255, "χ² of the low byte = {chi2:.1}");
    }

    #[test]
    fn lattice_values_are_uniform_over_a_grid_including_far_away_cells() {
        for origin in [0i32, -1_000_000, 123_456_789] {
            let values = (0..512)
                .flat_map(|y| (0..512).map(move |x| (x, y)))
                .map(|(x, y)| f64::from(lattice(origin + x, origin + y)));
            let (chi2, n) = chi_square(values, 256);
            assert!(
                chi2 < CHI2_LIMIT_255,
                "χ² = {chi2:.1} over {n} lattice points from {origin}"
            );
        }
    }

    #[test]
    fn a_broken_hash_fails_the_uniformity_test() {
        // The test must be able to fail: the identity "hash" of small inputs is far from uniform.
        let (chi2, _) = chi_square((0u32..1 << 18).map(|i| f64::from(i) / 4_294_967_296.0), 256);
        assert!(chi2 > CHI2_LIMIT_255 * 100.0, "χ² = {chi2}");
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
