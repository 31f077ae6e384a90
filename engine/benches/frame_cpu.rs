//! CPU time of one frame of the default scene at 1920 × 1080, 4× MSAA, two
//! 2048² shadow maps: the render schedule alone (prepare + encode + submit)
//! and with the update schedule before it; also with 1 000 extra wandering
//! spheres. The GPU is waited for between iterations, outside the timing, so
//! only CPU work is measured: `cargo bench -p engine --bench frame_cpu`.
//! And the prepare at scale: 100 000 exact spheres, the update and the render
//! schedule up to the submit (uploads, batches, encoding), timed by marker
//! systems around those sets and the update's steps — the submit itself is left out, because a
//! software adapter rasterises inside it; the target is 64 × 36 with 64²
//! maps, since none of that CPU work depends on sizes, to keep that
//! rasterising short. Again without occlusion culling and with it in
//! every pass, not only the shadow maps (what the culling costs), and with the instances ordered front to back and the camera
//! turning, so that every pass is ordered every frame. Last, the default
//! order (nearest first, the camera still) in both of `bench perf`'s
//! layouts: the cloud, and the field in which every sphere is in view.
//! Beside them, the floor of any frame on this driver: an encoder, one render
//! pass that only clears the same 1920 × 1080 target, and a submit.

#![allow(missing_docs, clippy::unwrap_used)]

use std::time::{Duration, Instant};

// The lab's steal meter, by path: the benches do not turn the lab on.
#[path = "../src/lab/host.rs"]
#[allow(dead_code, unused_imports)]
mod host;
#[path = "support/steps.rs"]
mod steps;

use bevy_ecs::prelude::*;
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use engine::Render;
use engine::core::components::{Camera, ShadowSettings, SphereMode};
use engine::core::field::spawn_field;
use engine::core::scene::spawn_default_scene;
use engine::core::spawner::SphereSpawner;
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::context::GpuContext;
use engine::render::draw_order::DrawOrder;
use engine::render::occlusion::{OcclusionCulling, OcclusionDevice};
use engine::render::schedule::{PrepareSet, RenderSet};
use steps::{Steps, mark_step};

/// The default scene with `extra` spawned spheres drawn in `mode`, into a
/// `size` target with `msaa` and shadow maps of `map` texels a side, after
/// `warm` frames.
struct Setup {
    extra: u32,
    /// The default scene's sphere and plane replaced by the field of
    /// `extra` + 1 spheres ([`spawn_field`]) instead of the spawner's cloud.
    field: bool,
    mode: SphereMode,
    size: (u32, u32),
    msaa: u32,
    map: u32,
    warm: u32,
}

fn renderer_with(ctx: &GpuContext, s: Setup) -> HeadlessRenderer {
    let mut r = HeadlessRenderer::with_context(
        ctx.clone(),
        HeadlessOptions {
            width: s.size.0,
            height: s.size.1,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            msaa: s.msaa,
        },
    )
    .unwrap();
    let handles = spawn_default_scene(r.world());
    r.world().insert_resource(s.mode);
    r.world().resource_mut::<ShadowSettings>().map_size = s.map;
    if s.field {
        let world = r.world();
        world.despawn(handles.sphere);
        world.despawn(handles.plane);
        let camera = *world.get::<Camera>(handles.camera).unwrap();
        spawn_field(world, s.extra + 1, &camera, 1920.0 / 1080.0);
    } else {
        r.world().resource_mut::<SphereSpawner>().spawn = s.extra;
    }
    for i in 0..s.warm {
        r.set_time(1.0 + f64::from(i) / 60.0).unwrap();
        r.render().unwrap();
    }
    r
}

/// 1920 × 1080, 4× MSAA, 2048² maps, 20 warm-up frames.
fn renderer(ctx: &GpuContext, extra: u32, mode: SphereMode) -> HeadlessRenderer {
    renderer_with(
        ctx,
        Setup {
            extra,
            field: false,
            mode,
            size: (1920, 1080),
            msaa: 4,
            map: 2048,
            warm: 20,
        },
    )
}

fn frame_cpu(c: &mut Criterion) {
    let steal = host::StealMeter::start();
    let ctx = GpuContext::new_headless().unwrap();
    eprintln!("adapter: {}", ctx.describe());
    let mut group = c.benchmark_group("frame_cpu");
    group.sample_size(20).measurement_time(Duration::from_secs(3));
    for (extra, mode) in [(0u32, SphereMode::Mesh), (1_000, SphereMode::Mesh)] {
        let mut r = renderer(&ctx, extra, mode);
        let mut t = 2.0;
        for with_update in [false, true] {
            let name = if with_update { "update+render" } else { "render" };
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
    // A software adapter takes seconds to rasterise each of these frames:
    // ten samples of one frame each.
    let mut group = c.benchmark_group("frame_cpu");
    group
        .sample_size(10)
        .sampling_mode(criterion::SamplingMode::Flat)
        .warm_up_time(Duration::from_millis(1))
        .measurement_time(Duration::from_secs(1));
    let (gpu, cpu) = (OcclusionDevice::Gpu, OcclusionDevice::Cpu);
    let listed = (Layout::Cloud, DrawOrder::AsListed);
    let culling = OcclusionCulling::default();
    record_at_scale(&ctx, &mut group, listed, culling, gpu);
    record_at_scale(&ctx, &mut group, listed, OcclusionCulling::Off, gpu);
    record_at_scale(&ctx, &mut group, listed, culling, cpu);
    record_at_scale(&ctx, &mut group, listed, OcclusionCulling::ShadowMaps, cpu);
    let nearest = DrawOrder::FrontToBack;
    record_at_scale(&ctx, &mut group, (Layout::CloudTurning, nearest), culling, gpu);
    // The default order (nearest first, reordered as the lights turn) with
    // the camera still, in both layouts of `bench perf`.
    record_at_scale(&ctx, &mut group, (Layout::Cloud, nearest), culling, gpu);
    record_at_scale(&ctx, &mut group, (Layout::Field, nearest), culling, gpu);
    group.finish();
    if let Some(sentence) = steal.sentence() {
        eprintln!("frame_cpu: {sentence}");
    }
}

/// When this frame's render schedule started, and when it had recorded
/// everything it submits.
#[derive(Resource, Default)]
struct Marks {
    start: Option<Instant>,
    recorded: Option<Instant>,
}

fn mark_start(mut m: ResMut<Marks>) {
    m.start = Some(Instant::now());
}

fn mark_recorded(mut m: ResMut<Marks>) {
    m.recorded = Some(Instant::now());
}

/// The update and the render schedule up to the submit, 100 000 exact spheres,
/// hidden ones culled in the passes `occlusion` says, tested on `device`
/// (the GPU's test costs the CPU only its recording).
/// The prepare at scale; with `DrawOrder::FrontToBack` the camera also
/// circles the scene by 6° a frame, so that every frame orders every pass
/// again (the most the ordering can cost).
/// How [`record_at_scale`] lays out and looks at its 100 000 spheres.
#[derive(Clone, Copy, PartialEq)]
enum Layout {
    /// The spawner's cloud, the camera still.
    Cloud,
    /// The cloud, the camera turning 6° a frame: every pass's order changes.
    CloudTurning,
    /// The field ([`spawn_field`]), the camera still.
    Field,
}

fn record_at_scale(
    ctx: &GpuContext,
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    (layout, order): (Layout, DrawOrder),
    occlusion: OcclusionCulling,
    device: OcclusionDevice,
) {
    let mut r = renderer_with(
        ctx,
        Setup {
            extra: 99_999,
            field: layout == Layout::Field,
            mode: SphereMode::Exact,
            size: (64, 36),
            msaa: 1,
            map: 64,
            warm: 5,
        },
    );
    let world = r.world();
    world.insert_resource(order);
    world.insert_resource(occlusion);
    world.insert_resource(device);
    let turning = layout == Layout::CloudTurning;
    let on_cpu = device == OcclusionDevice::Cpu;
    let name = match (layout, order, occlusion, on_cpu) {
        (Layout::CloudTurning, ..) => "update+record exact, front to back, turning",
        (Layout::Field, ..) => "update+record exact, field, nearest first",
        (Layout::Cloud, DrawOrder::FrontToBack, ..) => "update+record exact, nearest first",
        (_, _, occlusion, on_cpu) => match (occlusion, on_cpu) {
            (OcclusionCulling::Off, _) => "update+record exact, no occlusion culling",
            (OcclusionCulling::Everywhere, false) => "update+record exact",
            (OcclusionCulling::Everywhere, true) => "update+record exact, occlusion test on the CPU",
            (OcclusionCulling::ShadowMaps, _) => {
                "update+record exact, occlusion test on the CPU, in the shadow maps only"
            }
        },
    };
    world.init_resource::<Marks>();
    world.init_resource::<Steps>();
    // The update's steps first (its marks), then the render schedule's.
    world.schedule_scope(engine::Update, |_, s| steps::mark_update_steps(s));
    world.schedule_scope(Render, |_, s| {
        s.add_systems((
            mark_start.before(RenderSet::Need),
            mark_recorded.after(RenderSet::Copy).before(RenderSet::Submit),
        ));
        // Marks between the steps, each after the one it closes.
        s.add_systems(mark_step("").before(RenderSet::Need));
        let prepare = [
            (PrepareSet::Camera, "camera"),
            (PrepareSet::Objects, "objects"),
            (PrepareSet::Lights, "lights"),
            (PrepareSet::Batches, "batches"),
            (PrepareSet::Targets, "targets"),
            (PrepareSet::BindGroups, "bind groups"),
        ];
        s.add_systems(
            mark_step("need + begin")
                .after(RenderSet::Begin)
                .before(PrepareSet::Camera),
        );
        for pair in prepare.windows(2) {
            let ((done, name), (next, _)) = (pair[0], pair[1]);
            s.add_systems(mark_step(name).after(done).before(next));
        }
        s.add_systems(
            mark_step("bind groups")
                .after(PrepareSet::BindGroups)
                .before(RenderSet::Cull),
        );
        s.add_systems(mark_step("cull").after(RenderSet::Cull).before(RenderSet::Shadow));
        s.add_systems(mark_step("shadow").after(RenderSet::Shadow).before(RenderSet::Lit));
        s.add_systems(mark_step("lit").after(RenderSet::Lit).before(RenderSet::Overlay));
        s.add_systems(
            mark_step("overlay, compute, copy")
                .after(RenderSet::Copy)
                .before(RenderSet::Submit),
        );
    });
    let mut t = 2.0;
    r.render().unwrap();
    *r.world().resource_mut::<Steps>() = Steps::default();
    let turn = glam::Quat::from_rotation_y(if turning { 6f32.to_radians() } else { 0.0 });
    group.bench_function(BenchmarkId::new(name, 100_000), |b| {
        b.iter_custom(|iters| {
            let mut spent = Duration::ZERO;
            for _ in 0..iters {
                t += 1.0 / 60.0;
                let start = Instant::now();
                for mut camera in r.world().query::<&mut Camera>().iter_mut(r.world()) {
                    camera.eye = turn * camera.eye;
                }
                r.set_time(t).unwrap();
                spent += start.elapsed();
                r.render().unwrap();
                let m = r.world().resource::<Marks>();
                spent += m.recorded.unwrap() - m.start.unwrap();
                r.world().resource_mut::<Steps>().frames += 1;
                let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
            }
            spent
        })
    });
    let steps = r.world().resource::<Steps>();
    // Nothing ran where a filter left this benchmark out.
    if steps.frames == 0 {
        return;
    }
    eprintln!(
        "{name}/100000, ms a frame by step over {} frames: {}",
        steps.frames,
        steps.line(steps.frames, 2)
    );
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
