//! What clearing and resolving the lit pass's multisampled targets costs on
//! this adapter, one knob at a time — the floor of every frame, which at 4K
//! on the H100 and H200 is most of the default scene's GPU time.
//!
//! Each variant makes its own device (the engine's features, or every
//! feature the adapter has, as Bevy requests), its own targets, and records
//! `--frames` passes that clear (and resolve) and draw nothing. It reports
//! the pass's GPU time from timestamp queries (median) and the wall time per
//! frame of the same passes submitted back to back and waited for, so a
//! timestamp artefact would show as a gap between the two. Where every
//! feature is faster than the engine's few by more than a tenth, each extra
//! feature is then tried alone to find the one that matters.
//!
//! `cargo bench -p engine --bench clears -- [WIDTHxHEIGHT] [FRAMES]`
//! (default 3840x2160, 40).

#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::time::Instant;

use wgpu::{Features, TextureFormat as F, TextureUsages as U};

/// The engine's optional features (`render::context`), where the adapter has them.
const ENGINE_FEATURES: Features = Features::TIMESTAMP_QUERY
    .union(Features::TEXTURE_ADAPTER_SPECIFIC_FORMAT_FEATURES)
    .union(Features::SHADER_EARLY_DEPTH_TEST);

/// Which features a variant's device asks for.
#[derive(Clone, Copy)]
enum Asked {
    Engine,
    /// Every adapter feature but mappable primary buffers, as Bevy asks
    /// (Bevy also turns on wgpu's experimental features, which take
    /// `unsafe`; they are left out here).
    All,
    /// The engine's and this one.
    EnginePlus(Features),
}

/// One way of clearing the targets.
#[derive(Clone, Copy)]
struct Variant {
    name: &'static str,
    asked: Asked,
    /// `MemoryHints::MemoryUsage` instead of `Performance`.
    memory_usage: bool,
    samples: u32,
    /// The multisampled colour target (resolved into the output when samples > 1).
    colour: bool,
    resolve: bool,
    depth: Option<F>,
    colour_usage: U,
    clear: wgpu::Color,
    /// Timestamp queries around the pass (off: the wall time alone).
    timed: bool,
    /// `StoreOp::Store` on the multisampled attachments, as Bevy's main pass
    /// has them (the engine discards them once resolved).
    stored: bool,
    /// The depth the target is cleared to (the engine's 1; Bevy's reversed
    /// depth clears to 0).
    depth_clear: f32,
}

const BASE: Variant = Variant {
    name: "engine: colour + depth cleared, resolved",
    asked: Asked::Engine,
    memory_usage: false,
    samples: 4,
    colour: true,
    resolve: true,
    depth: Some(F::Depth32Float),
    colour_usage: U::RENDER_ATTACHMENT,
    clear: wgpu::Color::BLACK,
    timed: true,
    stored: false,
    depth_clear: 1.0,
};

fn variants() -> Vec<Variant> {
    vec![
        BASE,
        Variant {
            name: "every adapter feature: colour + depth, resolved",
            asked: Asked::All,
            ..BASE
        },
        Variant {
            name: "engine, no timestamp queries",
            timed: false,
            ..BASE
        },
        Variant {
            name: "depth only (Depth32Float)",
            colour: false,
            resolve: false,
            ..BASE
        },
        Variant {
            name: "every adapter feature: depth only",
            asked: Asked::All,
            colour: false,
            resolve: false,
            ..BASE
        },
        Variant {
            name: "colour only, resolved",
            depth: None,
            ..BASE
        },
        Variant {
            name: "colour only, not resolved",
            depth: None,
            resolve: false,
            ..BASE
        },
        Variant {
            name: "colour + depth stored, not discarded (as Bevy), resolved",
            stored: true,
            ..BASE
        },
        Variant {
            name: "depth only, stored",
            colour: false,
            resolve: false,
            stored: true,
            ..BASE
        },
        Variant {
            name: "depth cleared to 0 (reversed, as Bevy), colour, resolved",
            depth_clear: 0.0,
            ..BASE
        },
        Variant {
            name: "colour cleared to grey, depth, resolved",
            clear: wgpu::Color {
                r: 0.2,
                g: 0.3,
                b: 0.4,
                a: 1.0,
            },
            ..BASE
        },
        Variant {
            name: "colour also TEXTURE_BINDING, depth, resolved",
            colour_usage: U::RENDER_ATTACHMENT | U::TEXTURE_BINDING,
            ..BASE
        },
        Variant {
            name: "depth Depth24Plus only",
            colour: false,
            resolve: false,
            depth: Some(F::Depth24Plus),
            ..BASE
        },
        Variant {
            name: "depth Depth24PlusStencil8 only",
            colour: false,
            resolve: false,
            depth: Some(F::Depth24PlusStencil8),
            ..BASE
        },
        Variant {
            name: "memory hint MemoryUsage: colour + depth, resolved",
            memory_usage: true,
            ..BASE
        },
        Variant {
            name: "1× colour + depth (no MSAA)",
            samples: 1,
            resolve: false,
            ..BASE
        },
    ]
}

/// GPU ms of the pass (median of the timed frames) and wall ms per frame.
struct Cost {
    gpu_ms: Option<f64>,
    wall_ms: f64,
}

fn device(adapter: &wgpu::Adapter, v: &Variant) -> Option<(wgpu::Device, wgpu::Queue)> {
    let have = adapter.features();
    let features = match v.asked {
        Asked::Engine => have & ENGINE_FEATURES,
        Asked::All => have - Features::MAPPABLE_PRIMARY_BUFFERS - Features::all_experimental_mask(),
        Asked::EnginePlus(f) => have & (ENGINE_FEATURES | f),
    };
    let asked = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("clears"),
        required_features: features,
        required_limits: adapter.limits(),
        memory_hints: if v.memory_usage {
            wgpu::MemoryHints::MemoryUsage
        } else {
            wgpu::MemoryHints::Performance
        },
        ..Default::default()
    }));
    match asked {
        Ok(d) => Some(d),
        Err(e) => {
            eprintln!("  {}: no device ({e})", v.name);
            None
        }
    }
}

fn texture(device: &wgpu::Device, size: (u32, u32), samples: u32, format: F, usage: U) -> wgpu::TextureView {
    engine::render::lit::attachment(device, "clears target", size, samples, format, usage)
}

fn measure(adapter: &wgpu::Adapter, v: &Variant, size: (u32, u32), frames: u32) -> Option<Cost> {
    let (device, queue) = device(adapter, v)?;
    let out = F::Rgba8UnormSrgb;
    let output = texture(&device, size, 1, out, U::RENDER_ATTACHMENT | U::COPY_SRC);
    let msaa = (v.colour && v.samples > 1).then(|| texture(&device, size, v.samples, out, v.colour_usage));
    let depth = v
        .depth
        .map(|f| texture(&device, size, v.samples, f, U::RENDER_ATTACHMENT));
    let timed = v.timed && device.features().contains(Features::TIMESTAMP_QUERY);
    let count = 2 * frames;
    let set = timed.then(|| {
        device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("clears"),
            ty: wgpu::QueryType::Timestamp,
            count,
        })
    });
    let bytes = u64::from(count) * 8;
    let resolve = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("clears resolve"),
        size: bytes,
        usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let read = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("clears read"),
        size: bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let pass = |frame: Option<u32>| {
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
        let (view, resolve_target) = match (&msaa, v.colour) {
            (Some(m), _) => (Some(m), v.resolve.then_some(&output)),
            (None, true) => (Some(&output), None),
            (None, false) => (None, None),
        };
        let colour = view.map(|view| wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(v.clear),
                store: if !v.stored && (resolve_target.is_some() || v.samples > 1) {
                    wgpu::StoreOp::Discard
                } else {
                    wgpu::StoreOp::Store
                },
            },
        });
        let stencil = v.depth.is_some_and(|f| f.has_stencil_aspect());
        drop(
            encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("clears pass"),
                color_attachments: &[colour],
                depth_stencil_attachment: depth.as_ref().map(|view| wgpu::RenderPassDepthStencilAttachment {
                    view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(v.depth_clear),
                        store: if v.stored {
                            wgpu::StoreOp::Store
                        } else {
                            wgpu::StoreOp::Discard
                        },
                    }),
                    stencil_ops: stencil.then_some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0),
                        store: wgpu::StoreOp::Discard,
                    }),
                }),
                timestamp_writes: set
                    .as_ref()
                    .zip(frame)
                    .map(|(query_set, i)| wgpu::RenderPassTimestampWrites {
                        query_set,
                        beginning_of_pass_write_index: Some(2 * i),
                        end_of_pass_write_index: Some(2 * i + 1),
                    }),
                occlusion_query_set: None,
                multiview_mask: None,
            }),
        );
        queue.submit([encoder.finish()]);
    };
    let wait = || {
        let _ = device.poll(wgpu::PollType::wait_indefinitely());
    };
    // Warm-up: first use, lazy initialisation, clocks.
    for _ in 0..5 {
        pass(None);
    }
    wait();
    let start = Instant::now();
    for i in 0..frames {
        pass(Some(i));
    }
    wait();
    let wall_ms = start.elapsed().as_secs_f64() * 1e3 / f64::from(frames);
    let gpu_ms = set.as_ref().map(|set| {
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
        encoder.resolve_query_set(set, 0..count, &resolve, 0);
        encoder.copy_buffer_to_buffer(&resolve, 0, &read, 0, bytes);
        queue.submit([encoder.finish()]);
        read.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        wait();
        let view = read.get_mapped_range(..).expect("the timestamps are mapped");
        let ticks: Vec<u64> = bytemuck::cast_slice(&view).to_vec();
        drop(view);
        let period = f64::from(queue.get_timestamp_period());
        let mut ms: Vec<f64> = ticks
            .chunks(2)
            .map(|p| p[1].saturating_sub(p[0]) as f64 * period * 1e-6)
            .collect();
        ms.sort_by(f64::total_cmp);
        ms[ms.len() / 2]
    });
    Some(Cost { gpu_ms, wall_ms })
}

fn line(name: &str, c: &Cost) -> String {
    let gpu = c.gpu_ms.map_or("—".into(), |g| format!("{g:.3}"));
    format!("| {name} | {gpu} | {:.3} |", c.wall_ms)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let size = args
        .first()
        .and_then(|s| s.split_once('x'))
        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
        .unwrap_or((3840, 2160));
    let frames: u32 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(40).max(1);
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
    let instance = wgpu::Instance::new(desc);
    let adapter =
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).expect("no adapter");
    let info = adapter.get_info();
    println!(
        "clears at {}×{}, {frames} frames, on {} ({:?}, {} {})\n",
        size.0, size.1, info.name, info.backend, info.driver, info.driver_info
    );
    println!("| pass | GPU ms (timestamps, median) | wall ms / frame |\n| --- | ---: | ---: |");
    let mut base = None;
    let mut all = None;
    for v in variants() {
        if let Some(c) = measure(&adapter, &v, size, frames) {
            println!("{}", line(v.name, &c));
            match v.asked {
                Asked::Engine if v.name == BASE.name => base = Some(c.wall_ms),
                Asked::All if v.colour => all = Some(c.wall_ms),
                _ => {}
            }
        }
    }
    let (Some(base), Some(all)) = (base, all) else {
        return;
    };
    if all > 0.9 * base {
        println!("\nEvery adapter feature is within a tenth of the engine's few: no feature to look for.");
        return;
    }
    println!("\nEvery adapter feature is faster; each extra feature alone, colour + depth, resolved:\n");
    println!("| feature added | GPU ms | wall ms / frame |\n| --- | ---: | ---: |");
    let extra =
        adapter.features() - ENGINE_FEATURES - Features::MAPPABLE_PRIMARY_BUFFERS - Features::all_experimental_mask();
    for f in extra.iter() {
        let v = Variant {
            asked: Asked::EnginePlus(f),
            ..BASE
        };
        if let Some(c) = measure(&adapter, &v, size, frames) {
            println!("{}", line(&format!("{f:?}"), &c));
        }
    }
}
