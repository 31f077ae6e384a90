//! The interactive window: winit's event loop driving the engine's app with
//! the real clock, an egui panel drawn in the same frame ([`crate::panel`]),
//! an orbit camera, keys and scripted steps turned into [`Command`]s, and
//! presentation through the engine's [`WindowSurfacePlugin`]: the window
//! hands the surface to the world and asks for frames; whether a frame is
//! drawn, acquired and presented is the render schedule's business. Resizes
//! (0 × 0 and minimise included) never panic; nothing renders while
//! minimised; a lost device ends the loop with a clear message.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;
use engine::budget::{BudgetPlugin, BudgetStatus, FrameBudget};
use engine::core::CorePlugin;
use engine::core::camera_control::{CameraInput, OrbitController};
use engine::core::components::Camera;
use engine::core::time::{Clock, Time};
use engine::render::capture::{CaptureRequest, CapturedFrame};
use engine::render::context::{GpuContext, backend_names, backend_order, create_instance};
use engine::render::data::{FrameNeed, FrameStats, NeedReason};
use engine::render::overlay::{OverlayFrame, OverlayPlugin};
use engine::render::surface::SurfaceState;
use engine::render::timing::GpuTimings;
use engine::render::window_surface::{WindowSurface, WindowSurfacePlugin};
use engine::render::{RenderPlugin, RenderSettings};
use engine::{App, EngineError};
use winit::application::ApplicationHandler;
use winit::dpi::{LogicalSize, PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Fullscreen, Window, WindowId};

use crate::cli::WindowArgs;
use crate::controls::{self, Command, SceneControls, TimeScale};
use crate::output::{AppError, load_scene, write_png};
use crate::panel::{self, PanelStats};
use crate::script::{ScriptRunner, Step};
use engine::core::scene_file::SceneFile;

/// Opens the window and runs until it is closed.
pub fn run(args: &WindowArgs) -> Result<(), AppError> {
    let mut scene = load_scene(args.scene.as_deref())?;
    if let Some(spheres) = args.spheres {
        scene.sphere_mode = spheres.mode();
    }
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
        script: ScriptRunner::new(args.script.clone().map(|s| s.0).unwrap_or_default()),
        running: None,
        error: None,
    };
    event_loop
        .run_app(&mut handler)
        .map_err(|e| AppError::Runtime(format!("event loop: {e}")))?;
    if let Some(running) = &handler.running {
        eprintln!(
            "window closed after {} presented frames ({} skipped as unchanged, {} rendered while minimised) on {}",
            running.frames,
            running.skipped,
            running.surface().presented_while_minimized,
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
    script: ScriptRunner,
    running: Option<Running>,
    error: Option<AppError>,
}

/// egui's context, its winit adapter, and the panel's state.
struct Gui {
    ctx: egui::Context,
    state: egui_winit::State,
    visible: bool,
    /// Input arrived or egui asked to be run again.
    dirty: bool,
    stats: PanelStats,
}

/// Mouse buttons held for camera drags (not over the panel) and the last cursor position.
#[derive(Default)]
struct Mouse {
    orbit: bool,
    pan: bool,
    last: Option<PhysicalPosition<f64>>,
}

struct Running {
    window: Arc<Window>,
    ctx: GpuContext,
    app: App,
    gui: Gui,
    mouse: Mouse,
    frames: u64,
    skipped: u64,
    minimized: bool,
    lose_device_after: Option<u64>,
    fps_since: Instant,
    fps_frames: u32,
    last_present: Option<Instant>,
    screenshot_pending: bool,
    screenshot_dir: PathBuf,
    screenshots: u32,
}

/// The window's features, in order: the engine's core and render, the egui
/// overlay and the window surface. `game schedule` prints what they add.
pub fn add_plugins(app: &mut App) {
    app.add_plugin(CorePlugin)
        .add_plugin(RenderPlugin)
        .add_plugin(OverlayPlugin)
        .add_plugin(WindowSurfacePlugin);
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
        let surface = WindowSurface::new(SurfaceState::new(
            &ctx,
            surface,
            size.width,
            size.height,
            args.present_mode.into(),
        )?);
        let mut app = App::new();
        app.insert_resource(ctx.clone())
            .insert_resource(surface.target())
            .insert_resource(surface)
            .insert_resource(if args.start_paused {
                Clock::Manual
            } else {
                Clock::real_from(args.time)
            })
            .insert_resource(TimeScale::default())
            .insert_resource(RenderSettings {
                msaa: args.msaa,
                ..RenderSettings::default()
            });
        add_plugins(&mut app);
        let frontier = match args.budget.budget_ms {
            Some(ms) => {
                let frontier = crate::calibrate_cmd::frontier_for(&ctx, (size.width, size.height), &args.budget)?;
                let budget = FrameBudget::new(ms).map_err(|e| AppError::Usage(e.to_string()))?;
                app.add_plugin(BudgetPlugin);
                app.insert_resource(frontier.clone()).insert_resource(budget);
                Some(frontier)
            }
            None => None,
        };
        app.world.resource_mut::<Time>().set_seconds(args.time);
        scene.spawn(&mut app.world);
        // Every camera of the scene gets the orbit controller.
        let cameras: Vec<(Entity, Camera)> = app
            .world
            .query::<(Entity, &Camera)>()
            .iter(&app.world)
            .map(|(e, c)| (e, *c))
            .collect();
        for (entity, camera) in cameras {
            app.world
                .entity_mut(entity)
                .insert(OrbitController::for_camera(&camera));
        }
        let egui_ctx = egui::Context::default();
        crate::fonts::install(&egui_ctx);
        let max_texture = ctx.device.limits().max_texture_dimension_2d as usize;
        let state = egui_winit::State::new(
            egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(max_texture),
        );
        let gui = Gui {
            ctx: egui_ctx,
            state,
            visible: !args.hide_panel,
            dirty: true,
            stats: PanelStats {
                adapter: ctx.describe(),
                frontier,
                ..PanelStats::default()
            },
        };
        Ok(Self {
            window,
            ctx,
            app,
            gui,
            mouse: Mouse::default(),
            frames: 0,
            skipped: 0,
            minimized: false,
            lose_device_after: args.lose_device_after,
            fps_since: Instant::now(),
            fps_frames: 0,
            last_present: None,
            screenshot_pending: false,
            screenshot_dir: args.screenshot_dir.clone(),
            screenshots: 0,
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

    /// The window's surface, which the world holds.
    fn surface(&self) -> &WindowSurface {
        self.app.world.resource::<WindowSurface>()
    }

    /// Follows a new size; 0 × 0 is what a minimised window reports on some
    /// systems. The frame target follows in the next frame's `Need`.
    fn resize(&mut self, width: u32, height: u32) {
        let mut surface = self.app.world.resource_mut::<WindowSurface>();
        surface.resize(&self.ctx, width, height);
        self.minimized = surface.state.is_minimized();
        self.gui.dirty = true;
    }

    /// Carries out a command from a key, the panel or a script. Returns
    /// whether the program should quit.
    fn command(&mut self, command: Command) -> bool {
        match command {
            Command::Quit => return true,
            Command::Screenshot => self.screenshot_pending = true,
            Command::TogglePanel => {
                self.gui.visible = !self.gui.visible;
                self.gui.dirty = true;
                self.app.world.resource_mut::<OverlayFrame>().visible = self.gui.visible;
            }
            Command::ToggleFullscreen => {
                let next = match self.window.fullscreen() {
                    Some(_) => None,
                    None => Some(Fullscreen::Borderless(None)),
                };
                log::info!("fullscreen {}", if next.is_some() { "on" } else { "off" });
                self.window.set_fullscreen(next);
            }
            other => {
                controls::apply(&mut self.app.world, other);
            }
        }
        false
    }

    /// A scripted window action: what the window system would do, then the
    /// event it would send. Bare Xvfb has no window manager to minimise a
    /// window or to report 0 × 0, so the size a minimised window reports
    /// (0 × 0, as on Windows) is fed to the same handler as a real resize.
    fn scripted(&mut self, step: Step) -> bool {
        eprintln!("script: {step:?}");
        match step {
            Step::Command(c) => return self.command(c),
            Step::Resize(w, h) => {
                if w > 0 && h > 0 {
                    let _ = self.window.request_inner_size(PhysicalSize::new(w, h));
                }
                self.resize(w, h);
            }
            Step::Minimize => {
                self.window.set_minimized(true);
                self.resize(0, 0);
            }
            Step::Restore => {
                self.window.set_minimized(false);
                let size = self.window.inner_size();
                self.resize(size.width, size.height);
            }
            Step::Wait(_) => {}
        }
        false
    }

    /// Whether the scene moved in the last drawn frame (it was drawn for more
    /// than the panel's own redraw): the panel then runs again, to show the
    /// new figures. After a frame drawn only for the panel it waits for input,
    /// so a paused scene with the panel open settles.
    fn scene_moving(&self) -> bool {
        self.app
            .world
            .resource::<FrameNeed>()
            .last_drawn_for_more_than(NeedReason::Overlay)
    }

    /// Runs the panel when it is shown and something may have changed: edits
    /// go to the World, buttons become commands, the shapes go to the overlay
    /// pass (whose change needs a frame). Returns whether to quit.
    fn run_gui(&mut self) -> bool {
        if !self.gui.visible || !(self.gui.dirty || self.scene_moving()) {
            return false;
        }
        self.gui.dirty = false;
        self.gui.stats.gpu = self.app.world.resource::<GpuTimings>().clone();
        self.gui.stats.budget = self.app.world.get_resource::<BudgetStatus>().cloned();
        let config = &self.surface().state.config;
        self.gui.stats.surface = format!(
            "{}×{} {:?}, {:?}",
            config.width, config.height, config.format, config.present_mode
        );
        let input = self.gui.state.take_egui_input(&self.window);
        let before = SceneControls::read(&mut self.app.world);
        let mut edited = before.clone();
        let mut commands = Vec::new();
        let stats = &self.gui.stats;
        let output = self
            .gui
            .ctx
            .run_ui(input, |ui| panel::show(ui, &mut edited, stats, &mut commands));
        edited.write(&before, &mut self.app.world);
        self.gui
            .state
            .handle_platform_output(&self.window, output.platform_output);
        if output
            .viewport_output
            .get(&egui::ViewportId::ROOT)
            .is_some_and(|v| v.repaint_delay.is_zero())
        {
            log::debug!(
                "egui asks to run again: {:?}",
                output
                    .viewport_output
                    .get(&egui::ViewportId::ROOT)
                    .map(|v| &v.repaint_delay)
            );
            self.gui.dirty = true;
        }
        let primitives = self.gui.ctx.tessellate(output.shapes, output.pixels_per_point);
        let mut overlay = self.app.world.resource_mut::<OverlayFrame>();
        overlay.visible = true;
        overlay.primitives = primitives;
        overlay.textures.append(output.textures_delta);
        overlay.pixels_per_point = output.pixels_per_point;
        commands.into_iter().any(|c| self.command(c))
    }

    /// One frame. Returns an error only for what ends the program (device
    /// lost), and `Ok(true)` when a panel button asked to quit. When nothing
    /// visible changed (paused, say), the render schedule draws nothing and
    /// acquires nothing: the last presented frame stays on screen.
    fn frame(&mut self) -> Result<bool, EngineError> {
        if self.lose_device_after == Some(self.frames) {
            self.ctx.lose_device();
        }
        self.ctx.check_device()?;
        let started = Instant::now();
        if self.screenshot_pending {
            self.app.world.resource_mut::<CaptureRequest>().0 = true;
        }
        self.app.update();
        if self.minimized {
            // Nothing is drawn; the panel waits too.
            self.skipped += 1;
            return Ok(false);
        }
        if self.run_gui() {
            return Ok(true);
        }
        let height = self.surface().state.config.height as f32;
        self.app.world.resource_mut::<CameraInput>().viewport_height = height;
        let before = (self.surface().presented, self.surface().offscreen);
        self.app.render();
        let after = (self.surface().presented, self.surface().offscreen);
        self.save_screenshot();
        if after.0 > before.0 {
            self.count_frame(started);
        } else if after.1 == before.1 {
            self.skipped += 1;
        } else {
            // Drawn offscreen for a screenshot; the next frame presents.
            self.gui.stats.cpu_ms = started.elapsed().as_secs_f64() * 1e3;
        }
        match self.ctx.take_errors(&format!("rendering window frame {}", self.frames)) {
            Err(EngineError::Gpu { doing, message }) => {
                // A validation error is a bug to report, not a reason to close the window.
                log::error!("GPU error while {doing}: {message}");
                Ok(false)
            }
            Err(e) => Err(e),
            Ok(()) => Ok(false),
        }
    }

    fn count_frame(&mut self, started: Instant) {
        let now = Instant::now();
        self.gui.stats.cpu_ms = (now - started).as_secs_f64() * 1e3;
        if let Some(last) = self.last_present {
            self.gui
                .stats
                .push_frame_time(((now - last).as_secs_f64() * 1e3) as f32);
        }
        self.last_present = Some(now);
        self.gui.stats.frame = *self.app.world.resource::<FrameStats>();
        self.frames += 1;
        self.fps_frames += 1;
        let elapsed = self.fps_since.elapsed().as_secs_f64();
        if elapsed >= 1.0 {
            self.gui.stats.fps = f64::from(self.fps_frames) / elapsed;
            self.window.set_title(&format!(
                "engine — seed scene — {:.0} fps — {}",
                self.gui.stats.fps,
                self.ctx.describe()
            ));
            self.fps_since = Instant::now();
            self.fps_frames = 0;
        }
    }

    /// Writes the frame captured for F12, if any, and prints its path.
    fn save_screenshot(&mut self) {
        if !self.screenshot_pending {
            return;
        }
        self.screenshot_pending = false;
        let Some(capture) = self.app.world.resource_mut::<CapturedFrame>().0.take() else {
            log::error!("the screenshot could not be read back (see the log above)");
            return;
        };
        let time = self.app.world.resource::<Time>().seconds;
        self.screenshots += 1;
        let path = self
            .screenshot_dir
            .join(format!("screenshot-{:03}-t{time:.2}.png", self.screenshots));
        let result = std::fs::create_dir_all(&self.screenshot_dir)
            .map_err(|e| format!("cannot create {}: {e}", self.screenshot_dir.display()))
            .and_then(|()| write_png(&path, &capture.to_rgba8()).map_err(|e| e.to_string()));
        match result {
            Ok(()) => println!("screenshot: {}", path.display()),
            Err(e) => log::error!("screenshot not saved: {e}"),
        }
    }

    /// Mouse input for the camera, unless egui is using the pointer.
    fn mouse_event(&mut self, event: &WindowEvent, egui_consumed: bool) {
        let over_panel = self.gui.visible && (egui_consumed || self.gui.ctx.egui_is_using_pointer());
        match *event {
            WindowEvent::MouseInput { state, button, .. } => {
                let pressed = state == ElementState::Pressed;
                let over = self.gui.visible && self.gui.ctx.is_pointer_over_egui();
                match button {
                    MouseButton::Left => self.mouse.orbit = pressed && !over,
                    MouseButton::Right => self.mouse.pan = pressed && !over,
                    _ => {}
                }
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let Some(last) = self.mouse.last
                    && (self.mouse.orbit || self.mouse.pan)
                {
                    let delta = [(position.x - last.x) as f32, (position.y - last.y) as f32];
                    let mut input = self.app.world.resource_mut::<CameraInput>();
                    let acc = if self.mouse.orbit {
                        &mut input.orbit
                    } else {
                        &mut input.pan
                    };
                    acc[0] += delta[0];
                    acc[1] += delta[1];
                }
                self.mouse.last = Some(position);
            }
            WindowEvent::MouseWheel { delta, .. } if !over_panel => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 50.0) as f32,
                };
                self.app.world.resource_mut::<CameraInput>().zoom += steps;
            }
            _ => {}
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
        // Redraw requests are ours (every loop turn asks for one), not input for egui.
        let consumed = if running.gui.visible && !matches!(event, WindowEvent::RedrawRequested) {
            let response = running.gui.state.on_window_event(&running.window, &event);
            if response.repaint {
                log::debug!("egui repaint for {event:?}");
            }
            running.gui.dirty |= response.repaint;
            response.consumed
        } else {
            false
        };
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => running.resize(size.width, size.height),
            WindowEvent::Occluded(occluded) => log::debug!("window occluded: {occluded}"),
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed && !consumed => {
                if let Some(command) = Command::from_key(&event.logical_key)
                    && running.command(command)
                {
                    event_loop.exit();
                }
            }
            WindowEvent::MouseInput { .. } | WindowEvent::CursorMoved { .. } | WindowEvent::MouseWheel { .. } => {
                running.mouse_event(&event, consumed)
            }
            WindowEvent::RedrawRequested => {
                match running.frame() {
                    Ok(true) => event_loop.exit(),
                    Ok(false) => {}
                    Err(e) => {
                        self.error = Some(AppError::Runtime(format!("{e}; the window closes")));
                        event_loop.exit();
                        return;
                    }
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
        let Some(running) = self.running.as_mut() else {
            return;
        };
        if let Some(step) = self.script.next()
            && running.scripted(step)
        {
            event_loop.exit();
            return;
        }
        // While nothing changes, look again at 60 Hz instead of spinning.
        let busy = running.scene_moving()
            || running.gui.dirty
            || running.screenshot_pending
            || running.surface().owes_a_frame();
        if busy && !running.minimized {
            event_loop.set_control_flow(ControlFlow::Poll);
        } else {
            event_loop.set_control_flow(ControlFlow::WaitUntil(Instant::now() + Duration::from_millis(16)));
        }
        running.window.request_redraw();
    }
}
