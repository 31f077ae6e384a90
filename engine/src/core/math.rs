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
/// bounding quad seen through `camera`: the eye is outside the sphere, and
/// the whole quad of `shaders/sphere.wgsl` (the square in the sphere's
/// tangent plane nearest the eye that circumscribes the silhouette cone) lies
/// beyond the near plane, so no part of it is clipped away. Every point of
/// that square is within √(r² + 2h²) of the centre, h the square's half-size
/// (d − r)·r / √(d² − r²), d the eye's distance; the test asks that ball to
/// clear the near plane, with a margin. A sphere that fails is drawn as its mesh.
pub fn sphere_quad_clears_near_plane(camera: &Camera, centre: Vec3, radius: f32) -> bool {
    QuadNearTest::new(camera).is_some_and(|t| t.clears(centre, radius))
}

/// [`sphere_quad_clears_near_plane`] for many spheres seen through one
/// camera: the camera's part (eye, unit view direction, near distance)
/// computed once, the same arithmetic per sphere.
#[derive(Debug, Clone, Copy)]
pub struct QuadNearTest {
    eye: glam::DVec3,
    forward: glam::DVec3,
    near: f64,
}

impl QuadNearTest {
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

    /// Whether the sphere's quad lies wholly beyond the near plane.
    pub fn clears(&self, centre: Vec3, radius: f32) -> bool {
        let (centre, radius) = (centre.as_dvec3(), f64::from(radius));
        let d = (centre - self.eye).length();
        let outside = d.is_finite() && d > radius * 1.001;
        if !outside || !radius.is_finite() {
            return false;
        }
        let half = (d - radius) * radius / ((d - radius) * (d + radius)).sqrt();
        let reach = (radius * radius + 2.0 * half * half).sqrt() * 1.01;
        (centre - self.eye).dot(self.forward) - reach > self.near * 1.01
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
    fn a_sphere_quad_clears_the_near_plane_only_when_the_whole_square_does() {
        let camera = crate::core::scene::default_camera();
        let forward = (camera.target - camera.eye).normalize();
        let at = |distance: f32| camera.eye + forward * distance;
        // Far in front: drawn exactly. Eye inside, or the sphere behind: not.
        assert!(sphere_quad_clears_near_plane(&camera, at(10.0), 1.0));
        assert!(!sphere_quad_clears_near_plane(&camera, at(0.5), 1.0));
        assert!(!sphere_quad_clears_near_plane(&camera, at(-5.0), 1.0));
        // Just outside the sphere, but its nearest point is inside the near plane.
        assert!(!sphere_quad_clears_near_plane(&camera, at(1.05), 1.0));
        // Whenever it says so, every corner of the square (built here as
        // the shader builds it) is beyond the near plane.
        let mut exact = 0;
        for step in 0..400 {
            let d = 1.01 + step as f32 * 0.01;
            let angle = (step % 7) as f32 * 0.05;
            let dir = (forward + Vec3::X * angle.tan()).normalize();
            let centre = camera.eye + dir * d;
            let (f, near) = (dir, d - 1.0);
            let half = near / (near * (d + 1.0)).sqrt();
            let helper = if f.y.abs() > 0.9 { Vec3::X } else { Vec3::Y };
            let u = helper.cross(f).normalize();
            let v = f.cross(u);
            let corners = [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)]
                .map(|(x, y)| camera.eye + f * near + (u * x + v * y) * half);
            let nearest = corners
                .iter()
                .map(|c| (*c - camera.eye).dot(forward))
                .fold(f32::MAX, f32::min);
            if sphere_quad_clears_near_plane(&camera, centre, 1.0) {
                exact += 1;
                assert!(nearest > camera.near, "d {d}, angle {angle}: a corner at {nearest}");
            }
        }
        // And it is not so cautious that close spheres always fall back.
        assert!(exact > 350, "{exact} of 400");
    }
}
