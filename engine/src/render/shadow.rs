//! Shadow maps: one depth layer per shadow-casting light, rendered from that
//! light with its orthographic box (meshes rasterised, exact spheres
//! ray-cast along the light's axis), and sampled by the lit pass through a
//! comparison sampler. Depth bias (constant and slope-scaled) is part of the
//! pipeline and follows [`ShadowSettings`].
//!
//! The map is created in the state it is used in (render attachment, then
//! texture binding): wgpu tracks the transitions, so the original's wrong
//! first barrier cannot happen here.

use bevy_ecs::prelude::*;
use bytemuck::Zeroable;

use super::batches::InstancedDraws;
use super::bindings;
use super::context::GpuContext;
use super::data::{CommandPart, FrameEncoder, RenderSettings, Work};
use super::draw_list::{DrawList, MeshKey};
use super::exact;
use super::gpu_types::{GpuShadowView, GpuShadowViewSlot, MAX_SHADOW_LIGHTS, UNIFORM_STRIDE};
use super::lights::PreparedLights;
use super::meshes::{MESH_PRIMITIVE, mesh_vertex_state};
use super::objects::ObjectBuffer;
use super::schedule::{PrepareSet, RenderSet, frame_drawn};
use super::shaders;
use super::timing::GpuTimer;
use super::upload::DirtyUpload;
use crate::app::{App, Plugin, Render};
use crate::core::components::ShadowSettings;

/// Frames a smaller fitted map must suffice before the maps shrink.
pub const SHRINK_AFTER: u32 = 30;

/// Depth format of the shadow maps.
pub const SHADOW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Adds shadow maps and the shadow pass.
pub struct ShadowPlugin;

impl Plugin for ShadowPlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<GpuContext>().clone();
        let maps = ShadowMaps::new(&ctx);
        let pipeline = ShadowPipeline::new(&ctx, &app.world.resource::<ObjectBuffer>().layout, &maps.view_layout);
        app.insert_resource(maps).insert_resource(pipeline);
        app.add_systems(Render, prepare_shadow_maps.in_set(PrepareSet::Targets));
        app.add_systems(Render, shadow_pass.in_set(RenderSet::Shadow).run_if(frame_drawn));
    }
}

/// The depth map array and the per-light view uniforms.
#[derive(Resource)]
pub struct ShadowMaps {
    /// Array texture, one layer per casting light (1 × 1 with one layer when there are none).
    pub texture: wgpu::Texture,
    /// View of all layers, for sampling.
    pub array_view: wgpu::TextureView,
    /// One view per layer, for rendering.
    pub layer_views: Vec<wgpu::TextureView>,
    /// Side in texels.
    pub size: u32,
    /// Frames the layers have needed at most half of `size`.
    smaller_for: u32,
    /// Layers in use this frame.
    pub active_layers: u32,
    /// The comparison sampler.
    pub sampler: wgpu::Sampler,
    /// Bumped whenever the texture is recreated, so bind groups over it are rebuilt.
    pub generation: u64,
    /// Layout of the shadow pass's group 0.
    pub view_layout: wgpu::BindGroupLayout,
    /// One `GpuShadowView` per layer, at `UNIFORM_STRIDE`.
    pub views: DirtyUpload<GpuShadowViewSlot>,
    /// Bind group over `views` (which never grows: it has a slot per possible layer).
    pub view_bind_group: wgpu::BindGroup,
}

impl ShadowMaps {
    fn new(ctx: &GpuContext) -> Self {
        let view_layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow view layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: bindings::shadow_view::SHADOW_VIEW,
                // The exact spheres' fragments read the light's axis from it.
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<GpuShadowView>() as u64),
                },
                count: None,
            }],
        });
        debug_assert_eq!(std::mem::size_of::<GpuShadowViewSlot>() as u64, UNIFORM_STRIDE);
        let views = DirtyUpload::new(
            ctx,
            "shadow views",
            wgpu::BufferUsages::UNIFORM,
            MAX_SHADOW_LIGHTS as u64,
        );
        let view_bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow views"),
            layout: &view_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: bindings::shadow_view::SHADOW_VIEW,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: views.buffer(),
                    offset: 0,
                    size: wgpu::BufferSize::new(std::mem::size_of::<GpuShadowView>() as u64),
                }),
            }],
        });
        let sampler = ctx.device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow comparison sampler"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let layers = if ctx.info.backend == wgpu::Backend::Gl { 2 } else { 1 };
        let (texture, array_view, layer_views) = Self::create_texture(ctx, 1, layers);
        Self {
            texture,
            array_view,
            layer_views,
            size: 1,
            smaller_for: 0,
            active_layers: 0,
            sampler,
            generation: 0,
            view_layout,
            views,
            view_bind_group,
        }
    }

    fn create_texture(
        ctx: &GpuContext,
        size: u32,
        layers: u32,
    ) -> (wgpu::Texture, wgpu::TextureView, Vec<wgpu::TextureView>) {
        let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow maps"),
            size: wgpu::Extent3d {
                width: size,
                height: size,
                depth_or_array_layers: layers,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: SHADOW_FORMAT,
            // COPY_SRC: tests read the maps back.
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let array_view = texture.create_view(&wgpu::TextureViewDescriptor {
            label: Some("shadow maps (array)"),
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let layer_views = (0..layers)
            .map(|layer| {
                texture.create_view(&wgpu::TextureViewDescriptor {
                    label: Some("shadow map layer"),
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: layer,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect();
        (texture, array_view, layer_views)
    }
}

/// The depth-only pipelines, rebuilt when the bias settings change: meshes'
/// (from the start) and exact spheres' (when a frame first has an exact caster).
#[derive(Resource)]
pub struct ShadowPipeline {
    layout: wgpu::PipelineLayout,
    module: wgpu::ShaderModule,
    /// The pipeline for meshes.
    pub pipeline: wgpu::RenderPipeline,
    /// The pipeline for exact spheres, once needed.
    pub exact: Option<wgpu::RenderPipeline>,
    bias: (i32, u32),
}

/// A shadow map's depth state: written, tested with `compare`, no bias (a
/// fragment that writes its depth brings its own).
pub(super) fn depth_written(compare: wgpu::CompareFunction) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: SHADOW_FORMAT,
        depth_write_enabled: Some(true),
        depth_compare: Some(compare),
        stencil: Default::default(),
        bias: Default::default(),
    }
}

/// A fragment stage that writes depth alone: `entry_point` of `module`,
/// with its pipeline `constants`.
pub(super) fn depth_fragment<'a>(
    module: &'a wgpu::ShaderModule,
    entry_point: &'a str,
    constants: &'a [(&'a str, f64)],
) -> wgpu::FragmentState<'a> {
    wgpu::FragmentState {
        module,
        entry_point: Some(entry_point),
        compilation_options: wgpu::PipelineCompilationOptions {
            constants,
            ..Default::default()
        },
        targets: &[],
    }
}

impl ShadowPipeline {
    fn new(ctx: &GpuContext, object_layout: &wgpu::BindGroupLayout, view_layout: &wgpu::BindGroupLayout) -> Self {
        let mut groups = [None, None];
        groups[bindings::group::VIEW as usize] = Some(view_layout);
        groups[bindings::group::OBJECT as usize] = Some(object_layout);
        let layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow pipeline layout"),
            bind_group_layouts: &groups,
            immediate_size: 0,
        });
        let module = shaders::SHADOW_MODULE.create(&ctx.device, ctx.shader_features());
        let settings = ShadowSettings::default();
        let pipeline = Self::create(ctx, &layout, &module, &settings);
        Self {
            layout,
            module,
            pipeline,
            exact: None,
            bias: (settings.constant_bias, settings.slope_bias.to_bits()),
        }
    }

    /// The exact spheres' pipeline: the square ray-cast along the light's
    /// axis, the depth written with the bias the rasteriser would have added.
    fn create_exact(
        ctx: &GpuContext,
        layout: &wgpu::PipelineLayout,
        module: &wgpu::ShaderModule,
        s: &ShadowSettings,
    ) -> wgpu::RenderPipeline {
        let constants = [
            ("CONSTANT_BIAS", f64::from(s.constant_bias)),
            ("SLOPE_BIAS", f64::from(s.slope_bias)),
        ];
        ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow pipeline (exact spheres)"),
            layout: Some(layout),
            vertex: exact::vertex_state(module, "vs_shadow_sphere"),
            primitive: exact::PRIMITIVE,
            depth_stencil: Some(depth_written(wgpu::CompareFunction::LessEqual)),
            multisample: Default::default(),
            fragment: Some(depth_fragment(module, "fs_shadow_sphere", &constants)),
            multiview_mask: None,
            cache: None,
        })
    }

    fn create(
        ctx: &GpuContext,
        layout: &wgpu::PipelineLayout,
        module: &wgpu::ShaderModule,
        s: &ShadowSettings,
    ) -> wgpu::RenderPipeline {
        ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow pipeline"),
            layout: Some(layout),
            vertex: mesh_vertex_state(module, "vs_shadow"),
            primitive: MESH_PRIMITIVE,
            depth_stencil: Some(wgpu::DepthStencilState {
                format: SHADOW_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                bias: wgpu::DepthBiasState {
                    constant: s.constant_bias,
                    slope_scale: s.slope_bias,
                    clamp: 0.0,
                },
            }),
            multisample: Default::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        })
    }
}

/// What the shadow maps are prepared from.
#[derive(bevy_ecs::system::SystemParam)]
pub struct ShadowInputs<'w> {
    ctx: Res<'w, GpuContext>,
    settings: Res<'w, ShadowSettings>,
    render: Res<'w, RenderSettings>,
    lights: Res<'w, PreparedLights>,
    draws: Res<'w, DrawList>,
}

/// Sizes the map array for this frame's shadow layers and uploads their
/// views; rebuilds the pipelines if the bias changed, and creates the exact
/// spheres' when a caster first needs it.
pub fn prepare_shadow_maps(
    inputs: ShadowInputs,
    mut maps: ResMut<ShadowMaps>,
    mut pipeline: ResMut<ShadowPipeline>,
    mut work: MessageWriter<Work>,
) {
    let ShadowInputs {
        ctx,
        settings,
        render,
        lights,
        draws,
    } = inputs;
    let mut done = Work::default();
    let layers = lights.shadow_layers.len() as u32;
    let max_side = ctx.device.limits().max_texture_dimension_2d;
    // The side the fitted layers need; grown at once, shrunk only after it
    // has been at most half for SHRINK_AFTER frames, so a caster crossing a
    // power of two does not recreate the maps every frame.
    let needed = lights
        .shadow_layers
        .iter()
        .map(|l| l.texels)
        .max()
        .unwrap_or(1)
        .min(max_side);
    let size = if layers == 0 {
        1
    } else if needed > maps.size || maps.size == 1 {
        maps.smaller_for = 0;
        needed
    } else if needed * 2 <= maps.size {
        maps.smaller_for += 1;
        if maps.smaller_for >= SHRINK_AFTER {
            needed
        } else {
            maps.size
        }
    } else {
        maps.smaller_for = 0;
        maps.size
    };
    // GL makes a one-layer texture a plain 2D texture, which a `D2Array`
    // view then samples as empty; two layers keep it an array there.
    let min_layers = if ctx.info.backend == wgpu::Backend::Gl { 2 } else { 1 };
    let want_layers = layers.max(min_layers);
    if maps.size != size || maps.layer_views.len() as u32 != want_layers {
        let doing = format!("creating {want_layers} shadow maps of {size}²");
        match ctx.allocating(&doing, || ShadowMaps::create_texture(&ctx, size, want_layers)) {
            Ok((texture, array_view, layer_views)) => {
                maps.smaller_for = 0;
                maps.texture = texture;
                maps.array_view = array_view;
                maps.layer_views = layer_views;
                maps.size = size;
                maps.generation += 1;
                done.resources_created += 1;
            }
            Err(e) => {
                // Keep the maps we have; the error reaches the caller at the end of the frame.
                ctx.report(&doing, &e);
                done.send(&mut work);
                return;
            }
        }
    }
    maps.active_layers = layers;
    let slots: Vec<GpuShadowViewSlot> = lights
        .shadow_layers
        .iter()
        .map(|layer| GpuShadowViewSlot {
            view: GpuShadowView {
                clip_from_world: layer.map_from_world,
            },
            ..GpuShadowViewSlot::zeroed()
        })
        .collect();
    done += maps.views.write(&ctx, &slots, render.skip.forced());
    let bias = (settings.constant_bias, settings.slope_bias.to_bits());
    if pipeline.bias != bias {
        let rebuilt = ShadowPipeline::create(&ctx, &pipeline.layout, &pipeline.module, &settings);
        pipeline.pipeline = rebuilt;
        pipeline.exact = None;
        pipeline.bias = bias;
        done.pipelines_created += 1;
    }
    let exact_caster = || {
        draws
            .items
            .iter()
            .any(|d| d.casts_shadow && d.mesh == MeshKey::SphereExact)
    };
    if pipeline.exact.is_none() && layers > 0 && exact_caster() {
        let created = ShadowPipeline::create_exact(&ctx, &pipeline.layout, &pipeline.module, &settings);
        pipeline.exact = Some(created);
        done.pipelines_created += 1;
    }
    done.send(&mut work);
}

/// Layers whose exact spheres' depths were rasterised before the shadow
/// pass (by `shadow_disks`, this frame), and how their pass writes them: one
/// triangle, after the meshes (`pipeline`) or, where `covers`, first and in
/// place of the clear (`cover`); `group` at the layer's dynamic offset.
#[derive(Resource, Default)]
pub struct ShadowMerge {
    /// The merge through the depth test, after the layer's meshes.
    pub pipeline: Option<wgpu::RenderPipeline>,
    /// The merge over every texel, first in an uncleared pass.
    pub cover: Option<wgpu::RenderPipeline>,
    /// This frame's [`super::data::MergeStart`]: whether `cover` is drawn.
    pub covers: bool,
    /// Its group 0, bound at `layer · UNIFORM_STRIDE`.
    pub group: Option<wgpu::BindGroup>,
    /// This frame's merged layers.
    pub layers: Vec<u32>,
}

impl ShadowMerge {
    /// Whether the merges stand in for the clears this frame.
    fn covering(&self) -> bool {
        self.covers && self.cover.is_some()
    }

    /// Records layer `layer`'s merge into its pass.
    fn record(&self, pass: &mut wgpu::RenderPass<'_>, layer: u32, work: &mut Work) {
        let pipeline = if self.covering() { &self.cover } else { &self.pipeline };
        let (Some(pipeline), Some(group)) = (pipeline, &self.group) else {
            return;
        };
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[(u64::from(layer) * UNIFORM_STRIDE) as u32]);
        pass.draw(0..3, 0..1);
        work.draws += 1;
        work.triangles += 1;
    }
}

/// What the shadow pass draws from.
#[derive(bevy_ecs::system::SystemParam)]
pub struct ShadowDraws<'w> {
    maps: Res<'w, ShadowMaps>,
    pipeline: Res<'w, ShadowPipeline>,
    draws: InstancedDraws<'w>,
    merge: Option<Res<'w, ShadowMerge>>,
}

/// Records one depth pass per shadow layer, drawing the casters inside that
/// light's box, one instanced draw per mesh. A layer whose exact spheres the
/// shadow disks rasterised merges their depths after its meshes, or, with
/// [`super::data::MergeStart::Cover`], is not cleared: its merge writes
/// every texel first (their depths, or the clear's value), then its meshes
/// draw. No layer (no casting light, or none with a caster and a receiver
/// in its box): no pass.
pub fn shadow_pass(
    draws: ShadowDraws,
    mut timer: ResMut<GpuTimer>,
    mut encoder: ResMut<FrameEncoder>,
    mut work: MessageWriter<Work>,
) {
    let ShadowDraws {
        maps,
        pipeline,
        draws,
        merge,
    } = draws;
    let Some(encoder) = encoder.get(CommandPart::Shadows) else {
        return;
    };
    if maps.active_layers == 0 {
        return;
    }
    let mut done = Work::default();
    encoder.push_debug_group("shadow passes");
    for layer in 0..maps.active_layers {
        let merged = merge.as_deref().filter(|m| m.layers.contains(&layer));
        // A covering merge's triangle writes every texel: no clear.
        let covering = merged.filter(|m| m.covering());
        let load = if covering.is_some() {
            wgpu::LoadOp::Load
        } else {
            wgpu::LoadOp::Clear(1.0)
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow pass"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &maps.layer_views[layer as usize],
                depth_ops: Some(wgpu::Operations {
                    load,
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: timer.render_pass("shadow"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        done.passes += 1;
        done.shadow_passes += 1;
        if let Some(merge) = covering {
            merge.record(&mut pass, layer, &mut done);
        }
        pass.set_pipeline(&pipeline.pipeline);
        pass.set_bind_group(
            bindings::group::VIEW,
            &maps.view_bind_group,
            &[(u64::from(layer) * UNIFORM_STRIDE) as u32],
        );
        let batches = draws.batches.shadow.get(layer as usize).map_or(&[][..], Vec::as_slice);
        draws.draw(&mut pass, batches, &mut done);
        if let Some(merge) = merged {
            if covering.is_none() {
                merge.record(&mut pass, layer, &mut done);
            }
        } else if let Some(exact) = &pipeline.exact
            && batches.iter().any(|b| b.mesh == MeshKey::SphereExact)
        {
            pass.set_pipeline(exact);
            draws.draw_exact(&mut pass, 1 + layer as usize, batches, &mut done);
        }
    }
    encoder.pop_debug_group();
    done.send(&mut work);
}
