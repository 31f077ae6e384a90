//! Per-frame plumbing: the output the frame renders into, the command encoder
//! the passes record into, its submission, and the frame's counters.

use bevy_ecs::prelude::*;

use super::changes::FrameNeed;
use super::compute::ComputeJob;
use super::context::GpuContext;
use crate::error::{EngineError, SceneError};

/// The texture this frame's lit pass resolves into: an offscreen texture
/// (headless) or the window's surface texture, set before [`crate::Render`] runs.
#[derive(Resource)]
pub struct FrameTarget {
    /// The texture (needed for readback); `None` until one is set.
    pub texture: Option<wgpu::Texture>,
    /// Its view.
    pub view: Option<wgpu::TextureView>,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Its format.
    pub format: wgpu::TextureFormat,
}

impl FrameTarget {
    /// An offscreen target of `width × height`, readable back.
    pub fn offscreen(
        ctx: &GpuContext,
        width: u32,
        height: u32,
        format: wgpu::TextureFormat,
    ) -> Result<Self, EngineError> {
        let max = u64::from(ctx.device.limits().max_texture_dimension_2d);
        SceneError::count("target.width", u64::from(width), 1, max)?;
        SceneError::count("target.height", u64::from(height), 1, max)?;
        let texture = ctx.allocating(&format!("creating the {width}×{height} {format:?} target"), || {
            ctx.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("offscreen target"),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        })?;
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Ok(Self {
            texture: Some(texture),
            view: Some(view),
            width,
            height,
            format,
        })
    }

    /// Width over height (1 for an empty target).
    pub fn aspect(&self) -> f32 {
        if self.height == 0 {
            1.0
        } else {
            self.width as f32 / self.height as f32
        }
    }
}

/// The command encoder of the frame being recorded.
#[derive(Resource, Default)]
pub struct FrameEncoder(pub Option<wgpu::CommandEncoder>);

impl FrameEncoder {
    /// The encoder; `None` outside a frame (before `begin_frame` or after submit).
    pub fn get(&mut self) -> Option<&mut wgpu::CommandEncoder> {
        self.0.as_mut()
    }
}

/// What the last frame did, counted as it happened.
#[derive(Resource, Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct FrameStats {
    /// Frames rendered so far.
    pub frame: u64,
    /// Render and compute passes recorded.
    pub passes: u32,
    /// Shadow passes among them.
    pub shadow_passes: u32,
    /// Lit passes among them.
    pub lit_passes: u32,
    /// Draw calls (each instanced draw counts once).
    pub draws: u32,
    /// Objects drawn, summed over passes (instances of the draws).
    pub instances: u32,
    /// Triangles submitted in draws (all passes, all instances).
    pub triangles: u64,
    /// Objects drawn in the lit pass with the ripple variant.
    pub ripple_draws: u32,
    /// Objects drawn in the lit pass with the ripple-free variant.
    pub plain_draws: u32,
    /// Objects outside the camera frustum, not drawn in the lit pass.
    pub culled: u32,
    /// Compute dispatches.
    pub dispatches: u32,
    /// Bytes written with `queue.write_buffer` or at buffer creation.
    pub bytes_uploaded: u64,
    /// Pipelines created.
    pub pipelines_created: u32,
    /// Buffers and textures created.
    pub resources_created: u32,
    /// Readbacks completed.
    pub readbacks: u32,
    /// Times the CPU waited for the GPU.
    pub gpu_waits: u32,
    /// Command buffers submitted.
    pub submits: u32,
    /// Readback copies recorded (pixels, compute results).
    pub readbacks_recorded: u32,
    /// Lights beyond [`super::gpu_types::MAX_LIGHTS`], not shaded (an error is logged).
    pub lights_unshaded: u32,
    /// Casting lights that needed a shadow map beyond
    /// [`super::gpu_types::MAX_SHADOW_LIGHTS`] and got none (an error is logged).
    pub shadows_unmapped: u32,
}

/// Starts a frame: zeroed counters, and a fresh encoder when the frame will
/// record anything (it is drawn, or the compute job must run).
pub fn begin_frame(
    ctx: Res<GpuContext>,
    need: Res<FrameNeed>,
    job: Option<Res<ComputeJob>>,
    mut encoder: ResMut<FrameEncoder>,
    mut stats: ResMut<FrameStats>,
) {
    *stats = FrameStats {
        frame: stats.frame + 1,
        ..FrameStats::default()
    };
    let records = need.needed || job.is_some_and(|j| j.wants_dispatch());
    encoder.0 = records.then(|| {
        ctx.device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") })
    });
}

/// The index of the last frame's submission, for a caller that paces its
/// frames (waits for the one before last, as a swapchain would); `None`
/// when the frame submitted nothing.
#[derive(Resource, Debug, Default)]
pub struct LastSubmission(pub Option<wgpu::SubmissionIndex>);

/// Submits the frame's commands, if it recorded any. The CPU does not wait here.
pub fn submit_frame(
    ctx: Res<GpuContext>,
    mut encoder: ResMut<FrameEncoder>,
    mut stats: ResMut<FrameStats>,
    mut last: ResMut<LastSubmission>,
) {
    last.0 = None;
    if let Some(encoder) = encoder.0.take()
        && (stats.passes > 0 || stats.readbacks_recorded > 0)
    {
        last.0 = Some(ctx.queue.submit([encoder.finish()]));
        stats.submits += 1;
    }
}
