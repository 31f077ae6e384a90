//! Numerical stability: property tests over random valid scenes and times up
//! to 10⁹ s with degenerate poses included by construction, the noise on the
//! GPU against its CPU twin, renders of degenerate scenes, and frames one
//! common period apart at 10⁷ and 10⁹ s.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use bevy_ecs::prelude::*;
use engine::core::CorePlugin;
use engine::core::components::*;
use engine::core::math;
use engine::core::motion::{Orbit, SineTerm, Spin, Wander};
use engine::core::noise;
use engine::core::scene::{default_light, spawn_default_scene};
use engine::core::time::Time;
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::capture::CapturePixels;
use engine::render::context::GpuContext;
use engine::{App, Update};
use engine_tests::{adapters, gpu_probe};
use glam::{Mat3, Mat4, Vec2, Vec3};
use proptest::prelude::*;

// ---------------------------------------------------------------- strategies

fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (lo.ln()..hi.ln()).prop_map(f64::exp)
}

fn time() -> impl Strategy<Value = f64> {
    prop_oneof![0.0..1e3, log_uniform(1e3, 1e9), Just(1e9), Just(0.0)]
}

fn vec3(r: f32) -> impl Strategy<Value = Vec3> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// A point and a target, including straight down and straight up by construction.
fn eye_and_target() -> impl Strategy<Value = (Vec3, Vec3)> {
    prop_oneof![
        (vec3(50.0), vec3(5.0)).prop_filter("eye ≠ target", |(e, t)| e.distance(*t) > 1e-2),
        (vec3(20.0), 0.1f32..40.0).prop_map(|(t, d)| (t + Vec3::Y * d, t)),
        (vec3(20.0), 0.1f32..40.0).prop_map(|(t, d)| (t - Vec3::Y * d, t)),
    ]
}

fn terms() -> impl Strategy<Value = Vec<SineTerm>> {
    prop::collection::vec(
        (-3.0f64..3.0, -5.0f64..5.0, -10.0f64..10.0).prop_map(|(a, r, p)| SineTerm::new(a, r, p)),
        0..4,
    )
}

#[derive(Debug, Clone)]
struct RandomScene {
    camera: Camera,
    radius: f32,
    bands: u32,
    wander: Wander,
    spin: Spin,
    pivot: Pivot,
    light: Vec3,
    shadow_box: ShadowBox,
    orbit: Option<Orbit>,
    time: f64,
}

fn scene() -> impl Strategy<Value = RandomScene> {
    (
        eye_and_target(),
        (log_uniform(0.01, 2.0), log_uniform(10.0, 1e4)),
        log_uniform(1e-3, 1e3),
        3u32..=128,
        (terms(), terms(), terms()),
        (
            prop_oneof![vec3(1.0), Just(Vec3::ZERO), Just(Vec3::Y)],
            -10.0f64..10.0,
            -10.0f64..10.0,
        ),
        prop::bool::ANY,
        eye_and_target(),
        prop::option::of((0.0f64..20.0, -10.0f64..10.0, -3.0f64..3.0)),
        time(),
    )
        .prop_map(
            |(
                (eye, target),
                (near, far),
                radius,
                bands,
                (x, y, z),
                (axis, rate, phase),
                local,
                (light, aim),
                orbit,
                time,
            )| {
                RandomScene {
                    camera: Camera {
                        eye,
                        target,
                        up: Vec3::Y,
                        fov_y: 45f32.to_radians(),
                        near: near as f32,
                        far: far as f32,
                    },
                    radius: radius as f32,
                    bands,
                    wander: Wander {
                        origin: Vec3::ZERO,
                        axes: [x.into(), y.into(), z.into()],
                    },
                    spin: Spin { axis, rate, phase },
                    pivot: if local { Pivot::Local } else { Pivot::WorldOrigin },
                    light,
                    shadow_box: ShadowBox {
                        target: aim,
                        ..ShadowBox::default()
                    },
                    orbit: orbit.map(|(radius, height, angular_speed)| Orbit {
                        centre: aim,
                        radius,
                        height,
                        angular_speed,
                        phase: 0.0,
                    }),
                    time,
                }
            },
        )
}

fn spawn(world: &mut World, s: &RandomScene) -> (Entity, Entity, Entity) {
    let camera = world.spawn(s.camera).id();
    let sphere = world
        .spawn((
            Sphere::new(s.radius, s.bands, s.bands).unwrap(),
            Material::default(),
            Transform {
                pivot: s.pivot,
                ..Transform::default()
            },
            GlobalTransform::default(),
            s.wander.clone(),
            s.spin,
            ShadowCaster,
        ))
        .id();
    let mut light = world.spawn((
        PointLight {
            shadow_box: s.shadow_box,
            ..default_light()
        },
        Transform::from_translation(s.light),
        GlobalTransform::default(),
    ));
    if let Some(orbit) = s.orbit {
        light.insert(orbit);
    }
    let light = light.id();
    (camera, sphere, light)
}

/// max |R·Rᵀ − I| of the linear part, evaluated in f64 so that the check
/// measures the stored f32 matrix and not the rounding of the check itself.
fn orthonormal_error(m: Mat4) -> f64 {
    let r = Mat3::from_mat4(m).as_dmat3();
    (r * r.transpose() - glam::DMat3::IDENTITY)
        .to_cols_array()
        .iter()
        .fold(0.0, |a, b| a.max(b.abs()))
}

/// ‖M‖·‖M⁻¹‖ (Frobenius) of the linear part: 3 for a rotation, large when ill-conditioned.
fn condition(m: Mat4) -> f32 {
    let a = Mat3::from_mat4(m);
    let norm = |m: Mat3| m.to_cols_array().iter().map(|v| v * v).sum::<f32>().sqrt();
    norm(a) * norm(a.inverse())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: std::env::var("MATRIX_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(256), ..ProptestConfig::default() })]

    #[test]
    fn every_matrix_is_finite_and_well_conditioned(s in scene()) {
        let mut app = App::new();
        app.add_plugin(CorePlugin);
        let (camera, sphere, light) = spawn(&mut app.world, &s);
        app.world.resource_mut::<Time>().set_seconds(s.time);
        app.update();

        let model = app.world.get::<GlobalTransform>(sphere).unwrap().world_from_local;
        prop_assert!(model.is_finite(), "model {model} at t = {}", s.time);
        prop_assert!(orthonormal_error(model) < 1e-6, "model rotation not orthonormal: {}", orthonormal_error(model));
        let rotation = app.world.get::<Transform>(sphere).unwrap().rotation;
        prop_assert!((rotation.length() - 1.0).abs() < 1e-6, "spin quaternion |q| = {}", rotation.length());

        let cam = *app.world.get::<Camera>(camera).unwrap();
        let view = math::view_from_world(&cam);
        prop_assert!(view.is_finite(), "view {view} for eye {} target {}", cam.eye, cam.target);
        prop_assert!(orthonormal_error(view) < 1e-6, "view rotation error {}", orthonormal_error(view));
        let proj = math::clip_from_view(&cam, 800.0 / 600.0);
        prop_assert!(proj.is_finite() && proj.inverse().is_finite(), "projection {proj}");
        let clip = math::camera_clip_from_world(&cam, 800.0 / 600.0);
        prop_assert!(clip.is_finite() && clip.determinant() != 0.0);

        let position = app.world.get::<GlobalTransform>(light).unwrap().translation();
        let shadow_box = app.world.get::<PointLight>(light).unwrap().shadow_box;
        if position.distance(shadow_box.target) > 1e-3 {
            let light_view = math::look_at(position, shadow_box.target, Vec3::Y);
            prop_assert!(light_view.is_finite() && orthonormal_error(light_view) < 1e-6, "light view {light_view}");
            let light_clip = math::light_clip_from_world(position, &shadow_box);
            prop_assert!(light_clip.is_finite(), "light clip {light_clip}");
            prop_assert!(condition(light_clip) < 1e4, "light clip condition {}", condition(light_clip));
        }
        prop_assert!(condition(view) < 3.0 + 1e-3, "view condition {}", condition(view));
    }
}

#[test]
fn look_at_is_continuous_when_a_camera_passes_overhead_from_behind() {
    // Approaching "straight down" from the default camera's side (−Z), the
    // basis converges to the fallback's: no 90° roll at the pole.
    let target = Vec3::ZERO;
    let at_pole = math::look_at(Vec3::new(0.0, 10.0, 0.0), target, Vec3::Y);
    let near_pole = math::look_at(Vec3::new(0.0, 10.0, -1e-3), target, Vec3::Y);
    let diff = (at_pole - near_pole)
        .to_cols_array()
        .iter()
        .fold(0f32, |a, b| a.max(b.abs()));
    assert!(diff < 1e-3, "view jumps by {diff} at the pole:\n{at_pole}\n{near_pole}");
    let up_pole = math::look_at(Vec3::new(0.0, -10.0, 0.0), target, Vec3::Y);
    let up_near = math::look_at(Vec3::new(0.0, -10.0, -1e-3), target, Vec3::Y);
    let diff = (up_pole - up_near)
        .to_cols_array()
        .iter()
        .fold(0f32, |a, b| a.max(b.abs()));
    assert!(diff < 1e-3, "view jumps by {diff} looking straight up");
}

// ------------------------------------------------------------- GPU checks

fn renderer(ctx: &GpuContext, width: u32, height: u32, format: wgpu::TextureFormat) -> HeadlessRenderer {
    HeadlessRenderer::with_context(
        ctx.clone(),
        HeadlessOptions {
            width,
            height,
            format,
            msaa: 4,
        },
    )
    .unwrap()
}

fn assert_finite(pixels: &CapturePixels, what: &str) {
    let CapturePixels::LinearF32(px) = pixels else {
        panic!("expected a float capture")
    };
    if let Some(i) = px.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        panic!("{what}: pixel {i} is {:?}", px[i]);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    #[test]
    fn every_rendered_pixel_of_a_random_scene_is_finite(s in scene()) {
        let ctx = &adapters()[0];
        let mut r = renderer(ctx, 64, 48, wgpu::TextureFormat::Rgba16Float);
        spawn(r.world(), &s);
        r.world().spawn((
            Plane { half_extent: Vec2::splat(20.0) },
            Material::default(),
            Transform::from_translation(Vec3::new(0.0, -3.0, 0.0)),
            GlobalTransform::default(),
        ));
        let capture = r.render_at(s.time).unwrap();
        assert_finite(&capture.pixels, &format!("{s:?}"));
    }
}

/// The noise in `shaders/noise.wgsl`, evaluated on the GPU at `points`: the
/// PCG hash of each point's cell, and (value noise, seed hash) at the point.
fn gpu_noise(ctx: &GpuContext, points: &[[f32; 2]]) -> (Vec<u32>, Vec<[f32; 2]>) {
    let kernel = r"
#import engine::noise::{pcg, value_noise, seed_hash}
@group(0) @binding(0) var<storage, read> inputs: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> outputs: array<vec4<f32>>;
@compute @workgroup_size(64)
fn probe(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&inputs) { return; }
    let p = inputs[i].xy;
    let hash = pcg(bitcast<u32>(i32(floor(p.x))) + pcg(bitcast<u32>(i32(floor(p.y)))));
    outputs[i] = vec4<f32>(bitcast<f32>(hash), value_noise(p), seed_hash(p), 0.0);
}";
    let inputs: Vec<[f32; 4]> = points.iter().map(|p| [p[0], p[1], 0.0, 0.0]).collect();
    let out = gpu_probe(ctx, kernel, &inputs, 1);
    (
        out.iter().map(|o| o[0].to_bits()).collect(),
        out.iter().map(|o| [o[1], o[2]]).collect(),
    )
}

#[test]
fn gpu_noise_equals_its_cpu_twin() {
    let mut points = Vec::new();
    for origin in [0.0f32, -37.5, 1000.25, -65_536.0] {
        for j in 0..48 {
            for i in 0..48 {
                points.push([origin + i as f32 * 0.173, origin * 0.5 + j as f32 * 0.311]);
            }
        }
    }
    for ctx in &adapters() {
        let (hashes, values) = gpu_noise(ctx, &points);
        let mut worst_value = 0f32;
        let mut worst_seed = 0f32;
        for (k, p) in points.iter().enumerate() {
            let cpu_hash = noise::pcg2(p[0].floor() as i32, p[1].floor() as i32);
            assert_eq!(
                hashes[k],
                cpu_hash,
                "{}: PCG of the cell of {p:?} differs",
                ctx.describe()
            );
            worst_value = worst_value.max((values[k][0] - noise::value_noise(*p)).abs());
            worst_seed = worst_seed.max((values[k][1] - noise::seed_hash(*p)).abs());
        }
        eprintln!(
            "{}: value noise GPU−CPU ≤ {worst_value:.2e}; the original's sin hash differs by up to {worst_seed:.2e}",
            ctx.describe()
        );
        assert!(
            worst_value < 1e-5,
            "{}: value noise differs by {worst_value}",
            ctx.describe()
        );
    }
}

fn max_level_difference(a: &image::RgbaImage, b: &image::RgbaImage) -> (u8, usize) {
    let mut worst = 0u8;
    let mut count = 0;
    for (p, q) in a.pixels().zip(b.pixels()) {
        let d = p.0.iter().zip(q.0).map(|(x, y)| x.abs_diff(y)).max().unwrap_or(0);
        worst = worst.max(d);
        count += usize::from(d > 1);
    }
    (worst, count)
}

#[test]
fn frames_one_common_period_apart_match_at_1e7_and_1e9_seconds() {
    // Every periodic term of the default scene has a rate in {1, 1.73, 0.73, 2}
    // (ripple speed 2): rate · 200π is a whole number of turns for each.
    let period = 200.0 * std::f64::consts::PI;
    for ctx in &adapters() {
        let mut r = renderer(ctx, 320, 240, wgpu::TextureFormat::Rgba8UnormSrgb);
        spawn_default_scene(r.world());
        for t in [1e7, 1e9] {
            let a = r.render_at(t).unwrap().to_rgba8();
            let b = r.render_at(t + 3.0 * period).unwrap().to_rgba8();
            let (worst, count) = max_level_difference(&a, &b);
            assert!(
                worst <= 1,
                "{}: t = {t:e}: {count} pixels differ by up to {worst} levels",
                ctx.describe()
            );
            let other = r.render_at(t + 1.0).unwrap().to_rgba8();
            assert!(
                max_level_difference(&a, &other).0 > 10,
                "the check must see motion: t and t + 1 s should differ"
            );
        }
    }
}

#[test]
fn degenerate_scenes_render_finite_pixels() {
    type Tweak = fn(&mut World);
    let cases: [(&str, Tweak); 7] = [
        ("camera straight down", |w| {
            set_camera(w, Vec3::new(0.0, 25.0, 0.0), Vec3::ZERO)
        }),
        ("camera straight up", |w| {
            set_camera(w, Vec3::new(0.0, -20.0, 0.0), Vec3::ZERO)
        }),
        ("camera at grazing height over the plane", |w| {
            set_camera(w, Vec3::new(0.0, -5.999, -12.0), Vec3::new(0.0, -5.999, 0.0))
        }),
        ("lights straight above their targets", |w| {
            let mut q = w.query::<(&mut PointLight, &mut Orbit)>();
            for (mut l, mut o) in q.iter_mut(w) {
                o.radius = 0.0;
                l.shadow_box.target = Vec3::ZERO;
            }
        }),
        ("tiny and huge spheres, roughness 0 and metal", |w| {
            for (radius, at) in [(1e-3f32, Vec3::new(1.0, 0.0, 0.0)), (1e3, Vec3::new(0.0, -1006.5, 0.0))] {
                w.spawn((
                    Sphere::new(radius, 64, 64).unwrap(),
                    Material {
                        base_color: Vec3::ONE,
                        roughness: 0.0,
                        metallic: 1.0,
                        ripple: true,
                    },
                    Transform::from_translation(at),
                    GlobalTransform::default(),
                    ShadowCaster,
                ));
            }
        }),
        ("near 1e-4, far 1e6", |w| {
            let mut q = w.query::<&mut Camera>();
            for mut c in q.iter_mut(w) {
                c.near = 1e-4;
                c.far = 1e6;
            }
        }),
        ("shadow boxes that miss the scene", |w| {
            let mut q = w.query::<&mut PointLight>();
            for mut l in q.iter_mut(w) {
                l.shadow_box.target = Vec3::new(1e3, 0.0, 0.0);
            }
        }),
    ];
    for ctx in &adapters() {
        for (name, tweak) in cases {
            let mut r = renderer(ctx, 96, 72, wgpu::TextureFormat::Rgba16Float);
            spawn_default_scene(r.world());
            tweak(r.world());
            for t in [0.0, 2.5, 1e9] {
                let capture = r.render_at(t).unwrap_or_else(|e| panic!("{name} at t = {t}: {e}"));
                assert_finite(&capture.pixels, &format!("{}: {name} at t = {t}", ctx.describe()));
            }
        }
    }
}

fn set_camera(world: &mut World, eye: Vec3, target: Vec3) {
    let mut q = world.query::<&mut Camera>();
    for mut c in q.iter_mut(world) {
        c.eye = eye;
        c.target = target;
    }
}

#[test]
fn the_update_schedule_ticks_to_1e9_without_nan() {
    let mut app = App::new();
    app.add_plugin(CorePlugin);
    spawn_default_scene(&mut app.world);
    for t in [1e3, 1e6, 1e9, 1e12] {
        app.world.resource_mut::<Time>().set_seconds(t);
        app.world.run_schedule(Update);
        let mut q = app.world.query::<&GlobalTransform>();
        for g in q.iter(&app.world) {
            assert!(g.world_from_local.is_finite(), "t = {t}: {}", g.world_from_local);
        }
    }
}
