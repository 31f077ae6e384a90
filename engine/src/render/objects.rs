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
//! [`DrawList::lit_changed`] and [`DrawList::shadows_changed`] tell the
//! batches whether what each kind of pass draws, with which mesh and where,
//! differs from the last frame.

use std::collections::HashSet;

use bevy_ecs::change_detection::{ContiguousRef, Tick};
use bevy_ecs::prelude::*;
use glam::{Mat4, Vec3};

use super::bindings;
use super::context::GpuContext;
use super::data::{RenderSettings, Work};
use super::draw_list::{DrawItem, DrawList, MeshKey, ShadowBatched};
use super::gpu_types::GpuObject;
use super::light_boxes::{BoxContents, Contents, LightBoxes};
use super::lod::{self, LodSettings};
use super::parallel::CHUNK;
use super::upload;
use super::view::PreparedView;
use crate::core::components::*;
use crate::core::math::{BoundNearTest, sphere_in_frustum};

fn gpu_object(world_from_local: Mat4, material: &Material) -> GpuObject {
    GpuObject::new(
        &world_from_local,
        material.base_color,
        material.roughness,
        material.metallic,
    )
}

/// `m` · diag(r, r, r, 1), the world matrix of a unit sphere of radius `r`:
/// its first three columns scaled, 12 products where the 4 × 4 product takes 64.
fn scaled_columns(m: &Mat4, r: f32) -> Mat4 {
    Mat4::from_cols(m.x_axis * r, m.y_axis * r, m.z_axis * r, m.w_axis)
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
    batched: Res<'w, ShadowBatched>,
}

/// What the draw list is built into: the objects' buffer, the list, and
/// what the lights' boxes hold.
#[derive(bevy_ecs::system::SystemParam)]
pub struct ObjectOutputs<'w> {
    objects: ResMut<'w, ObjectBuffer>,
    draws: ResMut<'w, DrawList>,
    light_boxes: ResMut<'w, LightBoxes>,
}

/// What [`prepare_objects`] keeps from frame to frame besides the buffers:
/// every slot's draw item and change flag (their memory allocated once, not
/// per frame) and the entities already reported as not drawn (each is
/// logged once).
#[derive(Default)]
pub struct PrepareMemory {
    items: Vec<DrawItem>,
    changed: Vec<bool>,
    reported: HashSet<Entity>,
    /// Frames in a row in which most slots' objects changed.
    mostly_changed: u8,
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
    /// Whether the lit pass's batches differ between the two: drawn or not,
    /// mesh, variant, in view.
    fn lit_differs(&self, other: &Self) -> bool {
        (self.drawn, self.mesh, self.ripple, self.in_view) != (other.drawn, other.mesh, other.ripple, other.in_view)
    }

    /// Whether the shadow layers' batches do: drawn or not, mesh, casting
    /// (the boxes a caster is in are checked against the batches
    /// themselves, [`ShadowBatched`]).
    fn shadows_differ(&self, other: &Self) -> bool {
        (self.drawn, self.mesh, self.casts_shadow) != (other.drawn, other.mesh, other.casts_shadow)
    }

    const NOT_DRAWN: Self = Self {
        drawn: false,
        mesh: MeshKey::SphereExact,
        ripple: false,
        in_view: false,
        casts_shadow: false,
    };

    fn of(item: &DrawItem) -> Self {
        Self {
            drawn: true,
            mesh: item.mesh,
            ripple: item.ripple,
            in_view: item.in_view,
            casts_shadow: item.casts_shadow,
        }
    }
}

/// The item a slot holds while its entity is not drawn (invalid): never
/// read, since the slot's membership says "not drawn".
fn not_drawn(slot: usize, entity: Entity) -> DrawItem {
    DrawItem {
        mesh: MeshKey::SphereExact,
        slot: slot as u32,
        ripple: false,
        casts_shadow: false,
        in_view: false,
        boxes: 0,
        near_boxes: 0,
        centre: Vec3::ZERO,
        radius: 0.0,
        entity,
    }
}

/// One table of spheres as slices, and the slot of its first row: the
/// spheres are walked table by table, each table cut into chunks that are
/// prepared in parallel, straight into the slots' memory.
struct SphereTable<'w> {
    first_slot: usize,
    entities: &'w [Entity],
    spheres: &'w [Sphere],
    materials: &'w [Material],
    globals: &'w [GlobalTransform],
    /// Change ticks of the three, and the system's last and this run.
    sphere_ticks: &'w [Tick],
    material_ticks: &'w [Tick],
    global_ticks: &'w [Tick],
    runs: (Tick, Tick),
    casts_shadow: bool,
}

impl SphereTable<'_> {
    /// Whether the row's transform changed.
    fn moved(&self, row: usize) -> bool {
        self.global_ticks[row].is_newer_than(self.runs.0, self.runs.1)
    }

    /// Whether the row's sphere or material changed: what validation reads.
    fn shape_changed(&self, row: usize) -> bool {
        let (last, this) = self.runs;
        [self.sphere_ticks, self.material_ticks]
            .iter()
            .any(|t| t[row].is_newer_than(last, this))
    }

    /// The object of row `row`: the unit sphere scaled by the radius.
    fn object(&self, row: usize) -> GpuObject {
        gpu_object(
            scaled_columns(&self.globals[row].world_from_local, self.spheres[row].radius),
            &self.materials[row],
        )
    }
}

/// One slot's part of the per-slot state: its entity as last written,
/// its membership, its change flag and its draw item.
struct SlotsMut<'a> {
    entities: &'a mut [Entity],
    membership: &'a mut [Membership],
    changed: &'a mut [bool],
    items: &'a mut [DrawItem],
}

impl<'a> SlotsMut<'a> {
    /// The first `n` slots, and the rest.
    fn split(self, n: usize) -> (SlotsMut<'a>, SlotsMut<'a>) {
        let (e, e2) = self.entities.split_at_mut(n);
        let (m, m2) = self.membership.split_at_mut(n);
        let (c, c2) = self.changed.split_at_mut(n);
        let (i, i2) = self.items.split_at_mut(n);
        (
            SlotsMut {
                entities: e,
                membership: m,
                changed: c,
                items: i,
            },
            SlotsMut {
                entities: e2,
                membership: m2,
                changed: c2,
                items: i2,
            },
        )
    }

    /// These slots, leaving none here.
    fn take(&mut self) -> SlotsMut<'a> {
        SlotsMut {
            entities: std::mem::take(&mut self.entities),
            membership: std::mem::take(&mut self.membership),
            changed: std::mem::take(&mut self.changed),
            items: std::mem::take(&mut self.items),
        }
    }

    /// Writes the `i`-th of these slots, slot `slot`, for `entity`:
    /// `prepared` is its item (the lights' boxes that hold it still to be
    /// found in `boxes`) and whether its object changed, or why it is not
    /// drawn; what the caller counts goes into `tally`.
    #[allow(clippy::too_many_arguments)]
    fn set(
        &mut self,
        i: usize,
        slot: usize,
        entity: Entity,
        prepared: Result<(DrawItem, bool), crate::error::SceneError>,
        all: bool,
        (boxes, batched): (&LightBoxes, &[u16]),
        tally: &mut Tally,
    ) {
        let moved = self.entities[i] != entity;
        if moved {
            self.entities[i] = entity;
        }
        tally.same_layout &= !moved;
        let (item, member, changed) = match prepared {
            Ok((mut item, changed)) => {
                tally.culled += u32::from(!item.in_view);
                tally.uses(item.mesh);
                (item.boxes, item.near_boxes) = boxes.hold(
                    item.centre,
                    item.radius,
                    item.in_view,
                    item.casts_shadow,
                    &mut tally.contents,
                );
                // A caster in a box whose batches do not hold it.
                let held = batched.get(slot).copied().unwrap_or(0);
                tally.same_shadows &= !item.casts_shadow || item.boxes & !held == 0;
                (item, Membership::of(&item), all || moved || changed)
            }
            Err(e) => {
                tally.invalid.push((entity, e));
                (not_drawn(slot, entity), Membership::NOT_DRAWN, all)
            }
        };
        let was = &mut self.membership[i];
        if *was != member {
            tally.same_lit &= !was.lit_differs(&member);
            tally.same_shadows &= !was.shadows_differ(&member);
            *was = member;
        }
        self.changed[i] = changed;
        tally.changed += usize::from(changed);
        self.items[i] = item;
    }
}

/// What a chunk of slots reports besides what it wrote in place.
struct Tally {
    culled: u32,
    same_layout: bool,
    /// No slot's lit membership changed ([`Membership::lit_differs`]).
    same_lit: bool,
    /// No slot's shadow membership changed ([`Membership::shadows_differ`]).
    same_shadows: bool,
    invalid: Vec<(Entity, crate::error::SceneError)>,
    /// The distinct meshes its drawn items use (a few: the LOD ladder's
    /// levels and the planes).
    meshes: Vec<MeshKey>,
    /// Slots whose object changed.
    changed: usize,
    /// What its items put in each light's box.
    contents: Contents,
}

impl Tally {
    const SAME: Self = Self {
        culled: 0,
        same_layout: true,
        same_lit: true,
        same_shadows: true,
        invalid: Vec::new(),
        meshes: Vec::new(),
        changed: 0,
        contents: [BoxContents::EMPTY; crate::core::limits::MAX_LIGHTS],
    };

    /// Notes that a drawn item uses `mesh` (none for an exact sphere).
    #[inline]
    fn uses(&mut self, mesh: MeshKey) {
        // Neighbours mostly share a mesh: the last one first.
        if mesh.has_mesh() && self.meshes.last() != Some(&mesh) && !self.meshes.contains(&mesh) {
            self.meshes.push(mesh);
        }
    }

    fn add(&mut self, other: Tally) {
        self.culled += other.culled;
        self.same_layout &= other.same_layout;
        self.same_lit &= other.same_lit;
        self.same_shadows &= other.same_shadows;
        self.invalid.extend(other.invalid);
        for mesh in other.meshes {
            self.uses(mesh);
        }
        self.changed += other.changed;
        for (all, one) in self.contents.iter_mut().zip(other.contents) {
            *all = all.merge(one);
        }
    }
}

/// Bytes of one object in the staging memory.
const STRIDE: usize = std::mem::size_of::<GpuObject>();

/// Writes objects one after another into a part of the staging memory,
/// or nowhere (the objects are then written later, or not at all).
struct ObjectWriter<'a>(Option<wgpu::WriteOnly<'a, [u8]>>);

impl ObjectWriter<'_> {
    /// Writes `object()` next, when there is somewhere to write it.
    #[inline]
    fn push(&mut self, object: impl FnOnce() -> GpuObject) {
        if let Some(w) = self.0.take() {
            let (mut one, rest) = w.split_at(STRIDE);
            one.copy_from_slice(bytemuck::bytes_of(&object()));
            self.0 = Some(rest);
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
    let pieces: Vec<_> = whole.into_iter().enumerate().collect();
    crate::fork_join::global().map_beside(
        pieces,
        |(k, piece)| {
            let start = first + k * CHUNK;
            fill(piece.into(), start..start + CHUNK, object_at);
        },
        || fill(rest, tail..first + count, object_at),
    );
}

/// Builds the draw list (frustum culling against the camera, LOD bands or
/// the exact mode for spheres) and writes the objects that changed into
/// [`ObjectBuffer`] (all of them when nothing is skipped, and those of the
/// slots that hold another entity than last frame). Slots are positions in
/// the query order (planes, then the spheres table by table); invalid
/// entities keep theirs, are not drawn, and are reported once. The spheres
/// are prepared in parallel chunks written in place into memory kept from
/// frame to frame: no pass over all of them runs on one thread.
pub fn prepare_objects(
    inputs: ObjectInputs,
    spheres: Query<Drawable<Sphere>>,
    planes: Query<Drawable<Plane>>,
    outputs: ObjectOutputs,
    mut memory: Local<PrepareMemory>,
    mut work: MessageWriter<Work>,
) {
    let ObjectOutputs {
        mut objects,
        mut draws,
        mut light_boxes,
    } = outputs;
    let ripple_on = inputs.ripple.amplitude != 0.0;
    let cull = !inputs.settings.skip.forced();
    let view = &inputs.view;
    let camera = view.camera.map(|(_, c)| c);
    let exact_mode = *inputs.mode == SphereMode::Exact;
    let near_test = camera.as_ref().and_then(BoundNearTest::new);
    let item = |slot: usize, entity, mesh, world_from_local: &Mat4, material: &Material, caster, radius| {
        let centre = world_from_local.w_axis.truncate();
        DrawItem {
            mesh,
            slot: slot as u32,
            ripple: material.ripple && ripple_on,
            casts_shadow: caster,
            in_view: !cull || camera.is_none() || sphere_in_frustum(&view.frustum, centre, radius),
            boxes: 0,
            near_boxes: 0,
            centre,
            radius,
            entity,
        }
    };
    // Planes first (few, and seldom coming or going), so a sphere spawned
    // or despawned moves no plane's slot.
    let plane_list: Vec<_> = planes.iter().collect();
    let first_sphere = plane_list.len();
    let Ok(sphere_tables) = spheres.contiguous_iter() else {
        // Only a component stored in sparse sets makes a query not dense,
        // and the shape, material and transform are stored in tables.
        log::error!("spheres are not stored in tables: none is drawn");
        return;
    };
    let mut tables = Vec::new();
    let mut n = first_sphere;
    for (entities, sphere, material, global, casts_shadow) in sphere_tables {
        let (spheres, sphere_ticks) = ContiguousRef::split(sphere);
        let (materials, material_ticks) = ContiguousRef::split(material);
        let (globals, global_ticks) = ContiguousRef::split(global);
        tables.push(SphereTable {
            first_slot: n,
            entities,
            spheres,
            materials,
            globals,
            sphere_ticks: sphere_ticks.changed(),
            material_ticks: material_ticks.changed(),
            global_ticks: global_ticks.changed(),
            runs: (sphere_ticks.last_run(), sphere_ticks.this_run()),
            casts_shadow,
        });
        n += entities.len();
    }

    // Which slots to write: all of them into a bigger buffer or with
    // nothing skipped; else those that changed or hold another entity.
    let mut done = Work::default();
    let mut all = !cull;
    if n as u32 > objects.capacity {
        objects.grow(&inputs.ctx, (n as u32).next_power_of_two());
        done.resources_created += 1;
        all = true;
    }
    let objects = &mut *objects;
    let memory = &mut *memory;
    let mut tally = Tally::SAME;
    tally.same_layout = objects.layout_of_slots.len() == n;
    let same_length = objects.membership.len() == n;
    tally.same_lit = same_length;
    tally.same_shadows = same_length;
    let boxes = (&*light_boxes, inputs.batched.bits.as_slice());
    // A new slot holds no entity yet, so it counts as moved and is written.
    objects.layout_of_slots.resize(n, Entity::PLACEHOLDER);
    objects.membership.resize(n, Membership::NOT_DRAWN);
    memory.changed.resize(n, false);
    memory.items.resize(n, not_drawn(0, Entity::PLACEHOLDER));
    let slots = SlotsMut {
        entities: &mut objects.layout_of_slots,
        membership: &mut objects.membership,
        changed: &mut memory.changed,
        items: &mut memory.items,
    };
    let prepare_plane = |slot: usize| {
        let (entity, plane, material, global, caster) = &plane_list[slot];
        let prepared = material.validate().and_then(|()| plane.validate()).map(|()| {
            let m = &global.world_from_local;
            let mesh = MeshKey::Plane {
                x_bits: plane.half_extent.x.to_bits(),
                z_bits: plane.half_extent.y.to_bits(),
            };
            let radius = plane.half_extent.length() * axis_scale(m).0;
            let changed = plane.is_changed() || global.is_changed() || material.is_changed();
            (item(slot, *entity, mesh, m, material, *caster, radius), changed)
        });
        (*entity, prepared)
    };
    // `drew_it`: the slot drew this entity last frame. Unless its sphere
    // or material changed since, they were validated then.
    let prepare_sphere = |table: &SphereTable, row: usize, slot: usize, drew_it: bool| {
        let (entity, sphere, material) = (table.entities[row], &table.spheres[row], &table.materials[row]);
        let shape_changed = table.shape_changed(row);
        let valid = if drew_it && !shape_changed {
            Ok(())
        } else {
            material.validate().and_then(|()| sphere.validate())
        };
        let prepared = valid.map(|()| {
            let global = &table.globals[row];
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
            let drawn = item(slot, entity, mesh, m, material, table.casts_shadow, radius);
            (drawn, shape_changed || table.moved(row))
        });
        (entity, prepared)
    };
    // One range of slots: each prepared in place, tested against the
    // lights' boxes, and its object written next into `objects` (when it
    // is given a part of the staging memory).
    let prepare_range = |range: std::ops::Range<usize>, mut out: SlotsMut, mut objects: ObjectWriter| {
        let mut tally = Tally::SAME;
        let mut t = tables
            .partition_point(|t| t.first_slot <= range.start)
            .saturating_sub(1);
        for (i, slot) in range.enumerate() {
            if slot < first_sphere {
                let (entity, prepared) = prepare_plane(slot);
                out.set(i, slot, entity, prepared, all, boxes, &mut tally);
                let (_, _, material, global, _) = &plane_list[slot];
                objects.push(|| gpu_object(global.world_from_local, material));
            } else {
                while tables[t].first_slot + tables[t].entities.len() <= slot {
                    t += 1;
                }
                let table = &tables[t];
                let row = slot - table.first_slot;
                let drew_it = out.entities[i] == table.entities[row] && out.membership[i].drawn;
                let (entity, prepared) = prepare_sphere(table, row, slot, drew_it);
                out.set(i, slot, entity, prepared, all, boxes, &mut tally);
                objects.push(|| table.object(row));
            }
        }
        tally
    };
    // Every slot, in chunks of `CHUNK` on the engine's pool; with `staging`
    // (the objects of all slots, in order) each chunk also writes its
    // slots' objects into its part of it.
    let prepare_all = |mut slots: SlotsMut, staging: Option<wgpu::WriteOnly<'_, [u8]>>| -> Tally {
        if n <= CHUNK {
            return prepare_range(0..n, slots, ObjectWriter(staging));
        }
        // Whole chunks of the staging memory as arrays (a sized write-only
        // view can go to another thread; a slice's cannot), the last part
        // here.
        let (mut whole, mut rest) = match staging {
            Some(bytes) => {
                let (whole, rest) = bytes.into_chunks::<{ CHUNK * STRIDE }>();
                (Some(whole.into_iter()), Some(rest))
            }
            None => (None, None),
        };
        let mut jobs = Vec::with_capacity(n / CHUNK);
        let mut last = None;
        let mut start = 0;
        while start < n {
            let len = (n - start).min(CHUNK);
            let (chunk, more) = slots.take().split(len);
            slots = more;
            let range = start..start + len;
            start += len;
            if len == CHUNK {
                jobs.push((range, chunk, whole.as_mut().and_then(Iterator::next)));
            } else {
                last = Some((range, chunk));
            }
        }
        let (mut tallies, here) = crate::fork_join::global().map_beside(
            jobs,
            |(range, chunk, piece)| prepare_range(range, chunk, ObjectWriter(piece.map(Into::into))),
            || last.map(|(range, chunk)| prepare_range(range, chunk, ObjectWriter(rest.take()))),
        );
        tallies.extend(here);
        let mut tally = Tally::SAME;
        for t in tallies {
            tally.add(t);
        }
        tally
    };
    // Where most slots changed in each of the last two frames (everything
    // moves), the chunks write every object straight into one staging
    // write as they prepare it: one pass over the spheres. Else the
    // changed ones are written after, in runs.
    let fused = all || memory.mostly_changed >= 2;
    if fused {
        done += upload::write_with::<GpuObject>(&inputs.ctx, &objects.buffer, 0, n as u64, |bytes| {
            tally.add(prepare_all(slots, bytes));
        });
    } else {
        tally.add(prepare_all(slots, None));
    }
    memory.mostly_changed = if tally.changed * 2 > n {
        memory.mostly_changed.saturating_add(1)
    } else {
        0
    };
    draws.lit_changed = !tally.same_layout || !tally.same_lit;
    draws.shadows_changed = !tally.same_layout || !tally.same_shadows;
    draws.meshes = std::mem::take(&mut tally.meshes);
    light_boxes.contents = tally.contents;
    done.culled += tally.culled;
    let all_drawn = tally.invalid.is_empty();
    for (entity, e) in tally.invalid {
        if memory.reported.insert(entity) {
            log::error!("entity {entity} is not drawn: {e}");
        }
    }
    // The draw list is the slots' items, those not drawn left out. When
    // all are drawn, the two lists trade places: the slots' next frame
    // overwrites every item of last frame's list, of the same length.
    if all_drawn {
        std::mem::swap(&mut draws.items, &mut memory.items);
    } else {
        draws.items.clear();
        draws.items.extend(
            memory
                .items
                .iter()
                .zip(&objects.membership)
                .filter(|(_, m)| m.drawn)
                .map(|(item, _)| *item),
        );
    }
    if !fused {
        let object_at = |slot: usize| -> GpuObject {
            if slot < first_sphere {
                let (_, _, material, global, _) = &plane_list[slot];
                gpu_object(global.world_from_local, material)
            } else {
                let t = tables.partition_point(|t| t.first_slot <= slot) - 1;
                tables[t].object(slot - tables[t].first_slot)
            }
        };
        for run in changed_runs(&memory.changed) {
            done += upload::write_with::<GpuObject>(
                &inputs.ctx,
                &objects.buffer,
                run.start as u64,
                run.len() as u64,
                |bytes| {
                    if let Some(bytes) = bytes {
                        fill_in_parallel(bytes, run.start, run.len(), &object_at);
                    }
                },
            );
        }
    }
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
                // Compute: the GPU's occlusion test reads the spheres too.
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT | wgpu::ShaderStages::COMPUTE,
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
    use super::{changed_runs, scaled_columns};
    use glam::{Mat4, Quat, Vec3};

    #[test]
    fn a_spheres_matrix_is_its_world_matrix_times_its_radius_bit_for_bit() {
        for (i, r) in [0.3f32, 1.0, 7.5e-3, 4.2e2].into_iter().enumerate() {
            let m = Mat4::from_scale_rotation_translation(
                Vec3::new(1.0, 1.5, 0.7) * (i as f32 + 1.0),
                Quat::from_axis_angle(Vec3::new(0.3, -1.0, 0.2).normalize(), 0.7 * i as f32 + 0.1),
                Vec3::new(-3.0, 2.0, 11.0 * i as f32),
            );
            let product = m * Mat4::from_scale(Vec3::splat(r));
            let got = scaled_columns(&m, r);
            assert_eq!(
                got.to_cols_array().map(f32::to_bits),
                product.to_cols_array().map(f32::to_bits),
                "r {r}"
            );
        }
    }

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
