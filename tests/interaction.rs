//! What the interactive viewer relies on, tested without a window: the orbit
//! camera controller and the sphere spawner on a bare World (tier 1), and on
//! each adapter the per-pass GPU timings and the shadow filters (tier 2).

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use bevy_ecs::prelude::*;
use engine::App;
use engine::core::CorePlugin;
use engine::core::camera_control::{CameraInput, OrbitController};
use engine::core::components::*;
use engine::core::scene::spawn_default_scene;
use engine::core::spawner::{Spawned, SphereSpawner};
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::capture::CapturePixels;
use engine::render::meshes::MeshCache;
use engine::render::timing::GpuTimings;
use engine_tests::adapters;
use glam::Vec3;

fn camera_app() -> (App, Entity) {
    let mut app = App::new();
    app.add_plugin(CorePlugin);
    let camera = Camera {
        eye: Vec3::new(0.0, 4.0, -11.0),
        target: Vec3::new(0.0, -1.5, 0.0),
        up: Vec3::Y,
        fov_y: 45f32.to_radians(),
        near: 0.1,
        far: 100.0,
    };
    let e = app.world.spawn((camera, OrbitController::for_camera(&camera))).id();
    app.update();
    (app, e)
}

fn input(app: &mut App, f: impl FnOnce(&mut CameraInput)) -> Camera {
    let mut i = app.world.resource_mut::<CameraInput>();
    i.viewport_height = 600.0;
    f(&mut i);
    app.update();
    *app.world
        .query_filtered::<&Camera, With<OrbitController>>()
        .single(&app.world)
        .unwrap()
}

#[test]
fn orbiting_keeps_the_distance_and_target_and_turns_the_eye() {
    let (mut app, _) = camera_app();
    let start = *app.world.query::<&Camera>().single(&app.world).unwrap();
    let d0 = start.eye.distance(start.target);
    // 100 px at 0.005 rad/px: a yaw of 0.5 rad about the vertical through the target.
    let c = input(&mut app, |i| i.orbit = [100.0, 0.0]);
    assert!((c.eye.distance(c.target) - d0).abs() < 1e-4);
    assert_eq!(c.target, start.target);
    let before = (start.eye - start.target).with_y(0.0).normalize();
    let after = (c.eye - c.target).with_y(0.0).normalize();
    assert!(
        (before.angle_between(after) - 0.5).abs() < 1e-3,
        "yaw {}",
        before.angle_between(after)
    );
    assert!(
        (c.eye.y - start.eye.y).abs() < 1e-4,
        "a horizontal drag keeps the height"
    );
    // Dragging far up or down stops short of the pole: the view stays valid.
    for drag in [1e5, -1e5] {
        let c = input(&mut app, |i| i.orbit = [0.0, drag]);
        let dir = (c.eye - c.target).normalize();
        assert!(
            dir.y.abs() < 0.9999 && dir.y.abs() > 0.99,
            "pitch clamped, got direction {dir}"
        );
        assert!(c.eye.is_finite());
    }
}

#[test]
fn zoom_scales_the_distance_pan_moves_both_and_reset_returns_home() {
    let (mut app, _) = camera_app();
    let start = *app.world.query::<&Camera>().single(&app.world).unwrap();
    let d0 = start.eye.distance(start.target);
    let c = input(&mut app, |i| i.zoom = 2.0);
    assert!((c.eye.distance(c.target) - d0 * 0.81).abs() < 1e-3, "two steps of 0.9");
    let c = input(&mut app, |i| i.zoom = 1e6);
    assert!(
        (c.eye.distance(c.target) - 0.1).abs() < 1e-4,
        "clamped at the closest distance"
    );
    let c0 = input(&mut app, |i| i.reset = true);
    assert!(c0.eye.distance(start.eye) < 1e-4 && c0.target == start.target);
    // A pan of one viewport height moves the target by the visible height at its distance.
    let c = input(&mut app, |i| i.pan = [0.0, 600.0]);
    let moved = c.target - start.target;
    let visible = 2.0 * d0 * (start.fov_y / 2.0).tan();
    assert!(
        (moved.length() - visible).abs() < 1e-3 * visible,
        "moved {} of {visible}",
        moved.length()
    );
    assert!(
        (c.eye - c.target - (start.eye - start.target)).length() < 1e-4,
        "pan keeps the view direction"
    );
    let c = input(&mut app, |i| i.reset = true);
    assert!(c.eye.distance(start.eye) < 1e-4 && c.target.distance(start.target) < 1e-5);
}

#[test]
fn idle_input_leaves_the_camera_unchanged() {
    let (mut app, e) = camera_app();
    let tick = app.world.entity(e).get_ref::<Camera>().unwrap().last_changed();
    input(&mut app, |_| {});
    assert_eq!(app.world.entity(e).get_ref::<Camera>().unwrap().last_changed(), tick);
}

#[test]
fn spawned_spheres_wander_and_are_drawn_then_removed() {
    for ctx in &adapters() {
        let mut r = HeadlessRenderer::with_context(ctx.clone(), HeadlessOptions::sized(160, 120)).unwrap();
        spawn_default_scene(r.world());
        r.set_time(2.0).unwrap();
        r.render().unwrap();
        let base = r.stats();
        r.world().resource_mut::<SphereSpawner>().spawn = 50;
        r.set_time(2.5).unwrap();
        r.render().unwrap();
        let spawned: Vec<Entity> = r
            .world()
            .query_filtered::<Entity, With<Spawned>>()
            .iter(r.world())
            .collect();
        assert_eq!(spawned.len(), 50);
        let grown = r.stats();
        // Every spawned sphere casts into both maps and is drawn lit unless culled...
        assert_eq!(
            grown.instances - base.instances,
            50 * 3 - (grown.culled - base.culled),
            "{base:?} → {grown:?}"
        );
        // ...in one instanced draw per mesh (LOD level) and pass, not one per
        // sphere; exact spheres (the default) share one hexagon, so a pass gains at
        // most a draw (the ripple and plain materials are separate draws).
        let meshes = r.world().resource::<MeshCache>().len() as u32;
        assert!(
            grown.draws <= 3 * (meshes + 1) && grown.draws - base.draws <= 3,
            "{meshes} meshes: {base:?} → {grown:?}"
        );
        let p0 = r.world().get::<GlobalTransform>(spawned[7]).unwrap().translation();
        r.set_time(3.5).unwrap();
        r.render().unwrap();
        let p1 = r.world().get::<GlobalTransform>(spawned[7]).unwrap().translation();
        assert!(p0.distance(p1) > 1e-3, "spawned spheres wander");
        r.world().resource_mut::<SphereSpawner>().remove = 50;
        r.set_time(4.0).unwrap();
        r.render().unwrap();
        assert_eq!(r.world().query::<&Spawned>().iter(r.world()).count(), 0);
        assert_eq!(
            r.world().query::<&Sphere>().iter(r.world()).count(),
            1,
            "the scene's own sphere stays"
        );
        assert!(ctx.take_errors("spawning").is_ok());
    }
}

#[test]
fn gpu_timings_name_every_pass_that_ran() {
    for ctx in &adapters() {
        let mut r = HeadlessRenderer::with_context(ctx.clone(), HeadlessOptions::default()).unwrap();
        spawn_default_scene(r.world());
        // What the adapter offers, not what the device was given: an engine
        // that forgot to ask for timestamp queries fails here.
        let supported = ctx.adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut timings = GpuTimings::default();
        for i in 0..20 {
            r.set_time(f64::from(i) * 0.1).unwrap();
            r.render().unwrap();
            timings = r.world().resource::<GpuTimings>().clone();
            if timings.passes.iter().any(|p| p.label == "compute") {
                break;
            }
            // Readbacks complete asynchronously; give the GPU a moment.
            let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
        }
        assert_eq!(timings.supported, supported);
        if !supported {
            assert!(timings.passes.is_empty());
            continue;
        }
        let labels: Vec<&str> = timings.passes.iter().map(|p| p.label).collect();
        assert_eq!(
            labels,
            ["shadow", "shadow", "lit", "compute"],
            "first frame's passes, in order"
        );
        assert!(timings.passes.iter().all(|p| p.ms.is_finite() && p.ms >= 0.0));
        assert!(timings.ms_of("lit") > 0.0, "the lit pass takes time: {timings:?}");
        assert!(timings.frame >= 1);
    }
}

#[test]
fn shadow_filters_change_only_the_shadow_edges() {
    for ctx in &adapters() {
        let mut images = Vec::new();
        for filter in ShadowFilter::ALL {
            let mut r = HeadlessRenderer::with_context(
                ctx.clone(),
                HeadlessOptions {
                    width: 320,
                    height: 240,
                    format: wgpu::TextureFormat::Rgba16Float,
                    ..HeadlessOptions::default()
                },
            )
            .unwrap();
            spawn_default_scene(r.world());
            r.world().resource_mut::<ShadowSettings>().filter = filter;
            let capture = r.render_at(3.0).unwrap();
            let CapturePixels::LinearF32(px) = capture.pixels else {
                panic!("float capture expected")
            };
            assert!(
                px.iter().flatten().all(|c| c.is_finite()),
                "{filter:?}: non-finite pixel"
            );
            images.push(px);
        }
        let differ = |a: &[[f32; 4]], b: &[[f32; 4]], eps: f32| {
            a.iter()
                .zip(b)
                .filter(|(p, q)| (0..3).any(|c| (p[c] - q[c]).abs() > eps))
                .count() as f64
                / a.len() as f64
        };
        let [single, hw, pcf3, pcf5] = [&images[0], &images[1], &images[2], &images[3]];
        // Each wider filter changes some pixels (the penumbra) …
        for (name, other) in [("hardware 2×2", hw), ("PCF 3×3", pcf3), ("PCF 5×5", pcf5)] {
            let share = differ(single, other, 0.002);
            assert!(share > 0.0005, "{name} looks like the single tap ({share})");
            // … and only those: edges, a few per cent of the frame.
            assert!(
                share < 0.05,
                "{name} differs from the single tap on {:.1}% of the frame",
                share * 100.0
            );
        }
        assert!(differ(pcf3, pcf5, 0.002) > 0.0, "5×5 is softer than 3×3");
    }
}
