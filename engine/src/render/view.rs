//! [`PrepareSet::Camera`](super::PrepareSet::Camera): the view this frame is
//! seen through — the active camera ([`crate::core::camera::active_camera`],
//! the same choice the ground truth makes), its matrices, its frustum and its
//! pixel scale for level of detail. After the lights
//! ([`PrepareSet::Lights`](super::PrepareSet::Lights)), the lit pass's `View`
//! uniform (camera, ripple, light count, shadow factor), uploaded when it changes.

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use glam::{Mat4, Vec4};

use super::context::GpuContext;
use super::data::{FrameTarget, RenderSettings, Work};
use super::gpu_types::GpuView;
use super::lights::PreparedLights;
use super::lod;
use super::upload::DirtyUpload;
use crate::core::camera::active_camera;
use crate::core::components::{Camera, Ripple, ShadowSettings};
use crate::core::math;
use crate::core::time::{Time, ripple_phase};

/// The frame's view.
#[derive(Resource)]
pub struct PreparedView {
    /// The camera seen through, if any is valid (without one the lit pass
    /// clears the frame and draws nothing).
    pub camera: Option<(Entity, Camera)>,
    /// Its clip-from-world for the target's aspect.
    pub clip_from_world: Mat4,
    /// Its frustum planes (see [`math::frustum_planes`]).
    pub frustum: [Vec4; 6],
    /// Pixels per world unit at distance 1, for level of detail.
    pub pixels_per_unit_at_one: f64,
}

impl Default for PreparedView {
    /// No camera yet.
    fn default() -> Self {
        Self {
            camera: None,
            clip_from_world: Mat4::IDENTITY,
            frustum: math::frustum_planes(Mat4::IDENTITY),
            pixels_per_unit_at_one: 0.0,
        }
    }
}

/// The `View` uniform (lit pass, group 0).
#[derive(Resource)]
pub struct ViewUniform(pub DirtyUpload<GpuView>);

impl ViewUniform {
    /// An empty uniform.
    pub fn new(ctx: &GpuContext) -> Self {
        Self(DirtyUpload::new(ctx, "view", wgpu::BufferUsages::UNIFORM, 1))
    }
}

/// Chooses the camera and derives its matrices. Each invalid camera is
/// reported once.
pub fn prepare_view(
    target: Res<FrameTarget>,
    settings: Res<RenderSettings>,
    cameras: Query<(Entity, &Camera)>,
    mut view: ResMut<PreparedView>,
    mut reported: Local<HashSet<Entity>>,
) {
    for (entity, camera) in &cameras {
        if let Err(e) = camera.validate()
            && reported.insert(entity)
        {
            log::error!("camera {entity} is not used: {e}");
        }
    }
    let view = &mut *view;
    view.camera = active_camera(cameras.iter());
    let camera = view.camera.map_or_else(crate::core::scene::default_camera, |(_, c)| c);
    view.clip_from_world = math::camera_clip_from_world(&camera, target.aspect());
    view.frustum = math::frustum_planes(view.clip_from_world);
    // Level of detail counts the lit pass's pixels, fewer at a render scale below 1.
    let (_, lit_height) = settings.lit_size(target.width, target.height);
    view.pixels_per_unit_at_one = lod::pixels_per_unit_at_one(&camera, lit_height);
}

/// What the `View` uniform is made of.
#[derive(bevy_ecs::system::SystemParam)]
pub struct ViewInputs<'w> {
    ctx: Res<'w, GpuContext>,
    settings: Res<'w, RenderSettings>,
    time: Res<'w, Time>,
    ripple: Res<'w, Ripple>,
    shadow: Res<'w, ShadowSettings>,
    view: Res<'w, PreparedView>,
    lights: Res<'w, PreparedLights>,
}

/// Uploads the `View` uniform when it changed.
pub fn prepare_view_uniform(inputs: ViewInputs, mut uniform: ResMut<ViewUniform>, mut work: MessageWriter<Work>) {
    let view = &inputs.view;
    let camera = view.camera.map_or_else(crate::core::scene::default_camera, |(_, c)| c);
    let ripple = &inputs.ripple;
    // The phase only matters when the ripple is on: otherwise it stays 0 and
    // time alone never causes an upload.
    let phase = if ripple.amplitude != 0.0 {
        ripple_phase(inputs.time.seconds, ripple.speed)
    } else {
        0.0
    };
    let gpu = GpuView {
        clip_from_world: view.clip_from_world,
        eye: camera.eye.extend(1.0),
        ripple_amplitude: ripple.amplitude,
        ripple_frequency: ripple.frequency,
        ripple_phase: phase,
        noise_scale: ripple.noise_scale,
        light_count: inputs.lights.count,
        shadow_factor: inputs.shadow.factor.clamp(0.0, 1.0),
        pad_a: 0,
        pad_b: 0,
    };
    let force = inputs.settings.skip.forced();
    uniform.0.write_one(&inputs.ctx, &gpu, force).send(&mut work);
}
