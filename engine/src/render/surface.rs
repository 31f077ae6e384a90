//! Window surface acquisition as a small state machine, never `unwrap`ped:
//!
//! | `get_current_texture` | what happens |
//! | --- | --- |
//! | success | draw |
//! | suboptimal | draw, then reconfigure after presenting |
//! | outdated or lost | reconfigure and try once more; else skip the frame |
//! | timeout or occluded | skip the frame, with a log line |
//! | validation error | skip the frame, logged as an error |
//!
//! Sizes are clamped to at least 1 × 1 and nothing is acquired while the
//! window is minimised (0 × 0).

use super::context::GpuContext;
use crate::error::EngineError;

/// What [`SurfaceState::acquire`] gives.
pub enum Acquired {
    /// A texture to draw into and present.
    Frame(wgpu::SurfaceTexture),
    /// No frame this time, and why.
    Skip(&'static str),
}

/// A configured window surface.
pub struct SurfaceState {
    /// The surface.
    pub surface: wgpu::Surface<'static>,
    /// Its configuration.
    pub config: wgpu::SurfaceConfiguration,
    minimized: bool,
    reconfigure_after_present: bool,
}

impl SurfaceState {
    /// Configures `surface` for `width × height`, preferring an sRGB format and `present_mode`.
    pub fn new(
        ctx: &GpuContext,
        surface: wgpu::Surface<'static>,
        width: u32,
        height: u32,
        present_mode: wgpu::PresentMode,
    ) -> Result<Self, EngineError> {
        let caps = surface.get_capabilities(&ctx.adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .ok_or_else(|| EngineError::Surface(format!("{} cannot present to this window", ctx.describe())))?;
        let present_mode = if caps.present_modes.contains(&present_mode) {
            present_mode
        } else {
            log::warn!("present mode {present_mode:?} is not supported here; using Fifo");
            wgpu::PresentMode::Fifo
        };
        let usage = if caps.usages.contains(wgpu::TextureUsages::COPY_SRC) {
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC
        } else {
            wgpu::TextureUsages::RENDER_ATTACHMENT
        };
        let config = wgpu::SurfaceConfiguration {
            usage,
            format,
            width: width.max(1),
            height: height.max(1),
            present_mode,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
            color_space: Default::default(),
        };
        surface.configure(&ctx.device, &config);
        Ok(Self {
            surface,
            config,
            minimized: width == 0 || height == 0,
            reconfigure_after_present: false,
        })
    }

    /// Follows a window resize; 0 × 0 (minimised) pauses acquisition.
    pub fn resize(&mut self, ctx: &GpuContext, width: u32, height: u32) {
        self.minimized = width == 0 || height == 0;
        if self.minimized {
            return;
        }
        self.config.width = width.max(1);
        self.config.height = height.max(1);
        self.surface.configure(&ctx.device, &self.config);
    }

    /// Whether the window is minimised (nothing should be rendered).
    pub fn is_minimized(&self) -> bool {
        self.minimized
    }

    /// Gets this frame's texture, following the table in the module docs.
    pub fn acquire(&mut self, ctx: &GpuContext) -> Acquired {
        if self.minimized {
            return Acquired::Skip("window minimised");
        }
        for attempt in 0..2 {
            match self.surface.get_current_texture() {
                wgpu::CurrentSurfaceTexture::Success(t) => return Acquired::Frame(t),
                wgpu::CurrentSurfaceTexture::Suboptimal(t) => {
                    self.reconfigure_after_present = true;
                    return Acquired::Frame(t);
                }
                wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost if attempt == 0 => {
                    log::info!("surface outdated or lost: reconfiguring");
                    self.surface.configure(&ctx.device, &self.config);
                }
                wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                    return Acquired::Skip("surface still outdated after reconfiguring");
                }
                wgpu::CurrentSurfaceTexture::Timeout => {
                    log::info!("surface acquisition timed out: skipping a frame");
                    return Acquired::Skip("timeout");
                }
                wgpu::CurrentSurfaceTexture::Occluded => {
                    log::debug!("window occluded: skipping a frame");
                    return Acquired::Skip("occluded");
                }
                wgpu::CurrentSurfaceTexture::Validation => {
                    log::error!("surface acquisition raised a validation error: skipping a frame");
                    return Acquired::Skip("validation error");
                }
            }
        }
        Acquired::Skip("surface unavailable")
    }

    /// Presents `frame`, then reconfigures if the surface said it was suboptimal.
    pub fn present(&mut self, ctx: &GpuContext, frame: wgpu::SurfaceTexture) {
        ctx.queue.present(frame);
        if self.reconfigure_after_present {
            self.reconfigure_after_present = false;
            self.surface.configure(&ctx.device, &self.config);
        }
    }
}
