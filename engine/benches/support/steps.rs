//! Marker systems that book the time between them to named steps: what the
//! benches print to say where a frame or an update goes.

#![allow(dead_code)]

use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;
use engine::core::MotionSet;
use engine::core::motion::{color_cycle_system, orbit_system, spin_system, wander_system};
use engine::core::wander_lanes::pack_wander_lanes;

/// Time spent in each step, summed over the measured runs of the schedule.
#[derive(Resource, Default)]
pub struct Steps {
    last: Option<Instant>,
    /// Each step's total, in the order the steps were first booked.
    pub spent: Vec<(&'static str, Duration)>,
    /// Runs measured, where the caller counts them.
    pub frames: u32,
}

impl Steps {
    /// `name t, name t, …`: each step's time per run over `runs`, in
    /// milliseconds to `digits` decimals.
    pub fn line(&self, runs: u32, digits: usize) -> String {
        let per = f64::from(runs.max(1));
        self.spent
            .iter()
            .map(|(name, d)| format!("{name} {:.digits$}", d.as_secs_f64() * 1e3 / per))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// A system that books the time since the last mark to `step` (nothing
/// for `""`, which only starts the clock).
pub fn mark_step(step: &'static str) -> impl FnMut(ResMut<Steps>) {
    move |mut s: ResMut<Steps>| {
        let now = Instant::now();
        if let Some(last) = s.last.filter(|_| !step.is_empty()) {
            match s.spent.iter_mut().find(|(n, _)| *n == step) {
                Some((_, d)) => *d += now - last,
                None => s.spent.push((step, now - last)),
            }
        }
        s.last = Some(now);
    }
}

/// Adds marks between the update schedule's steps to `schedule`: time,
/// spawner, camera and validation; packing the lanes; wander; spin; orbit
/// and colour; propagate.
pub fn mark_update_steps(schedule: &mut Schedule) {
    schedule.add_systems((
        mark_step("").before(MotionSet::Time),
        mark_step("time, spawner, camera, validate")
            .after(MotionSet::Time)
            .before(MotionSet::Motion),
        mark_step("pack lanes").after(pack_wander_lanes).before(wander_system),
        mark_step("wander").after(wander_system).before(spin_system),
        mark_step("spin").after(spin_system).before(orbit_system),
        mark_step("orbit, colour")
            .after(color_cycle_system)
            .before(MotionSet::Propagate),
        mark_step("propagate").after(MotionSet::Propagate),
    ));
}
