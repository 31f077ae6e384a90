//! CPU time of one frame of the default scene at 1920 × 1080, 4× MSAA, two
//! 2048² shadow maps: the render schedule alone (prepare + encode + submit)
//! and with the update schedule before it; also with 1 000 extra wandering
//! spheres, and with 99 999 drawn exactly (the prepare at scale, into a
//! 320 × 180 target: exact spheres' CPU work does not depend on its size, and a
//! software adapter's GPU wait, outside the timing, stays short). The GPU is waited for between iterations, outside the timing,
//! so only CPU work is measured: `cargo bench -p engine --bench frame_cpu`.
//! Beside them, the floor of any frame on this driver: an encoder, one render
//! pass that only clears the same 1920 × 1080 target, and a submit.

#![allow(missing_docs, clippy::unwrap_used)]

use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use engine::core::components::{ShadowSettings, SphereMode};
use engine::core::scene::spawn_default_scene;
use engine::core::spawner::SphereSpawner;
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::context::GpuContext;

fn renderer(ctx: &GpuContext, extra: u32, mode: SphereMode) -> HeadlessRenderer {
    // The exact spheres' CPU work does not depend on the target's size (no
    // level of detail): a small one keeps a software adapter's GPU wait,
    // outside the timing, short.
    let (width, height) = if mode == SphereMode::Exact {
        (320, 180)
    } else {
        (1920, 1080)
    };
    let mut r = HeadlessRenderer::with_context(
        ctx.clone(),
        HeadlessOptions {
            width,
            height,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            msaa: 4,
        },
    )
    .unwrap();
    spawn_default_scene(r.world());
    r.world().insert_resource(mode);
    r.world().resource_mut::<ShadowSettings>().map_size = 2048;
    r.world().resource_mut::<SphereSpawner>().spawn = extra;
    for i in 0..20 {
        r.set_time(1.0 + f64::from(i) / 60.0).unwrap();
        r.render().unwrap();
    }
    r
}

fn frame_cpu(c: &mut Criterion) {
    let ctx = GpuContext::new_headless().unwrap();
    eprintln!("adapter: {}", ctx.describe());
    let mut group = c.benchmark_group("frame_cpu");
    group.sample_size(20).measurement_time(Duration::from_secs(3));
    for (extra, mode) in [
        (0u32, SphereMode::Mesh),
        (1_000, SphereMode::Mesh),
        (99_999, SphereMode::Exact),
    ] {
        let mut r = renderer(&ctx, extra, mode);
        let mut t = 2.0;
        for with_update in [false, true] {
            let name = match (with_update, mode) {
                (false, SphereMode::Mesh) => "render",
                (true, SphereMode::Mesh) => "update+render",
                (false, SphereMode::Exact) => "render exact",
                (true, SphereMode::Exact) => "update+render exact",
            };
            group.bench_with_input(BenchmarkId::new(name, 1 + extra), &extra, |b, _| {
                b.iter_custom(|iters| {
                    let mut spent = Duration::ZERO;
                    for _ in 0..iters {
                        t += 1.0 / 60.0;
                        let start = Instant::now();
                        r.set_time(t).unwrap();
                        let update = start.elapsed();
                        let start = Instant::now();
                        r.render().unwrap();
                        spent += start.elapsed() + if with_update { update } else { Duration::ZERO };
                        let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
                    }
                    spent
                })
            });
        }
    }
    let mut r = renderer(&ctx, 0, SphereMode::Mesh);
    let target = r.world().resource::<engine::render::data::FrameTarget>();
    let view = target.view.clone().unwrap();
    group.bench_function("clear+submit", |b| {
        b.iter_custom(|iters| {
            let mut spent = Duration::ZERO;
            for _ in 0..iters {
                let start = Instant::now();
                clear_and_submit(&ctx, &view);
                spent += start.elapsed();
                let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
            }
            spent
        })
    });
    group.finish();
}

/// The least a frame can do: record a pass that clears `view`, submit it.
fn clear_and_submit(ctx: &GpuContext, view: &wgpu::TextureView) {
    let mut encoder = ctx
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("floor") });
    drop(encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("clear"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    }));
    ctx.queue.submit([encoder.finish()]);
}

criterion_group!(benches, frame_cpu);
criterion_main!(benches);
