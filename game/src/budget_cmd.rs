//! `game bench budget`: the frame-budget controller against its promise.
//! For each budget of `--budgets` the default scene runs under the
//! controller: it settles ([`SETTLE`] frames), then `--frames` frames are
//! timed; the table gives the frame time reached (median, 95th percentile,
//! the share within 1.1 × the budget), the configuration it ran, the
//! switches while timed and that configuration's FLIP mean against the
//! ground truth at t = 3 s. Then, at the middle budget, a step in load: the
//! frames and seconds until a thousand spawned spheres lower quality, and
//! until their removal raises it again. Writes Markdown, CSV and a plot.

use std::path::Path;

use engine::budget::{BudgetPlugin, BudgetStatus, FrameBudget, Frontier};
use engine::core::scene::spawn_default_scene;
use engine::core::spawner::SphereSpawner;
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::lab::accuracy::{flip_mean, reference_frame};
use engine::lab::calibrate::CalibrationOptions;
use engine::render::context::GpuContext;
use engine::render::timing::GpuTimings;

use crate::cli::{BenchArgs, BudgetArgs};
use crate::output::{AppError, check_writable, write_atomic};

/// Frames the controller gets to settle before timing.
pub const SETTLE: u32 = 90;

/// One budget's outcome.
#[derive(Debug, Clone)]
pub struct BudgetRow {
    /// The budget, ms.
    pub budget_ms: f64,
    /// Median measured frame time while timed.
    pub median_ms: f64,
    /// 95th percentile.
    pub p95_ms: f64,
    /// Share of timed frames within 1.1 × the budget.
    pub within: f64,
    /// The configuration at the end, and its frontier index.
    pub status: BudgetStatus,
    /// Switches while timed.
    pub switches: u64,
    /// FLIP mean of that configuration against the ground truth.
    pub flip: f64,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// A renderer of the default scene at `size` under `budget_ms` over `frontier`.
fn budget_renderer(
    ctx: &GpuContext,
    size: (u32, u32),
    frontier: &Frontier,
    budget_ms: f64,
) -> Result<HeadlessRenderer, AppError> {
    let mut r = HeadlessRenderer::with_context(
        ctx.clone(),
        HeadlessOptions {
            width: size.0,
            height: size.1,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            msaa: 4,
        },
    )?;
    r.app.add_plugin(BudgetPlugin);
    let budget = FrameBudget::new(budget_ms).map_err(|e| AppError::Usage(e.to_string()))?;
    r.app.insert_resource(frontier.clone()).insert_resource(budget);
    spawn_default_scene(r.world());
    Ok(r)
}

/// One frame at scene time `k / 60` s after 1 s, at most two queued as a
/// swapchain would allow; the controller's status after it.
fn frame(r: &mut HeadlessRenderer, k: u32) -> Result<BudgetStatus, AppError> {
    r.set_time(1.0 + f64::from(k) / 60.0)?;
    r.render()?;
    r.wait_for_queue(2);
    r.world()
        .get_resource::<BudgetStatus>()
        .cloned()
        .ok_or_else(|| AppError::Runtime("the controller never ran".into()))
}

/// How the controller answered a step in load: frames and wall seconds
/// until it lowered quality after `spheres` were spawned, and until it was
/// back at its point after they were removed (`None`: not within the limit).
#[derive(Debug, Clone, Copy)]
pub struct StepResponse {
    /// Spheres spawned.
    pub spheres: u32,
    /// The point before the step.
    pub before: usize,
    /// Frames and seconds to a cheaper point (or to saying nothing fits).
    pub lowered: Option<(u32, f64)>,
    /// Frames and seconds back to the point of before.
    pub raised: Option<(u32, f64)>,
}

/// Settles under `budget_ms`, spawns `spheres`, waits up to 300 frames for
/// a lower point, removes them and waits up to 600 frames for the old one.
pub fn step_response(
    ctx: &GpuContext,
    size: (u32, u32),
    frontier: &Frontier,
    budget_ms: f64,
    spheres: u32,
) -> Result<StepResponse, AppError> {
    let mut r = budget_renderer(ctx, size, frontier, budget_ms)?;
    let mut k = 0;
    let mut status = None;
    while k < SETTLE {
        status = Some(frame(&mut r, k)?);
        k += 1;
    }
    let before = status.map_or(0, |s| s.index);
    let wait_for = |r: &mut HeadlessRenderer, k: &mut u32, limit: u32, done: &dyn Fn(&BudgetStatus) -> bool| {
        let started = std::time::Instant::now();
        for n in 1..=limit {
            let s = frame(r, *k)?;
            *k += 1;
            if done(&s) {
                return Ok::<_, AppError>(Some((n, started.elapsed().as_secs_f64())));
            }
        }
        Ok(None)
    };
    r.world().resource_mut::<SphereSpawner>().spawn = spheres;
    let lowered = wait_for(&mut r, &mut k, 300, &|s| s.index < before || s.unreachable)?;
    r.world().resource_mut::<SphereSpawner>().remove = spheres;
    let raised = wait_for(&mut r, &mut k, 600, &|s| s.index >= before && !s.unreachable)?;
    Ok(StepResponse {
        spheres,
        before,
        lowered,
        raised,
    })
}

/// Runs `frames` timed frames under `budget_ms` after [`SETTLE`]; the measured frame times and the last status.
pub fn run_budget(
    ctx: &GpuContext,
    size: (u32, u32),
    frontier: &Frontier,
    budget_ms: f64,
    frames: u32,
) -> Result<(Vec<f64>, BudgetStatus, u64), AppError> {
    let mut r = budget_renderer(ctx, size, frontier, budget_ms)?;
    let mut times = Vec::new();
    let mut last_frame = 0;
    let mut switches_before = 0;
    for k in 0..SETTLE + frames {
        let status = Some(frame(&mut r, k)?);
        let t = r.world().resource::<GpuTimings>().clone();
        if k == SETTLE {
            switches_before = status.as_ref().map_or(0, |s| s.switches);
        }
        if t.frame > last_frame && !t.passes.is_empty() {
            last_frame = t.frame;
            if k >= SETTLE {
                times.push(t.total_ms());
            }
        } else if !t.supported && k >= SETTLE {
            times.extend(status.and_then(|s| s.last_ms));
        }
    }
    let status = r
        .world()
        .get_resource::<BudgetStatus>()
        .cloned()
        .ok_or_else(|| AppError::Runtime("the controller never ran".into()))?;
    let switches = status.switches - switches_before;
    Ok((times, status, switches))
}

/// `game bench budget`.
pub fn run(args: &BenchArgs) -> Result<(), AppError> {
    let out = args.out.clone().unwrap_or_else(|| "budget.md".into());
    check_writable(&out)?;
    let ctx = GpuContext::new_headless()?;
    let adapter = ctx.describe();
    eprintln!("adapter: {adapter}");
    let size = (args.width, args.height);
    let budget_args = BudgetArgs {
        budget_ms: None,
        frontier: args.frontier.clone(),
        no_calibrate: false,
    };
    let frontier = crate::calibrate_cmd::frontier_for(&ctx, size, &budget_args)?;
    crate::calibrate_cmd::print_frontier(&frontier);
    let options = CalibrationOptions::new(&ctx, size.0, size.1);
    let scene = |w: &mut engine::bevy_ecs::world::World| {
        spawn_default_scene(w);
    };
    eprintln!(
        "ground truth at {}×{} …",
        options.error_size().0,
        options.error_size().1
    );
    let truth = reference_frame(&ctx, options.error_size(), options.time, options.spp, &scene)?;
    let mut rows = Vec::new();
    for &budget_ms in &args.budgets {
        eprintln!(
            "budget {budget_ms} ms: {SETTLE} frames to settle, {} timed",
            args.frames
        );
        let (mut times, status, switches) = run_budget(&ctx, size, &frontier, budget_ms, args.frames)?;
        times.sort_by(f64::total_cmp);
        let within = times.iter().filter(|&&t| t <= 1.1 * budget_ms).count() as f64 / times.len().max(1) as f64;
        let flip = flip_mean(&ctx, &truth, options.time, &status.quality, &scene)?;
        let row = BudgetRow {
            budget_ms,
            median_ms: percentile(&times, 0.5),
            p95_ms: percentile(&times, 0.95),
            within,
            status,
            switches,
            flip,
        };
        eprintln!(
            "  reached {:.2} ms median, {:.2} p95, {:.0} % within 1.1×; {} (FLIP {:.4}); {} switches",
            row.median_ms,
            row.p95_ms,
            100.0 * row.within,
            row.status.label,
            row.flip,
            row.switches
        );
        rows.push(row);
    }
    // A step in load at the middle budget: a thousand spheres, then none.
    let step_budget = args.budgets[args.budgets.len() / 2];
    eprintln!("budget {step_budget} ms: {SETTLE} frames, then 1000 spheres spawned and removed");
    let step = step_response(&ctx, size, &frontier, step_budget, 1000)?;
    let mut md = table(&rows, &adapter, size, &frontier, args.frames);
    md += &step_table(&step, step_budget);
    print!("{md}");
    write_atomic(&out, md.as_bytes())?;
    write_atomic(&out.with_extension("csv"), csv(&rows).as_bytes())?;
    let png = out.with_extension("png");
    plot(&png, &rows, &frontier, &adapter).map_err(|e| AppError::Runtime(format!("{}: {e}", png.display())))?;
    eprintln!("wrote {}, its .csv and .png", out.display());
    Ok(())
}

fn table(rows: &[BudgetRow], adapter: &str, (w, h): (u32, u32), frontier: &Frontier, frames: u32) -> String {
    let mut s = format!(
        "Frame budgets on {adapter} at {w}×{h}: the default scene under the controller, {SETTLE} frames to settle, \
         {frames} timed ({}); FLIP mean of the configuration reached against the ground truth at t = 3 s. \
         Frontier: {} points, {:?}.\n\n",
        frontier.time_source,
        frontier.points.len(),
        frontier.source
    );
    s += "| budget ms | reached ms (median) | p95 ms | within 1.1× | configuration | # | FLIP | switches |\n";
    s += "|---:|---:|---:|---:|---|---:|---:|---:|\n";
    for r in rows {
        s += &format!(
            "| {} | {:.2} | {:.2} | {:.0} % | {} | {} | {:.4} | {} |\n",
            r.budget_ms,
            r.median_ms,
            r.p95_ms,
            100.0 * r.within,
            r.status.label,
            r.status.index,
            r.flip,
            r.switches
        );
    }
    s
}

fn step_table(step: &StepResponse, budget_ms: f64) -> String {
    let cell = |r: Option<(u32, f64)>, limit: u32| {
        r.map_or(format!("not within {limit} frames"), |(n, secs)| {
            format!("{n} frames, {secs:.2} s")
        })
    };
    format!(
        "\nA step in load under the {budget_ms} ms budget, from point {}: {} spheres spawned, quality lowered after {}; \
         removed, back at point {} after {}.\n",
        step.before,
        step.spheres,
        cell(step.lowered, 300),
        step.before,
        cell(step.raised, 600)
    )
}

fn csv(rows: &[BudgetRow]) -> String {
    let mut s = String::from("budget_ms,median_ms,p95_ms,within_1_1,index,configuration,flip,switches\n");
    for r in rows {
        s += &format!(
            "{},{},{},{},{},\"{}\",{},{}\n",
            r.budget_ms, r.median_ms, r.p95_ms, r.within, r.status.index, r.status.label, r.flip, r.switches
        );
    }
    s
}

/// Left: the frame time reached against the budget (log–log, the line y = x
/// and 1.1 × dashed). Right: the frontier, time against FLIP, with each
/// budget's configuration marked.
fn plot(path: &Path, rows: &[BudgetRow], frontier: &Frontier, adapter: &str) -> Result<(), String> {
    use plotters::prelude::*;
    crate::plots::register_font();
    let root = BitMapBackend::new(path, (1100, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (left, right) = root.split_horizontally(520);
    let lo = 0.0;
    let hi = rows.iter().map(|r| r.budget_ms.max(r.p95_ms)).fold(0.0, f64::max) * 1.15;
    let mut chart = ChartBuilder::on(&left)
        .caption("frame time reached", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(lo..hi, lo..hi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("budget, ms")
        .y_desc("measured ms per frame")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(LineSeries::new([(lo, lo), (hi, hi)], BLACK.mix(0.6)))
        .map_err(|e| e.to_string())?
        .label("reached = budget")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK.mix(0.6)));
    chart
        .draw_series(LineSeries::new([(lo, 1.1 * lo), (hi / 1.1, hi)], RED.mix(0.4)))
        .map_err(|e| e.to_string())?
        .label("1.1 × budget")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], RED.mix(0.4)));
    chart
        .draw_series(
            rows.iter()
                .map(|r| PathElement::new([(r.budget_ms, r.median_ms), (r.budget_ms, r.p95_ms)], BLUE)),
        )
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(
            rows.iter()
                .map(|r| Circle::new((r.budget_ms, r.median_ms), 5, BLUE.filled())),
        )
        .map_err(|e| e.to_string())?
        .label("median (bar to p95)")
        .legend(|(x, y)| Circle::new((x, y), 5, BLUE.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;

    let (t_lo, t_hi) = frontier
        .points
        .iter()
        .fold((f64::MAX, 0f64), |(a, b), p| (a.min(p.ms), b.max(p.ms)));
    let (e_lo, e_hi) = frontier
        .points
        .iter()
        .chain(
            rows.iter()
                .map(|r| &frontier.points[r.status.index.min(frontier.points.len() - 1)]),
        )
        .fold((f64::MAX, 0f64), |(a, b), p| (a.min(p.flip), b.max(p.flip)));
    let mut chart = ChartBuilder::on(&right)
        .caption(format!("frontier — {adapter}"), ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((t_lo * 0.8..t_hi * 1.25).log_scale(), e_lo * 0.9..e_hi * 1.1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(format!("calibrated ms per frame ({})", frontier.time_source))
        .y_desc("FLIP mean")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| e.to_string())?;
    let line: Vec<(f64, f64)> = frontier.points.iter().map(|p| (p.ms, p.flip)).collect();
    chart
        .draw_series(LineSeries::new(line.clone(), BLACK.mix(0.5)))
        .map_err(|e| e.to_string())?
        .label("frontier")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK.mix(0.5)));
    chart
        .draw_series(line.iter().map(|&p| Circle::new(p, 3, BLACK.filled())))
        .map_err(|e| e.to_string())?;
    // Each point reached, once, labelled with every budget that reached it.
    let mut reached: Vec<(usize, Vec<String>)> = Vec::new();
    for r in rows {
        let i = r.status.index.min(frontier.points.len() - 1);
        match reached.iter_mut().find(|(j, _)| *j == i) {
            Some((_, budgets)) => budgets.push(format!("{}", r.budget_ms)),
            None => reached.push((i, vec![format!("{}", r.budget_ms)])),
        }
    }
    for (i, budgets) in reached {
        let p = frontier.points[i];
        chart
            .draw_series([Circle::new((p.ms, p.flip), 7, RED.stroke_width(2))])
            .map_err(|e| e.to_string())?;
        chart
            .draw_series([EmptyElement::at((p.ms, p.flip))
                + Text::new(
                    format!("budget {} ms", budgets.join(", ")),
                    (-40, -22),
                    ("sans-serif", 13),
                )])
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}
