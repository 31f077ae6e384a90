//! Where the objects step's bytes go: 100 000 objects written into wgpu's
//! staging memory (`write_buffer_with`, what `render::objects` does each
//! frame when everything moves) against the same bytes written into host
//! memory, on the engine's pool and on one thread, at 64 bytes an object
//! (`GpuObject`) and at 32: `cargo bench -p engine --bench staging`.
//!
//! Only the writes are timed; each write's submit and the wait for the GPU
//! come after, outside the time, so the staging memory is recycled as in a
//! frame. Where the staging memory is the GPU's own, mapped over the bus
//! (a discrete card's host-visible device memory, which wgpu's allocator
//! prefers for uploads), the writes cross the bus and stop scaling with
//! threads; in host memory they run at the caches' speed.

#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use engine::render::context::GpuContext;
use engine::render::parallel::CHUNK;
use engine::render::upload;

/// Objects a frame: `bench perf`'s 100 000 spheres.
const N: usize = 100_000;

/// Fills `bytes` (`CHUNK` objects of `STRIDE` bytes each, or fewer) with
/// objects `first..`: each object's floats made from its index, as the
/// objects step computes each from its sphere.
fn fill<const STRIDE: usize>(mut bytes: wgpu::WriteOnly<'_, [u8]>, first: usize, count: usize) {
    for i in first..first + count {
        let (mut one, rest) = bytes.split_at(STRIDE);
        let mut object = [0f32; 16];
        for (k, v) in object.iter_mut().enumerate().take(STRIDE / 4) {
            *v = (i * 16 + k) as f32;
        }
        one.copy_from_slice(&bytemuck::cast_slice(&object)[..STRIDE]);
        bytes = rest;
    }
}

/// Writes `N` objects of `STRIDE` bytes into `bytes`, in chunks of `CHUNK`
/// on the engine's pool, or all on this thread.
fn write_all<const STRIDE: usize, const BYTES: usize>(bytes: wgpu::WriteOnly<'_, [u8]>, parallel: bool) {
    if !parallel {
        fill::<STRIDE>(bytes, 0, N);
        return;
    }
    let (whole, rest) = bytes.into_chunks::<BYTES>();
    let tail = whole.len() * CHUNK;
    let pieces: Vec<_> = whole.into_iter().enumerate().collect();
    engine::fork_join::global().map_beside(
        pieces,
        |(k, piece)| fill::<STRIDE>(piece.into(), k * CHUNK, CHUNK),
        || fill::<STRIDE>(rest, tail, N - tail),
    );
}

fn staging(c: &mut Criterion) {
    let ctx = GpuContext::new_headless().unwrap();
    eprintln!(
        "staging: {}; {} threads",
        ctx.describe(),
        engine::fork_join::thread_count()
    );
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("objects"),
        size: (N * 64) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut host = vec![0u8; N * 64];
    let mut group = c.benchmark_group("staging");
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(2));
    for parallel in [true, false] {
        let on = if parallel { "pool" } else { "one thread" };
        for stride in [64usize, 32] {
            group.bench_function(format!("staging, {stride} B an object, {on}"), |b| {
                b.iter_custom(|iters| {
                    let mut spent = Duration::ZERO;
                    for _ in 0..iters {
                        let t0 = Instant::now();
                        upload::write_with::<[u8; 1]>(&ctx, &buffer, 0, (N * stride) as u64, |bytes| {
                            let bytes = bytes.unwrap();
                            if stride == 64 {
                                write_all::<64, { CHUNK * 64 }>(bytes, parallel);
                            } else {
                                write_all::<32, { CHUNK * 32 }>(bytes, parallel);
                            }
                        });
                        spent += t0.elapsed();
                        ctx.queue.submit([]);
                        ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
                    }
                    spent
                })
            });
            group.bench_function(format!("host memory, {stride} B an object, {on}"), |b| {
                b.iter(|| {
                    let bytes = wgpu::WriteOnly::from(&mut host[..N * stride]);
                    if stride == 64 {
                        write_all::<64, { CHUNK * 64 }>(bytes, parallel);
                    } else {
                        write_all::<32, { CHUNK * 32 }>(bytes, parallel);
                    }
                    black_box(&host);
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, staging);
criterion_main!(benches);
