//! The interactive window: winit's event loop driving the engine's app with
//! the real clock, presenting through the engine's surface state machine.
//! Resizes (0 × 0 and minimise included) never panic; nothing renders while
//! minimised; a lost device ends the loop with a clear message.

use std::sync::Arc;
use std::time::{Duration, Instant};

use bevy_ecs::change_detection::DetectChangesMut;
use engine::core::CorePlugin;
use engine::core::time::Clock;
use engine::core::time::Time;
use engine::render::changes::FrameNeed;
use engine::render::context::{GpuContext, backend_names, backend_order, create_instance};
use engine::render::frame::FrameTarget;
use engine::render::surface::{Acquired, SurfaceState};
use engine::render::{RenderPlugin, RenderSettings};
use engine::{App, EngineError};
use winit::application::ApplicationHandler;
use winit::dpi::LogicalSize;
use winit::event::{ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use crate::cli::WindowArgs;
use crate::output::{AppError, load_scene};
use engine::core::scene_file::SceneFile;

/// Opens the window and runs until it is closed.
pub fn run(args: &WindowArgs) -> Result<(), AppError> {
    let scene = load_scene(args.scene.as_deref())?;
    let event_loop = EventLoop::new().map_err(|e| {
        AppError::Usage(format!(
            "cannot open a window ({e}). Without a display, render headless instead: \
             `game render --time 3 --out frame.png`, or run under Xvfb (`xvfb-run game`)"
        ))
    })?;
    let mut handler = WindowApp {
        args: args.clone(),
        display: Some(event_loop.owned_display_handle()),
        scene,
        running: None,
        error: None,
    };
    event_loop
        .run_app(&mut handler)
        .map_err(|e| AppError::Runtime(format!("event loop: {e}")))?;
    if let Some(running) = &handler.running {
        eprintln!(
            "window closed after {} presented frames ({} skipped as unchanged) on {}",
            running.frames,
            running.skipped,
            running.ctx.describe()
        );
    }
    match handler.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

struct WindowApp {
    args: WindowArgs,
    display: Option<winit::event_loop::OwnedDisplayHandle>,
    scene: SceneFile,
    running: Option<Running>,
    error: Option<AppError>,
}

struct Running {
    window: Arc<Window>,
    surface: SurfaceState,
    ctx: GpuContext,
    app: App,
    frames: u64,
    skipped: u64,
    lose_device_after: Option<u64>,
    fps_since: Instant,
    fps_frames: u32,
}

impl Running {
    fn new(
        event_loop: &ActiveEventLoop,
        args: &WindowArgs,
        scene: &SceneFile,
        display: winit::event_loop::OwnedDisplayHandle,
    ) -> Result<Self, AppError> {
        let attributes = Window::default_attributes()
            .with_title("engine — seed scene")
            .with_inner_size(LogicalSize::new(args.width, args.height));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .map_err(|e| AppError::Runtime(format!("cannot create the window: {e}")))?,
        );
        let (surface, ctx) = Self::device_for(&window, display)?;
        log::info!("window on {}", ctx.describe());
        let size = window.inner_size();
        let surface = SurfaceState::new(&ctx, surface, size.width, size.height, args.present_mode.into())?;
        let mut app = App::new();
        app.insert_resource(ctx.clone())
            .insert_resource(FrameTarget {
                texture: None,
                view: None,
                width: surface.config.width,
                height: surface.config.height,
                format: surface.config.format,
            })
            .insert_resource(if args.start_paused {
                Clock::Manual
            } else {
                Clock::real_from(0.0)
            })
            .insert_resource(RenderSettings {
                msaa: args.msaa,
                ..RenderSettings::default()
            });
        app.add_plugin(CorePlugin).add_plugin(RenderPlugin);
        scene.spawn(&mut app.world);
        Ok(Self {
            window,
            surface,
            ctx,
            app,
            frames: 0,
            skipped: 0,
            lose_device_after: args.lose_device_after,
            fps_since: Instant::now(),
            fps_frames: 0,
        })
    }

    /// Tries each backend in order: an instance (with the display, which GL
    /// needs to present), a surface for the window, an adapter that can present to it.
    fn device_for(
        window: &Arc<Window>,
        display: winit::event_loop::OwnedDisplayHandle,
    ) -> Result<(wgpu::Surface<'static>, GpuContext), AppError> {
        let order = backend_order();
        if order.is_empty() {
            return Err(EngineError::UnknownBackend(std::env::var("WGPU_BACKEND").unwrap_or_default()).into());
        }
        let mut last_error = None;
        for backend in &order {
            let instance = create_instance(*backend, Some(Box::new(display.clone())));
            let surface = match instance.create_surface(window.clone()) {
                Ok(s) => s,
                Err(e) => {
                    last_error = Some(format!("{backend:?}: cannot create a surface: {e}"));
                    continue;
                }
            };
            match pollster::block_on(GpuContext::from_instance(instance, &[*backend], Some(&surface))) {
                Ok(ctx) => return Ok((surface, ctx)),
                Err(EngineError::NoAdapter { .. }) => continue,
                Err(e) => return Err(e.into()),
            }
        }
        Err(AppError::Runtime(format!(
            "no adapter can present to this window (backends tried: {}){}",
            backend_names(&order),
            last_error.map(|e| format!("; {e}")).unwrap_or_default()
        )))
    }

    fn resize(&mut self, width: u32, height: u32) {
        self.surface.resize(&self.ctx, width, height);
        if !self.surface.is_minimized() {
            let mut target = self.app.world.resource_mut::<FrameTarget>();
            target.width = self.surface.config.width;
            target.height = self.surface.config.height;
        }
    }

    /// Space: pause (time stands still) or resume from where it stood.
    fn toggle_pause(&mut self) {
        let paused = self.app.world.resource::<Clock>().is_paused();
        let now = self.app.world.resource::<Time>().seconds;
        let clock = if paused { Clock::real_from(now) } else { Clock::Manual };
        log::info!("{} at t = {now:.3} s", if paused { "resumed" } else { "paused" });
        self.app.insert_resource(clock);
    }

    /// One frame. Returns an error only for what ends the program (device lost).
    /// When nothing visible changed (paused, say), nothing is acquired or
    /// rendered: the last presented frame stays on screen.
    fn frame(&mut self) -> Result<(), EngineError> {
        if self.lose_device_after == Some(self.frames) {
            self.ctx.lose_device();
        }
        self.ctx.check_device()?;
        self.app.update();
        if !self.app.world.resource::<FrameNeed>().needed {
            self.skipped += 1;
            return Ok(());
        }
        let frame = match self.surface.acquire(&self.ctx) {
            Acquired::Frame(frame) => frame,
            Acquired::Skip(reason) => {
                log::debug!("frame skipped: {reason}");
                return self.ctx.take_errors("acquiring the window surface");
            }
        };
        let view = frame.texture.create_view(&wgpu::TextureViewDescriptor::default());
        {
            // A new surface texture each frame is not a change of the scene:
            // only a new size counts as one.
            let mut target = self.app.world.resource_mut::<FrameTarget>();
            let (w, h) = (frame.texture.width(), frame.texture.height());
            if (target.width, target.height) != (w, h) {
                target.width = w;
                target.height = h;
            }
            let target = target.bypass_change_detection();
            target.texture = Some(frame.texture.clone());
            target.view = Some(view);
        }
        self.app.render();
        {
            let mut target = self.app.world.resource_mut::<FrameTarget>();
            let target = target.bypass_change_detection();
            target.texture = None;
            target.view = None;
        }
        self.surface.present(&self.ctx, frame);
        self.frames += 1;
        self.fps_frames += 1;
        let elapsed = self.fps_since.elapsed().as_secs_f64();
        if elapsed >= 1.0 {
            let fps = f64::from(self.fps_frames) / elapsed;
            self.window
                .set_title(&format!("engine — seed scene — {fps:.0} fps — {}", self.ctx.describe()));
            self.fps_since = Instant::now();
            self.fps_frames = 0;
        }
        match self.ctx.take_errors(&format!("rendering window frame {}", self.frames)) {
            Err(EngineError::Gpu { doing, message }) => {
                // A validation error is a bug to report, not a reason to close the window.
                log::error!("GPU error while {doing}: {message}");
                Ok(())
            }
            other => other,
        }
    }
}

impl ApplicationHandler for WindowApp {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.running.is_some() {
            return;
        }
        let Some(display) = self.display.take() else {
            return;
        };
        match Running::new(event_loop, &self.args, &self.scene, display) {
            Ok(running) => {
                running.window.request_redraw();
                self.running = Some(running);
            }
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(running) = self.running.as_mut() else {
            return;
        };
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => running.resize(size.width, size.height),
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => match event.logical_key
            {
                Key::Named(NamedKey::Escape) => event_loop.exit(),
                Key::Named(NamedKey::Space) => running.toggle_pause(),
                _ => {}
            },
            WindowEvent::RedrawRequested => {
                if let Err(e) = running.frame() {
                    self.error = Some(AppError::Runtime(format!("{e}; the window closes")));
                    event_loop.exit();
                    return;
                }
                if self
                    .args
                    .exit_after_frames
                    .is_some_and(|n| running.frames + running.skipped >= n)
                {
                    event_loop.exit();
                }
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(running) = &self.running {
            // While nothing changes, look again at 60 Hz instead of spinning.
            if running.app.world.resource::<FrameNeed>().needed {
                event_loop.set_control_flow(ControlFlow::Poll);
            } else {
                event_loop.set_control_flow(ControlFlow::WaitUntil(Instant::now() + Duration::from_millis(16)));
            }
            running.window.request_redraw();
        }
    }
}
