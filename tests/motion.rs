//! Tier 1: the core on a bare `World` with no device. Motion is checked
//! against the original program's formulas written out here from
//! ORIGINAL.md, not against the engine's own evaluation.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{LogLevel, ScheduleBuildSettings};
use engine::core::CorePlugin;
use engine::core::components::{GlobalTransform, PointLight, Transform};
use engine::core::scene::spawn_default_scene;
use engine::core::time::{Clock, Time};
use engine::{App, Update};
use glam::{Mat4, Quat, Vec3};

fn app_with_default_scene() -> (App, engine::core::scene::DefaultScene) {
    let mut app = App::new();
    app.add_plugin(CorePlugin);
    let scene = spawn_default_scene(&mut app.world);
    (app, scene)
}

fn tick_at(app: &mut App, t: f64) {
    app.world.resource_mut::<Time>().set_seconds(t);
    app.update();
}

/// The original program's sphere centre before its rotation, from ORIGINAL.md.
fn seed_translation(t: f64) -> [f64; 3] {
    [
        2.0 * t.sin() + 1.5 * (1.73 * t).sin() + (0.73 * t).sin(),
        2.0 * (t + 1.0).sin() + 1.5 * (1.73 * t + 0.5).sin() + (0.73 * t + 1.2).sin(),
        2.0 * (t + 2.0).sin() + 1.5 * (1.73 * t + 1.0).sin() + (0.73 * t + 0.3).sin(),
    ]
}

#[test]
fn sphere_wander_and_spin_match_the_original_formulas() {
    let (mut app, scene) = app_with_default_scene();
    for i in 0..500 {
        let t = i as f64 * 0.173;
        tick_at(&mut app, t);
        let transform = *app.world.get::<Transform>(scene.sphere).unwrap();
        let [x, y, z] = seed_translation(t);
        let expected = Vec3::new(x as f32, y as f32, z as f32);
        assert!(
            (transform.translation - expected).length() < 1e-5,
            "t = {t}: wander gave {} but the original's formula gives {expected}",
            transform.translation
        );
        // model = R_y(t) · T: the world centre is the translation turned by t about +Y.
        let global = app.world.get::<GlobalTransform>(scene.sphere).unwrap();
        let turned = Quat::from_rotation_y(t as f32) * expected;
        let expected_model = Mat4::from_rotation_y(t as f32) * Mat4::from_translation(expected);
        assert!(
            (global.translation() - turned).length() < 1e-4,
            "t = {t}: centre {} should be R_y(t)·T = {turned}",
            global.translation()
        );
        assert!(
            global.world_from_local.abs_diff_eq(expected_model, 1e-4),
            "t = {t}: world matrix differs from R_y(t)·T"
        );
    }
}

#[test]
fn a_wander_edited_removed_or_refused_moves_the_sphere_as_it_now_says() {
    use engine::core::motion::{SineTerm, Wander};
    let (mut app, scene) = app_with_default_scene();
    let at = |app: &App| app.world.get::<Transform>(scene.sphere).unwrap().translation;
    tick_at(&mut app, 1.0);
    let [x, y, z] = seed_translation(1.0);
    // Edited by user code between frames: the next frame follows the edit.
    {
        let mut w = app.world.get_mut::<Wander>(scene.sphere).unwrap();
        w.origin = Vec3::new(3.0, 0.0, -1.0);
        w.axes[1].push(SineTerm::new(0.25, 2.0, 0.0));
    }
    tick_at(&mut app, 1.0);
    let want = Vec3::new(x as f32 + 3.0, (y + 0.25 * 2f64.sin()) as f32, z as f32 - 1.0);
    assert!((at(&app) - want).length() < 1e-5, "{} against {want}", at(&app));
    // Removed: the sphere stays where it was.
    let before = at(&app);
    app.world.entity_mut(scene.sphere).remove::<Wander>();
    tick_at(&mut app, 2.0);
    assert_eq!(at(&app), before, "a sphere without a Wander is not moved");
    // Put back, then made invalid: refused and removed, and not moved by its old terms.
    app.world.entity_mut(scene.sphere).insert(Wander::seed());
    tick_at(&mut app, 2.0);
    let [x, y, z] = seed_translation(2.0);
    assert!((at(&app) - Vec3::new(x as f32, y as f32, z as f32)).length() < 1e-5);
    let before = at(&app);
    app.world.get_mut::<Wander>(scene.sphere).unwrap().axes[0][0].rate = f64::NAN;
    tick_at(&mut app, 3.0);
    assert!(
        app.world.get::<Wander>(scene.sphere).is_none(),
        "the NaN wander is refused"
    );
    assert_eq!(at(&app), before, "nor do its lanes from before move the sphere");
}

#[test]
fn wander_stays_within_the_sum_of_amplitudes() {
    let (mut app, scene) = app_with_default_scene();
    // Σ|aᵢ| = 2 + 1.5 + 1 per axis for the seed's path.
    let bound = 4.5f32 + 1e-5;
    let mut reached = Vec3::ZERO;
    for i in 0..20_000 {
        tick_at(&mut app, i as f64 * 0.05);
        let p = app.world.get::<Transform>(scene.sphere).unwrap().translation;
        assert!(p.abs().max_element() <= bound, "translation {p} leaves the ±4.5 box");
        reached = reached.max(p.abs());
    }
    assert!(
        reached.min_element() > 3.5,
        "the path should come near its bound on every axis, reached {reached}"
    );
}

#[test]
fn lights_orbit_at_radius_5_and_height_5_in_opposite_directions_with_period_2pi() {
    let (mut app, scene) = app_with_default_scene();
    let period = std::f64::consts::TAU;
    for i in 0..200 {
        let t = i as f64 * 0.31;
        tick_at(&mut app, t);
        let p1 = app.world.get::<GlobalTransform>(scene.lights[0]).unwrap().translation();
        let p2 = app.world.get::<GlobalTransform>(scene.lights[1]).unwrap().translation();
        let e1 = Vec3::new(5.0 * t.cos() as f32, 5.0, 5.0 * t.sin() as f32);
        let e2 = Vec3::new(5.0 * (-t).cos() as f32, 5.0, 5.0 * (-t).sin() as f32);
        assert!((p1 - e1).length() < 1e-5, "t = {t}: light 1 at {p1}, expected {e1}");
        assert!((p2 - e2).length() < 1e-5, "t = {t}: light 2 at {p2}, expected {e2}");
        assert!(((p1.x * p1.x + p1.z * p1.z).sqrt() - 5.0).abs() < 1e-5, "orbit radius");
        tick_at(&mut app, t + period);
        let q1 = app.world.get::<GlobalTransform>(scene.lights[0]).unwrap().translation();
        assert!(
            (q1 - p1).length() < 1e-4,
            "t = {t}: light 1 does not return after one period"
        );
    }
}

#[test]
fn light_colours_follow_the_original_cycles() {
    let (mut app, scene) = app_with_default_scene();
    for i in 0..100 {
        let t = i as f64 * 0.77;
        tick_at(&mut app, t);
        let c1 = app.world.get::<PointLight>(scene.lights[0]).unwrap().color;
        let c2 = app.world.get::<PointLight>(scene.lights[1]).unwrap().color;
        let half = |x: f64| (0.5 * (x.sin() + 1.0)) as f32;
        let e1 = Vec3::new(half(t), half(t + 2.094), half(t + 4.188));
        let e2 = Vec3::new(half(t + 1.0), half(t + 3.0), half(t + 5.0));
        assert!(
            (c1 - e1).abs().max_element() < 1e-6,
            "t = {t}: light 1 colour {c1}, expected {e1}"
        );
        assert!(
            (c2 - e2).abs().max_element() < 1e-6,
            "t = {t}: light 2 colour {c2}, expected {e2}"
        );
    }
}

#[test]
fn fixed_clock_gives_the_same_state_as_setting_the_time_directly() {
    let (mut stepped, scene) = app_with_default_scene();
    stepped.insert_resource(Clock::Fixed { start: 0.0, step: 0.1 });
    for _ in 0..31 {
        stepped.update();
    }
    let t = stepped.world.resource::<Time>().seconds;
    assert!(
        (t - 3.0).abs() < 1e-12,
        "31 updates of 0.1 s from 0 should reach 3 s, got {t}"
    );
    let (mut direct, _) = app_with_default_scene();
    tick_at(&mut direct, t);
    for e in [scene.sphere, scene.lights[0], scene.lights[1]] {
        let a = stepped.world.get::<GlobalTransform>(e).unwrap().world_from_local;
        let b = direct.world.get::<GlobalTransform>(e).unwrap().world_from_local;
        assert_eq!(a, b, "entity {e}: stepping and setting the time disagree");
    }
}

#[test]
fn motion_is_exact_at_a_billion_seconds() {
    let (mut app, scene) = app_with_default_scene();
    let t = 1.0e9;
    tick_at(&mut app, t);
    let p = app.world.get::<Transform>(scene.sphere).unwrap().translation;
    let [x, y, z] = seed_translation(t);
    assert!(
        (p - Vec3::new(x as f32, y as f32, z as f32)).length() < 1e-4,
        "at t = 1e9 the wander is {p}, the f64 formula gives ({x}, {y}, {z})"
    );
}

#[test]
fn update_schedule_has_no_ambiguous_system_order() {
    let (mut app, _) = app_with_default_scene();
    let result = app.world.schedule_scope(Update, |world, schedule| {
        schedule.set_build_settings(ScheduleBuildSettings {
            ambiguity_detection: LogLevel::Error,
            ..Default::default()
        });
        schedule.initialize(world)
    });
    if let Err(e) = result {
        panic!("ambiguous systems in Update: {e}");
    }
}

#[test]
fn invalid_components_are_refused_with_the_field_named() {
    use engine::core::components::{Camera, Sphere};
    let err = Sphere::new(1.0, 2, 40).unwrap_err().to_string();
    assert!(err.contains("sphere.lat_bands") && err.contains('2'), "{err}");
    let mut cam = engine::core::scene::default_camera();
    cam.near = 10.0;
    cam.far = 1.0;
    let err = cam.validate().unwrap_err().to_string();
    assert!(err.contains("camera.near/far"), "{err}");
    let cam = Camera {
        fov_y: f32::NAN,
        ..engine::core::scene::default_camera()
    };
    assert!(cam.validate().unwrap_err().to_string().contains("camera.fov_y"));
}

#[test]
fn user_systems_run_in_the_update_schedule() {
    #[derive(Component)]
    struct Bob;
    fn bob(time: Res<Time>, mut q: Query<&mut Transform, With<Bob>>) {
        for mut t in &mut q {
            t.translation.y = time.seconds.sin() as f32;
        }
    }
    let mut app = App::new();
    app.add_plugin(CorePlugin);
    app.add_systems(Update, bob.in_set(engine::core::MotionSet::Motion));
    let e = app
        .world
        .spawn((Bob, Transform::default(), GlobalTransform::default()))
        .id();
    tick_at(&mut app, 1.0);
    let y = app.world.get::<GlobalTransform>(e).unwrap().translation().y;
    assert!(
        (y - 1f32.sin()).abs() < 1e-6,
        "the user's system did not move the entity (y = {y})"
    );
}

#[test]
fn invalid_components_spawned_through_the_api_are_refused_where_they_enter() {
    use engine::core::components::Sphere;
    use engine::core::motion::{Orbit, Spin};
    use engine::core::validate::RejectedInput;
    let (mut app, scene) = app_with_default_scene();
    let bad_sphere = app
        .world
        .spawn((
            Sphere {
                radius: -2.0,
                lat_bands: 40,
                lon_bands: 40,
            },
            Transform::default(),
            GlobalTransform::default(),
            Spin {
                axis: Vec3::Y,
                rate: f64::NAN,
                phase: 0.0,
            },
        ))
        .id();
    app.world.get_mut::<Orbit>(scene.lights[0]).unwrap().angular_speed = f64::INFINITY;
    tick_at(&mut app, 1.0);
    let rejected = &app.world.resource::<RejectedInput>().0;
    let messages: Vec<String> = rejected.iter().map(|(e, c, err)| format!("{e} {c}: {err}")).collect();
    assert_eq!(rejected.len(), 3, "three components refused: {messages:?}");
    assert!(
        messages
            .iter()
            .any(|m| m.contains("Sphere") && m.contains("sphere.radius = -2")),
        "{messages:?}"
    );
    assert!(
        messages
            .iter()
            .any(|m| m.contains("Spin") && m.contains("spin.rate = NaN")),
        "{messages:?}"
    );
    assert!(
        messages
            .iter()
            .any(|m| m.contains("Orbit") && m.contains("orbit.angular_speed = inf")),
        "{messages:?}"
    );
    assert!(
        app.world.get::<Sphere>(bad_sphere).is_none(),
        "the invalid sphere is removed"
    );
    assert!(
        app.world.get::<Orbit>(scene.lights[0]).is_none(),
        "the invalid orbit is removed"
    );
    tick_at(&mut app, 2.0);
    let mut q = app.world.query::<&GlobalTransform>();
    assert!(
        q.iter(&app.world).all(|g| g.world_from_local.is_finite()),
        "no NaN reaches a transform"
    );
    assert_eq!(
        app.world.resource::<RejectedInput>().0.len(),
        3,
        "each refusal is recorded once"
    );
}

#[test]
fn removal_events_do_not_accumulate_across_frames() {
    use engine::core::components::Sphere;
    let (mut app, scene) = app_with_default_scene();
    app.world.despawn(scene.sphere);
    assert_eq!(
        app.world.removed::<Sphere>().count(),
        1,
        "the removal is visible at first"
    );
    tick_at(&mut app, 1.0);
    tick_at(&mut app, 2.0);
    assert_eq!(
        app.world.removed::<Sphere>().count(),
        0,
        "removal events must be dropped after two frames, or long runs leak them"
    );
}

fn users_system_after_wander() {}

#[test]
fn the_schedule_order_lists_systems_in_run_order_under_their_sets() {
    let mut app = App::new();
    app.add_plugin(CorePlugin);
    app.add_systems(
        Update,
        users_system_after_wander
            .in_set(engine::core::MotionSet::Motion)
            .after(engine::core::motion::wander_system),
    );
    let order = app.schedule_order(Update).expect("the update schedule builds");
    let names: Vec<&str> = order.systems.iter().map(|s| s.name.as_str()).collect();
    let at = |n: &str| {
        names
            .iter()
            .position(|&x| x == n)
            .unwrap_or_else(|| panic!("{n} missing: {names:?}"))
    };
    assert_eq!(names[0], "advance_time", "time comes first: {names:?}");
    assert!(at("wander_system") < at("users_system_after_wander"));
    assert!(
        at("users_system_after_wander") < at("propagate_transforms"),
        "{names:?}"
    );
    let user = &order.systems[at("users_system_after_wander")];
    assert_eq!(user.sets, ["Motion"]);
    // The outline: a heading when the sets change, systems indented under it.
    let text = order.to_string();
    assert!(text.starts_with("Update\n  Time\n    advance_time\n"), "{text}");
    assert_eq!(
        text.matches("\n  Motion\n").count(),
        1,
        "one heading per run of a set:\n{text}"
    );
    assert!(text.contains("\n    users_system_after_wander\n"), "{text}");
    // A label that was never added is an error, not a panic.
    #[derive(bevy_ecs::schedule::ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
    struct Missing;
    assert!(app.schedule_order(Missing).is_err());
}

#[test]
fn among_thousands_of_spheres_the_invalid_ones_are_refused_in_entity_order() {
    // The check skips a table where nothing changed since it last ran
    // (its column's summary tick) and scans the others row by row.
    use engine::core::components::Material;
    use engine::core::motion::Spin;
    use engine::core::spawner::spawned_sphere;
    use engine::core::validate::RejectedInput;
    let mut app = App::new();
    app.add_plugin(CorePlugin);
    let mut bad = Vec::new();
    for i in 0..3_000u32 {
        let (sphere, material, wander, mut spin) = spawned_sphere(i);
        if i % 997 == 5 {
            spin.rate = f64::NAN;
        }
        let e = app
            .world
            .spawn((
                sphere,
                material,
                wander,
                spin,
                Transform::default(),
                GlobalTransform::default(),
            ))
            .id();
        if spin.rate.is_nan() {
            bad.push(e);
        }
    }
    app.update();
    let rejected = &app.world.resource::<RejectedInput>().0;
    let refused: Vec<Entity> = rejected.iter().map(|(e, _, _)| *e).collect();
    assert_eq!(refused, bad, "each invalid spin once, in entity order");
    assert!(
        rejected
            .iter()
            .all(|(_, c, e)| *c == "Spin" && e.to_string().contains("spin.rate"))
    );
    assert!(bad.iter().all(|e| app.world.get::<Spin>(*e).is_none()));
    assert_eq!(app.world.query::<&Spin>().iter(&app.world).count(), 3_000 - bad.len());
    // Quiet frames refuse nothing more; then a few components go bad in the
    // middle of the table, edited in reverse entity order.
    for t in 1..4 {
        tick_at(&mut app, f64::from(t));
    }
    assert_eq!(app.world.resource::<RejectedInput>().0.len(), bad.len());
    let mut spins = app.world.query::<(Entity, &Spin)>();
    let mut late: Vec<Entity> = spins
        .iter(&app.world)
        .map(|(e, _)| e)
        .skip(1_500)
        .step_by(400)
        .take(3)
        .collect();
    for &e in late.iter().rev() {
        app.world.get_mut::<Spin>(e).unwrap().axis.x = f32::INFINITY;
    }
    let dull = late[1];
    app.world.get_mut::<Material>(dull).unwrap().roughness = f32::NAN;
    tick_at(&mut app, 4.0);
    let rejected = &app.world.resource::<RejectedInput>().0[bad.len()..];
    let spins_refused: Vec<Entity> = rejected.iter().filter(|r| r.1 == "Spin").map(|r| r.0).collect();
    late.sort_by_key(|e| e.index());
    assert_eq!(spins_refused, late, "each edited spin once, in entity order");
    assert_eq!(
        rejected
            .iter()
            .filter(|r| r.1 == "Material")
            .map(|r| r.0)
            .collect::<Vec<_>>(),
        [dull]
    );
    assert_eq!(rejected.len(), 4);
}

#[test]
fn spin_is_the_axis_angle_rotation_and_non_unit_quaternions_still_rotate_rigidly() {
    use engine::core::motion::Spin;
    let spin = Spin {
        axis: Vec3::new(1.0, 2.0, -0.5),
        rate: 1.37,
        phase: 0.4,
    };
    for t in [0.0, 0.3, 2.0, 77.7, 1e6 + 0.25] {
        let want = glam::DQuat::from_axis_angle(glam::DVec3::new(1.0, 2.0, -0.5).normalize(), 1.37 * t + 0.4);
        let got = spin.rotation_at(t).as_dquat().normalize();
        // Same rotation (q and −q are one), to f32 rounding (1e-12 is an angle of 3e-6 rad).
        assert!(got.dot(want).abs() > 1.0 - 1e-12, "t = {t}: {got} vs {want}");
    }
    // A quaternion scaled by 3 (or left unnormalised by a user) is the same rotation.
    let q = Quat::from_axis_angle(Vec3::new(0.0, 0.6, 0.8), 1.1);
    let unit = Transform {
        rotation: q,
        ..Transform::from_translation(Vec3::new(1.0, 2.0, 3.0))
    };
    let scaled = Transform {
        rotation: Quat::from_xyzw(q.x * 3.0, q.y * 3.0, q.z * 3.0, q.w * 3.0),
        ..unit
    };
    let (a, b) = (unit.world_from_local(), scaled.world_from_local());
    let expected = Mat4::from_rotation_translation(q, Vec3::new(1.0, 2.0, 3.0));
    assert!(
        a.abs_diff_eq(expected, 1e-6) && b.abs_diff_eq(expected, 1e-6),
        "{a} {b} {expected}"
    );
    // A zero quaternion rotates nothing rather than collapsing the object.
    let zero = Transform {
        rotation: Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
        ..unit
    };
    assert!(
        zero.world_from_local()
            .abs_diff_eq(Mat4::from_translation(Vec3::new(1.0, 2.0, 3.0)), 0.0)
    );
}
