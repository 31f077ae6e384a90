//! Marker systems that book the time between them to named steps: what the
//! benches print to say where a frame or an update goes.

#![allow(dead_code)]

use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;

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
