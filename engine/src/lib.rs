//! An ECS rendering engine for the seed scene: a tessellated sphere that wanders
//! by sums of sines and spins, two orbiting coloured point lights, a
//! Cook-Torrance pass with a water-like ripple on the normals, real orthographic
//! shadow maps sampled with a comparison sampler, and a compute job whose result
//! is read back without stalling the frame.
//!
//! Its parts depend on each other one way, `fork_join` ← `app`, `error` ←
//! `core` ← `render` ← `headless` ← `lab` (a test enforces it;
//! docs/architecture.md draws it):
//!
//! * [`fork_join`] is the engine's pool for its data-parallel loops (the
//!   motion over table columns, the per-object prepare), which wakes its
//!   threads at once and keeps them looking for work between steps.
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
//! The engine re-exports the [`bevy_ecs`] and [`glam`] it is built on, so a
//! user's components and systems use the same versions.
//!
//! # Three ways to use it
//!
//! **Run the interactive scene.** `cargo run --release -p game` opens the
//! window (orbit the camera with the mouse, `F1` for the panel);
//! `cargo run --release -p game -- render --out frame.png` renders the same
//! scene headless.
//!
//! **Add your own entities through systems.** A plugin adds a system to the
//! [`Update`] schedule; here it keeps three moons on orbits around the
//! origin, spawning whichever are missing. The engine's own motion systems
//! then move them like any other entity:
//!
//! ```
//! use engine::bevy_ecs::prelude::*;
//! use engine::prelude::*;
//!
//! /// Marks the entities this plugin owns.
//! #[derive(Component)]
//! struct Moon;
//!
//! /// Spawns moons until there are three, each on its own orbit.
//! fn keep_three_moons(mut commands: Commands, moons: Query<(), With<Moon>>) {
//!     for k in moons.iter().count()..3 {
//!         commands.spawn((
//!             Moon,
//!             Sphere::new(0.25, 16, 16).expect("a valid sphere"),
//!             Material::default(),
//!             Transform::default(),
//!             GlobalTransform::default(),
//!             ShadowCaster,
//!             Orbit { centre: Vec3::ZERO, radius: 2.0 + k as f64, height: 1.0, angular_speed: 0.5, phase: 0.0 },
//!         ));
//!     }
//! }
//!
//! struct MoonsPlugin;
//!
//! impl Plugin for MoonsPlugin {
//!     fn build(&self, app: &mut App) {
//!         // Before the motion systems, so a moon spawned this update is moved this update.
//!         app.add_systems(Update, keep_three_moons.in_set(MotionSet::Time));
//!     }
//! }
//!
//! let mut app = App::new();
//! app.add_plugin(CorePlugin).add_plugin(MoonsPlugin);
//! app.world.resource_mut::<Time>().set_seconds(2.0);
//! app.update();
//! app.update();
//! let mut moons: Vec<Vec3> = app.world.query_filtered::<&Transform, With<Moon>>()
//!     .iter(&app.world)
//!     .map(|t| t.translation)
//!     .collect();
//! moons.sort_by(|a, b| a.length().total_cmp(&b.length()));
//! assert_eq!(moons.len(), 3, "spawned once, not every update");
//! for (k, at) in moons.iter().enumerate() {
//!     // On its circle, one unit up, at the angle 0.5 rad/s × 2 s.
//!     let radius = 2.0 + k as f32;
//!     let expected = Vec3::new(radius * 1.0f32.cos(), 1.0, radius * 1.0f32.sin());
//!     assert!((*at - expected).length() < 1e-5, "moon {k} at {at}, expected {expected}");
//! }
//! ```
//!
//! **Tick the world headless in your tests.** [`core`] needs no GPU: a
//! `#[test]` can spawn the default scene, set the time, run one update and
//! assert on the components the systems wrote:
//!
//! ```
//! # // rustdoc builds an example without the test harness, which drops a
//! # // `#[test]` function: this macro keeps the function as written and also
//! # // runs its body, so the example fails when its assertion does.
//! # macro_rules! and_run { ($(#[$m:meta])* fn $name:ident() $body:block) => { $(#[$m])* fn $name() $body $body }; }
//! # and_run! {
//! #[test]
//! fn the_lights_orbit_at_their_radius_and_height() {
//!     use engine::prelude::*;
//!
//!     let mut app = App::new();
//!     app.add_plugin(CorePlugin);
//!     let scene = spawn_default_scene(&mut app.world);
//!     app.world.resource_mut::<Time>().set_seconds(10.0);
//!     app.update();
//!     for light in scene.lights {
//!         let orbit = *app.world.get::<Orbit>(light).expect("the default lights orbit");
//!         let at = app.world.get::<Transform>(light).expect("and have a transform").translation;
//!         let offset = at - orbit.centre;
//!         let angle = orbit.angular_speed * 10.0 + orbit.phase;
//!         assert!((offset.y as f64 - orbit.height).abs() < 1e-5);
//!         assert!((offset.x as f64 - orbit.radius * angle.cos()).abs() < 1e-4);
//!         assert!((offset.z as f64 - orbit.radius * angle.sin()).abs() < 1e-4);
//!     }
//! }
//! # }
//! ```
//!
//! With a GPU (or Mesa's software adapters), [`headless::HeadlessRenderer`]
//! renders the same world to pixels; its page has an example.

// The example that ticks a world shows a `#[test]` function as a user writes
// it; a hidden macro runs its body, so the doc-test does execute it.
#![expect(
    clippy::test_attr_in_doctest,
    reason = "the #[test] example runs through a hidden macro"
)]

pub mod app;
pub mod budget;
pub mod core;
pub mod error;
pub mod fork_join;
pub mod headless;
#[cfg(feature = "lab")]
pub mod lab;
pub mod render;
pub mod schedule_order;

pub use app::{App, Plugin, Render, Update};
pub use bevy_ecs;
pub use error::{EngineError, SceneError};
pub use glam;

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
    pub use glam::{DVec3, Quat, Vec2, Vec3};
}
