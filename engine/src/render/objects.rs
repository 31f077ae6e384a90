//! [`PrepareSet::Objects`](super::PrepareSet::Objects): the frame's
//! [`DrawList`] — every valid sphere and plane with its mesh (level of detail
//! chosen; none for a sphere drawn exactly), its bounds and whether it is in view — and every drawn object's
//! [`GpuObject`] in one storage buffer (group 1 of the shadow and lit
//! pipelines), at a slot that stays the object's for as long as it is drawn.
//!
//! Every drawable is prepared in parallel (bounds, culling, level of detail
//! or the exact mode, its `GpuObject`); slots are then claimed by entity
//! index, with no hashing. Only the objects that changed are written, as few
//! writes as there are runs of adjacent changed slots; slots of despawned
//! objects are reused. A CPU mirror keeps the buffer rebuildable when it grows.

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use glam::{Mat4, Vec3};

use super::bindings;
use super::context::GpuContext;
use super::data::{FrameCount, RenderSettings, Work};
use super::draw_list::{DrawItem, DrawList, MeshKey};
use super::gpu_types::GpuObject;
use super::lod::{self, LodSettings};
use super::upload;
use super::view::PreparedView;
use crate::core::components::*;
use crate::core::math::{sphere_in_frustum, sphere_quad_clears_near_plane};

fn gpu_object(world_from_local: Mat4, material: &Material) -> GpuObject {
    GpuObject {
        world_from_local,
        base_color: material.base_color.extend(1.0),
        roughness: material.roughness,
        metallic: material.metallic,
        pad_a: 0.0,
        pad_b: 0.0,
    }
}

/// Whether the upper 3 × 3 of `m` scales every axis alike (to 1 part in
/// 10⁴), so a unit sphere stays a sphere: what an exact sphere needs.
fn uniform_scale(m: &Mat4) -> bool {
    let lengths = [m.x_axis, m.y_axis, m.z_axis].map(|a| a.truncate().length());
    let (lo, hi) = (lengths.iter().copied().fold(f32::MAX, f32::min), max_scale(m));
    hi - lo <= 1e-4 * hi
}

/// Largest scale of the upper 3 × 3 of `m`: what a local length becomes at most.
fn max_scale(m: &Mat4) -> f32 {
    m.x_axis
        .truncate()
        .length()
        .max(m.y_axis.truncate().length())
        .max(m.z_axis.truncate().length())
}

/// What `prepare_objects` reads of a drawable shape `S`, with change ticks.
type Drawable<S> = (
    Entity,
    Ref<'static, S>,
    Ref<'static, Material>,
    Ref<'static, GlobalTransform>,
    Has<ShadowCaster>,
);

/// What the draw list is built from, besides the shapes.
#[derive(bevy_ecs::system::SystemParam)]
pub struct ObjectInputs<'w> {
    ctx: Res<'w, GpuContext>,
    frame: Res<'w, FrameCount>,
    ripple: Res<'w, Ripple>,
    settings: Res<'w, RenderSettings>,
    lod: Res<'w, LodSettings>,
    mode: Res<'w, SphereMode>,
    view: Res<'w, PreparedView>,
}

/// One drawable's part of the frame, computed in parallel: its draw item
/// (all but the slot), its GPU object, whether that changed, or why it is
/// not drawn.
enum Prepared {
    Drawn {
        item: DrawItem,
        object: GpuObject,
        changed: bool,
    },
    Invalid(Entity, crate::error::SceneError),
}

/// Drawables per parallel task.
const CHUNK: usize = 2048;

/// Maps `f` over `items`, in parallel (chunks of [`CHUNK`]) when there are
/// more than one chunk's worth, in order.
fn map_in_parallel<T: Sync, U: Send + 'static>(items: &[T], f: impl Fn(&T) -> U + Sync) -> Vec<U> {
    if items.len() <= CHUNK {
        return items.iter().map(f).collect();
    }
    let f = &f;
    bevy_tasks::ComputeTaskPool::get()
        .scope(|scope| {
            for chunk in items.chunks(CHUNK) {
                scope.spawn(async move { chunk.iter().map(f).collect::<Vec<U>>() });
            }
        })
        .into_iter()
        .flatten()
        .collect()
}

/// Builds the draw list (frustum culling against the camera, LOD bands or
/// the exact mode for spheres) and stores every object in [`ObjectBuffer`],
/// uploading only those that changed (all of them when nothing is skipped).
/// Each drawable is prepared in parallel; slots are then claimed in one pass,
/// by entity index (no hashing). Invalid entities are skipped and reported once.
pub fn prepare_objects(
    inputs: ObjectInputs,
    spheres: Query<Drawable<Sphere>>,
    planes: Query<Drawable<Plane>>,
    mut objects: ResMut<ObjectBuffer>,
    mut draws: ResMut<DrawList>,
    mut reported: Local<HashSet<Entity>>,
    mut work: MessageWriter<Work>,
) {
    let ripple_on = inputs.ripple.amplitude != 0.0;
    let cull = !inputs.settings.skip.forced();
    let view = &inputs.view;
    let camera = view.camera.map(|(_, c)| c);
    let exact_mode = *inputs.mode == SphereMode::Exact;
    let frame = inputs.frame.0;
    let item = |entity, mesh, world_from_local: Mat4, material: &Material, caster, radius| {
        let centre = world_from_local.w_axis.truncate();
        DrawItem {
            mesh,
            slot: 0,
            ripple: material.ripple && ripple_on,
            casts_shadow: caster,
            in_view: !cull || camera.is_none() || sphere_in_frustum(&view.frustum, centre, radius),
            centre,
            radius,
            entity,
        }
    };
    let sphere_list: Vec<_> = spheres.iter().collect();
    let mut prepared = map_in_parallel(&sphere_list, |(entity, sphere, material, global, caster)| {
        if let Err(e) = material.validate().and_then(|()| sphere.validate()) {
            return Prepared::Invalid(*entity, e);
        }
        let m = &global.world_from_local;
        let radius = sphere.radius * max_scale(m);
        let exact = exact_mode
            && camera.is_some_and(|c| sphere_quad_clears_near_plane(&c, global.translation(), radius))
            && uniform_scale(m);
        let mesh = if exact {
            MeshKey::SphereExact
        } else {
            let distance = camera.map_or(0.0, |c| f64::from((global.translation() - c.eye).length() - radius));
            let (lat, lon) = lod::bands_for(sphere, distance, view.pixels_per_unit_at_one, &inputs.lod);
            MeshKey::Sphere { lat, lon }
        };
        let world_from_local = *m * Mat4::from_scale(Vec3::splat(sphere.radius));
        Prepared::Drawn {
            item: item(*entity, mesh, world_from_local, material, *caster, radius),
            object: gpu_object(world_from_local, material),
            changed: sphere.is_changed() || global.is_changed() || material.is_changed(),
        }
    });
    prepared.extend(planes.iter().map(|(entity, plane, material, global, caster)| {
        if let Err(e) = material.validate().and_then(|()| plane.validate()) {
            return Prepared::Invalid(entity, e);
        }
        let m = global.world_from_local;
        let mesh = MeshKey::Plane {
            x_bits: plane.half_extent.x.to_bits(),
            z_bits: plane.half_extent.y.to_bits(),
        };
        let radius = plane.half_extent.length() * max_scale(&m);
        Prepared::Drawn {
            item: item(entity, mesh, m, &material, caster, radius),
            object: gpu_object(m, &material),
            changed: plane.is_changed() || global.is_changed() || material.is_changed(),
        }
    }));
    draws.items.clear();
    draws.items.reserve(prepared.len());
    for p in prepared {
        match p {
            Prepared::Drawn {
                mut item,
                object,
                changed,
            } => {
                item.slot = objects.claim(item.entity, frame, || object, changed);
                draws.items.push(item);
            }
            Prepared::Invalid(entity, e) => {
                if reported.insert(entity) {
                    log::error!("entity {entity} is not drawn: {e}");
                }
            }
        }
    }
    draws.items.sort_unstable_by_key(|d| d.entity);
    let mut done = objects.finish_frame(&inputs.ctx, frame, !cull);
    done.culled = draws.items.iter().filter(|d| !d.in_view).count() as u32;
    done.send(&mut work);
}

/// Slots the buffer starts with.
const INITIAL_CAPACITY: u32 = 64;

/// The objects storage buffer and the slot of each entity in it.
#[derive(Resource)]
pub struct ObjectBuffer {
    /// Layout of group 1, shared by the shadow and lit pipelines.
    pub layout: wgpu::BindGroupLayout,
    /// The buffer, `capacity` objects.
    pub buffer: wgpu::Buffer,
    /// Bind group over all of it.
    pub bind_group: wgpu::BindGroup,
    /// How many objects fit.
    pub capacity: u32,
    /// Per entity index, its slot + 1 (0: none).
    slot_of_index: Vec<u32>,
    /// Per slot, the entity holding it (`None` when free).
    owner: Vec<Option<Entity>>,
    /// Slots held.
    held: usize,
    free: Vec<u32>,
    /// CPU copy of every slot.
    mirror: Vec<GpuObject>,
    /// Frame each slot was last claimed in.
    claimed: Vec<u64>,
    /// Slots written this frame, not yet uploaded.
    dirty: Vec<u32>,
}

impl ObjectBuffer {
    /// Creates the layout and an initial buffer.
    pub fn new(ctx: &GpuContext) -> Self {
        let layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("objects layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: bindings::object::OBJECTS,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: true },
                    has_dynamic_offset: false,
                    min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<GpuObject>() as u64),
                },
                count: None,
            }],
        });
        let (buffer, bind_group) = Self::allocate(ctx, &layout, INITIAL_CAPACITY);
        Self {
            layout,
            buffer,
            bind_group,
            capacity: INITIAL_CAPACITY,
            slot_of_index: Vec::new(),
            owner: Vec::new(),
            held: 0,
            free: Vec::new(),
            mirror: Vec::new(),
            claimed: Vec::new(),
            dirty: Vec::new(),
        }
    }

    fn allocate(ctx: &GpuContext, layout: &wgpu::BindGroupLayout, capacity: u32) -> (wgpu::Buffer, wgpu::BindGroup) {
        let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("objects"),
            size: u64::from(capacity) * std::mem::size_of::<GpuObject>() as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("objects"),
            layout,
            entries: &[wgpu::BindGroupEntry {
                binding: bindings::object::OBJECTS,
                resource: buffer.as_entire_binding(),
            }],
        });
        (buffer, bind_group)
    }

    /// Objects held.
    pub fn len(&self) -> usize {
        self.held
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.held == 0
    }

    /// The slot `entity` holds, if any.
    fn slot_of(&self, entity: Entity) -> Option<u32> {
        let plus_one = *self.slot_of_index.get(entity.index_u32() as usize)?;
        let slot = plus_one.checked_sub(1)?;
        (self.owner[slot as usize] == Some(entity)).then_some(slot)
    }

    /// The slot of `entity` for `frame`, with `object` stored there when the
    /// slot is new or `changed`. Each entity should be claimed once a frame.
    pub fn claim(&mut self, entity: Entity, frame: u64, object: impl FnOnce() -> GpuObject, changed: bool) -> u32 {
        let (slot, fresh) = match self.slot_of(entity) {
            Some(slot) => (slot, false),
            None => {
                let slot = self.free.pop().unwrap_or_else(|| {
                    self.mirror.push(bytemuck::Zeroable::zeroed());
                    self.claimed.push(0);
                    self.owner.push(None);
                    (self.mirror.len() - 1) as u32
                });
                let index = entity.index_u32() as usize;
                if self.slot_of_index.len() <= index {
                    self.slot_of_index.resize(index + 1, 0);
                }
                self.slot_of_index[index] = slot + 1;
                self.owner[slot as usize] = Some(entity);
                self.held += 1;
                (slot, true)
            }
        };
        self.claimed[slot as usize] = frame;
        if fresh || changed {
            self.mirror[slot as usize] = object();
            self.dirty.push(slot);
        }
        slot
    }

    /// Frees the slots not claimed in `frame`, grows the buffer if needed,
    /// and uploads the changed slots (all of them with `upload_all`).
    pub fn finish_frame(&mut self, ctx: &GpuContext, frame: u64, upload_all: bool) -> Work {
        for (slot, owner) in self.owner.iter_mut().enumerate() {
            if let Some(entity) = *owner
                && self.claimed[slot] != frame
            {
                *owner = None;
                let index = entity.index_u32() as usize;
                if self.slot_of_index[index] == slot as u32 + 1 {
                    self.slot_of_index[index] = 0;
                }
                self.free.push(slot as u32);
                self.held -= 1;
            }
        }
        let mut work = Work::default();
        let mut upload_all = upload_all;
        let needed = self.mirror.len() as u32;
        if needed > self.capacity {
            let capacity = needed.next_power_of_two();
            let (buffer, bind_group) = Self::allocate(ctx, &self.layout, capacity);
            self.buffer = buffer;
            self.bind_group = bind_group;
            self.capacity = capacity;
            work.resources_created += 1;
            upload_all = true;
        }
        let size = std::mem::size_of::<GpuObject>() as u64;
        if upload_all {
            work += upload::write_range(ctx, &self.buffer, 0, &self.mirror);
        } else {
            self.dirty.sort_unstable();
            self.dirty.dedup();
            let mut i = 0;
            while i < self.dirty.len() {
                let start = self.dirty[i];
                let mut end = start + 1;
                while i + 1 < self.dirty.len() && self.dirty[i + 1] == end {
                    end += 1;
                    i += 1;
                }
                let run = &self.mirror[start as usize..end as usize];
                work += upload::write_range(ctx, &self.buffer, u64::from(start) * size, run);
                i += 1;
            }
        }
        self.dirty.clear();
        work
    }
}
