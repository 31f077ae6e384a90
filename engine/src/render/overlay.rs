//! An egui overlay drawn over the lit frame in the same encoder and the same
//! submission ([`RenderSet::Overlay`]), so a screenshot of the frame has it
//! too. Whoever runs egui (the window) stores its tessellated output in
//! [`OverlayFrame`]; a changed overlay needs a frame ([`need_overlay`]), an
//! unchanged one lets an idle, paused scene skip frames with the panel open.

use bevy_ecs::prelude::*;

use super::context::GpuContext;
use super::data::{CommandPart, FrameEncoder, FrameNeed, FrameTarget, NeedReason, Work};
use super::schedule::{RenderSet, frame_drawn};
use super::timing::GpuTimer;
use crate::app::{App, Plugin, Render};

/// What egui last produced, in physical pixels of the frame target.
#[derive(Resource, Default)]
pub struct OverlayFrame {
    /// Whether to draw it at all.
    pub visible: bool,
    /// Tessellated shapes (kept until replaced: a frame redrawn for a scene
    /// change shows the last overlay again).
    pub primitives: Vec<egui::ClippedPrimitive>,
    /// Texture uploads and frees not yet applied (taken by the pass).
    pub textures: egui::TexturesDelta,
    /// egui points to pixels.
    pub pixels_per_point: f32,
}

/// The egui renderer, created for the target format on first use.
#[derive(Resource, Default)]
pub struct OverlayRenderer {
    renderer: Option<(egui_wgpu::Renderer, wgpu::TextureFormat)>,
}

/// Adds the overlay pass.
pub struct OverlayPlugin;

impl Plugin for OverlayPlugin {
    fn build(&self, app: &mut App) {
        app.world.init_resource::<OverlayFrame>();
        app.world.init_resource::<OverlayRenderer>();
        app.add_systems(Render, need_overlay.in_set(RenderSet::Need));
        app.add_systems(Render, overlay_pass.in_set(RenderSet::Overlay).run_if(frame_drawn));
    }
}

/// New shapes (or textures) need the frame drawn.
pub fn need_overlay(overlay: Res<OverlayFrame>, mut need: ResMut<FrameNeed>) {
    if overlay.is_changed() {
        need.draw(NeedReason::Overlay);
    }
}

/// Uploads egui's textures and buffers and draws it over the resolved output.
pub fn overlay_pass(
    (ctx, target): (Res<GpuContext>, Res<FrameTarget>),
    mut overlay: ResMut<OverlayFrame>,
    mut renderer: ResMut<OverlayRenderer>,
    mut timer: ResMut<GpuTimer>,
    mut encoder: ResMut<FrameEncoder>,
    mut work: MessageWriter<Work>,
) {
    let (Some(encoder), Some(output)) = (encoder.get(CommandPart::Rest), target.view.as_ref()) else {
        return;
    };
    if renderer.renderer.as_ref().is_none_or(|(_, f)| *f != target.format) {
        let options = egui_wgpu::RendererOptions {
            dithering: false,
            ..Default::default()
        };
        renderer.renderer = Some((
            egui_wgpu::Renderer::new(&ctx.device, target.format, options),
            target.format,
        ));
        work.write(Work {
            pipelines_created: 1,
            ..Work::default()
        });
    }
    let Some((egui_renderer, _)) = renderer.renderer.as_mut() else {
        return;
    };
    let overlay = overlay.bypass_change_detection();
    let textures = std::mem::take(&mut overlay.textures);
    for (id, delta) in &textures.set {
        for delta in delta {
            egui_renderer.update_texture(&ctx.device, &ctx.queue, *id, delta);
        }
    }
    if overlay.visible && !overlay.primitives.is_empty() {
        let screen = egui_wgpu::ScreenDescriptor {
            size_in_pixels: [target.width, target.height],
            pixels_per_point: overlay.pixels_per_point.max(0.1),
        };
        let extra = egui_renderer.update_buffers(&ctx.device, &ctx.queue, encoder, &overlay.primitives, &screen);
        if !extra.is_empty() {
            ctx.queue.submit(extra);
        }
        let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("overlay pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: output,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: timer.render_pass("overlay"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        egui_renderer.render(&mut pass.forget_lifetime(), &overlay.primitives, &screen);
        work.write(Work {
            passes: 1,
            draws: overlay.primitives.len() as u32,
            ..Work::default()
        });
    }
    for id in &textures.free {
        egui_renderer.free_texture(id);
    }
    let mut textures = textures;
    textures.clear();
}

impl Drop for OverlayFrame {
    fn drop(&mut self) {
        // Deltas never applied (the window closed first) are dropped on purpose.
        self.textures.clear();
    }
}
