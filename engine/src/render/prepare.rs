//! Prepare systems: turn components into `Gpu*` structs and upload what
//! changed, build the frame's draw list with culling, and assign shadow map
//! layers to the lights that need one. Gameplay data stays in components;
//! what the passes read lives in the resources here.

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use bytemuck::Zeroable;
use glam::{Mat4, Vec3, Vec4};

use super::bindings;
use super::context::GpuContext;
use super::frame::{FrameStats, FrameTarget};
use super::gpu_types::*;
use super::meshes::{MeshCache, MeshKey};
use super::{RenderSettings, SkipMode};
use crate::core::components::*;
use crate::core::math;
use crate::core::mesh;
use crate::core::time::{Time, ripple_phase};

/// One object to draw this frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawItem {
    /// Which mesh.
    pub mesh: MeshKey,
    /// Index of its `GpuObject` in [`ObjectUniforms`].
    pub object_index: u32,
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
    /// Bounding sphere radius.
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

/// Uniform buffers of the view and lights (lit pass group 0, bindings 0 and 1),
/// with the values last uploaded, so unchanged ones are not uploaded again.
#[derive(Resource)]
pub struct ViewUniforms {
    /// `GpuView`.
    pub view: wgpu::Buffer,
    /// `GpuLights`.
    pub lights: wgpu::Buffer,
    last_view: Option<GpuView>,
    last_lights: Option<GpuLights>,
}

/// All objects' `GpuObject`s in one dynamic-offset uniform buffer.
#[derive(Resource)]
pub struct ObjectUniforms {
    /// Layout of group 1, shared by the shadow and lit pipelines.
    pub layout: wgpu::BindGroupLayout,
    /// The buffer, `capacity × UNIFORM_STRIDE` bytes.
    pub buffer: wgpu::Buffer,
    /// Bind group over it.
    pub bind_group: wgpu::BindGroup,
    /// How many objects fit.
    pub capacity: u32,
    /// Entities in buffer order as last uploaded.
    uploaded: Vec<Entity>,
}

/// Entities already reported as invalid, so each is logged once, not every frame.
#[derive(Resource, Default)]
pub struct ReportedInvalid(HashSet<Entity>);

impl ObjectUniforms {
    /// Creates the layout and an initial buffer.
    pub fn new(ctx: &GpuContext) -> Self {
        let layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("object layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: bindings::object::OBJECT,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<GpuObject>() as u64),
                },
                count: None,
            }],
        });
        let (buffer, bind_group) = Self::allocate(ctx, &layout, 16);
        Self {
            layout,
            buffer,
            bind_group,
            capacity: 16,
            uploaded: Vec::new(),
        }
    }

    fn allocate(ctx: &GpuContext, layout: &wgpu::BindGroupLayout, capacity: u32) -> (wgpu::Buffer, wgpu::BindGroup) {
        let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("objects"),
            size: u64::from(capacity) * UNIFORM_STRIDE,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("objects"),
            layout,
            entries: &[wgpu::BindGroupEntry {
                binding: bindings::object::OBJECT,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(std::mem::size_of::<GpuObject>() as u64),
                }),
            }],
        });
        (buffer, bind_group)
    }

    /// The dynamic offset of object `index`.
    pub fn offset(index: u32) -> u32 {
        (u64::from(index) * UNIFORM_STRIDE) as u32
    }
}

impl ViewUniforms {
    /// Creates both buffers.
    pub fn new(ctx: &GpuContext) -> Self {
        let make = |label, size: usize| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        Self {
            view: make("view", std::mem::size_of::<GpuView>()),
            lights: make("lights", std::mem::size_of::<GpuLights>()),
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
    &'static S,
    Ref<'static, Material>,
    Ref<'static, GlobalTransform>,
    Has<ShadowCaster>,
);

/// Builds the draw list (with frustum culling against the camera) and uploads
/// the `GpuObject` of every object that changed, or all of them when the list
/// itself changed; builds meshes not built yet. Invalid entities are skipped
/// and logged once.
#[allow(clippy::too_many_arguments)]
pub fn prepare_objects(
    ctx: Res<GpuContext>,
    ripple: Res<Ripple>,
    settings: Res<RenderSettings>,
    target: Res<FrameTarget>,
    cameras: Query<(Entity, &Camera)>,
    spheres: Query<Drawable<Sphere>>,
    planes: Query<Drawable<Plane>>,
    mut meshes: ResMut<MeshCache>,
    mut objects: ResMut<ObjectUniforms>,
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

    struct Found {
        entity: Entity,
        key: MeshKey,
        object: GpuObject,
        changed: bool,
        ripple: bool,
        caster: bool,
        centre: Vec3,
        radius: f32,
    }
    let mut found: Vec<Found> = Vec::new();
    let mut add = |entity, key, material: &Ref<Material>, global: &Ref<GlobalTransform>, caster, radius: f32| {
        found.push(Found {
            entity,
            key,
            object: gpu_object(global.world_from_local, material),
            changed: material.is_changed() || global.is_changed(),
            ripple: material.ripple && ripple_on,
            caster,
            centre: global.translation(),
            radius,
        });
    };
    for (entity, sphere, material, global, caster) in &spheres {
        let key = MeshKey::Sphere {
            radius_bits: sphere.radius.to_bits(),
            lat: sphere.lat_bands,
            lon: sphere.lon_bands,
        };
        match material
            .validate()
            .and_then(|()| meshes.ensure(&ctx, key, stats.frame, || mesh::sphere_mesh(sphere)))
        {
            Ok(bytes) => {
                stats.bytes_uploaded += bytes;
                stats.resources_created += 2 * u32::from(bytes > 0);
                add(entity, key, &material, &global, caster, sphere.radius);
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
            .and_then(|()| meshes.ensure(&ctx, key, stats.frame, || mesh::plane_mesh(plane)))
        {
            Ok(bytes) => {
                stats.bytes_uploaded += bytes;
                stats.resources_created += 2 * u32::from(bytes > 0);
                add(entity, key, &material, &global, caster, plane.half_extent.length());
            }
            Err(e) => report(&mut reported, entity, &e),
        }
    }
    found.sort_by_key(|f| f.entity);
    meshes.evict_unused(stats.frame);

    let needed = found.len() as u32;
    let mut upload_all = !cull;
    if needed > objects.capacity {
        let capacity = needed.next_power_of_two();
        let (buffer, bind_group) = ObjectUniforms::allocate(&ctx, &objects.layout, capacity);
        objects.buffer = buffer;
        objects.bind_group = bind_group;
        objects.capacity = capacity;
        stats.resources_created += 1;
        upload_all = true;
    }
    if objects.uploaded.len() != found.len() || objects.uploaded.iter().zip(&found).any(|(e, f)| *e != f.entity) {
        upload_all = true;
    }
    draws.items.clear();
    objects.uploaded.clear();
    for (i, f) in found.into_iter().enumerate() {
        if upload_all || f.changed {
            ctx.queue.write_buffer(
                &objects.buffer,
                u64::from(ObjectUniforms::offset(i as u32)),
                bytemuck::bytes_of(&f.object),
            );
            stats.bytes_uploaded += std::mem::size_of::<GpuObject>() as u64;
        }
        let in_view = !cull
            || planes_of_view
                .as_ref()
                .is_none_or(|p| sphere_in_frustum(p, f.centre, f.radius));
        stats.culled += u32::from(!in_view);
        objects.uploaded.push(f.entity);
        draws.items.push(DrawItem {
            mesh: f.key,
            object_index: i as u32,
            ripple: f.ripple,
            casts_shadow: f.caster,
            in_view,
            shadow_layers: 0,
            centre: f.centre,
            radius: f.radius,
            entity: f.entity,
        });
    }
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
    sorted.sort_by_key(|(e, _, _)| *e);
    if sorted.len() > MAX_LIGHTS && reported.0.insert(Entity::PLACEHOLDER) {
        log::warn!(
            "{} lights in the scene; only the first {MAX_LIGHTS} are shaded",
            sorted.len()
        );
    }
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
        gpu_lights.items[slot] = GpuLight {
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

/// Records one draw of `item` (bind group 1 and buffers) into `pass`.
pub fn draw_item(
    pass: &mut wgpu::RenderPass<'_>,
    item: &DrawItem,
    meshes: &MeshCache,
    objects: &ObjectUniforms,
    stats: &mut FrameStats,
) {
    let Some(mesh) = meshes.get(&item.mesh) else {
        return;
    };
    pass.set_bind_group(
        bindings::group::OBJECT,
        &objects.bind_group,
        &[ObjectUniforms::offset(item.object_index)],
    );
    pass.set_vertex_buffer(0, mesh.vertices.slice(..));
    pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
    pass.draw_indexed(0..mesh.index_count, 0, 0..1);
    stats.draws += 1;
    stats.triangles += u64::from(mesh.index_count / 3);
}
