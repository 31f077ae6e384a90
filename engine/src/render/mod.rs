//! The render side: a [`crate::Render`] schedule whose passes are systems in
//! [`RenderSet`]s (and, inside `Prepare`, [`PrepareSet`]s), configured once
//! and chained by [`schedule`]. Each feature is a plugin that adds its own
//! resources and systems; [`RenderPlugin`] adds them all.
//!
//! Requires a [`context::GpuContext`] and a [`FrameTarget`] resource.
//!
//! The modules depend on each other one way (a test checks there is no
//! cycle): [`data`] (settings, target, encoder, need, work) and the device
//! ([`context`]) at the bottom; [`upload`], [`gpu_types`], [`bindings`],
//! [`shaders`], [`readback`] (mapping a readback buffer), [`exact`] (the exact spheres' pipeline pieces),
//! [`draw_order`] (instances nearest first), [`occlusion`] (exact spheres
//! hidden by nearer ones) and [`parallel`] (per-object work over the
//! engine's pool) beside them; then the prepare steps in their
//! order —
//! [`view`], [`objects`] and [`meshes`], [`lights`], [`packed`] (the runs
//! the GPU's test packed), [`batches`] — then the passes ([`gpu_occlusion`],
//! [`shadow`], [`shadow_disks`], [`lit`], [`lit_splats`], [`scale`], [`overlay`], [`compute`]) and the frame's
//! edges ([`capture`], [`timing`], [`window_surface`]); [`target_memory`]
//! checks a size against the adapter before any target is created;
//! [`quality`] bundles the knobs that trade time for error. This
//! file sits on top and nothing imports it.

pub mod batches;
pub mod bindings;
pub mod capture;
pub mod compute;
pub mod context;
pub mod data;
pub mod draw_list;
pub mod draw_order;
pub mod exact;
pub mod gpu_occlusion;
pub mod gpu_types;
pub mod light_boxes;
pub mod lights;
pub mod lit;
pub mod lit_splats;
pub mod lod;
pub mod meshes;
pub mod objects;
pub mod occlusion;
pub mod overlay;
pub mod packed;
pub mod parallel;
pub mod quality;
pub mod readback;
pub mod scale;
pub mod schedule;
pub mod shaders;
pub mod shadow;
pub mod shadow_disks;
pub mod surface;
pub mod target_memory;
pub mod timing;
pub mod upload;
pub mod view;
pub mod window_surface;

pub use data::{FrameStats, FrameTarget, RenderSettings, SkipMode};
pub use schedule::{PrepareSet, RenderSet};

use bevy_ecs::prelude::*;

use crate::app::{App, Plugin, Render};

/// Adds every render feature: the frame's schedule, prepare, shadow, lit,
/// compute, capture, timing and level of detail.
pub struct RenderPlugin;

impl Plugin for RenderPlugin {
    fn build(&self, app: &mut App) {
        let ctx = app.world.resource::<context::GpuContext>().clone();
        app.add_plugin(schedule::SchedulePlugin)
            .add_plugin(lod::LodPlugin)
            .add_plugin(capture::CapturePlugin)
            .add_plugin(timing::TimingPlugin);
        app.world.init_resource::<meshes::MeshCache>();
        app.world.init_resource::<draw_list::DrawList>();
        app.world.init_resource::<draw_list::ShadowBatched>();
        app.world.init_resource::<draw_order::DrawOrder>();
        app.world.init_resource::<occlusion::OcclusionCulling>();
        app.world.init_resource::<occlusion::OcclusionDevice>();
        app.world.init_resource::<view::PreparedView>();
        app.world.init_resource::<light_boxes::LightBoxes>();
        app.insert_resource(view::ViewUniform::new(&ctx))
            .insert_resource(objects::ObjectBuffer::new(&ctx))
            .insert_resource(lights::PreparedLights::new(&ctx))
            .insert_resource(batches::Batches::new(&ctx));
        app.add_systems(
            Render,
            (view::prepare_view, light_boxes::prepare_light_boxes).in_set(PrepareSet::Camera),
        );
        app.add_systems(
            Render,
            (objects::prepare_objects, meshes::prepare_meshes)
                .chain()
                .in_set(PrepareSet::Objects),
        );
        app.add_systems(
            Render,
            (lights::prepare_lights, view::prepare_view_uniform)
                .chain()
                .in_set(PrepareSet::Lights),
        );
        app.add_systems(Render, batches::prepare_batches.in_set(PrepareSet::Batches));
        app.add_plugin(gpu_occlusion::GpuOcclusionPlugin)
            .add_plugin(shadow::ShadowPlugin)
            .add_plugin(shadow_disks::ShadowDisksPlugin)
            .add_plugin(lit::LitPlugin)
            .add_plugin(lit_splats::LitSplatsPlugin)
            .add_plugin(scale::ScalePlugin)
            .add_plugin(compute::ComputePlugin);
    }
}
