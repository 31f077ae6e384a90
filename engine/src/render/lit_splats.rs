//! Lit splats: where the lit pass has many exact spheres, they are
//! rasterised and shaded in compute (`splats.wgsl`) instead of as
//! fragments, then merged into the multisampled target by one triangle.
//!
//! A fragment of an exact sphere ray-casts the sphere and shades the hit:
//! work a GPU with few fragment units does on few cores (the H100 shades
//! fragments on 4 of its 132 SMs), and in a crowd a fragment is shaded for
//! every sphere that overlaps the pixel before the depth test settles it.
//! In compute the same rays run on every core, and each pixel is shaded once
//! per sphere it finally shows.
//!
//! Per frame, in [`RenderSet::Lit`] before the lit pass:
//! 1. the per-sample depth and id words and the plan are cleared (zero:
//!    nothing);
//! 2. `splat_count` and `splat_plan`: a thread per exact sphere of each lit
//!    run splits its bounding rectangle into 16² tiles and those into
//!    chunks, one workgroup each: a sphere that fills the view is walked by
//!    thousands of workgroups, a small one by one (a workgroup per sphere
//!    left the default scene's one sphere to 64 threads: 2.5 ms at 1080p on
//!    the H100). Chunks beyond each sphere's own come from a pool of
//!    [`POOL`]; the chunks grow where the view's tiles in all would not fit
//!    it (first come, first served, left the crowd's last spheres one
//!    workgroup each: 4–5 ms at 10 000 on the H100);
//! 3. `splat_walk`, twice: with `IDS_PASS` off a workgroup per chunk, its
//!    threads over the chunk's pixels, keeps each MSAA sample's nearest
//!    depth with an atomic, and a tile that a nearer sphere covers whole is
//!    skipped; with it on the same walk writes the id of the sphere whose
//!    depth a sample kept (both dispatched indirectly, over the plan's
//!    chunks; timed together as "splats");
//! 4. `splat_shade`: a thread per pixel shades each sphere its samples hold
//!    (`engine::shading`, the fragments' shading), and keeps the mean colour,
//!    the sample mask and the nearest depth ("splat shade");
//! 5. the lit pass draws, before its meshes, one triangle (`fs_splat_merge`)
//!    that writes each pixel's colour to its held samples at its depth,
//!    through the depth test ([`SplatMerge`]), and no exact-sphere polygon.
//!    With [`MergeStart::Cover`] the pass is loaded, not cleared, and opens
//!    with two untested triangles: the merge, and `fs_splat_background`
//!    writing the clear colour and the far depth to the samples no sphere
//!    holds, so each sample is written once.
//!
//! The resolved image is what per-sphere fragments leave: each sample holds
//! the colour of the sphere it sees, shaded at the pixel centre's hit, and
//! the resolve averages them; writing their mean to the held samples
//! averages to the same. Depth is per sample in compute (the fragments'
//! is per pixel), and per pixel, the nearest, against the meshes.
//!
//! Fewer exact spheres than [`LitRaster::min_spheres`], a software adapter
//! (by default), an adapter without compute, fragment storage or a shader
//! sample mask (GL), or buffers too large for one storage binding keep the
//! fragment path (`fs_lit_sphere`).

use std::collections::HashMap;

use bevy_ecs::prelude::*;
use glam::{DVec3, Vec4};

use super::batches::Batches;
use super::bindings;
use super::context::GpuContext;
use super::data::{CommandPart, FrameEncoder, MergeStart, Work};
use super::draw_list::MeshKey;
use super::gpu_types::{GpuSplatJob, GpuSplatView};
use super::lit::{LitBindGroup, LitPipelines, LitTargets, MergePipelines, SplatMerge, lit_pass};
use super::objects::ObjectBuffer;
use super::schedule::{RenderSet, frame_drawn};
use super::shaders;
use super::timing::GpuTimer;
use super::upload::DirtyUpload;
use super::view::PreparedView;
use crate::app::{App, Plugin, Render};
use crate::core::components::{NoiseKind, ShadowFilter, ShadowSettings};

/// Threads per workgroup of the plan and the walks (`WORKGROUP_SIZE` in `splats.wgsl`).
pub const WORKGROUP_SIZE: u32 = 64;

/// A screen tile's side in pixels (`TILE` in `splats.wgsl`): a walk's unit
/// of work, and of hiding.
pub const TILE: u32 = 16;

/// Workgroups along x of the walks' indirect dispatch (`WALK_GROUPS_X` in
/// `splats.wgsl`, which writes it): more entries wrap into y.
pub const WALK_GROUPS_X: u32 = 32_768;

/// Entries of the pool the plan splits large spheres into, besides each
/// sphere's own: 4 MiB. A 1080p view is 8 160 tiles of 16², so the pool
/// holds dozens of views' worth; past it, every chunk takes more tiles.
pub const POOL: u32 = 262_144;

/// Bytes of the plan: the pool's entries taken, then the indirect dispatch at [`PLAN_ARGS`].
const PLAN_BYTES: u64 = 32;

/// Offset of the walks' indirect dispatch in the plan.
const PLAN_ARGS: u64 = 16;

/// Threads per side of the shading's workgroups (`SHADE_TILE` in `splats.wgsl`).
pub const SHADE_TILE: u32 = 8;

/// Exact spheres the lit pass needs before [`LitRaster::Auto`] takes them
/// to compute. Measured on the H100 (docs/perf/lit-splats.md), the cloud's
/// frame in compute against fragments: 2.07 / 1.80 ms with 1 sphere, 2.78 /
/// 2.58 with 10, 3.26 / 3.54 with 100, 4.12 / 5.25 with 1 000.
pub const AUTO_SPHERES: u32 = 100;

/// Workgroups the plan's dispatch has at most along x; a job with more
/// spheres loops.
const MAX_GROUPS: u32 = 65_535;

/// Where the lit pass's exact spheres are rasterised and shaded.
#[derive(Resource, Debug, Default, Clone, Copy, PartialEq, Eq)]
pub enum LitRaster {
    /// In compute where the lit pass has [`AUTO_SPHERES`] exact spheres or
    /// more, on a GPU (not a software adapter, whose compute shares the
    /// rasteriser's cores); as fragments otherwise (the default).
    #[default]
    Auto,
    /// In compute whenever the lit pass has an exact sphere, where the
    /// adapter allows.
    Compute,
    /// As fragments of each sphere's polygon, always.
    Fragment,
}

impl LitRaster {
    /// The exact spheres the lit pass needs to take them to compute on an
    /// adapter of `kind`; `None`: never.
    pub fn min_spheres(self, kind: wgpu::DeviceType) -> Option<u32> {
        match self {
            Self::Auto if kind == wgpu::DeviceType::Cpu => None,
            Self::Auto => Some(AUTO_SPHERES),
            Self::Compute => Some(1),
            Self::Fragment => None,
        }
    }
}

/// Adds the lit splats where the adapter has compute shaders, storage
/// buffers in fragment shaders and a shader-written sample mask.
pub struct LitSplatsPlugin;

impl Plugin for LitSplatsPlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<GpuContext>().clone();
        app.world.init_resource::<LitRaster>();
        app.world.init_resource::<MergeStart>();
        if !supported(&ctx) {
            return;
        }
        let splats = LitSplats::new(
            &ctx,
            &app.world.resource::<LitPipelines>().view_layout,
            &app.world.resource::<ObjectBuffer>().layout,
        );
        app.insert_resource(splats);
        app.add_systems(
            Render,
            record_lit_splats
                .in_set(RenderSet::Lit)
                .before(lit_pass)
                .run_if(frame_drawn),
        );
    }
}

/// Whether the adapter can take the lit pass's exact spheres to compute.
pub fn supported(ctx: &GpuContext) -> bool {
    let flags = ctx.adapter.get_downlevel_capabilities().flags;
    flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS | wgpu::DownlevelFlags::FRAGMENT_STORAGE)
        && ctx.shader_features().sample_mask
}

/// The compute pipelines of one (noise, shadow filter, samples).
struct SplatPipelines {
    count: wgpu::ComputePipeline,
    plan: wgpu::ComputePipeline,
    args: wgpu::ComputePipeline,
    depths: wgpu::ComputePipeline,
    ids: wgpu::ComputePipeline,
    shade: wgpu::ComputePipeline,
}

/// The splats' layouts, pipelines, buffers.
#[derive(Resource)]
pub struct LitSplats {
    layout: wgpu::BindGroupLayout,
    merge_layout: wgpu::BindGroupLayout,
    compute_layout: wgpu::PipelineLayout,
    plan_layout: wgpu::BindGroupLayout,
    plan_pipeline_layout: wgpu::PipelineLayout,
    merge_pipeline_layout: wgpu::PipelineLayout,
    module: wgpu::ShaderModule,
    compute: HashMap<(NoiseKind, ShadowFilter, u32), SplatPipelines>,
    merges: HashMap<(wgpu::TextureFormat, u32), MergePipelines>,
    jobs: DirtyUpload<GpuSplatJob>,
    view: DirtyUpload<GpuSplatView>,
    depths: wgpu::Buffer,
    ids: wgpu::Buffer,
    shaded: wgpu::Buffer,
    entries: wgpu::Buffer,
    tile_far: wgpu::Buffer,
    plan: wgpu::Buffer,
    /// Entries of the pool ([`POOL`] unless changed): fewer only make
    /// large spheres' chunks larger (a test sets none).
    pub pool: u32,
}

fn layout_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    ty: wgpu::BufferBindingType,
) -> wgpu::BindGroupLayoutEntry {
    bindings::buffer_layout(binding, visibility, ty, false)
}

fn storage(ctx: &GpuContext, label: &'static str, bytes: u64) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(16),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

impl LitSplats {
    /// The layouts over the lit pass's group 0 (`view_layout`) and the
    /// objects (group 1); pipelines come per key as frames need them.
    pub fn new(ctx: &GpuContext, view_layout: &wgpu::BindGroupLayout, objects: &wgpu::BindGroupLayout) -> Self {
        use wgpu::BufferBindingType::{Storage, Uniform};
        use wgpu::ShaderStages as S;
        let layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lit splats layout"),
            entries: &[
                layout_entry(bindings::splats::JOBS, S::COMPUTE, Storage { read_only: true }),
                layout_entry(bindings::splats::SPLAT_VIEW, S::COMPUTE, Uniform),
                layout_entry(bindings::splats::INSTANCES, S::COMPUTE, Storage { read_only: true }),
                layout_entry(bindings::splats::DEPTHS, S::COMPUTE, Storage { read_only: false }),
                layout_entry(bindings::splats::IDS, S::COMPUTE, Storage { read_only: false }),
                layout_entry(bindings::splats::SHADED, S::COMPUTE, Storage { read_only: false }),
                layout_entry(bindings::splats::ENTRIES, S::COMPUTE, Storage { read_only: false }),
                layout_entry(bindings::splats::TILE_FAR, S::COMPUTE, Storage { read_only: false }),
            ],
        });
        let plan_layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lit splats plan layout"),
            entries: &[layout_entry(
                bindings::splats::PLAN,
                S::COMPUTE,
                Storage { read_only: false },
            )],
        });
        let merge_layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lit splats merge layout"),
            entries: &[
                layout_entry(bindings::splats::SPLAT_VIEW, S::FRAGMENT, Uniform),
                layout_entry(bindings::splats::MERGED, S::FRAGMENT, Storage { read_only: true }),
            ],
        });
        let mut groups = [None, None, None];
        groups[bindings::group::VIEW as usize] = Some(view_layout);
        groups[bindings::group::OBJECT as usize] = Some(objects);
        groups[bindings::group::SPLATS as usize] = Some(&layout);
        let compute_layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lit splats pipeline layout"),
            bind_group_layouts: &groups,
            immediate_size: 0,
        });
        let plan_groups = [groups[0], groups[1], groups[2], Some(&plan_layout)];
        let plan_pipeline_layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lit splats plan pipeline layout"),
            bind_group_layouts: &plan_groups,
            immediate_size: 0,
        });
        let mut merge_groups = [None, None, None];
        merge_groups[bindings::group::SPLATS as usize] = Some(&merge_layout);
        let merge_pipeline_layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lit splats merge pipeline layout"),
            bind_group_layouts: &merge_groups,
            immediate_size: 0,
        });
        Self {
            layout,
            merge_layout,
            compute_layout,
            plan_layout,
            plan_pipeline_layout,
            merge_pipeline_layout,
            module: shaders::SPLATS_MODULE.create(&ctx.device, ctx.shader_features()),
            compute: HashMap::new(),
            merges: HashMap::new(),
            jobs: DirtyUpload::new(ctx, "lit splat jobs", wgpu::BufferUsages::STORAGE, 4),
            view: DirtyUpload::new(ctx, "lit splat view", wgpu::BufferUsages::UNIFORM, 1),
            depths: storage(ctx, "lit splat depths", 16),
            ids: storage(ctx, "lit splat ids", 16),
            shaded: storage(ctx, "lit splat pixels", 16),
            entries: storage(ctx, "lit splat entries", 16),
            tile_far: storage(ctx, "lit splat tiles", 16),
            plan: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("lit splat plan"),
                size: PLAN_BYTES,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::INDIRECT
                    | wgpu::BufferUsages::COPY_DST
                    | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            pool: POOL,
        }
    }

    /// The compute pipelines of `key` (created once); whether they were created.
    fn ensure_compute(&mut self, ctx: &GpuContext, key: (NoiseKind, ShadowFilter, u32)) -> bool {
        if self.compute.contains_key(&key) {
            return false;
        }
        let (noise, filter, samples) = key;
        let constants = [
            (
                "NOISE_KIND",
                match noise {
                    NoiseKind::Value => 0.0,
                    NoiseKind::SeedHash => 1.0,
                },
            ),
            ("SHADOW_FILTER", filter.shader_value()),
            ("SAMPLES", f64::from(samples)),
        ];
        let make = |label, entry_point, layout, ids_pass: Option<bool>| {
            let mut constants = constants.to_vec();
            if let Some(ids) = ids_pass {
                constants.push(("IDS_PASS", f64::from(u8::from(ids))));
            }
            ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: Some(layout),
                module: &self.module,
                entry_point: Some(entry_point),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    ..Default::default()
                },
                cache: None,
            })
        };
        let (plan, walk) = (&self.plan_pipeline_layout, &self.compute_layout);
        let pipelines = SplatPipelines {
            count: make("lit splat count", "splat_count", plan, None),
            plan: make("lit splat plan", "splat_plan", plan, None),
            args: make("lit splat args", "splat_args", plan, None),
            depths: make("lit splat depths", "splat_walk", walk, Some(false)),
            ids: make("lit splat ids", "splat_walk", walk, Some(true)),
            shade: make("lit splat shade", "splat_shade", walk, None),
        };
        self.compute.insert(key, pipelines);
        true
    }

    /// The merge pipelines into `format` with `samples` (created once); whether they were created.
    fn ensure_merge(&mut self, ctx: &GpuContext, format: wgpu::TextureFormat, samples: u32) -> bool {
        if self.merges.contains_key(&(format, samples)) {
            return false;
        }
        let constants = [("SAMPLES", f64::from(samples))];
        let make = |label: &str, stage: &str, compare: wgpu::CompareFunction, blend: Option<wgpu::BlendState>| {
            ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&self.merge_pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &self.module,
                    entry_point: Some(&format!("vs_{stage}")),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: super::lit::DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &self.module,
                    entry_point: Some(&format!("fs_{stage}")),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &constants,
                        ..Default::default()
                    },
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        // The background's colour is the blend constant: 1 × constant + 0 × target.
        let constant = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::Constant,
            dst_factor: wgpu::BlendFactor::Zero,
            operation: wgpu::BlendOperation::Add,
        };
        // After the clear, through the depth test; or, covering, first in
        // the pass, each over the samples the other leaves, untested.
        use wgpu::CompareFunction::{Always, Less};
        let pipelines = MergePipelines {
            tested: make("lit splats merge", "splat_merge", Less, None),
            merge: make("lit splats merge, covering", "splat_merge", Always, None),
            background: make(
                "lit splats background",
                "splat_background",
                Always,
                Some(wgpu::BlendState {
                    color: constant,
                    alpha: constant,
                }),
            ),
        };
        self.merges.insert((format, samples), pipelines);
        true
    }

    /// The last frame's plan, 8 words: the pool's entries taken, the
    /// spheres' tiles in all, two unused, then the walks' indirect dispatch
    /// (x, y, z) and one unused. For tests and diagnostics.
    pub fn plan(&self) -> &wgpu::Buffer {
        &self.plan
    }

    /// Bytes of the per-sample depth (and id) words of `size` at `samples`.
    pub fn sample_bytes(size: (u32, u32), samples: u32) -> u64 {
        u64::from(size.0) * u64::from(size.1) * u64::from(samples) * 4
    }

    /// Bytes of the shaded pixels of `size`.
    pub fn pixel_bytes(size: (u32, u32)) -> u64 {
        u64::from(size.0) * u64::from(size.1) * 32
    }
}

/// The rays of a `size` target seen through `clip_from_world` from `eye`:
/// the direction through its top-left corner and its change per pixel,
/// from the inverse matrix in f64. For a perspective camera the points of
/// one depth plane are affine in the pixel, so their directions are too.
pub fn splat_view(
    clip_from_world: glam::Mat4,
    eye: glam::Vec3,
    size: (u32, u32),
    spheres: u32,
    pool: u32,
) -> GpuSplatView {
    let world_from_clip = clip_from_world.as_dmat4().inverse();
    let at = |x: f64, y: f64| world_from_clip.project_point3(DVec3::new(x, y, 0.5));
    let eye = eye.as_dvec3();
    let (top_left, top_right, bottom_left) = (at(-1.0, 1.0), at(1.0, 1.0), at(-1.0, -1.0));
    let (w, h) = (f64::from(size.0.max(1)), f64::from(size.1.max(1)));
    let dir = |v: DVec3| Vec4::from((v.as_vec3(), 0.0));
    GpuSplatView {
        corner: dir(top_left - eye),
        step_x: dir((top_right - top_left) / w),
        step_y: dir((bottom_left - top_left) / h),
        width: size.0,
        height: size.1,
        spheres,
        pool,
    }
}

/// What [`record_lit_splats`] reads.
#[derive(bevy_ecs::system::SystemParam)]
pub struct SplatInputs<'w> {
    ctx: Res<'w, GpuContext>,
    raster: Res<'w, LitRaster>,
    start: Res<'w, MergeStart>,
    view: Res<'w, PreparedView>,
    targets: Res<'w, LitTargets>,
    target: Res<'w, super::data::FrameTarget>,
    lit_group: Res<'w, LitBindGroup>,
    ripple: Res<'w, crate::core::components::Ripple>,
    shadow: Res<'w, ShadowSettings>,
    batches: Res<'w, Batches>,
    objects: Res<'w, ObjectBuffer>,
}

/// Takes this frame's lit exact spheres to compute when there are enough
/// of them ([`LitRaster::min_spheres`]) and the buffers fit: records the
/// clears and the three dispatches, and hands the merge to the lit pass.
pub fn record_lit_splats(
    inputs: SplatInputs,
    mut splats: ResMut<LitSplats>,
    mut merge: ResMut<SplatMerge>,
    mut encoder: ResMut<FrameEncoder>,
    mut timer: ResMut<GpuTimer>,
    mut work: MessageWriter<Work>,
) {
    let SplatInputs {
        ctx,
        raster,
        start,
        view,
        targets,
        target,
        lit_group,
        ripple,
        shadow,
        batches,
        objects,
    } = inputs;
    let splats = &mut *splats;
    *merge = SplatMerge::default();
    let Some(encoder) = encoder.get(CommandPart::Lit) else {
        return;
    };
    let (Some(min_spheres), Some((_, camera)), Some(group0)) =
        (raster.min_spheres(ctx.info.device_type), view.camera, lit_group.group())
    else {
        return;
    };
    let exact = || {
        batches
            .lit
            .iter()
            .filter(|b| b.mesh == MeshKey::SphereExact && b.count > 0)
    };
    let spheres: u32 = exact().map(|b| b.count).sum();
    let (size, samples) = (targets.size(), targets.samples);
    if spheres < min_spheres || spheres == 0 || size.0 == 0 || size.1 == 0 || samples > 32 {
        return;
    }
    let (sample_bytes, pixel_bytes) = (LitSplats::sample_bytes(size, samples), LitSplats::pixel_bytes(size));
    let limits = ctx.device.limits();
    let most = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
    // The pool, each sphere's own entry, and the count of the pool's taken.
    let entry_bytes = (u64::from(spheres) + u64::from(splats.pool) + 1) * 16;
    let tile_bytes = u64::from(size.0.div_ceil(TILE)) * u64::from(size.1.div_ceil(TILE)) * 4;
    if sample_bytes > most || pixel_bytes > most || entry_bytes > most {
        return;
    }
    let mut base = 0;
    let jobs: Vec<GpuSplatJob> = exact()
        .map(|b| {
            let job = GpuSplatJob {
                first: b.first,
                count: b.count,
                ripple: u32::from(b.ripple),
                base,
            };
            base += b.count;
            job
        })
        .collect();
    let mut done = splats.jobs.write(&ctx, &jobs, false);
    done += splats.view.write_one(
        &ctx,
        &splat_view(view.clip_from_world, camera.eye, size, spheres, splats.pool),
        false,
    );
    let key = (ripple.noise, shadow.filter, samples);
    done.pipelines_created += u32::from(splats.ensure_compute(&ctx, key));
    done.pipelines_created += u32::from(splats.ensure_merge(&ctx, target.format, samples));
    for (buffer, label, bytes) in [
        (&mut splats.depths, "lit splat depths", sample_bytes),
        (&mut splats.ids, "lit splat ids", sample_bytes),
        (&mut splats.shaded, "lit splat pixels", pixel_bytes),
        (&mut splats.entries, "lit splat entries", entry_bytes),
        (&mut splats.tile_far, "lit splat tiles", tile_bytes),
    ] {
        if buffer.size() < bytes {
            *buffer = storage(&ctx, label, bytes);
            done.resources_created += 1;
        }
    }
    let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("lit splats"),
        layout: &splats.layout,
        entries: &[
            bindings::whole_buffer(bindings::splats::JOBS, splats.jobs.buffer()),
            bindings::whole_buffer(bindings::splats::SPLAT_VIEW, splats.view.buffer()),
            bindings::whole_buffer(bindings::splats::INSTANCES, batches.instances.buffer()),
            bindings::whole_buffer(bindings::splats::DEPTHS, &splats.depths),
            bindings::whole_buffer(bindings::splats::IDS, &splats.ids),
            bindings::whole_buffer(bindings::splats::SHADED, &splats.shaded),
            bindings::whole_buffer(bindings::splats::ENTRIES, &splats.entries),
            bindings::whole_buffer(bindings::splats::TILE_FAR, &splats.tile_far),
        ],
    });
    let plan_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("lit splats plan"),
        layout: &splats.plan_layout,
        entries: &[bindings::whole_buffer(bindings::splats::PLAN, &splats.plan)],
    });
    let merge_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("lit splats merge"),
        layout: &splats.merge_layout,
        entries: &[
            bindings::whole_buffer(bindings::splats::SPLAT_VIEW, splats.view.buffer()),
            bindings::whole_buffer(bindings::splats::MERGED, &splats.shaded),
        ],
    });
    encoder.clear_buffer(&splats.depths, 0, Some(sample_bytes));
    encoder.clear_buffer(&splats.ids, 0, Some(sample_bytes));
    encoder.clear_buffer(&splats.plan, 0, None);
    encoder.clear_buffer(&splats.tile_far, 0, Some(tile_bytes));
    // The pool's entries no sphere takes must read as nothing.
    encoder.clear_buffer(
        &splats.entries,
        u64::from(spheres) * 16,
        Some(u64::from(splats.pool) * 16),
    );
    let pipelines = &splats.compute[&key];
    let widest = jobs.iter().map(|j| j.count).max().unwrap_or(0);
    let bind = |pass: &mut wgpu::ComputePass<'_>| {
        pass.set_bind_group(bindings::group::VIEW, group0, &[]);
        pass.set_bind_group(bindings::group::OBJECT, &objects.bind_group, &[]);
        pass.set_bind_group(bindings::group::SPLATS, &group, &[]);
    };
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("lit splats"),
            timestamp_writes: timer.compute_pass("splats"),
        });
        bind(&mut pass);
        pass.set_bind_group(bindings::group::SPLAT_PLAN, &plan_group, &[]);
        // The tiles in all, then the chunks: a dispatch apart, so the plan
        // reads the whole sum.
        let groups = widest.div_ceil(WORKGROUP_SIZE).clamp(1, MAX_GROUPS);
        for pipeline in [&pipelines.count, &pipelines.plan] {
            pass.set_pipeline(pipeline);
            pass.dispatch_workgroups(groups, jobs.len() as u32, 1);
        }
        pass.set_pipeline(&pipelines.args);
        pass.dispatch_workgroups(1, 1, 1);
        for pipeline in [&pipelines.depths, &pipelines.ids] {
            pass.set_pipeline(pipeline);
            pass.dispatch_workgroups_indirect(&splats.plan, PLAN_ARGS);
        }
    }
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("lit splat shade"),
            timestamp_writes: timer.compute_pass("splat shade"),
        });
        bind(&mut pass);
        pass.set_pipeline(&pipelines.shade);
        pass.dispatch_workgroups(size.0.div_ceil(SHADE_TILE), size.1.div_ceil(SHADE_TILE), 1);
    }
    done.passes += 2;
    done.dispatches += 6;
    done.send(&mut work);
    *merge = SplatMerge {
        pipelines: splats.merges.get(&(target.format, samples)).cloned(),
        group: Some(merge_group),
        spheres,
        covers: start.covers(),
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_takes_compute_only_on_a_gpu_and_only_for_crowds() {
        use wgpu::DeviceType::*;
        for kind in [DiscreteGpu, IntegratedGpu, VirtualGpu, Other] {
            assert_eq!(LitRaster::Auto.min_spheres(kind), Some(AUTO_SPHERES), "{kind:?}");
        }
        assert_eq!(LitRaster::Auto.min_spheres(Cpu), None);
        assert_eq!(LitRaster::Compute.min_spheres(Cpu), Some(1));
        assert_eq!(LitRaster::Fragment.min_spheres(DiscreteGpu), None);
        assert_eq!(LitRaster::default(), LitRaster::Auto);
        // Between the measured crossover's sides (10 and 100 spheres).
        const { assert!(10 < AUTO_SPHERES && AUTO_SPHERES <= 100) };
    }

    #[test]
    fn the_splat_rays_go_through_the_pixels_the_matrix_projects_them_to() {
        // An independent check: a world point projected by the camera's
        // matrix lies on the ray through the pixel it lands on.
        let eye = glam::Vec3::new(0.5, 2.0, -5.0);
        let camera = crate::core::components::Camera {
            eye,
            target: glam::Vec3::new(0.2, 0.0, 1.0),
            up: glam::Vec3::Y,
            fov_y: 0.9,
            near: 0.1,
            far: 100.0,
        };
        let m = crate::core::math::camera_clip_from_world(&camera, 4.0 / 3.0);
        let size = (320, 240);
        let v = splat_view(m, eye, size, 1, POOL);
        for point in [
            glam::Vec3::new(0.0, 0.0, 1.0),
            glam::Vec3::new(1.5, -0.7, 3.0),
            glam::Vec3::new(-2.0, 1.0, 8.0),
        ] {
            let clip = m * point.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            let px = (ndc.x * 0.5 + 0.5) * size.0 as f32;
            let py = (0.5 - ndc.y * 0.5) * size.1 as f32;
            let dir = (v.corner + v.step_x * px + v.step_y * py).truncate().normalize();
            let want = (point - eye).normalize();
            assert!(dir.dot(want) > 1.0 - 1e-6, "{point}: {dir} against {want}");
        }
    }
}
