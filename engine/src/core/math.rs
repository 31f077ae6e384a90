//! Camera and light matrices, with wgpu's conventions (right-handed world,
//! clip-space depth in [0, 1]) and a look-at that never degenerates.

use glam::camera::rh::proj::directx;
use glam::{Mat4, Vec3, Vec4};

use super::components::{Camera, ShadowBox};

/// Below this |forward × up| the preferred up is treated as parallel to the view.
const PARALLEL_EPS: f32 = 1e-4;

/// An up vector usable with `forward`: `up` itself unless it is (nearly)
/// parallel to `forward`. Then the fallback is `−(f·û) w` with `w = X × û`
/// (for up = +Y: +Z when looking down, −Z when looking up), which is the limit
/// of the ordinary basis as the view approaches the pole from the −w side (the
/// default camera's side), so a camera or light passing overhead from there
/// does not roll. No choice is continuous from every side (the hairy-ball
/// theorem); this one is finite and orthonormal from all of them. Fixes the
/// original's NaN when a light or camera looks straight down.
pub fn usable_up(forward: Vec3, up: Vec3) -> Vec3 {
    let f = forward.normalize_or_zero();
    let u = up.normalize_or(Vec3::Y);
    if f.cross(u).length() > PARALLEL_EPS {
        return u;
    }
    let w = Vec3::X
        .cross(u)
        .try_normalize()
        .unwrap_or_else(|| u.cross(Vec3::Y).normalize_or(Vec3::Z));
    let sign = if f.dot(u) > 0.0 { -1.0 } else { 1.0 };
    w * sign
}

/// Right-handed view matrix from `eye` towards `target`; finite for every
/// `eye ≠ target`, whatever `up` is. The basis is built in f64 and rounded
/// once: near the parallel threshold `forward × up` is short, and in f32 its
/// cancellation would tilt the side axis by ~1e-3 out of orthogonality.
pub fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> Mat4 {
    let forward = target - eye;
    let up = usable_up(forward, up);
    glam::dcamera::rh::view::look_at_mat4(eye.as_dvec3(), target.as_dvec3(), up.as_dvec3()).as_mat4()
}

/// The camera's view matrix.
pub fn view_from_world(camera: &Camera) -> Mat4 {
    look_at(camera.eye, camera.target, camera.up)
}

/// The camera's perspective projection for a target of `aspect` = width / height.
pub fn clip_from_view(camera: &Camera, aspect: f32) -> Mat4 {
    directx::perspective(camera.fov_y, aspect.max(1e-6), camera.near, camera.far)
}

/// The camera's clip-from-world matrix.
pub fn camera_clip_from_world(camera: &Camera, aspect: f32) -> Mat4 {
    clip_from_view(camera, aspect) * view_from_world(camera)
}

/// A shadow-casting light's clip-from-world: an orthographic box from the
/// light's position looking at the box's target.
pub fn light_clip_from_world(light_position: Vec3, shadow_box: &ShadowBox) -> Mat4 {
    let b = shadow_box;
    let proj = directx::orthographic(
        -b.half_width,
        b.half_width,
        -b.half_height,
        b.half_height,
        b.near,
        b.far,
    );
    proj * look_at(light_position, b.target, Vec3::Y)
}

/// Planes of the frustum of `clip_from_world` (depth 0..1), as `n·p + d ≥ 0`
/// inside, normalised (Gribb & Hartmann's extraction from the matrix rows).
pub fn frustum_planes(clip_from_world: Mat4) -> [Vec4; 6] {
    let m = clip_from_world.transpose();
    let (r0, r1, r2, r3) = (m.x_axis, m.y_axis, m.z_axis, m.w_axis);
    [r3 + r0, r3 - r0, r3 + r1, r3 - r1, r2, r3 - r2].map(|p| p / p.truncate().length().max(1e-20))
}

/// Whether a sphere touches the frustum (conservative: a sphere near a
/// corner may pass although it is outside).
pub fn sphere_in_frustum(planes: &[Vec4; 6], centre: Vec3, radius: f32) -> bool {
    planes.iter().all(|p| p.truncate().dot(centre) + p.w >= -radius)
}

/// Whether the sphere (`centre`, `radius`) can be drawn exactly from its
/// bounding polygon seen through `camera`: the eye is outside the sphere,
/// and the whole polygon of `shaders/sphere.wgsl` (the hexagon in the
/// sphere's tangent plane nearest the eye that circumscribes the silhouette
/// cone) lies beyond the near plane, so no part of it is clipped away. With
/// h = (d − r)·r / √(d² − r²), d the eye's distance, the hexagon's corners
/// are 2h/√3 from the tangent point, so every point of it is within
/// √(r² + 4h²/3) of the centre, and within √(r² + 2h²) (a square's bound,
/// margins included); the test asks that ball to clear the near plane, with
/// a margin. A sphere that fails is drawn as its mesh.
pub fn sphere_bound_clears_near_plane(camera: &Camera, centre: Vec3, radius: f32) -> bool {
    BoundNearTest::new(camera).is_some_and(|t| t.clears(centre, radius))
}

/// [`sphere_bound_clears_near_plane`] for many spheres seen through one
/// camera: the camera's part (eye, unit view direction, near distance)
/// computed once, the same arithmetic per sphere.
#[derive(Debug, Clone, Copy)]
pub struct BoundNearTest {
    eye: glam::DVec3,
    forward: glam::DVec3,
    near: f64,
}

impl BoundNearTest {
    /// The test for `camera`; none when it has no view direction (eye on
    /// its target), where no sphere can be drawn exactly.
    pub fn new(camera: &Camera) -> Option<Self> {
        let eye = camera.eye.as_dvec3();
        let forward = (camera.target.as_dvec3() - eye).normalize_or_zero();
        (forward != glam::DVec3::ZERO).then_some(Self {
            eye,
            forward,
            near: f64::from(camera.near),
        })
    }

    /// Whether the sphere's polygon lies wholly beyond the near plane.
    ///
    /// The reach √(r² + 2h²) is r·√((3d − r)/(d + r)), which lies between r
    /// and √3·r for d > r: a sphere whose centre is further than √3·r past
    /// the margin clears, one within r does not, and only the few between
    /// (close to the near plane) take the square roots. For 100 000 spheres
    /// the roots and the division had been a third of the objects step.
    #[inline]
    pub fn clears(&self, centre: Vec3, radius: f32) -> bool {
        let (offset, r) = (centre.as_dvec3() - self.eye, f64::from(radius));
        let d2 = offset.length_squared();
        let outside = d2.is_finite() && d2 > (r * 1.001) * (r * 1.001);
        if !outside || !r.is_finite() {
            return false;
        }
        let room = offset.dot(self.forward) - self.near * 1.01;
        if room > 1.01 * 1.732_050_808 * r {
            return true;
        }
        if room <= 1.01 * r {
            return false;
        }
        let d = d2.sqrt();
        room > 1.01 * r * ((3.0 * d - r) / (d + r)).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_straight_down_is_finite_and_orthonormal() {
        for (eye, target) in [
            (Vec3::new(0.0, 10.0, 0.0), Vec3::ZERO),
            (Vec3::new(0.0, -3.0, 0.0), Vec3::ZERO),
            (Vec3::new(1.0, 5.0, 1.0), Vec3::new(1.0, -5.0, 1.0)),
        ] {
            let m = look_at(eye, target, Vec3::Y);
            assert!(m.is_finite(), "look_at({eye}, {target}) has NaN: {m}");
            let r = glam::Mat3::from_mat4(m);
            let err = (r * r.transpose() - glam::Mat3::IDENTITY)
                .to_cols_array()
                .iter()
                .fold(0f32, |a, b| a.max(b.abs()));
            assert!(err < 1e-5, "rotation part not orthonormal (err {err})");
            // The target is straight ahead: on the view's -Z axis.
            let t = m.transform_point3(target);
            assert!(t.x.abs() < 1e-4 && t.y.abs() < 1e-4 && t.z < 0.0, "target maps to {t}");
        }
    }

    #[test]
    fn light_box_maps_its_corners_to_clip_bounds() {
        let b = ShadowBox::default();
        let light = Vec3::new(5.0, 5.0, 0.0);
        let m = light_clip_from_world(light, &b);
        let f = (b.target - light).normalize();
        let near_centre = m.project_point3(light + f * b.near);
        let far_centre = m.project_point3(light + f * b.far);
        assert!(near_centre.z.abs() < 1e-5 && (far_centre.z - 1.0).abs() < 1e-5);
        assert!(near_centre.truncate().length() < 1e-5);
    }

    #[test]
    fn the_near_tests_shortcuts_agree_with_the_squares_reach() {
        // The reach as the doc derives it, √(r² + 2h²) with h = (d − r)·r/√(d² − r²),
        // against `clears` and its two shortcuts, for spheres on both sides
        // of every threshold.
        let camera = crate::core::scene::default_camera();
        let test = BoundNearTest::new(&camera).expect("the default camera looks somewhere");
        let forward = (camera.target - camera.eye).normalize();
        let (mut agree, mut near_threshold, mut cleared) = (0, 0, 0u32);
        for i in 0..200_000u32 {
            let k = f64::from(i);
            // Radii from 10⁻⁵ to 10² (the near plane at 0.1 is then from
            // 10⁴ radii away to a hundredth of one), the nearest point of
            // the margin from −r to 2.5r away, off the axis by up to 2r.
            let radius = 10f64.powf((k * 0.618_034).fract() * 7.0 - 5.0);
            let along = f64::from(camera.near) * 1.01 + ((k * 0.414_213).fract() * 3.5 - 1.0) * radius;
            let side = ((k * 0.732_05).fract() - 0.5) * 4.0 * radius;
            let centre = camera.eye + forward * along as f32 + Vec3::X * side as f32;
            let (offset, r) = ((centre - camera.eye).as_dvec3(), f64::from(radius as f32));
            let d = offset.length();
            let expected = d > r * 1.001 && {
                let h = (d - r) * r / ((d - r) * (d + r)).sqrt();
                offset.dot(forward.as_dvec3()) - (r * r + 2.0 * h * h).sqrt() * 1.01 > f64::from(camera.near) * 1.01
            };
            cleared += u32::from(expected);
            if test.clears(centre, radius as f32) == expected {
                agree += 1;
            } else {
                near_threshold += 1;
            }
        }
        // Only a rounding's worth of spheres, exactly on the threshold, may differ.
        assert!(near_threshold <= 2, "{near_threshold} differ, {agree} agree");
        assert!(
            cleared > 20_000 && cleared < 180_000,
            "{cleared} of 200 000 clear: both sides sampled"
        );
    }

    #[test]
    fn a_sphere_bound_clears_the_near_plane_only_when_the_whole_hexagon_does() {
        let camera = crate::core::scene::default_camera();
        let forward = (camera.target - camera.eye).normalize();
        let at = |distance: f32| camera.eye + forward * distance;
        // Far in front: drawn exactly. Eye inside, or the sphere behind: not.
        assert!(sphere_bound_clears_near_plane(&camera, at(10.0), 1.0));
        assert!(!sphere_bound_clears_near_plane(&camera, at(0.5), 1.0));
        assert!(!sphere_bound_clears_near_plane(&camera, at(-5.0), 1.0));
        // Just outside the sphere, but its nearest point is inside the near plane.
        assert!(!sphere_bound_clears_near_plane(&camera, at(1.05), 1.0));
        // Whenever it says so, every corner of the hexagon (built here as
        // the shader builds it, margins included) is beyond the near plane:
        // the polygon is convex, so its nearest point is a corner.
        let mut exact = 0;
        for step in 0..400 {
            let d = 1.01 + step as f32 * 0.01;
            let angle = (step % 7) as f32 * 0.05;
            let dir = (forward + Vec3::X * angle.tan()).normalize();
            let centre = camera.eye + dir * d;
            let (f, near) = (dir, d - 1.0);
            let half = near / (near * (d + 1.0)).sqrt() * 1.001;
            let helper = if f.y.abs() > 0.9 { Vec3::X } else { Vec3::Y };
            let u = helper.cross(f).normalize();
            let v = f.cross(u);
            let step = std::f32::consts::TAU / 6.0;
            let corners = [0.0f32, 1.0, 2.0, 3.0, 4.0, 5.0].map(|k| {
                let a = (k + 0.5) * step;
                let (x, y) = (
                    a.cos() * 1.0001 / (0.5 * step).cos(),
                    a.sin() * 1.0001 / (0.5 * step).cos(),
                );
                camera.eye + f * near + (u * x + v * y) * half
            });
            let nearest = corners
                .iter()
                .map(|c| (*c - camera.eye).dot(forward))
                .fold(f32::MAX, f32::min);
            if sphere_bound_clears_near_plane(&camera, centre, 1.0) {
                exact += 1;
                assert!(nearest > camera.near, "d {d}, angle {angle}: a corner at {nearest}");
            }
        }
        // And it is not so cautious that close spheres always fall back.
        assert!(exact > 350, "{exact} of 400");
    }
}
