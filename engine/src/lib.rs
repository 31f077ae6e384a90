//! An ECS rendering engine for the seed scene: a tessellated sphere that wanders
//! by sums of sines and spins, two orbiting coloured point lights, a
//! Cook-Torrance pass with a water-like ripple on the normals, real orthographic
//! shadow maps sampled with a comparison sampler, and a compute job whose result
//! is read back without stalling the frame.
//!
//! Its parts depend on each other one way, `app`, `error` ← `core` ←
//! `render` ← `headless` ← `lab` (a test enforces it; docs/architecture.md
//! draws it):
//!
//! * [`core`] is GPU-free: components, motion systems, time, meshes, math, the
//!   default scene and its files, the camera choice. A test can tick it
//!   headless with no device at all.
//! * [`render`] turns components into GPU work through systems ordered by
//!   [`render::RenderSet`] and, inside `Prepare`, [`render::PrepareSet`].
//! * [`headless::HeadlessRenderer`] is the shortest path from a scene to pixels.
//! * `lab` (feature `lab`) measures the engine: the ground truth, the accuracy
//!   sweep, frame cost, soak, stress, the scene state as JSON. Users of the
//!   engine do not compile it unless they ask for it.
//!
//! [`App`] and [`Plugin`] mirror bevy_app's shape without depending on it.

pub mod app;
pub mod core;
pub mod error;
pub mod headless;
#[cfg(feature = "lab")]
pub mod lab;
pub mod render;

pub use app::{App, Plugin, Render, Update};
pub use error::{EngineError, SceneError};

/// Re-exports for engine users, so one `use engine::prelude::*` is enough.
pub mod prelude {
    pub use crate::app::{App, Plugin, Render, Update};
    pub use crate::core::components::*;
    pub use crate::core::motion::*;
    pub use crate::core::scene::{DefaultScene, spawn_default_scene};
    pub use crate::core::time::{Clock, Time};
    pub use crate::core::{CorePlugin, MotionSet};
    pub use crate::error::{EngineError, SceneError};
    pub use crate::headless::HeadlessRenderer;
    pub use crate::render::{RenderPlugin, RenderSet, RenderSettings};
}
