//! Tier 2: headless renders on whatever adapter is present (lavapipe or
//! llvmpipe in CI) with pixel assertions. Expected pixels come from the
//! scene's parameters through the independent pinhole camera and ray tests
//! in `lib.rs`, never from the engine's own matrices. A failing test writes
//! its images under `target/test-output/`.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{LogLevel, ScheduleBuildSettings};
use engine::Render;
use engine::core::components::*;
use engine::core::scene::{default_light, spawn_default_scene};
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::lab::state::SceneState;
use engine::render::capture::{Capture, CapturePixels};
use engine::render::compute::ComputeJob;
use engine::render::context::GpuContext;
use engine::render::draw_list::{DrawList, MeshKey};
use engine::render::gpu_types::MAX_LIGHTS;
use engine::render::shadow::ShadowMaps;
use engine_tests::*;
use glam::{Vec2, Vec3};

const W: u32 = 400;
const H: u32 = 300;

fn renderer(ctx: &GpuContext, format: wgpu::TextureFormat) -> HeadlessRenderer {
    renderer_msaa(ctx, format, 4)
}

fn renderer_msaa(ctx: &GpuContext, format: wgpu::TextureFormat, msaa: u32) -> HeadlessRenderer {
    HeadlessRenderer::with_context(
        ctx.clone(),
        HeadlessOptions {
            width: W,
            height: H,
            format,
            msaa,
        },
    )
    .unwrap_or_else(|e| panic!("no headless renderer: {e}"))
}

fn linear(capture: &Capture) -> &[[f32; 4]] {
    match &capture.pixels {
        CapturePixels::LinearF32(p) => p,
        CapturePixels::Rgba8(_) => panic!("expected a float capture"),
    }
}

fn camera(eye: Vec3, target: Vec3) -> Camera {
    Camera {
        eye,
        target,
        up: Vec3::Y,
        fov_y: 45f32.to_radians(),
        near: 0.1,
        far: 100.0,
    }
}

fn pinhole(c: &Camera) -> Pinhole {
    Pinhole::new(c.eye, c.target, c.up, c.fov_y, W, H)
}

fn matte(color: Vec3) -> Material {
    Material {
        base_color: color,
        roughness: 0.9,
        metallic: 0.0,
        ripple: false,
    }
}

/// One grey sphere off centre under a light with strong ambient (every
/// visible point of it is non-black), seen from 8 units: its camera, centre
/// and radius.
fn lone_sphere(world: &mut World) -> (Camera, Vec3, f32) {
    let cam = camera(Vec3::new(0.0, 1.0, -8.0), Vec3::ZERO);
    let (centre, radius) = (Vec3::new(0.7, 0.3, 0.5), 1.3);
    world.spawn(cam);
    spawn_sphere(world, centre, radius, 64, matte(Vec3::splat(0.8)));
    spawn_light(
        world,
        Vec3::new(-4.0, 5.0, -6.0),
        PointLight {
            ambient: 0.5,
            casts_shadow: false,
            ..default_light()
        },
    );
    (cam, centre, radius)
}

#[test]
fn sphere_covers_exactly_the_pixels_its_projection_predicts() {
    for ctx in &adapters() {
        // One sample per pixel, at its centre, like the prediction's rays.
        let mut r = renderer_msaa(ctx, wgpu::TextureFormat::Rgba16Float, 1);
        let (cam, centre, radius) = lone_sphere(r.world());
        let capture = r.render_at(0.0).unwrap();
        let px = linear(&capture);
        let ph = pinhole(&cam);
        let (mut inter, mut union, mut wrong) = (0u32, 0u32, Vec::new());
        let mut diff = image::RgbaImage::new(W, H);
        for y in 0..H {
            for x in 0..W {
                let covered = px[(y * W + x) as usize][..3].iter().any(|c| *c > 0.01);
                let margin = silhouette_margin_px(&ph, ph.ray(x, y), centre, radius);
                let predicted = margin > 0.0;
                inter += u32::from(covered && predicted);
                union += u32::from(covered || predicted);
                if (margin > 1.0 && !covered) || (margin < -1.0 && covered) {
                    wrong.push((x, y, margin));
                    diff.put_pixel(x, y, image::Rgba([255, 0, 0, 255]));
                }
            }
        }
        let iou = f64::from(inter) / f64::from(union);
        if !wrong.is_empty() || iou < 0.99 {
            let a = save_failure_image(
                &format!("silhouette-{:?}", ctx.info.backend),
                "actual.png",
                &capture.to_rgba8(),
            );
            save_failure_image(&format!("silhouette-{:?}", ctx.info.backend), "difference.png", &diff);
            panic!(
                "{} pixels disagree with the projection by more than 1 px (first {:?}); IoU {iou:.4}; see {}",
                wrong.len(),
                wrong.first(),
                a.display()
            );
        }
        assert!(
            union > 5000,
            "the sphere should cover thousands of pixels, covers {union}"
        );
    }
}

#[test]
fn each_light_colours_the_side_of_the_sphere_it_faces() {
    for ctx in &adapters() {
        let mut r = renderer(ctx, wgpu::TextureFormat::Rgba16Float);
        let cam = camera(Vec3::new(0.0, 0.0, -8.0), Vec3::ZERO);
        let (centre, radius) = (Vec3::ZERO, 1.5);
        let red_at = Vec3::new(-6.0, 0.0, -2.0);
        let blue_at = Vec3::new(6.0, 0.0, -2.0);
        let world = r.world();
        world.spawn(cam);
        spawn_sphere(world, centre, radius, 64, matte(Vec3::ONE));
        let unlit = PointLight {
            ambient: 0.0,
            casts_shadow: false,
            ..default_light()
        };
        spawn_light(
            world,
            red_at,
            PointLight {
                color: Vec3::X,
                ..unlit
            },
        );
        spawn_light(
            world,
            blue_at,
            PointLight {
                color: Vec3::Z,
                ..unlit
            },
        );
        let capture = r.render_at(0.0).unwrap();
        let px = linear(&capture);
        let ph = pinhole(&cam);
        for (name, light, own, other) in [("red", red_at, 0usize, 2usize), ("blue", blue_at, 2, 0)] {
            // The point half-way between the light and the eye, seen from both.
            let n = ((light - centre).normalize() + (cam.eye - centre).normalize()).normalize();
            let (x, y) = ph.project(centre + n * radius).unwrap();
            let p = px[(y as u32 * W + x as u32) as usize];
            assert!(
                p[own] > 0.1,
                "the {name} light does not reach its side: pixel ({x:.0}, {y:.0}) = {p:?}"
            );
            assert!(p[other] < 1e-3, "the {name} side is lit by the other light: {p:?}");
            assert!(p[1] < 1e-3, "no light is green, yet pixel ({x:.0}, {y:.0}) = {p:?}");
        }
    }
}

/// Shadow visibility of a plane point as the seed document defines it: in
/// shadow (factor) if outside the light's orthographic box, or if the sphere
/// lies on the line from the point back towards the light along the box axis.
fn predicted_visibility(p: Vec3, light: Vec3, b: &ShadowBox, sphere: (Vec3, f32), factor: f32) -> f32 {
    let d = (b.target - light).normalize();
    let right = d.cross(Vec3::Y).normalize();
    let up = right.cross(d);
    let rel = p - light;
    let (x, y, z) = (rel.dot(right), rel.dot(up), rel.dot(d));
    if x.abs() > b.half_width || y.abs() > b.half_height || z < b.near || z > b.far {
        return factor;
    }
    match ray_sphere(p, -d, sphere.0, sphere.1) {
        Some(_) => factor,
        None => 1.0,
    }
}

/// For meshes and for exact spheres, whose shadow is ray-cast along the
/// light's axis.
#[test]
fn plane_is_darker_exactly_where_the_sphere_blocks_the_light() {
    for (ctx, mode) in adapters().iter().flat_map(|c| SphereMode::ALL.map(|m| (c, m))) {
        let cam = camera(Vec3::new(0.0, 7.0, -10.0), Vec3::new(0.0, 0.0, 1.0));
        let sphere = (Vec3::new(0.5, 2.0, 0.5), 1.0f32);
        let light_at = Vec3::new(6.0, 9.0, -4.0);
        let plane_half = 6.0;
        let factor = ShadowSettings::default().factor;
        // The box is shrunk so part of the visible plane lies outside it: the
        // seed's rule says that part is in shadow too.
        let shadow_box = ShadowBox {
            half_width: 5.0,
            ..ShadowBox::default()
        };
        let render = |casts: bool| {
            let mut r = renderer(ctx, wgpu::TextureFormat::Rgba16Float);
            let world = r.world();
            world.insert_resource(mode);
            world.spawn(cam);
            spawn_sphere(world, sphere.0, sphere.1, 64, matte(Vec3::splat(0.8)));
            world.spawn((
                Plane {
                    half_extent: Vec2::splat(plane_half),
                },
                matte(Vec3::splat(0.7)),
                Transform::default(),
                GlobalTransform::default(),
            ));
            spawn_light(
                world,
                light_at,
                PointLight {
                    ambient: 0.0,
                    casts_shadow: casts,
                    shadow_box,
                    ..default_light()
                },
            );
            let frame = r.render_at(0.0).unwrap();
            let drawn = r
                .world()
                .resource::<DrawList>()
                .items
                .iter()
                .map(|d| d.mesh)
                .collect::<Vec<_>>();
            let exact = drawn.contains(&MeshKey::SphereExact);
            assert_eq!(exact, mode == SphereMode::Exact, "{mode:?}: drawn as {drawn:?}");
            // The map is fitted to the one caster: a fraction of the side
            // that the same density over the whole box would take.
            let (side, full) = (
                r.world().resource::<ShadowMaps>().size,
                r.world().resource::<ShadowSettings>().map_size,
            );
            assert!(
                !casts || side * 4 <= full,
                "a {side}² map for one sphere (full box: {full}²)"
            );
            frame
        };
        let (with, without) = (render(true), render(false));
        let (a, b) = (linear(&with), linear(&without));
        let ph = pinhole(&cam);
        // Prediction per pixel: None where the pixel does not see the plane.
        let predict = |x: u32, y: u32| -> Option<f32> {
            let d = ph.ray(x, y);
            let t = ray_plane_y(cam.eye, d, 0.0)?;
            let p = cam.eye + d * t;
            if p.x.abs() > plane_half
                || p.z.abs() > plane_half
                || ray_sphere(cam.eye, d, sphere.0, sphere.1).is_some_and(|s| s < t)
            {
                return None;
            }
            Some(predicted_visibility(p, light_at, &shadow_box, sphere, factor))
        };
        let grid: Vec<Option<f32>> = (0..H)
            .flat_map(|y| (0..W).map(move |x| (x, y)))
            .map(|(x, y)| predict(x, y))
            .collect();
        let r = 3i32;
        let (mut shadowed, mut lit, mut bad) = (0, 0, Vec::new());
        let mut diff = image::RgbaImage::new(W, H);
        for y in r..H as i32 - r {
            for x in r..W as i32 - r {
                let Some(v) = grid[(y as u32 * W + x as u32) as usize] else {
                    continue;
                };
                // Only pixels whose whole neighbourhood agrees: edges are filtered and multisampled.
                let robust = (-r..=r)
                    .all(|dy| (-r..=r).all(|dx| grid[((y + dy) as u32 * W + (x + dx) as u32) as usize] == Some(v)));
                if !robust {
                    continue;
                }
                let i = (y as u32 * W + x as u32) as usize;
                let (sa, sb) = (a[i][0] + a[i][1] + a[i][2], b[i][0] + b[i][1] + b[i][2]);
                assert!(sb > 0.01, "pixel ({x}, {y}) of the plane is black without shadows");
                let ratio = sa / sb;
                if (ratio - v).abs() > 0.02 {
                    bad.push((x, y, ratio, v));
                    diff.put_pixel(x as u32, y as u32, image::Rgba([255, 0, 0, 255]));
                }
                if v < 1.0 {
                    shadowed += 1;
                } else {
                    lit += 1;
                }
            }
        }
        if !bad.is_empty() {
            save_failure_image(
                &format!("shadow-{:?}-{}", ctx.info.backend, mode.label()),
                "actual.png",
                &with.to_rgba8(),
            );
            save_failure_image(
                &format!("shadow-{:?}-{}", ctx.info.backend, mode.label()),
                "without_shadows.png",
                &without.to_rgba8(),
            );
            let p = save_failure_image(
                &format!("shadow-{:?}-{}", ctx.info.backend, mode.label()),
                "difference.png",
                &diff,
            );
            panic!(
                "{}: {} plane pixels disagree with the predicted shadow (first (x, y, ratio, expected) = {:?}); see {}",
                mode.label(),
                bad.len(),
                bad[0],
                p.display()
            );
        }
        assert!(
            shadowed > 500 && lit > 500,
            "the test scene must show both shadow ({shadowed} px) and light ({lit} px)"
        );
    }
}

fn default_scene_renderer(ctx: &GpuContext, format: wgpu::TextureFormat) -> HeadlessRenderer {
    let mut r = renderer(ctx, format);
    spawn_default_scene(r.world());
    r
}

#[test]
fn default_scene_is_finite_and_fully_written_at_many_times() {
    for ctx in &adapters() {
        let mut r = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba16Float);
        for t in [0.0, 1.0, 3.0, 7.5, 100.0, 12345.678] {
            let capture = r.render_at(t).unwrap();
            let px = linear(&capture);
            let bad = px.iter().position(|p| p.iter().any(|c| !c.is_finite()));
            assert!(
                bad.is_none(),
                "t = {t}: pixel {bad:?} is not finite: {:?}",
                bad.map(|i| px[i])
            );
            assert!(
                px.iter().all(|p| p[3] == 1.0),
                "t = {t}: some pixel was not written (alpha ≠ 1)"
            );
            let lit = px.iter().filter(|p| p[0] + p[1] + p[2] > 0.05).count();
            assert!(lit > px.len() / 5, "t = {t}: only {lit} of {} pixels are lit", px.len());
        }
    }
}

#[test]
fn default_scene_shows_both_lights_shadows_on_the_plane() {
    for ctx in &adapters() {
        let render = |casts: bool| {
            let mut r = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba16Float);
            let lights: Vec<Entity> = r
                .world()
                .query_filtered::<Entity, With<PointLight>>()
                .iter(r.world())
                .collect();
            for e in lights {
                r.world().get_mut::<PointLight>(e).unwrap().casts_shadow = casts;
            }
            r.render_at(3.0).unwrap()
        };
        let (with, without) = (render(true), render(false));
        let (a, b) = (linear(&with), linear(&without));
        // Pixels where exactly one light is blocked keep ≈ (1 + 0.7)/2 of the
        // direct light; where both are, 0.7. Count the clearly darkened ones.
        let darker = a.iter().zip(b).filter(|(p, q)| {
            let (sp, sq) = (p[0] + p[1] + p[2], q[0] + q[1] + q[2]);
            sq > 0.05 && sp < 0.9 * sq
        });
        let count = darker.count();
        assert!(
            count > 2000,
            "the sphere's shadows should darken thousands of plane pixels, found {count}"
        );
        assert!(with.to_rgba8() != without.to_rgba8());
    }
}

#[test]
fn compute_result_is_two_i_and_is_not_recomputed_every_frame() {
    for ctx in &adapters() {
        let mut r = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
        r.set_time(0.0).unwrap();
        r.render().unwrap();
        assert_eq!(r.stats().dispatches, 1, "the first frame dispatches the job once");
        let values = r.compute_result(true).expect("the result is read back");
        assert_eq!(values.len(), 1024);
        for (i, v) in values.iter().enumerate() {
            assert_eq!(*v as usize, i * 2, "result[{i}] = {v}");
        }
        for k in 1..4 {
            r.set_time(f64::from(k) * 0.1).unwrap();
            r.render().unwrap();
            assert_eq!(
                r.stats().dispatches,
                0,
                "frame {k} dispatched again although nothing changed"
            );
            assert_eq!(
                r.stats().gpu_waits,
                0,
                "frame {k} waited for the GPU although no result was asked for"
            );
        }
    }
}

#[test]
fn the_compute_job_covers_every_element_whatever_its_length() {
    // Lengths that are not a multiple of the workgroup size need one more
    // group, whose extra threads must write nothing.
    for ctx in &adapters() {
        for len in [1, 63, 64, 1000, 1025] {
            let mut r = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
            r.world().insert_resource(ComputeJob::new(ctx, len));
            r.render().unwrap();
            assert_eq!(r.stats().dispatches, 1, "len {len}");
            let values = r.compute_result(true).expect("the result is read back");
            assert_eq!(values.len(), len as usize);
            let wrong: Vec<_> = values
                .iter()
                .enumerate()
                .filter(|(i, v)| **v as usize != 2 * i)
                .take(5)
                .collect();
            assert!(wrong.is_empty(), "len {len}: result[i] != 2i at {wrong:?}");
        }
    }
}

#[test]
fn a_frame_at_time_t_is_the_same_bit_for_bit_however_it_is_reached() {
    for ctx in &adapters() {
        let mut direct = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
        let a = direct.render_at(3.0).unwrap().to_rgba8();
        let mut wandering = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
        for t in [0.0, 11.0, 1.7, 2.9999] {
            wandering.render_at(t).unwrap();
        }
        let b = wandering.render_at(3.0).unwrap().to_rgba8();
        assert!(a == b, "two renders of t = 3 differ");
        // Back to t = 3 on the first renderer after another frame: drawn
        // again (not the kept capture), and the same.
        let d = direct.render_at(5.0).unwrap().to_rgba8();
        assert!(a != d, "t = 5 came back as the picture of t = 3");
        let c = direct.render_at(3.0).unwrap().to_rgba8();
        assert!(direct.stats().passes > 0, "t = 3 was not drawn again");
        assert!(a == c, "rendering t = 3 again on the same renderer differs");
    }
}

#[test]
fn scene_state_json_describes_the_frame() {
    for ctx in &adapters() {
        let mut r = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
        r.render_at(3.0).unwrap();
        r.compute_result(true);
        let json: serde_json::Value = serde_json::from_str(&SceneState::capture(r.world()).to_json()).unwrap();
        assert_eq!(json["time"]["seconds"], 3.0);
        assert_eq!(json["spheres"].as_array().unwrap().len(), 1);
        assert_eq!(json["planes"].as_array().unwrap().len(), 1);
        assert_eq!(json["lights"].as_array().unwrap().len(), 2);
        assert_eq!(json["compute"]["all_equal_2i"], true);
        assert_eq!(json["compute"]["len"], 1024);
        // The light's position in the JSON is the orbit's at t = 3.
        let p = &json["lights"][0]["position"];
        assert!(
            (p[0].as_f64().unwrap() - 5.0 * 3f64.cos()).abs() < 1e-5,
            "light 1 x = {p}"
        );
        assert_eq!(json["target"]["width"], W);
    }
}

#[test]
fn render_schedule_has_no_ambiguous_system_order() {
    for ctx in &adapters() {
        let mut r = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
        let result = r.app.world.schedule_scope(Render, |world, schedule| {
            schedule.set_build_settings(ScheduleBuildSettings {
                ambiguity_detection: LogLevel::Error,
                ..Default::default()
            });
            schedule.initialize(world)
        });
        if let Err(e) = result {
            panic!("ambiguous systems in Render: {e}");
        }
    }
}

#[test]
fn invalid_entities_are_skipped_without_a_panic_or_gpu_error() {
    for ctx in &adapters() {
        let mut r = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
        let world = r.world();
        world.spawn((
            Sphere {
                radius: f32::NAN,
                lat_bands: 1,
                lon_bands: 0,
            },
            Material::default(),
            Transform::default(),
            GlobalTransform::default(),
        ));
        for _ in 0..MAX_LIGHTS + 3 {
            spawn_light(world, Vec3::new(1.0, 8.0, 0.0), default_light());
        }
        let capture = r.render_at(1.0).expect("the valid part of the scene still renders");
        assert!(capture.to_rgba8().pixels().any(|p| p.0[0] > 10));
    }
}

#[test]
fn a_drawn_sphere_whose_shape_or_material_turns_invalid_between_frames_is_drawn_no_more() {
    // The renderer validates a sphere only when its sphere or material
    // changed (or it was not drawn): an edit made after the update, which
    // the update's own validation never saw, must still be caught.
    for ctx in &adapters() {
        let mut r = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
        r.render_at(1.0).unwrap();
        let sphere = r
            .world()
            .query_filtered::<Entity, With<Sphere>>()
            .single(r.world())
            .unwrap();
        let drawn = |r: &mut HeadlessRenderer| {
            r.world()
                .resource::<DrawList>()
                .items
                .iter()
                .any(|d| d.entity == sphere)
        };
        assert!(drawn(&mut r), "drawn while valid");
        let good = *r.world().get::<Material>(sphere).unwrap();
        r.world().get_mut::<Material>(sphere).unwrap().roughness = f32::NAN;
        r.render().unwrap();
        assert!(!drawn(&mut r), "a NaN roughness is refused at once");
        r.render().unwrap();
        assert!(!drawn(&mut r), "and on the frames after it");
        *r.world().get_mut::<Material>(sphere).unwrap() = good;
        r.render().unwrap();
        assert!(drawn(&mut r), "drawn again once valid");
        r.world().get_mut::<Sphere>(sphere).unwrap().radius = -1.0;
        r.render().unwrap();
        assert!(!drawn(&mut r), "a negative radius is refused");
    }
}

#[test]
fn a_target_of_zero_size_is_an_error_naming_the_field() {
    let err = HeadlessRenderer::new(HeadlessOptions {
        width: 0,
        ..HeadlessOptions::default()
    })
    .err()
    .expect("a 0-wide target must be refused")
    .to_string();
    assert!(err.contains("target.width"), "{err}");
}

#[test]
fn a_sphere_spawned_by_the_user_is_drawn_in_every_pass() {
    for ctx in &adapters() {
        for mode in SphereMode::ALL {
            let mut r = default_scene_renderer(ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
            r.world().insert_resource(mode);
            r.render_at(1.0).unwrap();
            let before = r.stats();
            // Two casting lights: the default scene draws its sphere into both maps and
            // the sphere and plane in the lit pass.
            assert_eq!(before.instances, 2 + 2, "{mode:?}: default scene instances");
            if mode == SphereMode::Mesh {
                assert_eq!(before.draws, 2 + 2, "default scene draws");
            }
            assert_eq!(
                before.passes,
                2 + 1 + 1,
                "two shadow passes, the lit pass and the first compute dispatch"
            );
            let mine = spawn_sphere(r.world(), Vec3::new(2.0, -3.0, 0.0), 0.5, 16, matte(Vec3::X));
            let without = r.render_at(1.0).unwrap().to_rgba8();
            assert_eq!(
                r.stats().instances,
                before.instances + 3,
                "{mode:?}: drawn once more in each shadow pass and in the lit pass"
            );
            if mode == SphereMode::Mesh {
                // Its own mesh (16 bands): a draw of its own in each pass.
                assert_eq!(r.stats().draws, before.draws + 3, "one more draw in each pass");
            }
            r.world().despawn(mine);
            let gone = r.render_at(1.0).unwrap().to_rgba8();
            assert_eq!(r.stats().draws, before.draws, "removing it removes its draws");
            assert_eq!(r.stats().instances, before.instances, "and its instances");
            assert!(without != gone, "{mode:?}: the user's sphere is visible in the frame");
        }
    }
}

#[test]
fn a_target_the_adapter_cannot_hold_is_refused_with_its_limits_before_anything_is_made() {
    use engine::EngineError;
    use engine::render::target_memory::{TargetMemory, check_offscreen_fits};
    for ctx in adapters() {
        let srgb = wgpu::TextureFormat::Rgba8UnormSrgb;
        // 100 px of 4 bytes is a 400-byte row, padded to 512 for the copy.
        let m = TargetMemory::estimate(&ctx, 100, 10, srgb, 1);
        assert_eq!(
            (m.samples, m.output, m.color, m.depth, m.readback),
            (1, 4_000, 0, 4_000, 5_120)
        );
        let m = TargetMemory::estimate(&ctx, 640, 480, wgpu::TextureFormat::Rgba16Float, 4);
        if m.samples == 4 {
            assert_eq!((m.output, m.color, m.depth), (2_457_600, 9_830_400, 4_915_200));
        }
        assert_eq!(m.total(), m.output + m.color + m.depth + m.readback);

        let limits = ctx.device.limits();
        let side = limits.max_texture_dimension_2d;
        let before = DeviceCounts::read(&ctx);
        match check_offscreen_fits(&ctx, side + 1, 8, srgb, 4) {
            Err(e @ EngineError::TargetTooLarge { .. }) => {
                let text = e.to_string();
                assert!(text.contains(&format!("largest texture side is {side}")), "{text}");
                assert!(text.contains(&ctx.describe()), "it names the adapter: {text}");
            }
            other => panic!("{} wide passed: {other:?}", side + 1),
        }
        // Within the side limit but over one allocation: every side at its
        // maximum with 4× MSAA is at least 16 × side² bytes of colour.
        let m = TargetMemory::estimate(&ctx, side, side, srgb, 4);
        if m.largest().1 > limits.max_buffer_size {
            let e = check_offscreen_fits(&ctx, side, side, srgb, 4).unwrap_err().to_string();
            assert!(e.contains("in one allocation"), "{e}");
            let renderer = HeadlessRenderer::with_context(
                ctx.clone(),
                HeadlessOptions {
                    width: side,
                    height: side,
                    msaa: 4,
                    ..HeadlessOptions::default()
                },
            );
            assert!(matches!(renderer, Err(EngineError::TargetTooLarge { .. })));
        }
        let made = DeviceCounts::read(&ctx).since(&before);
        assert!(made.nothing_new(), "refusing created nothing on the device: {made:?}");
        check_offscreen_fits(&ctx, 320, 240, srgb, 4).expect("a small target fits");
    }
}

/// Render scale: at 0.5 the lit pass draws a quarter of the pixels into a
/// smaller target and the upscale stretches it over the output. The
/// silhouette then still follows the projection to within the blur of one
/// lit pixel (two output pixels), the frame differs from the full-scale one,
/// and back at 1 the smaller target is gone and the frame is the full-scale
/// one again, bit for bit.
#[test]
fn at_half_render_scale_the_upscaled_sphere_still_follows_its_projection() {
    use engine::render::RenderSettings;
    use engine::render::data::ScaledTarget;
    for ctx in &adapters() {
        let mut r = renderer_msaa(ctx, wgpu::TextureFormat::Rgba16Float, 1);
        let (cam, centre, radius) = lone_sphere(r.world());
        let full = linear(&r.render_at(0.0).unwrap()).to_vec();
        // A second frame: the compute job does not run again, as in the next.
        r.world().resource_mut::<ClearColor>().0 = Vec3::ZERO;
        let full = {
            let again = linear(&r.render_at(0.0).unwrap()).to_vec();
            assert!(again == full, "the clear colour was already black");
            again
        };
        let full_passes = r.stats().passes;
        assert!(r.world().resource::<ScaledTarget>().view.is_none());

        r.world().resource_mut::<RenderSettings>().render_scale = 0.5;
        let capture = r.render_at(0.0).unwrap();
        let half = linear(&capture).to_vec();
        assert_eq!(r.world().resource::<ScaledTarget>().size, (W / 2, H / 2));
        assert_eq!(r.stats().passes, full_passes + 1, "the upscale is one more pass");
        assert_eq!((capture.width, capture.height), (W, H), "the output keeps its size");
        let ph = pinhole(&cam);
        let (mut inter, mut union, mut wrong) = (0u32, 0u32, 0u32);
        for y in 0..H {
            for x in 0..W {
                let covered = half[(y * W + x) as usize][..3].iter().any(|c| *c > 0.01);
                let margin = silhouette_margin_px(&ph, ph.ray(x, y), centre, radius);
                inter += u32::from(covered && margin > 0.0);
                union += u32::from(covered || margin > 0.0);
                wrong += u32::from((margin > 2.0 && !covered) || (margin < -2.0 && covered));
            }
        }
        let iou = f64::from(inter) / f64::from(union);
        // Any non-black pixel counts as covered, so the bilinear edge (one
        // output pixel outward) costs a ring of about 2 / radius ≈ 3 % of IoU.
        if wrong > 0 || iou < 0.95 {
            let a = save_failure_image(
                &format!("render-scale-{:?}", ctx.info.backend),
                "actual.png",
                &capture.to_rgba8(),
            );
            panic!(
                "{wrong} pixels off the projection by more than 2 px; IoU {iou:.4}; see {}",
                a.display()
            );
        }
        let changed = full.iter().zip(&half).filter(|(a, b)| a != b).count();
        assert!(changed > 100, "only {changed} pixels differ from the full-scale frame");

        r.world().resource_mut::<RenderSettings>().render_scale = 1.0;
        let again = linear(&r.render_at(0.0).unwrap()).to_vec();
        assert!(
            r.world().resource::<ScaledTarget>().view.is_none(),
            "the smaller target is dropped"
        );
        assert!(again == full, "back at full scale the frame is the full-scale one");
    }
}
