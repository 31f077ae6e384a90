//! Sine and cosine of an angle already reduced to [0, 2π) by
//! [`super::time::phase`]: the motion systems' hot path. libm's `sin` spends
//! most of its time on a general range reduction these angles don't need;
//! here the angle is folded into [−π/2, π/2] without a branch and a Taylor
//! polynomial to x¹⁹ (truncation error below 3 × 10⁻¹⁶ there) is evaluated
//! by Horner's rule. Agreement with libm to a few ulps is tested.

use std::f64::consts::{FRAC_PI_2, PI};

/// (−1)ᵏ / (2k + 1)! for k = 0 … 9.
const COEFFICIENTS: [f64; 10] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5_040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
    -1.0 / 121_645_100_408_832_000.0,
];

/// sin(x) for |x| ≤ π/2.
#[inline]
fn sin_folded(x: f64) -> f64 {
    let x2 = x * x;
    let mut p = COEFFICIENTS[9];
    // Plain multiply-adds: `mul_add` is a libm call on baseline x86-64 (no FMA).
    for c in COEFFICIENTS[..9].iter().rev() {
        p = p * x2 + *c;
    }
    x * p
}

/// sin(r) for r in [0, 2π) (as [`super::time::phase`] returns; other values
/// are clamped into that range first).
#[inline]
pub fn sin_reduced(r: f64) -> f64 {
    // sin r = −sin(r − π), with r − π in [−π, π); then sin y = sin(±π − y)
    // folds |y| > π/2 back: 2·clamp(y) − y is y inside and ±π − y outside.
    let y = r.clamp(0.0, 2.0 * PI) - PI;
    let folded = 2.0 * y.clamp(-FRAC_PI_2, FRAC_PI_2) - y;
    -sin_folded(folded)
}

/// (sin r, cos r) for r in [0, π) (a half angle of a reduced phase).
#[inline]
pub fn sin_cos_half(r: f64) -> (f64, f64) {
    (sin_reduced(r), sin_reduced(r + FRAC_PI_2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sin_matches_libm_over_the_whole_period() {
        let n = 1_000_000;
        let mut worst = 0.0f64;
        for i in 0..n {
            let r = 2.0 * PI * (f64::from(i) + 0.5) / f64::from(n);
            worst = worst.max((sin_reduced(r) - r.sin()).abs());
        }
        assert!(worst < 2e-15, "worst |error| {worst:e}");
        // The ends and the folds.
        for r in [0.0, FRAC_PI_2, PI, 1.5 * PI, (2.0 * PI).next_down()] {
            assert!((sin_reduced(r) - r.sin()).abs() < 2e-15, "{r}");
        }
        assert_eq!(sin_reduced(0.0), 0.0);
    }

    #[test]
    fn cos_of_a_half_angle_matches_libm() {
        for i in 0..10_000 {
            let r = PI * f64::from(i) / 10_000.0;
            let (s, c) = sin_cos_half(r);
            assert!((s - r.sin()).abs() < 2e-15 && (c - r.cos()).abs() < 2e-15, "{r}");
        }
    }
}
