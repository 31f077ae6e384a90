//! Exact spheres ([`SphereMode::Exact`]) on whatever adapter is present:
//! their silhouettes against the independent pinhole prediction (close, far,
//! beside a sphere crossing the near plane, from inside another sphere),
//! their per-sample anti-aliasing under MSAA, and the fallback to the mesh
//! where a bounding polygon cannot be used, and occlusion culling (hidden spheres left
//! out of every pass, not a pixel changed). Their shadows are checked with the meshes' in
//! `render.rs` (`plane_is_darker_exactly_where_the_sphere_blocks_the_light`).

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use bevy_ecs::prelude::*;
use engine::core::components::*;
use engine::core::spawner::SphereSpawner;
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::batches::Batches;
use engine::render::capture::{Capture, CapturePixels};
use engine::render::context::GpuContext;
use engine::render::data::{CommandPart, CommandSplit, FrameEncoder, FrameStats, MergeStart};
use engine::render::draw_list::{DrawList, MeshKey};
use engine::render::draw_order::DrawOrder;
use engine::render::gpu_occlusion::{HiddenSpheres, OcclusionCounts};
use engine::render::gpu_types::HIDDEN_INSTANCE;
use engine::render::lit::{SplatMerge, effective_samples};
use engine::render::lit_splats::{self, LitRaster, LitSplats};
use engine::render::occlusion::{OcclusionCulling, OcclusionDevice};
use engine::render::packed::PackedDraws;
use engine::render::shadow::{ShadowMaps, ShadowMerge};
use engine::render::shadow_disks::ShadowRaster;
use engine_tests::*;
use glam::Vec3;

const W: u32 = 320;
const H: u32 = 240;

fn renderer(ctx: &GpuContext, msaa: u32) -> HeadlessRenderer {
    let mut r = HeadlessRenderer::with_context(
        ctx.clone(),
        HeadlessOptions {
            width: W,
            height: H,
            format: wgpu::TextureFormat::Rgba16Float,
            msaa,
        },
    )
    .unwrap_or_else(|e| panic!("no headless renderer: {e}"));
    r.world().insert_resource(SphereMode::Exact);
    r
}

fn camera(eye: Vec3, target: Vec3) -> Camera {
    Camera {
        eye,
        target,
        up: Vec3::Y,
        fov_y: 45f32.to_radians(),
        near: 0.1,
        far: 200.0,
    }
}

fn white() -> Material {
    Material {
        base_color: Vec3::ONE,
        roughness: 0.9,
        metallic: 0.0,
        ripple: false,
    }
}

/// Renders white spheres lit by ambient 1 alone (covered pixels are 1,
/// the rest 0): the red channel of each pixel is its coverage.
fn coverage(r: &mut HeadlessRenderer, cam: Camera, spheres: &[(Vec3, f32)]) -> (Capture, Vec<f32>, Vec<Entity>) {
    let world = r.world();
    world.spawn(cam);
    let entities = spheres
        .iter()
        .map(|&(centre, radius)| spawn_sphere(world, centre, radius, 256, white()))
        .collect();
    spawn_light(
        world,
        Vec3::new(0.0, 10.0, 0.0),
        PointLight {
            intensity: 0.0,
            ambient: 1.0,
            casts_shadow: false,
            ..engine::core::scene::default_light()
        },
    );
    let capture = r.render_at(0.0).unwrap();
    let values = match &capture.pixels {
        CapturePixels::LinearF32(p) => p.iter().map(|p| p[0]).collect(),
        CapturePixels::Rgba8(_) => panic!("expected a float capture"),
    };
    (capture, values, entities)
}

/// The lit rasters to test on `ctx`: the fragments, and compute where the
/// adapter can take the lit pass's exact spheres there (not GL).
fn lit_rasters(ctx: &GpuContext) -> Vec<LitRaster> {
    let mut rasters = vec![LitRaster::Fragment];
    if lit_splats::supported(ctx) {
        rasters.push(LitRaster::Compute);
    }
    rasters
}

/// The exact spheres the lit splats took in the last frame.
fn splatted(r: &mut HeadlessRenderer) -> u32 {
    r.world().resource::<SplatMerge>().spheres
}

/// How each of `spheres` was drawn.
fn drawn_as(r: &mut HeadlessRenderer, spheres: &[Entity]) -> Vec<Option<MeshKey>> {
    let items = &r.world().resource::<DrawList>().items;
    spheres
        .iter()
        .map(|e| items.iter().find(|d| d.entity == *e).map(|d| d.mesh))
        .collect()
}

/// Whether the ray meets the sphere at a point the near plane keeps: its
/// first hit at a view depth of at least `near` (a mesh is clipped there and
/// its back faces are culled).
fn predicted_hit(cam: &Camera, ph: &Pinhole, dir: Vec3, (centre, radius): (Vec3, f32)) -> bool {
    let inside = (cam.eye - centre).length() < radius;
    match ray_sphere(cam.eye, dir, centre, radius) {
        Some(t) if !inside => (dir * t).dot(ph.forward()) >= cam.near,
        _ => false,
    }
}

/// A view of spheres (centre, radius), and whether each must be drawn exactly.
type Case = (&'static str, Camera, Vec<(Vec3, f32)>, Vec<bool>);

#[test]
fn exact_silhouettes_match_the_pinhole_prediction_close_far_and_beside_a_fallback() {
    // (name, camera, spheres, the mode each must be drawn in: true = exact)
    let eye = Vec3::new(0.0, 0.5, -3.2);
    let near_eye = Vec3::new(0.0, 0.0, -8.0);
    let cases: [Case; 4] = [
        (
            "close",
            camera(eye, Vec3::ZERO),
            vec![(Vec3::new(0.2, 0.1, 0.0), 1.2)],
            vec![true],
        ),
        (
            "far",
            camera(Vec3::new(0.0, 2.0, -60.0), Vec3::ZERO),
            vec![(Vec3::new(0.5, 0.0, 0.0), 3.0)],
            vec![true],
        ),
        (
            // The second sphere crosses the near plane at the left edge of the view.
            "across the near plane",
            camera(near_eye, Vec3::ZERO),
            vec![
                (Vec3::new(0.8, 0.0, 0.0), 1.5),
                (near_eye + Vec3::new(-0.9, 0.0, 0.3), 0.6),
            ],
            vec![true, false],
        ),
        (
            // The eye is inside a large sphere (drawn as its mesh, whose back
            // faces are culled): the small one inside it is drawn exactly.
            "inside another sphere",
            camera(near_eye, Vec3::ZERO),
            vec![
                (near_eye + Vec3::new(0.0, 0.0, 2.0), 12.0),
                (Vec3::new(-0.5, 0.3, 0.0), 1.0),
            ],
            vec![false, true],
        ),
    ];
    for ctx in &adapters() {
        for ((name, cam, spheres, exact), raster) in cases
            .iter()
            .flat_map(|c| lit_rasters(ctx).into_iter().map(move |r| (c, r)))
        {
            let mut r = renderer(ctx, 1);
            r.world().insert_resource(raster);
            let (capture, values, entities) = coverage(&mut r, *cam, spheres);
            let modes: Vec<bool> = drawn_as(&mut r, &entities)
                .iter()
                .map(|m| *m == Some(MeshKey::SphereExact))
                .collect();
            assert_eq!(&modes, exact, "{name}: which spheres are drawn exactly");
            let want = if raster == LitRaster::Compute {
                exact.iter().filter(|&&e| e).count() as u32
            } else {
                0
            };
            assert_eq!(
                splatted(&mut r),
                want,
                "{name}, {raster:?}: the spheres the splats took"
            );
            let ph = Pinhole::new(cam.eye, cam.target, cam.up, cam.fov_y, W, H);
            let (mut inter, mut union) = (0u32, 0u32);
            let mut diff = image::RgbaImage::new(W, H);
            for y in 0..H {
                for x in 0..W {
                    let covered = values[(y * W + x) as usize] > 0.5;
                    let dir = ph.ray(x, y);
                    let predicted = spheres.iter().any(|&s| predicted_hit(cam, &ph, dir, s));
                    inter += u32::from(covered && predicted);
                    union += u32::from(covered || predicted);
                    if covered != predicted {
                        diff.put_pixel(x, y, image::Rgba([255, 0, 0, 255]));
                    }
                }
            }
            let iou = f64::from(inter) / f64::from(union.max(1));
            eprintln!(
                "{name}, {raster:?}, on {}: IoU {iou:.5} over {union} pixels",
                ctx.describe()
            );
            let folder = format!("exact-silhouette-{name}-{raster:?}-{:?}", ctx.info.backend);
            if iou < 0.995 {
                let a = save_failure_image(&folder, "actual.png", &capture.to_rgba8());
                save_failure_image(&folder, "difference.png", &diff);
                panic!(
                    "{name}, {raster:?}: silhouette IoU {iou:.5} < 0.995 on {}; see {}",
                    ctx.describe(),
                    a.display()
                );
            }
            assert!(
                union > 500,
                "{name}: the spheres should cover hundreds of pixels, cover {union}"
            );
        }
    }
}

/// Offsets from the pixel centre of the standard 4× sample positions (y down).
const STANDARD_4X: [(f32, f32); 4] = [(-0.125, -0.375), (0.375, -0.125), (-0.375, 0.125), (0.125, 0.375)];

#[test]
fn exact_silhouettes_are_antialiased_per_sample_under_msaa() {
    for ctx in &adapters() {
        if effective_samples(ctx, wgpu::TextureFormat::Rgba16Float, 4) != 4 {
            eprintln!("{}: no 4× MSAA, skipped", ctx.describe());
            continue;
        }
        for raster in lit_rasters(ctx) {
            let cam = camera(Vec3::new(0.0, 1.0, -6.0), Vec3::ZERO);
            let sphere = (Vec3::new(0.3, 0.2, 0.0), 1.4);
            let mut r = renderer(ctx, 4);
            r.world().insert_resource(raster);
            let (capture, values, _) = coverage(&mut r, cam, &[sphere]);
            assert_eq!(splatted(&mut r), u32::from(raster == LitRaster::Compute), "{raster:?}");
            let ph = Pinhole::new(cam.eye, cam.target, cam.up, cam.fov_y, W, H);
            let hits = |px: f32, py: f32| predicted_hit(&cam, &ph, ph.ray_at(px, py), sphere);
            let (mut edge, mut graded, mut sample_err, mut area_err) = (0u32, 0u32, 0f32, 0f32);
            let mut worst = (0.0f32, 0u32, 0u32);
            for y in 0..H {
                for x in 0..W {
                    let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
                    // The pixel's area covered, from 8 × 8 rays across it.
                    let area = (0..64)
                        .filter(|k| {
                            hits(
                                x as f32 + (k % 8) as f32 / 8.0 + 1.0 / 16.0,
                                y as f32 + (k / 8) as f32 / 8.0 + 1.0 / 16.0,
                            )
                        })
                        .count() as f32
                        / 64.0;
                    if !(0.05..=0.95).contains(&area) {
                        continue;
                    }
                    edge += 1;
                    let v = values[(y * W + x) as usize];
                    let samples = STANDARD_4X.iter().filter(|(dx, dy)| hits(cx + dx, cy + dy)).count() as f32 / 4.0;
                    graded += u32::from(v > 0.1 && v < 0.9);
                    sample_err += (v - samples).abs();
                    area_err += (v - area).abs();
                    if (v - samples).abs() > worst.0 {
                        worst = ((v - samples).abs(), x, y);
                    }
                }
            }
            let n = edge.max(1) as f32;
            let (sample_err, area_err) = (sample_err / n, area_err / n);
            let report = format!(
                "{}, {raster:?}: {edge} edge pixels, {graded} graded; mean |value − 4-sample coverage| {sample_err:.3}, \
             mean |value − area| {area_err:.3}; worst {worst:?}",
                ctx.describe()
            );
            eprintln!("{report}");
            if edge < 100 || graded * 10 < edge * 6 || sample_err > 0.05 || area_err > 0.12 {
                let a = save_failure_image(
                    &format!("exact-msaa-{raster:?}-{:?}", ctx.info.backend),
                    "actual.png",
                    &capture.to_rgba8(),
                );
                panic!("{report}; see {}", a.display());
            }
        }
    }
}

/// A pseudo-random number in [-1, 1) from `k` (a fixed sequence, no crate).
fn noise(k: u32) -> f32 {
    let mut x = k.wrapping_mul(0x9E37_79B9) ^ 0x85EB_CA6B;
    x ^= x >> 16;
    x = x.wrapping_mul(0x7FEB_352D);
    x ^= x >> 15;
    (x as f32 / 4_294_967_296.0) * 2.0 - 1.0
}

#[test]
fn the_shaders_normal_transform_is_the_inverse_transpose_for_any_matrix() {
    // Matrices with non-uniform scales, shears and mirrors, and a normal each:
    // the GPU's cofactor form against glam's inverse transpose, directions compared.
    let kernel = r"
#import engine::object::normal_to_world
@group(0) @binding(0) var<storage, read> inputs: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> outputs: array<vec4<f32>>;
@compute @workgroup_size(64)
fn probe(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if 4u * i + 3u >= arrayLength(&inputs) { return; }
    let m = mat4x4<f32>(inputs[4u * i], inputs[4u * i + 1u], inputs[4u * i + 2u], vec4<f32>(0.0, 0.0, 0.0, 1.0));
    outputs[i] = vec4<f32>(normalize(normal_to_world(m, inputs[4u * i + 3u].xyz)), 0.0);
}";
    let cases: Vec<(glam::Mat4, Vec3)> = (0..256u32)
        .map(|k| {
            let c = |j: u32| Vec3::new(noise(k * 16 + j), noise(k * 16 + j + 1), noise(k * 16 + j + 2));
            let mut m = glam::Mat4::from_cols(c(0).extend(0.0), c(3).extend(0.0), c(6).extend(0.0), glam::Vec4::W);
            // Keep them well conditioned: add a scaled identity, mirrored for every third.
            let s = if k % 3 == 0 { -1.5 } else { 1.5 };
            m.x_axis.x += s;
            m.y_axis.y += 1.5;
            m.z_axis.z += 1.5;
            (m, c(9).normalize())
        })
        .collect();
    let inputs: Vec<[f32; 4]> = cases
        .iter()
        .flat_map(|(m, n)| {
            [
                m.x_axis.to_array(),
                m.y_axis.to_array(),
                m.z_axis.to_array(),
                n.extend(0.0).to_array(),
            ]
        })
        .collect();
    for ctx in &adapters() {
        // The probe reads four inputs per case: give it one invocation per case.
        let out = gpu_probe(ctx, kernel, &inputs, 1);
        for (k, (m, n)) in cases.iter().enumerate() {
            let want = (m.inverse().transpose() * n.extend(0.0)).truncate().normalize();
            let got = Vec3::from_slice(&out[k][..3]);
            assert!(
                got.dot(want) > 1.0 - 1e-5,
                "{}: case {k}: {got} against {want}",
                ctx.describe()
            );
        }
    }
}

#[test]
fn the_ray_hit_is_exact_to_float_rounding_near_and_far() {
    // Rays from the origin at spheres from 2 to 10⁴ units away: the GPU's hit
    // distance against f64, relative error within a few f32 ulps, and misses
    // where the f64 test misses.
    let kernel = r"
#import engine::sphere::ray_sphere
@group(0) @binding(0) var<storage, read> inputs: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> outputs: array<vec4<f32>>;
@compute @workgroup_size(64)
fn probe(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if 2u * i + 1u >= arrayLength(&inputs) { return; }
    let sphere = inputs[2u * i];
    let dir = normalize(inputs[2u * i + 1u].xyz);
    outputs[i] = vec4<f32>(ray_sphere(vec3<f32>(0.0), dir, sphere.xyz, sphere.w), 0.0, 0.0, 0.0);
}";
    let mut inputs = Vec::new();
    let mut cases = Vec::new();
    for k in 0..512u32 {
        let distance = 2.0 * 5000f32.powf((k % 64) as f32 / 63.0);
        let dir_c = Vec3::new(noise(3 * k), noise(3 * k + 1), noise(3 * k + 2) + 2.0).normalize();
        let (centre, radius) = (dir_c * distance, distance * 0.2 * (0.2 + 0.5 * (noise(7 * k) + 1.0)));
        // A ray near the sphere's rim: inside or just outside its cone.
        let off = Vec3::new(noise(11 * k), noise(11 * k + 1), 0.0) * (radius / distance) * 1.2;
        let dir = (dir_c + off).normalize();
        inputs.push(centre.extend(radius).to_array());
        inputs.push(dir.extend(0.0).to_array());
        cases.push((centre, radius, dir));
    }
    for ctx in &adapters() {
        let out = gpu_probe(ctx, kernel, &inputs, 1);
        let (mut hits, mut worst) = (0, 0f64);
        for (k, &(centre, radius, dir)) in cases.iter().enumerate() {
            // f64 truth: the near root of |t·d − c|² = r².
            let (c, d, r) = (centre.as_dvec3(), dir.as_dvec3().normalize(), f64::from(radius));
            let b = d.dot(c);
            let h = r * r - (c - d * b).length_squared();
            let got = f64::from(out[k][0]);
            if h < 0.0 {
                // A miss, or a graze within rounding.
                assert!(got < 0.0 || h > -1e-5 * r * r, "case {k}: hit {got} where f64 misses");
                continue;
            }
            if h < 1e-4 * r * r {
                continue; // grazing: the root is ill-conditioned in any precision
            }
            hits += 1;
            let want = b - h.sqrt();
            worst = worst.max((got - want).abs() / want);
        }
        assert!(hits > 100, "{hits} hits");
        assert!(worst < 1e-5, "{}: worst relative error {worst:e}", ctx.describe());
    }
}

/// What [`crowd`] gives back: the frame's pixels and stats, per pass (the
/// lit pass, then each shadow layer) the exact instances drawn beside those
/// the batches could have drawn, and the GPU's hidden counts.
struct Crowd {
    pixels: Vec<[f32; 4]>,
    stats: FrameStats,
    passes: Vec<(u32, u32)>,
    gpu: OcclusionCounts,
    frame: u64,
}

/// Renders the default scene with `extra` spawned spheres at t = 1 (the
/// spawner adds them on a first update at t = 0.9) under `culling`, the
/// test run on `device`.
fn crowd(ctx: &GpuContext, extra: u32, culling: OcclusionCulling, device: OcclusionDevice) -> Crowd {
    crowd_with(ctx, extra, culling, device, HiddenSpheres::default())
}

/// [`crowd`], with the GPU's hidden spheres `hidden`.
fn crowd_with(
    ctx: &GpuContext,
    extra: u32,
    culling: OcclusionCulling,
    device: OcclusionDevice,
    hidden: HiddenSpheres,
) -> Crowd {
    let mut r = renderer(ctx, 4);
    engine::core::scene::spawn_default_scene(r.world());
    r.world().insert_resource(culling);
    r.world().insert_resource(device);
    r.world().insert_resource(hidden);
    r.world().resource_mut::<SphereSpawner>().spawn = extra;
    r.render_at(0.9).unwrap();
    let pixels = match r.render_at(1.0).unwrap().pixels {
        CapturePixels::LinearF32(p) => p,
        CapturePixels::Rgba8(_) => panic!("expected a float capture"),
    };
    let stats = *r.world().resource::<FrameStats>();
    let items = &r.world().resource::<DrawList>().items;
    let exact = |d: &&engine::render::draw_list::DrawItem| d.mesh == MeshKey::SphereExact;
    let in_view = items.iter().filter(exact).filter(|d| d.in_view).count() as u32;
    let casters = items.iter().filter(exact).filter(|d| d.casts_shadow).count() as u32;
    let batches = r.world().resource::<Batches>();
    let drawn = |pass: &[engine::render::batches::Batch]| {
        pass.iter()
            .filter(|b| b.mesh == MeshKey::SphereExact)
            .map(|b| b.count)
            .sum::<u32>()
    };
    let mut passes = vec![(drawn(&batches.lit), in_view)];
    passes.extend(batches.shadow.iter().map(|s| (drawn(s), casters)));
    let gpu = r.world().resource::<OcclusionCounts>().clone();
    let frame = r.world().resource::<engine::render::data::FrameCount>().0;
    Crowd {
        pixels,
        stats,
        passes,
        gpu,
        frame,
    }
}

/// Saves both frames when they differ, and says how many pixels do.
fn pixels_differ(what: &str, whole: &[[f32; 4]], culled: &[[f32; 4]]) -> usize {
    let differ = whole.iter().zip(culled).filter(|(a, b)| a != b).count();
    if differ > 0 {
        let image = |p: &[[f32; 4]]| {
            let bytes = p.iter().flat_map(|c| c.map(|v| (v.clamp(0.0, 1.0) * 255.0) as u8));
            image::RgbaImage::from_raw(W, H, bytes.collect()).unwrap()
        };
        save_failure_image("occlusion", &format!("{what}-off.png"), &image(whole));
        save_failure_image("occlusion", &format!("{what}-on.png"), &image(culled));
    }
    differ
}

#[test]
fn occlusion_culling_leaves_out_hidden_spheres_in_every_pass_and_changes_no_pixel() {
    for ctx in adapters() {
        let name = ctx.describe();
        let cpu = OcclusionDevice::Cpu;
        let whole = crowd(&ctx, 1500, OcclusionCulling::Off, cpu);
        let culled = crowd(&ctx, 1500, OcclusionCulling::Everywhere, cpu);
        // Off draws every exact sphere of every pass.
        assert_eq!(whole.stats.occluded, 0, "{name}");
        assert!(
            whole.passes.iter().all(|(drawn, all)| drawn == all),
            "{name}: {:?}",
            whole.passes
        );
        // Everywhere, each pass (the lit pass and both shadow maps) leaves
        // some out, and the stats count them.
        let passes = &culled.passes;
        assert_eq!(passes.len(), 3, "{name}: a lit pass and two shadow maps");
        assert!(passes.iter().all(|(drawn, all)| drawn < all), "{name}: {passes:?}");
        let left_out: u32 = passes.iter().map(|(drawn, all)| all - drawn).sum();
        assert_eq!(culled.stats.occluded, left_out, "{name}");
        assert!(
            culled.stats.occluded > 1000,
            "{name}: only {} hidden spheres left out: {passes:?}",
            culled.stats.occluded
        );
        // The default culls every pass.
        assert_eq!(OcclusionCulling::default(), OcclusionCulling::Everywhere);
        // Shadow maps only: those are culled the same way, the lit pass whole.
        let shadows = crowd(&ctx, 1500, OcclusionCulling::ShadowMaps, cpu);
        assert_eq!(
            shadows.passes[0].0, shadows.passes[0].1,
            "{name}: the lit pass draws all"
        );
        assert_eq!(
            &shadows.passes[1..],
            &passes[1..],
            "{name}: the shadow maps as culled everywhere"
        );
        assert_eq!(shadows.stats.occluded, left_out - (passes[0].1 - passes[0].0), "{name}");
        assert_eq!(
            pixels_differ("shadows", &whole.pixels, &shadows.pixels),
            0,
            "{name}: the frame with the shadow maps culled differs"
        );
        // And the picture is the same, bit for bit.
        let differ = pixels_differ("cpu", &whole.pixels, &culled.pixels);
        assert_eq!(differ, 0, "{name}: {differ} pixels differ with occlusion culling");
    }
}

#[test]
fn the_gpu_hides_what_the_cpu_hides_and_changes_no_pixel() {
    for ctx in adapters() {
        let name = ctx.describe();
        assert!(ctx.supports_compute(), "{name}: both software adapters have compute");
        assert_eq!(OcclusionDevice::default(), OcclusionDevice::Gpu);
        let whole = crowd(&ctx, 1500, OcclusionCulling::Off, OcclusionDevice::Gpu);
        let cpu = crowd(&ctx, 1500, OcclusionCulling::Everywhere, OcclusionDevice::Cpu);
        let gpu = crowd(&ctx, 1500, OcclusionCulling::Everywhere, OcclusionDevice::Gpu);
        // Off tests nothing anywhere.
        assert!(whole.gpu.hidden.is_empty(), "{name}: {:?}", whole.gpu);
        // The GPU's batches are drawn whole: its hidden spheres are flagged
        // in their slots, not left out of the upload.
        assert!(
            gpu.passes.iter().all(|(drawn, all)| drawn == all),
            "{name}: {:?}",
            gpu.passes
        );
        // The counts are this frame's: its capture waited for them.
        assert_eq!(gpu.gpu.frame, gpu.frame, "{name}");
        assert_eq!(gpu.stats.occluded, gpu.gpu.total(), "{name}");
        // Each pass hides about what the CPU's test hides (the same test;
        // only the GPU's rounding differs), and the frame is the same.
        for (pass, (drawn, all)) in cpu.passes.iter().enumerate() {
            let (on_cpu, on_gpu) = (all - drawn, gpu.gpu.of(pass));
            assert!(on_cpu > 0, "{name}: pass {pass}");
            eprintln!("{name}: pass {pass}: hidden {on_cpu} on the CPU, {on_gpu} on the GPU");
            let gap = on_cpu.abs_diff(on_gpu);
            assert!(
                gap <= 2 + on_cpu / 100,
                "{name}: pass {pass} hides {on_gpu} on the GPU, {on_cpu} on the CPU"
            );
        }
        let differ = pixels_differ("gpu", &whole.pixels, &gpu.pixels);
        assert_eq!(differ, 0, "{name}: {differ} pixels differ with the GPU's culling");
        // Drawn collapsed instead of packed: the same hidden, the same frame.
        assert_eq!(HiddenSpheres::default(), HiddenSpheres::Packed);
        let collapsed = crowd_with(
            &ctx,
            1500,
            OcclusionCulling::Everywhere,
            OcclusionDevice::Gpu,
            HiddenSpheres::Collapsed,
        );
        assert_eq!(collapsed.gpu.hidden, gpu.gpu.hidden, "{name}");
        let differ = pixels_differ("gpu-collapsed", &whole.pixels, &collapsed.pixels);
        assert_eq!(differ, 0, "{name}: {differ} pixels differ with the hidden collapsed");
        // Shadow maps only: the lit pass untested, the same frame.
        let shadows = crowd(&ctx, 1500, OcclusionCulling::ShadowMaps, OcclusionDevice::Gpu);
        let tested: Vec<usize> = shadows.gpu.hidden.iter().map(|(p, _)| *p).collect();
        assert_eq!(tested, [1, 2], "{name}");
        assert_eq!(
            pixels_differ("gpu-shadows", &whole.pixels, &shadows.pixels),
            0,
            "{name}"
        );
    }
}

#[test]
fn the_packed_draws_hold_each_runs_unhidden_slots_in_order() {
    // Each run the GPU tests is drawn indirectly from the packed slots: its
    // draw's instance count must be the run's unflagged slots, and the
    // packed range hold exactly those, in the instance buffer's order (the
    // order the draws keep for depth ties and front-to-back ordering).
    for ctx in adapters() {
        let name = ctx.describe();
        let mut r = renderer(&ctx, 4);
        engine::core::scene::spawn_default_scene(r.world());
        r.world().insert_resource(DrawOrder::FrontToBack);
        r.world().resource_mut::<SphereSpawner>().spawn = 1500;
        r.render_at(0.9).unwrap();
        r.render_at(1.0).unwrap();
        let batches = r.world().resource::<Batches>();
        let plan = batches.gpu_plan.clone();
        let len = batches.instance_slots().len();
        let slots = read_u32s(&ctx, batches.instances.buffer(), len);
        let packing = r.world().resource::<PackedDraws>();
        let packed = read_u32s(&ctx, packing.slots(), len);
        let args = read_u32s(&ctx, packing.draw_args(), plan.views.len() * 8);
        assert_eq!(plan.passes, [0, 1, 2], "{name}: every pass tested");
        let packed_passes: Vec<usize> = packing.passes().iter().map(|p| p.pass).collect();
        assert_eq!(packed_passes, plan.passes, "{name}: every tested pass packed");
        let sides = engine::render::exact::sides(ctx.shader_features());
        let mut hidden = 0;
        for (view, v) in plan.views.iter().enumerate() {
            for (run, (first, count)) in [(v.first0, v.count0), (v.first1, v.count1)].into_iter().enumerate() {
                let range = first as usize..(first + count) as usize;
                let shown: Vec<u32> = slots[range]
                    .iter()
                    .copied()
                    .filter(|s| s & HIDDEN_INSTANCE == 0)
                    .collect();
                hidden += count - shown.len() as u32;
                let draw = &args[(view * 2 + run) * 4..][..4];
                let at = format!("{name}: pass {}, run {run}", plan.passes[view]);
                assert_eq!(draw[0], engine::render::exact::vertices(sides), "{at}: vertices");
                assert_eq!(draw[1] as usize, shown.len(), "{at}: instances");
                assert_eq!(&draw[2..], [0, 0], "{at}: first vertex and instance");
                let start = first as usize;
                assert!(
                    packed[start..start + shown.len()] == shown[..],
                    "{at}: the packed slots are not the unhidden ones in order"
                );
            }
        }
        let counted = r.world().resource::<OcclusionCounts>().total();
        assert!(counted > 1000, "{name}: {counted}");
        assert_eq!(hidden, counted, "{name}");
        // The lit pass has both variants, each with spheres shown and hidden.
        let lit = plan.views[0];
        assert!(lit.count0 > 0 && lit.count1 > 0, "{name}: {lit:?}");
    }
}

#[test]
fn the_shadow_disks_write_the_depths_the_fragments_write() {
    // In compute, a shadow layer's exact spheres must get the depth, and
    // the bias, their fragments would: the maps agree texel by texel (the
    // slope comes from the quad partners either way, but the fragments'
    // positions are interpolated, the disks' exact), and the frame keeps
    // its shadows. Both ways a merge may start: after the layer's clear and
    // meshes, and covering (the layer loaded, not cleared: its merge writes
    // every texel first and its meshes then test against it). So the maps
    // are read after a second frame (last frame's disks must not linger),
    // and once with the plane casting too, a mesh under the disks.
    for ctx in adapters() {
        let name = ctx.describe();
        let run = |raster: ShadowRaster, plane_casts: bool, start: MergeStart| {
            let mut r = renderer(&ctx, 4);
            let scene = engine::core::scene::spawn_default_scene(r.world());
            if plane_casts {
                r.world().entity_mut(scene.plane).insert(ShadowCaster);
            }
            r.world().insert_resource(raster);
            r.world().insert_resource(start);
            r.world().resource_mut::<SphereSpawner>().spawn = 1500;
            r.render_at(0.9).unwrap();
            let pixels = match r.render_at(1.0).unwrap().pixels {
                CapturePixels::LinearF32(p) => p,
                CapturePixels::Rgba8(_) => panic!("expected a float capture"),
            };
            let merged = r.world().get_resource::<ShadowMerge>().map(|m| m.layers.clone());
            let maps = r.world().resource::<ShadowMaps>();
            let depths = read_depth_layers(&ctx, &maps.texture, maps.size, maps.active_layers);
            (pixels, merged.unwrap_or_default(), depths)
        };
        // The default leaves 1 500 casters a map to the fragments.
        let (_, auto_layers, _) = run(ShadowRaster::default(), false, MergeStart::default());
        assert!(auto_layers.is_empty(), "{name}: {auto_layers:?}");
        // Texels covered per layer without the plane.
        let mut spheres_only: Vec<usize> = Vec::new();
        let starts = [MergeStart::Clear, MergeStart::Cover];
        for (plane_casts, start) in [false, true].into_iter().flat_map(|p| starts.map(|s| (p, s))) {
            let name = format!("{name}, the plane casting: {plane_casts}, {start:?}");
            let (fragment_pixels, fragment_layers, fragment) = run(ShadowRaster::Fragment, plane_casts, start);
            let (compute_pixels, compute_layers, compute) = run(ShadowRaster::Compute, plane_casts, start);
            assert!(fragment_layers.is_empty(), "{name}: {fragment_layers:?}");
            assert_eq!(compute_layers, [0, 1], "{name}: both maps' spheres in compute");
            // GL cannot copy a depth map out: there only the frames are compared.
            let maps = fragment.zip(compute);
            assert!(maps.is_some() || ctx.info.backend == wgpu::Backend::Gl, "{name}");
            for (layer, (f, c)) in maps.iter().flat_map(|(f, c)| f.iter().zip(c)).enumerate() {
                let covered = f.iter().filter(|&&d| d < 1.0).count();
                let coverage_differs = f.iter().zip(c).filter(|(a, b)| (**a < 1.0) != (**b < 1.0)).count();
                let both: Vec<f32> = f
                    .iter()
                    .zip(c)
                    .filter(|(a, b)| **a < 1.0 && **b < 1.0)
                    .map(|(a, b)| (a - b).abs())
                    .collect();
                let depth_differs = both.iter().filter(|&&d| d > 1e-5).count();
                let most = both.iter().copied().fold(0.0_f32, f32::max);
                eprintln!(
                    "{name}: layer {layer}: {covered} of {} texels covered, coverage differs at {coverage_differs}, depth by > 1e-5 at {depth_differs} (at most {most:e})",
                    f.len()
                );
                assert!(covered > f.len() / 20, "{name}: layer {layer}: {covered} covered");
                // The plane adds texels the disks leave bare.
                if plane_casts {
                    assert!(
                        covered > spheres_only[layer],
                        "{name}: layer {layer}: {covered} covered"
                    );
                } else if start == MergeStart::Clear {
                    spheres_only.push(covered);
                }
                assert!(
                    coverage_differs <= covered / 1000,
                    "{name}: layer {layer}: {coverage_differs}"
                );
                assert!(
                    depth_differs <= covered / 1000,
                    "{name}: layer {layer}: {depth_differs}"
                );
            }
            let differ = fragment_pixels
                .iter()
                .zip(&compute_pixels)
                .filter(|(a, b)| {
                    a.iter()
                        .zip(b.iter())
                        .any(|(x, y)| (x - y).abs() > 1e-3 * x.abs().max(1e-2))
                })
                .count();
            eprintln!("{name}: {differ} of {} pixels differ", fragment_pixels.len());
            assert!(differ <= fragment_pixels.len() / 1000, "{name}: {differ} pixels differ");
        }
    }
}

#[test]
fn a_pass_the_gpu_stops_testing_has_its_slots_cleared() {
    // A flag left in an instance slot of a pass no longer tested would keep
    // hiding its sphere wherever the view goes next: the slots the draws
    // read must hold no flag once culling stops, and the flagged ones be
    // exactly the hidden count while it runs.
    for ctx in adapters() {
        let name = ctx.describe();
        let mut r = renderer(&ctx, 4);
        engine::core::scene::spawn_default_scene(r.world());
        r.world().resource_mut::<SphereSpawner>().spawn = 1500;
        r.render_at(0.9).unwrap();
        r.render_at(1.0).unwrap();
        let flagged = |r: &mut HeadlessRenderer| {
            let batches = r.world().resource::<Batches>();
            let len = batches.instance_slots().len();
            let slots = read_u32s(&ctx, batches.instances.buffer(), len);
            slots.iter().filter(|&&s| s & HIDDEN_INSTANCE != 0).count() as u32
        };
        let hidden = r.world().resource::<OcclusionCounts>().total();
        assert!(hidden > 1000, "{name}: {hidden}");
        assert_eq!(flagged(&mut r), hidden, "{name}");
        // New times, so that each is a frame drawn.
        for (t, culling, untested) in [
            (1.05, OcclusionCulling::ShadowMaps, "the lit pass"),
            (1.1, OcclusionCulling::Off, "any pass"),
        ] {
            r.world().insert_resource(culling);
            r.render_at(t).unwrap();
            let counts = r.world().resource::<OcclusionCounts>().clone();
            let frame = r.world().resource::<engine::render::data::FrameCount>().0;
            let expected = if culling == OcclusionCulling::Off {
                0
            } else {
                assert_eq!(counts.frame, frame, "{name}");
                assert_eq!(counts.of(0), 0, "{name}: the lit pass is not tested");
                counts.total()
            };
            assert_eq!(
                flagged(&mut r),
                expected,
                "{name}: flags left in {untested} after it stopped being tested"
            );
        }
    }
}

#[test]
fn the_lit_splats_draw_the_frame_the_fragments_draw() {
    // In compute, the lit pass's exact spheres must leave the frame their
    // fragments leave: the same silhouettes sample by sample, the same
    // shading at the pixel centre's hit, the same shadows and ripple, and
    // the meshes (the plane) depth-tested against them. The two differ
    // where a pixel's samples see two spheres that cut into each other
    // (per-sample depths in compute, one per pixel as fragments), so edge
    // pixels may differ; nothing else. The background is a colour, not
    // black: in compute no clear writes it, the merge's second triangle does.
    let background = Vec3::new(0.25, 0.4, 0.6);
    for ctx in adapters() {
        let name = ctx.describe();
        let run_with = |raster: LitRaster, pool: Option<u32>, start: MergeStart| {
            let mut r = renderer(&ctx, 4);
            engine::core::scene::spawn_default_scene(r.world());
            r.world().insert_resource(ClearColor(background));
            r.world().insert_resource(raster);
            r.world().insert_resource(start);
            if let (Some(pool), Some(mut splats)) = (pool, r.world().get_resource_mut::<LitSplats>()) {
                splats.pool = pool;
            }
            r.world().resource_mut::<SphereSpawner>().spawn = 1500;
            r.render_at(0.9).unwrap();
            let capture = r.render_at(1.0).unwrap();
            let pixels = match &capture.pixels {
                CapturePixels::LinearF32(p) => p.clone(),
                CapturePixels::Rgba8(_) => panic!("expected a float capture"),
            };
            let stats = *r.world().resource::<FrameStats>();
            (capture, pixels, splatted(&mut r), stats)
        };
        let run = |raster| run_with(raster, None, MergeStart::default());
        // The default leaves the software adapters' spheres to the fragments.
        let (_, _, auto, _) = run(LitRaster::default());
        assert_eq!(auto, 0, "{name}");
        let (fragment_capture, fragment, none, fragment_stats) = run(LitRaster::Fragment);
        assert_eq!(none, 0, "{name}");
        // Both ways the merge may start: after the pass's clear, and covering,
        // which leaves the same frame, bit for bit.
        let mut cleared = None;
        for start in [MergeStart::Clear, MergeStart::Cover] {
            let name = format!("{name}, {start:?}");
            let (capture, compute, taken, compute_stats) = run_with(LitRaster::Compute, None, start);
            if !lit_splats::supported(&ctx) {
                assert_eq!(taken, 0, "{name}: no compute path here");
                break;
            }
            match &cleared {
                None => cleared = Some(compute.clone()),
                Some(cleared) => assert!(*cleared == compute, "{name}: the frame differs from the cleared pass's"),
            }
            assert!(taken > 1000, "{name}: {taken} spheres splatted");
            // With no pool every sphere is walked by one workgroup: slower, the
            // same frame, bit for bit (the atomics keep no order).
            let (_, unsplit, _, _) = run_with(LitRaster::Compute, Some(0), start);
            assert!(unsplit == compute, "{name}: the frame without the pool differs");
            // The same spheres counted; one merge triangle instead of a polygon each.
            assert_eq!(compute_stats.instances, fragment_stats.instances, "{name}");
            assert!(compute_stats.triangles < fragment_stats.triangles, "{name}");
            let close = |a: &[f32; 4], b: &[f32; 4], tolerance: f32| {
                a.iter()
                    .zip(b)
                    .all(|(x, y)| (x - y).abs() <= tolerance * x.abs().max(1e-2))
            };
            // Away from edges (every neighbour within 5 % in the fragments'
            // frame) the two must agree; at edges, where fragments misplace the
            // curves along which spheres cut into each other
            // (`intersecting_spheres_meet_where_each_sample_sees_the_nearer`), they may not.
            let smooth = |i: usize| {
                let (x, y) = ((i as u32 % W) as i64, (i as u32 / W) as i64);
                (-1..=1).all(|dy| {
                    (-1..=1).all(|dx| {
                        let (nx, ny) = (x + dx, y + dy);
                        !(0..i64::from(W)).contains(&nx)
                            || !(0..i64::from(H)).contains(&ny)
                            || close(&fragment[i], &fragment[(ny * i64::from(W) + nx) as usize], 0.05)
                    })
                })
            };
            let differ = fragment
                .iter()
                .zip(&compute)
                .filter(|(a, b)| !close(a, b, 1e-3))
                .count();
            let far = fragment
                .iter()
                .zip(&compute)
                .filter(|(a, b)| !close(a, b, 0.25))
                .count();
            let inside = (0..fragment.len())
                .filter(|&i| !close(&fragment[i], &compute[i], 1e-3) && smooth(i))
                .count();
            let lit = compute.iter().filter(|p| p[0] + p[1] + p[2] > 0.0).count();
            let sky = [background.x, background.y, background.z, 1.0];
            let bare = |frame: &[[f32; 4]]| frame.iter().filter(|p| close(p, &sky, 1e-3)).count();
            let (bare_fragment, bare_compute) = (bare(&fragment), bare(&compute));
            eprintln!("{name}: the background in {bare_fragment} pixels (fragments), {bare_compute} (compute)");
            assert!(
                bare_fragment > compute.len() / 100,
                "{name}: {bare_fragment} background pixels"
            );
            assert!(
                bare_compute.abs_diff(bare_fragment) <= bare_fragment / 100,
                "{name}: {bare_compute} against {bare_fragment}"
            );
            eprintln!(
                "{name}: {differ} of {} pixels differ by more than 0.1 % ({inside} away from edges), {far} by more than 25 % ({lit} lit)",
                compute.len()
            );
            if inside > compute.len() / 1000 || differ > compute.len() / 20 || lit < compute.len() / 2 {
                let folder = format!("lit-splats-{:?}-{start:?}", ctx.info.backend);
                let a = save_failure_image(&folder, "compute.png", &capture.to_rgba8());
                save_failure_image(&folder, "fragment.png", &fragment_capture.to_rgba8());
                let mut diff = image::RgbaImage::new(W, H);
                for (i, (f, c)) in fragment.iter().zip(&compute).enumerate() {
                    let shade = if !close(f, c, 0.25) {
                        255
                    } else if !close(f, c, 1e-3) {
                        96
                    } else {
                        0
                    };
                    diff.put_pixel(i as u32 % W, i as u32 / W, image::Rgba([shade, 0, 0, 255]));
                }
                save_failure_image(&folder, "difference.png", &diff);
                panic!("{name}: {differ} pixels differ, {far} far; see {}", a.display());
            }
        }
    }
}

#[test]
fn intersecting_spheres_meet_where_each_sample_sees_the_nearer() {
    // Two spheres that cut into each other, red and green, lit by ambient
    // alone: each pixel's red and green are the fractions of its samples
    // whose nearest hit is on each. Against the pinhole prediction per
    // standard sample position, along the silhouettes and the curve where
    // the spheres meet. Compute keeps a depth per sample; fragments write
    // one per pixel, which moves the meeting curve by up to a sample.
    let red = (Vec3::new(-0.45, 0.0, 0.3), 1.0);
    let green = (Vec3::new(0.5, 0.1, -0.2), 0.9);
    let cam = camera(Vec3::new(0.0, 0.6, -5.0), Vec3::ZERO);
    for ctx in &adapters() {
        if effective_samples(ctx, wgpu::TextureFormat::Rgba16Float, 4) != 4 {
            eprintln!("{}: no 4× MSAA, skipped", ctx.describe());
            continue;
        }
        let ph = Pinhole::new(cam.eye, cam.target, cam.up, cam.fov_y, W, H);
        // 0 none, 1 red, 2 green: the nearest hit of the ray through (px, py).
        let nearest = |px: f32, py: f32| {
            let dir = ph.ray_at(px, py);
            let t = |(c, r): (Vec3, f32)| ray_sphere(cam.eye, dir, c, r).unwrap_or(f32::INFINITY);
            let (a, b) = (t(red), t(green));
            if a.is_infinite() && b.is_infinite() {
                0
            } else if a <= b {
                1
            } else {
                2
            }
        };
        for raster in lit_rasters(ctx) {
            let mut r = renderer(ctx, 4);
            r.world().insert_resource(raster);
            let world = r.world();
            world.spawn(cam);
            for ((centre, radius), colour) in [(red, Vec3::X), (green, Vec3::Y)] {
                let material = Material {
                    base_color: colour,
                    ..white()
                };
                spawn_sphere(world, centre, radius, 256, material);
            }
            spawn_light(
                world,
                Vec3::new(0.0, 10.0, 0.0),
                PointLight {
                    color: Vec3::ONE,
                    intensity: 0.0,
                    ambient: 1.0,
                    casts_shadow: false,
                    ..engine::core::scene::default_light()
                },
            );
            let capture = r.render_at(0.0).unwrap();
            assert_eq!(splatted(&mut r), if raster == LitRaster::Compute { 2 } else { 0 });
            let CapturePixels::LinearF32(pixels) = &capture.pixels else {
                panic!("expected a float capture")
            };
            let (mut edges, mut meeting, mut error, mut meeting_error) = (0u32, 0u32, 0f32, 0f32);
            for y in 0..H {
                for x in 0..W {
                    let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
                    let seen: Vec<u8> = STANDARD_4X.iter().map(|(dx, dy)| nearest(cx + dx, cy + dy)).collect();
                    if seen.iter().all(|&s| s == seen[0]) {
                        continue;
                    }
                    let share = |k| seen.iter().filter(|&&s| s == k).count() as f32 / 4.0;
                    let p = pixels[(y * W + x) as usize];
                    let e = (p[0] - share(1)).abs() + (p[1] - share(2)).abs();
                    edges += 1;
                    error += e;
                    if seen.contains(&1) && seen.contains(&2) {
                        meeting += 1;
                        meeting_error += e;
                    }
                }
            }
            let (error, meeting_error) = (error / edges.max(1) as f32, meeting_error / meeting.max(1) as f32);
            let report = format!(
                "{}, {raster:?}: {edges} edge pixels, mean error {error:.3}; {meeting} where the spheres meet, mean error {meeting_error:.3}",
                ctx.describe()
            );
            eprintln!("{report}");
            // Fragments write one depth a pixel: where the spheres meet they
            // err by half a pixel's samples (0.55 on lavapipe and llvmpipe),
            // so only their silhouettes are held to a bound.
            let (bound, meeting_bound) = if raster == LitRaster::Compute {
                (0.05, 0.05)
            } else {
                (0.2, 1.0)
            };
            if edges < 200 || meeting < 20 || error > bound || meeting_error > meeting_bound {
                let a = save_failure_image(
                    &format!("intersecting-{raster:?}-{:?}", ctx.info.backend),
                    "actual.png",
                    &capture.to_rgba8(),
                );
                panic!("{report}; see {}", a.display());
            }
        }
    }
}

#[test]
fn a_frame_split_into_a_command_buffer_a_part_is_the_frame_of_one_bit_for_bit() {
    // Split by part, the occlusion test and the shadow maps, the lit pass
    // and the copies each record into an encoder of their own; the three
    // are finished side by side on the engine's pool and submitted in
    // order in one submit. The GPU then runs the same commands in the same
    // order as from one encoder, so the frame is the same, bit for bit: with
    // the compute paths (the occlusion test, the disks, the splats) where
    // the adapter has them, so every part records passes of both kinds.
    for ctx in adapters() {
        let name = ctx.describe();
        let run = |split: CommandSplit| {
            let mut r = renderer(&ctx, 4);
            engine::core::scene::spawn_default_scene(r.world());
            r.world().insert_resource(split);
            r.world().insert_resource(LitRaster::Compute);
            r.world().insert_resource(ShadowRaster::Compute);
            r.world().resource_mut::<SphereSpawner>().spawn = 300;
            r.render_at(0.9).unwrap();
            let capture = r.render_at(1.0).unwrap();
            let stats = *r.world().resource::<FrameStats>();
            (capture.pixels, stats, splatted(&mut r))
        };
        let (one, one_stats, one_splats) = run(CommandSplit::One);
        let (parts, part_stats, part_splats) = run(CommandSplit::ByPart);
        assert_eq!(
            (one_stats.submits, one_stats.command_buffers),
            (1, 1),
            "{name}: one encoder"
        );
        // The shadows, the lit pass, and the rest (the capture's copy).
        assert_eq!(
            (part_stats.submits, part_stats.command_buffers),
            (1, 3),
            "{name}: by part"
        );
        assert!(part_stats.shadow_passes > 0 && part_stats.lit_passes > 0, "{name}");
        assert_eq!(part_splats, one_splats, "{name}: the same spheres splatted");
        assert_eq!(
            (part_stats.passes, part_stats.draws, part_stats.instances),
            (one_stats.passes, one_stats.draws, one_stats.instances),
            "{name}: the same passes and draws"
        );
        assert!(
            parts == one,
            "{name}: the frame split by part differs from one encoder's"
        );
    }
}

#[test]
fn the_frame_encoder_opens_one_encoder_a_part_in_order_and_only_when_asked() {
    for ctx in adapters() {
        let name = ctx.describe();
        let mut e = FrameEncoder::default();
        assert!(e.get(CommandPart::Lit).is_none(), "{name}: no frame, no encoder");
        assert!(e.take().is_empty(), "{name}");
        // The first encoder, never handed out, is kept for the lit pass; a
        // part asked for after a later one records into the later one's.
        e.begin(&ctx.device, CommandSplit::ByPart);
        assert!(e.is_recording());
        assert!(e.get(CommandPart::Lit).is_some());
        assert!(e.get(CommandPart::Shadows).is_some());
        assert!(e.get(CommandPart::Rest).is_some());
        assert!(e.get(CommandPart::Lit).is_some());
        let split = e.take();
        assert_eq!(split.len(), 2, "{name}: lit, then the rest");
        assert!(!e.is_recording() && e.get(CommandPart::Rest).is_none(), "{name}: taken");
        // Every part, in order: three.
        e.begin(&ctx.device, CommandSplit::ByPart);
        for part in [CommandPart::Shadows, CommandPart::Lit, CommandPart::Rest] {
            assert!(e.get(part).is_some());
        }
        assert_eq!(e.take().len(), 3, "{name}");
        // A frame that records nothing still has its one encoder.
        e.begin(&ctx.device, CommandSplit::ByPart);
        assert_eq!(e.take().len(), 1, "{name}");
        // One encoder whatever the parts.
        e.begin(&ctx.device, CommandSplit::One);
        for part in [CommandPart::Shadows, CommandPart::Lit, CommandPart::Rest] {
            assert!(e.get(part).is_some());
        }
        let one = e.take();
        assert_eq!(one.len(), 1, "{name}");
        ctx.queue
            .submit(one.into_iter().chain(split).map(wgpu::CommandEncoder::finish));
    }
}
