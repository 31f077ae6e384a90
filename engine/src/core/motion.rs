//! Motion as data: wander, spin, orbit and colour cycles, each a component with
//! its own system. Every system evaluates its closed form at
//! [`Time::seconds`] in f64, reducing angles with [`phase`] before narrowing
//! to f32, so motion is exact and the same at any time however it is reached.
//! A system writes a component only when its value changes, so change
//! detection downstream (uploads, skipped frames) sees real changes only.

use bevy_ecs::prelude::*;
use glam::{DVec3, Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::components::{PointLight, Transform};
use super::time::{Time, phase};
use super::trig::{sin_cos_half, sin_reduced};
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
        self.amplitude * sin_reduced(phase(t, self.rate, self.phase))
    }
}

/// Sums of sines per axis added to `origin`: the sphere's unpredictable path.
#[derive(Component, Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    pub fn position_at(&self, t: f64) -> DVec3 {
        let sum = |terms: &[SineTerm]| terms.iter().map(|s| s.at(t)).sum::<f64>();
        self.origin.as_dvec3() + DVec3::new(sum(&self.axes[0]), sum(&self.axes[1]), sum(&self.axes[2]))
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

/// Rotation about `axis` by `rate · t + phase`.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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

    /// Orientation at `t`. The angle is reduced mod 2π in f64 first.
    pub fn rotation_at(&self, t: f64) -> Quat {
        let axis = self.axis.as_dvec3().try_normalize().unwrap_or(glam::DVec3::Y);
        // from_axis_angle, with the half angle's sine and cosine from the reduced phase.
        let (s, c) = sin_cos_half(0.5 * phase(t, self.rate, self.phase));
        let v = axis * s;
        glam::DQuat::from_xyzw(v.x, v.y, v.z, c).as_quat()
    }
}

/// Circular motion in a horizontal plane: `centre + (r cos(ωt+φ), h, r sin(ωt+φ))`.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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

/// Runs `body` for each item of a query, in parallel from [`PARALLEL_FROM`] items.
#[macro_export]
macro_rules! for_each_item {
    ($query:expr, $count:expr, |$item:pat_param| $body:block) => {
        if $count >= $crate::core::motion::PARALLEL_FROM {
            $query.par_iter_mut().for_each(|$item| $body);
        } else {
            for $item in $query.iter_mut() $body
        }
    };
}

// Each motion system evaluates its closed form per entity and assigns only on
// change, so `Changed<Transform>` means something.

/// Moves [`Wander`] entities' translation.
pub fn wander_system(time: Res<Time>, mut query: Query<(&Wander, &mut Transform)>) {
    let t = time.seconds;
    crate::for_each_item!(query, query.iter().len(), |(wander, mut transform)| {
        let p = wander.position_at(t).as_vec3();
        if transform.translation != p {
            transform.translation = p;
        }
    });
}

/// Turns [`Spin`] entities.
pub fn spin_system(time: Res<Time>, mut query: Query<(&Spin, &mut Transform)>) {
    let t = time.seconds;
    crate::for_each_item!(query, query.iter().len(), |(spin, mut transform)| {
        let r = spin.rotation_at(t);
        if transform.rotation != r {
            transform.rotation = r;
        }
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
