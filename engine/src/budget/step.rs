//! The controller as systems: [`budget_step`] reads the latest measured
//! frame time, feeds [`Controller::observe`], and applies the chosen point's
//! knobs; [`new_spheres_follow_the_quality`] gives spheres spawned later the
//! point's bands.

use std::time::Instant;

use bevy_ecs::prelude::*;

use super::controller::{Controller, Step, Tuning};
use super::frontier::Frontier;
use super::{BudgetStatus, FrameBudget, FrameTimeSource};
use crate::core::components::Sphere;
use crate::render::data::FrameCount;
use crate::render::timing::GpuTimings;

/// The controller between frames.
#[derive(Resource, Default)]
pub struct BudgetState {
    controller: Option<Controller>,
    /// The frame whose timestamps were last taken.
    last_measured: u64,
    /// When the last frame started, for CPU wall time.
    last_wall: Option<Instant>,
    /// The controller's constants, [`Tuning::default`] unless set.
    pub tuning: Option<Tuning>,
}

impl BudgetState {
    /// A state whose controller will use `tuning`.
    pub fn with_tuning(tuning: Tuning) -> Self {
        Self {
            tuning: Some(tuning),
            ..Self::default()
        }
    }

    /// The controller, once the first frame under a budget has run.
    pub fn controller(&self) -> Option<&Controller> {
        self.controller.as_ref()
    }
}

/// One controller step before each frame: measure, decide, apply.
pub fn budget_step(world: &mut World) {
    let (Some(budget), Some(frontier)) = (
        world.get_resource::<FrameBudget>().copied(),
        world.get_resource::<Frontier>().cloned(),
    ) else {
        return;
    };
    let frame = world.get_resource::<FrameCount>().map_or(0, |c| c.0) + 1;
    let timings = world.get_resource::<GpuTimings>().cloned().unwrap_or_default();
    let mut state = world.resource_mut::<BudgetState>();
    let now = Instant::now();
    let wall = state.last_wall.replace(now).map(|t| (now - t).as_secs_f64() * 1e3);
    let measurement = if timings.supported {
        (timings.frame > state.last_measured && !timings.passes.is_empty())
            .then(|| (timings.frame, timings.total_ms(), FrameTimeSource::GpuTimestamps))
    } else {
        wall.map(|ms| (frame - 1, ms, FrameTimeSource::CpuWall))
    };
    let tuning = state.tuning.unwrap_or_default();
    let mut apply = None;
    let created = state.controller.is_none()
        || state
            .controller
            .as_ref()
            .is_some_and(|c| c.index() >= frontier.points.len());
    if created {
        let c = Controller::new(&frontier, budget.ms(), frame, tuning);
        apply = Some(c.index());
        state.controller = Some(c);
    }
    let controller = state.controller.as_mut().expect("created above");
    if let Step::Switch { to, .. } = controller.set_budget(&frontier, budget.ms(), frame) {
        apply = Some(to);
    }
    let mut said_unreachable = false;
    // The overlay (a window's panel) costs what it costs at every point.
    let fixed = if timings.supported {
        timings.ms_of("overlay")
    } else {
        0.0
    };
    if let Some((measured, ms, _)) = measurement {
        match controller.observe(&frontier, frame, measured, ms, fixed) {
            Step::Switch { from, to } => {
                log::info!(
                    "frame budget {:.2} ms: {:.2} ms measured, {} → {}",
                    budget.ms(),
                    ms,
                    frontier.points[from].quality.label(),
                    frontier.points[to].quality.label()
                );
                apply = Some(to);
            }
            Step::Unreachable => said_unreachable = true,
            Step::Stay => {}
        }
    }
    let index = controller.index();
    let point = frontier.points[index];
    let status = BudgetStatus {
        budget_ms: budget.ms(),
        index,
        quality: point.quality,
        label: point.quality.label(),
        calibrated_ms: point.ms,
        calibrated_flip: point.flip,
        frame_ms: controller.recent_ms().map(|ms| ms + fixed),
        fixed_ms: fixed,
        last_ms: measurement.map(|m| m.1),
        last_frame: measurement.map_or(0, |m| m.0),
        source: measurement.map_or(FrameTimeSource::None, |m| m.2),
        switches: controller.switches(),
        unreachable: controller.unreachable(),
    };
    if let Some((measured, ..)) = measurement
        && timings.supported
    {
        state.last_measured = measured;
    }
    if said_unreachable {
        log::warn!(
            "a frame budget of {:.2} ms cannot be met here: the cheapest configuration ({}) takes {:.2} ms; running it",
            budget.ms(),
            point.quality.label(),
            status.frame_ms.unwrap_or(point.ms)
        );
    }
    // Keep the previous status's measurement when this frame brought none.
    let status = match world.get_resource::<BudgetStatus>() {
        Some(old) if measurement.is_none() => BudgetStatus {
            last_ms: old.last_ms,
            last_frame: old.last_frame,
            source: old.source,
            ..status
        },
        _ => status,
    };
    world.insert_resource(status);
    if let Some(to) = apply {
        frontier.points[to].quality.apply(world);
    }
}

/// Spheres spawned under a budget get the bands of the point in use.
pub fn new_spheres_follow_the_quality(
    status: Option<Res<BudgetStatus>>,
    mut spheres: Query<&mut Sphere, Added<Sphere>>,
) {
    let Some(status) = status else {
        return;
    };
    let bands = status.quality.bands;
    for mut sphere in &mut spheres {
        if (sphere.lat_bands, sphere.lon_bands) != (bands, bands) {
            sphere.lat_bands = bands;
            sphere.lon_bands = bands;
        }
    }
}
