//! `game bench accuracy`: run time against error. Every configuration of the
//! quality knobs (sphere mode and bands, shadow map size, shadow filter, MSAA,
//! render scale) renders
//! the default scene; its GPU time per frame comes from timestamp queries
//! (CPU wall time where the adapter has none, labelled so), the fastest of
//! three rounds timed back to back before any comparison, and its error from
//! comparisons with the CPU ground truth at several scene times. Writes a
//! Markdown table, a CSV and a plot of time against FLIP with the Pareto
//! frontier marked.

use std::path::{Path, PathBuf};

use engine::core::components::{ShadowFilter, SphereMode};
use engine::core::scene::spawn_default_scene;
use engine::lab::accuracy::{Comparison, Quality, TimeSource, as_run, compare, gpu_time, reference_frame};
use engine::render::context::GpuContext;
use engine::render::lit::effective_samples;
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::BenchArgs;
use crate::output::{AppError, check_writable, write_atomic};

/// One measured configuration.
#[derive(Debug, Clone)]
pub struct Row {
    /// The knobs (MSAA as the adapter gives it).
    pub quality: Quality,
    /// Milliseconds per frame: the fastest of the timing rounds.
    pub ms: f64,
    /// How far apart the rounds were: slowest over fastest, minus 1.
    pub spread: f64,
    /// How `ms` was measured.
    pub source: TimeSource,
    /// Metrics averaged over the scene times.
    pub error: Comparison,
    /// On the time–FLIP Pareto frontier.
    pub pareto: bool,
    /// On the frontier of time against all three image metrics (FLIP mean,
    /// silhouette IoU, shadow IoU): no row is faster and at least as good in all.
    pub pareto_all: bool,
}

/// The configurations: each knob swept alone around the engine's defaults
/// (LOD off), a grid of combinations, the defaults with LOD and without,
/// 256 bands under LOD, and the original program's settings.
pub fn configurations(ctx: &GpuContext, quick: bool) -> Vec<Quality> {
    let default = Quality::engine_default();
    // The knobs are swept with LOD off, so each row draws the bands it names;
    // LOD itself is measured on the default and on 256 bands.
    let d = Quality { lod: false, ..default };
    let mut list = vec![default, Quality::ORIGINAL];
    if quick {
        list.extend([Quality { bands: 8, ..d }, Quality { msaa: 1, ..d }, d.exact()]);
        return as_run(ctx, list);
    }
    // Exact spheres beside the defaults, and with each MSAA and shadow setting.
    list.push(d.exact());
    list.extend([1, 2, 4, 8].map(|msaa| Quality { msaa, ..d }.exact()));
    list.extend([512, 1024, 2048].map(|map_size| Quality { map_size, ..d }.exact()));
    list.extend(ShadowFilter::ALL.map(|filter| Quality { filter, ..d }.exact()));
    // Render scale: the lit pass at a fraction of the output, upscaled.
    list.extend([25, 50, 75].map(|scale| Quality { scale, ..d }.exact()));
    list.extend([50, 75].map(|scale| Quality { scale, msaa: 1, ..d }.exact()));
    list.extend([d, Quality { bands: 256, ..default }]);
    list.extend([8, 16, 24, 32, 48, 64, 96, 128, 192, 256].map(|bands| Quality { bands, ..d }));
    list.extend([256, 512, 1024, 2048, 4096].map(|map_size| Quality { map_size, ..d }));
    list.extend(ShadowFilter::ALL.map(|filter| Quality { filter, ..d }));
    list.extend([1, 2, 4, 8].map(|msaa| Quality { msaa, ..d }));
    for bands in [16, 32, 64, 128] {
        for map_size in [512, 1024, 2048] {
            for filter in [ShadowFilter::Hardware2x2, ShadowFilter::Pcf3x3] {
                for msaa in [1, 4] {
                    list.push(Quality {
                        bands,
                        map_size,
                        filter,
                        msaa,
                        lod: false,
                        mode: SphereMode::Mesh,
                        scale: 100,
                    });
                }
            }
        }
    }
    as_run(ctx, list)
}

/// The default's and the original's configurations as this adapter runs them.
pub fn landmarks(ctx: &GpuContext) -> (Quality, Quality) {
    let effective = |q: Quality| Quality {
        msaa: effective_samples(ctx, wgpu::TextureFormat::Rgba16Float, q.msaa),
        ..q
    };
    (effective(Quality::engine_default()), effective(Quality::ORIGINAL))
}

/// Marks the frontiers. A row is off the time–FLIP frontier ([`Row::pareto`])
/// when another is at least as fast and at least as accurate by FLIP mean,
/// better in one; off the all-metrics one ([`Row::pareto_all`]) when another
/// is also at least as good by silhouette and shadow IoU. Times are compared
/// as measured: the rounds' spread ([`Row::spread`]) is reported beside them,
/// not used to blur the frontier.
pub fn mark_pareto(rows: &mut [Row]) {
    let beats = |a: &Row, b: &Row, all: bool| {
        let t = a.ms;
        let (ea, eb) = (&a.error, &b.error);
        let no_worse = ea.flip_mean <= eb.flip_mean
            && (!all || (ea.silhouette_iou >= eb.silhouette_iou && ea.shadow_iou >= eb.shadow_iou));
        let better = ea.flip_mean < eb.flip_mean
            || (all && (ea.silhouette_iou > eb.silhouette_iou || ea.shadow_iou > eb.shadow_iou));
        t <= b.ms && no_worse && (t < b.ms || better)
    };
    let marks: Vec<(bool, bool)> = (0..rows.len())
        .map(|i| {
            let others = || (0..rows.len()).filter(move |&j| j != i);
            (
                !others().any(|j| beats(&rows[j], &rows[i], false)),
                !others().any(|j| beats(&rows[j], &rows[i], true)),
            )
        })
        .collect();
    for (row, (pareto, pareto_all)) in rows.iter_mut().zip(marks) {
        row.pareto = pareto;
        row.pareto_all = pareto_all;
    }
}

fn mean_comparison(list: &[Comparison]) -> Comparison {
    let n = list.len().max(1) as f64;
    let avg = |f: fn(&Comparison) -> f64| list.iter().map(f).sum::<f64>() / n;
    Comparison {
        flip_mean: avg(|c| c.flip_mean),
        flip_p99: avg(|c| c.flip_p99),
        rmse: avg(|c| c.rmse),
        silhouette_iou: avg(|c| c.silhouette_iou),
        shadow_iou: avg(|c| c.shadow_iou),
        mesh_error: avg(|c| c.mesh_error),
        mesh_bound: avg(|c| c.mesh_bound),
    }
}

/// Rounds of timing per configuration; the fastest counts, their spread is reported.
const TIMING_ROUNDS: usize = 3;

/// Paths of the outputs next to `out`: `x.md` → `x.md`, `x.csv`, `x.png`.
fn outputs(out: &Path) -> (PathBuf, PathBuf, PathBuf) {
    (out.to_path_buf(), out.with_extension("csv"), out.with_extension("png"))
}

/// Runs the sweep.
pub fn run(args: &BenchArgs) -> Result<(), AppError> {
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("accuracy.md"));
    let (md, csv, png) = outputs(&out);
    for p in [&md, &csv, &png] {
        check_writable(p)?;
    }
    let ctx = GpuContext::new_headless()?;
    let size = (args.width, args.height);
    let times = args.times.clone();
    let spp = args.spp;
    let setup = |w: &mut bevy_ecs::world::World| {
        spawn_default_scene(w);
    };
    let configs = configurations(&ctx, args.quick);
    eprintln!(
        "adapter: {}; {} configurations × {} times at {}×{}; truth with {}×{} samples a pixel; {} timed frames each",
        ctx.describe(),
        configs.len(),
        times.len(),
        size.0,
        size.1,
        spp,
        spp,
        args.frames
    );
    let bar = ProgressBar::new((times.len() + configs.len() * (TIMING_ROUNDS + times.len())) as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // Timing first, every configuration back to back and in alternating order,
    // keeping each one's fastest round: the GPU stays busy, so no
    // configuration is timed at the low clock a GPU drops to while the CPU
    // computes ground truths and metrics, nor favoured by its place in the list.
    let mut timing: Vec<Option<(f64, f64, TimeSource)>> = vec![None; configs.len()];
    for round in 0..TIMING_ROUNDS {
        let order: Vec<usize> = if round % 2 == 0 {
            (0..configs.len()).collect()
        } else {
            (0..configs.len()).rev().collect()
        };
        for i in order {
            bar.set_message(format!("timing {} (round {})", configs[i].label(), round + 1));
            let (ms, source) = gpu_time(&ctx, size, &configs[i], args.frames, &setup)?;
            timing[i] = Some(match timing[i] {
                None => (ms, ms, source),
                Some((fastest, slowest, _)) => (fastest.min(ms), slowest.max(ms), source),
            });
            bar.inc(1);
        }
    }
    let mut truths = Vec::new();
    for &t in &times {
        bar.set_message(format!("ground truth at t = {t}"));
        truths.push(reference_frame(&ctx, size, t, spp, &setup)?);
        bar.inc(1);
    }
    let mut rows = Vec::new();
    for (q, timed) in configs.iter().zip(timing) {
        bar.set_message(format!("errors of {}", q.label()));
        let mut errors = Vec::new();
        for (truth, &t) in truths.iter().zip(&times) {
            errors.push(compare(&ctx, truth, t, q, &setup)?.0);
            bar.inc(1);
        }
        let (ms, slowest, source) = timed.unwrap_or((f64::NAN, f64::NAN, TimeSource::CpuWall));
        rows.push(Row {
            quality: *q,
            ms,
            spread: slowest / ms - 1.0,
            source,
            error: mean_comparison(&errors),
            pareto: false,
            pareto_all: false,
        });
    }
    bar.finish_and_clear();
    mark_pareto(&mut rows);
    let table = markdown(&ctx, &rows, size, &times, spp);
    print!("{table}");
    write_atomic(&md, table.as_bytes())?;
    write_atomic(&csv, to_csv(&rows).as_bytes())?;
    match plot(&png, &rows, &ctx.describe(), landmarks(&ctx)) {
        Ok(()) => eprintln!("wrote {}, {} and {}", md.display(), csv.display(), png.display()),
        Err(e) => return Err(AppError::Runtime(format!("plot {}: {e}", png.display()))),
    }
    Ok(())
}

fn source_label(s: TimeSource) -> &'static str {
    match s {
        TimeSource::GpuTimestamps => "gpu timestamps",
        TimeSource::CpuWall => "cpu wall (no timestamps)",
    }
}

fn to_csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "mode,bands,map_size,filter,msaa,lod,ms_per_frame,ms_spread,time_source,flip_mean,flip_p99,rmse_linear,silhouette_iou,shadow_iou,mesh_error,mesh_bound,pareto,pareto_all\n",
    );
    for r in rows {
        let e = &r.error;
        s += &format!(
            "{},{},{},{:?},{},{},{:.5},{:.4},{},{:.6},{:.6},{:.6},{:.5},{:.5},{:.6},{:.6},{},{}\n",
            r.quality.mode.label(),
            r.quality.bands,
            r.quality.map_size,
            r.quality.filter,
            r.quality.msaa,
            r.quality.lod,
            r.ms,
            r.spread,
            source_label(r.source),
            e.flip_mean,
            e.flip_p99,
            e.rmse,
            e.silhouette_iou,
            e.shadow_iou,
            e.mesh_error,
            e.mesh_bound,
            r.pareto,
            r.pareto_all
        );
    }
    s
}

fn markdown(ctx: &GpuContext, rows: &[Row], size: (u32, u32), times: &[f64], spp: u32) -> String {
    let mut s = format!(
        "Adapter: {}. Default scene at {}×{}, scene times {:?} s; ground truth {}×{} stratified samples a pixel. \
         Time per frame: {}.\n\n",
        ctx.describe(),
        size.0,
        size.1,
        times,
        spp,
        spp,
        rows.first().map_or("-", |r| source_label(r.source))
    );
    s += "| configuration | ms / frame | round spread | FLIP mean | FLIP p99 | RMSE (linear) | silhouette IoU | shadow IoU | mesh error (bound) | |\n";
    s += "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |\n";
    let (default, original) = landmarks(ctx);
    let mut sorted: Vec<&Row> = rows.iter().collect();
    sorted.sort_by(|a, b| a.ms.total_cmp(&b.ms));
    for r in sorted {
        let e = &r.error;
        let mut tags = Vec::new();
        if r.pareto {
            tags.push("frontier");
        } else if r.pareto_all {
            tags.push("frontier (all metrics)");
        }
        if r.quality == default {
            tags.push("**default**");
        }
        if r.quality == original {
            tags.push("original");
        }
        s += &format!(
            "| {} | {:.3} | {:.0} % | {:.4} | {:.3} | {:.4} | {:.4} | {:.4} | {:.2e} ({:.2e}) | {} |\n",
            r.quality.label(),
            r.ms,
            100.0 * r.spread,
            e.flip_mean,
            e.flip_p99,
            e.rmse,
            e.silhouette_iou,
            e.shadow_iou,
            e.mesh_error,
            e.mesh_bound,
            tags.join(", ")
        );
    }
    s
}

fn plot(path: &Path, rows: &[Row], adapter: &str, (default, original): (Quality, Quality)) -> Result<(), String> {
    use plotters::prelude::*;
    crate::plots::register_font();
    let root = BitMapBackend::new(path, (1000, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (t_min, t_max) = rows
        .iter()
        .fold((f64::MAX, 0f64), |(lo, hi), r| (lo.min(r.ms), hi.max(r.ms)));
    let (e_min, e_max) = rows.iter().fold((f64::MAX, 0f64), |(lo, hi), r| {
        (lo.min(r.error.flip_mean), hi.max(r.error.flip_mean))
    });
    let pad = |lo: f64, hi: f64| {
        let span = (hi - lo).max(hi * 0.05).max(1e-9);
        (lo - 0.05 * span).max(0.0)..hi + 0.08 * span
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("run time against error — {adapter}"), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(pad(t_min, t_max), pad(e_min, e_max))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(format!(
            "ms per frame ({})",
            rows.first().map_or("", |r| source_label(r.source))
        ))
        .y_desc("FLIP mean against the ground truth")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(
            rows.iter()
                .map(|r| Circle::new((r.ms, r.error.flip_mean), 3, BLUE.mix(0.5).filled())),
        )
        .map_err(|e| e.to_string())?
        .label("configuration")
        .legend(|(x, y)| Circle::new((x, y), 3, BLUE.mix(0.5).filled()));
    let mut frontier: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.pareto)
        .map(|r| (r.ms, r.error.flip_mean))
        .collect();
    frontier.sort_by(|a, b| a.0.total_cmp(&b.0));
    chart
        .draw_series(LineSeries::new(frontier.clone(), RED.stroke_width(2)))
        .map_err(|e| e.to_string())?
        .label("Pareto frontier")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    chart
        .draw_series(frontier.iter().map(|&p| Circle::new(p, 4, RED.filled())))
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(
            rows.iter()
                .filter(|r| r.pareto_all && !r.pareto)
                .map(|r| Circle::new((r.ms, r.error.flip_mean), 5, RED.stroke_width(2))),
        )
        .map_err(|e| e.to_string())?
        .label("on the frontier of all metrics (FLIP, silhouette, shadow) only")
        .legend(|(x, y)| Circle::new((x, y), 5, RED.stroke_width(2)));
    let original_name = if original == default {
        "original (40 bands, 8× MSAA, 1024²) = default here".to_string()
    } else {
        format!("original: {}", original.label())
    };
    let marks = [
        (default, format!("default: {}", default.label()), GREEN, (10, -24)),
        (original, original_name, BLACK, (10, 8)),
    ];
    for (q, name, color, offset) in marks {
        if let Some(r) = rows.iter().find(|r| r.quality == q) {
            let p = (r.ms, r.error.flip_mean);
            chart
                .draw_series([EmptyElement::at(p)
                    + Cross::new((0, 0), 8, color.stroke_width(3))
                    + Text::new(name, offset, ("sans-serif", 15))])
                .map_err(|e| e.to_string())?;
        }
    }
    crate::plots::draw_legend(&mut chart, plotters::prelude::SeriesLabelPosition::MiddleRight)?;
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(ms: f64, flip: f64) -> Row {
        Row {
            quality: Quality::ORIGINAL,
            ms,
            spread: 0.0,
            source: TimeSource::GpuTimestamps,
            error: Comparison {
                flip_mean: flip,
                flip_p99: 0.0,
                rmse: 0.0,
                silhouette_iou: 1.0,
                shadow_iou: 1.0,
                mesh_error: 0.0,
                mesh_bound: 0.0,
            },
            pareto: false,
            pareto_all: false,
        }
    }

    #[test]
    fn the_frontier_is_what_nothing_beats_in_both() {
        let mut rows = vec![
            row(1.0, 0.5),
            row(2.0, 0.3),
            row(2.5, 0.4),
            row(3.0, 0.1),
            row(3.0, 0.2),
            row(0.5, 0.9),
        ];
        mark_pareto(&mut rows);
        let marks: Vec<bool> = rows.iter().map(|r| r.pareto).collect();
        assert_eq!(marks, [true, true, false, true, false, true]);
    }

    #[test]
    fn the_all_metrics_frontier_keeps_a_better_shadow() {
        // Same FLIP, the faster row's shadow IoU worse: off the FLIP frontier only.
        let shadow = |ms, iou| {
            let mut r = row(ms, 0.5);
            r.error.shadow_iou = iou;
            r
        };
        let mut rows = vec![shadow(1.0, 0.98), shadow(1.2, 0.99), shadow(1.3, 0.97)];
        mark_pareto(&mut rows);
        let marks: Vec<(bool, bool)> = rows.iter().map(|r| (r.pareto, r.pareto_all)).collect();
        assert_eq!(marks, [(true, true), (false, true), (false, false)]);
    }
}
