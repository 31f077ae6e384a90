//! Sines of the motion systems' angles, in f64, for one angle or for SIMD
//! lanes of them ([`Lanes`]): the hot path of [`super::motion`]. libm's `sin`
//! spends most of its time on a general range reduction and a branchy
//! kernel; here an angle is reduced by the nearest whole number of turns
//! (in f64, so 10⁹ s of motion keep their precision), folded into
//! [−π/2, π/2] without a branch, and given to an odd minimax polynomial of
//! degree 11 (error below 1.4 × 10⁻¹¹ there, 4 000 times finer than an
//! f32's rounding, where every position ends) evaluated by Estrin's scheme.
//! The same operations serve `f64` and `wide`'s vectors, so a batch of
//! terms equals the terms one by one, bit for bit. Agreement with libm is
//! tested.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use wide::f64x2;

use super::lanes::Lanes;

/// sin x ≈ x · Σ cₖ x²ᵏ on [−π/2, π/2], k = 0 … 5: a minimax fit (Lawson's
/// iteration on 40 000 points), worst absolute error 1.33 × 10⁻¹¹ in f64.
/// One degree more (error 2.3 × 10⁻¹³) cost 15 % more time in `cargo bench
/// -p engine --bench motion`.
const COEFFICIENTS: [f64; 6] = [
    0.999_999_999_889_844_1,
    -0.166_666_665_414_357_32,
    0.008_333_329_264_379_033,
    -0.000_198_407_028_543_297_34,
    2.751_885_525_786_868e-6,
    -2.379_470_726_010_524e-8,
];

/// sin(x) for |x| ≤ π/2: x · p(x²), p by Estrin's scheme (pairs of
/// coefficients, then pairs of pairs with x⁴), whose longest chain of
/// dependent operations is half of Horner's.
#[inline]
fn sin_folded<L: Lanes>(x: L) -> L {
    let c = |k: usize| L::splat(COEFFICIENTS[k]);
    // Plain multiplies and adds: `mul_add` is a libm call on baseline x86-64 (no FMA).
    let u = x * x;
    let u2 = u * u;
    let u4 = u2 * u2;
    let low = (c(0) + c(1) * u) + (c(2) + c(3) * u) * u2;
    let high = c(4) + c(5) * u;
    x * (low + high * u4)
}

/// x reduced by the nearest whole number of turns into [−π, π] (clamped: past
/// 2⁵¹ turns, where one ulp of x is already more than a radian, the rounding
/// is no longer exact, but the result stays in range).
#[inline]
fn reduce<L: Lanes>(x: L) -> L {
    let turns = (x * L::splat(1.0 / TAU)).round_small();
    (x - turns * L::splat(TAU)).clamp_to(-PI, PI)
}

/// y in [−π, π] folded into [−π/2, π/2] with the same sine: sin y = sin(±π − y)
/// for |y| > π/2, and 2·clamp(y) − y is y inside and ±π − y outside.
#[inline]
fn fold<L: Lanes>(y: L) -> L {
    L::splat(2.0) * y.clamp_to(-FRAC_PI_2, FRAC_PI_2) - y
}

/// sin x of each lane, for any finite angle x (NaN for infinite or NaN x).
#[inline]
pub fn sin_lanes<L: Lanes>(x: L) -> L {
    sin_folded(fold(reduce(x)))
}

/// sin x, for any finite angle x: [`sin_lanes`] of one value.
#[inline]
pub fn sin(x: f64) -> f64 {
    sin_lanes(x)
}

/// (sin x, cos x): both polynomials in one SIMD register, with
/// cos y = sin(π/2 − |y|) for the reduced y (already in [−π/2, π/2]).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    let y = reduce(x);
    let [s, c] = sin_folded(f64x2::from([fold(y), FRAC_PI_2 - y.abs()])).to_array();
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Worst |error| against libm over `n` angles spread across `[lo, hi)`.
    fn worst(n: u32, lo: f64, hi: f64, f: impl Fn(f64) -> (f64, f64)) -> f64 {
        (0..n)
            .map(|i| {
                let x = lo + (hi - lo) * (f64::from(i) + 0.5) / f64::from(n);
                let (mine, libm) = f(x);
                (mine - libm).abs()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn sin_matches_libm_over_several_turns() {
        let e = worst(1_000_000, -4.0 * TAU, 4.0 * TAU, |x| (sin(x), x.sin()));
        assert!(e < 2e-11, "worst |error| {e:e}");
        // The ends and the folds.
        for x in [0.0, FRAC_PI_2, -FRAC_PI_2, PI, -PI, 1.5 * PI, TAU.next_down(), TAU] {
            assert!((sin(x) - x.sin()).abs() < 2e-11, "{x}");
        }
        assert_eq!(sin(0.0), 0.0);
    }

    #[test]
    fn sin_of_large_angles_is_as_exact_as_their_reduction() {
        // At x ≈ 10⁹ one ulp of x is 1.2 × 10⁻⁷: the reduction inherits that,
        // the kernel adds nothing visible.
        let e = worst(100_000, 1e9, 1e9 + 1e3, |x| (sin(x), x.sin()));
        assert!(e < 3e-7, "worst |error| {e:e}");
        // Past 2⁵¹ turns the result is still a sine value, and NaN stays NaN.
        for x in [1e17, -3e20, f64::MAX] {
            assert!(sin(x).abs() <= 1.0 + 1e-12, "{x}");
        }
        assert!(sin(f64::NAN).is_nan() && sin(f64::INFINITY).is_nan());
    }

    #[test]
    fn cos_matches_libm_and_lanes_match_one_by_one() {
        let e = worst(200_000, -2.0 * TAU, 2.0 * TAU, |x| (sin_cos(x).1, x.cos()));
        assert!(e < 2e-11, "worst |error| {e:e}");
        let e = worst(200_000, -2.0 * TAU, 2.0 * TAU, |x| (sin_cos(x).0, sin(x)));
        assert_eq!(e, 0.0, "sin_cos's sine is sin's");
        let xs: [f64; 8] = std::array::from_fn(|i| (i as f64 - 3.5) * 1.7e3 + 0.123);
        let lanes = sin_lanes(wide::f64x8::from(xs)).to_array();
        for (x, s) in xs.iter().zip(lanes) {
            assert_eq!(s.to_bits(), sin(*x).to_bits(), "lane {x}");
        }
    }
}
