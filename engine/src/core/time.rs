//! Scene time as f64 seconds, and the clocks that drive it.
//!
//! Every moving quantity is a closed-form function of [`Time::seconds`], never
//! accumulated step by step, so the frame at time T is the same whichever way
//! the clock got there. Angles sent to the GPU are reduced with [`phase`] in
//! f64 first, so no f32 ever holds a large time (the original's point 7).

use std::f64::consts::TAU;
use std::time::Instant;

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

/// The current scene time.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Seconds since the scene's start.
    pub seconds: f64,
    /// Seconds since the previous update (0 on the first).
    pub delta: f64,
    /// How many updates have run.
    pub ticks: u64,
}

/// Where [`Time`] comes from.
#[derive(Resource, Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    /// `offset` plus the wall clock since `start`, times `scale` (the interactive window).
    Real {
        /// When the clock (re)started.
        start: Instant,
        /// Speed factor.
        scale: f64,
        /// Scene time at `start`.
        offset: f64,
    },
    /// Update n is at `start + n * step` (headless animation): a product, not a
    /// running sum, so frame n's time has no accumulated rounding.
    Fixed {
        /// Time of the first update.
        start: f64,
        /// Seconds per update.
        step: f64,
    },
    /// Time changes only when set with [`Time::set_seconds`] (tests, `render --time`).
    Manual,
}

impl Clock {
    /// A real-time clock that continues from scene time `from`.
    pub fn real_from(from: f64) -> Self {
        Clock::Real {
            start: Instant::now(),
            scale: 1.0,
            offset: from,
        }
    }

    /// Whether time stands still.
    pub fn is_paused(&self) -> bool {
        matches!(self, Clock::Manual)
    }
}

impl Time {
    /// Sets the time directly (with [`Clock::Manual`], it stays there).
    pub fn set_seconds(&mut self, seconds: f64) {
        self.delta = seconds - self.seconds;
        self.seconds = seconds;
    }
}

/// `(rate * t + offset) mod 2π`, in f64: the angle of a periodic term, reduced
/// before it is narrowed to f32 anywhere.
///
/// `x − ⌊x / 2π⌋·2π` rather than `rem_euclid`: the same result to the rounding
/// of `x` itself (at x = 10⁹, one ulp is 1.2 × 10⁻⁷ rad either way) at a
/// fraction of the cost (`rem_euclid` is a libm `fmod`); clamped into [0, 2π).
pub fn phase(t: f64, rate: f64, offset: f64) -> f64 {
    let x = rate * t + offset;
    // A multiply by 1/2π, not a divide: the quotient may round differently by an
    // ulp right at a multiple of 2π, which the clamp below absorbs.
    let r = x - floor(x * (1.0 / TAU)) * TAU;
    if (0.0..TAU).contains(&r) {
        r
    } else {
        r.clamp(0.0, TAU.next_down())
    }
}

/// ⌊q⌋ by truncation: `f64::floor` is a libm call on baseline x86-64 (no
/// SSE4.1), this is one conversion each way. Exact for |q| < 2⁶³; beyond,
/// the cast saturates and [`phase`]'s clamp keeps the result in range.
#[inline]
fn floor(q: f64) -> f64 {
    let t = q as i64 as f64;
    if t > q { t - 1.0 } else { t }
}

/// Sets [`Time`] from the [`Clock`]. Runs first in the update schedule.
pub fn advance_time(clock: Res<Clock>, mut time: ResMut<Time>) {
    let next = match *clock {
        Clock::Real { start, scale, offset } => offset + start.elapsed().as_secs_f64() * scale,
        Clock::Fixed { start, step } => start + time.ticks as f64 * step,
        Clock::Manual => {
            // Set from outside; `set_seconds` already recorded the delta.
            time.ticks += 1;
            return;
        }
    };
    time.delta = if time.ticks == 0 { 0.0 } else { next - time.seconds };
    time.seconds = next;
    time.ticks += 1;
}

/// The ripple's phase as the GPU receives it: `(speed · t) mod 2π`, reduced in
/// f64 and only then narrowed to f32.
pub fn ripple_phase(t: f64, speed: f32) -> f32 {
    phase(t, f64::from(speed), 0.0) as f32
}
