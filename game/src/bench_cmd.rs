//! `game bench skip`: the benefit of skipping unneeded work, measured. Each
//! scene variant runs twice on the same device in one process — with
//! skipping on ([`SkipMode::WhenUnneeded`]) and with everything every frame
//! ([`SkipMode::Never`], the original's way: every pass, upload and dispatch,
//! and a CPU wait) — and the table gives the frame times side by side.
//!
//! A frame's time is wall time per frame over the timed frames, ending with a
//! wait for the GPU to finish them all, so it counts GPU work too.

use std::time::Instant;

use engine::core::components::*;
use engine::core::motion::{Spin, Wander};
use engine::core::scene::{DefaultScene, spawn_default_scene};
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::context::GpuContext;
use engine::render::{RenderSettings, SkipMode};
use glam::Vec3;

use crate::cli::{BenchArgs, BenchKind};
use crate::output::{AppError, check_writable, write_atomic};

/// A scene variant: a name, whether time advances, and how it differs from the default.
struct Variant {
    name: &'static str,
    animated: bool,
    setup: fn(&mut HeadlessRenderer, &DefaultScene),
}

const VARIANTS: &[Variant] = &[
    Variant {
        name: "default scene, animated",
        animated: true,
        setup: |_, _| {},
    },
    Variant {
        name: "default scene, paused",
        animated: false,
        setup: |_, _| {},
    },
    Variant {
        name: "no light casts a shadow",
        animated: true,
        setup: |r, s| {
            for l in s.lights {
                if let Some(mut light) = r.world().get_mut::<PointLight>(l) {
                    light.casts_shadow = false;
                }
            }
        },
    },
    Variant {
        name: "ripple amplitude 0",
        animated: true,
        setup: |r, _| r.world().resource_mut::<Ripple>().amplitude = 0.0,
    },
    Variant {
        name: "still objects, ripple moving",
        animated: true,
        setup: |r, s| {
            r.world().entity_mut(s.sphere).remove::<(Wander, Spin)>();
        },
    },
    Variant {
        name: "sphere wandering off-screen",
        animated: true,
        setup: |r, s| {
            if let Some(mut w) = r.world().get_mut::<Wander>(s.sphere) {
                w.origin = Vec3::new(0.0, 0.0, -300.0);
            }
        },
    },
    Variant {
        name: "64 extra spheres, half off-screen",
        animated: true,
        setup: |r, _| {
            for i in 0..64 {
                let x = (i % 8) as f32 * 1.5 - 5.0;
                let z = if i < 32 {
                    (i / 8) as f32 * 1.5 - 2.0
                } else {
                    -200.0 - i as f32
                };
                r.world().spawn((
                    Sphere {
                        radius: 0.4,
                        lat_bands: 24,
                        lon_bands: 24,
                    },
                    Material::default(),
                    Transform::from_translation(Vec3::new(x, -5.0, z)),
                    GlobalTransform::default(),
                    ShadowCaster,
                ));
            }
        },
    },
];

/// Milliseconds per frame for `variant` in `mode`.
fn measure(ctx: &GpuContext, args: &BenchArgs, variant: &Variant, mode: SkipMode) -> Result<f64, AppError> {
    let options = HeadlessOptions {
        width: args.width,
        height: args.height,
        ..HeadlessOptions::default()
    };
    let (mut r, scene) = {
        let mut r = HeadlessRenderer::with_context(ctx.clone(), options)?;
        let scene = spawn_default_scene(r.world());
        (r, scene)
    };
    (variant.setup)(&mut r, &scene);
    r.world().resource_mut::<RenderSettings>().skip = mode;
    let step = 1.0 / 60.0;
    let time_of = |k: u32| {
        if variant.animated {
            1.0 + f64::from(k) * step
        } else {
            1.0
        }
    };
    let wait = |r: &HeadlessRenderer| {
        let _ = r.context().device.poll(wgpu::PollType::wait_indefinitely());
    };
    for k in 0..10 {
        r.set_time(time_of(k))?;
        r.render()?;
    }
    wait(&r);
    let start = Instant::now();
    for k in 10..10 + args.frames {
        r.set_time(time_of(k))?;
        r.render()?;
    }
    wait(&r);
    Ok(start.elapsed().as_secs_f64() * 1e3 / f64::from(args.frames))
}

/// Runs the chosen benchmark.
pub fn run(args: &BenchArgs) -> Result<(), AppError> {
    match args.kind {
        BenchKind::Skip => run_skip(args),
        BenchKind::Soak => run_soak(args),
        BenchKind::Accuracy => crate::accuracy_cmd::run(args),
        BenchKind::Perf => crate::perf_cmd::run(args),
        BenchKind::Budget => crate::budget_cmd::run(args),
    }
}

/// The soak: memory and live GPU objects per 400-frame cycle.
fn run_soak(args: &BenchArgs) -> Result<(), AppError> {
    if let Some(out) = &args.out {
        check_writable(out)?;
    }
    let ctx = GpuContext::new_headless()?;
    let cycles = u64::from(args.frames).div_ceil(engine::lab::soak::CYCLE).max(2);
    let warmup = (cycles / 10).max(1) as usize;
    eprintln!(
        "adapter: {}; {cycles} cycles of {} frames, {warmup} of warm-up",
        ctx.describe(),
        engine::lab::soak::CYCLE
    );
    let start = Instant::now();
    let report = engine::lab::soak::run(&ctx, cycles, warmup, |s| {
        if s.frame % (engine::lab::soak::CYCLE * (cycles / 20).max(1)) == 0 {
            eprintln!(
                "frame {:>8}: rss {:>7.1} MiB, {} buffers, {} KiB of textures",
                s.frame,
                s.rss_bytes as f64 / 1048576.0,
                s.buffers,
                s.texture_bytes / 1024
            );
        }
    })?;
    let mut table = format!(
        "Adapter: {}; {} frames in {:.0} s; warm-up {} cycles.\n\n| frame | resident memory (MiB) | live buffers | buffer memory (KiB) | texture memory (KiB) |\n| ---: | ---: | ---: | ---: | ---: |\n",
        ctx.describe(),
        report.samples.last().map_or(0, |s| s.frame),
        start.elapsed().as_secs_f64(),
        report.warmup_cycles
    );
    let step = (report.samples.len() / 10).max(1);
    for (i, s) in report.samples.iter().enumerate() {
        if i % step == 0 || i + 1 == report.samples.len() || i == report.warmup_cycles {
            table.push_str(&format!(
                "| {} | {:.1} | {} | {:.0} | {:.0} |\n",
                s.frame,
                s.rss_bytes as f64 / 1048576.0,
                s.buffers,
                s.buffer_bytes as f64 / 1024.0,
                s.texture_bytes as f64 / 1024.0
            ));
        }
    }
    table.push_str(&format!(
        "\nGrowth after warm-up: {:.2} % of resident memory; live GPU objects constant: {}.\n",
        report.rss_growth_percent(),
        report.gpu_objects_constant(ctx.info.backend != wgpu::Backend::Vulkan)
    ));
    print!("{table}");
    if let Some(out) = &args.out {
        write_atomic(out, table.as_bytes())?;
    }
    Ok(())
}

/// Runs every variant in both modes and prints the table.
fn run_skip(args: &BenchArgs) -> Result<(), AppError> {
    if let Some(out) = &args.out {
        check_writable(out)?;
    }
    let ctx = GpuContext::new_headless()?;
    let adapter = ctx.describe();
    eprintln!("adapter: {adapter}");
    let mut table = format!(
        "Adapter: {adapter}; {}×{}, 4× MSAA; {} timed frames per row after 10 warm-up frames.\n\n\
         | scene variant | skipping on (ms/frame) | everything every frame (ms/frame) | ratio |\n| --- | ---: | ---: | ---: |\n",
        args.width, args.height, args.frames
    );
    for (i, variant) in VARIANTS.iter().enumerate() {
        eprintln!("[{}/{}] {}", i + 1, VARIANTS.len(), variant.name);
        let skip = measure(&ctx, args, variant, SkipMode::WhenUnneeded)?;
        let forced = measure(&ctx, args, variant, SkipMode::Never)?;
        table.push_str(&format!(
            "| {} | {skip:.3} | {forced:.3} | {:.1}× |\n",
            variant.name,
            forced / skip
        ));
    }
    print!("{table}");
    if let Some(out) = &args.out {
        write_atomic(out, table.as_bytes())?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}
