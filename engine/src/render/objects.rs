//! Every drawn object's [`GpuObject`] in one storage buffer (group 1 of the
//! shadow and lit pipelines), at a slot that stays the object's for as long
//! as it is drawn. Only the objects that changed are written, as few
//! `write_buffer` calls as there are runs of adjacent changed slots; slots of
//! despawned objects are reused. A CPU mirror keeps the buffer rebuildable
//! when it grows.

use std::collections::HashMap;

use bevy_ecs::prelude::*;

use super::bindings;
use super::context::GpuContext;
use super::gpu_types::GpuObject;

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
    slots: HashMap<Entity, u32>,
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
            slots: HashMap::new(),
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
        self.slots.len()
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// The slot of `entity` for `frame`, with `object` stored there when the
    /// slot is new or `changed`. Each entity should be claimed once a frame.
    pub fn claim(&mut self, entity: Entity, frame: u64, object: impl FnOnce() -> GpuObject, changed: bool) -> u32 {
        let (slot, fresh) = match self.slots.get(&entity) {
            Some(&slot) => (slot, false),
            None => {
                let slot = self.free.pop().unwrap_or_else(|| {
                    self.mirror.push(bytemuck::Zeroable::zeroed());
                    self.claimed.push(0);
                    (self.mirror.len() - 1) as u32
                });
                self.slots.insert(entity, slot);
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
    /// Returns (bytes uploaded, buffers created).
    pub fn finish_frame(&mut self, ctx: &GpuContext, frame: u64, upload_all: bool) -> (u64, u32) {
        let claimed = &self.claimed;
        let free = &mut self.free;
        self.slots.retain(|_, slot| {
            let keep = claimed[*slot as usize] == frame;
            if !keep {
                free.push(*slot);
            }
            keep
        });
        let mut created = 0;
        let mut upload_all = upload_all;
        let needed = self.mirror.len() as u32;
        if needed > self.capacity {
            let capacity = needed.next_power_of_two();
            let (buffer, bind_group) = Self::allocate(ctx, &self.layout, capacity);
            self.buffer = buffer;
            self.bind_group = bind_group;
            self.capacity = capacity;
            created = 1;
            upload_all = true;
        }
        let size = std::mem::size_of::<GpuObject>() as u64;
        let mut bytes = 0;
        if upload_all {
            if !self.mirror.is_empty() {
                ctx.queue
                    .write_buffer(&self.buffer, 0, bytemuck::cast_slice(&self.mirror));
                bytes = self.mirror.len() as u64 * size;
            }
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
                ctx.queue
                    .write_buffer(&self.buffer, u64::from(start) * size, bytemuck::cast_slice(run));
                bytes += run.len() as u64 * size;
                i += 1;
            }
        }
        self.dirty.clear();
        (bytes, created)
    }
}
