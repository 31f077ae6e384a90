//! What one parallel step costs beyond its work: the same job lists on the
//! engine's pool (`engine::fork_join`) and on bevy's compute pool (what the
//! engine used before), empty and with the spin of 100 000 spheres' worth
//! of arithmetic, both pools of the same size:
//! `cargo bench -p engine --bench fork_join`.
//!
//! `back to back` runs one list after another (the update's steps);
//! `after a pause` sleeps 1 ms first, so that each list finds the pool's
//! threads asleep (the first step of a frame).

#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use engine::fork_join::ForkJoin;

/// Jobs a list: the motion steps' four a thread on 16 threads.
const JOBS: usize = 64;

/// About `units` of dependent arithmetic (a few ns each).
fn work(seed: usize, units: usize) -> f64 {
    let mut x = seed as f64 * 1.0e-3;
    for _ in 0..units {
        x = (x * 1.000_001 + 0.5).sin();
    }
    x
}

/// `iters` runs of `step`, each after a 1 ms sleep when `pause`, the
/// sleeps left out of the time.
fn timed(iters: u64, pause: bool, mut step: impl FnMut()) -> Duration {
    let mut total = Duration::ZERO;
    for _ in 0..iters {
        if pause {
            std::thread::sleep(Duration::from_millis(1));
        }
        let t0 = Instant::now();
        step();
        total += t0.elapsed();
    }
    total
}

fn pools(c: &mut Criterion) {
    let threads = engine::fork_join::thread_count();
    let bevy = bevy_tasks::TaskPoolBuilder::new().num_threads(threads).build();
    let ours = ForkJoin::new(threads, engine::fork_join::SPIN);
    eprintln!("fork_join: pools of {threads} threads");
    let mut group = c.benchmark_group("fork_join");
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(2));
    // 0: only the cost of the step; 1 500 units a job: 64 × 1 500 sines,
    // 1.5–2.5 ms of work on one core, a step of the size of the wander of
    // 100 000 spheres.
    for units in [0, 1_500] {
        for pause in [false, true] {
            let when = if pause { "after a pause" } else { "back to back" };
            group.bench_function(format!("engine pool, {units} units a job, {when}"), |b| {
                b.iter_custom(|iters| {
                    timed(iters, pause, || {
                        black_box(ours.map((0..JOBS).collect(), |k| work(k, units)));
                    })
                })
            });
            group.bench_function(format!("bevy pool, {units} units a job, {when}"), |b| {
                b.iter_custom(|iters| {
                    timed(iters, pause, || {
                        black_box(bevy.scope(|s| {
                            for k in 0..JOBS {
                                s.spawn(async move { work(k, units) });
                            }
                        }));
                    })
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, pools);
criterion_main!(benches);
