//! The application shell: a [`World`] plus two schedules, [`Update`] (time and
//! motion) and [`Render`] (GPU passes), and the [`Plugin`] trait through which
//! every feature adds its resources and systems. This mirrors bevy_app's shape
//! without pulling in the rest of Bevy. Bevy's compute pool, on which
//! `par_iter` runs, is made here too ([`compute_pool`]), with the thread
//! count that the engine's own pool ([`crate::fork_join`]) shares.

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{IntoScheduleConfigs, ScheduleLabel};
use bevy_ecs::system::ScheduleSystem;

/// Schedule for gameplay: time, motion and anything users add. GPU-free.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct Update;

/// Schedule for the GPU: prepare, passes, submit and readback, in
/// [`crate::render::RenderSet`] order.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct Render;

/// A feature of the engine: adds resources and systems to an [`App`].
pub trait Plugin {
    /// Adds this feature to `app`.
    fn build(&self, app: &mut App);
}

pub use crate::fork_join::{COMPUTE_THREADS_VAR, compute_threads};

/// Bevy's compute pool, which the motion systems that use `par_iter` (the
/// orbits, the colours, the wander lanes' packing) run on, made on first
/// use, of [`crate::fork_join::thread_count`] threads (one a core unless
/// [`COMPUTE_THREADS_VAR`] says otherwise). A process has one; whichever of
/// the engine's parts asks first makes it.
pub fn compute_pool() -> &'static bevy_tasks::TaskPool {
    bevy_tasks::ComputeTaskPool::get_or_init(|| {
        bevy_tasks::TaskPoolBuilder::new()
            .num_threads(crate::fork_join::thread_count())
            .thread_name("compute".to_string())
            .build()
    })
}

/// A world and its schedules.
///
/// Plugins add resources and systems; [`App::update`] runs [`Update`],
/// [`App::render`] runs [`Render`]. Without [`crate::render::RenderPlugin`]
/// there is no GPU work at all:
///
/// ```
/// use engine::prelude::*;
///
/// let mut app = App::new();
/// app.add_plugin(CorePlugin);
/// let spinner = app.world.spawn((
///     Transform::default(),
///     GlobalTransform::default(),
///     Spin { axis: Vec3::Y, rate: std::f64::consts::FRAC_PI_2, phase: 0.0 },
/// )).id();
/// app.world.resource_mut::<Time>().set_seconds(1.0);
/// app.update();
/// // A quarter turn about +Y takes +X to -Z.
/// let rotation = app.world.get::<Transform>(spinner).unwrap().rotation;
/// assert!((rotation * Vec3::X - Vec3::NEG_Z).length() < 1e-6);
/// ```
pub struct App {
    /// All entities and resources.
    pub world: World,
}

impl Default for App {
    fn default() -> Self {
        Self::new()
    }
}

impl App {
    /// An empty app with empty [`Update`] and [`Render`] schedules.
    pub fn new() -> Self {
        // `par_iter` in the motion systems runs on bevy's compute pool, and
        // the engine's own parallel loops on its fork-join pool; each is
        // made once per process, here rather than in the first frame.
        compute_pool();
        crate::fork_join::global();
        let mut world = World::new();
        // The systems are small and mostly ordered: spawning a task per system
        // costs more than it saves (measured: a paused frame took 0.17 ms with
        // the multi-threaded executor). Work inside a system can still be parallel.
        for label in [Schedule::new(Update), Schedule::new(Render)] {
            let mut schedule = label;
            schedule.set_executor(bevy_ecs::schedule::SingleThreadedExecutor::new());
            world.add_schedule(schedule);
        }
        Self { world }
    }

    /// Adds a plugin.
    pub fn add_plugin(&mut self, plugin: impl Plugin) -> &mut Self {
        plugin.build(self);
        self
    }

    /// Adds systems to a schedule.
    pub fn add_systems<M>(
        &mut self,
        schedule: impl ScheduleLabel,
        systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
    ) -> &mut Self {
        self.world.schedule_scope(schedule, |_, s| {
            s.add_systems(systems);
        });
        self
    }

    /// Runs `f` on a schedule, to configure sets or build settings.
    pub fn edit_schedule(&mut self, schedule: impl ScheduleLabel, f: impl FnOnce(&mut Schedule)) -> &mut Self {
        self.world.schedule_scope(schedule, |_, s| f(s));
        self
    }

    /// Inserts a resource.
    pub fn insert_resource<R: Resource>(&mut self, resource: R) -> &mut Self {
        self.world.insert_resource(resource);
        self
    }

    /// Runs the [`Update`] schedule once: advances time and moves everything.
    pub fn update(&mut self) {
        self.world.run_schedule(Update);
        // Standalone bevy_ecs must do what bevy_app does after each update:
        // without it, removed-component events pile up for ever. They are
        // double-buffered, so the render schedule still sees this update's.
        self.world.clear_trackers();
    }

    /// Runs the [`Render`] schedule once: records, submits and (if asked) reads back a frame.
    pub fn render(&mut self) {
        self.world.run_schedule(Render);
        self.world.clear_trackers();
    }

    /// One whole frame: [`App::update`] then [`App::render`].
    pub fn frame(&mut self) {
        self.update();
        self.render();
    }
}
