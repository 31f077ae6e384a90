//! Calibration: the shortened sweep that measures a frame-budget
//! [`Frontier`] on this adapter. Each candidate configuration ([`candidates`])
//! is timed at the output size ([`accuracy::gpu_time`]) and its FLIP mean
//! taken against one ground-truth frame, rendered once at a smaller error
//! size and one scene time ([`accuracy::flip_mean`]) — the truth is the
//! slow part, so it is made only once and only as large as the metric needs.
//! The non-dominated candidates are the frontier.

use std::time::Instant;

use super::accuracy::{self, Quality, SceneSetup, TimeSource};
use crate::budget::frontier::{Frontier, FrontierKey, FrontierPoint, FrontierSource};
use crate::core::components::{ShadowFilter, SphereMode};
use crate::error::EngineError;
use crate::render::context::GpuContext;

/// What a calibration measures and how long it may take.
#[derive(Debug, Clone)]
pub struct CalibrationOptions {
    /// Output size the times are for (the frontier's key).
    pub size: (u32, u32),
    /// Size of the ground truth and of the frames FLIP compares: the output
    /// scaled down to at most this width, aspect kept.
    pub error_width: u32,
    /// Scene time of the error frame, seconds.
    pub time: f64,
    /// The truth's samples per pixel are this squared.
    pub spp: u32,
    /// Timed frames per candidate (after the warm-up of [`crate::lab::perf::measure`]).
    pub frames: u32,
    /// The configurations tried; [`candidates`] by default.
    pub candidates: Vec<Quality>,
}

impl CalibrationOptions {
    /// The defaults for an output of `width × height`: errors at up to 480
    /// pixels wide, t = 3 s, 3 × 3 samples per pixel, 20 timed frames, [`candidates`].
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Self {
        Self {
            size: (width, height),
            error_width: 480,
            time: 3.0,
            spp: 3,
            frames: 20,
            candidates: candidates(ctx),
        }
    }

    /// The error frames' size.
    pub fn error_size(&self) -> (u32, u32) {
        let (w, h) = self.size;
        if w <= self.error_width {
            return (w, h);
        }
        let scale = f64::from(self.error_width) / f64::from(w);
        (self.error_width, ((f64::from(h) * scale).round() as u32).max(1))
    }
}

/// The shortened sweep: the engine's default (exact spheres), each knob
/// stepped down from it (render scale 75 and 50 %, fewer samples, smaller
/// maps and cheaper filters) and up (8× MSAA, a 2048² map with PCF 3 × 3),
/// the cheapest combinations, and the level-of-detail mesh, with sample
/// counts as this adapter runs them (configurations that become equal are measured once).
pub fn candidates(ctx: &GpuContext) -> Vec<Quality> {
    let d = Quality::engine_default();
    let e = Quality { lod: false, ..d }.exact();
    let cheap = ShadowFilter::Hardware2x2;
    let list = [
        d,
        Quality { msaa: 8, ..e },
        Quality { msaa: 2, ..e },
        Quality { msaa: 1, ..e },
        Quality { scale: 75, ..e },
        Quality { scale: 50, ..e },
        Quality {
            msaa: 1,
            scale: 75,
            ..e
        },
        Quality {
            msaa: 1,
            scale: 50,
            ..e
        },
        Quality {
            map_size: 512,
            filter: cheap,
            ..e
        },
        Quality {
            map_size: 2048,
            filter: ShadowFilter::Pcf3x3,
            ..e
        },
        Quality {
            map_size: 2048,
            filter: ShadowFilter::Pcf3x3,
            msaa: 8,
            ..e
        },
        Quality {
            msaa: 1,
            map_size: 512,
            filter: cheap,
            ..e
        },
        Quality {
            msaa: 1,
            map_size: 512,
            filter: cheap,
            scale: 50,
            ..e
        },
        Quality {
            msaa: 1,
            map_size: 256,
            filter: ShadowFilter::SingleTap,
            scale: 25,
            ..e
        },
        Quality {
            mode: SphereMode::Mesh,
            bands: 32,
            lod: true,
            ..d
        },
        Quality {
            mode: SphereMode::Mesh,
            bands: 8,
            lod: false,
            msaa: 1,
            map_size: 256,
            filter: ShadowFilter::SingleTap,
            scale: 25,
        },
    ];
    accuracy::as_run(ctx, list)
}

/// Every candidate as measured, and the frontier of them.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The frontier.
    pub frontier: Frontier,
    /// Every candidate, in the order tried.
    pub measured: Vec<FrontierPoint>,
    /// Wall seconds the calibration took.
    pub seconds: f64,
}

/// Measures the frontier of `setup`'s scene on `ctx` with `options`;
/// `progress(done, total, what)` is called before each step.
pub fn calibrate(
    ctx: &GpuContext,
    options: &CalibrationOptions,
    setup: SceneSetup,
    progress: &mut dyn FnMut(usize, usize, &str),
) -> Result<Calibration, EngineError> {
    let started = Instant::now();
    let total = 1 + 2 * options.candidates.len();
    progress(0, total, "ground truth");
    let truth = accuracy::reference_frame(ctx, options.error_size(), options.time, options.spp, setup)?;
    let mut step = 1;
    let mut times = Vec::new();
    let mut source = TimeSource::GpuTimestamps;
    // All timings first, back to back, so the GPU stays at its clock.
    for q in &options.candidates {
        progress(step, total, &format!("timing {}", q.label()));
        let (ms, s) = accuracy::gpu_time(ctx, options.size, q, options.frames, setup)?;
        source = s;
        times.push(ms);
        step += 1;
    }
    let mut measured = Vec::new();
    for (q, ms) in options.candidates.iter().zip(times) {
        progress(step, total, &format!("error {}", q.label()));
        let flip = accuracy::flip_mean(ctx, &truth, options.time, q, setup)?;
        measured.push(FrontierPoint { quality: *q, ms, flip });
        step += 1;
    }
    progress(total, total, "done");
    let key = FrontierKey::of(&ctx.info, options.size.0, options.size.1);
    let time_source = match source {
        TimeSource::GpuTimestamps => "GPU timestamps",
        TimeSource::CpuWall => "CPU wall",
    };
    let frontier = Frontier::from_measured(key, FrontierSource::Calibrated, time_source, &measured)
        .map_err(|e| EngineError::Calibration(e.to_string()))?;
    Ok(Calibration {
        frontier,
        measured,
        seconds: started.elapsed().as_secs_f64(),
    })
}
