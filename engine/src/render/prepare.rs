//! Prepare systems: turn components into `Gpu*` structs and upload what
//! changed, build the frame's draw list with culling and level of detail,
//! and assign shadow map layers to the lights that need one. Gameplay data
//! stays in components; what the passes read lives in the resources here,
//! in [`super::objects`] and in [`super::batches`].

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use bytemuck::Zeroable;
use glam::{Mat4, Vec3, Vec4};

use super::context::GpuContext;
use super::frame::{FrameStats, FrameTarget};
use super::gpu_types::*;
use super::lod::{self, LodSettings};
use super::meshes::{MeshCache, MeshKey};
use super::objects::ObjectBuffer;
use super::{RenderSettings, SkipMode};
use crate::core::components::*;
use crate::core::math;
use crate::core::mesh;
use crate::core::time::{Time, ripple_phase};

/// One object to draw this frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawItem {
    /// Which mesh (for a sphere, the unit sphere of its LOD bands).
    pub mesh: MeshKey,
    /// Slot of its `GpuObject` in [`ObjectBuffer`].
    pub slot: u32,
    /// Whether it takes the ripple variant of the lit pipeline.
    pub ripple: bool,
    /// Whether it is drawn into shadow maps.
    pub casts_shadow: bool,
    /// Whether it is inside the camera frustum.
    pub in_view: bool,
    /// Bit `k` set: it is inside the box of shadow layer `k`.
    pub shadow_layers: u32,
    /// Bounding sphere centre, world space.
    pub centre: Vec3,
    /// Bounding sphere radius, world units.
    pub radius: f32,
    /// The entity it came from.
    pub entity: Entity,
}

/// This frame's objects, in a stable order (by entity).
#[derive(Resource, Debug, Default)]
pub struct DrawList {
    /// Objects to draw.
    pub items: Vec<DrawItem>,
}

/// The lights of this frame that get a shadow map, one per layer.
#[derive(Resource, Debug, Default)]
pub struct PreparedLights {
    /// Light clip-from-world per layer.
    pub shadow_layers: Vec<Mat4>,
    /// Lights shaded this frame.
    pub count: u32,
    /// Whether a camera was found.
    pub has_camera: bool,
}

/// The view and lights uniform buffers (lit pass group 0, bindings 0 and 1),
/// with the values last uploaded, so unchanged ones are not uploaded again.
#[derive(Resource)]
pub struct ViewUniforms {
    /// `GpuView`.
    pub view: wgpu::Buffer,
    /// `GpuLights`: [`MAX_LIGHTS`] lights.
    pub lights: wgpu::Buffer,
    last_view: Option<GpuView>,
    last_lights: Option<GpuLights>,
}

/// Entities already reported as invalid, so each is logged once, not every
/// frame; and the light-limit excess last reported, so it is logged when it changes.
#[derive(Resource, Default)]
pub struct ReportedInvalid(HashSet<Entity>, (u32, u32));

impl ViewUniforms {
    /// Creates both buffers.
    pub fn new(ctx: &GpuContext) -> Self {
        let make = |label, size: usize, usage| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        Self {
            view: make("view", std::mem::size_of::<GpuView>(), wgpu::BufferUsages::UNIFORM),
            lights: make("lights", std::mem::size_of::<GpuLights>(), wgpu::BufferUsages::UNIFORM),
            last_view: None,
            last_lights: None,
        }
    }
}

fn report(reported: &mut ReportedInvalid, entity: Entity, error: &dyn std::fmt::Display) {
    if reported.0.insert(entity) {
        log::error!("entity {entity} is not drawn: {error}");
    }
}

fn gpu_object(world_from_local: Mat4, material: &Material) -> GpuObject {
    GpuObject {
        world_from_local,
        normal_from_local: world_from_local.inverse().transpose(),
        base_color: material.base_color.extend(1.0),
        roughness: material.roughness,
        metallic: material.metallic,
        _pad0: 0.0,
        _pad1: 0.0,
    }
}

/// Largest scale of the upper 3 × 3 of `m`: what a local length becomes at most.
fn max_scale(m: &Mat4) -> f32 {
    m.x_axis
        .truncate()
        .length()
        .max(m.y_axis.truncate().length())
        .max(m.z_axis.truncate().length())
}

/// Planes of the frustum of `clip_from_world` (wgpu depth 0..1), as
/// `n·p + d ≥ 0` inside, normalised.
pub fn frustum_planes(clip_from_world: Mat4) -> [Vec4; 6] {
    let m = clip_from_world.transpose();
    let (r0, r1, r2, r3) = (m.x_axis, m.y_axis, m.z_axis, m.w_axis);
    [r3 + r0, r3 - r0, r3 + r1, r3 - r1, r2, r3 - r2].map(|p| p / p.truncate().length().max(1e-20))
}

/// Whether a sphere touches the frustum (conservative).
pub fn sphere_in_frustum(planes: &[Vec4; 6], centre: Vec3, radius: f32) -> bool {
    planes.iter().all(|p| p.truncate().dot(centre) + p.w >= -radius)
}

/// What `prepare_objects` reads of a drawable shape `S`, with change ticks.
type Drawable<S> = (
    Entity,
    Ref<'static, S>,
    Ref<'static, Material>,
    Ref<'static, GlobalTransform>,
    Has<ShadowCaster>,
);

/// Builds the draw list (frustum culling against the camera, LOD bands for
/// spheres), builds the meshes not built yet, and stores every object in
/// [`ObjectBuffer`], uploading only those that changed (all of them when
/// nothing is skipped). Invalid entities are skipped and logged once.
#[allow(clippy::too_many_arguments)]
pub fn prepare_objects(
    ctx: Res<GpuContext>,
    ripple: Res<Ripple>,
    settings: Res<RenderSettings>,
    lod: Res<LodSettings>,
    target: Res<FrameTarget>,
    cameras: Query<(Entity, &Camera)>,
    spheres: Query<Drawable<Sphere>>,
    planes: Query<Drawable<Plane>>,
    mut meshes: ResMut<MeshCache>,
    mut objects: ResMut<ObjectBuffer>,
    mut draws: ResMut<DrawList>,
    mut stats: ResMut<FrameStats>,
    mut reported: ResMut<ReportedInvalid>,
) {
    let ripple_on = ripple.amplitude != 0.0;
    let cull = settings.skip == SkipMode::WhenUnneeded;
    let camera = cameras
        .iter()
        .filter(|(_, c)| c.validate().is_ok())
        .min_by_key(|(e, _)| *e)
        .map(|(_, c)| *c);
    let planes_of_view = camera.map(|c| frustum_planes(math::camera_clip_from_world(&c, target.aspect())));
    let pixels_per_unit = camera.map_or(0.0, |c| lod::pixels_per_unit_at_one(&c, target.height));
    let frame = stats.frame;
    draws.items.clear();
    let mut stats_local = *stats;
    let mut add = |entity,
                   key: MeshKey,
                   world_from_local: Mat4,
                   material: &Ref<Material>,
                   changed: bool,
                   caster,
                   radius: f32,
                   objects: &mut ObjectBuffer| {
        let centre = world_from_local.w_axis.truncate();
        let in_view = !cull
            || planes_of_view
                .as_ref()
                .is_none_or(|p| sphere_in_frustum(p, centre, radius));
        let slot = objects.claim(
            entity,
            frame,
            || gpu_object(world_from_local, material),
            changed || material.is_changed(),
        );
        draws.items.push(DrawItem {
            mesh: key,
            slot,
            ripple: material.ripple && ripple_on,
            casts_shadow: caster,
            in_view,
            shadow_layers: 0,
            centre,
            radius,
            entity,
        });
    };
    for (entity, sphere, material, global, caster) in &spheres {
        let radius = sphere.radius * max_scale(&global.world_from_local);
        let distance = camera.map_or(0.0, |c| f64::from((global.translation() - c.eye).length() - radius));
        let (lat, lon) = lod::bands_for(&sphere, distance, pixels_per_unit, &lod);
        let key = MeshKey::Sphere { lat, lon };
        let unit = Sphere {
            radius: 1.0,
            lat_bands: lat,
            lon_bands: lon,
        };
        match material
            .validate()
            .and_then(|()| sphere.validate())
            .and_then(|()| meshes.ensure(&ctx, key, frame, || mesh::sphere_mesh(&unit)))
        {
            Ok(bytes) => {
                stats_local.bytes_uploaded += bytes;
                stats_local.resources_created += 2 * u32::from(bytes > 0);
                let world_from_local = global.world_from_local * Mat4::from_scale(Vec3::splat(sphere.radius));
                let changed = sphere.is_changed() || global.is_changed();
                add(
                    entity,
                    key,
                    world_from_local,
                    &material,
                    changed,
                    caster,
                    radius,
                    &mut objects,
                );
            }
            Err(e) => report(&mut reported, entity, &e),
        }
    }
    for (entity, plane, material, global, caster) in &planes {
        let key = MeshKey::Plane {
            x_bits: plane.half_extent.x.to_bits(),
            z_bits: plane.half_extent.y.to_bits(),
        };
        match material
            .validate()
            .and_then(|()| meshes.ensure(&ctx, key, frame, || mesh::plane_mesh(&plane)))
        {
            Ok(bytes) => {
                stats_local.bytes_uploaded += bytes;
                stats_local.resources_created += 2 * u32::from(bytes > 0);
                let radius = plane.half_extent.length() * max_scale(&global.world_from_local);
                let changed = plane.is_changed() || global.is_changed();
                add(
                    entity,
                    key,
                    global.world_from_local,
                    &material,
                    changed,
                    caster,
                    radius,
                    &mut objects,
                );
            }
            Err(e) => report(&mut reported, entity, &e),
        }
    }
    draws.items.sort_unstable_by_key(|d| d.entity);
    stats_local.culled += draws.items.iter().filter(|d| !d.in_view).count() as u32;
    meshes.evict_unused(frame);
    let (bytes, created) = objects.finish_frame(&ctx, frame, !cull);
    stats_local.bytes_uploaded += bytes;
    stats_local.resources_created += created;
    *stats = stats_local;
}

/// Uploads the camera, ripple and every light (up to [`MAX_LIGHTS`]) when
/// they changed, and assigns shadow map layers (up to [`MAX_SHADOW_LIGHTS`])
/// to casting lights whose box holds a caster and a visible receiver. A
/// casting light without either gets no map: its shader applies only the
/// outside-the-box rule (layer −2).
#[allow(clippy::too_many_arguments)]
pub fn prepare_view_and_lights(
    ctx: Res<GpuContext>,
    target: Res<FrameTarget>,
    time: Res<Time>,
    ripple: Res<Ripple>,
    shadow: Res<ShadowSettings>,
    settings: Res<RenderSettings>,
    cameras: Query<(Entity, &Camera)>,
    lights: Query<(Entity, &PointLight, &GlobalTransform)>,
    mut uniforms: ResMut<ViewUniforms>,
    mut prepared: ResMut<PreparedLights>,
    mut draws: ResMut<DrawList>,
    mut stats: ResMut<FrameStats>,
    mut reported: ResMut<ReportedInvalid>,
) {
    let mut camera = None;
    for (entity, cam) in &cameras {
        match cam.validate() {
            Ok(()) if camera.is_none_or(|(e, _)| entity < e) => camera = Some((entity, *cam)),
            Ok(()) => {}
            Err(e) => report(&mut reported, entity, &e),
        }
    }
    prepared.has_camera = camera.is_some();
    let cam = camera.map_or_else(crate::core::scene::default_camera, |c| c.1);
    let cull = settings.skip == SkipMode::WhenUnneeded;

    let mut sorted: Vec<_> = lights
        .iter()
        .filter(|(entity, light, _)| match light.validate() {
            Ok(()) => true,
            Err(e) => {
                report(&mut reported, *entity, &e);
                false
            }
        })
        .collect();
    // Spawn order (the entity index), so the lights beyond the limit are the last spawned.
    sorted.sort_by_key(|(e, _, _)| e.index_u32());
    let unshaded = sorted.len().saturating_sub(MAX_LIGHTS) as u32;
    let mut unmapped = 0u32;
    let mut gpu_lights = GpuLights::zeroed();
    prepared.shadow_layers.clear();
    for (slot, (_, light, global)) in sorted.iter().take(MAX_LIGHTS).enumerate() {
        let position = global.translation();
        let mut layer = -1;
        let mut clip = Mat4::IDENTITY;
        if light.casts_shadow {
            clip = math::light_clip_from_world(position, &light.shadow_box);
            let planes = frustum_planes(clip);
            let inside = |d: &DrawItem| sphere_in_frustum(&planes, d.centre, d.radius);
            let needs_map = !cull
                || (draws.items.iter().any(|d| d.casts_shadow && inside(d))
                    && draws.items.iter().any(|d| d.in_view && inside(d)));
            layer = -2;
            unmapped += u32::from(needs_map && prepared.shadow_layers.len() == MAX_SHADOW_LIGHTS);
            if needs_map && prepared.shadow_layers.len() < MAX_SHADOW_LIGHTS {
                let k = prepared.shadow_layers.len();
                layer = k as i32;
                prepared.shadow_layers.push(clip);
                for d in draws.items.iter_mut() {
                    if d.casts_shadow && (!cull || inside(d)) {
                        d.shadow_layers |= 1 << k;
                    }
                }
            }
        }
        gpu_lights[slot] = GpuLight {
            clip_from_world: clip,
            position: position.extend(1.0),
            radiance: (light.color * light.intensity).extend(0.0),
            ambient: (light.color * light.ambient).extend(0.0),
            shadow_layer: layer,
            _pad0: 0,
            _pad1: 0,
            _pad2: 0,
        };
    }
    prepared.count = sorted.len().min(MAX_LIGHTS) as u32;
    stats.lights_unshaded = unshaded;
    stats.shadows_unmapped = unmapped;
    if (unshaded, unmapped) != reported.1 {
        reported.1 = (unshaded, unmapped);
        if unshaded > 0 {
            log::error!(
                "{} lights in the scene, more than the {MAX_LIGHTS} the engine shades: the {unshaded} \
                 after the first {MAX_LIGHTS} (by entity index) are not shaded",
                sorted.len()
            );
        }
        if unmapped > 0 {
            log::error!(
                "{unmapped} shadow-casting lights need a shadow map beyond the {MAX_SHADOW_LIGHTS} the engine \
                 has: they are shaded without one (only the outside-the-box rule applies)"
            );
        }
    }

    // The phase only matters when the ripple is on: otherwise it stays 0 and
    // time alone never causes an upload.
    let phase = if ripple.amplitude != 0.0 {
        ripple_phase(time.seconds, ripple.speed)
    } else {
        0.0
    };
    let view = GpuView {
        clip_from_world: math::camera_clip_from_world(&cam, target.aspect()),
        eye: cam.eye.extend(1.0),
        ripple_amplitude: ripple.amplitude,
        ripple_frequency: ripple.frequency,
        ripple_phase: phase,
        noise_scale: ripple.noise_scale,
        light_count: prepared.count,
        shadow_factor: shadow.factor.clamp(0.0, 1.0),
        _pad0: 0,
        _pad1: 0,
    };
    let force = !cull;
    if force
        || uniforms
            .last_view
            .is_none_or(|v| bytemuck::bytes_of(&v) != bytemuck::bytes_of(&view))
    {
        ctx.queue.write_buffer(&uniforms.view, 0, bytemuck::bytes_of(&view));
        stats.bytes_uploaded += std::mem::size_of::<GpuView>() as u64;
        uniforms.last_view = Some(view);
    }
    if force
        || uniforms
            .last_lights
            .is_none_or(|l| bytemuck::bytes_of(&l) != bytemuck::bytes_of(&gpu_lights))
    {
        ctx.queue
            .write_buffer(&uniforms.lights, 0, bytemuck::bytes_of(&gpu_lights));
        stats.bytes_uploaded += std::mem::size_of::<GpuLights>() as u64;
        uniforms.last_lights = Some(gpu_lights);
    }
}
