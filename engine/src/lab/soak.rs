//! The soak harness: many headless frames while the scene changes (spheres
//! spawned and removed, the target resized, frames captured), sampling host
//! memory and the live GPU buffers and textures at the same point of every
//! cycle. After warm-up, nothing should grow. Used by `tests/soak.rs` (short)
//! and `game bench soak` (long).

use bevy_ecs::prelude::*;
use glam::Vec3;

use crate::core::components::*;
use crate::core::scene::spawn_default_scene;
use crate::error::EngineError;
use crate::headless::{HeadlessOptions, HeadlessRenderer};
use crate::render::context::GpuContext;

/// Frames per cycle of changes.
pub const CYCLE: u64 = 400;

/// One sample, taken at the end of a cycle (same scene, same target size).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SoakSample {
    /// Frames rendered so far.
    pub frame: u64,
    /// Resident host memory, bytes (Linux; 0 elsewhere).
    pub rss_bytes: u64,
    /// Live GPU buffers.
    pub buffers: isize,
    /// Live GPU textures (unreliable on Vulkan with wgpu 30: see [`GpuContext::live_resources`]).
    pub textures: isize,
    /// Bytes of live buffer memory.
    pub buffer_bytes: isize,
    /// Bytes of live texture memory.
    pub texture_bytes: isize,
}

/// What a soak run measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SoakReport {
    /// Samples, one per cycle.
    pub samples: Vec<SoakSample>,
    /// Cycles treated as warm-up.
    pub warmup_cycles: usize,
}

impl SoakReport {
    /// Host memory growth from the first sample after warm-up to the last, percent.
    pub fn rss_growth_percent(&self) -> f64 {
        let after = &self.samples[self.warmup_cycles.min(self.samples.len().saturating_sub(1))..];
        match (after.first(), after.last()) {
            (Some(a), Some(b)) if a.rss_bytes > 0 => (b.rss_bytes as f64 / a.rss_bytes as f64 - 1.0) * 100.0,
            _ => 0.0,
        }
    }

    /// Whether live buffers, buffer memory and texture memory were the same at
    /// every sample after warm-up (and the texture count too where it is reliable).
    pub fn gpu_objects_constant(&self, texture_count_reliable: bool) -> bool {
        let after = &self.samples[self.warmup_cycles.min(self.samples.len())..];
        let key = |s: &SoakSample| {
            (
                s.buffers,
                s.buffer_bytes,
                s.texture_bytes,
                if texture_count_reliable { s.textures } else { 0 },
            )
        };
        after.windows(2).all(|w| key(&w[0]) == key(&w[1]))
    }
}

/// Resident set size of this process, bytes.
pub fn rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1).and_then(|p| p.parse::<u64>().ok()))
        .map_or(0, |pages| pages * 4096)
}

#[derive(Component)]
struct Visitor;

/// Renders `cycles × CYCLE` frames of the default scene at small sizes while
/// it changes; `progress` is called after every cycle.
pub fn run(
    ctx: &GpuContext,
    cycles: u64,
    warmup_cycles: usize,
    mut progress: impl FnMut(&SoakSample),
) -> Result<SoakReport, EngineError> {
    let options = HeadlessOptions {
        width: 64,
        height: 48,
        ..HeadlessOptions::default()
    };
    let mut r = HeadlessRenderer::with_context(ctx.clone(), options)?;
    spawn_default_scene(r.world());
    let mut samples = Vec::new();
    let mut frame = 0u64;
    for cycle in 0..cycles {
        for k in 0..CYCLE {
            match k {
                0 => {
                    // Visitors of a size new to this cycle: their meshes must be freed again.
                    for i in 0..3u32 {
                        let radius = 0.3 + 0.01 * (cycle % 50) as f32 + 0.1 * i as f32;
                        r.world().spawn((
                            Visitor,
                            Sphere {
                                radius,
                                lat_bands: 16 + 8 * i,
                                lon_bands: 16 + 8 * i,
                            },
                            Material::default(),
                            Transform::from_translation(Vec3::new(i as f32 * 2.0 - 2.0, -4.0, 0.0)),
                            GlobalTransform::default(),
                            ShadowCaster,
                        ));
                    }
                }
                100 => r.resize(80, 60)?,
                150 => {
                    r.capture()?;
                }
                200 => {
                    let visitors: Vec<Entity> = r
                        .world()
                        .query_filtered::<Entity, With<Visitor>>()
                        .iter(r.world())
                        .collect();
                    for e in visitors {
                        r.world().despawn(e);
                    }
                }
                300 => r.resize(64, 48)?,
                _ => {}
            }
            r.set_time(frame as f64 / 60.0)?;
            r.render()?;
            frame += 1;
        }
        let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
        let (buffers, textures) = ctx.live_resources();
        let (buffer_bytes, texture_bytes) = ctx.live_memory();
        let sample = SoakSample {
            frame,
            rss_bytes: rss_bytes(),
            buffers,
            textures,
            buffer_bytes,
            texture_bytes,
        };
        progress(&sample);
        samples.push(sample);
    }
    Ok(SoakReport { samples, warmup_cycles })
}
