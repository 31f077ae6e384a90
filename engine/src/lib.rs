//! An ECS rendering engine for the seed scene: a tessellated sphere that wanders
//! by sums of sines and spins, two orbiting coloured point lights, a
//! Cook-Torrance pass with a water-like ripple on the normals, real orthographic
//! shadow maps sampled with a comparison sampler, and a compute job whose result
//! is read back without stalling the frame.
//!
//! The crate has two halves, split by dependency direction:
//!
//! * [`core`] is GPU-free: components, motion systems, time, meshes, math and the
//!   default scene. A test can tick it headless with no device at all.
//! * [`render`] depends on `core` (never the reverse) and turns components into
//!   GPU work through systems ordered by [`render::RenderSet`].
//!
//! [`App`] and [`Plugin`] mirror bevy_app's shape without depending on it;
//! [`headless::HeadlessRenderer`] is the shortest path from a scene to pixels.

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
