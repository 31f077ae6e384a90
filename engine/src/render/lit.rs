//! The lit ripple pass: every object shaded by every light with its shadow
//! map, into a multisampled colour target resolved into the frame's output.
//!
//! Pipelines are specialised through WGSL `override` constants (`RIPPLE`,
//! `NOISE_KIND`, `SHADOW_FILTER`, `SAMPLES`) and by geometry (meshes, or
//! exact spheres ray-cast over a hexagon), and cached per [`LitKey`]; each is
//! created once, when a frame first draws something that needs it.

use std::collections::HashMap;

use bevy_ecs::prelude::*;

use super::batches::{Batch, Batches, InstancedDraws};
use super::bindings;
use super::context::GpuContext;
use super::data::{CommandPart, FrameEncoder, FrameTarget, RenderSettings, ScaledTarget, Work};
use super::exact;
use super::lights::PreparedLights;
use super::meshes::{MESH_PRIMITIVE, mesh_vertex_state};
use super::objects::ObjectBuffer;
use super::schedule::{PrepareSet, RenderSet, frame_drawn};
use super::shaders;
use super::shadow::ShadowMaps;
use super::timing::GpuTimer;
use super::view::{PreparedView, ViewUniform};
use crate::app::{App, Plugin, Render};
use crate::core::components::{ClearColor, NoiseKind, Ripple, ShadowFilter, ShadowSettings};

/// Depth format of the lit pass.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth24Plus;

/// Adds the lit pass.
pub struct LitPlugin;

impl Plugin for LitPlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<GpuContext>().clone();
        let pipelines = LitPipelines::new(&ctx, &app.world.resource::<ObjectBuffer>().layout);
        app.insert_resource(pipelines)
            .insert_resource(LitTargets::default())
            .insert_resource(LitBindGroup::default())
            .insert_resource(SplatMerge::default());
        app.add_systems(
            Render,
            (prepare_lit_targets, prepare_lit_pipelines)
                .chain()
                .in_set(PrepareSet::Targets),
        );
        app.add_systems(Render, prepare_lit_bind_group.in_set(PrepareSet::BindGroups));
        app.add_systems(Render, lit_pass.in_set(RenderSet::Lit).run_if(frame_drawn));
    }
}

/// What a lit pipeline is specialised on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct LitKey {
    /// Colour target format.
    pub format: wgpu::TextureFormat,
    /// MSAA samples.
    pub samples: u32,
    /// The ripple variant (`RIPPLE` override).
    pub ripple: bool,
    /// Noise (`NOISE_KIND` override).
    pub noise: NoiseKind,
    /// Shadow-map filter (`SHADOW_FILTER` override).
    pub shadow_filter: ShadowFilter,
    /// Exact spheres (`vs_lit_sphere`, `fs_lit_sphere`) rather than meshes.
    pub exact: bool,
}

/// Layouts, the module, and the pipeline cache.
#[derive(Resource)]
pub struct LitPipelines {
    /// Layout of group 0 (view, lights, shadow maps, sampler).
    pub view_layout: wgpu::BindGroupLayout,
    layout: wgpu::PipelineLayout,
    module: wgpu::ShaderModule,
    cache: HashMap<LitKey, wgpu::RenderPipeline>,
}

impl LitPipelines {
    fn new(ctx: &GpuContext, object_layout: &wgpu::BindGroupLayout) -> Self {
        // The lit splats shade in compute over the same group 0.
        let compute = if ctx
            .adapter
            .get_downlevel_capabilities()
            .flags
            .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
        {
            wgpu::ShaderStages::COMPUTE
        } else {
            wgpu::ShaderStages::NONE
        };
        let fragment = wgpu::ShaderStages::FRAGMENT | compute;
        let uniform = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT | compute,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let view_layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lit view layout"),
            entries: &[
                uniform(bindings::lit_view::VIEW),
                wgpu::BindGroupLayoutEntry {
                    binding: bindings::lit_view::LIGHTS,
                    visibility: fragment,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: bindings::lit_view::SHADOW_MAPS,
                    visibility: fragment,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: bindings::lit_view::SHADOW_SAMPLER,
                    visibility: fragment,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let mut groups = [None, None];
        groups[bindings::group::VIEW as usize] = Some(&view_layout);
        groups[bindings::group::OBJECT as usize] = Some(object_layout);
        let layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lit pipeline layout"),
            bind_group_layouts: &groups,
            immediate_size: 0,
        });
        Self {
            view_layout,
            layout,
            module: shaders::LIT_MODULE.create(&ctx.device, ctx.shader_features()),
            cache: HashMap::new(),
        }
    }

    /// Creates the pipeline for `key` unless cached; returns whether it was created.
    pub fn ensure(&mut self, ctx: &GpuContext, key: LitKey) -> bool {
        if self.cache.contains_key(&key) {
            return false;
        }
        let constants = [
            ("RIPPLE", if key.ripple { 1.0 } else { 0.0 }),
            (
                "NOISE_KIND",
                match key.noise {
                    NoiseKind::Value => 0.0,
                    NoiseKind::SeedHash => 1.0,
                },
            ),
            ("SHADOW_FILTER", key.shadow_filter.shader_value()),
            ("SAMPLES", f64::from(key.samples)),
        ];
        let options = wgpu::PipelineCompilationOptions {
            constants: &constants,
            ..Default::default()
        };
        // Exact spheres' coverage per sample: the shader's sample mask, or
        // where the backend cannot write one, alpha to coverage (the alpha is
        // the fraction of samples whose ray hits; only colour is written).
        let alpha_coverage = key.exact && key.samples > 1 && !ctx.shader_features().sample_mask;
        let pipeline = ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(match (key.exact, key.ripple) {
                (false, false) => "lit pipeline",
                (false, true) => "lit pipeline (ripple)",
                (true, false) => "lit pipeline (exact spheres)",
                (true, true) => "lit pipeline (exact spheres, ripple)",
            }),
            layout: Some(&self.layout),
            vertex: if key.exact {
                exact::vertex_state(&self.module, "vs_lit_sphere")
            } else {
                mesh_vertex_state(&self.module, "vs_lit")
            },
            primitive: if key.exact { exact::PRIMITIVE } else { MESH_PRIMITIVE },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState {
                count: key.samples,
                alpha_to_coverage_enabled: alpha_coverage,
                ..Default::default()
            },
            fragment: Some(wgpu::FragmentState {
                module: &self.module,
                entry_point: Some(if key.exact { "fs_lit_sphere" } else { "fs_lit" }),
                compilation_options: options,
                targets: &[Some(wgpu::ColorTargetState {
                    format: key.format,
                    blend: None,
                    write_mask: if alpha_coverage {
                        wgpu::ColorWrites::COLOR
                    } else {
                        wgpu::ColorWrites::ALL
                    },
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        self.cache.insert(key, pipeline);
        true
    }

    /// The cached pipeline for `key`.
    pub fn get(&self, key: &LitKey) -> Option<&wgpu::RenderPipeline> {
        self.cache.get(key)
    }

    /// How many pipelines exist.
    pub fn len(&self) -> usize {
        self.cache.len()
    }

    /// Whether none exists yet.
    pub fn is_empty(&self) -> bool {
        self.cache.is_empty()
    }
}

/// The multisampled colour and depth targets, sized to the frame's output
/// scaled by the render scale ([`super::scale`]).
#[derive(Resource, Default)]
pub struct LitTargets {
    color: Option<wgpu::TextureView>,
    depth: Option<wgpu::TextureView>,
    size: (u32, u32),
    format: Option<wgpu::TextureFormat>,
    /// Samples per pixel actually used (the request, or the most the adapter supports below it).
    pub samples: u32,
}

impl LitTargets {
    /// The targets' size in pixels (the output's at the render scale).
    pub fn size(&self) -> (u32, u32) {
        self.size
    }
}

/// This frame's exact spheres in the lit pass when
/// [`super::lit_splats`] took them to compute: the merge's pipelines and
/// bind group (group 2), drawn before the meshes in place of the spheres'
/// polygons (and, where `covers`, of the pass's clear). Default: none (the
/// spheres are drawn as fragments).
#[derive(Resource, Default)]
pub struct SplatMerge {
    /// The merge into this frame's target format and samples.
    pub pipelines: Option<MergePipelines>,
    /// Its bind group: the splats' view and shaded pixels.
    pub group: Option<wgpu::BindGroup>,
    /// Exact spheres the splats took (the hidden included).
    pub spheres: u32,
    /// This frame's [`super::data::MergeStart`]: whether the merge stands in for the clear.
    pub covers: bool,
}

/// The triangles that open a lit pass whose exact spheres were splatted:
/// after the pass's clear, `tested`; with [`super::data::MergeStart::Cover`], `merge` and
/// `background`, each over the samples the other leaves, so that every
/// sample is written once and the pass needs no clear (on a GPU with few
/// fragment units the clears of a 1080p 4× target cost about as much as a
/// triangle over it).
#[derive(Clone)]
pub struct MergePipelines {
    /// The held samples' colour and depth, through the depth test.
    pub tested: wgpu::RenderPipeline,
    /// The held samples' colour and depth, untested.
    pub merge: wgpu::RenderPipeline,
    /// The rest: the clear colour (the blend constant) and the far depth.
    pub background: wgpu::RenderPipeline,
}

/// The lit pass's group 0 bind group, rebuilt when a buffer or texture under
/// it is replaced (the shadow maps resized, say).
#[derive(Resource, Default)]
pub struct LitBindGroup {
    group: Option<wgpu::BindGroup>,
    /// Generations of the shadow maps, the view and the lights buffers it was built over.
    built_over: Option<(u64, u64, u64)>,
}

/// The most samples ≤ `requested` that the adapter supports for both targets.
pub fn effective_samples(ctx: &GpuContext, format: wgpu::TextureFormat, requested: u32) -> u32 {
    [16, 8, 4, 2, 1]
        .into_iter()
        .filter(|&s| s <= requested.max(1))
        .find(|&s| ctx.supports_samples(format, s) && ctx.supports_samples(DEPTH_FORMAT, s))
        .unwrap_or(1)
}

/// A 2D render attachment of `size` with `samples` per pixel, and its view:
/// what the lit pass clears, draws into and resolves (and what the `clears`
/// bench times the same way).
pub fn attachment(
    device: &wgpu::Device,
    label: &'static str,
    size: (u32, u32),
    samples: u32,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: samples,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
        .create_view(&wgpu::TextureViewDescriptor::default())
}

/// Sizes the multisampled colour and depth targets to the frame's output at the render scale.
pub fn prepare_lit_targets(
    ctx: Res<GpuContext>,
    target: Res<FrameTarget>,
    settings: Res<RenderSettings>,
    mut targets: ResMut<LitTargets>,
    mut work: MessageWriter<Work>,
) {
    if target.width == 0 || target.height == 0 {
        return;
    }
    let samples = effective_samples(&ctx, target.format, settings.msaa);
    if samples != settings.msaa && targets.samples != samples {
        log::warn!(
            "{}× MSAA is not supported for {:?} here; using {samples}×",
            settings.msaa,
            target.format
        );
    }
    let size = settings.lit_size(target.width, target.height);
    if targets.size == size && targets.samples == samples && targets.format == Some(target.format) {
        return;
    }
    let make = |label, format, usage| attachment(&ctx.device, label, size, samples, format, usage);
    targets.color = (samples > 1).then(|| {
        make(
            "lit colour (MSAA)",
            target.format,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
    });
    targets.depth = Some(make("lit depth", DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT));
    targets.size = size;
    targets.samples = samples;
    targets.format = Some(target.format);
    Work::created(1 + u32::from(samples > 1)).send(&mut work);
}

/// What a lit pipeline is chosen by this frame: the target, the samples in
/// use, the ripple's noise and the shadow filter.
#[derive(bevy_ecs::system::SystemParam)]
pub struct LitKeys<'w> {
    target: Res<'w, FrameTarget>,
    targets: Res<'w, LitTargets>,
    ripple: Res<'w, Ripple>,
    shadow: Res<'w, ShadowSettings>,
}

impl LitKeys<'_> {
    /// The pipeline of `variant` (ripple or not) for meshes or exact spheres.
    fn key(&self, variant: bool, exact: bool) -> LitKey {
        LitKey {
            format: self.target.format,
            samples: self.targets.samples,
            ripple: variant,
            noise: self.ripple.noise,
            shadow_filter: self.shadow.filter,
            exact,
        }
    }
}

/// Creates the pipelines this frame's lit batches need, once each: a few
/// batches to look at, not every object (four scans of 100 000 draw items
/// took 1 ms a frame on the H200 host).
pub fn prepare_lit_pipelines(
    ctx: Res<GpuContext>,
    keys: LitKeys,
    batches: Res<Batches>,
    mut pipelines: ResMut<LitPipelines>,
    mut work: MessageWriter<Work>,
) {
    let mut done = Work::default();
    for variant in [false, true] {
        for exact in [false, true] {
            let drawn = |b: &Batch| b.count > 0 && b.ripple == variant && b.mesh.has_mesh() != exact;
            if batches.lit.iter().any(drawn) {
                done.pipelines_created += u32::from(pipelines.ensure(&ctx, keys.key(variant, exact)));
            }
        }
    }
    done.send(&mut work);
}

/// The buffers and textures the lit pass's group 0 binds.
#[derive(bevy_ecs::system::SystemParam)]
pub struct LitBindings<'w> {
    view: Res<'w, ViewUniform>,
    lights: Res<'w, PreparedLights>,
    maps: Res<'w, ShadowMaps>,
}

impl LitBindGroup {
    /// The bind group, once built.
    pub fn group(&self) -> Option<&wgpu::BindGroup> {
        self.group.as_ref()
    }
}

/// (Re)builds the group 0 bind group when what it binds was replaced.
pub fn prepare_lit_bind_group(
    ctx: Res<GpuContext>,
    bindings: LitBindings,
    pipelines: Res<LitPipelines>,
    mut bind_group: ResMut<LitBindGroup>,
) {
    let LitBindings { view, lights, maps } = bindings;
    let over = (maps.generation, view.0.generation(), lights.uniform.generation());
    if bind_group.built_over == Some(over) {
        return;
    }
    bind_group.group = Some(ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("lit view"),
        layout: &pipelines.view_layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: bindings::lit_view::VIEW,
                resource: view.0.buffer().as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: bindings::lit_view::LIGHTS,
                resource: lights.uniform.buffer().as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: bindings::lit_view::SHADOW_MAPS,
                resource: wgpu::BindingResource::TextureView(&maps.array_view),
            },
            wgpu::BindGroupEntry {
                binding: bindings::lit_view::SHADOW_SAMPLER,
                resource: wgpu::BindingResource::Sampler(&maps.sampler),
            },
        ],
    }));
    bind_group.built_over = Some(over);
}

/// What the lit pass renders into and with.
#[derive(bevy_ecs::system::SystemParam)]
pub struct LitState<'w> {
    keys: LitKeys<'w>,
    clear: Res<'w, ClearColor>,
    view: Res<'w, PreparedView>,
    pipelines: Res<'w, LitPipelines>,
    bind_group: Res<'w, LitBindGroup>,
    scaled: Res<'w, ScaledTarget>,
    splats: Res<'w, SplatMerge>,
}

/// Records the lit pass: clear, one instanced draw per (variant, mesh) of
/// the objects in view, resolve into the output.
pub fn lit_pass(
    state: LitState,
    draws: InstancedDraws,
    mut timer: ResMut<GpuTimer>,
    mut encoder: ResMut<FrameEncoder>,
    mut work: MessageWriter<Work>,
) {
    let LitState {
        keys,
        clear,
        view,
        pipelines,
        bind_group,
        scaled,
        splats,
    } = state;
    let (target, targets) = (&keys.target, &keys.targets);
    let (Some(encoder), Some(output), Some(depth), Some(group)) = (
        encoder.get(CommandPart::Lit),
        // At a render scale below 1, the smaller image that is upscaled after.
        scaled.view.as_ref().or(target.view.as_ref()),
        targets.depth.as_ref(),
        bind_group.group.as_ref(),
    ) else {
        return;
    };
    let (color, resolve_target) = match &targets.color {
        Some(msaa) => (msaa, Some(output)),
        None => (output, None),
    };
    let [r, g, b] = clear.0.as_dvec3().to_array();
    let clear_color = wgpu::Color { r, g, b, a: 1.0 };
    let merge = match (&splats.pipelines, &splats.group) {
        (Some(pipelines), Some(group)) if view.camera.is_some() => Some((pipelines, group)),
        _ => None,
    };
    // Covering, the splats' two triangles write every sample: the pass
    // loads instead of clearing. It then stores, since wgpu clears a
    // discarded target that a later pass loads.
    let covers = merge.is_some() && splats.covers;
    let (color_load, depth_load, store) = if covers {
        (wgpu::LoadOp::Load, wgpu::LoadOp::Load, wgpu::StoreOp::Store)
    } else {
        (
            wgpu::LoadOp::Clear(clear_color),
            wgpu::LoadOp::Clear(1.0),
            wgpu::StoreOp::Discard,
        )
    };
    let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("lit pass"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: color,
            depth_slice: None,
            resolve_target,
            ops: wgpu::Operations {
                load: color_load,
                // The multisampled target is only needed until it is resolved.
                store: if resolve_target.is_some() {
                    store
                } else {
                    wgpu::StoreOp::Store
                },
            },
        })],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: depth,
            depth_ops: Some(wgpu::Operations {
                load: depth_load,
                store,
            }),
            stencil_ops: None,
        }),
        timestamp_writes: timer.render_pass("lit"),
        occlusion_query_set: None,
        multiview_mask: None,
    });
    let mut done = Work {
        passes: 1,
        lit_passes: 1,
        ..Work::default()
    };
    if view.camera.is_none() {
        done.send(&mut work);
        return;
    }
    pass.set_bind_group(bindings::group::VIEW, group, &[]);
    // The exact spheres, rasterised and shaded in compute: one triangle,
    // and, covering, one more for the background they leave.
    let merged = if let Some((pipelines, group)) = merge {
        pass.set_bind_group(bindings::group::SPLATS, group, &[]);
        if covers {
            pass.set_pipeline(&pipelines.merge);
            pass.draw(0..3, 0..1);
            pass.set_pipeline(&pipelines.background);
            pass.set_blend_constant(clear_color);
            pass.draw(0..3, 0..1);
            done.draws += 2;
            done.triangles += 2;
        } else {
            pass.set_pipeline(&pipelines.tested);
            pass.draw(0..3, 0..1);
            done.draws += 1;
            done.triangles += 1;
        }
        true
    } else {
        false
    };
    for (variant, exact) in [(false, false), (false, true), (true, false), (true, true)] {
        let Some(pipeline) = pipelines.get(&keys.key(variant, exact)) else {
            continue;
        };
        let batches: Vec<_> = draws
            .batches
            .lit
            .iter()
            .filter(|b| b.ripple == variant && b.mesh.has_mesh() != exact)
            .collect();
        if batches.is_empty() {
            continue;
        }
        let objects: u32 = batches.iter().map(|b| b.count).sum();
        if exact && merged {
            done.instances += objects;
        } else if exact {
            pass.set_pipeline(pipeline);
            draws.draw_exact(&mut pass, 0, batches, &mut done);
        } else {
            pass.set_pipeline(pipeline);
            draws.draw(&mut pass, batches, &mut done);
        }
        if variant {
            done.ripple_draws += objects;
        } else {
            done.plain_draws += objects;
        }
    }
    drop(pass);
    done.send(&mut work);
}
