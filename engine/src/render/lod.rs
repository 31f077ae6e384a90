//! Level of detail for spheres: each sphere is drawn with the fewest bands
//! of [`LOD_LADDER`] whose geometric error, projected to pixels at the
//! sphere's distance, stays within [`LodSettings::max_error_px`] — never more
//! than the bands its [`Sphere`] asks for, which stay the upper bound.
//!
//! The error of a UV sphere of `n` bands is the radial gap between the true
//! sphere and the mid-point of a quad's diagonal, `r (1 − cos(√2·π / n))`
//! (`reference::metrics::mesh_radial_error` measures it). One pixel at
//! distance `d` is `2 d tan(fov_y / 2) / height` world units. The meshes of
//! the ladder are unit spheres shared by every sphere of that level.

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use super::data::{FrameNeed, NeedReason};
use super::schedule::RenderSet;
use crate::app::{App, Plugin, Render};
use crate::core::components::{Camera, Sphere};

/// Adds level of detail: its settings, and the need for a frame when they change.
pub struct LodPlugin;

impl Plugin for LodPlugin {
    fn build(&self, app: &mut App) {
        app.world.init_resource::<LodSettings>();
        app.add_systems(Render, need_lod.in_set(RenderSet::Need));
    }
}

/// Changed settings draw the frame again (the bands of every sphere may change).
pub fn need_lod(lod: Res<LodSettings>, mut need: ResMut<FrameNeed>) {
    if lod.is_changed() {
        need.draw(NeedReason::Settings);
    }
}

/// The band counts LOD chooses from, coarse to fine (each about √2 times
/// the last, so the error drops by about half per step).
pub const LOD_LADDER: [u32; 11] = [8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256];

/// How much geometric error LOD allows.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LodSettings {
    /// Largest projected radial error, pixels; 0 (or not finite) turns LOD
    /// off, so every sphere is drawn with its own bands.
    pub max_error_px: f32,
}

impl Default for LodSettings {
    fn default() -> Self {
        Self { max_error_px: 0.5 }
    }
}

impl LodSettings {
    /// LOD off: every sphere drawn with its own bands.
    pub const OFF: Self = Self { max_error_px: 0.0 };

    /// Whether LOD picks bands.
    pub fn enabled(&self) -> bool {
        self.max_error_px.is_finite() && self.max_error_px > 0.0
    }
}

/// Largest radial deviation of a UV sphere of `bands` bands and `radius`,
/// in the radius's units: `r (1 − cos(√2·π / n))`.
pub fn radial_error(radius: f64, bands: u32) -> f64 {
    let angle = std::f64::consts::SQRT_2 * std::f64::consts::PI / f64::from(bands.max(1));
    radius * (1.0 - angle.min(std::f64::consts::PI).cos())
}

/// Pixels per world unit at distance 1 from a camera of `fov_y` over a
/// target `height` pixels tall.
pub fn pixels_per_unit_at_one(camera: &Camera, height: u32) -> f64 {
    f64::from(height) / (2.0 * (f64::from(camera.fov_y) / 2.0).tan())
}

/// The bands (latitude, longitude) to draw `sphere` with when its nearest
/// point is `distance` from the eye, with `pixels_per_unit_at_one` from
/// [`pixels_per_unit_at_one`]. With LOD off, at or inside the sphere, or
/// where even the finest level is too coarse, the sphere's own bands.
pub fn bands_for(sphere: &Sphere, distance: f64, pixels_per_unit_at_one: f64, lod: &LodSettings) -> (u32, u32) {
    let own = (sphere.lat_bands, sphere.lon_bands);
    if !lod.enabled() || distance.is_nan() || distance <= 0.0 || !pixels_per_unit_at_one.is_finite() {
        return own;
    }
    let scale = pixels_per_unit_at_one / distance;
    let radius = f64::from(sphere.radius);
    let fine_enough = |n: u32| radial_error(radius, n) * scale <= f64::from(lod.max_error_px);
    match LOD_LADDER.iter().copied().find(|&n| fine_enough(n)) {
        Some(n) => (n.min(own.0), n.min(own.1)),
        None => own,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::core::scene::default_camera;

    fn sphere(radius: f32, bands: u32) -> Sphere {
        Sphere::new(radius, bands, bands).unwrap()
    }

    #[test]
    fn radial_error_matches_the_closed_form_values() {
        // 1 − cos(√2π/40) = 0.0061558… (computed by hand from the series x²/2 − x⁴/24).
        let x = std::f64::consts::SQRT_2 * std::f64::consts::PI / 40.0;
        let series = x * x / 2.0 - x.powi(4) / 24.0 + x.powi(6) / 720.0;
        assert!((radial_error(1.0, 40) - series).abs() < 1e-9);
        assert!((radial_error(3.0, 40) - 3.0 * series).abs() < 1e-8);
        // Doubling the bands divides the error by about four.
        let ratio = radial_error(1.0, 32) / radial_error(1.0, 64);
        assert!((ratio - 4.0).abs() < 0.05, "{ratio}");
    }

    #[test]
    fn the_chosen_level_is_the_coarsest_within_the_threshold() {
        let lod = LodSettings::default();
        let ppu = pixels_per_unit_at_one(&default_camera(), 1080);
        let s = sphere(1.0, 256);
        for distance in [2.0, 5.0, 10.7, 20.0, 50.0, 200.0, 1000.0] {
            let (n, m) = bands_for(&s, distance, ppu, &lod);
            assert_eq!(n, m);
            let px = |b| radial_error(1.0, b) * ppu / distance;
            let i = LOD_LADDER.iter().position(|&b| b == n).expect("a ladder level");
            assert!(px(n) <= 0.5 || n == 256, "{distance}: {n} bands is {} px", px(n));
            if i > 0 {
                assert!(px(LOD_LADDER[i - 1]) > 0.5, "{distance}: a coarser level would do");
            }
        }
    }

    #[test]
    fn far_spheres_get_fewer_bands_and_the_own_bands_cap_them() {
        let lod = LodSettings::default();
        let ppu = pixels_per_unit_at_one(&default_camera(), 1080);
        let near = bands_for(&sphere(1.0, 256), 3.0, ppu, &lod);
        let far = bands_for(&sphere(1.0, 256), 1000.0, ppu, &lod);
        assert!(far.0 < near.0, "{near:?} {far:?}");
        assert_eq!(far.0, 8, "a sphere 1000 units away needs only the coarsest level");
        // The default sphere at the default distance wants 64 bands at 1080p: its own 40 cap it.
        assert_eq!(bands_for(&sphere(1.0, 40), 10.7, ppu, &lod), (40, 40));
        // Asymmetric bands are capped one by one.
        let s = Sphere::new(1.0, 40, 10).unwrap();
        assert_eq!(bands_for(&s, 1000.0, ppu, &lod), (8, 8));
        assert_eq!(bands_for(&s, 30.0, ppu, &lod).1, 10);
    }

    #[test]
    fn off_inside_or_degenerate_means_the_own_bands() {
        let ppu = pixels_per_unit_at_one(&default_camera(), 720);
        let s = sphere(1.0, 40);
        for lod in [LodSettings::OFF, LodSettings { max_error_px: f32::NAN }] {
            assert_eq!(bands_for(&s, 100.0, ppu, &lod), (40, 40));
        }
        let lod = LodSettings::default();
        assert_eq!(bands_for(&s, 0.0, ppu, &lod), (40, 40));
        assert_eq!(bands_for(&s, -1.0, ppu, &lod), (40, 40));
        assert_eq!(bands_for(&s, f64::NAN, ppu, &lod), (40, 40));
        assert_eq!(bands_for(&s, 100.0, f64::INFINITY, &lod), (40, 40));
    }
}
