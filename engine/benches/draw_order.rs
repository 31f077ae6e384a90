//! Ordering exact spheres nearest first ([`order_runs_in_parts`], what the
//! batches step runs): the spawner's first 100 000 spheres where the
//! wander puts them at t = 1 s, in a shuffled order as a frame finds them,
//! keyed along a light's direction. One batch in one part (one thread) and
//! in the parts [`order_runs`] cuts it into on this machine's pool; then
//! three batches of them at once, as a frame's lit pass and two shadow
//! layers, in one part each and in parts: `cargo bench -p engine --bench
//! draw_order`.

#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use engine::core::spawner::spawned_sphere;
use engine::render::draw_order::{OrderScratch, PART, Run, order_runs_in_parts};
use glam::Vec3;

fn draw_order(c: &mut Criterion) {
    let n = 100_000u32;
    let bounds: Vec<(Vec3, f32)> = (0..n)
        .map(|i| {
            let (sphere, _, wander, _) = spawned_sphere(i);
            (wander.position_at(1.0).as_vec3(), sphere.radius)
        })
        .collect();
    // A fixed shuffle (multiplication by an odd constant is a bijection
    // modulo a power of two; the slots past n are dropped).
    let shuffled: Vec<u32> = (0..131_072u32)
        .map(|i| i.wrapping_mul(2_654_435_761) % 131_072)
        .filter(|&s| s < n)
        .collect();
    let keys_along = |d: Vec3| -> Vec<f32> {
        let d = d.normalize();
        bounds.iter().map(|(c, r)| d.dot(*c) - r).collect()
    };
    let passes = [
        keys_along(Vec3::new(0.4, -0.8, 0.45)),
        keys_along(Vec3::new(-0.6, -0.7, 0.2)),
        keys_along(Vec3::new(0.1, -0.2, -1.0)),
    ];
    let threads = engine::fork_join::global().threads();
    let parts = (n as usize / PART).clamp(1, threads);
    let mut group = c.benchmark_group("draw_order");
    group.sample_size(30);
    for (batches, p) in [(1, 1), (1, parts), (3, 1), (3, parts)] {
        let mut scratch = OrderScratch::default();
        let mut slots: Vec<Vec<u32>> = vec![shuffled.clone(); batches];
        let id = BenchmarkId::new(format!("{batches} x 100000, parts"), p);
        group.bench_function(id, |b| {
            b.iter(|| {
                let runs = slots
                    .iter_mut()
                    .zip(&passes)
                    .map(|(s, keys)| {
                        s.copy_from_slice(&shuffled);
                        Run { slots: s, keys }
                    })
                    .collect();
                order_runs_in_parts(runs, &mut scratch, |_| p);
            });
        });
    }
    group.finish();
    eprintln!("draw_order: a pool of {threads} threads");
}

criterion_group!(benches, draw_order);
criterion_main!(benches);
