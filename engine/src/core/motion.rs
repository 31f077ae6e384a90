//! Motion as data: wander, spin, orbit and colour cycles, each a component with
//! its own system. Every system evaluates its closed form at
//! [`Time::seconds`] in f64, reducing angles with [`phase`] before narrowing
//! to f32, so motion is exact and the same at any time however it is reached.
//! A system writes a component only when its value changes, so change
//! detection downstream (uploads, skipped frames) sees real changes only.

use bevy_ecs::prelude::*;
use glam::{DVec3, Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::columns::{for_each_table, write_column};
use super::components::{PointLight, Transform};
use super::time::{Time, phase};
use super::trig::{sin, sin_cos};
use super::wander_lanes::{TermPair, WanderLanes};
use crate::error::SceneError;

/// One term `amplitude · sin(rate · t + phase)`; checked finite as it is read.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawSineTerm")]
pub struct SineTerm {
    /// Amplitude, world units.
    pub amplitude: f64,
    /// Angular rate, radians per second.
    pub rate: f64,
    /// Phase offset, radians.
    pub phase: f64,
}

/// [`SineTerm`] as written in a file, before its check.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSineTerm {
    amplitude: f64,
    rate: f64,
    phase: f64,
}

impl TryFrom<RawSineTerm> for SineTerm {
    type Error = SceneError;
    fn try_from(r: RawSineTerm) -> Result<Self, SceneError> {
        let t = SineTerm::new(r.amplitude, r.rate, r.phase);
        t.validate()?;
        Ok(t)
    }
}

/// Most sine terms per axis of a [`Wander`].
pub const MAX_WANDER_TERMS: usize = 64;

/// Terms a [`Wander`] axis holds inline, in the component itself: the
/// seed's three and the spawner's two need no heap allocation, so evaluating
/// many entities reads one contiguous table row each.
pub const INLINE_WANDER_TERMS: usize = 4;

/// One axis's sine terms: up to [`INLINE_WANDER_TERMS`] inline, more (a
/// scene file may give up to [`MAX_WANDER_TERMS`]) on the heap.
pub type WanderTerms = smallvec::SmallVec<[SineTerm; INLINE_WANDER_TERMS]>;

impl SineTerm {
    /// Checks every parameter is finite.
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::finite("wander.amplitude", self.amplitude)?;
        SceneError::finite("wander.rate", self.rate)?;
        SceneError::finite("wander.phase", self.phase)
    }

    /// A term.
    pub const fn new(amplitude: f64, rate: f64, phase: f64) -> Self {
        Self { amplitude, rate, phase }
    }

    /// Its value at time `t`.
    pub fn at(&self, t: f64) -> f64 {
        self.amplitude * sin(self.rate * t + self.phase)
    }
}

/// Sums of sines per axis added to `origin`: the sphere's unpredictable path.
///
/// Each `Wander` brings a [`WanderLanes`], the same terms laid out for SIMD,
/// which [`wander_system`] reads.
#[derive(Component, Debug, Clone, PartialEq, Serialize, Deserialize)]
#[component(summary_tick)]
#[require(WanderLanes)]
#[serde(deny_unknown_fields)]
pub struct Wander {
    /// Centre of the motion (default the origin; a scene file adds the entity's position).
    #[serde(default)]
    pub origin: Vec3,
    /// Terms for x, y and z.
    pub axes: [WanderTerms; 3],
}

impl Wander {
    /// The original program's path: x = 2 sin t + 1.5 sin 1.73t + sin 0.73t,
    /// and y, z the same rates with its phases.
    pub fn seed() -> Self {
        let terms = |p: [f64; 3]| {
            WanderTerms::from_slice(&[
                SineTerm::new(2.0, 1.0, p[0]),
                SineTerm::new(1.5, 1.73, p[1]),
                SineTerm::new(1.0, 0.73, p[2]),
            ])
        };
        Self {
            origin: Vec3::ZERO,
            axes: [terms([0.0, 0.0, 0.0]), terms([1.0, 0.5, 1.2]), terms([2.0, 1.0, 0.3])],
        }
    }

    /// Position at time `t`, f64.
    ///
    /// Each axis's terms go two at a time through one SIMD register
    /// ([`TermPair`]: the spawner's six terms in 29 ns where one by one
    /// took 1.6 times as long on the two-core machine, `cargo bench -p
    /// engine --bench motion`); the sums keep their order, so the result
    /// equals the sum of [`SineTerm::at`] bit for bit. For many entities,
    /// [`WanderLanes::position_at`] gives the same bits without gathering
    /// the pairs first.
    pub fn position_at(&self, t: f64) -> DVec3 {
        let [x, y, z] = &self.axes;
        self.origin.as_dvec3() + DVec3::new(axis_sum(x, t), axis_sum(y, t), axis_sum(z, t))
    }

    /// Per-axis bound Σ|aᵢ| of the offset from `origin`.
    pub fn bound(&self) -> DVec3 {
        let b = |terms: &[SineTerm]| terms.iter().map(|s| s.amplitude.abs()).sum::<f64>();
        DVec3::new(b(&self.axes[0]), b(&self.axes[1]), b(&self.axes[2]))
    }

    /// Checks that every term is finite.
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::finite_vec3("wander.origin", self.origin)?;
        for axis in &self.axes {
            SceneError::count("wander.axes terms", axis.len() as u64, 0, MAX_WANDER_TERMS as u64)?;
            for term in axis {
                term.validate()?;
            }
        }
        Ok(())
    }
}

/// Σ aᵢ sin(ωᵢ t + φᵢ) over one axis's terms, two at a time in one SSE2
/// register (`wide::f64x2`), summed in order as [`Iterator::sum`] would, so
/// it equals the sum of [`SineTerm::at`] bit for bit.
#[inline]
fn axis_sum(terms: &[SineTerm], t: f64) -> f64 {
    let mut sum = -0.0;
    let mut pairs = terms.chunks_exact(2);
    for pair in &mut pairs {
        let [a, b] = TermPair::new(&pair[0], &pair[1]).at(t);
        sum = sum + a + b;
    }
    for term in pairs.remainder() {
        sum += term.at(t);
    }
    sum
}

/// Rotation about `axis` by `rate · t + phase`.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[component(summary_tick)]
#[serde(deny_unknown_fields)]
pub struct Spin {
    /// Rotation axis (normalised when used).
    pub axis: Vec3,
    /// Radians per second.
    pub rate: f64,
    /// Angle at t = 0, radians.
    pub phase: f64,
}

impl Spin {
    /// Checks the axis and rates are finite (a zero axis falls back to +Y).
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::finite_vec3("spin.axis", self.axis)?;
        SceneError::finite("spin.rate", self.rate)?;
        SceneError::finite("spin.phase", self.phase)
    }

    /// Orientation at `t`. The half angle is reduced mod 2π in f64 first.
    ///
    /// The axis is normalised in f32, as it is given: its direction then
    /// errs by an f32 rounding (about 10⁻⁷ rad), which does not grow with
    /// t, where f64's square root and division had been a third of the
    /// spin's time per sphere (`cargo bench -p engine --bench motion`).
    pub fn rotation_at(&self, t: f64) -> Quat {
        let axis = self.axis.try_normalize().unwrap_or(Vec3::Y);
        // from_axis_angle: the half angle (halving is exact in f64) reduced
        // by whole turns inside `sin_cos`, as precise as reducing the angle.
        let (s, c) = sin_cos(0.5 * (self.rate * t + self.phase));
        let v = axis * s as f32;
        Quat::from_xyzw(v.x, v.y, v.z, c as f32)
    }
}

/// Circular motion in a horizontal plane: `centre + (r cos(ωt+φ), h, r sin(ωt+φ))`.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[component(summary_tick)]
#[serde(deny_unknown_fields)]
pub struct Orbit {
    /// Centre of the circle (its height is added to `height`).
    pub centre: Vec3,
    /// Radius, world units.
    pub radius: f64,
    /// Height above `centre`.
    pub height: f64,
    /// ω, radians per second; negative orbits the other way.
    pub angular_speed: f64,
    /// φ, radians.
    pub phase: f64,
}

impl Orbit {
    /// Checks every parameter is finite and the radius is not negative.
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::finite_vec3("orbit.centre", self.centre)?;
        SceneError::finite("orbit.radius", self.radius)?;
        SceneError::finite("orbit.height", self.height)?;
        SceneError::finite("orbit.angular_speed", self.angular_speed)?;
        SceneError::finite("orbit.phase", self.phase)?;
        if self.radius < 0.0 {
            return Err(SceneError::Inconsistent {
                field: "orbit.radius",
                detail: format!("{} must not be negative", self.radius),
            });
        }
        Ok(())
    }

    /// Position at `t`, f64.
    pub fn position_at(&self, t: f64) -> DVec3 {
        let a = phase(t, self.angular_speed, self.phase);
        self.centre.as_dvec3() + DVec3::new(self.radius * a.cos(), self.height, self.radius * a.sin())
    }
}

/// A light colour cycling per channel: `mean + amplitude · sin(rate · t + phaseₖ)`.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[component(summary_tick)]
#[serde(deny_unknown_fields)]
pub struct ColorCycle {
    /// Radians per second.
    pub rate: f64,
    /// Phase per channel (r, g, b), radians.
    pub phases: [f64; 3],
    /// Mean value.
    pub mean: f64,
    /// Amplitude.
    pub amplitude: f64,
}

impl ColorCycle {
    /// The original's cycle, `½(sin(t + βₖ) + 1)`.
    pub fn half_sine(phases: [f64; 3]) -> Self {
        Self {
            rate: 1.0,
            phases,
            mean: 0.5,
            amplitude: 0.5,
        }
    }

    /// Checks every parameter is finite.
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::finite("color_cycle.rate", self.rate)?;
        SceneError::finite("color_cycle.mean", self.mean)?;
        SceneError::finite("color_cycle.amplitude", self.amplitude)?;
        for p in self.phases {
            SceneError::finite("color_cycle.phases", p)?;
        }
        Ok(())
    }

    /// Colour at `t`.
    pub fn color_at(&self, t: f64) -> Vec3 {
        let c = |p: f64| (self.mean + self.amplitude * phase(t, self.rate, p).sin()) as f32;
        Vec3::new(c(self.phases[0]), c(self.phases[1]), c(self.phases[2]))
    }
}

/// From this many entities a motion system runs in parallel (`par_iter_mut`
/// over bevy's compute pool). Below it the tasks cost more than they save:
/// measured with `cargo bench -p engine --bench ecs_update` on 2 cores, one
/// sphere takes 2.6 µs sequential and 30 µs parallel, 100 000 take 32 ms
/// sequential and 19 ms parallel.
pub const PARALLEL_FROM: usize = 256;

/// Batches per compute-pool thread of a parallel motion system. Bevy's
/// default is one: each thread takes one share, so the slowest thread holds
/// up the system. With four, a thread done early takes another batch. The
/// ECS update of 100 000 spheres on the H100 machine's 16 cores (`cargo bench
/// -p engine --bench ecs_update`, 2026-12-21): 1.01 / 1.03 ms with one,
/// 1.06 / 0.85 with two, **0.82 / 0.83** with four, 0.92 / 0.85 with eight,
/// 1.08 / 0.98 with sixteen; pinned to two of its cores 2.81 / 2.96 ms with
/// one against 2.92 / 3.00 with four (docs/perf/h100-issue13.md).
pub const BATCHES_PER_THREAD: usize = 4;

/// Runs `body` for each item of a query, in parallel from [`PARALLEL_FROM`]
/// items, in [`BATCHES_PER_THREAD`] batches per thread.
#[macro_export]
macro_rules! for_each_item {
    ($query:expr, $count:expr, |$item:pat_param| $body:block) => {
        if $count >= $crate::core::motion::PARALLEL_FROM {
            $query
                .par_iter_mut()
                .batching_strategy(
                    bevy_ecs::batching::BatchingStrategy::new()
                        .batches_per_thread($crate::core::motion::BATCHES_PER_THREAD),
                )
                .for_each(|$item| $body);
        } else {
            for $item in $query.iter_mut() $body
        }
    };
}

// Each motion system evaluates its closed form per entity and assigns only on
// change, so `Changed<Transform>` means something.

/// Moves [`Wander`] entities' translation, from their [`WanderLanes`]
/// ([`super::wander_lanes::pack_wander_lanes`] runs first). An entity whose
/// `Wander` was removed keeps its lanes but is no longer moved.
pub fn wander_system(time: Res<Time>, mut query: Query<(&WanderLanes, &mut Transform), With<Wander>>) {
    let t = time.seconds;
    for_each_table(&mut query, |(lanes, transforms)| {
        write_column(transforms, |rows| {
            for (k, lanes) in lanes[rows.range()].iter().enumerate() {
                rows.set(
                    k,
                    |transform| &mut transform.translation,
                    lanes.position_at(t).as_vec3(),
                );
            }
        });
    });
}

/// Turns [`Spin`] entities.
pub fn spin_system(time: Res<Time>, mut query: Query<(&Spin, &mut Transform)>) {
    let t = time.seconds;
    for_each_table(&mut query, |(spins, transforms)| {
        write_column(transforms, |rows| {
            for (k, spin) in spins[rows.range()].iter().enumerate() {
                rows.set(k, |transform| &mut transform.rotation, spin.rotation_at(t));
            }
        });
    });
}

/// Moves [`Orbit`] entities' translation.
pub fn orbit_system(time: Res<Time>, mut query: Query<(&Orbit, &mut Transform)>) {
    let t = time.seconds;
    crate::for_each_item!(query, query.iter().len(), |(orbit, mut transform)| {
        let p = orbit.position_at(t).as_vec3();
        if transform.translation != p {
            transform.translation = p;
        }
    });
}

/// Sets the colour of lights with a [`ColorCycle`].
pub fn color_cycle_system(time: Res<Time>, mut query: Query<(&ColorCycle, &mut PointLight)>) {
    let t = time.seconds;
    crate::for_each_item!(query, query.iter().len(), |(cycle, mut light)| {
        let c = cycle.color_at(t);
        if light.color != c {
            light.color = c;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sum term by term, as a reader of [`SineTerm::at`] would write it.
    fn one_by_one(w: &Wander, t: f64) -> DVec3 {
        let axis = |a: usize| w.axes[a].iter().map(|s| s.at(t)).sum::<f64>();
        w.origin.as_dvec3() + DVec3::new(axis(0), axis(1), axis(2))
    }

    #[test]
    fn wander_in_pairs_and_its_packed_lanes_equal_the_terms_one_by_one_bit_for_bit() {
        let terms = |n: usize, k: f64| -> WanderTerms {
            (0..n)
                .map(|i| SineTerm::new(0.5 + i as f64 * 0.1, 0.3 + k + i as f64 * 0.77, i as f64 * 1.9 - k))
                .collect()
        };
        let mut wanders: Vec<Wander> = (0..500).map(|i| crate::core::spawner::spawned_sphere(i).2).collect();
        wanders.push(Wander::seed());
        // Odd counts, an empty axis, and more terms than are kept inline.
        wanders.push(Wander {
            origin: Vec3::new(1.0, -2.0, 0.5),
            axes: [terms(1, 0.1), terms(0, 0.0), terms(7, 0.3)],
        });
        for k in 0..200 {
            let n = 3 + k % 6;
            let f = k as f64 * 0.37;
            wanders.push(Wander {
                origin: Vec3::ZERO,
                axes: [terms(n, f), terms(n + 1, f + 0.1), terms(9 - n, f + 0.2)],
            });
        }
        // Every count from 0 to 11 an axis, beside a −0 origin.
        for n in 0..12 {
            let f = n as f64 * 0.37;
            wanders.push(Wander {
                origin: Vec3::new(-0.0, 1.5, -2.0),
                axes: [terms(n, f), terms(11 - n, f + 0.1), terms(n % 3, f + 0.2)],
            });
        }
        // One term an axis at most (two pairs for three axes), as in the field.
        for (k, counts) in [[1, 1, 1], [1, 0, 1], [0, 1, 1], [1, 1, 0], [0, 0, 1], [0, 0, 0]]
            .iter()
            .enumerate()
        {
            let f = k as f64 * 0.61;
            wanders.push(Wander {
                origin: Vec3::new(0.25, -0.0, 3.0),
                axes: counts.map(|n| terms(n, f)),
            });
        }
        // A lone term whose value is −0 (phase −0 at t = 0): the lanes' pad must keep its sign.
        wanders.push(Wander {
            origin: Vec3::new(-0.0, -0.0, 0.0),
            axes: [
                [SineTerm::new(1.0, 1.0, -0.0)].into_iter().collect(),
                terms(0, 0.0),
                terms(1, 0.0),
            ],
        });
        for t in [0.0, -3.25, 1.3, 1e3 + 0.7, 1e6 + 0.1, 1e9] {
            for w in &wanders {
                let want = one_by_one(w, t).to_array().map(f64::to_bits);
                let lanes = WanderLanes::new(w).position_at(t);
                for got in [w.position_at(t), lanes] {
                    assert_eq!(got.to_array().map(f64::to_bits), want, "t = {t}: {w:?}");
                }
            }
        }
    }

    #[test]
    fn wander_matches_libm_to_the_rounding_of_its_angles() {
        for i in 0..200 {
            let w = crate::core::spawner::spawned_sphere(i).2;
            for t in [0.5, 1e3, 1e6] {
                let libm = |a: usize| {
                    w.axes[a]
                        .iter()
                        .map(|s| s.amplitude * (s.rate * t + s.phase).sin())
                        .sum::<f64>()
                };
                let want = w.origin.as_dvec3() + DVec3::new(libm(0), libm(1), libm(2));
                // libm reduces the f64 angle exactly, the kernel by whole turns of
                // the f64 2π (off by 2.4e-16 a turn), and its polynomial is off by
                // up to 1.33e-11: 2e-11 plus 4e-16 per radian.
                let bound = |a: usize| {
                    w.axes[a]
                        .iter()
                        .map(|s| s.amplitude.abs() * (2e-11 + 4e-16 * (s.rate * t + s.phase).abs()))
                        .sum::<f64>()
                };
                let e = w.position_at(t) - want;
                for (a, e) in e.to_array().into_iter().enumerate() {
                    assert!(
                        e.abs() <= bound(a),
                        "sphere {i} at t = {t}, axis {a}: off by {e:e} > {:e}",
                        bound(a)
                    );
                }
            }
        }
    }
}
