//! The update schedule (time, spawner, camera, validation, wander, spin,
//! orbit, colour cycles, world matrices) for 1, 1 000 and 100 000 wandering,
//! spinning spheres: `cargo bench -p engine --bench ecs_update`.

#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use engine::App;
use engine::core::CorePlugin;
use engine::core::components::*;
use engine::core::spawner::spawned_sphere;
use engine::core::time::Time;

fn app_with(n: u32) -> App {
    let mut app = App::new();
    app.add_plugin(CorePlugin);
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
    let mut group = c.benchmark_group("ecs_update");
    for n in [1u32, 1_000, 100_000] {
        let mut app = app_with(n);
        let mut t = 1.0;
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                t += 1.0 / 60.0;
                app.world.resource_mut::<Time>().set_seconds(t);
                app.update();
                black_box(&app.world);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, ecs_update);
criterion_main!(benches);
