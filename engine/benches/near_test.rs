//! The exact mode's per-sphere near-plane test (`BoundNearTest::clears`,
//! run by the objects step for every sphere every frame) over the first
//! 100 000 spheres of the spawner where the default camera sees them, one
//! thread, against the same test with every square root and the division
//! taken (the reach as its doc derives it), which is what it was before the
//! shortcuts: `cargo bench -p engine --bench near_test`.

#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use engine::core::math::BoundNearTest;
use engine::core::scene::default_camera;
use engine::core::spawner::spawned_sphere;
use glam::{DVec3, Vec3};

fn near_test(c: &mut Criterion) {
    let camera = default_camera();
    let test = BoundNearTest::new(&camera).unwrap();
    let n = 100_000u32;
    // Where the wander puts each sphere at t = 1 s, and its radius.
    let spheres: Vec<(Vec3, f32)> = (0..n)
        .map(|i| {
            let (sphere, _, wander, _) = spawned_sphere(i);
            (wander.position_at(1.0).as_vec3(), sphere.radius)
        })
        .collect();
    let (eye, forward, near) = (
        camera.eye.as_dvec3(),
        (camera.target - camera.eye).as_dvec3().normalize(),
        f64::from(camera.near),
    );
    let every_root = |centre: Vec3, radius: f32| {
        let (offset, r): (DVec3, f64) = (centre.as_dvec3() - eye, f64::from(radius));
        let d = offset.length();
        if !(d.is_finite() && d > r * 1.001 && r.is_finite()) {
            return false;
        }
        let half = (d - r) * r / ((d - r) * (d + r)).sqrt();
        offset.dot(forward) - (r * r + 2.0 * half * half).sqrt() * 1.01 > near * 1.01
    };
    let same = spheres
        .iter()
        .filter(|(c, r)| test.clears(*c, *r) == every_root(*c, *r))
        .count();
    eprintln!("near test: {same} of {n} spheres answered as with every root taken");
    let mut group = c.benchmark_group("near_test");
    group.throughput(Throughput::Elements(u64::from(n)));
    group.bench_function("clears 100000", |b| {
        b.iter(|| spheres.iter().filter(|(c, r)| test.clears(black_box(*c), *r)).count())
    });
    group.bench_function("every root taken 100000", |b| {
        b.iter(|| spheres.iter().filter(|(c, r)| every_root(black_box(*c), *r)).count())
    });
    group.finish();
}

criterion_group!(benches, near_test);
criterion_main!(benches);
