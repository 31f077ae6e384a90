//! Frame cost, measured headless: per-pass GPU time from timestamp queries,
//! CPU time of update + prepare + encode + submit (with the update, the
//! encoder's finish and the submit apart), and frames per second
//! including the wait for the GPU to finish. Used by `game bench perf` and
//! `game bench accuracy`. The benchmark's second layout of many spheres, the
//! field, is [`crate::core::field::spawn_field`].

use std::collections::BTreeMap;
use std::time::Instant;

use bevy_ecs::prelude::*;

pub use crate::core::field::spawn_field;
use crate::error::EngineError;
use crate::headless::{HeadlessOptions, HeadlessRenderer};
use crate::render::context::GpuContext;
use crate::render::data::{FrameStats, SubmitCpu};
use crate::render::gpu_occlusion::OcclusionCounts;
use crate::render::timing::GpuTimings;

/// Warm-up frames before timing (pipelines, caches, first uploads).
pub const WARM_UP: u32 = 10;

/// Least warm-up wall time: a GPU that idled (while the accuracy sweep
/// compares images on the CPU, say) runs at a fraction of its clock until it
/// has been busy for a while. Measured on the H100: frames timed right after
/// such an idle spell took 5× as long as the same frames in `bench perf`.
pub const WARM_UP_SECONDS: f64 = 0.5;

/// Frames the timed loop lets the GPU queue before it waits, as a
/// swapchain of three images would. Without a limit a fast CPU submits every
/// timed frame before the GPU finishes the first, the few timestamp readback
/// buffers stay in flight, and no frame is timed: seen on the H100, where
/// four of the rows of one `bench perf` run came out without a GPU time.
pub const FRAMES_IN_FLIGHT: usize = 2;

/// What one configuration costs per frame.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FrameCost {
    /// Mean GPU milliseconds per pass label ("shadow" sums both maps), over timed frames.
    pub gpu_passes: BTreeMap<&'static str, f64>,
    /// Mean GPU milliseconds per frame (all passes); `None` without timestamp queries.
    pub gpu_ms: Option<f64>,
    /// Mean CPU milliseconds per frame: the update and render schedules (no GPU wait).
    pub cpu_ms: f64,
    /// The part of `cpu_ms` in the update schedule.
    pub update_ms: f64,
    /// The part of `cpu_ms` in `CommandEncoder::finish` ([`SubmitCpu`]).
    pub finish_ms: f64,
    /// Each encoder's own finish ([`SubmitCpu::finish_each`]), side by side
    /// when the frame has several.
    pub finish_each_ms: [f64; 3],
    /// The part of `cpu_ms` in `Queue::submit` ([`SubmitCpu`]).
    pub submit_ms: f64,
    /// The part of `cpu_ms` after the submit ([`SubmitCpu::after`]).
    pub after_ms: f64,
    /// Frames per second over the timed frames, the final wait for the GPU included.
    pub fps: f64,
    /// Counters of the last frame (draws, triangles, passes).
    pub stats: FrameStats,
    /// Exact spheres the occlusion test hid in a recent frame, over every pass.
    pub hidden: u32,
    /// Timed frames whose GPU times arrived (0 without timestamp queries).
    pub timed_frames: u32,
}

/// Renders `frames` animated frames (1/60 s apart, from t = 1) of the scene
/// `setup` builds into a `width × height` sRGB target with `msaa`, after
/// [`WARM_UP`] frames and [`WARM_UP_SECONDS`], with at most
/// [`FRAMES_IN_FLIGHT`] frames queued, and reports their cost.
pub fn measure(
    ctx: &GpuContext,
    (width, height): (u32, u32),
    msaa: u32,
    frames: u32,
    setup: &dyn Fn(&mut World),
) -> Result<FrameCost, EngineError> {
    let mut r = HeadlessRenderer::with_context(
        ctx.clone(),
        HeadlessOptions {
            width,
            height,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            msaa,
        },
    )?;
    setup(r.world());
    let frames = frames.max(1);
    let mut passes: BTreeMap<&'static str, f64> = BTreeMap::new();
    let (mut timed, mut cpu) = (0u32, 0.0);
    let (mut update, mut finish, mut submit, mut after) = (0.0, 0.0, 0.0, 0.0);
    let mut finish_each = [0.0; 3];
    // Warm up for WARM_UP frames and at least WARM_UP_SECONDS; every frame,
    // warm-up included, is 1/60 s after the last, so none is skipped as unchanged.
    let warm_start = Instant::now();
    let mut k = 0u32;
    while k < WARM_UP || warm_start.elapsed().as_secs_f64() < WARM_UP_SECONDS {
        r.set_time(1.0 + f64::from(k) / 60.0)?;
        r.render()?;
        k += 1;
        if k.is_multiple_of(8) {
            let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
        }
    }
    let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
    // Timings of warm-up frames may still arrive: count only frames after this one.
    let mut last_frame = r.stats().frame;
    let started = Instant::now();
    for i in 0..frames {
        let t0 = Instant::now();
        r.set_time(1.0 + f64::from(k + i) / 60.0)?;
        let t1 = Instant::now();
        r.render()?;
        cpu += t0.elapsed().as_secs_f64() * 1e3;
        update += (t1 - t0).as_secs_f64() * 1e3;
        let handed = *r.world().resource::<SubmitCpu>();
        finish += handed.finish.as_secs_f64() * 1e3;
        for (sum, each) in finish_each.iter_mut().zip(handed.finish_each) {
            *sum += each.as_secs_f64() * 1e3;
        }
        submit += handed.submit.as_secs_f64() * 1e3;
        after += handed.after.as_secs_f64() * 1e3;
        r.wait_for_queue(FRAMES_IN_FLIGHT);
        let t = r.world().resource::<GpuTimings>();
        // Timings arrive a few frames late: count each measured frame once.
        if t.frame > last_frame && !t.passes.is_empty() {
            last_frame = t.frame;
            timed += 1;
            for p in &t.passes {
                *passes.entry(p.label).or_default() += p.ms;
            }
        }
    }
    let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
    let wall = started.elapsed().as_secs_f64();
    // The GPU's test counts arrive a frame or two late; the CPU's are the
    // last frame's.
    let hidden = match r.world().get_resource::<OcclusionCounts>() {
        Some(counts) if counts.frame > 0 => counts.total(),
        _ => r.stats().occluded,
    };
    let n = f64::from(timed.max(1));
    for v in passes.values_mut() {
        *v /= n;
    }
    Ok(FrameCost {
        gpu_ms: (timed > 0).then(|| passes.values().sum()),
        gpu_passes: passes,
        cpu_ms: cpu / f64::from(frames),
        update_ms: update / f64::from(frames),
        finish_ms: finish / f64::from(frames),
        finish_each_ms: finish_each.map(|sum| sum / f64::from(frames)),
        submit_ms: submit / f64::from(frames),
        after_ms: after / f64::from(frames),
        fps: f64::from(frames) / wall.max(1e-9),
        stats: r.stats(),
        hidden,
        timed_frames: timed,
    })
}
