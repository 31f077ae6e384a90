//! `game bench perf`: what a frame costs, headless, on this adapter.
//!
//! * The default scene with 4× MSAA and two 2048² shadow maps at 1280 × 720,
//!   1920 × 1080 and 3840 × 2160: GPU time per pass (timestamp queries), CPU
//!   time per frame (update + prepare + encode + submit) and frames per second,
//!   beside the floor — the same targets only cleared and resolved (every pass
//!   forced on, no objects).
//! * Scaling with the number of spheres (1 … `--max-spheres`, spawned by the
//!   spawner, with LOD, and the largest count again without) at 1920 × 1080,
//!   and with the sphere's bands (8 … 256, LOD off so the bands are drawn) at
//!   1280 × 720; both at 320 × 240 with `--quick`.
//!
//! Writes a Markdown table, a CSV and a log–log plot of time against work.

use std::path::{Path, PathBuf};

use bevy_ecs::world::World;
use engine::core::components::{Material, Plane, ShadowSettings, Sphere};
use engine::core::scene::spawn_default_scene;
use engine::core::spawner::SphereSpawner;
use engine::lab::perf::{FrameCost, measure};
use engine::render::context::GpuContext;
use engine::render::lod::LodSettings;
use engine::render::{RenderSettings, SkipMode};

use crate::cli::BenchArgs;
use crate::output::{AppError, check_writable, write_atomic};

/// Shadow map side of the targets' scene.
const MAP: u32 = 2048;
/// MSAA of every measurement.
const MSAA: u32 = 4;

/// The default scene with `MAP`² shadow maps and `extra` spawned spheres;
/// `bands` replaces every sphere's bands and turns LOD off.
fn scene(extra: u32, bands: Option<u32>, lod: bool) -> impl Fn(&mut World) {
    move |w: &mut World| {
        spawn_default_scene(w);
        w.resource_mut::<ShadowSettings>().map_size = MAP;
        w.resource_mut::<SphereSpawner>().spawn = extra;
        if !lod || bands.is_some() {
            w.insert_resource(LodSettings::OFF);
        }
        if let Some(b) = bands {
            for mut s in w.query::<&mut Sphere>().iter_mut(w) {
                s.lat_bands = b;
                s.lon_bands = b;
            }
        }
    }
}

/// The floor: the same lights and targets, every pass forced, nothing drawn.
fn floor(w: &mut World) {
    scene(0, None, true)(w);
    let objects: Vec<_> = w
        .query_filtered::<bevy_ecs::entity::Entity, bevy_ecs::query::Or<(
            bevy_ecs::query::With<Sphere>,
            bevy_ecs::query::With<Plane>,
            bevy_ecs::query::With<Material>,
        )>>()
        .iter(w)
        .collect();
    for e in objects {
        w.despawn(e);
    }
    w.resource_mut::<RenderSettings>().skip = SkipMode::Never;
}

#[derive(Clone)]
struct Line {
    what: String,
    work: f64,
    cost: FrameCost,
}

fn ms(v: Option<f64>) -> String {
    v.map_or("—".into(), |v| format!("{v:.3}"))
}

/// The "spheres" rows of a CSV written by [`run`], as plot lines.
fn lines_from_csv(text: &str) -> Result<Vec<Line>, String> {
    let mut lines = Vec::new();
    for (n, row) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = row.split(',').collect();
        if f.len() != 7 {
            return Err(format!("line {}: expected 7 fields, found {}", n + 1, f.len()));
        }
        if f[0] != "spheres" {
            continue;
        }
        let num = |i: usize| {
            f[i].parse::<f64>()
                .map_err(|e| format!("line {}: field {}: {e}", n + 1, i + 1))
        };
        let mut cost = FrameCost {
            gpu_passes: Default::default(),
            gpu_ms: f[2].parse().ok(),
            cpu_ms: num(3)?,
            fps: num(4)?,
            stats: Default::default(),
            timed_frames: 0,
        };
        cost.stats.work.draws = num(5)? as u32;
        cost.stats.work.triangles = num(6)? as u64;
        lines.push(Line {
            what: format!("{} spheres", f[1]),
            work: num(1)?,
            cost,
        });
    }
    if lines.is_empty() {
        return Err("no \"spheres\" rows".into());
    }
    Ok(lines)
}

/// `--replot`: the plot of an earlier run's CSV.
fn replot(csv: &Path, png: &Path) -> Result<(), AppError> {
    // A CSV that can't be read or isn't one of ours is bad input (exit 2).
    let text = std::fs::read_to_string(csv).map_err(|e| AppError::Usage(format!("read {}: {e}", csv.display())))?;
    let lines = lines_from_csv(&text).map_err(|e| AppError::Usage(format!("{}: {e}", csv.display())))?;
    let adapter = csv
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    plot(png, &lines, &adapter).map_err(|e| AppError::Runtime(format!("plot {}: {e}", png.display())))?;
    eprintln!("wrote {}", png.display());
    Ok(())
}

/// Runs the benchmark.
pub fn run(args: &BenchArgs) -> Result<(), AppError> {
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("perf.md"));
    let (md, csv, png) = (out.clone(), out.with_extension("csv"), out.with_extension("png"));
    if let Some(from) = &args.replot {
        check_writable(&png)?;
        return replot(from, &png);
    }
    for p in [&md, &csv, &png] {
        check_writable(p)?;
    }
    let ctx = GpuContext::new_headless()?;
    let frames = args.frames;
    let sizes: &[(u32, u32)] = if args.quick {
        &[(320, 240)]
    } else {
        &[(1280, 720), (1920, 1080), (3840, 2160)]
    };
    // Spheres scale at 1920 × 1080 (the 10 000-sphere target's size), bands at 1280 × 720.
    let (sphere_size, band_size) = if args.quick {
        (sizes[0], sizes[0])
    } else {
        ((1920, 1080), (1280, 720))
    };
    eprintln!("adapter: {}; {frames} timed frames per line", ctx.describe());
    let mut text = format!(
        "Adapter: {}. Default scene, {MSAA}× MSAA, two {MAP}² shadow maps, {frames} animated frames after {} of warm-up (and at least {} s).\n\n",
        ctx.describe(),
        engine::lab::perf::WARM_UP,
        engine::lab::perf::WARM_UP_SECONDS
    );
    text += "| target | GPU ms / frame | shadow | lit | compute | floor (clear + resolve) | ratio to floor | CPU ms / frame | fps |\n";
    text += "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
    let mut csv_text = String::from("series,work,gpu_ms,cpu_ms,fps,draws,triangles\n");
    for &(w, h) in sizes {
        eprintln!("{w}×{h}");
        let c = measure(&ctx, (w, h), MSAA, frames, &scene(0, None, true))?;
        let mut f = measure(&ctx, (w, h), MSAA, frames, &floor)?;
        // The forced mode also dispatches the compute job each frame; the
        // floor is the clears and the resolve only.
        if let Some(compute) = f.gpu_passes.remove("compute") {
            f.gpu_ms = f.gpu_ms.map(|v| v - compute);
        }
        let pass = |name: &str| ms(c.gpu_passes.get(name).copied());
        let ratio = match (c.gpu_ms, f.gpu_ms) {
            (Some(a), Some(b)) if b > 0.0 => format!("{:.2}", a / b),
            _ => "—".into(),
        };
        text += &format!(
            "| {w}×{h} | {} | {} | {} | {} | {} | {ratio} | {:.3} | {:.1} |\n",
            ms(c.gpu_ms),
            pass("shadow"),
            pass("lit"),
            pass("compute"),
            ms(f.gpu_ms),
            c.cpu_ms,
            c.fps
        );
        csv_text += &format!(
            "resolution {w}x{h},{},{},{:.4},{:.1},{},{}\n",
            u64::from(w) * u64::from(h),
            ms(c.gpu_ms),
            c.cpu_ms,
            c.fps,
            c.stats.draws,
            c.stats.triangles
        );
    }
    let mut spheres = Vec::new();
    let mut n = 1u32;
    let max = args.max_spheres.max(1);
    while n <= max {
        eprintln!("{n} spheres");
        let cost = measure(&ctx, sphere_size, MSAA, frames, &scene(n - 1, None, true))?;
        spheres.push(Line {
            what: format!("{n} spheres"),
            work: f64::from(n),
            cost,
        });
        n = if n < max && n * 10 > max { max } else { n * 10 };
    }
    let last = spheres.last().map_or(1, |l| l.work as u32);
    eprintln!("{last} spheres, LOD off");
    let no_lod = Line {
        what: format!("{last} spheres, LOD off"),
        work: f64::from(last),
        cost: measure(&ctx, sphere_size, MSAA, frames, &scene(last - 1, None, false))?,
    };
    let mut bands = Vec::new();
    for b in [8u32, 16, 32, 64, 128, 256] {
        eprintln!("{b} bands");
        let cost = measure(&ctx, band_size, MSAA, frames, &scene(0, Some(b), false))?;
        bands.push(Line {
            what: format!("{b} bands"),
            work: f64::from(b * b),
            cost,
        });
    }
    let spheres_title = format!(
        "spheres, LOD {} px ({}×{})",
        LodSettings::default().max_error_px,
        sphere_size.0,
        sphere_size.1
    );
    let bands_title = format!("one sphere's bands, LOD off ({}×{})", band_size.0, band_size.1);
    let mut spheres_rows = spheres.clone();
    spheres_rows.push(no_lod);
    for (title, lines) in [(&spheres_title, &spheres_rows), (&bands_title, &bands)] {
        text += &format!(
            "\n| {title} | draws | triangles | GPU ms / frame | CPU ms / frame | fps |\n| --- | ---: | ---: | ---: | ---: | ---: |\n"
        );
        for l in lines.iter() {
            text += &format!(
                "| {} | {} | {} | {} | {:.3} | {:.1} |\n",
                l.what,
                l.cost.stats.draws,
                l.cost.stats.triangles,
                ms(l.cost.gpu_ms),
                l.cost.cpu_ms,
                l.cost.fps
            );
            csv_text += &format!(
                "{},{},{},{:.4},{:.1},{},{}\n",
                if !title.starts_with("spheres") {
                    "bands"
                } else if l.what.ends_with("LOD off") {
                    "spheres without LOD"
                } else {
                    "spheres"
                },
                l.work,
                ms(l.cost.gpu_ms),
                l.cost.cpu_ms,
                l.cost.fps,
                l.cost.stats.draws,
                l.cost.stats.triangles
            );
        }
    }
    print!("{text}");
    write_atomic(&md, text.as_bytes())?;
    write_atomic(&csv, csv_text.as_bytes())?;
    plot(&png, &spheres, &ctx.describe()).map_err(|e| AppError::Runtime(format!("plot {}: {e}", png.display())))?;
    eprintln!("wrote {}, {} and {}", md.display(), csv.display(), png.display());
    Ok(())
}

/// Log–log plot of GPU and CPU milliseconds against the number of spheres,
/// with a line of slope 1 (linear growth) through the first point for reference.
fn plot(path: &Path, lines: &[Line], adapter: &str) -> Result<(), String> {
    use plotters::prelude::*;
    crate::plots::register_font();
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let max_work = lines.iter().map(|l| l.work).fold(10.0, f64::max);
    let values: Vec<f64> = lines
        .iter()
        .flat_map(|l| [l.cost.gpu_ms.unwrap_or(l.cost.cpu_ms), l.cost.cpu_ms])
        .collect();
    let lo = values.iter().copied().fold(f64::MAX, f64::min).max(1e-4) / 2.0;
    let hi = values.iter().copied().fold(0.0, f64::max).max(lo * 4.0) * 2.0;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("frame cost against spheres — {adapter}"), ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((0.7..max_work * 1.5).log_scale(), (lo..hi).log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("spheres")
        .y_desc("ms per frame")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    let series = |f: &dyn Fn(&Line) -> Option<f64>| -> Vec<(f64, f64)> {
        lines.iter().filter_map(|l| f(l).map(|v| (l.work, v))).collect()
    };
    for (name, color, points) in [
        ("GPU (timestamps)", BLUE, series(&|l| l.cost.gpu_ms)),
        (
            "CPU (update + prepare + encode + submit)",
            RED,
            series(&|l| Some(l.cost.cpu_ms)),
        ),
    ] {
        if points.is_empty() {
            continue;
        }
        let linear: Vec<(f64, f64)> = [points[0], (max_work, points[0].1 * max_work / points[0].0)].into();
        chart
            .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, color.filled())))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(linear, color.mix(0.4).stroke_width(1)))
            .map_err(|e| e.to_string())?;
    }
    crate::plots::draw_legend(&mut chart)?;
    root.present().map_err(|e| e.to_string())
}
