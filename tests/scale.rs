//! Fast at scale: instanced draws (one per mesh and pass, each instance with
//! its own data), level of detail (fewer triangles far away, within its
//! pixel budget), the light limits (16 shaded, 8 shadow maps, the excess
//! reported) and uploads that stay proportional to what changed. On every
//! adapter present.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use bevy_ecs::prelude::*;
use engine::core::components::*;
use engine::core::scene::{default_light, spawn_default_scene};
use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::render::capture::CapturePixels;
use engine::render::context::GpuContext;
use engine::render::data::FrameStats;
use engine::render::draw_list::{DrawList, MeshKey};
use engine::render::gpu_types::{GpuObject, MAX_LIGHTS, MAX_SHADOW_LIGHTS};
use engine::render::lod::LodSettings;
use engine_tests::*;
use glam::{Vec2, Vec3};

const W: u32 = 320;
const H: u32 = 240;

fn renderer(ctx: &GpuContext, msaa: u32) -> HeadlessRenderer {
    HeadlessRenderer::with_context(
        ctx.clone(),
        HeadlessOptions {
            width: W,
            height: H,
            format: wgpu::TextureFormat::Rgba16Float,
            msaa,
        },
    )
    .unwrap()
}

/// Updates (transforms propagate) at t = 1 and captures.
fn pixels(r: &mut HeadlessRenderer) -> Vec<[f32; 4]> {
    match r.render_at(1.0).unwrap().pixels {
        CapturePixels::LinearF32(p) => p,
        CapturePixels::Rgba8(_) => panic!("expected a float capture"),
    }
}

fn looking_at_origin(eye: Vec3) -> Camera {
    Camera {
        eye,
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y: 45f32.to_radians(),
        near: 0.1,
        far: 200.0,
    }
}

fn matte(color: Vec3) -> Material {
    Material {
        base_color: color,
        roughness: 1.0,
        metallic: 0.0,
        ripple: false,
    }
}

fn stats(r: &mut HeadlessRenderer) -> FrameStats {
    r.set_time(1.0).unwrap();
    r.render().unwrap();
    r.stats()
}

/// A 10 × 10 grid of equal-band spheres in front of the camera, colour (i/9, j/9, 0.5).
fn grid(world: &mut World) -> Vec<(Entity, Vec3, Vec3)> {
    let mut out = Vec::new();
    for i in 0..10 {
        for j in 0..10 {
            let centre = Vec3::new(i as f32 - 4.5, j as f32 - 4.5, 0.0);
            let color = Vec3::new(i as f32 / 9.0, j as f32 / 9.0, 0.5);
            // Radii differ: they still share the unit mesh.
            let radius = 0.3 + 0.01 * (i + j) as f32;
            out.push((spawn_sphere(world, centre, radius, 16, matte(color)), centre, color));
        }
    }
    out
}

fn grid_scene(world: &mut World) -> Vec<(Entity, Vec3, Vec3)> {
    world.spawn(looking_at_origin(Vec3::new(0.0, 0.0, -14.0)));
    world.insert_resource(LodSettings::OFF);
    // Ambient only (no direct term): each sphere's pixels are its base colour × 1.
    spawn_light(
        world,
        Vec3::new(0.0, 0.0, -20.0),
        PointLight {
            color: Vec3::ONE,
            intensity: 0.0,
            ambient: 1.0,
            casts_shadow: false,
            ..default_light()
        },
    );
    grid(world)
}

#[test]
fn a_hundred_spheres_of_one_mesh_are_one_draw_each_with_its_own_colour() {
    for ctx in &adapters() {
        let mut r = renderer(ctx, 1);
        let balls = grid_scene(r.world());
        // Each sphere's centre pixel is its own material: the slots index the right objects.
        assert_own_colours(ctx, &mut r, &balls);
        let s = r.stats();
        assert_eq!((s.draws, s.instances, s.lit_passes), (1, 100, 1), "{s:?}");
    }
}

/// A marker that puts a sphere in a second table.
#[derive(Component)]
struct SecondTable;

/// The centre pixel of each of `balls` shows its own material.
fn assert_own_colours(ctx: &GpuContext, r: &mut HeadlessRenderer, balls: &[(Entity, Vec3, Vec3)]) {
    let px = pixels(r);
    let ph = Pinhole::new(
        Vec3::new(0.0, 0.0, -14.0),
        Vec3::ZERO,
        Vec3::Y,
        45f32.to_radians(),
        W,
        H,
    );
    for (_, centre, color) in balls {
        let (x, y) = ph.project(*centre).unwrap();
        let p = px[(y as u32 * W + x as u32) as usize];
        let got = Vec3::new(p[0], p[1], p[2]);
        assert!(
            (got - *color).abs().max_element() < 0.02,
            "{}: sphere at {centre} is {got}, its material says {color}",
            ctx.describe()
        );
    }
}

/// `n` small white spheres in rows behind the grid scene's camera: prepared
/// every frame, culled, never seen.
fn spheres_behind_the_camera(world: &mut World, n: u32) -> Vec<Entity> {
    (0..n)
        .map(|k| {
            let at = Vec3::new((k % 70) as f32, (k / 70) as f32, -40.0);
            spawn_sphere(world, at, 0.2, 8, matte(Vec3::ONE))
        })
        .collect()
}

#[test]
fn thousands_of_spheres_in_two_tables_each_keep_their_own_object_slot_and_upload() {
    for ctx in &adapters() {
        for mode in SphereMode::ALL {
            let mut r = renderer(ctx, 1);
            r.world().insert_resource(mode);
            // 5 000 spheres behind the camera (prepared, culled) in two
            // tables, so the 100 in view sit in slots past the first chunks
            // of both tables, and one invalid sphere among them.
            let hidden = spheres_behind_the_camera(r.world(), 5000);
            let balls = grid_scene(r.world());
            for (k, &e) in hidden.iter().enumerate().filter(|(k, _)| k % 3 == 0) {
                r.world().entity_mut(e).insert(SecondTable);
                if k == 2400 {
                    r.world().get_mut::<Sphere>(e).unwrap().lat_bands = 0;
                }
            }
            for (e, ..) in balls.iter().step_by(2) {
                r.world().entity_mut(*e).insert(SecondTable);
            }
            assert_own_colours(ctx, &mut r, &balls);
            let s = r.stats();
            assert_eq!((s.instances, s.culled), (100, 4999), "{mode:?}: {s:?}");
            // The draw list names each mesh its items use once, gathered by
            // the chunks in parallel (the mesh cache reads only these).
            let draws = r.world().resource::<DrawList>();
            let mut used: Vec<MeshKey> = draws.items.iter().map(|d| d.mesh).filter(MeshKey::has_mesh).collect();
            used.sort();
            used.dedup();
            let mut named = draws.meshes.clone();
            named.sort();
            assert_eq!(named, used, "{mode:?}: the meshes named against those the items use");
            assert!(mode == SphereMode::Exact || !used.is_empty(), "{mode:?}");
            // Moving one sphere of the second table uploads its object only,
            // and it is drawn where it went.
            let object = std::mem::size_of::<GpuObject>() as u64;
            let (moved, centre, color) = balls[41];
            r.world().get_mut::<Transform>(moved).unwrap().translation.y += 0.05;
            let s = stats(&mut r);
            assert_eq!(s.bytes_uploaded, object, "{mode:?}: {s:?}");
            let mut after = balls.clone();
            after[41] = (moved, centre + Vec3::new(0.0, 0.05, 0.0), color);
            assert_own_colours(ctx, &mut r, &after);
        }
    }
}

#[test]
fn when_everything_moves_each_object_is_written_as_it_is_prepared_and_drawn_where_it_went() {
    for ctx in &adapters() {
        for mode in SphereMode::ALL {
            let mut r = renderer(ctx, 1);
            r.world().insert_resource(mode);
            r.world()
                .insert_resource(engine::render::occlusion::OcclusionCulling::Off);
            // A plane and 5 000 spheres behind the camera, so the slots
            // fill two whole chunks of the parallel prepare and part of a
            // third, a plane's slot among them; the grid in view after them.
            let plane = r
                .world()
                .spawn((
                    Plane {
                        half_extent: Vec2::splat(1.0),
                    },
                    matte(Vec3::ONE),
                    Transform::from_translation(Vec3::new(0.0, 0.0, -40.0)),
                    GlobalTransform::default(),
                ))
                .id();
            let hidden = spheres_behind_the_camera(r.world(), 5000);
            let balls = grid_scene(r.world());
            let objects = (1 + hidden.len() + balls.len()) as u64;
            let object = std::mem::size_of::<GpuObject>() as u64;
            let mut at = balls.clone();
            // Moves everything; where the grid's spheres went.
            let move_all = |r: &mut HeadlessRenderer, frame: usize| {
                let world = r.world();
                world.get_mut::<Transform>(plane).unwrap().translation.x += 0.01;
                for e in &hidden {
                    world.get_mut::<Transform>(*e).unwrap().translation.x += 0.01;
                }
                let mut at = Vec::new();
                for (e, centre, color) in &balls {
                    let moved = *centre + Vec3::new(0.0, 0.03 * frame as f32, 0.0);
                    world.get_mut::<Transform>(*e).unwrap().translation = moved;
                    at.push((*e, moved, *color));
                }
                at
            };
            // Every object moves four frames running: each frame writes
            // them all, and from the third they are written by the chunks
            // that prepare them. Each sphere is drawn where it went.
            for frame in 1..=4 {
                at = move_all(&mut r, frame);
                assert_own_colours(ctx, &mut r, &at);
                if frame > 1 {
                    let s = r.stats();
                    assert_eq!(s.bytes_uploaded, objects * object, "{mode:?} frame {frame}: {s:?}");
                }
            }
            // Then one sphere moves. Most objects changed in each of the
            // last two frames, so this one still writes them all as it
            // prepares them (the others as they are); the next writes one.
            let (moved, centre, color) = at[41];
            for (step, bytes) in [(1.0, objects * object), (2.0, object)] {
                let to = centre + Vec3::new(0.0, 0.04 * step, 0.0);
                r.world().get_mut::<Transform>(moved).unwrap().translation = to;
                let mut after = at.clone();
                after[41] = (moved, to, color);
                assert_own_colours(ctx, &mut r, &after);
                let s = r.stats();
                assert_eq!(s.bytes_uploaded, bytes, "{mode:?} step {step}: {s:?}");
            }
        }
    }
}

/// The object slots of `batches` (the HIDDEN flag, set by the GPU on the
/// GPU's copy only, aside).
fn slots_of(all: &[u32], batches: &[engine::render::batches::Batch]) -> Vec<u32> {
    batches
        .iter()
        .flat_map(|b| all[b.first as usize..(b.first + b.count) as usize].iter().copied())
        .collect()
}

#[test]
fn a_caster_entering_a_lights_box_joins_its_map_leaving_rebuilds_nothing_and_each_frame_is_a_fresh_starts() {
    use engine::render::batches::Batches;
    for ctx in &adapters() {
        for mode in SphereMode::ALL {
            // A plane, a caster inside a small shadow box, and a second
            // caster `b_at`, in view either way.
            let build = |b_at: Vec3| {
                let mut r = renderer(ctx, 1);
                let world = r.world();
                world.insert_resource(mode);
                // Fixed bands: a mesh's level of detail keeps some history.
                world.insert_resource(LodSettings::OFF);
                world.spawn(looking_at_origin(Vec3::new(0.0, 6.0, -12.0)));
                world.spawn((
                    Plane {
                        half_extent: Vec2::splat(12.0),
                    },
                    matte(Vec3::splat(0.7)),
                    Transform::from_translation(Vec3::new(0.0, -1.0, 0.0)),
                    GlobalTransform::default(),
                ));
                spawn_light(
                    world,
                    Vec3::new(2.0, 10.0, -3.0),
                    PointLight {
                        shadow_box: ShadowBox {
                            half_width: 3.0,
                            half_height: 3.0,
                            ..ShadowBox::default()
                        },
                        ..default_light()
                    },
                );
                spawn_sphere(world, Vec3::ZERO, 0.8, 16, matte(Vec3::new(0.9, 0.3, 0.2)));
                let b = spawn_sphere(world, b_at, 0.6, 16, matte(Vec3::new(0.2, 0.4, 0.9)));
                (r, b)
            };
            let (outside, inside) = (Vec3::new(6.5, 0.0, 0.0), Vec3::new(1.6, 0.0, 1.0));
            let (mut r, b) = build(outside);
            pixels(&mut r);
            let slot_of_b = |r: &mut HeadlessRenderer| {
                let draws = r.world().resource::<DrawList>();
                draws.items.iter().find(|d| d.entity == b).expect("b is drawn").slot
            };
            let passes = |r: &mut HeadlessRenderer| {
                let batches = r.world().resource::<Batches>();
                let all = batches.instance_slots();
                let lit = slots_of(all, &batches.lit);
                let shadow: Vec<Vec<u32>> = batches.shadow.iter().map(|layer| slots_of(all, layer)).collect();
                (lit, shadow)
            };
            let slot = slot_of_b(&mut r);
            let (lit_before, shadow_before) = passes(&mut r);
            assert_eq!(shadow_before.len(), 1, "{mode:?}: one map");
            assert!(lit_before.contains(&slot), "{mode:?}: b is in view");
            assert!(!shadow_before[0].contains(&slot), "{mode:?}: b is outside the box");
            // b moves into the box: it joins the map's batches; the lit
            // pass's, which nothing changed, are what they were.
            r.world().get_mut::<Transform>(b).unwrap().translation = inside;
            let moved = pixels(&mut r);
            let (lit_after, shadow_after) = passes(&mut r);
            assert!(shadow_after[0].contains(&slot), "{mode:?}: b casts once inside the box");
            assert_eq!(lit_after, lit_before, "{mode:?}");
            // And the frame is the one drawn by a world that had b inside
            // from the start.
            let (mut fresh, _) = build(inside);
            let fresh = pixels(&mut fresh);
            let worst = moved
                .iter()
                .zip(&fresh)
                .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0f32, f32::max))
                .fold(0.0f32, f32::max);
            assert!(
                worst < 1e-3,
                "{mode:?}: the moved frame differs from a fresh one by {worst}"
            );
            // b leaves the box again: nothing is rebuilt (drawn outside the
            // map, it is clipped), and the frame is a fresh world's with b
            // outside — but for a few pixels: this world keeps the map
            // texture it grew while b was inside (1024² holding a 512²
            // layer, against a fresh 512²), which moves a few shadow
            // lookups on the sphere's edge by a fraction of a texel. A
            // caster drawn where it should not be would shade hundreds.
            r.world().get_mut::<Transform>(b).unwrap().translation = outside;
            let left = pixels(&mut r);
            let (lit_left, shadow_left) = passes(&mut r);
            assert_eq!((&lit_left, &shadow_left), (&lit_after, &shadow_after), "{mode:?}");
            let (mut fresh, _) = build(outside);
            let fresh = pixels(&mut fresh);
            let differ = left
                .iter()
                .zip(&fresh)
                .filter(|(a, b)| (0..3).any(|c| (a[c] - b[c]).abs() > 1e-3))
                .count();
            assert!(
                differ <= 16,
                "{mode:?}: after leaving, {differ} pixels differ from a fresh world's"
            );
        }
    }
}

#[test]
fn moving_one_of_a_hundred_uploads_one_object_and_despawning_reuses_its_slot() {
    for ctx in &adapters() {
        let mut r = renderer(ctx, 1);
        // The count below is the objects' and instances' bytes: the GPU's
        // occlusion test would add its view of the lit pass (64 exact
        // spheres or more) whenever the instances' runs change.
        r.world()
            .insert_resource(engine::render::occlusion::OcclusionCulling::Off);
        let balls = grid_scene(r.world());
        stats(&mut r);
        let object = std::mem::size_of::<GpuObject>() as u64;
        r.world().get_mut::<Transform>(balls[37].0).unwrap().translation.y += 0.05;
        let s = stats(&mut r);
        assert_eq!(s.bytes_uploaded, object, "{s:?}");
        // Despawn one and spawn another: one new object, one new instance list, no regrowth.
        r.world().despawn(balls[5].0);
        stats(&mut r);
        spawn_sphere(r.world(), Vec3::new(0.0, 0.0, 2.0), 0.4, 16, matte(Vec3::X));
        let s = stats(&mut r);
        assert_eq!(s.resources_created, 0, "the freed slot is reused: {s:?}");
        assert_eq!(s.bytes_uploaded, object + 100 * 4, "{s:?}");
    }
}

#[test]
fn far_spheres_are_drawn_with_fewer_bands_and_look_the_same() {
    for ctx in &adapters() {
        let render = |lod: LodSettings| {
            let mut r = renderer(ctx, 4);
            let world = r.world();
            world.spawn(looking_at_origin(Vec3::new(0.0, 0.0, -40.0)));
            // Level of detail is the meshes' (exact spheres have no bands to lower).
            world.insert_resource(SphereMode::Mesh);
            world.insert_resource(lod);
            spawn_light(
                world,
                Vec3::new(-10.0, 10.0, -30.0),
                PointLight {
                    casts_shadow: false,
                    ..default_light()
                },
            );
            spawn_sphere(world, Vec3::ZERO, 3.0, 256, matte(Vec3::splat(0.8)));
            let px = pixels(&mut r);
            (px, r.stats())
        };
        let (full, full_stats) = render(LodSettings::OFF);
        let (lod, lod_stats) = render(LodSettings::default());
        assert!(
            lod_stats.triangles * 10 < full_stats.triangles,
            "LOD should cut a 256-band sphere 40 units away: {} → {} triangles",
            full_stats.triangles,
            lod_stats.triangles
        );
        // Within half a pixel of geometry: only rim pixels may differ, and little.
        let covered = full.iter().filter(|p| p[0] > 0.005).count();
        let differ = full.iter().zip(&lod).filter(|(a, b)| (a[0] - b[0]).abs() > 0.1).count();
        let radius_px = (3.0 / 40.0) * H as f32 / (2.0 * (22.5f32.to_radians()).tan());
        let rim = (2.0 * std::f32::consts::PI * radius_px) as usize;
        assert!(covered > 500, "{covered}");
        assert!(
            differ <= rim / 4,
            "{}: {differ} pixels differ by more than 0.1 (rim {rim} px)",
            ctx.describe()
        );
    }
}

#[test]
fn sixteen_lights_are_shaded_and_the_seventeenth_is_reported() {
    for ctx in &adapters() {
        let mut r = renderer(ctx, 1);
        let world = r.world();
        world.spawn(looking_at_origin(Vec3::new(0.0, 6.0, -6.0)));
        world.spawn((
            Plane {
                half_extent: Vec2::splat(20.0),
            },
            matte(Vec3::ONE),
            Transform::default(),
            GlobalTransform::default(),
        ));
        let dark = PointLight {
            color: Vec3::ONE,
            intensity: 0.0,
            ambient: 0.0,
            casts_shadow: false,
            ..default_light()
        };
        for i in 0..MAX_LIGHTS - 1 {
            spawn_light(r.world(), Vec3::new(i as f32, 5.0, 0.0), dark);
        }
        let red = PointLight {
            color: Vec3::X,
            intensity: 20.0,
            ..dark
        };
        spawn_light(r.world(), Vec3::new(0.0, 3.0, 0.0), red);
        let centre = ((H / 2) * W + W / 2) as usize;
        let px = pixels(&mut r);
        assert!(px[centre][0] > 0.1, "the 16th light is shaded: {:?}", px[centre]);
        assert_eq!(r.stats().lights_unshaded, 0);
        let green = PointLight { color: Vec3::Y, ..red };
        spawn_light(r.world(), Vec3::new(0.0, 3.0, 0.0), green);
        let px = pixels(&mut r);
        assert!(px[centre][1] < 1e-3, "a 17th light is not shaded: {:?}", px[centre]);
        assert_eq!(r.stats().lights_unshaded, 1, "and it is counted (and logged)");
    }
}

#[test]
fn eight_lights_get_shadow_maps_and_a_ninth_caster_is_reported() {
    for ctx in &adapters() {
        let mut r = renderer(ctx, 1);
        spawn_default_scene(r.world());
        // The default scene has two casting lights; six more fill the array.
        for i in 0..MAX_SHADOW_LIGHTS - 2 {
            spawn_light(r.world(), Vec3::new(i as f32 - 3.0, 6.0, -3.0), default_light());
        }
        let s = stats(&mut r);
        assert_eq!(
            (s.shadow_passes, s.shadows_unmapped),
            (MAX_SHADOW_LIGHTS as u32, 0),
            "{s:?}"
        );
        spawn_light(r.world(), Vec3::new(4.0, 6.0, 3.0), default_light());
        let s = stats(&mut r);
        assert_eq!(
            (s.shadow_passes, s.shadows_unmapped),
            (MAX_SHADOW_LIGHTS as u32, 1),
            "{s:?}"
        );
    }
}

/// `perf::measure` paces its frames (at most two queued), so the timestamp
/// readbacks come back while it runs and most timed frames get a GPU time;
/// unpaced, a fast CPU outran the readback ring on the H100 and none did.
/// And a frame that submitted work leaves its submission index for pacing.
#[test]
fn measured_frames_are_paced_and_timed() {
    for ctx in adapters() {
        let setup = |w: &mut World| {
            spawn_default_scene(w);
        };
        let frames = 24;
        let cost = engine::lab::perf::measure(&ctx, (160, 120), 1, frames, &setup).unwrap();
        if ctx.adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            assert!(
                cost.timed_frames >= frames / 2,
                "{}: {} of {frames} frames timed",
                ctx.describe(),
                cost.timed_frames
            );
            assert!(cost.gpu_ms.is_some_and(|ms| ms > 0.0), "{}", ctx.describe());
        }
        let mut r = renderer(&ctx, 1);
        spawn_default_scene(r.world());
        r.set_time(1.0).unwrap();
        r.render().unwrap();
        let drawn = r
            .world()
            .resource_mut::<engine::render::data::LastSubmission>()
            .0
            .take();
        assert!(drawn.is_some(), "{}: a drawn frame submits", ctx.describe());
        r.render().unwrap();
        let unchanged = r.world().resource::<engine::render::data::LastSubmission>().0.is_some();
        assert!(!unchanged, "{}: an unchanged frame submits nothing", ctx.describe());
    }
}

/// Whether the instances of every batch of a pass come nearest first along
/// `forward` (within one bucket of the counting sort), each object's key
/// its nearest depth `forward · c − r`, worked out here from the scene.
fn nearest_first(
    batches: &[engine::render::batches::Batch],
    slots: &[u32],
    bounds: &std::collections::HashMap<u32, (Vec3, f32)>,
    forward: Vec3,
) -> bool {
    batches.iter().all(|b| {
        let keys: Vec<f32> = slots[b.first as usize..(b.first + b.count) as usize]
            .iter()
            .map(|s| {
                let (c, r) = bounds[s];
                forward.dot(c) - r
            })
            .collect();
        let (lo, hi) = keys
            .iter()
            .fold((f32::MAX, f32::MIN), |(l, h), &k| (l.min(k), h.max(k)));
        let step = (hi - lo) / engine::render::draw_order::BUCKETS as f32;
        keys.windows(2).all(|w| w[1] >= w[0] - step)
    })
}

#[test]
fn front_to_back_orders_every_pass_nearest_first_again_after_a_turn_and_changes_no_pixel() {
    use engine::render::batches::Batches;
    use engine::render::draw_order::DrawOrder;
    // With `refused`, the first slot's sphere is given a NaN roughness
    // after each frame's update and the frame rendered again: the renderer
    // does not draw it, so the draw list skips a slot, and the bounds are
    // found by slot another way than when every slot is drawn.
    for (ctx, refused) in adapters().iter().flat_map(|c| [(c, false), (c, true)]) {
        for mode in SphereMode::ALL {
            let light = Vec3::new(1.0, 8.0, 4.0);
            let mut images = Vec::new();
            for order in [DrawOrder::AsListed, DrawOrder::FrontToBack] {
                let mut r = renderer(ctx, 4);
                r.world().insert_resource(mode);
                r.world().insert_resource(order);
                r.world().insert_resource(LodSettings::OFF);
                let camera = r.world().spawn(looking_at_origin(Vec3::new(0.0, 2.0, 10.0))).id();
                spawn_light(r.world(), light, default_light());
                let first = spawn_sphere(r.world(), Vec3::new(-0.5, 0.0, 2.0), 0.6, 24, matte(Vec3::ONE));
                let refuse = |r: &mut HeadlessRenderer| {
                    let bad = Material {
                        roughness: f32::NAN,
                        ..matte(Vec3::ONE)
                    };
                    if refused {
                        // The update took an invalid material off: in again.
                        r.world().entity_mut(first).insert(bad);
                        r.render().unwrap();
                    }
                };
                // A diagonal row of overlapping spheres, spawned farthest
                // first: the storage order is back to front for the camera.
                for i in (0..16).rev() {
                    let centre = Vec3::new(0.3 * i as f32 - 2.4, 0.0, 3.0 - 0.75 * i as f32);
                    let color = Vec3::new(i as f32 / 15.0, 0.5, 1.0 - i as f32 / 15.0);
                    spawn_sphere(r.world(), centre, 0.6, 24, matte(color));
                }
                images.push(pixels(&mut r));
                refuse(&mut r);
                let sorted = |r: &mut HeadlessRenderer, eye: Vec3| {
                    let bounds: std::collections::HashMap<u32, (Vec3, f32)> = r
                        .world()
                        .resource::<DrawList>()
                        .items
                        .iter()
                        .map(|d| (d.slot, (d.centre, d.radius)))
                        .collect();
                    let dense = bounds.keys().all(|&s| (s as usize) < bounds.len());
                    assert_eq!(dense, !refused, "{mode:?}: slots {:?}", bounds.keys());
                    let batches = r.world().resource::<Batches>();
                    let slots = batches.instance_slots();
                    let want = if refused { 16 } else { 17 };
                    assert!(
                        batches.lit.iter().any(|b| b.count == want),
                        "{mode:?}: {:?}",
                        batches.lit
                    );
                    assert!(!batches.shadow.is_empty() && batches.shadow.iter().all(|s| !s.is_empty()));
                    let lit = nearest_first(&batches.lit, slots, &bounds, (Vec3::ZERO - eye).normalize());
                    let shadow = (batches.shadow.iter())
                        .all(|s| nearest_first(s, slots, &bounds, (Vec3::ZERO - light).normalize()));
                    (lit, shadow)
                };
                let eye = Vec3::new(0.0, 2.0, 10.0);
                let front = order == DrawOrder::FrontToBack;
                // As listed, the lit pass is back to front (the test's
                // premise); front to back, every pass is nearest first.
                assert_eq!(sorted(&mut r, eye), (front, front), "{mode:?} {order:?}");
                // The camera goes round to the other side: nothing joins or
                // leaves a batch, but the lit pass is ordered again.
                let behind = Vec3::new(0.0, 2.0, -16.0);
                // A frame with no update: the refused sphere keeps its slot
                // (the update would take its material off, and the table's
                // last row would take the slot).
                *r.world().get_mut::<Camera>(camera).unwrap() = looking_at_origin(behind);
                r.render().unwrap();
                if front {
                    assert_eq!(sorted(&mut r, behind), (true, true), "{mode:?} after the turn");
                }
            }
            let differ = images[0].iter().zip(&images[1]).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{mode:?}: {differ} pixels differ between the orders");
        }
    }
}

#[test]
fn in_the_field_the_orbiting_lights_regroup_their_maps_batches_seldom() {
    use engine::core::field::spawn_field;
    for ctx in &adapters() {
        // `bench perf`'s field (fewer spheres), both lights orbiting at
        // 1 rad/s, 60 frames a second; small target and maps, since only
        // the batches are looked at.
        let mut r = HeadlessRenderer::with_context(
            ctx.clone(),
            HeadlessOptions {
                width: 64,
                height: 36,
                format: wgpu::TextureFormat::Rgba8UnormSrgb,
                msaa: 1,
            },
        )
        .unwrap();
        let handles = spawn_default_scene(r.world());
        let world = r.world();
        world.insert_resource(SphereMode::Exact);
        world.resource_mut::<ShadowSettings>().map_size = 64;
        world.despawn(handles.sphere);
        world.despawn(handles.plane);
        let camera = *world.get::<Camera>(handles.camera).unwrap();
        spawn_field(world, 20_000, &camera, 1920.0 / 1080.0);
        let mut frame = |i: u32| {
            r.set_time(1.0 + f64::from(i) / 60.0).unwrap();
            r.render().unwrap();
            r.stats()
        };
        for i in 0..5 {
            frame(i);
        }
        let (mut regrouped, mut ordered) = (0, 0);
        for i in 5..65 {
            let s = frame(i);
            assert!(s.batches_built == 0 || s.batches_built == 2, "frame {i}: {s:?}");
            regrouped += u32::from(s.batches_built > 0);
            ordered += s.passes_ordered;
        }
        eprintln!(
            "{}: regrouped in {regrouped} of 60 frames, {ordered} passes ordered",
            ctx.describe()
        );
        // 7 of 60 with casters batched within 0.3 of a box's half extent
        // beyond it; with 0.1, 14.
        assert!(
            regrouped <= 9,
            "{}: the maps' batches regrouped in {regrouped} of 60 frames",
            ctx.describe()
        );
        // Each light's direction turns about 0.67° a frame: a pass is
        // ordered again every 7 or 8 frames, or when regrouped.
        assert!(
            (14..=2 * (10 + regrouped)).contains(&ordered),
            "{ordered} passes ordered"
        );
    }
}
