//! The motion kernels alone, without the ECS: `Wander::position_at`, the
//! same sums from `WanderLanes` (what the wander system runs) and
//! `Spin::rotation_at` over the spawner's first 100 000 spheres, one thread,
//! in nanoseconds per sphere: `cargo bench -p engine --bench motion`.

#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use engine::core::motion::{Spin, Wander};
use engine::core::spawner::spawned_sphere;
use engine::core::wander_lanes::WanderLanes;

fn motion(c: &mut Criterion) {
    for n in [1_000, 100_000] {
        kernels(c, n);
    }
}

fn kernels(c: &mut Criterion, n: u32) {
    let (wanders, spins): (Vec<Wander>, Vec<Spin>) = (0..n)
        .map(|i| {
            let (_, _, w, s) = spawned_sphere(i);
            (w, s)
        })
        .unzip();
    let mut group = c.benchmark_group("motion");
    group.throughput(Throughput::Elements(u64::from(n)));
    let mut t = 1.0e6;
    group.bench_function(format!("wander {n}"), |b| {
        b.iter(|| {
            t += 1.0 / 60.0;
            for w in &wanders {
                black_box(w.position_at(black_box(t)));
            }
        })
    });
    // The same sums term by term (`SineTerm::at`): what `position_at` batches.
    group.bench_function(format!("wander term by term {n}"), |b| {
        b.iter(|| {
            t += 1.0 / 60.0;
            let t = black_box(t);
            for w in &wanders {
                let sum = |a: usize| w.axes[a].iter().map(|s| s.at(t)).sum::<f64>();
                black_box(w.origin.as_dvec3() + glam::DVec3::new(sum(0), sum(1), sum(2)));
            }
        })
    });
    let lanes: Vec<WanderLanes> = wanders.iter().map(WanderLanes::new).collect();
    group.bench_function(format!("wander lanes {n}"), |b| {
        b.iter(|| {
            t += 1.0 / 60.0;
            for l in &lanes {
                black_box(l.position_at(black_box(t)));
            }
        })
    });
    group.bench_function(format!("spin {n}"), |b| {
        b.iter(|| {
            t += 1.0 / 60.0;
            for s in &spins {
                black_box(s.rotation_at(black_box(t)));
            }
        })
    });
    group.finish();
}

criterion_group!(benches, motion);
criterion_main!(benches);
