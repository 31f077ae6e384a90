//! The GPU-free core: components, time, motion, meshes, math and the default
//! scene. Nothing here touches a device, so a test can tick a bare `World`
//! with [`CorePlugin`] and assert on the motion.

pub mod camera;
pub mod camera_control;
pub mod color;
pub mod columns;
pub mod components;
pub mod field;
pub mod lanes;
pub mod limits;
pub mod math;
pub mod mesh;
pub mod motion;
pub mod noise;
pub mod scene;
pub mod scene_file;
pub mod spawner;
pub mod time;
pub mod trig;
pub mod validate;
pub mod wander_lanes;

use bevy_ecs::prelude::*;

use crate::app::{App, Plugin, Update};

/// Order of the [`Update`] schedule, configured once, chained:
/// time first, then motion, then world matrices from the moved transforms.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub enum MotionSet {
    /// [`time::advance_time`]: sets [`time::Time`] from the [`time::Clock`];
    /// requested spheres are spawned or removed ([`spawner`]), the camera
    /// controller applies its input ([`camera_control`]); then new or changed
    /// components are validated ([`validate`]).
    Time,
    /// Wander (its lanes packed first), spin, orbit and colour cycles, each
    /// its own system.
    Motion,
    /// [`components::GlobalTransform`] from [`components::Transform`].
    Propagate,
}

/// Adds time, the scene resources and the motion systems.
///
/// It also checks every scene component when it is added or changed. A bad
/// value from user code is refused, not passed on to the GPU:
///
/// ```
/// use engine::core::validate::RejectedInput;
/// use engine::prelude::*;
///
/// let mut app = App::new();
/// app.add_plugin(CorePlugin);
/// // A struct literal skips `Sphere::new`'s check.
/// let bad = app.world.spawn((Sphere { radius: f32::NAN, lat_bands: 40, lon_bands: 40 }, Transform::default())).id();
/// app.update();
/// assert!(app.world.get::<Sphere>(bad).is_none(), "the NaN sphere is removed");
/// let rejected = &app.world.resource::<RejectedInput>().0;
/// assert_eq!((rejected[0].0, rejected[0].1), (bad, "Sphere"));
/// assert!(rejected[0].2.to_string().contains("sphere.radius"));
/// ```
pub struct CorePlugin;

impl Plugin for CorePlugin {
    fn build(&self, app: &mut App) {
        if !app.world.contains_resource::<time::Clock>() {
            app.insert_resource(time::Clock::Manual);
        }
        app.world.init_resource::<time::Time>();
        app.world.init_resource::<components::Ripple>();
        app.world.init_resource::<components::ShadowSettings>();
        app.world.init_resource::<components::ClearColor>();
        app.world.init_resource::<components::SphereMode>();
        app.edit_schedule(Update, |s| {
            s.configure_sets((MotionSet::Time, MotionSet::Motion, MotionSet::Propagate).chain());
        });
        app.world.init_resource::<validate::RejectedInput>();
        app.world.init_resource::<camera_control::CameraInput>();
        app.world.init_resource::<spawner::SphereSpawner>();
        use validate::reject_invalid as reject;
        app.add_systems(
            Update,
            (
                time::advance_time,
                spawner::spawn_requested_spheres,
                camera_control::control_camera,
                // Each validator removes only its own component type, which
                // no other validator reads: one sync point after them all
                // (the set's edge) applies every removal before motion.
                (
                    reject::<components::Sphere>,
                    reject::<components::Plane>,
                    reject::<components::Material>,
                    reject::<components::PointLight>,
                    reject::<components::Camera>,
                    reject::<motion::Wander>,
                    reject::<motion::Spin>,
                    reject::<motion::Orbit>,
                    reject::<motion::ColorCycle>,
                )
                    .chain_ignore_deferred(),
            )
                .chain()
                .in_set(MotionSet::Time),
        );
        // Wander and spin both write `Transform` (translation and rotation), orbit
        // writes the lights' translation: their order is fixed here rather than
        // left to the executor, so the schedule has no ambiguity.
        app.add_systems(
            Update,
            (
                wander_lanes::pack_wander_lanes,
                motion::wander_system,
                motion::spin_system,
                motion::orbit_system,
                motion::color_cycle_system,
            )
                .chain()
                .in_set(MotionSet::Motion),
        );
        app.add_systems(Update, components::propagate_transforms.in_set(MotionSet::Propagate));
    }
}
