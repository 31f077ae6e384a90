//! Every byte the engine writes into GPU memory goes through this module, so
//! every byte is counted ([`Work::bytes_uploaded`]) in one place; a test
//! checks that no other module calls `write_buffer`.
//!
//! [`DirtyUpload`] is the one way to keep a buffer equal to some CPU data: it
//! compares the data with what it last uploaded and writes only when they
//! differ (always, when everything is forced), growing the buffer when the
//! data outgrows it.

use bytemuck::Pod;
use wgpu::util::DeviceExt;

use super::context::GpuContext;
use super::data::Work;

/// A buffer that holds a run of `T`, uploaded only when it changes.
pub struct DirtyUpload<T: Pod> {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: wgpu::Buffer,
    /// Elements the buffer holds.
    capacity: u64,
    /// What the buffer holds now; `None` before the first upload.
    last: Option<Vec<T>>,
    generation: u64,
}

impl<T: Pod> DirtyUpload<T> {
    /// An empty buffer for `capacity` elements (at least one).
    pub fn new(ctx: &GpuContext, label: &'static str, usage: wgpu::BufferUsages, capacity: u64) -> Self {
        let capacity = capacity.max(1);
        Self {
            label,
            usage,
            buffer: Self::allocate(ctx, label, usage, capacity),
            capacity,
            last: None,
            generation: 0,
        }
    }

    fn allocate(ctx: &GpuContext, label: &'static str, usage: wgpu::BufferUsages, capacity: u64) -> wgpu::Buffer {
        ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: capacity * std::mem::size_of::<T>() as u64,
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// The buffer (replaced when it grows: see [`DirtyUpload::generation`]).
    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }

    /// Bumped whenever the buffer is replaced by a bigger one, so bind groups
    /// over it know to be rebuilt.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Makes the buffer hold `data`: writes it when it differs from the last
    /// upload, or always with `force`; a bigger buffer when it does not fit.
    pub fn write(&mut self, ctx: &GpuContext, data: &[T], force: bool) -> Work {
        let mut work = Work::default();
        let needed = data.len() as u64;
        if needed > self.capacity {
            self.capacity = needed.next_power_of_two();
            self.buffer = Self::allocate(ctx, self.label, self.usage, self.capacity);
            self.generation += 1;
            self.last = None;
            work.resources_created += 1;
        }
        let same = self
            .last
            .as_deref()
            .is_some_and(|last| bytemuck::cast_slice::<T, u8>(last) == bytemuck::cast_slice::<T, u8>(data));
        if same && !force {
            return work;
        }
        if !data.is_empty() {
            ctx.queue.write_buffer(&self.buffer, 0, bytemuck::cast_slice(data));
            work.bytes_uploaded += std::mem::size_of_val(data) as u64;
        }
        match &mut self.last {
            Some(last) => {
                last.clear();
                last.extend_from_slice(data);
            }
            None => self.last = Some(data.to_vec()),
        }
        work
    }

    /// [`DirtyUpload::write`] of one value.
    pub fn write_one(&mut self, ctx: &GpuContext, value: &T, force: bool) -> Work {
        self.write(ctx, std::slice::from_ref(value), force)
    }
}

/// Writes `data` at `offset` of `buffer` (a part of it that the caller knows changed).
pub fn write_range<T: Pod>(ctx: &GpuContext, buffer: &wgpu::Buffer, offset: u64, data: &[T]) -> Work {
    if data.is_empty() {
        return Work::default();
    }
    ctx.queue.write_buffer(buffer, offset, bytemuck::cast_slice(data));
    Work::upload(std::mem::size_of_val(data) as u64)
}

/// Writes `count` elements of `T` from element `first` of `buffer` straight
/// into wgpu's staging memory: `fill` receives those bytes (write-only) and
/// must fill them all, e.g. split among tasks. It is called in any case, with
/// `None` where nothing is written — `count` 0, or a range wgpu refuses (its
/// validation error is reported on the device's error scope, like any
/// write) — so work that fills as it goes still runs.
pub fn write_with<T: Pod>(
    ctx: &GpuContext,
    buffer: &wgpu::Buffer,
    first: u64,
    count: u64,
    fill: impl FnOnce(Option<wgpu::WriteOnly<'_, [u8]>>),
) -> Work {
    let stride = std::mem::size_of::<T>() as u64;
    let view = wgpu::BufferSize::new(count * stride)
        .and_then(|size| ctx.queue.write_buffer_with(buffer, first * stride, size));
    let Some(mut view) = view else {
        fill(None);
        return Work::default();
    };
    fill(Some(view.slice(..)));
    Work::upload(count * stride)
}

/// A new buffer holding `data`, and the work of making it (one buffer, its bytes).
pub fn buffer_with<T: Pod>(
    ctx: &GpuContext,
    label: &'static str,
    usage: wgpu::BufferUsages,
    data: &[T],
) -> (wgpu::Buffer, Work) {
    let buffer = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(data),
        usage,
    });
    let work = Work {
        bytes_uploaded: buffer.size(),
        resources_created: 1,
        ..Work::default()
    };
    (buffer, work)
}
