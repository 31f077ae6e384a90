//! [`RenderSet::Cull`]: the occlusion test of exact spheres on the GPU
//! ([`OcclusionDevice::Gpu`], the default where compute shaders exist). The
//! batches plan it ([`Batches::gpu_plan`]: per culled pass its view, grid
//! and runs of instances); this pass records it before any pass draws:
//!
//! 1. the tiles buffer cleared (each view's hidden count, then every grid);
//! 2. `cover`: every culled pass's exact spheres lower their tiles' keys;
//! 3. `test`: each sphere whose rectangle lies on nearer tiles gets
//!    [`HIDDEN_INSTANCE`] set in its instance slot, the others it cleared,
//!    and the hidden are counted per view;
//! 4. where the adapter draws indirectly, `tally`, `offsets` and `pack`: a
//!    stable compaction of each run's unhidden slots to the front of the
//!    same range of a second buffer, and its count into the run's indirect
//!    draw ([`PackedDraws`]), so hidden spheres cost the
//!    vertex stage nothing.
//!
//! The draws are the batches as built, in the same order; without the
//! compaction the vertex shaders collapse a flagged sphere's polygon. Either
//! way the instances keep their order and no sample changes
//! (`tests/exact_spheres.rs` compares the frames bit for bit). The counts
//! are copied to a readback buffer and mapped after submit; a frame that
//! waits for its capture has them at once, others a frame or two late
//! ([`OcclusionCounts`], and [`Work::occluded`] of the frame that reads
//! them).

use bevy_ecs::prelude::*;

use super::batches::{Batches, GPU_COUNTERS, GpuCullPlan, PACK_BLOCK};
use super::bindings;
use super::capture::finish_capture;
use super::context::GpuContext;
use super::data::{CommandPart, FrameCount, FrameEncoder, Work};
use super::exact;
use super::gpu_types::GpuCullView;
#[cfg(doc)]
use super::gpu_types::HIDDEN_INSTANCE;
use super::objects::ObjectBuffer;
#[cfg(doc)]
use super::occlusion::OcclusionDevice;
use super::packed::{PackedDraws, PackedPass};
use super::readback::{MapFlag, MapState};
use super::schedule::RenderSet;
use super::shaders;
use super::timing::GpuTimer;
use super::upload::DirtyUpload;
use crate::app::{App, Plugin, Render};

/// Threads per workgroup (`WORKGROUP_SIZE` in `cull.wgsl`).
pub const WORKGROUP_SIZE: u32 = 64;

/// Workgroups a dispatch has at most along x; a pass with more spheres than
/// its threads loops over them in the shader.
pub const MAX_GROUPS: u32 = 65_535;

/// Adds the GPU occlusion test where the adapter has compute shaders
/// (without them the batches test on the CPU).
pub struct GpuOcclusionPlugin;

impl Plugin for GpuOcclusionPlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<GpuContext>().clone();
        app.world.init_resource::<OcclusionCounts>();
        app.world.init_resource::<HiddenSpheres>();
        if !ctx.supports_compute() {
            return;
        }
        let objects = app.world.resource::<ObjectBuffer>();
        let occlusion = GpuOcclusion::new(&ctx, &objects.layout);
        app.insert_resource(occlusion);
        app.insert_resource(PackedDraws::new(&ctx, 2 * u64::from(GPU_COUNTERS)));
        app.add_systems(Render, record_occlusion.in_set(RenderSet::Cull));
        app.add_systems(
            Render,
            (map_counts.before(finish_capture), collect_counts.after(finish_capture)).in_set(RenderSet::Readback),
        );
    }
}

/// What the draws do with the spheres the GPU's test hides.
#[derive(Resource, Debug, Default, Clone, Copy, PartialEq, Eq)]
pub enum HiddenSpheres {
    /// Each run's unhidden slots are packed and drawn indirectly: a hidden
    /// sphere costs no vertex work (the default, where the adapter draws
    /// indirectly).
    #[default]
    Packed,
    /// The draws read every slot and the vertex shaders collapse a hidden
    /// sphere's polygon (what an adapter without indirect draws gets).
    Collapsed,
}

/// Hidden exact spheres per pass, as the GPU counted them.
#[derive(Resource, Debug, Default, Clone, PartialEq, Eq)]
pub struct OcclusionCounts {
    /// The frame they were counted in (0: none yet).
    pub frame: u64,
    /// (pass, hidden): pass 0 is the lit pass, 1 + k shadow layer k; only
    /// the passes tested that frame.
    pub hidden: Vec<(usize, u32)>,
}

impl OcclusionCounts {
    /// Hidden spheres in `pass` (0 when it was not tested).
    pub fn of(&self, pass: usize) -> u32 {
        self.hidden.iter().find(|(p, _)| *p == pass).map_or(0, |(_, n)| *n)
    }

    /// Hidden spheres over every pass.
    pub fn total(&self) -> u32 {
        self.hidden.iter().map(|(_, n)| n).sum()
    }
}

/// The test's pipelines and buffers.
#[derive(Resource)]
pub struct GpuOcclusion {
    layout: wgpu::BindGroupLayout,
    cover: wgpu::ComputePipeline,
    test: wgpu::ComputePipeline,
    tally: wgpu::ComputePipeline,
    offsets: wgpu::ComputePipeline,
    pack: wgpu::ComputePipeline,
    /// Whether the adapter draws indirectly, so the runs can be packed.
    packs: bool,
    views: DirtyUpload<GpuCullView>,
    tiles: wgpu::Buffer,
    /// Words `tiles` holds.
    tiles_words: u32,
    readback: wgpu::Buffer,
    state: MapFlag,
    /// Per view, a count and then an offset per block of its runs.
    blocks: wgpu::Buffer,
    blocks_words: u32,
    /// The frame and passes copied into `readback` this frame, to be mapped
    /// after submit; then those being mapped.
    copied: Option<(u64, Vec<usize>)>,
    mapping: Option<(u64, Vec<usize>)>,
}

fn storage(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn tiles_buffer(ctx: &GpuContext, words: u32) -> wgpu::Buffer {
    storage_buffer(
        ctx,
        "occlusion tiles",
        u64::from(words) * 4,
        wgpu::BufferUsages::COPY_SRC,
    )
}

/// A storage buffer of `bytes` (at least 4), also `usage`; `COPY_DST` to clear it.
fn storage_buffer(ctx: &GpuContext, label: &str, bytes: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(4),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | usage,
        mapped_at_creation: false,
    })
}

impl GpuOcclusion {
    /// The pipelines, over `objects` (group 1, as in the passes).
    pub fn new(ctx: &GpuContext, objects: &wgpu::BindGroupLayout) -> Self {
        let layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("occlusion layout"),
            entries: &[
                storage(bindings::cull::VIEWS, true),
                storage(bindings::cull::TILES, false),
                storage(bindings::cull::INSTANCES, false),
                storage(bindings::cull::PACKED, false),
                storage(bindings::cull::BLOCKS, false),
                storage(bindings::cull::DRAWS, false),
            ],
        });
        let pipeline_layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("occlusion pipeline layout"),
            bind_group_layouts: &[Some(&layout), Some(objects)],
            immediate_size: 0,
        });
        let module = shaders::CULL_MODULE.create(&ctx.device, ctx.shader_features());
        let pipeline = |entry: &str| {
            ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let words = GPU_COUNTERS * 2;
        let indirect = wgpu::DownlevelFlags::INDIRECT_EXECUTION;
        Self {
            cover: pipeline("cover"),
            test: pipeline("test"),
            tally: pipeline("tally"),
            offsets: pipeline("offsets"),
            pack: pipeline("pack"),
            packs: ctx.adapter.get_downlevel_capabilities().flags.contains(indirect),
            blocks: storage_buffer(ctx, "occlusion blocks", 4, wgpu::BufferUsages::empty()),
            blocks_words: 1,
            layout,
            views: DirtyUpload::new(ctx, "occlusion views", wgpu::BufferUsages::STORAGE, 4),
            tiles: tiles_buffer(ctx, words),
            tiles_words: words,
            readback: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("occlusion counts"),
                size: u64::from(GPU_COUNTERS) * 4,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            state: MapFlag::default(),
            copied: None,
            mapping: None,
        }
    }
}

/// What [`record_occlusion`] reads.
#[derive(bevy_ecs::system::SystemParam)]
pub struct CullInputs<'w> {
    ctx: Res<'w, GpuContext>,
    batches: Res<'w, Batches>,
    objects: Res<'w, ObjectBuffer>,
    frame: Res<'w, FrameCount>,
    hidden: Res<'w, HiddenSpheres>,
}

/// Records this frame's test (clear, `cover`, `test`) and the copy of its
/// counts, when the batches planned one.
pub fn record_occlusion(
    inputs: CullInputs,
    mut occlusion: ResMut<GpuOcclusion>,
    mut packed: ResMut<PackedDraws>,
    mut encoder: ResMut<FrameEncoder>,
    mut timer: ResMut<GpuTimer>,
    mut work: MessageWriter<Work>,
) {
    let CullInputs {
        ctx,
        batches,
        objects,
        frame,
        hidden,
    } = inputs;
    let plan = &batches.gpu_plan;
    let occlusion = &mut *occlusion;
    packed.clear();
    let Some(encoder) = encoder.get(CommandPart::Shadows) else {
        return;
    };
    if plan.views.is_empty() {
        return;
    }
    let mut done = occlusion.views.write(&ctx, &plan.views, false);
    if plan.words > occlusion.tiles_words {
        occlusion.tiles_words = plan.words.next_power_of_two();
        occlusion.tiles = tiles_buffer(&ctx, occlusion.tiles_words);
        done.resources_created += 1;
    }
    let most = plan.views.iter().map(|v| v.count).max().unwrap_or(0);
    let groups = most.div_ceil(WORKGROUP_SIZE).clamp(1, MAX_GROUPS);
    let passes = plan.views.len() as u32;
    // The most blocks a view has; a view past one dispatch's workgroups is
    // left unpacked (its draws collapse the hidden slots instead).
    let most_blocks = plan.views.iter().map(view_blocks).max().unwrap_or(0);
    let packs = occlusion.packs && *hidden == HiddenSpheres::Packed && most_blocks <= MAX_GROUPS;
    if packs {
        done += occlusion.prepare_packing(&ctx, plan, batches.instances.buffer().size(), &mut packed);
    }
    let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("occlusion"),
        layout: &occlusion.layout,
        entries: &[
            entry(bindings::cull::VIEWS, occlusion.views.buffer()),
            entry(bindings::cull::TILES, &occlusion.tiles),
            entry(bindings::cull::INSTANCES, batches.instances.buffer()),
            entry(bindings::cull::PACKED, packed.slots()),
            entry(bindings::cull::BLOCKS, &occlusion.blocks),
            entry(bindings::cull::DRAWS, packed.draw_args()),
        ],
    });
    encoder.clear_buffer(&occlusion.tiles, 0, Some(u64::from(plan.words) * 4));
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("occlusion"),
            timestamp_writes: timer.compute_pass("cull"),
        });
        pass.set_bind_group(bindings::group::CULL, &bind_group, &[]);
        pass.set_bind_group(bindings::group::OBJECT, &objects.bind_group, &[]);
        pass.set_pipeline(&occlusion.cover);
        pass.dispatch_workgroups(groups, passes, 1);
        pass.set_pipeline(&occlusion.test);
        pass.dispatch_workgroups(groups, passes, 1);
        done.dispatches += 2;
        if packs && most_blocks > 0 {
            pass.set_pipeline(&occlusion.tally);
            pass.dispatch_workgroups(most_blocks, passes, 1);
            pass.set_pipeline(&occlusion.offsets);
            pass.dispatch_workgroups(1, passes, 1);
            pass.set_pipeline(&occlusion.pack);
            pass.dispatch_workgroups(most_blocks, passes, 1);
            done.dispatches += 3;
        }
    }
    done.passes += 1;
    if occlusion.state.state() == MapState::Free && occlusion.mapping.is_none() {
        encoder.copy_buffer_to_buffer(&occlusion.tiles, 0, &occlusion.readback, 0, u64::from(passes) * 4);
        occlusion.copied = Some((frame.0, plan.passes.clone()));
        done.readbacks_recorded += 1;
    }
    work.write(done);
}

/// Blocks of [`PACK_BLOCK`] instances in a view's runs.
fn view_blocks(v: &GpuCullView) -> u32 {
    v.count0.div_ceil(PACK_BLOCK) + v.count1.div_ceil(PACK_BLOCK)
}

fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

impl GpuOcclusion {
    /// Sizes the block sums for `plan` and prepares `packed` for its runs
    /// (slots laid out as the instance buffer, of `instance_bytes`).
    fn prepare_packing(
        &mut self,
        ctx: &GpuContext,
        plan: &GpuCullPlan,
        instance_bytes: u64,
        packed: &mut PackedDraws,
    ) -> Work {
        let mut done = Work::default();
        if plan.blocks > self.blocks_words {
            self.blocks_words = plan.blocks.next_power_of_two();
            let bytes = u64::from(self.blocks_words) * 4;
            self.blocks = storage_buffer(ctx, "occlusion blocks", bytes, wgpu::BufferUsages::empty());
            done.resources_created += 1;
        }
        let vertices = exact::vertices(exact::sides(ctx.shader_features()));
        let passes = plan
            .views
            .iter()
            .zip(&plan.passes)
            .enumerate()
            .map(|(view, (v, &pass))| PackedPass {
                pass,
                first_draw: view * 2,
                runs: [(v.first0, v.count0), (v.first1, v.count1)],
            })
            .collect();
        done += packed.prepare(ctx, instance_bytes, vertices, passes);
        done
    }
}

/// Readback, after submit: starts mapping the counts this frame copied.
pub fn map_counts(mut occlusion: ResMut<GpuOcclusion>) {
    let occlusion = &mut *occlusion;
    let Some(copied) = occlusion.copied.take() else { return };
    occlusion.state.start(&occlusion.readback);
    occlusion.mapping = Some(copied);
}

/// Readback, after the capture (whose wait completes a mapping started in
/// the same frame): the counts, once mapped, into [`OcclusionCounts`] and
/// [`Work::occluded`]. Never waits.
pub fn collect_counts(
    ctx: Res<GpuContext>,
    mut occlusion: ResMut<GpuOcclusion>,
    mut counts: ResMut<OcclusionCounts>,
    mut work: MessageWriter<Work>,
) {
    let occlusion = &mut *occlusion;
    if occlusion.mapping.is_none() {
        return;
    }
    if occlusion.state.state() == MapState::Mapping {
        let _ = ctx.device.poll(wgpu::PollType::Poll);
    }
    match occlusion.state.state() {
        MapState::Mapped => {
            let Some((frame, passes)) = occlusion.mapping.take() else {
                return;
            };
            if let Ok(view) = occlusion.readback.get_mapped_range(..) {
                let word = |i: usize| bytemuck::pod_read_unaligned::<u32>(&view[i * 4..i * 4 + 4]);
                counts.frame = frame;
                counts.hidden = passes.iter().enumerate().map(|(i, &p)| (p, word(i))).collect();
            }
            occlusion.state.unmap(&occlusion.readback);
            work.write(Work {
                occluded: counts.total(),
                readbacks: 1,
                ..Work::default()
            });
        }
        MapState::Failed => {
            occlusion.mapping = None;
            occlusion.state.release();
        }
        MapState::Free | MapState::Mapping => {}
    }
}
