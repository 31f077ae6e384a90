//! `game bench perf`: what a frame costs, headless, on this adapter.
//!
//! * The default scene with 4× MSAA and two 2048² shadow maps at 1280 × 720,
//!   1920 × 1080 and 3840 × 2160: GPU time per pass (timestamp queries), CPU
//!   time per frame (update + prepare + encode + submit) and frames per second,
//!   beside the floor — the same targets only cleared and resolved (every pass
//!   forced on, no objects).
//!   Each with spheres as meshes and exact (ray-cast), one row per mode.
//! * Scaling with the number of spheres (1 … `--max-spheres`) at 1920 × 1080,
//!   per mode, in two layouts: the spawner's crowded cloud (with LOD, and the
//!   largest count again without), and the field of [`spawn_field`], every
//!   sphere in view and a few pixels across; and with the sphere's bands
//!   (8 … 256, LOD off so the bands are drawn) at 1280 × 720; all at
//!   320 × 240 with `--quick`.
//! * With `--peer BINARY`, the same scene in another engine
//!   (`../shared/peers/bevy-sphere`), run right after the engine's rows of
//!   each target and cloud size: its frames per second beside the engine's.
//!
//! Writes a Markdown table, a CSV and a log–log plot of time against spheres;
//! the table and the CSV also after each target, sphere count and band
//! count, marked partial, so a run stopped midway keeps what it measured.

use std::path::{Path, PathBuf};

use bevy_ecs::world::World;
use engine::core::components::{Camera, Material, Plane, ShadowSettings, Sphere, SphereMode};
use engine::core::scene::spawn_default_scene;
use engine::core::spawner::SphereSpawner;
use engine::lab::perf::{FrameCost, spawn_field};
use engine::render::context::GpuContext;
use engine::render::data::{CommandSplit, MergeStart};
use engine::render::draw_order::DrawOrder;
use engine::render::gpu_occlusion::HiddenSpheres;
use engine::render::lit_splats::LitRaster;
use engine::render::lod::LodSettings;
use engine::render::occlusion::{OcclusionCulling, OcclusionDevice};
use engine::render::shadow_disks::ShadowRaster;
use engine::render::{RenderSettings, SkipMode};

use crate::cli::{BenchArgs, PerfPart};
use crate::output::{AppError, check_writable, write_atomic};

/// Shadow map side of the targets' scene.
const MAP: u32 = 2048;
/// MSAA of every measurement unless `--msaa` says otherwise: the peer's own
/// setting, so the side-by-side columns compare like with like.
const MSAA: u32 = 4;

/// The default scene with `MAP`² shadow maps, spheres drawn in `mode` and
/// `extra` spawned spheres; `bands` replaces every sphere's bands and turns LOD off.
fn scene(mode: SphereMode, extra: u32, bands: Option<u32>, lod: bool) -> impl Fn(&mut World) {
    move |w: &mut World| {
        spawn_default_scene(w);
        w.insert_resource(mode);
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

/// The field layout ([`spawn_field`]): the default scene's camera and
/// lights, its sphere and plane replaced by `n` spheres all in view.
fn field(mode: SphereMode, n: u32, aspect: f32) -> impl Fn(&mut World) {
    move |w: &mut World| {
        let handles = spawn_default_scene(w);
        w.insert_resource(mode);
        w.resource_mut::<ShadowSettings>().map_size = MAP;
        w.despawn(handles.sphere);
        w.despawn(handles.plane);
        let camera = *w.get::<Camera>(handles.camera).expect("the default scene has a camera");
        spawn_field(w, n, &camera, aspect);
    }
}

/// The floor: the same lights and targets, every pass forced, nothing drawn.
fn floor(w: &mut World) {
    scene(SphereMode::Mesh, 0, None, true)(w);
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

/// One measured point of a series.
#[derive(Clone)]
struct Line {
    /// The series: `cloud mesh`, `cloud exact`, `field mesh`, `field exact`,
    /// `cloud mesh without LOD`, `bands`, `peer cloud` (and, read back by
    /// `--replot` only, [`OCCLUSION_OFF`], [`OCCLUSION_SHADOWS`] and [`OCCLUSION_ALL`]).
    series: String,
    what: String,
    work: f64,
    cost: FrameCost,
}

/// What every measurement of one `bench perf` run shares.
#[derive(Debug, Clone, Copy)]
struct Knobs {
    msaa: u32,
    order: DrawOrder,
    occlusion: OcclusionCulling,
    device: OcclusionDevice,
    hidden: HiddenSpheres,
    shadow_raster: ShadowRaster,
    lit_raster: LitRaster,
    merge_start: MergeStart,
    split: CommandSplit,
}

/// Each encoder's finish of a frame, side by side ("0.120 / 0.310 / 0.050"):
/// one figure with one encoder.
fn finish_each(c: &FrameCost) -> String {
    let parts = c
        .finish_each_ms
        .iter()
        .rposition(|&ms| ms > 0.0)
        .map_or(1, |last| last + 1);
    let each: Vec<String> = c.finish_each_ms[..parts].iter().map(|ms| format!("{ms:.3}")).collect();
    each.join(" / ")
}

/// [`engine::lab::perf::measure`], with its result printed as it comes, so a
/// long run shows its figures (and keeps them in a log) before the table.
fn measured(
    ctx: &GpuContext,
    size: (u32, u32),
    knobs: Knobs,
    frames: u32,
    setup: &dyn Fn(&mut bevy_ecs::world::World),
) -> Result<FrameCost, engine::EngineError> {
    let setup = |w: &mut bevy_ecs::world::World| {
        setup(w);
        w.insert_resource(knobs.order);
        w.insert_resource(knobs.occlusion);
        w.insert_resource(knobs.device);
        w.insert_resource(knobs.hidden);
        w.insert_resource(knobs.shadow_raster);
        w.insert_resource(knobs.lit_raster);
        w.insert_resource(knobs.merge_start);
        w.insert_resource(knobs.split);
    };
    let c = engine::lab::perf::measure(ctx, size, knobs.msaa, frames, &setup)?;
    let passes: Vec<String> = c.gpu_passes.iter().map(|(p, v)| format!("{p} {v:.3}")).collect();
    eprintln!(
        "  → GPU {} ms ({}), CPU {:.3} ms (update {:.3}, finish {:.3} [{}], submit {:.3}, after {:.3}), {:.1} fps, {} triangles, {} hidden spheres left out",
        ms(c.gpu_ms),
        passes.join(", "),
        c.cpu_ms,
        c.update_ms,
        c.finish_ms,
        finish_each(&c),
        c.submit_ms,
        c.after_ms,
        c.fps,
        c.stats.triangles,
        c.hidden
    );
    Ok(c)
}

fn ms(v: Option<f64>) -> String {
    v.map_or("—".into(), |v| format!("{v:.3}"))
}

/// The peer: the same scene in another engine (`../shared/peers/bevy-sphere`),
/// run as `PEER WIDTH HEIGHT FRAMES MAP` with `PEER_N` extra cloud spheres.
struct Peer {
    binary: PathBuf,
    /// `WGPU_BACKEND` for the peer: the user's, else the engine's adapter's
    /// backend, so both run on the same API (its README runs it so; with none
    /// set, every run of it crashed on the H200 machine).
    backend: String,
    /// How long one run may take.
    timeout: std::time::Duration,
}

/// What one run of the peer reported.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PeerRun {
    ms: f64,
    fps: f64,
    /// It waited for its GPU before starting and before stopping its clock
    /// (built with `docs/perf/peer-drain.patch` and run with `PEER_DRAIN=1`,
    /// it says `drained`): its GPU-bound rate. Else the rate its CPU queues
    /// frames at, which can be several times faster.
    drained: bool,
}

impl Peer {
    /// Runs the peer; `None` (and a message) when it fails, prints no timing
    /// or takes longer than the time limit (it is then killed).
    fn run(&self, (width, height): (u32, u32), frames: u32, extra: u32) -> Option<PeerRun> {
        use std::io::Read;
        let spawned = std::process::Command::new(&self.binary)
            .args([width, height, frames, MAP].map(|v| v.to_string()))
            .env("PEER_N", extra.to_string())
            .env("WGPU_BACKEND", &self.backend)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn();
        let mut child = match spawned {
            Ok(c) => c,
            Err(e) => {
                eprintln!("peer {}: {e}", self.binary.display());
                return None;
            }
        };
        // Drain both pipes on threads so a chatty peer cannot block on a full pipe.
        let drain = |pipe: Option<Box<dyn Read + Send>>| {
            std::thread::spawn(move || {
                let mut text = String::new();
                if let Some(mut p) = pipe {
                    let _ = p.read_to_string(&mut text);
                }
                text
            })
        };
        let stdout = drain(child.stdout.take().map(|p| Box::new(p) as Box<dyn Read + Send>));
        let stderr = drain(child.stderr.take().map(|p| Box::new(p) as Box<dyn Read + Send>));
        let deadline = std::time::Instant::now() + self.timeout;
        let status = loop {
            match child.try_wait() {
                Ok(Some(status)) => break Some(status),
                Ok(None) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                Ok(None) | Err(_) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    break None;
                }
            }
        };
        let (text, errors) = (stdout.join().unwrap_or_default(), stderr.join().unwrap_or_default());
        let Some(status) = status else {
            eprintln!(
                "peer stopped after {:.0} s ({extra} extra spheres, {width}×{height})",
                self.timeout.as_secs_f64()
            );
            return None;
        };
        let run = parse_peer(&text);
        if std::env::var("PEER_DRAIN").is_ok_and(|v| v == "1") && run.is_some_and(|r| !r.drained) {
            eprintln!(
                "PEER_DRAIN=1, but the peer did not drain its clock: build it with docs/perf/peer-drain.patch; \
                 its figure (marked *) is the rate it queues frames at"
            );
        }
        match (status.success(), run) {
            // Its frames were timed before it failed (e.g. while shutting down): keep them, and say so.
            (false, Some(r)) => eprintln!(
                "  → peer {:.3} ms / frame, {:.1} fps (then it failed: {status}: {})",
                r.ms,
                r.fps,
                last_line(&errors)
            ),
            (false, None) => eprintln!("peer failed ({status}): {}", errors.trim()),
            (true, Some(r)) => eprintln!("  → peer {:.3} ms / frame, {:.1} fps", r.ms, r.fps),
            (true, None) => eprintln!("peer printed no timing: {}", text.trim()),
        }
        run
    }
}

/// The last non-empty line of a text, or "" (the gist of an error report).
fn last_line(text: &str) -> &str {
    text.lines().rev().map(str::trim).find(|l| !l.is_empty()).unwrap_or("")
}

/// The timing line of the peer: `bevy peer: N frames, X ms/frame, Y fps`,
/// then `, drained` when its clock was drained.
fn parse_peer(text: &str) -> Option<PeerRun> {
    let line = text.lines().find(|l| l.starts_with("bevy peer:"))?;
    let field = |suffix: &str| {
        line.split(',')
            .find_map(|f| f.trim().strip_suffix(suffix))
            .and_then(|v| v.trim().parse::<f64>().ok())
    };
    // The peer rounds its fps to a whole number (0 below 0.5 fps): derive it from the time.
    let ms = field("ms/frame")?;
    let drained = line.split(',').any(|f| f.trim() == "drained");
    (ms > 0.0).then(|| PeerRun {
        ms,
        fps: 1e3 / ms,
        drained,
    })
}

/// The series of a CSV written by [`run`], as plot lines.
fn lines_from_csv(text: &str) -> Result<Vec<Line>, String> {
    let mut lines = Vec::new();
    for (n, row) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = row.split(',').collect();
        if f.len() != 7 {
            return Err(format!("line {}: expected 7 fields, found {}", n + 1, f.len()));
        }
        if !is_scaling(f[0]) {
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
            ..Default::default()
        };
        cost.stats.work.draws = num(5)? as u32;
        cost.stats.work.triangles = num(6)? as u64;
        lines.push(Line {
            series: f[0].to_owned(),
            what: format!("{} spheres", f[1]),
            work: num(1)?,
            cost,
        });
    }
    if lines.is_empty() {
        return Err("no sphere-scaling rows".into());
    }
    Ok(lines)
}

/// Whether a CSV series is one of the plot's (time against spheres). The
/// `--occlusion` series are never written by a run (its rows are `cloud
/// exact` whatever `--occlusion` says): they are for a CSV put together from
/// runs with `--occlusion off` and `shadows` (or, before `all` was the
/// default, `all`) beside the default, renamed, and drawn with `--replot`
/// as one picture.
fn is_scaling(series: &str) -> bool {
    [
        "cloud mesh",
        "cloud exact",
        "field mesh",
        "field exact",
        "peer cloud",
        OCCLUSION_OFF,
        OCCLUSION_SHADOWS,
        OCCLUSION_ALL,
    ]
    .contains(&series)
}

/// The `--replot` series of a `--occlusion off` run's `cloud exact` rows.
const OCCLUSION_OFF: &str = "cloud exact (occlusion off)";
/// The `--replot` series of a `--occlusion shadows` run's `cloud exact` rows.
const OCCLUSION_SHADOWS: &str = "cloud exact (occlusion shadows)";
/// The `--replot` series of a `--occlusion all` run's `cloud exact` rows
/// (from before `all` was the default).
const OCCLUSION_ALL: &str = "cloud exact (occlusion all)";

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

/// A peer run as a plot and CSV line (its wall time stands for both GPU and CPU).
fn peer_line(run: PeerRun, n: u32) -> Line {
    Line {
        series: "peer cloud".into(),
        what: format!("{n} spheres"),
        work: f64::from(n),
        cost: FrameCost {
            cpu_ms: run.ms,
            fps: run.fps,
            ..Default::default()
        },
    }
}

/// The peer's fps and the engine's ratio to it; `*` marks a peer whose
/// clock was not drained ([`PeerRun::drained`]).
fn peer_cells(run: Option<PeerRun>, fps: f64) -> String {
    match run {
        Some(p) => format!("{:.1}{} | {:.2}", p.fps, if p.drained { "" } else { "*" }, fps / p.fps),
        None => "— | —".into(),
    }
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
    let peer = match &args.peer {
        Some(p) if !p.is_file() => {
            return Err(AppError::Usage(format!("--peer {}: no such file", p.display())));
        }
        Some(p) => Some(Peer {
            binary: p.clone(),
            backend: String::new(),
            timeout: std::time::Duration::from_secs_f64(args.peer_timeout),
        }),
        None => None,
    };
    let ctx = GpuContext::new_headless()?;
    let peer = peer.map(|p| Peer {
        backend: std::env::var("WGPU_BACKEND").unwrap_or_else(|_| ctx.info.backend.to_str().to_owned()),
        ..p
    });
    let msaa = args.msaa;
    let peer = match peer {
        Some(_) if msaa != MSAA => {
            eprintln!("the peer renders with {MSAA}× MSAA only: not run beside {msaa}×");
            None
        }
        p => p,
    };
    let frames = args.frames;
    let knobs = Knobs {
        msaa,
        order: args.order.draw_order(),
        occlusion: args.occlusion.culling(),
        device: args.occlusion_on.device(),
        hidden: args.hidden.hidden(),
        shadow_raster: args.shadow_raster.raster(),
        lit_raster: args.lit_raster.raster(),
        merge_start: args.merge_start.start(),
        split: args.encoders.split(),
    };
    let sizes: Vec<(u32, u32)> = if !args.sizes.is_empty() {
        args.sizes.iter().map(|s| (s.0, s.1)).collect()
    } else if args.quick {
        vec![(320, 240)]
    } else {
        vec![(1280, 720), (1920, 1080), (3840, 2160)]
    };
    // Spheres scale at 1920 × 1080 (the 10 000-sphere target's size), bands
    // at 1280 × 720; with `--sizes`, both at the last size given.
    let (sphere_size, band_size) = match sizes.last() {
        Some(&last) if args.quick || !args.sizes.is_empty() => (last, last),
        _ => ((1920, 1080), (1280, 720)),
    };
    let has = |part: PerfPart| args.parts.contains(&part);
    // Each mode once, mesh first, whatever order --modes gives.
    let modes: Vec<SphereMode> = SphereMode::ALL
        .into_iter()
        .filter(|m| args.modes.iter().any(|a| a.mode() == *m))
        .collect();
    // A CPU figure from a shared host says how much of the machine the run had.
    let host = engine::lab::host::StealMeter::start();
    eprintln!("adapter: {}; {frames} timed frames per line", ctx.describe());
    let mut text = format!(
        "Adapter: {}. Default scene, {msaa}× MSAA, two {MAP}² shadow maps (exact spheres' depths {}), the lit pass's exact spheres {}{}{}, instances {}, {}{}, {frames} animated frames after {} of warm-up (and at least {} s).{}\n\n",
        ctx.describe(),
        match knobs.shadow_raster {
            ShadowRaster::Auto => "rasterised in compute where a map has 8 192 or more, on a GPU",
            ShadowRaster::Compute => "rasterised in compute where a map has 256 or more",
            ShadowRaster::Fragment => "as fragments",
        },
        match knobs.lit_raster {
            LitRaster::Auto => "rasterised and shaded in compute from 100 on, on a GPU",
            LitRaster::Compute => "rasterised and shaded in compute",
            LitRaster::Fragment => "as fragments",
        },
        match knobs.merge_start {
            MergeStart::Cover => "",
            MergeStart::Clear => " (each merge after a clear of its target, not over it)",
        },
        match knobs.split {
            CommandSplit::One => "",
            CommandSplit::ByPart => " (the frame's commands in an encoder a part, finished side by side)",
        },
        match knobs.order {
            DrawOrder::AsListed => "in storage order",
            DrawOrder::FrontToBack => "nearest first per pass",
        },
        match knobs.occlusion {
            OcclusionCulling::Off => "every exact sphere drawn",
            OcclusionCulling::ShadowMaps => "hidden exact spheres left out of the shadow maps",
            OcclusionCulling::Everywhere => "hidden exact spheres left out of every pass",
        },
        match (knobs.occlusion, knobs.device) {
            (OcclusionCulling::Off, _) => "",
            (_, OcclusionDevice::Gpu) => match knobs.hidden {
                HiddenSpheres::Packed =>
                    " (tested on the GPU where it has compute shaders, the rest packed into indirect draws)",
                HiddenSpheres::Collapsed => " (tested on the GPU where it has compute shaders, drawn collapsed)",
            },
            (_, OcclusionDevice::Cpu) => " (tested on the CPU)",
        },
        engine::lab::perf::WARM_UP,
        engine::lab::perf::WARM_UP_SECONDS,
        if peer.is_some() {
            " Peer: the same scene in Bevy (`../shared/peers/bevy-sphere`), wall time per frame over `--peer-frames` frames after its 30 of warm-up, run right after the engine's rows; a peer figure marked * is the peer's clock not drained, the rate its CPU queues frames at, not its GPU's (build it with `docs/perf/peer-drain.patch`, run with `PEER_DRAIN=1`)."
        } else {
            ""
        }
    );
    if has(PerfPart::Targets) {
        text += "| target | spheres | GPU ms / frame | shadow | lit | compute | floor (clear + resolve) | ratio to floor | CPU ms / frame | fps | peer fps | fps ÷ peer |\n";
        text += "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
    }
    let mut csv_text = String::from("series,work,gpu_ms,cpu_ms,fps,draws,triangles\n");
    for &(w, h) in sizes.iter().filter(|_| has(PerfPart::Targets)) {
        eprintln!("{w}×{h}");
        let mut f = measured(&ctx, (w, h), knobs, frames, &floor)?;
        // The forced mode also dispatches the compute job each frame; the
        // floor is the clears and the resolve only.
        if let Some(compute) = f.gpu_passes.remove("compute") {
            f.gpu_ms = f.gpu_ms.map(|v| v - compute);
        }
        let mut costs = Vec::new();
        for mode in modes.iter().copied() {
            costs.push((
                mode,
                measured(&ctx, (w, h), knobs, frames, &scene(mode, 0, None, true))?,
            ));
        }
        let peer_run = peer.as_ref().and_then(|p| p.run((w, h), args.peer_frames, 0));
        for (mode, c) in costs {
            let pass = |name: &str| ms(c.gpu_passes.get(name).copied());
            let ratio = match (c.gpu_ms, f.gpu_ms) {
                (Some(a), Some(b)) if b > 0.0 => format!("{:.2}", a / b),
                _ => "—".into(),
            };
            text += &format!(
                "| {w}×{h} | {} | {} | {} | {} | {} | {} | {ratio} | {:.3} | {:.1} | {} |\n",
                mode.label(),
                ms(c.gpu_ms),
                pass("shadow"),
                pass("lit"),
                pass("compute"),
                ms(f.gpu_ms),
                c.cpu_ms,
                c.fps,
                peer_cells(peer_run, c.fps)
            );
            csv_text += &format!(
                "resolution {w}x{h} {},{},{},{:.4},{:.1},{},{}\n",
                mode.label(),
                u64::from(w) * u64::from(h),
                ms(c.gpu_ms),
                c.cpu_ms,
                c.fps,
                c.stats.draws,
                c.stats.triangles
            );
        }
        if let Some(p) = peer_run {
            csv_text += &format!(
                "peer {w}x{h},{},,{:.4},{:.1},,\n",
                u64::from(w) * u64::from(h),
                p.ms,
                p.fps
            );
        }
        save_partial(&md, &csv, SoFar::NONE.report(&text, &csv_text, sphere_size, band_size))?;
    }
    let max = args.max_spheres.max(1);
    let mut counts = Vec::new();
    let mut n = 1u32;
    while n <= max {
        counts.push(n);
        n = if n < max && n * 10 > max { max } else { n * 10 };
    }
    let aspect = sphere_size.0 as f32 / sphere_size.1 as f32;
    let (mut scaling, mut peers) = (Vec::new(), Vec::new());
    for &n in &counts {
        for mode in modes.iter().copied().filter(|_| has(PerfPart::Cloud)) {
            eprintln!("{n} spheres, cloud, {}", mode.label());
            let cost = measured(&ctx, sphere_size, knobs, frames, &scene(mode, n - 1, None, true))?;
            scaling.push(Line {
                series: format!("cloud {}", mode.label()),
                what: format!("{n} spheres"),
                work: f64::from(n),
                cost,
            });
        }
        if let Some(p) = peer.as_ref().filter(|_| has(PerfPart::Cloud)) {
            eprintln!("{n} spheres, cloud, peer");
            peers.push((n, p.run(sphere_size, args.peer_frames, n - 1)));
        }
        for mode in modes.iter().copied().filter(|_| has(PerfPart::Field)) {
            eprintln!("{n} spheres, field, {}", mode.label());
            let cost = measured(&ctx, sphere_size, knobs, frames, &field(mode, n, aspect))?;
            scaling.push(Line {
                series: format!("field {}", mode.label()),
                what: format!("{n} spheres"),
                work: f64::from(n),
                cost,
            });
        }
        let sofar = SoFar {
            scaling: &scaling,
            peers: &peers,
            ..SoFar::NONE
        };
        save_partial(&md, &csv, sofar.report(&text, &csv_text, sphere_size, band_size))?;
    }
    let mut no_lod = None;
    if has(PerfPart::NoLod) {
        eprintln!("{max} spheres, cloud, mesh, LOD off");
        no_lod = Some(Line {
            series: "cloud mesh without LOD".into(),
            what: format!("{max} spheres, LOD off"),
            work: f64::from(max),
            cost: measured(
                &ctx,
                sphere_size,
                knobs,
                frames,
                &scene(SphereMode::Mesh, max - 1, None, false),
            )?,
        });
    }
    let mut bands = Vec::new();
    for b in [8u32, 16, 32, 64, 128, 256]
        .into_iter()
        .filter(|_| has(PerfPart::Bands))
    {
        eprintln!("{b} bands");
        let cost = measured(
            &ctx,
            band_size,
            knobs,
            frames,
            &scene(SphereMode::Mesh, 0, Some(b), false),
        )?;
        bands.push(Line {
            series: "bands".into(),
            what: format!("{b} bands"),
            work: f64::from(b * b),
            cost,
        });
        let sofar = SoFar {
            scaling: &scaling,
            peers: &peers,
            no_lod: no_lod.as_ref(),
            bands: &bands,
        };
        save_partial(&md, &csv, sofar.report(&text, &csv_text, sphere_size, band_size))?;
    }
    let sofar = SoFar {
        scaling: &scaling,
        peers: &peers,
        no_lod: no_lod.as_ref(),
        bands: &bands,
    };
    let (mut text, csv_text) = sofar.report(&text, &csv_text, sphere_size, band_size);
    if let Some(sentence) = host.sentence() {
        text += &format!("\n{sentence}\n");
    }
    let mut plotted = scaling;
    plotted.extend(peers.iter().filter_map(|&(n, r)| r.map(|r| peer_line(r, n))));
    print!("{text}");
    write_atomic(&md, text.as_bytes())?;
    write_atomic(&csv, csv_text.as_bytes())?;
    if plotted.is_empty() {
        eprintln!(
            "wrote {} and {} (no sphere scaling to plot)",
            md.display(),
            csv.display()
        );
        return Ok(());
    }
    plot(&png, &plotted, &ctx.describe()).map_err(|e| AppError::Runtime(format!("plot {}: {e}", png.display())))?;
    eprintln!("wrote {}, {} and {}", md.display(), csv.display(), png.display());
    Ok(())
}

/// Writes the report so far, marked as partial: a run stopped midway (by a
/// time limit, or a machine taken back) keeps what it measured. The last
/// write, when the run ends, replaces it whole.
fn save_partial(md: &Path, csv: &Path, (text, csv_text): (String, String)) -> Result<(), AppError> {
    write_atomic(md, format!("{text}\n{PARTIAL}\n").as_bytes())?;
    write_atomic(csv, csv_text.as_bytes())
}

/// The line that marks a report written before its run ended.
const PARTIAL: &str = "*Partial: written before the run ended; what follows it was not measured.*";

/// What the sphere and band parts have measured so far.
struct SoFar<'a> {
    scaling: &'a [Line],
    peers: &'a [(u32, Option<PeerRun>)],
    no_lod: Option<&'a Line>,
    bands: &'a [Line],
}

impl SoFar<'_> {
    /// Nothing yet.
    const NONE: SoFar<'static> = SoFar {
        scaling: &[],
        peers: &[],
        no_lod: None,
        bands: &[],
    };

    /// The whole report: the targets' Markdown and CSV (`targets`,
    /// `targets_csv`) followed by the tables and rows of what is here.
    fn report(
        &self,
        targets: &str,
        targets_csv: &str,
        sphere_size: (u32, u32),
        band_size: (u32, u32),
    ) -> (String, String) {
        let (mut text, mut csv_text) = (targets.to_owned(), targets_csv.to_owned());
        let (peers, bands) = (self.peers, self.bands);
        let peer_of = |n: f64| peers.iter().find(|(k, _)| f64::from(*k) == n).and_then(|(_, r)| *r);
        let mut rows = self.scaling.to_vec();
        rows.extend(self.no_lod.cloned());
        if !rows.is_empty() {
            text += &format!(
                "\n| spheres ({}×{}; LOD {} px) | layout | mode | draws | triangles | GPU ms / frame | CPU ms / frame | fps | peer fps | fps ÷ peer |\n| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
                sphere_size.0,
                sphere_size.1,
                LodSettings::default().max_error_px
            );
        }
        for l in &rows {
            let (layout, mode) = l.series.split_once(' ').unwrap_or((&l.series, ""));
            let peer_run = if layout == "cloud" { peer_of(l.work) } else { None };
            text += &format!(
                "| {} | {layout} | {mode} | {} | {} | {} | {:.3} | {:.1} | {} |\n",
                l.what,
                l.cost.stats.draws,
                l.cost.stats.triangles,
                ms(l.cost.gpu_ms),
                l.cost.cpu_ms,
                l.cost.fps,
                peer_cells(peer_run, l.cost.fps)
            );
        }
        if !bands.is_empty() {
            text += &format!(
                "\n| one sphere's bands, LOD off ({}×{}) | draws | triangles | GPU ms / frame | CPU ms / frame | fps |\n| --- | ---: | ---: | ---: | ---: | ---: |\n",
                band_size.0, band_size.1
            );
        }
        for l in bands {
            text += &format!(
                "| {} | {} | {} | {} | {:.3} | {:.1} |\n",
                l.what,
                l.cost.stats.draws,
                l.cost.stats.triangles,
                ms(l.cost.gpu_ms),
                l.cost.cpu_ms,
                l.cost.fps
            );
        }
        let peer_lines: Vec<Line> = peers.iter().filter_map(|&(n, r)| r.map(|r| peer_line(r, n))).collect();
        for l in rows.iter().chain(bands).chain(&peer_lines) {
            csv_text += &format!(
                "{},{},{},{:.4},{:.1},{},{}\n",
                l.series,
                l.work,
                ms(l.cost.gpu_ms),
                l.cost.cpu_ms,
                l.cost.fps,
                l.cost.stats.draws,
                l.cost.stats.triangles
            );
        }
        (text, csv_text)
    }
}

/// Log–log plot of milliseconds per frame against spheres: GPU (solid) and
/// CPU (dashed) per series (layout and mode), and the peer's wall time.
fn plot(path: &Path, lines: &[Line], adapter: &str) -> Result<(), String> {
    use plotters::prelude::*;
    crate::plots::register_font();
    let root = BitMapBackend::new(path, (1000, 650)).into_drawing_area();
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
    let colours = [
        ("cloud mesh", RGBColor(31, 119, 180)),
        ("cloud exact", RGBColor(214, 39, 40)),
        ("field mesh", RGBColor(44, 160, 44)),
        ("field exact", RGBColor(255, 127, 14)),
        ("peer cloud", RGBColor(80, 80, 80)),
        (OCCLUSION_OFF, RGBColor(148, 103, 189)),
        (OCCLUSION_ALL, RGBColor(23, 190, 207)),
        (OCCLUSION_SHADOWS, RGBColor(188, 189, 34)),
    ];
    for (series, colour) in colours {
        let of: Vec<&Line> = lines.iter().filter(|l| l.series == series).collect();
        if of.is_empty() {
            continue;
        }
        let gpu: Vec<(f64, f64)> = of.iter().filter_map(|l| l.cost.gpu_ms.map(|v| (l.work, v))).collect();
        let cpu: Vec<(f64, f64)> = of.iter().map(|l| (l.work, l.cost.cpu_ms)).collect();
        let peer = series == "peer cloud";
        for (name, points, dashed) in [
            (format!("{series}: GPU"), gpu, false),
            (
                if peer {
                    format!("{series}: wall time")
                } else {
                    format!("{series}: CPU")
                },
                cpu,
                !peer,
            ),
        ] {
            if points.is_empty() {
                continue;
            }
            let style = colour.stroke_width(if dashed { 1 } else { 2 });
            chart
                .draw_series(LineSeries::new(points.clone(), style))
                .map_err(|e| e.to_string())?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            chart
                .draw_series(points.iter().map(|&p| {
                    if dashed {
                        Circle::new(p, 3, colour.stroke_width(1))
                    } else {
                        Circle::new(p, 4, colour.filled())
                    }
                }))
                .map_err(|e| e.to_string())?;
        }
    }
    crate::plots::draw_legend(&mut chart, plotters::prelude::SeriesLabelPosition::UpperLeft)?;
    root.present().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::{PeerRun, parse_peer, peer_cells};

    #[test]
    fn the_peers_line_says_whether_its_clock_was_drained_and_the_table_marks_it_when_not() {
        let drained = parse_peer("x\nbevy peer: 400 frames, 12.500 ms/frame, 80 fps, drained\n").expect("a timing");
        assert_eq!(
            drained,
            PeerRun {
                ms: 12.5,
                fps: 80.0,
                drained: true
            }
        );
        let as_given = parse_peer("bevy peer: 400 frames, 8.000 ms/frame, 125 fps").expect("a timing");
        assert!(!as_given.drained && as_given.ms == 8.0, "{as_given:?}");
        assert_eq!(parse_peer("no timing here"), None);
        assert_eq!(peer_cells(Some(drained), 160.0), "80.0 | 2.00");
        assert_eq!(peer_cells(Some(as_given), 250.0), "125.0* | 2.00");
        assert_eq!(peer_cells(None, 250.0), "— | —");
    }
}
