//! Whether a frame must be rendered at all. [`detect_changes`] runs at the end
//! of the update schedule and again at the start of the render schedule (each
//! instance sees changes since its own last run, so changes made between the
//! two are caught too); a frame is needed when anything that affects the
//! picture changed since the last rendered frame. When nothing did, the
//! passes don't run, a requested capture returns the last image, and the
//! window presents nothing new (its last frame stays on screen).

use bevy_ecs::prelude::*;

use super::capture::{CaptureRequest, LastCapture};
use super::frame::FrameTarget;
use super::lod::LodSettings;
use super::overlay::OverlayFrame;
use super::{RenderSettings, SkipMode};
use crate::core::components::*;
use crate::core::time::Time;

/// Whether the next render must draw.
#[derive(Resource, Debug)]
pub struct FrameNeed {
    /// Something changed since the last rendered frame (or none was rendered).
    pub needed: bool,
}

impl Default for FrameNeed {
    fn default() -> Self {
        Self { needed: true }
    }
}

/// Everything the picture depends on that lives in components.
type Visual = Or<(
    Changed<GlobalTransform>,
    Changed<Sphere>,
    Changed<Plane>,
    Changed<Material>,
    Changed<PointLight>,
    Changed<Camera>,
    Changed<ShadowCaster>,
)>;

/// Marks the frame needed when anything visual changed.
#[allow(clippy::too_many_arguments)]
pub fn detect_changes(
    changed: Query<(), Visual>,
    mut removed_spheres: RemovedComponents<Sphere>,
    mut removed_planes: RemovedComponents<Plane>,
    mut removed_lights: RemovedComponents<PointLight>,
    mut removed_cameras: RemovedComponents<Camera>,
    mut removed_casters: RemovedComponents<ShadowCaster>,
    (time, ripple, shadow): (Res<Time>, Res<Ripple>, Res<ShadowSettings>),
    (settings, target, lod): (Res<RenderSettings>, Res<FrameTarget>, Option<Res<LodSettings>>),
    (capture, last_capture): (Res<CaptureRequest>, Res<LastCapture>),
    overlay: Option<Res<OverlayFrame>>,
    mut need: ResMut<FrameNeed>,
    mut last_time: Local<Option<f64>>,
) {
    let removed = removed_spheres.read().count()
        + removed_planes.read().count()
        + removed_lights.read().count()
        + removed_cameras.read().count()
        + removed_casters.read().count();
    // Time alone changes the picture only through the ripple.
    let time_matters = ripple.amplitude != 0.0 && *last_time != Some(time.seconds);
    *last_time = Some(time.seconds);
    if settings.skip == SkipMode::Never
        || removed > 0
        || !changed.is_empty()
        || time_matters
        || ripple.is_changed()
        || shadow.is_changed()
        || settings.is_changed()
        || target.is_changed()
        || lod.is_some_and(|l| l.is_changed())
        || overlay.is_some_and(|o| o.is_changed())
        // Pixels asked for and none kept from the last drawn frame: draw it again.
        || (capture.0 && last_capture.0.is_none())
    {
        need.needed = true;
    }
}

/// Run condition: the frame must be drawn.
pub fn frame_needed(need: Res<FrameNeed>) -> bool {
    need.needed
}

/// After a drawn frame: nothing is needed until something changes.
pub fn frame_done(mut need: ResMut<FrameNeed>) {
    need.needed = false;
}
