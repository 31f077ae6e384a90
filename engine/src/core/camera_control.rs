//! An orbit camera: the window turns mouse and wheel input into a
//! [`CameraInput`] resource, and [`control_camera`] turns that into the
//! camera entity's [`Camera`] eye and target. Orbit (yaw, pitch) about the
//! target, pan in the view plane, zoom as a factor on the distance, reset.

use bevy_ecs::prelude::*;
use glam::Vec3;

use super::components::Camera;

/// Input gathered since the last update, consumed by [`control_camera`].
#[derive(Resource, Debug, Clone, Copy, Default, PartialEq)]
pub struct CameraInput {
    /// Orbit drag, pixels (x right, y down).
    pub orbit: [f32; 2],
    /// Pan drag, pixels.
    pub pan: [f32; 2],
    /// Wheel steps; positive zooms in.
    pub zoom: f32,
    /// Return to the pose the camera had when the controller was attached.
    pub reset: bool,
    /// Viewport height, pixels (pan moves the target by one screen per screen dragged).
    pub viewport_height: f32,
}

impl CameraInput {
    /// Whether there is anything to apply.
    pub fn is_idle(&self) -> bool {
        self.orbit == [0.0; 2] && self.pan == [0.0; 2] && self.zoom == 0.0 && !self.reset
    }
}

/// Makes a [`Camera`] entity controllable. Remembers its starting pose for reset.
#[derive(Component, Debug, Clone, Copy, PartialEq)]
pub struct OrbitController {
    /// Radians per pixel of orbit drag.
    pub orbit_speed: f32,
    /// Distance factor per wheel step (< 1 zooms in).
    pub zoom_step: f32,
    /// Closest and farthest distance to the target.
    pub distance_range: (f32, f32),
    /// The pose to reset to: eye and target.
    pub home: (Vec3, Vec3),
}

impl OrbitController {
    /// A controller whose reset pose is `camera`'s.
    pub fn for_camera(camera: &Camera) -> Self {
        Self {
            orbit_speed: 0.005,
            zoom_step: 0.9,
            distance_range: (0.1, 1.0e4),
            home: (camera.eye, camera.target),
        }
    }
}

/// Pitch stays this far (radians) from straight up or down, so the view never
/// flips over the pole while dragging.
const PITCH_LIMIT: f32 = 1.55;

/// Applies [`CameraInput`] to every controlled camera, then clears it. Writes
/// the camera only when the input moves it.
pub fn control_camera(mut input: ResMut<CameraInput>, mut cameras: Query<(&mut Camera, &OrbitController)>) {
    if input.is_idle() {
        return;
    }
    let i = *input;
    *input = CameraInput {
        viewport_height: i.viewport_height,
        ..CameraInput::default()
    };
    for (mut camera, controller) in &mut cameras {
        let mut next = *camera;
        if i.reset {
            (next.eye, next.target) = controller.home;
        }
        let offset = next.eye - next.target;
        let distance = offset.length().max(1e-6);
        let mut yaw = offset.x.atan2(offset.z);
        let mut pitch = (offset.y / distance).clamp(-1.0, 1.0).asin();
        yaw -= i.orbit[0] * controller.orbit_speed;
        pitch = (pitch + i.orbit[1] * controller.orbit_speed).clamp(-PITCH_LIMIT, PITCH_LIMIT);
        let (lo, hi) = controller.distance_range;
        let distance = (distance * controller.zoom_step.powf(i.zoom)).clamp(lo, hi);
        let direction = Vec3::new(pitch.cos() * yaw.sin(), pitch.sin(), pitch.cos() * yaw.cos());
        if i.pan != [0.0; 2] {
            // One viewport height of drag moves the target by the visible height at its distance.
            let world_per_pixel = 2.0 * distance * (next.fov_y * 0.5).tan() / i.viewport_height.max(1.0);
            let forward = -direction;
            let right = forward.cross(Vec3::Y).try_normalize().unwrap_or(Vec3::X);
            let up = right.cross(forward);
            next.target += (-right * i.pan[0] + up * i.pan[1]) * world_per_pixel;
        }
        next.eye = next.target + direction * distance;
        if next.eye.is_finite() && next.target.is_finite() && next != *camera {
            *camera = next;
        }
    }
}
