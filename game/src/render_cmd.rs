//! `game render`: the default scene (or `--scene FILE`) headless, at a given
//! time, to PNG and JSON; with `--budget-ms`, under the frame-budget controller.

use std::time::Instant;

use engine::budget::{BudgetPlugin, BudgetStatus, FrameBudget};
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::lab::state::SceneState;

use crate::cli::RenderArgs;
use crate::output::{AppError, check_writable, load_scene, write_atomic, write_png};

const STATS_HEADER: &str =
    " frame shadow    lit disp  draws culled   uploaded pipelines resources readbacks gpu_waits submits";
/// The columns `--budget-ms` adds: the last measured frame time, the median
/// at the current point, the point's index on the frontier and its knobs.
const BUDGET_HEADER: &str = "  last_ms  median   #  configuration";

/// Renders `args.frames` frames and writes the last.
pub fn run(args: &RenderArgs) -> Result<(), AppError> {
    let mut scene = load_scene(args.scene.as_deref())?;
    if let Some(spheres) = args.spheres {
        scene.sphere_mode = spheres.mode();
    }
    check_writable(&args.out)?;
    if let Some(state) = &args.state {
        check_writable(state)?;
    }
    let options = HeadlessOptions {
        width: args.width,
        height: args.height,
        msaa: args.msaa,
        ..HeadlessOptions::default()
    };
    let mut renderer = HeadlessRenderer::new(options)?;
    eprintln!("adapter: {}", renderer.context().describe());
    if let Some(ms) = args.budget.budget_ms {
        let ctx = renderer.context().clone();
        let frontier = crate::calibrate_cmd::frontier_for(&ctx, (args.width, args.height), &args.budget)?;
        let budget = FrameBudget::new(ms).map_err(|e| AppError::Usage(e.to_string()))?;
        renderer.app.add_plugin(BudgetPlugin);
        renderer.app.insert_resource(frontier).insert_resource(budget);
    }
    scene.spawn(renderer.world());

    let mut last = None;
    let mut times = Vec::with_capacity(args.frames as usize);
    for k in 0..args.frames {
        // A product, not a running sum: frame k's time has no accumulated rounding.
        let t = args.time + k as f64 * args.step;
        if args.lose_device_after == Some(k) {
            renderer.context().lose_device();
        }
        let start = Instant::now();
        if k + 1 == args.frames {
            last = Some(renderer.render_at(t)?);
        } else {
            renderer.set_time(t)?;
            renderer.render()?;
        }
        times.push(start.elapsed().as_secs_f64());
        if args.budget.budget_ms.is_some() {
            // Under a budget at most two frames are queued, as a swapchain
            // allows, so the frames timed are the frames a window would show.
            renderer.wait_for_queue(2);
        }
        // Under a budget every frame's line is printed: it names the configuration.
        let budget = renderer.world().get_resource::<BudgetStatus>().cloned();
        if args.stats && (budget.is_some() || args.frames <= 20 || k < 5 || k + 5 >= args.frames) {
            let s = renderer.stats();
            if k == 0 {
                println!("{}{}", STATS_HEADER, if budget.is_some() { BUDGET_HEADER } else { "" });
            }
            let budget = budget.map_or_else(String::new, |b| {
                format!(
                    " {:>8} {:>8} {:>3}  {}",
                    b.last_ms.map_or("—".to_owned(), |ms| format!("{ms:.3}")),
                    b.frame_ms.map_or("—".to_owned(), |ms| format!("{ms:.3}")),
                    b.index,
                    b.label
                )
            });
            println!(
                "{:>6} {:>6} {:>6} {:>4} {:>6} {:>6} {:>10} {:>9} {:>9} {:>9} {:>9} {:>5}{budget}",
                k + 1,
                s.shadow_passes,
                s.lit_passes,
                s.dispatches,
                s.draws,
                s.culled,
                s.bytes_uploaded,
                s.pipelines_created,
                s.resources_created,
                s.readbacks,
                s.gpu_waits,
                s.submits
            );
        }
        if args.frames >= 10 && (k + 1) % (args.frames / 10).max(1) == 0 {
            eprintln!("frame {}/{}", k + 1, args.frames);
        }
    }
    let capture = last.ok_or_else(|| AppError::Runtime("no frame was rendered".into()))?;
    write_png(&args.out, &capture.to_rgba8())?;
    eprintln!("wrote {}", args.out.display());

    if let Some(path) = &args.state {
        renderer.compute_result(true);
        write_atomic(path, SceneState::capture(renderer.world()).to_json().as_bytes())?;
        eprintln!("wrote {}", path.display());
    }
    let total: f64 = times.iter().sum();
    eprintln!(
        "{} frame(s) of {}x{} in {:.1} ms ({:.2} ms per frame; the last includes its readback)",
        args.frames,
        args.width,
        args.height,
        total * 1e3,
        total * 1e3 / args.frames as f64
    );
    Ok(())
}
