//! The exact-sphere runs that the GPU's occlusion test packed this frame
//! ([`PackedDraws`]): each run's unhidden slots, compacted in order to the
//! front of the same range of a second slot buffer, and one indirect draw
//! per run whose instance count the GPU writes. `gpu_occlusion` fills it;
//! the passes' instanced draws read it, so a run it holds is drawn
//! indirectly over its unhidden spheres only.

use bevy_ecs::prelude::*;

use super::context::GpuContext;
use super::data::Work;
use super::gpu_types::INSTANCE_STRIDE;
use super::upload::DirtyUpload;

/// Bytes of one indirect draw (`[vertices, instances, first vertex, first instance]`).
pub const DRAW_ARGS_BYTES: u64 = 16;

/// One pass's packed runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PackedPass {
    /// The pass: 0 the lit pass, 1 + k shadow layer k.
    pub pass: usize,
    /// Its first indirect draw (one per run, in order).
    pub first_draw: usize,
    /// Its runs as (first instance, instances).
    pub runs: [(u32, u32); 2],
}

/// The packed slots, the runs' indirect draws and this frame's packed passes.
#[derive(Resource)]
pub struct PackedDraws {
    slots: wgpu::Buffer,
    draws: DirtyUpload<[u32; 4]>,
    passes: Vec<PackedPass>,
}

fn slots_buffer(ctx: &GpuContext, bytes: u64) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("packed instance slots"),
        size: bytes.max(INSTANCE_STRIDE),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

impl PackedDraws {
    /// Empty, with room for `draws` indirect draws to start with.
    pub fn new(ctx: &GpuContext, draws: u64) -> Self {
        Self {
            slots: slots_buffer(ctx, INSTANCE_STRIDE),
            draws: DirtyUpload::new(
                ctx,
                "packed draws",
                wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT | wgpu::BufferUsages::COPY_SRC,
                draws,
            ),
            passes: Vec::new(),
        }
    }

    /// Forgets this frame's packed passes (none is drawn packed until
    /// [`Self::prepare`] names it again).
    pub fn clear(&mut self) {
        self.passes.clear();
    }

    /// Makes room for slots laid out as an instance buffer of
    /// `instance_bytes`, writes one draw of `vertices` per run of `passes`
    /// (the GPU writes their instances) and takes `passes` as this frame's.
    pub fn prepare(&mut self, ctx: &GpuContext, instance_bytes: u64, vertices: u32, passes: Vec<PackedPass>) -> Work {
        let mut done = Work::default();
        if self.slots.size() < instance_bytes {
            self.slots = slots_buffer(ctx, instance_bytes);
            done.resources_created += 1;
        }
        let args: Vec<[u32; 4]> = passes
            .iter()
            .flat_map(|p| p.runs.map(|_| [vertices, 0, 0, 0]))
            .collect();
        done += self.draws.write(ctx, &args, false);
        self.passes = passes;
        done
    }

    /// Where the run of `count` instances from `first` in pass `pass` draws
    /// from, when this frame packed it: its range of the packed slots and
    /// the offset of its indirect draw in [`Self::draw_args`].
    pub fn draw_of(&self, pass: usize, first: u32, count: u32) -> Option<(wgpu::BufferSlice<'_>, u64)> {
        let packed = self.passes.iter().find(|p| p.pass == pass)?;
        let run = packed.runs.iter().position(|&r| r == (first, count) && count > 0)?;
        let start = u64::from(first) * INSTANCE_STRIDE;
        let end = start + u64::from(count) * INSTANCE_STRIDE;
        let at = (packed.first_draw + run) as u64 * DRAW_ARGS_BYTES;
        Some((self.slots.slice(start..end), at))
    }

    /// The packed slots (the instance buffer's layout).
    pub fn slots(&self) -> &wgpu::Buffer {
        &self.slots
    }

    /// The indirect draws, two per packed pass.
    pub fn draw_args(&self) -> &wgpu::Buffer {
        self.draws.buffer()
    }

    /// This frame's packed passes.
    pub fn passes(&self) -> &[PackedPass] {
        &self.passes
    }
}
