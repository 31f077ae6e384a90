//! GPU time per pass from timestamp queries, without a CPU stall: each pass
//! asks [`GpuTimer`] for a pair of timestamp slots, the frame resolves them
//! into one of a small ring of readback buffers, and a later frame reads
//! whichever buffer the GPU has finished with into [`GpuTimings`]. When the
//! adapter has no timestamp queries, or every readback buffer is still in
//! flight, the frame is simply not timed.

use bevy_ecs::prelude::*;

use super::capture::encode_capture;
use super::context::GpuContext;
use super::data::{CommandPart, FrameCount, FrameEncoder};
use super::readback::{MapFlag, MapState};
use super::schedule::RenderSet;
use crate::app::{App, Plugin, Render};

/// Adds pass timing: slots taken in `Begin`, resolved after the passes,
/// collected after submit.
pub struct TimingPlugin;

impl Plugin for TimingPlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<GpuContext>().clone();
        app.insert_resource(GpuTimer::new(&ctx));
        app.world.init_resource::<GpuTimings>();
        app.add_systems(Render, begin_timing.in_set(RenderSet::Begin));
        app.add_systems(Render, resolve_timing.in_set(RenderSet::Copy).after(encode_capture));
        app.add_systems(Render, collect_timing.in_set(RenderSet::Readback));
    }
}

/// Passes one frame can time: the shadow maps, the lit pass, the overlay, the compute job.
pub const MAX_TIMED_PASSES: usize = 16;
/// Readback buffers in flight: timings arrive this many frames late at most.
const RING: usize = 3;

struct Readback {
    buffer: wgpu::Buffer,
    state: MapFlag,
    /// Labels of the passes resolved into it, in slot order; empty when free.
    labels: Vec<&'static str>,
    /// The frame it measured.
    frame: u64,
    /// Copied this frame; to be mapped after submit.
    pending: bool,
}

/// Timestamp queries of the frame being recorded.
#[derive(Resource)]
pub struct GpuTimer {
    queries: Option<(wgpu::QuerySet, wgpu::Buffer)>,
    ring: Vec<Readback>,
    /// The ring slot this frame resolves into, when it is timed.
    current: Option<usize>,
    labels: Vec<&'static str>,
    period_ns: f64,
}

/// GPU time of one pass.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PassTime {
    /// The pass ("shadow", "lit", "overlay", "compute").
    pub label: &'static str,
    /// Milliseconds between its start and end timestamps.
    pub ms: f64,
}

/// The most recent frame's GPU times, a few frames late.
#[derive(Resource, Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct GpuTimings {
    /// Whether the adapter has timestamp queries at all.
    pub supported: bool,
    /// The frame these times belong to (0: none yet).
    pub frame: u64,
    /// Per pass, in recording order.
    pub passes: Vec<PassTime>,
}

impl GpuTimings {
    /// Sum of the passes' times.
    pub fn total_ms(&self) -> f64 {
        self.passes.iter().map(|p| p.ms).sum()
    }

    /// Sum of the times of passes labelled `label`.
    pub fn ms_of(&self, label: &str) -> f64 {
        self.passes.iter().filter(|p| p.label == label).map(|p| p.ms).sum()
    }
}

impl GpuTimer {
    /// A timer for `ctx`; inert when the device lacks `TIMESTAMP_QUERY`.
    pub fn new(ctx: &GpuContext) -> Self {
        let supported = ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let count = 2 * MAX_TIMED_PASSES as u32;
        let size = u64::from(count) * 8;
        let queries = supported.then(|| {
            let set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("pass timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count,
            });
            let resolve = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamp resolve"),
                size,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            (set, resolve)
        });
        let ring = if supported {
            (0..RING)
                .map(|_| Readback {
                    buffer: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("timestamp readback"),
                        size,
                        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    }),
                    state: MapFlag::default(),
                    labels: Vec::new(),
                    frame: 0,
                    pending: false,
                })
                .collect()
        } else {
            Vec::new()
        };
        Self {
            queries,
            ring,
            current: None,
            labels: Vec::new(),
            period_ns: f64::from(ctx.queue.get_timestamp_period()),
        }
    }

    /// Whether the adapter can time passes.
    pub fn supported(&self) -> bool {
        self.queries.is_some()
    }

    fn next_pair(&mut self, label: &'static str) -> Option<(&wgpu::QuerySet, u32)> {
        self.current?;
        if self.labels.len() >= MAX_TIMED_PASSES {
            return None;
        }
        let index = self.labels.len() as u32 * 2;
        self.labels.push(label);
        self.queries.as_ref().map(|(set, _)| (set, index))
    }

    /// Timestamp writes for a render pass labelled `label`, if this frame is timed.
    pub fn render_pass(&mut self, label: &'static str) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
        self.next_pair(label)
            .map(|(query_set, index)| wgpu::RenderPassTimestampWrites {
                query_set,
                beginning_of_pass_write_index: Some(index),
                end_of_pass_write_index: Some(index + 1),
            })
    }

    /// Timestamp writes for a compute pass labelled `label`, if this frame is timed.
    pub fn compute_pass(&mut self, label: &'static str) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        self.next_pair(label)
            .map(|(query_set, index)| wgpu::ComputePassTimestampWrites {
                query_set,
                beginning_of_pass_write_index: Some(index),
                end_of_pass_write_index: Some(index + 1),
            })
    }
}

/// Prepare: time this frame if a readback buffer is free.
pub fn begin_timing(mut timer: ResMut<GpuTimer>) {
    let timer = &mut *timer;
    timer.labels.clear();
    timer.current = timer
        .ring
        .iter()
        .position(|r| r.state.state() == MapState::Free && r.labels.is_empty());
}

/// Submit, before the queue submission: resolve the frame's timestamps into its readback buffer.
pub fn resolve_timing(mut timer: ResMut<GpuTimer>, mut encoder: ResMut<FrameEncoder>, frame: Res<FrameCount>) {
    let timer = &mut *timer;
    let (Some(slot), Some((set, resolve)), Some(encoder)) = (
        timer.current.take(),
        timer.queries.as_ref(),
        encoder.get(CommandPart::Rest),
    ) else {
        return;
    };
    if timer.labels.is_empty() {
        return;
    }
    let count = timer.labels.len() as u32 * 2;
    encoder.resolve_query_set(set, 0..count, resolve, 0);
    let readback = &mut timer.ring[slot];
    encoder.copy_buffer_to_buffer(resolve, 0, &readback.buffer, 0, u64::from(count) * 8);
    readback.labels = std::mem::take(&mut timer.labels);
    readback.frame = frame.0;
    readback.pending = true;
}

/// Readback, after submit: start mapping this frame's buffer and collect any
/// finished one into [`GpuTimings`]. Never waits for the GPU.
pub fn collect_timing(ctx: Res<GpuContext>, mut timer: ResMut<GpuTimer>, mut timings: ResMut<GpuTimings>) {
    timings.supported = timer.supported();
    let period = timer.period_ns;
    let mut started = false;
    for readback in &mut timer.ring {
        if readback.pending {
            readback.pending = false;
            readback.state.start(&readback.buffer);
            started = true;
        }
    }
    if started || timer.ring.iter().any(|r| r.state.state() == MapState::Mapping) {
        let _ = ctx.device.poll(wgpu::PollType::Poll);
    }
    let mut newest: Option<GpuTimings> = None;
    for readback in &mut timer.ring {
        match readback.state.state() {
            MapState::Mapped => {
                if let Ok(view) = readback.buffer.get_mapped_range(..) {
                    let tick = |i: usize| bytemuck::pod_read_unaligned::<u64>(&view[i * 8..i * 8 + 8]);
                    let passes = readback
                        .labels
                        .iter()
                        .enumerate()
                        .map(|(i, &label)| PassTime {
                            label,
                            ms: tick(2 * i + 1).saturating_sub(tick(2 * i)) as f64 * period * 1e-6,
                        })
                        .collect();
                    if newest.as_ref().is_none_or(|n| n.frame < readback.frame) {
                        newest = Some(GpuTimings {
                            supported: true,
                            frame: readback.frame,
                            passes,
                        });
                    }
                }
                readback.state.unmap(&readback.buffer);
                readback.labels.clear();
            }
            MapState::Failed => {
                readback.labels.clear();
                readback.state.release();
            }
            MapState::Free | MapState::Mapping => {}
        }
    }
    if let Some(newest) = newest
        && newest.frame > timings.frame
    {
        *timings = newest;
    }
}
