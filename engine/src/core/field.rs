//! The benchmark's second layout of many spheres, beside the spawner's
//! crowded cloud: a field in which every sphere is in view, apart from the
//! others and a few pixels across at 1080p (issue 13's "field"). Fixed, so
//! `bench perf` and the `frame_cpu` benchmark measure the same scene.

use bevy_ecs::prelude::*;
use glam::Vec3;

use super::components::{Camera, GlobalTransform, Material, Pivot, ShadowCaster, Sphere, Transform};
use super::motion::{SineTerm, Wander, WanderTerms};

/// Spawns `n` spheres in a field seen whole by `camera` on a target of
/// `aspect`: a grid of cells across the view (as many columns per row as the
/// aspect asks), one sphere per cell, on the ray through the cell's centre at
/// a distance that grows from 6 units (bottom row) to 60 (top row), with a
/// radius of 0.4 of the cell's width at that distance, so spheres never
/// overlap, every one is inside the view, and each is about 0.8 of a cell
/// across: at 1920 × 1080 and 100 000 spheres, 3.6 pixels. Each wanders by
/// a tenth of its radius (so every frame moves every sphere, as in the
/// cloud), casts a shadow and has its own colour.
pub fn spawn_field(world: &mut World, n: u32, camera: &Camera, aspect: f32) {
    let cols = ((f64::from(n) * f64::from(aspect)).sqrt().ceil() as u32).max(1);
    let rows = n.div_ceil(cols).max(1);
    let forward = (camera.target - camera.eye).normalize();
    let right = forward.cross(camera.up).normalize();
    let up = right.cross(forward);
    let tan_y = (camera.fov_y / 2.0).tan();
    let tan_x = tan_y * aspect;
    // Cells a little inside the view, so a sphere's edge stays in it too.
    let (half_w, half_h) = (tan_x * 0.95, tan_y * 0.95);
    let cell = 2.0 * half_w / cols as f32;
    for k in 0..n {
        let (i, j) = (k % cols, k / cols);
        let sx = -half_w + (i as f32 + 0.5) * cell;
        let sy = -half_h + (j as f32 + 0.5) * 2.0 * half_h / rows as f32;
        let depth = 6.0 + 54.0 * (j as f32 + 0.5) / rows as f32;
        let centre = camera.eye + (forward + right * sx + up * sy) * depth;
        let radius = 0.4 * cell * depth;
        let hue = (k as f32 * 0.618_034).fract();
        let term = |phase: f64| {
            WanderTerms::from_slice(&[SineTerm {
                amplitude: 0.1 * f64::from(radius),
                rate: 1.0,
                phase,
            }])
        };
        world.spawn((
            Sphere {
                radius,
                lat_bands: 32,
                lon_bands: 32,
            },
            Material {
                base_color: Vec3::new(hue, 1.0 - hue, 0.5),
                roughness: 0.5,
                metallic: 0.0,
                ripple: false,
            },
            Wander {
                origin: centre,
                axes: [term(0.0), term(1.0), term(2.0)],
            },
            Transform {
                translation: centre,
                pivot: Pivot::Local,
                ..Transform::default()
            },
            GlobalTransform::default(),
            ShadowCaster,
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_field_puts_every_sphere_in_view_at_least_a_few_pixels_across_without_overlap() {
        let camera = crate::core::scene::default_camera();
        let (width, height) = (1920.0f32, 1080.0f32);
        let mut world = World::new();
        spawn_field(&mut world, 100_000, &camera, width / height);
        let forward = (camera.target - camera.eye).normalize();
        let right = forward.cross(camera.up).normalize();
        let up = right.cross(forward);
        let tan_y = (camera.fov_y / 2.0).tan();
        let focal_px = height / 2.0 / tan_y;
        let spheres: Vec<(Vec3, f32)> = world
            .query::<(&Transform, &Sphere)>()
            .iter(&world)
            .map(|(t, s)| (t.translation, s.radius))
            .collect();
        assert_eq!(spheres.len(), 100_000);
        let mut smallest = f32::MAX;
        for &(c, r) in &spheres {
            let d = c - camera.eye;
            let z = d.dot(forward);
            // Its centre's image, pixels from the view's centre, and its image's radius.
            let (x, y) = (d.dot(right) / z * focal_px, d.dot(up) / z * focal_px);
            let image_radius = r / z * focal_px;
            smallest = smallest.min(2.0 * image_radius);
            assert!(
                x.abs() + image_radius < width / 2.0 && y.abs() + image_radius < height / 2.0,
                "a sphere leaves the view: ({x}, {y}) radius {image_radius}"
            );
        }
        assert!(smallest >= 3.0, "the smallest sphere is {smallest} px across");
        // Neighbours in a row are apart: the first two spheres do not touch.
        let (a, b) = (spheres[0], spheres[1]);
        assert!((a.0 - b.0).length() > a.1 + b.1);
    }
}
