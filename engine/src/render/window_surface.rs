//! A window's surface as the frame's target, driven by the render schedule
//! like every other feature, so the window itself never touches the frame's
//! data: in [`RenderSet::Need`] the surface's size reaches the
//! [`FrameTarget`] (a resize is a change of the picture) and a frame that
//! could not be presented asks to be drawn again; in [`RenderSet::Begin`] a
//! texture is acquired, only when the frame draws, through the state machine
//! of [`super::surface`]; in [`RenderSet::Present`] it is presented.
//!
//! A capture of a surface that cannot be copied from (llvmpipe's GL) is
//! rendered into an offscreen texture of the same size and format instead,
//! and the frame after it presents.

use bevy_ecs::prelude::*;

use super::capture::CaptureRequest;
use super::context::GpuContext;
use super::data::{FrameNeed, FrameTarget, NeedReason};
use super::schedule::{RenderSet, detect_changes, frame_drawn};
use super::surface::{Acquired, SurfaceState};
use crate::app::{App, Plugin, Render};

/// The window's surface and what became of its frames.
#[derive(Resource)]
pub struct WindowSurface {
    /// The configured surface.
    pub state: SurfaceState,
    acquired: Option<wgpu::SurfaceTexture>,
    /// A drawn frame was not presented (acquisition skipped it, or it went
    /// offscreen for a capture): the next frame is drawn again.
    owed: bool,
    /// Frames presented.
    pub presented: u64,
    /// Frames drawn offscreen for a capture, not presented.
    pub offscreen: u64,
    /// Frames presented while the window was minimised (should stay 0).
    pub presented_while_minimized: u64,
}

impl WindowSurface {
    /// The surface, with no frame acquired yet.
    pub fn new(state: SurfaceState) -> Self {
        Self {
            state,
            acquired: None,
            owed: false,
            presented: 0,
            offscreen: 0,
            presented_while_minimized: 0,
        }
    }

    /// Follows the window's new size (0 × 0 when minimised); the frame target
    /// follows at the next frame.
    pub fn resize(&mut self, ctx: &GpuContext, width: u32, height: u32) {
        self.state.resize(ctx, width, height);
    }

    /// Whether a drawn frame still waits to be presented.
    pub fn owes_a_frame(&self) -> bool {
        self.owed
    }

    /// A frame target of the surface's size and format, with no texture yet.
    pub fn target(&self) -> FrameTarget {
        let c = &self.state.config;
        FrameTarget::unset(c.width, c.height, c.format)
    }
}

/// Adds the window surface's systems. Needs a [`WindowSurface`] resource.
pub struct WindowSurfacePlugin;

impl Plugin for WindowSurfacePlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Render, need_surface.in_set(RenderSet::Need).before(detect_changes));
        app.add_systems(Render, acquire_surface.in_set(RenderSet::Begin).run_if(frame_drawn));
        app.add_systems(Render, present_surface.in_set(RenderSet::Present));
    }
}

/// The surface's size and format reach the frame target; an owed frame is needed.
pub fn need_surface(surface: Res<WindowSurface>, mut target: ResMut<FrameTarget>, mut need: ResMut<FrameNeed>) {
    let c = &surface.state.config;
    if !surface.state.is_minimized() && !target.same_shape(c.width, c.height, c.format) {
        target.width = c.width;
        target.height = c.height;
        target.format = c.format;
    }
    if surface.owed {
        need.draw(NeedReason::Requested);
    }
}

/// Acquires this frame's texture (or an offscreen one for a capture the
/// surface cannot give) and makes it the target's. A new texture each frame
/// is not a change of the picture, so it is set without change detection.
pub fn acquire_surface(
    ctx: Res<GpuContext>,
    capture: Res<CaptureRequest>,
    mut surface: ResMut<WindowSurface>,
    mut target: ResMut<FrameTarget>,
) {
    let surface = &mut *surface;
    let target = target.bypass_change_detection();
    let config = &surface.state.config;
    surface.owed = true;
    if capture.0 && !config.usage.contains(wgpu::TextureUsages::COPY_SRC) {
        match FrameTarget::offscreen(&ctx, config.width, config.height, config.format) {
            Ok(offscreen) => {
                target.texture = offscreen.texture;
                target.view = offscreen.view;
                surface.offscreen += 1;
            }
            Err(e) => log::error!("no offscreen target for the screenshot: {e}"),
        }
        return;
    }
    match surface.state.acquire(&ctx) {
        Acquired::Frame(frame) => {
            target.view = Some(frame.texture.create_view(&wgpu::TextureViewDescriptor::default()));
            target.texture = Some(frame.texture.clone());
            surface.acquired = Some(frame);
            surface.owed = false;
        }
        Acquired::Skip(reason) => log::debug!("frame skipped: {reason}"),
    }
}

/// Presents the acquired texture, if any, and lets go of the target's.
pub fn present_surface(ctx: Res<GpuContext>, mut surface: ResMut<WindowSurface>, mut target: ResMut<FrameTarget>) {
    let surface = &mut *surface;
    if let Some(frame) = surface.acquired.take() {
        if surface.state.is_minimized() {
            surface.presented_while_minimized += 1;
        }
        surface.state.present(&ctx, frame);
        surface.presented += 1;
    }
    if target.texture.is_some() {
        let target = target.bypass_change_detection();
        target.texture = None;
        target.view = None;
    }
}
