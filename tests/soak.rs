//! Long-run robustness, the short version for CI (`game bench soak` runs the
//! long one): frames while spheres come and go, the target is resized and
//! frames are captured; after warm-up host memory does not keep growing (its
//! floor rising third after third by more than 1 % in all) and
//! the live GPU buffers and textures are the same at every sample. And a lost
//! device is reported as such, cleanly.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use engine::EngineError;
use engine::core::scene::spawn_default_scene;
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::context::GpuContext;
use engine_tests::adapters;

#[test]
fn memory_and_gpu_objects_stay_flat_over_changing_frames() {
    for ctx in &adapters() {
        let report = engine::lab::soak::run(ctx, 9, 3, |_| {}).unwrap();
        let growth = report.rss_growth_percent();
        let floor = report.rss_sustained_growth_percent();
        let table: Vec<String> = report.samples.iter().map(|s| format!("{s:?}")).collect();
        // A leak raises the floor of resident memory every cycle; llvmpipe's
        // GL moves it by ±3 % between cycles and back, and once took one
        // more 2 MiB arena and kept it (1.2 %): neither keeps growing.
        assert!(
            floor <= 1.0 && growth <= 6.0,
            "{}: host memory's floor kept growing, {floor:.2} % after warm-up ({growth:.2} % first to last):\n{}",
            ctx.describe(),
            table.join("\n")
        );
        let texture_count_reliable = ctx.info.backend != wgpu::Backend::Vulkan;
        assert!(
            report.gpu_objects_constant(texture_count_reliable),
            "{}: live GPU objects changed:\n{}",
            ctx.describe(),
            table.join("\n")
        );
        assert!(
            report.samples.iter().all(|s| s.buffers > 0),
            "the counters must count something"
        );
    }
}

#[test]
fn a_leak_would_be_seen_by_the_counters() {
    // The check must be able to fail: buffers created and kept show up.
    let ctx = &adapters()[0];
    let (before, _) = ctx.live_resources();
    let kept: Vec<wgpu::Buffer> = (0..5)
        .map(|_| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: None,
                size: 256,
                usage: wgpu::BufferUsages::UNIFORM,
                mapped_at_creation: false,
            })
        })
        .collect();
    let (after, _) = ctx.live_resources();
    assert_eq!(after - before, 5, "five live buffers more");
    drop(kept);
}

fn renderer(ctx: &GpuContext) -> HeadlessRenderer {
    let mut r = HeadlessRenderer::with_context(ctx.clone(), HeadlessOptions::sized(64, 48)).unwrap();
    spawn_default_scene(r.world());
    r
}

#[test]
fn a_lost_device_is_reported_cleanly() {
    // Each adapter gets a device of its own: this one is destroyed.
    for backend in engine::render::context::backend_order() {
        let Ok(ctx) = GpuContext::new_headless_on(&[backend]) else {
            continue;
        };
        let mut r = renderer(&ctx);
        r.render_at(1.0).unwrap();
        ctx.lose_device();
        let err = r.render_at(2.0).expect_err("rendering on a destroyed device must fail");
        assert!(matches!(err, EngineError::DeviceLost(_)), "{}: {err}", ctx.describe());
        assert!(err.to_string().contains("device was lost"), "{err}");
        // And it stays an error, never a panic.
        assert!(r.render().is_err());
    }
}

#[test]
fn a_gpu_validation_error_is_reported_with_what_the_engine_was_doing() {
    for ctx in &adapters() {
        let mut r = renderer(ctx);
        r.render_at(1.0).unwrap();
        // Misuse the device behind the engine's back: MAP_READ with STORAGE is invalid.
        let _bad = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("invalid on purpose"),
            size: 64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let err = r.render_at(2.0).expect_err("the validation error must surface");
        let text = err.to_string();
        assert!(
            matches!(err, EngineError::Gpu { .. }) && text.contains("rendering frame"),
            "{}: {text}",
            ctx.describe()
        );
        r.render_at(3.0).expect("reported once, then rendering goes on");
    }
}
