//! The lab: tooling that measures the engine rather than runs it. None of it
//! is compiled unless the `lab` feature is on (the `game` binary and the
//! workspace tests turn it on; a user of the engine does not pay for it).
//!
//! * [`mod@reference`]: the ground truth, an independent f64 CPU renderer of the
//!   same World. It reads `core` only, never `render`, so agreement between
//!   the two means something.
//! * [`accuracy`]: run time against error over the quality knobs.
//! * [`calibrate`]: the shortened sweep that measures a frame-budget frontier.
//! * [`perf`]: frame cost (GPU per pass, CPU, fps) of a configuration.
//! * [`host`]: how much of a run's CPU time the host's hypervisor took back.
//! * [`soak`]: long runs that watch memory and device health.
//! * [`stress`]: numerical stability of the motion at extreme times (GPU-free).
//! * [`state`]: the exact scene state of a frame as JSON (`game render --state`).
//!
//! Dependency direction: `core` ← `render` ← `headless` ← `lab`; the lab may
//! use everything below it, nothing below uses the lab.

pub mod accuracy;
pub mod calibrate;
pub mod host;
pub mod perf;
pub mod reference;
pub mod soak;
pub mod state;
pub mod stress;
