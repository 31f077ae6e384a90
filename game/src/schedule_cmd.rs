//! `game schedule`: the Update and Render schedules' systems in the order
//! they run, under the sets they belong to, read off the built schedules of
//! the window's app (or, with `--headless`, of `game render`'s).

use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::context::GpuContext;
use engine::render::data::FrameTarget;
use engine::{App, Render, Update};

use crate::cli::ScheduleArgs;
use crate::output::AppError;

/// Prints both schedules.
pub fn run(args: &ScheduleArgs) -> Result<(), AppError> {
    let mut headless;
    let mut windowed;
    let app: &mut App = if args.headless {
        headless = HeadlessRenderer::new(HeadlessOptions::sized(64, 64))?;
        &mut headless.app
    } else {
        // The window's app, with a target that has no texture yet: the
        // systems are the same, and no window is needed to list them.
        let ctx = GpuContext::new_headless()?;
        windowed = App::new();
        windowed
            .insert_resource(FrameTarget::unset(64, 64, wgpu::TextureFormat::Bgra8UnormSrgb))
            .insert_resource(ctx);
        crate::window::add_plugins(&mut windowed);
        &mut windowed
    };
    for order in [app.schedule_order(Update), app.schedule_order(Render)] {
        print!("{}", order.map_err(AppError::Runtime)?);
    }
    Ok(())
}
