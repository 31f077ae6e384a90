//! Shadow disks: where a shadow layer has many exact spheres, their depths
//! are rasterised in compute (`disks.wgsl`) instead of as fragments, then
//! merged into the layer's depth map in its shadow pass.
//!
//! A sphere seen along an orthographic light's axis is a disk whose depth at
//! each texel is known in closed form, so a compute thread can write it as
//! well as a fragment can: the same texel centres, the same depth, the same
//! bias (the slope from the texel's quad partners, as `dpdx`/`dpdy` see it).
//! What it buys is width: on a GPU whose fragment work runs on a few of its
//! cores (the H100 shades fragments on 4 of its 132 SMs) the compute pass
//! runs on all of them.
//!
//! Per frame, in [`RenderSet::Shadow`] before the shadow pass:
//! 1. the layers' depth words are cleared (zero: no caster);
//! 2. `disks`: a workgroup per exact sphere of each layer with enough of
//!    them ([`ShadowRaster::min_casters`]; hidden ones, flagged by the GPU's
//!    occlusion test, skipped), its threads over the sphere's texels, keeps
//!    each texel's nearest biased depth with an atomic (timed as "disks");
//! 3. the shadow pass clears the layer, draws its meshes, then one triangle
//!    over the layer (`fs_merge`) writes the kept depths through the depth
//!    test. With [`MergeStart::Cover`] the pass loads the layer instead: the
//!    triangle first writes every texel, the kept depth or the clear's 1.0,
//!    untested, and the meshes then draw as after a clear (two 2048² clears
//!    took about 0.6 ms on the H100, where fragment work runs on few SMs).
//!
//! A layer with fewer exact casters, a software adapter (by default), an
//! adapter without compute or fragment storage, or maps too large for one
//! storage binding keep the fragment path (`fs_shadow_sphere`).
//! [`ShadowRaster::Fragment`] forces it, [`ShadowRaster::Compute`] takes
//! every layer with [`MIN_CASTERS`].

use bevy_ecs::prelude::*;
use bytemuck::Zeroable;

use super::batches::Batches;
use super::bindings;
use super::context::GpuContext;
use super::data::{CommandPart, FrameEncoder, MergeStart, Work};
use super::draw_list::MeshKey;
use super::gpu_types::{GpuDiskJob, GpuMergeView, GpuMergeViewSlot, MAX_SHADOW_LIGHTS};
use super::lights::PreparedLights;
use super::objects::ObjectBuffer;
use super::schedule::{RenderSet, frame_drawn};
use super::shaders;
use super::shadow::{ShadowMaps, ShadowMerge, depth_fragment, depth_written, shadow_pass};
use super::timing::GpuTimer;
use super::upload::DirtyUpload;
use crate::app::{App, Plugin, Render};
use crate::core::components::ShadowSettings;

/// Threads per workgroup (`WORKGROUP_SIZE` in `disks.wgsl`).
pub const WORKGROUP_SIZE: u32 = 64;

/// Exact casters a layer needs before [`ShadowRaster::Compute`] rasterises
/// its disks in compute: below it, clearing and merging the layer's every
/// texel surely costs more than the fragments it spares.
pub const MIN_CASTERS: u32 = 256;

/// Exact casters a layer needs before [`ShadowRaster::Auto`] rasterises its
/// disks in compute. Measured on an H200 (docs/perf/shadow-disks.md, call
/// 3): the cloud's two maps cost 2.01 ms less in compute at 100 000
/// spheres and 0.14 ms less at 10 000, but 0.32 ms more at 1 000, where
/// few spheres hide others and every texel's bias is computed.
pub const AUTO_CASTERS: u32 = 8_192;

/// Workgroups a dispatch has at most along x; a job with more spheres loops.
const MAX_GROUPS: u32 = 65_535;

/// Where the exact spheres' shadow depths are rasterised.
#[derive(Resource, Debug, Default, Clone, Copy, PartialEq, Eq)]
pub enum ShadowRaster {
    /// In compute for each layer with [`AUTO_CASTERS`] exact casters or
    /// more, on a GPU (not a software adapter, whose compute is slower than
    /// its rasteriser: 1.6 × the fragments' shadow time on lavapipe at 1 000
    /// spheres); as fragments otherwise (the default).
    #[default]
    Auto,
    /// In compute for each layer with [`MIN_CASTERS`] exact casters or more,
    /// where the adapter allows.
    Compute,
    /// As fragments of each sphere's polygon, always.
    Fragment,
}

impl ShadowRaster {
    /// The exact casters a layer needs to be rasterised in compute on an
    /// adapter of `kind`; `None`: never.
    pub fn min_casters(self, kind: wgpu::DeviceType) -> Option<u32> {
        match self {
            Self::Auto if kind == wgpu::DeviceType::Cpu => None,
            Self::Auto => Some(AUTO_CASTERS),
            Self::Compute => Some(MIN_CASTERS),
            Self::Fragment => None,
        }
    }
}

/// Adds the shadow disks where the adapter has compute shaders and storage
/// buffers in fragment shaders.
pub struct ShadowDisksPlugin;

impl Plugin for ShadowDisksPlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<GpuContext>().clone();
        app.world.init_resource::<ShadowRaster>();
        app.world.init_resource::<MergeStart>();
        let flags = ctx.adapter.get_downlevel_capabilities().flags;
        if !flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS | wgpu::DownlevelFlags::FRAGMENT_STORAGE) {
            return;
        }
        let objects = app.world.resource::<ObjectBuffer>();
        let (disks, merge) = ShadowDisks::new(&ctx, &objects.layout);
        app.insert_resource(disks).insert_resource(merge);
        app.add_systems(
            Render,
            record_shadow_disks
                .in_set(RenderSet::Shadow)
                .before(shadow_pass)
                .run_if(frame_drawn),
        );
    }
}

/// The disks' pipelines, buffers and this frame's layers.
#[derive(Resource)]
pub struct ShadowDisks {
    layout: wgpu::BindGroupLayout,
    merge_layout: wgpu::BindGroupLayout,
    disks: wgpu::ComputePipeline,
    jobs: DirtyUpload<GpuDiskJob>,
    merge_views: DirtyUpload<GpuMergeViewSlot>,
    depths: wgpu::Buffer,
}

fn layout_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    ty: wgpu::BufferBindingType,
) -> wgpu::BindGroupLayoutEntry {
    bindings::buffer_layout(binding, visibility, ty, ty == wgpu::BufferBindingType::Uniform)
}

fn depths_buffer(ctx: &GpuContext, bytes: u64) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("shadow disk depths"),
        size: bytes.max(4),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl ShadowDisks {
    /// The pipelines, over `objects` (group 1, as in the passes); the
    /// merge's into a [`ShadowMerge`].
    pub fn new(ctx: &GpuContext, objects: &wgpu::BindGroupLayout) -> (Self, ShadowMerge) {
        use wgpu::BufferBindingType::Storage;
        let compute = wgpu::ShaderStages::COMPUTE;
        let layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow disks layout"),
            entries: &[
                layout_entry(bindings::disks::JOBS, compute, Storage { read_only: true }),
                layout_entry(bindings::disks::DEPTHS, compute, Storage { read_only: false }),
                layout_entry(bindings::disks::INSTANCES, compute, Storage { read_only: true }),
            ],
        });
        let fragment = wgpu::ShaderStages::FRAGMENT;
        let merge_layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow disks merge layout"),
            entries: &[
                layout_entry(bindings::disks::MERGE_VIEW, fragment, wgpu::BufferBindingType::Uniform),
                layout_entry(bindings::disks::KEPT, fragment, Storage { read_only: true }),
            ],
        });
        let module = shaders::DISKS_MODULE.create(&ctx.device, ctx.shader_features());
        let compute_layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow disks pipeline layout"),
            bind_group_layouts: &[Some(&layout), Some(objects)],
            immediate_size: 0,
        });
        let disks = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("shadow disks"),
            layout: Some(&compute_layout),
            module: &module,
            entry_point: Some("disks"),
            compilation_options: Default::default(),
            cache: None,
        });
        let merge_pipeline_layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow disks merge pipeline layout"),
            bind_group_layouts: &[Some(&merge_layout)],
            immediate_size: 0,
        });
        // After the meshes through the depth test, or first in place of the
        // clear, untested (MergeStart::Cover).
        let make_merge = |label: &str, cover: bool| {
            let constants = [("COVER", f64::from(u8::from(cover)))];
            ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&merge_pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_merge"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(depth_written(if cover {
                    wgpu::CompareFunction::Always
                } else {
                    wgpu::CompareFunction::LessEqual
                })),
                multisample: Default::default(),
                fragment: Some(depth_fragment(&module, "fs_merge", &constants)),
                multiview_mask: None,
                cache: None,
            })
        };
        let merge = make_merge("shadow disks merge", false);
        let cover = make_merge("shadow disks merge, covering", true);
        let disks = Self {
            layout,
            merge_layout,
            disks,
            jobs: DirtyUpload::new(ctx, "shadow disk jobs", wgpu::BufferUsages::STORAGE, 4),
            merge_views: DirtyUpload::new(
                ctx,
                "shadow disk merge views",
                wgpu::BufferUsages::UNIFORM,
                MAX_SHADOW_LIGHTS as u64,
            ),
            depths: depths_buffer(ctx, 4),
        };
        let merge = ShadowMerge {
            pipeline: Some(merge),
            cover: Some(cover),
            ..ShadowMerge::default()
        };
        (disks, merge)
    }
}

/// What [`record_shadow_disks`] reads.
#[derive(bevy_ecs::system::SystemParam)]
pub struct DiskInputs<'w> {
    ctx: Res<'w, GpuContext>,
    raster: Res<'w, ShadowRaster>,
    start: Res<'w, MergeStart>,
    maps: Res<'w, ShadowMaps>,
    lights: Res<'w, PreparedLights>,
    settings: Res<'w, ShadowSettings>,
    batches: Res<'w, Batches>,
    objects: Res<'w, ObjectBuffer>,
}

/// Picks this frame's layers (those with [`MIN_CASTERS`] exact casters or
/// more) and records their clear and the `disks` dispatch.
pub fn record_shadow_disks(
    inputs: DiskInputs,
    mut disks: ResMut<ShadowDisks>,
    mut merge: ResMut<ShadowMerge>,
    mut encoder: ResMut<FrameEncoder>,
    mut timer: ResMut<GpuTimer>,
    mut work: MessageWriter<Work>,
) {
    let DiskInputs {
        ctx,
        raster,
        start,
        maps,
        lights,
        settings,
        batches,
        objects,
    } = inputs;
    let disks = &mut *disks;
    merge.layers.clear();
    merge.covers = start.covers();
    let Some(encoder) = encoder.get(CommandPart::Shadows) else {
        return;
    };
    let Some(min_casters) = raster.min_casters(ctx.info.device_type) else {
        return;
    };
    if maps.active_layers == 0 {
        return;
    }
    let size = maps.size;
    let mut jobs = Vec::new();
    for layer in 0..maps.active_layers {
        let exact = || {
            batches
                .shadow
                .get(layer as usize)
                .into_iter()
                .flatten()
                .filter(|b| b.mesh == MeshKey::SphereExact && b.count > 0)
        };
        if exact().map(|b| b.count).sum::<u32>() < min_casters {
            continue;
        }
        let Some(clip_from_world) = lights.shadow_layers.get(layer as usize).map(|l| l.map_from_world) else {
            continue;
        };
        jobs.extend(exact().map(|b| GpuDiskJob {
            clip_from_world,
            first: b.first,
            count: b.count,
            layer,
            size,
            constant_bias: settings.constant_bias as f32,
            slope_bias: settings.slope_bias,
            bias_only_deeper: u32::from(settings.constant_bias >= 0 && settings.slope_bias >= 0.0),
            _pad: 0,
        }));
        merge.layers.push(layer);
    }
    let bytes = u64::from(maps.active_layers) * u64::from(size) * u64::from(size) * 4;
    let limits = ctx.device.limits();
    let fits = bytes <= limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
    if jobs.is_empty() || !fits {
        merge.layers.clear();
        return;
    }
    let mut done = disks.jobs.write(&ctx, &jobs, false);
    let views: Vec<GpuMergeViewSlot> = (0..maps.active_layers)
        .map(|layer| GpuMergeViewSlot {
            view: GpuMergeView {
                layer,
                size,
                pad_a: 0,
                pad_b: 0,
            },
            ..GpuMergeViewSlot::zeroed()
        })
        .collect();
    done += disks.merge_views.write(&ctx, &views, false);
    if disks.depths.size() < bytes {
        disks.depths = depths_buffer(&ctx, bytes);
        done.resources_created += 1;
    }
    let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("shadow disks"),
        layout: &disks.layout,
        entries: &[
            bindings::whole_buffer(bindings::disks::JOBS, disks.jobs.buffer()),
            bindings::whole_buffer(bindings::disks::DEPTHS, &disks.depths),
            bindings::whole_buffer(bindings::disks::INSTANCES, batches.instances.buffer()),
        ],
    });
    merge.group = Some(ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("shadow disks merge"),
        layout: &disks.merge_layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: bindings::disks::MERGE_VIEW,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: disks.merge_views.buffer(),
                    offset: 0,
                    size: wgpu::BufferSize::new(std::mem::size_of::<GpuMergeView>() as u64),
                }),
            },
            bindings::whole_buffer(bindings::disks::KEPT, &disks.depths),
        ],
    }));
    encoder.clear_buffer(&disks.depths, 0, Some(bytes));
    let most = jobs.iter().map(|j| j.count).max().unwrap_or(0);
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("shadow disks"),
            timestamp_writes: timer.compute_pass("disks"),
        });
        pass.set_pipeline(&disks.disks);
        pass.set_bind_group(bindings::group::DISKS, &group, &[]);
        pass.set_bind_group(bindings::group::OBJECT, &objects.bind_group, &[]);
        pass.dispatch_workgroups(most.clamp(1, MAX_GROUPS), jobs.len() as u32, 1);
    }
    done.passes += 1;
    done.dispatches += 1;
    done.send(&mut work);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_takes_compute_only_on_a_gpu_and_only_for_crowded_maps() {
        use wgpu::DeviceType::*;
        for kind in [DiscreteGpu, IntegratedGpu, VirtualGpu, Other] {
            assert_eq!(ShadowRaster::Auto.min_casters(kind), Some(AUTO_CASTERS), "{kind:?}");
        }
        // lavapipe and llvmpipe: their compute is slower than their rasteriser.
        assert_eq!(ShadowRaster::Auto.min_casters(Cpu), None);
        assert_eq!(ShadowRaster::Compute.min_casters(Cpu), Some(MIN_CASTERS));
        assert_eq!(ShadowRaster::Fragment.min_casters(DiscreteGpu), None);
        assert_eq!(ShadowRaster::default(), ShadowRaster::Auto);
        // The crowd of 10 000 (a map's casters) is past the threshold, the 1 000's not:
        // what the H200 measured (docs/perf/shadow-disks.md, call 3).
        const { assert!(MIN_CASTERS < 1_000 && 1_000 < AUTO_CASTERS && AUTO_CASTERS <= 10_000) };
    }
}
