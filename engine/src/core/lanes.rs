//! f64 arithmetic written once for one value and for SIMD lanes: the
//! [`Lanes`] trait over `f64` and `wide`'s `f64x2` and `f64x8` (SSE2
//! registers on baseline x86-64, AVX or NEON where the target has them).
//! [`super::trig::sin_lanes`] is generic over it, so a batch of motion
//! terms computes the very same roundings as the terms one by one.

use std::ops::{Add, Mul, Neg, Sub};

use wide::{f64x2, f64x8};

/// A value or a vector of values with the few operations the motion kernels use.
pub trait Lanes: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self> {
    /// Every lane `v`.
    fn splat(v: f64) -> Self;
    /// Each lane clamped into `[lo, hi]`; NaN stays NaN.
    fn clamp_to(self, lo: f64, hi: f64) -> Self;
    /// |v| per lane.
    fn abs(self) -> Self;
    /// q rounded to the nearest whole number (ties to even) per lane, as
    /// `(q + 1.5·2⁵²) − 1.5·2⁵²`: no integer conversion, which SSE2 lacks
    /// for packed f64. Exact for |q| < 2⁵¹; beyond, a nearby whole number.
    fn round_small(self) -> Self;
}

/// 1.5 · 2⁵²: adding and removing it rounds to a whole number.
const ROUNDER: f64 = 6_755_399_441_055_744.0;

impl Lanes for f64 {
    #[inline]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline]
    fn clamp_to(self, lo: f64, hi: f64) -> Self {
        self.clamp(lo, hi)
    }
    #[inline]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline]
    fn round_small(self) -> Self {
        (self + ROUNDER) - ROUNDER
    }
}

macro_rules! simd_lanes {
    ($t:ty) => {
        impl Lanes for $t {
            #[inline]
            fn splat(v: f64) -> Self {
                <$t>::splat(v)
            }
            #[inline]
            fn clamp_to(self, lo: f64, hi: f64) -> Self {
                self.fast_clamp(<$t>::splat(lo), <$t>::splat(hi))
            }
            #[inline]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline]
            fn round_small(self) -> Self {
                let r = <$t>::splat(ROUNDER);
                (self + r) - r
            }
        }
    };
}

simd_lanes!(f64x2);
simd_lanes!(f64x8);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_to_the_nearest_whole_number_below_two_to_the_51() {
        let exact_below = 2f64.powi(51);
        let mut values = vec![0.0, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, -2.5, 0.499_999_999_999, -1e-300];
        values.extend([exact_below - 1.0, -(exact_below - 1.0), 1e15 + 0.5, -1e15 - 0.25]);
        for i in 0..10_000 {
            values.push((f64::from(i) - 5_000.0) * 0.123_456_789);
        }
        for chunk in values.chunks(8) {
            let mut lanes = [0.0; 8];
            lanes[..chunk.len()].copy_from_slice(chunk);
            let rounded = f64x8::from(lanes).round_small().to_array();
            for (&q, &r) in lanes.iter().zip(&rounded) {
                assert_eq!(r, q.round_ties_even(), "round({q})");
                assert_eq!(r.to_bits(), q.round_small().to_bits(), "round({q}) scalar");
            }
        }
        assert_eq!(f64x2::from([-3.5, 7.0]).abs().to_array(), [3.5, 7.0]);
    }

    #[test]
    fn clamp_keeps_nan_and_bounds_the_rest() {
        let v = f64x2::from([f64::NAN, 7.0]).clamp_to(0.0, 1.0).to_array();
        assert!(v[0].is_nan());
        assert_eq!(v[1], 1.0);
        assert!(f64::NAN.clamp_to(0.0, 1.0).is_nan());
        assert_eq!((-3.0f64).clamp_to(0.0, 1.0), 0.0);
    }
}
