//! Render scale: with [`RenderSettings::render_scale`] below 1 the lit pass
//! draws into [`ScaledTarget`] (plain data, in [`super::data`]), a texture of the scaled size, and
//! [`upscale_pass`] stretches it over the frame's output with bilinear
//! filtering (one full-screen triangle, `shaders/upscale.wgsl`). At scale 1
//! nothing here exists and the lit pass resolves straight into the output.
//!
//! The knob trades the lit pass's per-pixel cost (ray casts, shading, MSAA
//! samples) for blur; the budget controller ([`crate::budget`]) turns it.

use std::collections::HashMap;

use bevy_ecs::prelude::*;

use super::bindings;
use super::context::GpuContext;
use super::data::{CommandPart, FrameEncoder, FrameTarget, RenderSettings, ScaledTarget, Work};
use super::schedule::{PrepareSet, RenderSet, frame_drawn};
use super::shaders;
use super::timing::GpuTimer;
use crate::app::{App, Plugin, Render};

/// Adds render scale: the smaller target before the lit targets, the upscale after the lit pass.
pub struct ScalePlugin;

impl Plugin for ScalePlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<GpuContext>().clone();
        app.insert_resource(UpscalePipelines::new(&ctx))
            .insert_resource(ScaledTarget::default());
        app.add_systems(
            Render,
            prepare_scaled_target
                .in_set(PrepareSet::Targets)
                .before(super::lit::prepare_lit_targets),
        );
        app.add_systems(
            Render,
            upscale_pass
                .in_set(RenderSet::Lit)
                .after(super::lit::lit_pass)
                .run_if(frame_drawn),
        );
    }
}

/// The upscale pipelines, one per output format, with their layout and sampler.
#[derive(Resource)]
pub struct UpscalePipelines {
    group_layout: wgpu::BindGroupLayout,
    layout: wgpu::PipelineLayout,
    module: wgpu::ShaderModule,
    sampler: wgpu::Sampler,
    cache: HashMap<wgpu::TextureFormat, wgpu::RenderPipeline>,
}

impl UpscalePipelines {
    fn new(ctx: &GpuContext) -> Self {
        let group_layout = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("upscale layout"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: bindings::upscale::SOURCE,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: bindings::upscale::SAMPLER,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("upscale pipeline layout"),
            bind_group_layouts: &[Some(&group_layout)],
            immediate_size: 0,
        });
        let sampler = ctx.device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("upscale sampler"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        Self {
            group_layout,
            layout,
            module: shaders::UPSCALE_MODULE.create(&ctx.device, ctx.shader_features()),
            sampler,
            cache: HashMap::new(),
        }
    }

    /// Creates the pipeline for `format` unless cached; returns whether it was created.
    pub fn ensure(&mut self, ctx: &GpuContext, format: wgpu::TextureFormat) -> bool {
        if self.cache.contains_key(&format) {
            return false;
        }
        let pipeline = ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("upscale pipeline"),
            layout: Some(&self.layout),
            vertex: wgpu::VertexState {
                module: &self.module,
                entry_point: Some("vs_upscale"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &self.module,
                entry_point: Some("fs_upscale"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        self.cache.insert(format, pipeline);
        true
    }
}

/// Creates, resizes or drops the scaled target to follow the render scale and the output.
pub fn prepare_scaled_target(
    ctx: Res<GpuContext>,
    target: Res<FrameTarget>,
    settings: Res<RenderSettings>,
    mut pipelines: ResMut<UpscalePipelines>,
    mut scaled: ResMut<ScaledTarget>,
    mut work: MessageWriter<Work>,
) {
    if target.width == 0 || target.height == 0 {
        return;
    }
    let size = settings.lit_size(target.width, target.height);
    if size == (target.width, target.height) {
        if scaled.view.is_some() {
            *scaled = ScaledTarget::default();
        }
        return;
    }
    let mut done = Work::default();
    done.pipelines_created += u32::from(pipelines.ensure(&ctx, target.format));
    if scaled.size == size && scaled.format == Some(target.format) && scaled.view.is_some() {
        done.send(&mut work);
        return;
    }
    let view = ctx
        .device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("lit colour (scaled)"),
            size: wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: target.format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        })
        .create_view(&wgpu::TextureViewDescriptor::default());
    let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("upscale source"),
        layout: &pipelines.group_layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: bindings::upscale::SOURCE,
                resource: wgpu::BindingResource::TextureView(&view),
            },
            wgpu::BindGroupEntry {
                binding: bindings::upscale::SAMPLER,
                resource: wgpu::BindingResource::Sampler(&pipelines.sampler),
            },
        ],
    });
    *scaled = ScaledTarget {
        view: Some(view),
        group: Some(group),
        size,
        format: Some(target.format),
    };
    done.resources_created += 1;
    done.send(&mut work);
}

/// Stretches the scaled lit image over the output, when there is one.
pub fn upscale_pass(
    target: Res<FrameTarget>,
    scaled: Res<ScaledTarget>,
    pipelines: Res<UpscalePipelines>,
    mut timer: ResMut<GpuTimer>,
    mut encoder: ResMut<FrameEncoder>,
    mut work: MessageWriter<Work>,
) {
    let (Some(encoder), Some(output), Some(group), Some(pipeline)) = (
        encoder.get(CommandPart::Lit),
        target.view.as_ref(),
        scaled.group.as_ref(),
        pipelines.cache.get(&target.format),
    ) else {
        return;
    };
    let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("upscale pass"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: output,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                // The triangle covers every pixel: nothing to load or clear.
                load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: timer.render_pass("upscale"),
        occlusion_query_set: None,
        multiview_mask: None,
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, group, &[]);
    pass.draw(0..3, 0..1);
    drop(pass);
    Work {
        passes: 1,
        draws: 1,
        ..Work::default()
    }
    .send(&mut work);
}
