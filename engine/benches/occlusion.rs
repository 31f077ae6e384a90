//! The occlusion test of exact spheres (`Culler::cull`) on its own, for the
//! crowded cloud where `bench perf` spawns it (the spawner's first n spheres
//! at t = 1 s): one perspective view (the default camera at 16:9) and one
//! orthographic view (light 1's shadow box at t = 1 s with the default
//! shadow bias and 2 048 texels), 10 000 and 100 000 spheres, on every
//! thread of the compute pool. What a frame adds per culled pass, on the
//! machine it runs on: `cargo bench -p engine --bench occlusion`.

#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use engine::core::components::ShadowSettings;
use engine::core::math::{camera_clip_from_world, light_clip_from_world};
use engine::core::scene::{default_camera, default_light};
use engine::core::spawner::spawned_sphere;
use engine::render::occlusion::{CullView, Culler, ShadowBias};
use glam::{Vec3, Vec4};

fn occlusion(c: &mut Criterion) {
    engine::app::compute_pool();
    let camera = default_camera();
    let perspective = CullView::perspective(camera_clip_from_world(&camera, 16.0 / 9.0), camera.eye).unwrap();
    // Light 1 of the default scene at t = 1: orbit radius 5, height 5, ω = +1.
    let light = Vec3::new(5.0 * 1f32.cos(), 5.0, 5.0 * 1f32.sin());
    let shadow = ShadowSettings::default();
    let bias = ShadowBias {
        constant: shadow.constant_bias as f32,
        slope: shadow.slope_bias,
        texels: 2048,
    };
    let orthographic = CullView::orthographic(light_clip_from_world(light, &default_light().shadow_box), bias).unwrap();
    let mut group = c.benchmark_group("occlusion");
    group.sample_size(20);
    for n in [10_000u32, 100_000] {
        let spheres: Vec<Vec4> = (0..n)
            .map(|i| {
                let (sphere, _, wander, _) = spawned_sphere(i);
                wander.position_at(1.0).as_vec3().extend(sphere.radius)
            })
            .collect();
        let slots: Vec<u32> = (0..n).collect();
        let bounds = |s: u32| spheres.get(s as usize).copied();
        group.throughput(Throughput::Elements(u64::from(n)));
        for (name, view) in [("perspective", &perspective), ("orthographic", &orthographic)] {
            let mut culler = Culler::default();
            let kept = culler.cull(view, &[&slots], &bounds)[0].len();
            eprintln!("{name}, {n} spheres: {kept} kept");
            group.bench_function(format!("cull {name} {n}"), |b| {
                b.iter(|| black_box(culler.cull(view, &[&slots], &bounds)))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, occlusion);
criterion_main!(benches);
