//! Headless rendering: an [`App`] with the core and render plugins over an
//! offscreen target, for `game render`, tests and benchmarks. The frame at a
//! given time is a pure function of the scene and that time, so it is
//! reproducible bit for bit on the same adapter.

use bevy_ecs::prelude::*;

use crate::app::App;
use crate::core::CorePlugin;
use crate::core::scene::{DefaultScene, spawn_default_scene};
use crate::core::time::{Clock, Time};
use crate::error::{EngineError, SceneError};
use crate::render::capture::{Capture, CaptureRequest, CapturedFrame};
use crate::render::compute::{ComputeJob, ComputeResult};
use crate::render::context::GpuContext;
use crate::render::data::{FrameStats, FrameTarget, LastSubmission};
use crate::render::target_memory::check_offscreen_fits;
use crate::render::{RenderPlugin, RenderSettings};

/// Size and format of a headless target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadlessOptions {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Target format: `Rgba8UnormSrgb` for pictures, `Rgba16Float` for linear values.
    pub format: wgpu::TextureFormat,
    /// Requested MSAA samples.
    pub msaa: u32,
}

impl HeadlessOptions {
    /// A `width × height` sRGB target with the engine's default MSAA.
    pub fn sized(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            ..Self::default()
        }
    }
}

impl Default for HeadlessOptions {
    /// The original's 800 × 600, sRGB, with the engine's default 4× MSAA.
    fn default() -> Self {
        Self {
            width: 800,
            height: 600,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            msaa: RenderSettings::default().msaa,
        }
    }
}

/// An app rendering into an offscreen texture.
///
/// Spawn entities through [`HeadlessRenderer::world`], then render a time and
/// read the pixels back. Here a red sphere is put between the default camera
/// and what it looks at, so it covers the centre of the picture:
///
/// ```
/// use engine::headless::{HeadlessOptions, HeadlessRenderer};
/// use engine::prelude::*;
///
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let (mut renderer, _scene) = HeadlessRenderer::with_default_scene(HeadlessOptions::sized(160, 120))?;
/// renderer.world().spawn((
///     Sphere::new(1.0, 24, 24)?,
///     Material { base_color: Vec3::new(1.0, 0.0, 0.0), ..Material::default() },
///     Transform::from_translation(Vec3::new(0.0, 2.2, -6.6)),
///     GlobalTransform::default(),
/// ));
/// let frame = renderer.render_at(1.0)?.to_rgba8();
/// assert_eq!(frame.dimensions(), (160, 120));
/// let [r, g, b, _] = frame.get_pixel(80, 60).0;
/// assert!(r > 2 * g.max(b), "the centre is the red sphere, not ({r}, {g}, {b})");
/// # Ok(())
/// # }
/// ```
pub struct HeadlessRenderer {
    /// The app: add entities, systems and resources through `app.world`.
    pub app: App,
    ctx: GpuContext,
    frames: u64,
    /// Submitted frames [`HeadlessRenderer::wait_for_queue`] has not seen finish.
    in_flight: std::collections::VecDeque<wgpu::SubmissionIndex>,
}

impl HeadlessRenderer {
    /// A renderer on a new device (the best adapter of the backend order) with an empty scene.
    pub fn new(options: HeadlessOptions) -> Result<Self, EngineError> {
        Self::with_context(GpuContext::new_headless()?, options)
    }

    /// A renderer on an existing device, with an empty scene.
    pub fn with_context(ctx: GpuContext, options: HeadlessOptions) -> Result<Self, EngineError> {
        SceneError::count("msaa", u64::from(options.msaa), 1, 16)?;
        check_offscreen_fits(&ctx, options.width, options.height, options.format, options.msaa)?;
        let target = FrameTarget::offscreen(&ctx, options.width, options.height, options.format)?;
        let mut app = App::new();
        app.insert_resource(ctx.clone())
            .insert_resource(target)
            .insert_resource(Clock::Manual)
            .insert_resource(RenderSettings {
                msaa: options.msaa,
                ..RenderSettings::default()
            });
        app.add_plugin(CorePlugin).add_plugin(RenderPlugin);
        ctx.take_errors("creating the renderer")?;
        Ok(Self {
            app,
            ctx,
            frames: 0,
            in_flight: Default::default(),
        })
    }

    /// A renderer with the default scene spawned.
    pub fn with_default_scene(options: HeadlessOptions) -> Result<(Self, DefaultScene), EngineError> {
        let mut renderer = Self::new(options)?;
        let scene = spawn_default_scene(&mut renderer.app.world);
        Ok((renderer, scene))
    }

    /// The world.
    pub fn world(&mut self) -> &mut World {
        &mut self.app.world
    }

    /// The device.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Sets the scene time (finite seconds) and runs the update schedule.
    pub fn set_time(&mut self, seconds: f64) -> Result<(), EngineError> {
        SceneError::finite("time", seconds)?;
        self.app.world.resource_mut::<Time>().set_seconds(seconds);
        self.app.update();
        Ok(())
    }

    /// Renders one frame (no readback of pixels). A lost device is reported
    /// before any GPU work is attempted.
    pub fn render(&mut self) -> Result<(), EngineError> {
        self.ctx.check_device()?;
        self.app.render();
        self.frames += 1;
        self.ctx.take_errors(&format!("rendering frame {}", self.frames))
    }

    /// Renders the current state and reads its pixels back.
    pub fn capture(&mut self) -> Result<Capture, EngineError> {
        self.app.world.resource_mut::<CaptureRequest>().0 = true;
        self.render()?;
        self.app
            .world
            .resource_mut::<CapturedFrame>()
            .0
            .take()
            .ok_or_else(|| EngineError::Readback("the frame could not be read back (see the log)".into()))
    }

    /// Replaces the target with one of `width × height` (same format).
    pub fn resize(&mut self, width: u32, height: u32) -> Result<(), EngineError> {
        let format = self.app.world.resource::<FrameTarget>().format;
        let target = FrameTarget::offscreen(&self.ctx, width, height, format)?;
        self.app.insert_resource(target);
        Ok(())
    }

    /// Sets the time, updates and captures: the frame at `seconds`.
    pub fn render_at(&mut self, seconds: f64) -> Result<Capture, EngineError> {
        self.set_time(seconds)?;
        self.capture()
    }

    /// The compute job's result; with `wait`, blocks until an in-flight run is read back.
    pub fn compute_result(&mut self, wait: bool) -> Option<Vec<u32>> {
        let world = &mut self.app.world;
        if wait && world.contains_resource::<ComputeJob>() {
            world.resource_scope(|world, mut job: Mut<ComputeJob>| {
                world.resource_scope(|world, mut result: Mut<ComputeResult>| {
                    let ctx = world.resource::<GpuContext>().clone();
                    // A wait the caller asks for between frames is no frame's work.
                    let _between_frames = job.wait(&ctx, &mut result);
                });
            });
        }
        world.get_resource::<ComputeResult>().and_then(|r| r.values.clone())
    }

    /// Waits until at most `frames` submitted frames are unfinished, as a
    /// swapchain of `frames + 1` images would make a window wait. Call it
    /// after each [`render`](Self::render) to time frames as a window shows
    /// them: without it a fast CPU queues every frame before the GPU has
    /// finished the first, and the timestamp readbacks stay in flight.
    pub fn wait_for_queue(&mut self, frames: usize) {
        self.in_flight
            .extend(self.app.world.resource_mut::<LastSubmission>().0.take());
        while self.in_flight.len() > frames {
            let submission_index = self.in_flight.pop_front();
            let _ = self.ctx.device.poll(wgpu::PollType::Wait {
                submission_index,
                timeout: None,
            });
        }
    }

    /// Counters of the last frame.
    pub fn stats(&self) -> FrameStats {
        *self.app.world.resource::<FrameStats>()
    }
}

impl Drop for HeadlessRenderer {
    /// Lets submitted work and pending readback mappings finish before the
    /// device goes away, so teardown never races in-flight GPU work (a
    /// compute result may still be mapping when a renderer is dropped).
    fn drop(&mut self) {
        if self.ctx.check_device().is_ok() {
            let _ = self.ctx.device.poll(wgpu::PollType::wait_indefinitely());
        }
    }
}
