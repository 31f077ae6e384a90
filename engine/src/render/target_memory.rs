//! What an offscreen frame's targets will take, worked out before anything is
//! created, so a size the adapter cannot hold is refused with its limits
//! instead of failing half-way through the first frame with wgpu's
//! out-of-memory and validation messages.
//!
//! wgpu tells no adapter's memory size, but it tells two limits that bound a
//! target: the largest texture side (`max_texture_dimension_2d`) and the
//! largest buffer (`max_buffer_size`, which on Vulkan is also capped by the
//! driver's largest single allocation). Every target below is one allocation,
//! so each must fit the second.

use crate::error::{EngineError, SceneError};
use crate::render::context::GpuContext;
use crate::render::lit::{DEPTH_FORMAT, effective_samples};

/// The allocations of one offscreen frame, bytes each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TargetMemory {
    /// MSAA samples the lit pass will use on this adapter (the request, or the next lower it supports).
    pub samples: u32,
    /// The single-sample output texture.
    pub output: u64,
    /// The multisampled colour target (0 without MSAA).
    pub color: u64,
    /// The depth target, one value per sample.
    pub depth: u64,
    /// The buffer a capture reads the output back through (rows padded to 256 bytes).
    pub readback: u64,
}

impl TargetMemory {
    /// The targets of a `width × height` frame in `format` with `msaa` samples asked for.
    pub fn estimate(ctx: &GpuContext, width: u32, height: u32, format: wgpu::TextureFormat, msaa: u32) -> Self {
        let samples = effective_samples(ctx, format, msaa);
        let bpp = u64::from(format.block_copy_size(None).unwrap_or(4));
        let depth_bpp = u64::from(DEPTH_FORMAT.block_copy_size(None).unwrap_or(4));
        let pixels = u64::from(width) * u64::from(height);
        let row = (u64::from(width) * bpp).next_multiple_of(u64::from(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT));
        Self {
            samples,
            output: pixels * bpp,
            color: if samples > 1 {
                pixels * bpp * u64::from(samples)
            } else {
                0
            },
            depth: pixels * depth_bpp * u64::from(samples),
            readback: row * u64::from(height),
        }
    }

    /// All of them together.
    pub fn total(&self) -> u64 {
        self.output + self.color + self.depth + self.readback
    }

    /// The largest one, with its name.
    pub fn largest(&self) -> (&'static str, u64) {
        [
            ("output texture", self.output),
            ("MSAA colour target", self.color),
            ("depth target", self.depth),
            ("readback buffer", self.readback),
        ]
        .into_iter()
        .fold(
            ("output texture", 0),
            |best, next| if next.1 > best.1 { next } else { best },
        )
    }
}

fn mib(bytes: u64) -> u64 {
    bytes.div_ceil(1 << 20)
}

/// Refuses a `width × height` offscreen frame that this adapter cannot hold,
/// naming its limit and the estimated memory of the targets. Creates nothing.
pub fn check_offscreen_fits(
    ctx: &GpuContext,
    width: u32,
    height: u32,
    format: wgpu::TextureFormat,
    msaa: u32,
) -> Result<TargetMemory, EngineError> {
    let limits = ctx.device.limits();
    let memory = TargetMemory::estimate(ctx, width, height, format, msaa);
    let max_side = limits.max_texture_dimension_2d;
    let (name, largest) = memory.largest();
    // An empty target is bad input of one field, named as such.
    SceneError::count("target.width", u64::from(width), 1, u64::MAX)?;
    SceneError::count("target.height", u64::from(height), 1, u64::MAX)?;
    let reason = if width.max(height) > max_side {
        Some(format!("its largest texture side is {max_side} pixels"))
    } else if largest > limits.max_buffer_size {
        Some(format!(
            "the {name} alone would take {} MiB, over the {} MiB it allows in one allocation",
            mib(largest),
            mib(limits.max_buffer_size)
        ))
    } else {
        None
    };
    match reason {
        None => Ok(memory),
        Some(reason) => Err(EngineError::TargetTooLarge {
            width,
            height,
            samples: memory.samples,
            adapter: ctx.describe(),
            reason,
            total_mib: mib(memory.total()),
        }),
    }
}
