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
    /// Sustained growth of the floor of host memory, percent, or 0 where it
    /// did not keep growing. The samples after warm-up are cut into thirds
    /// and each third's least resident size taken: a leak raises that floor
    /// third after third, so the growth from the first third's floor to the
    /// last's is returned when both steps rose. An allocator that takes one
    /// more arena once (llvmpipe's GL steps by 2 MiB, 1.2 % of the process,
    /// and stays there) raises one step only, and moves of ±3 % that come
    /// back do not raise a floor at all. Nor does a floor that climbs back
    /// towards a size the process already held: a leak's last floor is above
    /// every sample before it, warm-up included (llvmpipe's GL, in CI: 185 MiB
    /// at frame 800, then floors of 182.5, 183.0 and 184.6 MiB).
    pub fn rss_sustained_growth_percent(&self) -> f64 {
        let after: Vec<u64> = self.samples[self.warmup_cycles.min(self.samples.len())..]
            .iter()
            .map(|s| s.rss_bytes)
            .collect();
        let third = after.len() / 3;
        if third == 0 {
            return 0.0;
        }
        let floor = |k: usize| {
            let end = if k == 2 { after.len() } else { (k + 1) * third };
            after[k * third..end].iter().copied().min().unwrap_or(0)
        };
        let (a, b, c) = (floor(0), floor(1), floor(2));
        let start_of_last = self.warmup_cycles.min(self.samples.len()) + 2 * third;
        let held_before = self.samples[..start_of_last]
            .iter()
            .map(|s| s.rss_bytes)
            .max()
            .unwrap_or(0);
        if a > 0 && b > a && c > b && c > held_before {
            (c as f64 / a as f64 - 1.0) * 100.0
        } else {
            0.0
        }
    }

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

#[cfg(test)]
mod tests {
    use super::*;

    fn report(rss_mib: &[u64], warmup_cycles: usize) -> SoakReport {
        let samples = rss_mib
            .iter()
            .enumerate()
            .map(|(i, &m)| SoakSample {
                frame: (i as u64 + 1) * CYCLE,
                rss_bytes: m << 20,
                buffers: 1,
                textures: 1,
                buffer_bytes: 0,
                texture_bytes: 0,
            })
            .collect();
        SoakReport { samples, warmup_cycles }
    }

    #[test]
    fn a_steady_leak_is_sustained_growth() {
        // 1 MiB a cycle on 160 MiB, after three cycles of warm-up.
        let r = report(&[150, 155, 158, 160, 161, 162, 163, 164, 165], 3);
        let g = r.rss_sustained_growth_percent();
        assert!((g - (164.0 / 160.0 - 1.0) * 100.0).abs() < 1e-9, "{g}");
    }

    #[test]
    fn one_step_that_stays_and_moves_that_come_back_are_not() {
        // The CI run that failed the old floor check: one 2 MiB step, then flat.
        let step = report(&[163, 163, 164, 164, 166, 166, 166, 166, 166], 3);
        assert_eq!(step.rss_sustained_growth_percent(), 0.0);
        // ±3 % and back.
        let noise = report(&[160, 160, 160, 160, 165, 160, 155, 160, 164], 3);
        assert_eq!(noise.rss_sustained_growth_percent(), 0.0);
        // Floors that climb back below a size held before (CI, llvmpipe's GL, MiB).
        let back = report(&[172, 176, 176, 174, 175, 175, 175, 176, 176], 3);
        assert_eq!(back.rss_sustained_growth_percent(), 0.0);
        // The same climb past every earlier sample is growth.
        let past = report(&[172, 173, 173, 174, 175, 175, 175, 176, 176], 3);
        assert!(past.rss_sustained_growth_percent() > 1.0);
        // Too few samples to tell: nothing claimed.
        assert_eq!(report(&[160, 170], 0).rss_sustained_growth_percent(), 0.0);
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
    // Meshes are what comes and goes per sphere size (exact spheres make
    // nothing per sphere but the instance slots both modes share), so the
    // soak draws meshes.
    r.world().insert_resource(crate::core::components::SphereMode::Mesh);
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
