//! The engine skips what a frame doesn't need, proven with the frame counters
//! (`FrameStats`): passes, draws, dispatches, uploads, waits — on each adapter.
//!
//! The engine's counters are cross-checked against what the device saw
//! (`engine_tests::observe_frame`): wgpu's own counts of buffers, textures,
//! bind groups and pipelines, the queue's submissions, and the passes the GPU
//! timed. A pass or an allocation that forgets to count itself fails here,
//! and so does an unchanged frame that does work it does not count.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Duration;

use engine::core::components::*;
use engine::core::motion::{ColorCycle, Orbit, Spin, Wander};
use engine::core::scene::{DefaultScene, spawn_default_scene};
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::context::GpuContext;
use engine::render::data::{FrameStats, SubmitCpu};
use engine::render::gpu_types::{GpuLights, GpuObject, GpuShadowViewSlot, GpuView};
use engine::render::shadow::ShadowMaps;
use engine::render::{RenderSettings, SkipMode};
use engine_tests::{adapters, observe_frame};
use glam::Vec3;

fn default_scene(ctx: &GpuContext) -> (HeadlessRenderer, DefaultScene) {
    let mut r = HeadlessRenderer::with_context(ctx.clone(), HeadlessOptions::sized(160, 120)).unwrap();
    let scene = spawn_default_scene(r.world());
    (r, scene)
}

/// The default scene with every motion component removed: nothing moves by itself.
fn still_scene(ctx: &GpuContext) -> (HeadlessRenderer, DefaultScene) {
    let (mut r, scene) = default_scene(ctx);
    let w = r.world();
    w.entity_mut(scene.sphere).remove::<(Wander, Spin)>();
    for l in scene.lights {
        w.entity_mut(l)
            .remove::<(Orbit, ColorCycle)>()
            .insert(Transform::from_translation(Vec3::new(4.0, 5.0, -2.0)));
    }
    (r, scene)
}

fn frame(r: &mut HeadlessRenderer, t: f64) -> FrameStats {
    r.set_time(t).unwrap();
    r.render().unwrap();
    r.stats()
}

/// A frame at `t` whose counters agree with what the device saw of it:
/// every pipeline counted; no buffer or texture created uncounted (some
/// counted ones may already be freed again, so at most as many as counted
/// are new); nothing new at all when nothing was counted; as many passes of
/// each kind as the GPU timed.
fn checked_frame(r: &mut HeadlessRenderer, t: f64) -> FrameStats {
    let (stats, seen, timed) = observe_frame(r, t);
    assert_eq!(
        stats.pipelines_created as isize, seen.pipelines,
        "pipelines: the engine counted {stats:?}, wgpu saw {seen:?}"
    );
    assert!(
        seen.buffers + seen.textures.unwrap_or(0) <= stats.resources_created as isize,
        "buffers or textures created uncounted: the engine counted {stats:?}, wgpu saw {seen:?}"
    );
    if stats.resources_created == 0 && stats.pipelines_created == 0 {
        assert!(
            seen.nothing_new(),
            "GPU objects appeared in a frame that counted none: {stats:?}\n{seen:?}"
        );
    }
    if let Some(labels) = timed {
        let timed = |label| labels.iter().filter(|&&l| l == label).count() as u32;
        assert_eq!(
            (stats.passes, stats.shadow_passes, stats.lit_passes, stats.dispatches),
            (labels.len() as u32, timed("shadow"), timed("lit"), timed("compute")),
            "passes the engine counted ({stats:?}) against the passes the GPU timed ({labels:?})"
        );
    }
    stats
}

#[test]
fn first_frame_runs_two_shadow_passes_one_lit_pass_and_one_dispatch_then_no_dispatch() {
    for ctx in &adapters() {
        assert!(
            ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY),
            "both software adapters time passes, so the counters are checked against the GPU's timestamps"
        );
        let (mut r, _) = default_scene(ctx);
        let first = checked_frame(&mut r, 1.0);
        assert_eq!(
            (first.shadow_passes, first.lit_passes, first.dispatches),
            (2, 1, 1),
            "first frame: {first:?}"
        );
        let second = checked_frame(&mut r, 1.1);
        assert_eq!(
            (second.shadow_passes, second.lit_passes, second.dispatches),
            (2, 1, 0),
            "second frame: {second:?}"
        );
        assert_eq!(second.gpu_waits, 0, "no frame waits for the GPU: {second:?}");
    }
}

#[test]
fn no_casting_light_means_no_shadow_pass_and_no_shadow_map_kept() {
    for ctx in &adapters() {
        let (mut r, scene) = default_scene(ctx);
        frame(&mut r, 1.0);
        assert!(
            r.world().resource::<ShadowMaps>().size > 1,
            "maps exist while lights cast"
        );
        for l in scene.lights {
            r.world().get_mut::<PointLight>(l).unwrap().casts_shadow = false;
        }
        let s = checked_frame(&mut r, 1.1);
        assert_eq!(s.shadow_passes, 0, "{s:?}");
        assert_eq!(s.lit_passes, 1);
        assert_eq!(
            r.world().resource::<ShadowMaps>().size,
            1,
            "the maps shrink to a 1×1 placeholder"
        );
    }
}

#[test]
fn a_light_whose_box_holds_no_caster_renders_no_map() {
    for ctx in &adapters() {
        let (mut r, scene) = default_scene(ctx);
        // Light 2 looks straight up from height 5: nothing is in its box.
        r.world()
            .get_mut::<PointLight>(scene.lights[1])
            .unwrap()
            .shadow_box
            .target = Vec3::new(0.0, 500.0, 0.0);
        let s = checked_frame(&mut r, 1.0);
        assert_eq!(s.shadow_passes, 1, "only light 1's box holds the sphere: {s:?}");
    }
}

#[test]
fn a_caster_outside_a_lights_box_is_not_drawn_into_its_map() {
    for ctx in &adapters() {
        let (mut r, _) = default_scene(ctx);
        let before = frame(&mut r, 1.0);
        r.world().spawn((
            Sphere::new(1.0, 16, 16).unwrap(),
            Material::default(),
            Transform::from_translation(Vec3::new(80.0, 0.0, 80.0)),
            GlobalTransform::default(),
            ShadowCaster,
        ));
        let after = frame(&mut r, 1.0);
        // Far outside both boxes and the view: no shadow draw, no lit draw.
        assert_eq!(after.draws, before.draws, "before {before:?}\nafter {after:?}");
        assert_eq!(after.culled, 1);
    }
}

#[test]
fn paused_and_unchanged_means_no_uploads_no_passes_and_the_last_image() {
    for ctx in &adapters() {
        let (mut r, _) = default_scene(ctx);
        r.render_at(1.0).unwrap();
        let a = r.render_at(2.0).unwrap();
        let s = r.stats();
        assert!(s.passes > 0 && s.bytes_uploaded > 0);
        // A drawn frame times its hand-over to the GPU and what follows it.
        let drawn = *r.world().resource::<SubmitCpu>();
        assert!(
            drawn.submit > Duration::ZERO && drawn.finish > Duration::ZERO && drawn.after > Duration::ZERO,
            "{drawn:?}"
        );
        let (again, seen, timed) = observe_frame(&mut r, 2.0);
        assert_eq!(
            *r.world().resource::<SubmitCpu>(),
            SubmitCpu::default(),
            "an unchanged frame submitted nothing, so timed nothing"
        );
        assert!(
            seen.nothing_new(),
            "the device saw new objects in an unchanged frame: {seen:?}"
        );
        assert_eq!(
            timed.unwrap_or_default(),
            Vec::<&str>::new(),
            "the GPU timed passes of an unchanged frame"
        );
        assert_eq!(
            (
                again.passes,
                again.draws,
                again.bytes_uploaded,
                again.submits,
                again.gpu_waits
            ),
            (0, 0, 0, 0, 0),
            "an unchanged frame did work: {again:?}"
        );
        let b = r.capture().unwrap();
        let s = r.stats();
        assert_eq!(
            (s.passes, s.gpu_waits, s.readbacks),
            (0, 0, 0),
            "the capture of an unchanged frame is the last image: {s:?}"
        );
        assert!(a == b, "the reused image differs from the last one drawn");
        let (mut fresh, _) = default_scene(ctx);
        assert!(
            b == fresh.render_at(2.0).unwrap(),
            "the reused image is not the frame at t = 2 as a new renderer draws it"
        );
        // A change makes the next frame real again.
        r.world().resource_mut::<ShadowSettings>().factor = 0.5;
        let c = r.capture().unwrap();
        assert!(r.stats().passes > 0 && a != c, "a changed setting must redraw");
    }
}

#[test]
fn a_sphere_moved_outside_the_view_is_one_draw_fewer() {
    for ctx in &adapters() {
        let (mut r, scene) = still_scene(ctx);
        let before = frame(&mut r, 0.0);
        r.world().get_mut::<Transform>(scene.sphere).unwrap().translation = Vec3::new(0.0, 0.0, -200.0);
        let after = frame(&mut r, 0.0);
        assert_eq!(after.culled, before.culled + 1);
        assert_eq!(
            after.ripple_draws + after.plain_draws,
            before.ripple_draws + before.plain_draws - 1,
            "{before:?}\n{after:?}"
        );
    }
}

#[test]
fn a_ripple_free_material_binds_the_ripple_free_variant() {
    for ctx in &adapters() {
        let (mut r, scene) = still_scene(ctx);
        let s = frame(&mut r, 0.0);
        assert_eq!(
            (s.ripple_draws, s.plain_draws),
            (1, 1),
            "sphere rippled, plane not: {s:?}"
        );
        r.world().get_mut::<Material>(scene.sphere).unwrap().ripple = false;
        let s = frame(&mut r, 0.0);
        assert_eq!((s.ripple_draws, s.plain_draws), (0, 2), "{s:?}");
        // Amplitude 0 also selects it, for every material.
        r.world().get_mut::<Material>(scene.sphere).unwrap().ripple = true;
        r.world().resource_mut::<Ripple>().amplitude = 0.0;
        let s = frame(&mut r, 0.0);
        assert_eq!((s.ripple_draws, s.plain_draws), (0, 2), "{s:?}");
    }
}

#[test]
fn time_is_uploaded_only_when_the_ripple_needs_it_and_objects_only_when_they_change() {
    for ctx in &adapters() {
        let (mut r, scene) = still_scene(ctx);
        frame(&mut r, 0.0);
        // Rippling: a new time re-uploads the view (its phase) and nothing else.
        let s = frame(&mut r, 1.0);
        assert_eq!(s.bytes_uploaded, std::mem::size_of::<GpuView>() as u64, "{s:?}");
        // No ripple: a new time is no change at all.
        r.world().resource_mut::<Ripple>().amplitude = 0.0;
        frame(&mut r, 2.0);
        let s = frame(&mut r, 3.0);
        assert_eq!((s.bytes_uploaded, s.passes), (0, 0), "time alone changed: {s:?}");
        // Moving the plane (no caster) uploads that object only.
        r.world().get_mut::<Transform>(scene.plane).unwrap().translation.x += 0.5;
        let s = frame(&mut r, 3.0);
        assert_eq!(s.bytes_uploaded, std::mem::size_of::<GpuObject>() as u64, "{s:?}");
        // Moving the sphere, a caster, also moves the shadow maps fitted to
        // it: the lights uniform and the two lights' shadow views, and no more
        // (not the view, not the instance slots).
        r.world().get_mut::<Transform>(scene.sphere).unwrap().translation.x += 0.5;
        let s = frame(&mut r, 3.0);
        let views = 2 * std::mem::size_of::<GpuShadowViewSlot>();
        let expected = std::mem::size_of::<GpuObject>() + std::mem::size_of::<GpuLights>() + views;
        assert_eq!(s.bytes_uploaded, expected as u64, "{s:?}");
    }
}

#[test]
fn everything_every_frame_mode_does_all_the_work_and_waits() {
    for ctx in &adapters() {
        let (mut r, _) = default_scene(ctx);
        r.world().resource_mut::<RenderSettings>().skip = SkipMode::Never;
        frame(&mut r, 1.0);
        let s = frame(&mut r, 1.0);
        assert_eq!((s.shadow_passes, s.lit_passes, s.dispatches), (2, 1, 1), "{s:?}");
        assert!(s.gpu_waits >= 1, "the forced mode waits like the original: {s:?}");
        assert!(s.bytes_uploaded > 0);
    }
}

#[test]
fn capturing_an_unchanged_frame_that_was_not_captured_draws_it() {
    for ctx in &adapters() {
        let (mut r, _) = default_scene(ctx);
        // A captured frame, then a newer one drawn without a capture.
        r.render_at(1.0).unwrap();
        frame(&mut r, 2.0);
        let image = r.capture().expect("the pixels of the current frame");
        assert!(r.stats().passes > 0, "it had to be drawn again to be read");
        let (mut fresh, _) = default_scene(ctx);
        assert!(
            image == fresh.render_at(2.0).unwrap(),
            "the capture is not the frame at t = 2 (an older capture handed back?)"
        );
    }
}
