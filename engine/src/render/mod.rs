//! The render side: a [`crate::Render`] schedule whose passes are systems in
//! [`RenderSet`]s, configured once and chained. Each feature is a plugin that
//! adds its own resources and systems; [`RenderPlugin`] adds them all.
//!
//! Requires a [`context::GpuContext`] and a [`frame::FrameTarget`] resource.

pub mod batches;
pub mod bindings;
pub mod capture;
pub mod changes;
pub mod compute;
pub mod context;
pub mod frame;
pub mod gpu_types;
pub mod lit;
pub mod lod;
pub mod meshes;
pub mod objects;
pub mod overlay;
pub mod prepare;
pub mod shaders;
pub mod shadow;
pub mod surface;
pub mod timing;

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::app::{App, Plugin, Render, Update};
use crate::core::MotionSet;

/// The order of a frame. Configured once, chained; systems join with `.in_set`.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RenderSet {
    /// Start the encoder; components → `Gpu*` uploads; targets, meshes, pipelines.
    Prepare,
    /// One depth pass per shadow-casting light.
    Shadow,
    /// The lit ripple pass into the frame's output.
    Lit,
    /// UI drawn over the output (the window's egui panel), when added.
    Overlay,
    /// The compute job, when its inputs are new.
    Compute,
    /// Readback copies, then `queue.submit`.
    Submit,
    /// Collect readbacks: poll for the compute result; wait only for a requested capture.
    Readback,
}

/// Whether the engine skips work the frame doesn't need.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum SkipMode {
    /// Skip unchanged frames, unchanged uploads, culled draws, unneeded shadow
    /// maps and repeated dispatches; never wait for the GPU unless asked.
    #[default]
    WhenUnneeded,
    /// Everything every frame, as the original did: every pass, every upload,
    /// no culling, the dispatch and a CPU wait for its result. For comparison.
    Never,
}

/// Frame-wide render settings.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderSettings {
    /// Requested MSAA samples (1, 2, 4, 8); the adapter may give fewer.
    pub msaa: u32,
    /// Clear colour, linear RGBA (the original's black).
    pub clear_color: [f64; 4],
    /// Whether unneeded work is skipped.
    pub skip: SkipMode,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            msaa: 4,
            clear_color: [0.0, 0.0, 0.0, 1.0],
            skip: SkipMode::WhenUnneeded,
        }
    }
}

/// Adds every render feature: prepare, shadow, lit, compute, capture.
pub struct RenderPlugin;

impl Plugin for RenderPlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<context::GpuContext>().clone();
        app.edit_schedule(Render, |s| {
            s.configure_sets(
                (
                    RenderSet::Prepare,
                    RenderSet::Shadow,
                    RenderSet::Lit,
                    RenderSet::Overlay,
                    RenderSet::Compute,
                    RenderSet::Submit,
                    RenderSet::Readback,
                )
                    .chain(),
            );
        });
        app.world.init_resource::<RenderSettings>();
        app.world.init_resource::<lod::LodSettings>();
        app.world.init_resource::<frame::FrameEncoder>();
        app.world.init_resource::<frame::FrameStats>();
        app.world.init_resource::<frame::LastSubmission>();
        app.world.init_resource::<meshes::MeshCache>();
        app.world.init_resource::<prepare::DrawList>();
        app.world.init_resource::<prepare::PreparedLights>();
        app.world.init_resource::<prepare::ReportedInvalid>();
        app.world.init_resource::<capture::CaptureRequest>();
        app.world.init_resource::<capture::CapturedFrame>();
        app.world.init_resource::<capture::CaptureInFlight>();
        app.world.init_resource::<capture::LastCapture>();
        app.world.init_resource::<changes::FrameNeed>();
        app.world.init_resource::<timing::GpuTimings>();
        app.insert_resource(timing::GpuTimer::new(&ctx));
        app.insert_resource(prepare::ViewUniforms::new(&ctx));
        app.insert_resource(objects::ObjectBuffer::new(&ctx));
        app.insert_resource(batches::Batches::new(&ctx));
        // After motion (so the window can skip acquiring when nothing changed)
        // and again before rendering (for changes made in between).
        app.add_systems(Update, changes::detect_changes.after(MotionSet::Propagate));
        app.add_systems(
            Render,
            (
                changes::detect_changes,
                frame::begin_frame,
                timing::begin_timing,
                prepare::prepare_objects.run_if(changes::frame_needed),
                prepare::prepare_view_and_lights.run_if(changes::frame_needed),
                batches::prepare_batches.run_if(changes::frame_needed),
            )
                .chain()
                .in_set(RenderSet::Prepare),
        );
        app.add_systems(
            Render,
            (capture::encode_capture, timing::resolve_timing, frame::submit_frame)
                .chain()
                .in_set(RenderSet::Submit),
        );
        app.add_plugin(shadow::ShadowPlugin);
        app.add_plugin(lit::LitPlugin);
        app.add_plugin(compute::ComputePlugin);
        app.add_systems(
            Render,
            (capture::finish_capture, timing::collect_timing, changes::frame_done)
                .chain()
                .in_set(RenderSet::Readback),
        );
    }
}
