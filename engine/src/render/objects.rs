//! [`PrepareSet::Objects`](super::PrepareSet::Objects): the frame's
//! [`DrawList`] — every valid sphere and plane with its mesh (level of detail
//! chosen; none for a sphere drawn exactly), its bounds and whether it is in
//! view — and every drawn object's [`GpuObject`] in one storage buffer
//! (group 1 of the shadow and lit pipelines).
//!
//! An object's slot is its position in the query's order (planes, then
//! spheres), which stays the same from frame to frame until an entity comes
//! or goes: no table, no hashing, no sorting. Every drawable is prepared in
//! parallel (bounds, culling, level of detail or the exact mode, whether it
//! changed); the changed slots' objects are then computed again, in
//! parallel, straight into wgpu's staging memory (`write_buffer_with`), as
//! one write per run of adjacent changed slots (a slot changes with its
//! object, or when it holds another entity than last frame) — one write
//! for all of them when most changed.
//! [`DrawList::membership_changed`] tells the batches whether what is drawn,
//! with which mesh and where, differs from the last frame.

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use glam::{Mat4, Vec3};

use super::bindings;
use super::context::GpuContext;
use super::data::{RenderSettings, Work};
use super::draw_list::{DrawItem, DrawList, MeshKey};
use super::gpu_types::GpuObject;
use super::lod::{self, LodSettings};
use super::parallel::{self, CHUNK};
use super::upload;
use super::view::PreparedView;
use crate::core::components::*;
use crate::core::math::{QuadNearTest, sphere_in_frustum};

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

/// The largest scale of the upper 3 × 3 of `m` (what a local length becomes
/// at most), and whether it scales every axis alike (to 1 part in 10⁴), so a
/// unit sphere stays a sphere: what an exact sphere needs. One square root:
/// hi − lo ≤ 10⁻⁴·hi is lo² ≥ (1 − 10⁻⁴)²·hi² for lengths.
fn axis_scale(m: &Mat4) -> (f32, bool) {
    let [x, y, z] = [m.x_axis, m.y_axis, m.z_axis].map(|a| a.truncate().length_squared());
    let (hi2, lo2) = (x.max(y).max(z), x.min(y).min(z));
    const SAME: f32 = (1.0 - 1e-4) * (1.0 - 1e-4);
    (hi2.sqrt(), lo2 >= SAME * hi2)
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
    ripple: Res<'w, Ripple>,
    settings: Res<'w, RenderSettings>,
    lod: Res<'w, LodSettings>,
    mode: Res<'w, SphereMode>,
    view: Res<'w, PreparedView>,
}

/// One drawable's part of the frame, computed in parallel: its draw item,
/// whether its object changed, or why it is not drawn.
enum Prepared {
    Drawn { item: DrawItem, changed: bool },
    Invalid(Entity, crate::error::SceneError),
}

/// What [`prepare_objects`] keeps from frame to frame besides the buffers:
/// the prepared drawables' list and their change flags (their memory
/// allocated once, not per frame) and the entities already reported as not
/// drawn (each is logged once).
#[derive(Default)]
pub struct PrepareMemory {
    prepared: Vec<Prepared>,
    changed: Vec<bool>,
    reported: HashSet<Entity>,
}

/// What of a slot the batches group by: the slot is drawn, with this mesh
/// and variant, in view or not, casting or not. Compared with the last
/// frame's to tell whether the batches must be rebuilt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Membership {
    drawn: bool,
    mesh: MeshKey,
    ripple: bool,
    in_view: bool,
    casts_shadow: bool,
}

impl Membership {
    const NOT_DRAWN: Self = Self {
        drawn: false,
        mesh: MeshKey::SphereExact,
        ripple: false,
        in_view: false,
        casts_shadow: false,
    };

    fn of(p: &Prepared) -> Self {
        match p {
            Prepared::Drawn { item, .. } => Self {
                drawn: true,
                mesh: item.mesh,
                ripple: item.ripple,
                in_view: item.in_view,
                casts_shadow: item.casts_shadow,
            },
            Prepared::Invalid(..) => Self::NOT_DRAWN,
        }
    }
}

/// Writes the objects of slots `first..first + count` into `bytes` (their
/// place in the staging memory), `object_at(slot)` each, in parallel
/// chunks of [`CHUNK`] slots when there are more.
fn fill_in_parallel(
    bytes: wgpu::WriteOnly<'_, [u8]>,
    first: usize,
    count: usize,
    object_at: &(impl Fn(usize) -> GpuObject + Sync),
) {
    const STRIDE: usize = std::mem::size_of::<GpuObject>();
    fn fill(mut w: wgpu::WriteOnly<'_, [u8]>, slots: std::ops::Range<usize>, object_at: &impl Fn(usize) -> GpuObject) {
        for slot in slots {
            let (one, rest) = w.split_at(STRIDE);
            let mut one = one;
            one.copy_from_slice(bytemuck::bytes_of(&object_at(slot)));
            w = rest;
        }
    }
    if count <= CHUNK {
        fill(bytes, first..first + count, object_at);
        return;
    }
    // Whole chunks as arrays (a sized write-only view can go to another
    // thread; a slice's cannot), the remainder here.
    let (whole, rest) = bytes.into_chunks::<{ CHUNK * STRIDE }>();
    let tail = first + whole.len() * CHUNK;
    bevy_tasks::ComputeTaskPool::get().scope(|scope| {
        for (k, piece) in whole.into_iter().enumerate() {
            let start = first + k * CHUNK;
            scope.spawn(async move { fill(piece.into(), start..start + CHUNK, object_at) });
        }
        fill(rest, tail..first + count, object_at);
    });
}

/// Builds the draw list (frustum culling against the camera, LOD bands or
/// the exact mode for spheres) and writes the objects that changed into
/// [`ObjectBuffer`] (all of them when nothing is skipped, and those of the
/// slots that hold another entity than last frame). Slots are positions in
/// the query order; invalid entities keep theirs, are not drawn, and are
/// reported once.
pub fn prepare_objects(
    inputs: ObjectInputs,
    spheres: Query<Drawable<Sphere>>,
    planes: Query<Drawable<Plane>>,
    mut objects: ResMut<ObjectBuffer>,
    mut draws: ResMut<DrawList>,
    mut memory: Local<PrepareMemory>,
    mut work: MessageWriter<Work>,
) {
    let ripple_on = inputs.ripple.amplitude != 0.0;
    let cull = !inputs.settings.skip.forced();
    let view = &inputs.view;
    let camera = view.camera.map(|(_, c)| c);
    let exact_mode = *inputs.mode == SphereMode::Exact;
    let near_test = camera.as_ref().and_then(QuadNearTest::new);
    let item = |slot: usize, entity, mesh, world_from_local: &Mat4, material: &Material, caster, radius| {
        let centre = world_from_local.w_axis.truncate();
        DrawItem {
            mesh,
            slot: slot as u32,
            ripple: material.ripple && ripple_on,
            casts_shadow: caster,
            in_view: !cull || camera.is_none() || sphere_in_frustum(&view.frustum, centre, radius),
            centre,
            radius,
            entity,
        }
    };
    // Planes first (few, and seldom coming or going), so a sphere spawned
    // or despawned moves no plane's slot.
    let plane_list: Vec<_> = planes.iter().collect();
    let sphere_list: Vec<_> = spheres.iter().collect();
    let first_sphere = plane_list.len();
    let objects = &mut *objects;
    let old_layout = std::mem::take(&mut objects.layout_of_slots);
    // A slot's object is written when it changed, or when the slot now
    // holds another entity (one came or went; a despawn moves the table's
    // last entity into the hole).
    let moved = |slot: usize, entity: Entity| old_layout.get(slot) != Some(&entity);
    // Kept from frame to frame with its memory (see `map_items_into`).
    let mut prepared = std::mem::take(&mut memory.prepared);
    prepared.clear();
    prepared.extend(
        plane_list
            .iter()
            .enumerate()
            .map(|(slot, (entity, plane, material, global, caster))| {
                if let Err(e) = material.validate().and_then(|()| plane.validate()) {
                    return Prepared::Invalid(*entity, e);
                }
                let m = &global.world_from_local;
                let mesh = MeshKey::Plane {
                    x_bits: plane.half_extent.x.to_bits(),
                    z_bits: plane.half_extent.y.to_bits(),
                };
                let radius = plane.half_extent.length() * axis_scale(m).0;
                Prepared::Drawn {
                    item: item(slot, *entity, mesh, m, material, *caster, radius),
                    changed: moved(slot, *entity) || plane.is_changed() || global.is_changed() || material.is_changed(),
                }
            }),
    );
    parallel::map_items_into(
        &sphere_list,
        &mut prepared,
        |i, (entity, sphere, material, global, caster)| {
            if let Err(e) = material.validate().and_then(|()| sphere.validate()) {
                return Prepared::Invalid(*entity, e);
            }
            let slot = first_sphere + i;
            let m = &global.world_from_local;
            let (scale, uniform) = axis_scale(m);
            let radius = sphere.radius * scale;
            let exact = exact_mode && uniform && near_test.is_some_and(|t| t.clears(global.translation(), radius));
            let mesh = if exact {
                MeshKey::SphereExact
            } else {
                let distance = camera.map_or(0.0, |c| f64::from((global.translation() - c.eye).length() - radius));
                let (lat, lon) = lod::bands_for(sphere, distance, view.pixels_per_unit_at_one, &inputs.lod);
                MeshKey::Sphere { lat, lon }
            };
            Prepared::Drawn {
                item: item(slot, *entity, mesh, m, material, *caster, radius),
                changed: moved(slot, *entity) || sphere.is_changed() || global.is_changed() || material.is_changed(),
            }
        },
    );
    objects.layout_of_slots = plane_list
        .iter()
        .map(|p| p.0)
        .chain(sphere_list.iter().map(|s| s.0))
        .collect();
    let same_layout = old_layout == objects.layout_of_slots;

    // Which slots to write: all of them into a bigger buffer or with
    // nothing skipped; else the runs of changed ones.
    let mut done = Work::default();
    let n = prepared.len() as u32;
    let mut all = !cull;
    if n > objects.capacity {
        objects.grow(&inputs.ctx, n.next_power_of_two());
        done.resources_created += 1;
        all = true;
    }
    // One serial pass over the prepared slots: their change flags, their
    // membership (compared with the last frame's in place), the draw list
    // and the count of those out of view.
    let mut changed = std::mem::take(&mut memory.changed);
    changed.clear();
    let membership = &mut objects.membership;
    let mut same_membership = membership.len() == prepared.len();
    membership.resize(prepared.len(), Membership::NOT_DRAWN);
    draws.items.clear();
    draws.items.reserve(prepared.len());
    for (slot, p) in prepared.drain(..).enumerate() {
        let m = Membership::of(&p);
        if membership[slot] != m {
            membership[slot] = m;
            same_membership = false;
        }
        match p {
            Prepared::Drawn { item, changed: c } => {
                changed.push(all || c);
                done.culled += u32::from(!item.in_view);
                draws.items.push(item);
            }
            Prepared::Invalid(entity, e) => {
                changed.push(all);
                if memory.reported.insert(entity) {
                    log::error!("entity {entity} is not drawn: {e}");
                }
            }
        }
    }
    draws.membership_changed = !same_layout || !same_membership;
    let object_at = |slot: usize| -> GpuObject {
        if slot < first_sphere {
            let (_, _, material, global, _) = &plane_list[slot];
            gpu_object(global.world_from_local, material)
        } else {
            let (_, sphere, material, global, _) = &sphere_list[slot - first_sphere];
            gpu_object(
                global.world_from_local * Mat4::from_scale(Vec3::splat(sphere.radius)),
                material,
            )
        }
    };
    for run in changed_runs(&changed) {
        done += upload::write_with::<GpuObject>(
            &inputs.ctx,
            &objects.buffer,
            run.start as u64,
            run.len() as u64,
            |bytes| fill_in_parallel(bytes, run.start, run.len(), &object_at),
        );
    }
    memory.prepared = prepared;
    memory.changed = changed;
    done.send(&mut work);
}

/// The runs of adjacent `true`s in `changed`, as slot ranges; one run over
/// them all when more than half changed (one staging allocation instead of
/// many, the unchanged ones written with what they hold).
fn changed_runs(changed: &[bool]) -> Vec<std::ops::Range<usize>> {
    let count = changed.iter().filter(|&&c| c).count();
    if count == 0 {
        return Vec::new();
    }
    if count * 2 > changed.len() {
        return std::iter::once(0..changed.len()).collect();
    }
    let mut runs = Vec::new();
    let mut start = None;
    for (slot, &c) in changed.iter().enumerate() {
        match (c, start) {
            (true, None) => start = Some(slot),
            (false, Some(s)) => {
                runs.push(s..slot);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push(s..changed.len());
    }
    runs
}

/// Slots the buffer starts with.
const INITIAL_CAPACITY: u32 = 64;

/// The objects storage buffer: slot `i` holds the object of the `i`-th
/// drawable in the query's order.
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
    /// The entity of each slot, as last written.
    layout_of_slots: Vec<Entity>,
    /// What the batches group each slot by, as last prepared.
    membership: Vec<Membership>,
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
            layout_of_slots: Vec::new(),
            membership: Vec::new(),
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

    /// A buffer of `capacity` objects in place of the current one. Every
    /// slot must then be written again (the caller does: a bigger buffer
    /// comes with a change of layout).
    fn grow(&mut self, ctx: &GpuContext, capacity: u32) {
        let (buffer, bind_group) = Self::allocate(ctx, &self.layout, capacity);
        self.buffer = buffer;
        self.bind_group = bind_group;
        self.capacity = capacity;
    }

    /// Slots held (drawables of the last frame, valid or not).
    pub fn len(&self) -> usize {
        self.layout_of_slots.len()
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.layout_of_slots.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::changed_runs;

    #[test]
    fn changed_slots_are_written_in_runs_or_all_at_once() {
        let t = true;
        let f = false;
        assert!(changed_runs(&[f, f, f]).is_empty());
        assert_eq!(changed_runs(&[t, f, f, t, t, f, f, f]), [0..1, 3..5]);
        assert_eq!(changed_runs(&[f, f, f, f, f, t, t]), vec![(5..7)]);
        // More than half: one write over every slot.
        assert_eq!(changed_runs(&[t, f, t, t]), vec![(0..4)]);
    }
}
