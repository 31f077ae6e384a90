//! The numerical stress report: the default scene advanced to large times, in
//! large jumps (time set directly) and in fine steps (a fixed-step clock),
//! with every moving quantity compared to its closed form evaluated directly
//! in f64 (no phase reduction: f64 `sin` reduces its own argument exactly).
//!
//! Beside each figure is what the original program's approach — time as f32
//! seconds, everything evaluated in f32 — gives at the same times, so the
//! table shows both the hazard and its fix. `game stress` prints it.

use glam::{DQuat, DVec3};

use crate::app::App;
use crate::core::CorePlugin;
use crate::core::components::{GlobalTransform, PointLight, Ripple, Transform};
use crate::core::motion::{ColorCycle, Orbit, Spin, Wander};
use crate::core::scene::{DefaultScene, spawn_default_scene};
use crate::core::time::{Clock, Time, ripple_phase};

/// How the world reached the time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Approach {
    /// Time set directly, at scattered offsets.
    Jump,
    /// A fixed-step clock stepping from the time.
    Steps,
}

/// The largest deviation of one quantity near one time.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StressRow {
    /// Scene time, seconds.
    pub time: f64,
    /// How it was reached.
    pub approach: Approach,
    /// What was measured.
    pub quantity: &'static str,
    /// Unit of the deviations.
    pub unit: &'static str,
    /// Largest |engine − f64 closed form|.
    pub engine: f64,
    /// Largest |f32-time evaluation − f64 closed form| (the original's way).
    pub f32_time: f64,
}

/// Settings of a stress run.
#[derive(Debug, Clone)]
pub struct StressOptions {
    /// Times to test.
    pub times: Vec<f64>,
    /// Samples per time in each approach.
    pub samples: u32,
    /// Step of the fixed-step approach, seconds.
    pub step: f64,
}

impl Default for StressOptions {
    fn default() -> Self {
        Self {
            times: vec![0.0, 1e3, 1e6, 1e9],
            samples: 600,
            step: 1.0 / 60.0,
        }
    }
}

fn wrap_angle(a: f64) -> f64 {
    a.sin().atan2(a.cos()).abs()
}

/// Angle between two rotations, radians.
fn quat_angle(a: DQuat, b: DQuat) -> f64 {
    let d = a * b.conjugate();
    2.0 * d.xyz().length().atan2(d.w.abs())
}

fn wander_f64(w: &Wander, t: f64) -> DVec3 {
    let s = |terms: &[crate::core::motion::SineTerm]| {
        terms
            .iter()
            .map(|k| k.amplitude * (k.rate * t + k.phase).sin())
            .sum::<f64>()
    };
    w.origin.as_dvec3() + DVec3::new(s(&w.axes[0]), s(&w.axes[1]), s(&w.axes[2]))
}

fn wander_f32(w: &Wander, t: f32) -> DVec3 {
    let s = |terms: &[crate::core::motion::SineTerm]| {
        terms
            .iter()
            .map(|k| k.amplitude as f32 * (k.rate as f32 * t + k.phase as f32).sin())
            .sum::<f32>()
    };
    (w.origin + glam::Vec3::new(s(&w.axes[0]), s(&w.axes[1]), s(&w.axes[2]))).as_dvec3()
}

fn spin_f64(s: &Spin, t: f64) -> DQuat {
    DQuat::from_axis_angle(s.axis.as_dvec3().normalize(), s.rate * t + s.phase)
}

fn orbit_f64(o: &Orbit, t: f64) -> DVec3 {
    let a = o.angular_speed * t + o.phase;
    o.centre.as_dvec3() + DVec3::new(o.radius * a.cos(), o.height, o.radius * a.sin())
}

fn orbit_f32(o: &Orbit, t: f32) -> DVec3 {
    let a = o.angular_speed as f32 * t + o.phase as f32;
    (o.centre + glam::Vec3::new(o.radius as f32 * a.cos(), o.height as f32, o.radius as f32 * a.sin())).as_dvec3()
}

/// Accumulates the worst deviations of each quantity at one time and approach.
#[derive(Default)]
struct Worst {
    rows: Vec<(&'static str, &'static str, f64, f64)>,
}

impl Worst {
    fn record(&mut self, quantity: &'static str, unit: &'static str, engine: f64, naive: f64) {
        match self.rows.iter_mut().find(|r| r.0 == quantity) {
            Some(r) => {
                r.2 = r.2.max(engine);
                r.3 = r.3.max(naive);
            }
            None => self.rows.push((quantity, unit, engine, naive)),
        }
    }
}

struct Probe {
    app: App,
    scene: DefaultScene,
    wander: Wander,
    spin: Spin,
    orbits: [Orbit; 2],
    cycles: [ColorCycle; 2],
    ripple: Ripple,
}

impl Probe {
    fn new() -> Self {
        let mut app = App::new();
        app.add_plugin(CorePlugin);
        let scene = spawn_default_scene(&mut app.world);
        let w = &app.world;
        let get = |e| (w.get::<Orbit>(e).copied(), w.get::<ColorCycle>(e).copied());
        let (o0, c0) = get(scene.lights[0]);
        let (o1, c1) = get(scene.lights[1]);
        Self {
            wander: w.get::<Wander>(scene.sphere).cloned().unwrap_or_else(Wander::seed),
            spin: w.get::<Spin>(scene.sphere).copied().unwrap_or(Spin {
                axis: glam::Vec3::Y,
                rate: 1.0,
                phase: 0.0,
            }),
            orbits: [o0, o1].map(|o| {
                o.unwrap_or(Orbit {
                    centre: glam::Vec3::ZERO,
                    radius: 5.0,
                    height: 5.0,
                    angular_speed: 1.0,
                    phase: 0.0,
                })
            }),
            cycles: [c0, c1].map(|c| c.unwrap_or(ColorCycle::half_sine([0.0; 3]))),
            ripple: *w.resource::<Ripple>(),
            app,
            scene,
        }
    }

    /// Compares the world's state (already at time `t`) with the closed forms.
    /// Returns the sphere's world centre (engine, reference) for step checks.
    fn measure(&self, t: f64, worst: &mut Worst) -> (DVec3, DVec3) {
        let w = &self.app.world;
        let t32 = t as f32;
        let transform = w.get::<Transform>(self.scene.sphere).copied().unwrap_or_default();
        let global = w.get::<GlobalTransform>(self.scene.sphere).copied().unwrap_or_default();

        let wander_ref = wander_f64(&self.wander, t);
        worst.record(
            "sphere wander offset",
            "world units",
            (transform.translation.as_dvec3() - wander_ref).length(),
            (wander_f32(&self.wander, t32) - wander_ref).length(),
        );
        let spin_ref = spin_f64(&self.spin, t);
        let naive_spin = glam::Quat::from_axis_angle(
            self.spin.axis.normalize(),
            self.spin.rate as f32 * t32 + self.spin.phase as f32,
        );
        worst.record(
            "sphere spin angle",
            "rad",
            quat_angle(transform.rotation.as_dquat(), spin_ref),
            quat_angle(naive_spin.as_dquat(), spin_ref),
        );
        let centre_ref = spin_ref * wander_ref;
        let naive_centre = naive_spin.as_dquat() * wander_f32(&self.wander, t32);
        let centre = global.translation().as_dvec3();
        worst.record(
            "sphere world centre (R·T)",
            "world units",
            (centre - centre_ref).length(),
            (naive_centre - centre_ref).length(),
        );

        for (i, light) in self.scene.lights.iter().enumerate() {
            let position = w
                .get::<GlobalTransform>(*light)
                .map(|g| g.translation().as_dvec3())
                .unwrap_or_default();
            let reference = orbit_f64(&self.orbits[i], t);
            worst.record(
                ["light 1 position", "light 2 position"][i],
                "world units",
                (position - reference).length(),
                (orbit_f32(&self.orbits[i], t32) - reference).length(),
            );
            let color = w
                .get::<PointLight>(*light)
                .map(|l| l.color.as_dvec3())
                .unwrap_or_default();
            let c = &self.cycles[i];
            let channel = |p: f64| c.mean + c.amplitude * (c.rate * t + p).sin();
            let reference = DVec3::new(channel(c.phases[0]), channel(c.phases[1]), channel(c.phases[2]));
            let naive = |p: f64| (c.mean as f32 + c.amplitude as f32 * (c.rate as f32 * t32 + p as f32).sin()) as f64;
            let naive = DVec3::new(naive(c.phases[0]), naive(c.phases[1]), naive(c.phases[2]));
            worst.record(
                ["light 1 colour", "light 2 colour"][i],
                "colour (0..1)",
                (color - reference).abs().max_element(),
                (naive - reference).abs().max_element(),
            );
        }
        let speed = f64::from(self.ripple.speed);
        let reference = speed * t;
        worst.record(
            "ripple phase sent to the GPU",
            "rad",
            wrap_angle(f64::from(ripple_phase(t, self.ripple.speed)) - reference),
            wrap_angle(f64::from(self.ripple.speed * t32) - reference),
        );
        (centre, centre_ref)
    }
}

/// Runs the stress test and returns one row per quantity, time and approach.
pub fn run(options: &StressOptions) -> Vec<StressRow> {
    let mut probe = Probe::new();
    let mut rows = Vec::new();
    for &time in &options.times {
        // Large jumps: straight to scattered times near `time`.
        let mut worst = Worst::default();
        probe.app.insert_resource(Clock::Manual);
        for k in 0..options.samples {
            let t = time + f64::from(k) * 0.377;
            probe.app.world.resource_mut::<Time>().set_seconds(t);
            probe.app.update();
            probe.measure(t, &mut worst);
        }
        push(&mut rows, time, Approach::Jump, worst);

        // Fine steps from `time`, checking each step's motion as well.
        let mut worst = Worst::default();
        probe.app.insert_resource(Clock::Fixed {
            start: time,
            step: options.step,
        });
        probe.app.world.insert_resource(Time::default());
        let mut previous: Option<(DVec3, DVec3)> = None;
        let mut previous32: Option<(DVec3, DVec3)> = None;
        for _ in 0..options.samples {
            probe.app.update();
            let t = probe.app.world.resource::<Time>().seconds;
            let (engine, reference) = probe.measure(t, &mut worst);
            let t32 = t as f32;
            let naive = glam::Quat::from_axis_angle(probe.spin.axis.normalize(), probe.spin.rate as f32 * t32)
                .as_dquat()
                * wander_f32(&probe.wander, t32);
            if let (Some((pe, pr)), Some((pn, _))) = (previous, previous32) {
                let step_ref = reference - pr;
                worst.record(
                    "sphere motion per step",
                    "world units",
                    ((engine - pe) - step_ref).length(),
                    ((naive - pn) - step_ref).length(),
                );
            }
            previous = Some((engine, reference));
            previous32 = Some((naive, reference));
        }
        push(&mut rows, time, Approach::Steps, worst);
    }
    rows
}

fn push(rows: &mut Vec<StressRow>, time: f64, approach: Approach, worst: Worst) {
    for (quantity, unit, engine, f32_time) in worst.rows {
        rows.push(StressRow {
            time,
            approach,
            quantity,
            unit,
            engine,
            f32_time,
        });
    }
}

/// The report as a Markdown table.
pub fn markdown(rows: &[StressRow]) -> String {
    let mut out = String::from(
        "| t (s) | reached by | quantity | unit | engine: worst deviation | f32 time (the original): worst deviation |\n| ---: | --- | --- | --- | ---: | ---: |\n",
    );
    for r in rows {
        out.push_str(&format!(
            "| {:.0e} | {} | {} | {} | {:.2e} | {:.2e} |\n",
            r.time,
            match r.approach {
                Approach::Jump => "jumps",
                Approach::Steps => "1/60 s steps",
            },
            r.quantity,
            r.unit,
            r.engine,
            r.f32_time
        ));
    }
    out
}

/// The worst engine deviation of any length (world units) and any angle (rad).
pub fn worst(rows: &[StressRow]) -> (f64, f64) {
    let max = |unit: &str| {
        rows.iter()
            .filter(|r| r.unit == unit)
            .map(|r| r.engine)
            .fold(0.0, f64::max)
    };
    (max("world units"), max("rad"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_a_billion_seconds_every_deviation_is_within_1e_5() {
        let rows = run(&StressOptions {
            times: vec![0.0, 1e9],
            samples: 60,
            step: 1.0 / 60.0,
        });
        let (length, angle) = worst(&rows);
        assert!(length <= 1e-5, "worst length deviation {length}:\n{}", markdown(&rows));
        assert!(angle <= 1e-5, "worst angle deviation {angle}:\n{}", markdown(&rows));
        // The comparison column must show the hazard, or the test measures nothing.
        let naive = rows
            .iter()
            .filter(|r| r.time == 1e9)
            .map(|r| r.f32_time)
            .fold(0.0, f64::max);
        assert!(naive > 0.1, "f32 time should fail visibly at 1e9 s, worst {naive}");
    }
}
