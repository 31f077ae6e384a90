//! Prepare systems: turn components into `Gpu*` structs and upload them, and
//! build the frame's draw list. Gameplay data stays in components; what the
//! passes read lives in the resources here.

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use bytemuck::Zeroable;
use glam::Mat4;

use super::bindings;
use super::context::GpuContext;
use super::frame::{FrameStats, FrameTarget};
use super::gpu_types::*;
use super::meshes::{MeshCache, MeshKey};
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
    /// Triangles in its mesh.
    pub triangles: u32,
    /// The entity it came from.
    pub entity: Entity,
}

/// This frame's objects, in a stable order (by entity).
#[derive(Resource, Debug, Default)]
pub struct DrawList {
    /// Objects to draw.
    pub items: Vec<DrawItem>,
}

/// The shadow-casting lights of this frame, one per shadow map layer.
#[derive(Resource, Debug, Default)]
pub struct PreparedLights {
    /// Light clip-from-world per layer.
    pub shadow_layers: Vec<Mat4>,
    /// Lights shaded this frame.
    pub count: u32,
    /// Whether a camera was found.
    pub has_camera: bool,
}

/// Uniform buffers of the view and lights (lit pass group 0, bindings 0 and 1).
#[derive(Resource)]
pub struct ViewUniforms {
    /// `GpuView`.
    pub view: wgpu::Buffer,
    /// `GpuLights`.
    pub lights: wgpu::Buffer,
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
    staging: Vec<u8>,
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
            staging: Vec::new(),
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
        }
    }
}

/// Uploads the camera, ripple and every light (up to [`MAX_LIGHTS`]), and
/// assigns shadow map layers to casting lights (up to [`MAX_SHADOW_LIGHTS`]).
#[allow(clippy::too_many_arguments)]
pub fn prepare_view_and_lights(
    ctx: Res<GpuContext>,
    target: Res<FrameTarget>,
    time: Res<Time>,
    ripple: Res<Ripple>,
    shadow: Res<ShadowSettings>,
    cameras: Query<(Entity, &Camera)>,
    lights: Query<(Entity, &PointLight, &GlobalTransform)>,
    uniforms: Res<ViewUniforms>,
    mut prepared: ResMut<PreparedLights>,
    mut stats: ResMut<FrameStats>,
    mut reported: ResMut<ReportedInvalid>,
) {
    let mut camera = None;
    for (entity, cam) in &cameras {
        match cam.validate() {
            Ok(()) => {
                if camera.is_none() {
                    camera = Some(*cam);
                }
            }
            Err(e) => report(&mut reported, entity, &e),
        }
    }
    prepared.has_camera = camera.is_some();
    let cam = camera.unwrap_or_else(crate::core::scene::default_camera);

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
        if light.casts_shadow && prepared.shadow_layers.len() < MAX_SHADOW_LIGHTS {
            clip = math::light_clip_from_world(position, &light.shadow_box);
            layer = prepared.shadow_layers.len() as i32;
            prepared.shadow_layers.push(clip);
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

    let view = GpuView {
        clip_from_world: math::camera_clip_from_world(&cam, target.aspect()),
        eye: cam.eye.extend(1.0),
        ripple_amplitude: ripple.amplitude,
        ripple_frequency: ripple.frequency,
        ripple_phase: ripple_phase(time.seconds, ripple.speed),
        noise_scale: ripple.noise_scale,
        light_count: prepared.count,
        shadow_factor: shadow.factor.clamp(0.0, 1.0),
        _pad0: 0,
        _pad1: 0,
    };
    ctx.queue.write_buffer(&uniforms.view, 0, bytemuck::bytes_of(&view));
    ctx.queue
        .write_buffer(&uniforms.lights, 0, bytemuck::bytes_of(&gpu_lights));
    stats.bytes_uploaded += (std::mem::size_of::<GpuView>() + std::mem::size_of::<GpuLights>()) as u64;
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

/// Builds the draw list and uploads every object's `GpuObject`; builds meshes
/// not built yet. Invalid spheres, planes or materials are skipped and logged once.
#[allow(clippy::too_many_arguments)]
pub fn prepare_objects(
    ctx: Res<GpuContext>,
    ripple: Res<Ripple>,
    spheres: Query<(Entity, &Sphere, &Material, &GlobalTransform, Has<ShadowCaster>)>,
    planes: Query<(Entity, &Plane, &Material, &GlobalTransform, Has<ShadowCaster>)>,
    mut meshes: ResMut<MeshCache>,
    mut objects: ResMut<ObjectUniforms>,
    mut draws: ResMut<DrawList>,
    mut stats: ResMut<FrameStats>,
    mut reported: ResMut<ReportedInvalid>,
) {
    let ripple_on = ripple.amplitude != 0.0;
    let mut found: Vec<(Entity, MeshKey, GpuObject, bool, bool)> = Vec::new();
    for (entity, sphere, material, global, caster) in &spheres {
        let key = MeshKey::Sphere {
            radius_bits: sphere.radius.to_bits(),
            lat: sphere.lat_bands,
            lon: sphere.lon_bands,
        };
        match material
            .validate()
            .and_then(|()| meshes.ensure(&ctx, key, || mesh::sphere_mesh(sphere)))
        {
            Ok(bytes) => {
                stats.bytes_uploaded += bytes;
                stats.resources_created += 2 * u32::from(bytes > 0);
                found.push((
                    entity,
                    key,
                    gpu_object(global.world_from_local, material),
                    material.ripple && ripple_on,
                    caster,
                ));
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
            .and_then(|()| meshes.ensure(&ctx, key, || mesh::plane_mesh(plane)))
        {
            Ok(bytes) => {
                stats.bytes_uploaded += bytes;
                stats.resources_created += 2 * u32::from(bytes > 0);
                found.push((
                    entity,
                    key,
                    gpu_object(global.world_from_local, material),
                    material.ripple && ripple_on,
                    caster,
                ));
            }
            Err(e) => report(&mut reported, entity, &e),
        }
    }
    found.sort_by_key(|f| f.0);

    let needed = found.len() as u32;
    if needed > objects.capacity {
        let capacity = needed.next_power_of_two();
        let (buffer, bind_group) = ObjectUniforms::allocate(&ctx, &objects.layout, capacity);
        objects.buffer = buffer;
        objects.bind_group = bind_group;
        objects.capacity = capacity;
        stats.resources_created += 1;
    }
    let stride = UNIFORM_STRIDE as usize;
    let mut staging = std::mem::take(&mut objects.staging);
    staging.clear();
    staging.resize(found.len() * stride, 0);
    draws.items.clear();
    for (i, (entity, key, object, ripple, casts_shadow)) in found.into_iter().enumerate() {
        staging[i * stride..i * stride + std::mem::size_of::<GpuObject>()].copy_from_slice(bytemuck::bytes_of(&object));
        let triangles = meshes.get(&key).map_or(0, |m| m.index_count / 3);
        draws.items.push(DrawItem {
            mesh: key,
            object_index: i as u32,
            ripple,
            casts_shadow,
            triangles,
            entity,
        });
    }
    if !staging.is_empty() {
        ctx.queue.write_buffer(&objects.buffer, 0, &staging);
        stats.bytes_uploaded += staging.len() as u64;
    }
    objects.staging = staging;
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
