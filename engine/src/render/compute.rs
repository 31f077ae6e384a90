//! The seed's compute job, `result[i] = 2·i` over 1024 u32 in workgroups of
//! 64, done properly: dispatched only when its inputs are new (not every
//! frame), copied to a readback buffer in the same submission (wgpu inserts
//! the barrier the original lacked), mapped asynchronously after submit, and
//! exposed to systems and tests as [`ComputeResult`].
//!
//! The CPU never waits for it inside a frame: [`collect_compute`] polls. A
//! caller that needs the values now calls [`ComputeJob::wait`].

use bevy_ecs::prelude::*;

use super::bindings;
use super::capture::finish_capture;
use super::context::GpuContext;
use super::data::{CommandPart, FrameEncoder, FrameNeed, RenderSettings, Work};
use super::readback::{MapFlag, MapState};
use super::schedule::RenderSet;
use super::shaders;
use super::timing::GpuTimer;
use crate::app::{App, Plugin, Render};

/// Threads per workgroup (`@workgroup_size` in `compute.wgsl`).
pub const WORKGROUP_SIZE: u32 = 64;
/// Elements of the seed's job.
pub const SEED_LEN: u32 = 1024;

/// Adds the compute job and its readback.
pub struct ComputePlugin;

impl Plugin for ComputePlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<GpuContext>().clone();
        if !ctx.supports_compute() {
            log::warn!("{} has no compute shaders: the compute job is disabled", ctx.describe());
            return;
        }
        app.insert_resource(ComputeJob::new(&ctx, SEED_LEN));
        app.world.init_resource::<ComputeResult>();
        app.add_systems(Render, need_compute.in_set(RenderSet::Need));
        app.add_systems(Render, dispatch_compute.in_set(RenderSet::Compute));
        // Both map after the same submit; the capture (if any) is collected first.
        app.add_systems(
            Render,
            collect_compute.in_set(RenderSet::Readback).after(finish_capture),
        );
    }
}

#[derive(Debug, PartialEq, Eq)]
enum JobState {
    /// Nothing in flight.
    Idle,
    /// Dispatched and copied in this frame's encoder; mapping starts after submit.
    Recorded,
    /// `map_async` called; the flag tells when it completed.
    Mapping,
}

/// The job's pipeline and buffers, and whether it must run.
#[derive(Resource)]
pub struct ComputeJob {
    /// Element count.
    pub len: u32,
    dirty: bool,
    pipeline: wgpu::ComputePipeline,
    bind_group: wgpu::BindGroup,
    storage: wgpu::Buffer,
    readback: wgpu::Buffer,
    state: JobState,
    flag: MapFlag,
}

/// The job's last result, read back from the GPU.
#[derive(Resource, Debug, Default, Clone, PartialEq, Eq)]
pub struct ComputeResult {
    /// `result[i]` for every i, once read back.
    pub values: Option<Vec<u32>>,
    /// How many results have been read back.
    pub generation: u64,
}

impl ComputeResult {
    /// FNV-1a (64-bit) over the little-endian bytes of the values, for `--state`.
    pub fn checksum(&self) -> Option<u64> {
        self.values.as_ref().map(|v| {
            v.iter()
                .flat_map(|x| x.to_le_bytes())
                .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                    (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
                })
        })
    }
}

impl ComputeJob {
    /// The job over `len` elements (at least one), to run at the next frame.
    /// The engine's is the seed's [`SEED_LEN`]; inserting another as the
    /// resource replaces it.
    pub fn new(ctx: &GpuContext, len: u32) -> Self {
        let len = len.max(1);
        let bytes = u64::from(len) * 4;
        let storage = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("compute result"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("compute readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("compute layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: bindings::compute::RESULT,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: false },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("compute"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: bindings::compute::RESULT,
                resource: storage.as_entire_binding(),
            }],
        });
        let pipeline_layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("compute pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let module = shaders::COMPUTE_MODULE.create(&ctx.device, ctx.shader_features());
        let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("compute pipeline"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("double_index"),
            compilation_options: Default::default(),
            cache: None,
        });
        Self {
            len,
            dirty: true,
            pipeline,
            bind_group,
            storage,
            readback,
            state: JobState::Idle,
            flag: MapFlag::default(),
        }
    }

    /// Asks for the job to run again at the next frame.
    pub fn request(&mut self) {
        self.dirty = true;
    }

    /// Whether the next frame should dispatch (requested, nothing in flight).
    pub fn wants_dispatch(&self) -> bool {
        self.dirty && self.state == JobState::Idle
    }

    /// Whether a run is requested or in flight.
    pub fn is_pending(&self) -> bool {
        self.dirty || self.state != JobState::Idle
    }

    /// Workgroups for `len` elements.
    pub fn workgroups(&self) -> u32 {
        self.len.div_ceil(WORKGROUP_SIZE)
    }

    fn start_mapping(&mut self) {
        self.flag.start(&self.readback);
        self.state = JobState::Mapping;
    }

    /// Takes the values if the mapping finished; `wait` blocks until it does.
    /// Counts the wait and the readback into `work`.
    fn take(&mut self, ctx: &GpuContext, wait: bool, work: &mut Work) -> Option<Vec<u32>> {
        if self.state == JobState::Recorded {
            self.start_mapping();
        }
        if self.state != JobState::Mapping {
            return None;
        }
        let poll = if wait {
            work.gpu_waits += 1;
            wgpu::PollType::wait_indefinitely()
        } else {
            wgpu::PollType::Poll
        };
        if let Err(e) = ctx.device.poll(poll) {
            log::error!("polling the device for the compute readback failed: {e}");
        }
        match self.flag.state() {
            MapState::Mapped => {
                let values = self
                    .readback
                    .get_mapped_range(..)
                    .map(|view| bytemuck::cast_slice::<u8, u32>(&view).to_vec())
                    .map_err(|e| log::error!("compute readback: {e}"))
                    .ok();
                self.flag.unmap(&self.readback);
                self.state = JobState::Idle;
                work.readbacks += 1;
                values
            }
            MapState::Failed => {
                log::error!("compute readback mapping failed; the job will run again");
                self.flag.release();
                self.state = JobState::Idle;
                self.dirty = true;
                None
            }
            MapState::Free | MapState::Mapping => None,
        }
    }

    /// Blocks until an in-flight result is read back, storing it in `result`.
    /// The one place the CPU waits for the compute job, and only when asked.
    /// Returns the work (the wait, the readback) for the caller to count.
    pub fn wait(&mut self, ctx: &GpuContext, result: &mut ComputeResult) -> Work {
        let mut work = Work::default();
        if let Some(values) = self.take(ctx, true, &mut work) {
            result.values = Some(values);
            result.generation += 1;
        }
        work
    }
}

/// A requested run (every frame when nothing is skipped) needs the frame to record.
pub fn need_compute(settings: Res<RenderSettings>, mut job: ResMut<ComputeJob>, mut need: ResMut<FrameNeed>) {
    if settings.skip.forced() {
        job.dirty = true;
    }
    if job.wants_dispatch() {
        need.record();
    }
}

/// Dispatches the job if requested (every frame when nothing is skipped)
/// and nothing is in flight, and records the copy to the readback buffer.
pub fn dispatch_compute(
    mut job: ResMut<ComputeJob>,
    mut timer: ResMut<GpuTimer>,
    mut encoder: ResMut<FrameEncoder>,
    mut work: MessageWriter<Work>,
) {
    if !job.wants_dispatch() {
        return;
    }
    let Some(encoder) = encoder.get(CommandPart::Rest) else {
        return;
    };
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("compute job"),
            timestamp_writes: timer.compute_pass("compute"),
        });
        pass.set_pipeline(&job.pipeline);
        pass.set_bind_group(bindings::group::COMPUTE, &job.bind_group, &[]);
        pass.dispatch_workgroups(job.workgroups(), 1, 1);
    }
    encoder.copy_buffer_to_buffer(&job.storage, 0, &job.readback, 0, u64::from(job.len) * 4);
    work.write(Work {
        passes: 1,
        dispatches: 1,
        readbacks_recorded: 1,
        ..Work::default()
    });
    job.dirty = false;
    job.state = JobState::Recorded;
}

/// After submit: starts mapping a fresh result and collects it when done,
/// without blocking (when nothing is skipped it waits, as the original did).
pub fn collect_compute(
    ctx: Res<GpuContext>,
    settings: Res<RenderSettings>,
    mut job: ResMut<ComputeJob>,
    mut result: ResMut<ComputeResult>,
    mut work: MessageWriter<Work>,
) {
    let mut done = Work::default();
    if let Some(values) = job.take(&ctx, settings.skip.forced(), &mut done) {
        result.values = Some(values);
        result.generation += 1;
    }
    done.send(&mut work);
}
