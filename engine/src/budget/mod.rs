//! Quality that meets a frame budget. A user says how many milliseconds a
//! frame may take ([`FrameBudget`]); given the adapter's measured
//! time-against-error [`frontier::Frontier`], the controller
//! ([`controller`]) keeps the most accurate configuration that fits, moving
//! along the frontier as the measured frame time (GPU timestamps, CPU wall
//! time without them) changes with the scene. [`step`] is the ECS side:
//! measuring, deciding, applying the knobs ([`crate::render::quality`]);
//! [`prewarm`] builds every configuration's pipelines ahead, so a switch
//! compiles nothing.
//!
//! Add [`BudgetPlugin`] to an app with the [`crate::render::RenderPlugin`],
//! then insert a [`frontier::Frontier`] and a [`FrameBudget`]; without either
//! the systems do nothing. [`BudgetStatus`] says what was chosen.
//!
//! ```
//! use engine::budget::{BudgetPlugin, BudgetStatus, FrameBudget, Frontier, FrontierKey};
//! use engine::headless::{HeadlessOptions, HeadlessRenderer};
//! use engine::prelude::*;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut r = HeadlessRenderer::new(HeadlessOptions::sized(160, 120))?;
//! // The built-in frontier; `game calibrate` measures this adapter's own.
//! let key = FrontierKey::of(&r.context().info, 160, 120);
//! r.app.add_plugin(BudgetPlugin);
//! r.app.insert_resource(Frontier::built_in(key)).insert_resource(FrameBudget::new(50.0)?);
//! spawn_default_scene(r.world());
//! for k in 0..5 {
//!     r.set_time(f64::from(k) / 60.0)?;
//!     r.render()?;
//! }
//! let status = r.world().resource::<BudgetStatus>();
//! assert_eq!(status.budget_ms, 50.0);
//! println!("running {} ({} switches)", status.label, status.switches);
//! # Ok(())
//! # }
//! ```

pub mod controller;
pub mod frontier;
pub mod prewarm;
pub mod step;

use bevy_ecs::prelude::*;
use serde::Serialize;

use crate::app::{App, Plugin, Render};
use crate::render::quality::Quality;
use crate::render::schedule::{PrepareSet, RenderSet, detect_changes};

pub use controller::{Controller, Step, Tuning};
pub use frontier::{Frontier, FrontierError, FrontierKey, FrontierPoint, FrontierSource};

/// Adds the controller (before the frame's need is decided, so a switch is
/// drawn at once) and the pipeline prewarm (after the frame's own pipelines).
pub struct BudgetPlugin;

impl Plugin for BudgetPlugin {
    fn build(&self, app: &mut App) {
        app.world.init_resource::<step::BudgetState>();
        app.add_systems(
            Render,
            (step::budget_step, step::new_spheres_follow_the_quality)
                .chain()
                .in_set(RenderSet::Need)
                .before(detect_changes),
        );
        app.add_systems(
            Render,
            prewarm::prewarm_neighbours
                .in_set(PrepareSet::Targets)
                .after(crate::render::lit::prepare_lit_pipelines),
        );
    }
}

/// The most a budget may be: a minute a frame.
pub const MAX_BUDGET_MS: f64 = 60_000.0;

/// How long a frame may take, milliseconds: finite, above 0, at most [`MAX_BUDGET_MS`].
#[derive(Resource, Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameBudget {
    ms: f64,
}

/// A budget that is not a budget.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{0} is not a frame budget: give milliseconds above 0, at most {MAX_BUDGET_MS}")]
pub struct BudgetError(pub f64);

impl FrameBudget {
    /// A budget of `ms` milliseconds; refuses 0, negative, NaN, infinite and over-long ones.
    pub fn new(ms: f64) -> Result<Self, BudgetError> {
        if ms.is_finite() && ms > 0.0 && ms <= MAX_BUDGET_MS {
            Ok(Self { ms })
        } else {
            Err(BudgetError(ms))
        }
    }

    /// The budget, milliseconds.
    pub fn ms(&self) -> f64 {
        self.ms
    }

    /// Changes the budget; an invalid one is refused and the old one kept.
    pub fn set(&mut self, ms: f64) -> Result<(), BudgetError> {
        *self = Self::new(ms)?;
        Ok(())
    }
}

/// How the controller's frame time was measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub enum FrameTimeSource {
    /// Nothing measured yet.
    #[default]
    None,
    /// The sum of the frame's pass timestamps.
    GpuTimestamps,
    /// Wall time between frames (the adapter has no timestamp queries).
    CpuWall,
}

/// What the controller chose and why, for the panel, `render --stats` and `--state`.
#[derive(Resource, Debug, Clone, PartialEq, Serialize)]
pub struct BudgetStatus {
    /// The budget, milliseconds.
    pub budget_ms: f64,
    /// The frontier point in use.
    pub index: usize,
    /// Its knobs.
    pub quality: Quality,
    /// Its label ([`Quality::label`]).
    pub label: String,
    /// Its calibrated time and FLIP.
    pub calibrated_ms: f64,
    /// Its calibrated FLIP mean.
    pub calibrated_flip: f64,
    /// The median time of the frames measured at this point, the fixed
    /// work included, if any yet.
    pub frame_ms: Option<f64>,
    /// The fixed work of the last measured frame (the window's overlay),
    /// taken off the budget before the knobs are judged.
    pub fixed_ms: f64,
    /// The last frame time measured.
    pub last_ms: Option<f64>,
    /// The frame that time belongs to.
    pub last_frame: u64,
    /// How frame times are measured.
    pub source: FrameTimeSource,
    /// Switches so far.
    pub switches: u64,
    /// Whether even the cheapest point is over budget.
    pub unreachable: bool,
}
