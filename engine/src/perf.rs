//! Frame cost, measured headless: per-pass GPU time from timestamp queries,
//! CPU time of update + prepare + encode + submit, and frames per second
//! including the wait for the GPU to finish. Used by `game bench perf` and
//! `game bench accuracy`.

use std::collections::BTreeMap;
use std::time::Instant;

use bevy_ecs::prelude::*;

use crate::error::EngineError;
use crate::headless::{HeadlessOptions, HeadlessRenderer};
use crate::render::context::GpuContext;
use crate::render::frame::FrameStats;
use crate::render::timing::GpuTimings;

/// Warm-up frames before timing (pipelines, caches, first uploads).
pub const WARM_UP: u32 = 10;

/// What one configuration costs per frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FrameCost {
    /// Mean GPU milliseconds per pass label ("shadow" sums both maps), over timed frames.
    pub gpu_passes: BTreeMap<&'static str, f64>,
    /// Mean GPU milliseconds per frame (all passes); `None` without timestamp queries.
    pub gpu_ms: Option<f64>,
    /// Mean CPU milliseconds per frame: the update and render schedules (no GPU wait).
    pub cpu_ms: f64,
    /// Frames per second over the timed frames, the final wait for the GPU included.
    pub fps: f64,
    /// Counters of the last frame (draws, triangles, passes).
    pub stats: FrameStats,
}

/// Renders `frames` animated frames (1/60 s apart, from t = 1) of the scene
/// `setup` builds into a `width × height` sRGB target with `msaa`, after
/// [`WARM_UP`] frames, and reports their cost.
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
    let (mut timed, mut last_frame, mut cpu) = (0u32, 0u64, 0.0);
    let mut started = Instant::now();
    for i in 0..(WARM_UP + frames) {
        if i == WARM_UP {
            let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
            started = Instant::now();
        }
        let t0 = Instant::now();
        r.set_time(1.0 + f64::from(i) / 60.0)?;
        r.render()?;
        if i >= WARM_UP {
            cpu += t0.elapsed().as_secs_f64() * 1e3;
        }
        let t = r.world().resource::<GpuTimings>();
        // Timings arrive a few frames late: count each measured frame once.
        if i >= WARM_UP && t.frame > last_frame && !t.passes.is_empty() {
            last_frame = t.frame;
            timed += 1;
            for p in &t.passes {
                *passes.entry(p.label).or_default() += p.ms;
            }
        }
    }
    let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
    let wall = started.elapsed().as_secs_f64();
    let n = f64::from(timed.max(1));
    for v in passes.values_mut() {
        *v /= n;
    }
    Ok(FrameCost {
        gpu_ms: (timed > 0).then(|| passes.values().sum()),
        gpu_passes: passes,
        cpu_ms: cpu / f64::from(frames),
        fps: f64::from(frames) / wall.max(1e-9),
        stats: r.stats(),
    })
}
