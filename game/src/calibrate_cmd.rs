//! `game calibrate`, and where `--budget-ms` finds its frontier: the file
//! given with `--frontier`, else one per adapter, driver and size under the
//! user's cache directory; a missing file is calibrated (with a progress bar)
//! and written there, or with `--no-calibrate` the built-in frontier is used.

use std::path::{Path, PathBuf};

use engine::budget::{Frontier, FrontierKey};
use engine::lab::calibrate::{Calibration, CalibrationOptions, calibrate};
use engine::render::context::GpuContext;
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::{BudgetArgs, CalibrateArgs};
use crate::output::{AppError, check_writable};

/// The cache file of `key`: `<cache>/sphere-engine/frontier/<key>.json`.
pub fn cache_path(key: &FrontierKey) -> Result<PathBuf, AppError> {
    let dir = dirs::cache_dir().ok_or_else(|| {
        AppError::Usage("no cache directory is known here (set XDG_CACHE_HOME or HOME), so give --frontier FILE".into())
    })?;
    Ok(dir.join("sphere-engine").join("frontier").join(key.file_name()))
}

/// Runs a calibration of the default scene with a progress bar on stderr.
fn calibrate_with_bar(ctx: &GpuContext, options: &CalibrationOptions) -> Result<Calibration, AppError> {
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template("calibrating {elapsed_precise} [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let scene = engine::core::scene::default_scene_file();
    let setup = |w: &mut engine::bevy_ecs::world::World| {
        scene.spawn(w);
    };
    let result = calibrate(ctx, options, &setup, &mut |done, total, what| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(what.to_owned());
    });
    bar.finish_and_clear();
    Ok(result?)
}

/// The frontier for an output of `width × height` on `ctx`, as `args` says
/// where to find it. Reports on stderr what was used.
pub fn frontier_for(ctx: &GpuContext, (width, height): (u32, u32), args: &BudgetArgs) -> Result<Frontier, AppError> {
    let key = FrontierKey::of(&ctx.info, width, height);
    let path = match &args.frontier {
        Some(p) => p.clone(),
        None => cache_path(&key)?,
    };
    if path.exists() {
        let frontier = Frontier::load(&path).map_err(|e| AppError::Usage(e.to_string()))?;
        if frontier.key != key {
            eprintln!(
                "frontier {} was measured on {} at {}×{}; here it is {} at {width}×{height}: its times are used as ratios",
                path.display(),
                frontier.key.adapter,
                frontier.key.width,
                frontier.key.height,
                key.adapter
            );
        } else {
            eprintln!(
                "frontier: {} ({} configurations)",
                path.display(),
                frontier.points.len()
            );
        }
        return Ok(frontier);
    }
    if args.no_calibrate {
        eprintln!(
            "frontier: built in (no {}; calibrate with `game calibrate`)",
            path.display()
        );
        return Ok(Frontier::built_in(key));
    }
    eprintln!("no frontier at {}: a short calibration first", path.display());
    let options = CalibrationOptions {
        frames: 10,
        ..CalibrationOptions::new(ctx, width, height)
    };
    let calibration = calibrate_with_bar(ctx, &options)?;
    save(&calibration.frontier, &path)?;
    eprintln!(
        "calibrated in {:.1} s: {} of {} configurations on the frontier; wrote {}",
        calibration.seconds,
        calibration.frontier.points.len(),
        calibration.measured.len(),
        path.display()
    );
    Ok(calibration.frontier)
}

fn save(frontier: &Frontier, path: &Path) -> Result<(), AppError> {
    check_writable(path)?;
    frontier.save(path).map_err(|e| AppError::Runtime(e.to_string()))
}

/// Prints `frontier` as a table, cheapest first.
pub fn print_frontier(frontier: &Frontier) {
    println!("{:>3} {:>9} {:>8}  configuration", "#", "ms", "FLIP");
    for (i, p) in frontier.points.iter().enumerate() {
        println!("{i:>3} {:>9.3} {:>8.5}  {}", p.ms, p.flip, p.quality.label());
    }
}

/// `game calibrate`.
pub fn run(args: &CalibrateArgs) -> Result<(), AppError> {
    let ctx = GpuContext::new_headless()?;
    eprintln!("adapter: {}", ctx.describe());
    let key = FrontierKey::of(&ctx.info, args.width, args.height);
    let path = match &args.frontier {
        Some(p) => p.clone(),
        None => cache_path(&key)?,
    };
    check_writable(&path)?;
    let options = CalibrationOptions {
        frames: args.frames,
        ..CalibrationOptions::new(&ctx, args.width, args.height)
    };
    let calibration = calibrate_with_bar(&ctx, &options)?;
    println!(
        "{} configurations measured in {:.1} s ({}; FLIP at {}×{}, t = {} s); the frontier:",
        calibration.measured.len(),
        calibration.seconds,
        calibration.frontier.time_source,
        options.error_size().0,
        options.error_size().1,
        options.time
    );
    print_frontier(&calibration.frontier);
    save(&calibration.frontier, &path)?;
    eprintln!("wrote {}", path.display());
    Ok(())
}
