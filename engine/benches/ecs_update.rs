//! The update schedule (time, spawner, camera, validation, wander, spin,
//! orbit, colour cycles, world matrices) for 1, 1 000 and 100 000 wandering,
//! spinning spheres (the spawner's, two terms an axis), and for the 100 000
//! of `bench perf`'s field (one term an axis, no spin):
//! `cargo bench -p engine --bench ecs_update`. After each 100 000, it
//! prints where their update goes, by step (marker systems between the
//! steps, over 200 more updates).

#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;
use std::time::{Duration, Instant};

// The lab's steal meter, by path: the benches do not turn the lab on.
#[path = "../src/lab/host.rs"]
#[allow(dead_code, unused_imports)]
mod host;
#[path = "support/steps.rs"]
mod steps;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use engine::core::CorePlugin;
use engine::core::components::*;
use engine::core::spawner::spawned_sphere;
use engine::core::time::Time;
use engine::{App, Update};
use steps::Steps;

/// Which spheres the update moves.
#[derive(Clone, Copy, PartialEq)]
enum Layout {
    /// The spawner's: two terms an axis and a spin.
    Cloud,
    /// `bench perf`'s field: one term an axis, no spin.
    Field,
}

fn app_with(n: u32, layout: Layout) -> App {
    let mut app = App::new();
    app.add_plugin(CorePlugin);
    if layout == Layout::Field {
        let camera = engine::core::scene::default_camera();
        engine::core::field::spawn_field(&mut app.world, n, &camera, 16.0 / 9.0);
        app.update();
        return app;
    }
    for i in 0..n {
        let (sphere, material, wander, spin) = spawned_sphere(i);
        app.world.spawn((
            sphere,
            material,
            wander,
            spin,
            Transform::default(),
            GlobalTransform::default(),
            ShadowCaster,
        ));
    }
    app.update();
    app
}

fn ecs_update(c: &mut Criterion) {
    let steal = host::StealMeter::start();
    let mut group = c.benchmark_group("ecs_update");
    let runs = [1u32, 1_000, 100_000]
        .map(|n| (BenchmarkId::from_parameter(n), n, Layout::Cloud))
        .into_iter()
        .chain([(BenchmarkId::new("field", 100_000), 100_000, Layout::Field)]);
    for (id, n, layout) in runs {
        let mut app = app_with(n, layout);
        let mut t = 1.0;
        group.bench_with_input(id, &n, |b, _| {
            b.iter(|| {
                t += 1.0 / 60.0;
                app.world.resource_mut::<Time>().set_seconds(t);
                app.update();
                black_box(&app.world);
            })
        });
    }
    group.finish();
    print_steps(100_000, Layout::Cloud);
    print_steps(100_000, Layout::Field);
    if let Some(sentence) = steal.sentence() {
        eprintln!("ecs_update: {sentence}");
    }
}

/// Prints the update of `n` spheres by step: `ecs_update/N by step, ms: …`
/// (`ecs_update/field/N` for the field).
fn print_steps(n: u32, layout: Layout) {
    let mut app = app_with(n, layout);
    app.world.init_resource::<Steps>();
    app.edit_schedule(Update, steps::mark_update_steps);
    let mut t = 1.0;
    let updates = 200u32;
    let mut whole = Duration::ZERO;
    for i in 0..=updates {
        t += 1.0 / 60.0;
        app.world.resource_mut::<Time>().set_seconds(t);
        let start = Instant::now();
        app.update();
        if i == 0 {
            // The first update with the markers builds the schedule.
            app.world.resource_mut::<Steps>().spent.clear();
        } else {
            whole += start.elapsed();
        }
    }
    let steps = app.world.resource::<Steps>();
    eprintln!(
        "ecs_update/{}{n} by step, ms an update over {updates} updates (whole update {:.3}): {}",
        if layout == Layout::Field { "field/" } else { "" },
        whole.as_secs_f64() * 1e3 / f64::from(updates),
        steps.line(updates, 3)
    );
}

criterion_group!(benches, ecs_update);
criterion_main!(benches);
