//! Triangle meshes built on the CPU: the seed's UV sphere and a ground plane.
//!
//! Vertices are positions and normals; indices are u32 and wound
//! counter-clockwise seen from outside (wgpu's default front face). The
//! original wound them clockwise for Direct3D's default; the triangles are the
//! same, their vertex order is reversed.

use std::f64::consts::{PI, TAU};

use super::components::{Plane, Sphere};
use crate::error::SceneError;

/// A mesh ready for upload.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeshData {
    /// Vertex positions, local space.
    pub positions: Vec<[f32; 3]>,
    /// Unit normals, one per vertex.
    pub normals: Vec<[f32; 3]>,
    /// Triangle list indices.
    pub indices: Vec<u32>,
}

impl MeshData {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

/// The UV sphere of the seed document: for θ = lat·π/L and φ = lon·2π/N,
/// `x = r cos φ sin θ, y = r cos θ, z = r sin φ sin θ`, (L+1)(N+1) vertices
/// (the seam is duplicated). Triangles that collapse at the poles are left out.
pub fn sphere_mesh(sphere: &Sphere) -> Result<MeshData, SceneError> {
    sphere.validate()?;
    let (l, n) = (sphere.lat_bands, sphere.lon_bands);
    let r = f64::from(sphere.radius);
    let count = ((l + 1) * (n + 1)) as usize;
    let mut mesh = MeshData {
        positions: Vec::with_capacity(count),
        normals: Vec::with_capacity(count),
        indices: Vec::with_capacity(6 * (l as usize - 1) * n as usize),
    };
    for lat in 0..=l {
        let theta = f64::from(lat) * PI / f64::from(l);
        let (sin_t, cos_t) = theta.sin_cos();
        for lon in 0..=n {
            let phi = f64::from(lon) * TAU / f64::from(n);
            let (sin_p, cos_p) = phi.sin_cos();
            let unit = [cos_p * sin_t, cos_t, sin_p * sin_t];
            mesh.normals.push(unit.map(|c| c as f32));
            mesh.positions.push(unit.map(|c| (c * r) as f32));
        }
    }
    for lat in 0..l {
        for lon in 0..n {
            let first = lat * (n + 1) + lon;
            let second = first + n + 1;
            if lat != 0 {
                mesh.indices.extend_from_slice(&[first, first + 1, second]);
            }
            if lat != l - 1 {
                mesh.indices.extend_from_slice(&[second, first + 1, second + 1]);
            }
        }
    }
    Ok(mesh)
}

/// The largest distance from the sphere's surface to the mesh, relative to the
/// radius, as the closed form r(1 − cos(√2·π/n)) for n bands estimates it
/// (the centre of a quad of angular size π/n × 2π/n... bounded by the diagonal).
pub fn sphere_error_bound(radius: f32, bands: u32) -> f64 {
    f64::from(radius) * (1.0 - (std::f64::consts::SQRT_2 * PI / f64::from(bands.max(1))).cos())
}

/// Two triangles spanning the plane's extent at local y = 0, normal +Y.
pub fn plane_mesh(plane: &Plane) -> Result<MeshData, SceneError> {
    plane.validate()?;
    let (x, z) = (plane.half_extent.x, plane.half_extent.y);
    Ok(MeshData {
        positions: vec![[-x, 0.0, -z], [x, 0.0, -z], [x, 0.0, z], [-x, 0.0, z]],
        normals: vec![[0.0, 1.0, 0.0]; 4],
        // Counter-clockwise seen from +Y.
        indices: vec![0, 2, 1, 0, 3, 2],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn tri(mesh: &MeshData, t: usize) -> [Vec3; 3] {
        [0, 1, 2].map(|k| Vec3::from(mesh.positions[mesh.indices[3 * t + k] as usize]))
    }

    #[test]
    fn sphere_counts_follow_the_bands() {
        let mesh = sphere_mesh(&Sphere::new(1.0, 40, 40).expect("valid")).expect("mesh");
        assert_eq!(mesh.positions.len(), 41 * 41);
        // 2 triangles per quad, less one per quad in the two pole rows.
        assert_eq!(mesh.triangle_count(), 2 * 40 * 40 - 2 * 40);
        assert!(mesh.indices.iter().all(|&i| (i as usize) < mesh.positions.len()));
    }

    #[test]
    fn sphere_vertices_lie_on_the_sphere_with_outward_unit_normals() {
        let mesh = sphere_mesh(&Sphere::new(2.5, 7, 11).expect("valid")).expect("mesh");
        for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
            let (p, n) = (Vec3::from(*p), Vec3::from(*n));
            assert!((p.length() - 2.5).abs() < 1e-5, "vertex {p} is off the sphere");
            assert!((n.length() - 1.0).abs() < 1e-6, "normal {n} is not unit");
            assert!((p / 2.5 - n).length() < 1e-5, "normal {n} is not radial at {p}");
        }
    }

    #[test]
    fn sphere_triangles_face_outward_and_none_is_degenerate() {
        let mesh = sphere_mesh(&Sphere::new(1.0, 12, 16).expect("valid")).expect("mesh");
        for t in 0..mesh.triangle_count() {
            let [a, b, c] = tri(&mesh, t);
            let n = (b - a).cross(c - a);
            assert!(n.length() > 1e-6, "triangle {t} is degenerate");
            assert!(n.dot(a + b + c) > 0.0, "triangle {t} is wound clockwise from outside");
        }
    }

    #[test]
    fn plane_faces_up() {
        let mesh = plane_mesh(&Plane {
            half_extent: glam::Vec2::new(3.0, 2.0),
        })
        .expect("mesh");
        for t in 0..2 {
            let [a, b, c] = tri(&mesh, t);
            assert!((b - a).cross(c - a).y > 0.0, "plane triangle {t} faces down");
        }
    }

    #[test]
    fn invalid_spheres_are_errors_naming_the_field() {
        let cases = [
            (
                Sphere {
                    radius: 1.0,
                    lat_bands: 2,
                    lon_bands: 40,
                },
                "sphere.lat_bands",
            ),
            (
                Sphere {
                    radius: 1.0,
                    lat_bands: 40,
                    lon_bands: 0,
                },
                "sphere.lon_bands",
            ),
            (
                Sphere {
                    radius: 0.0,
                    lat_bands: 40,
                    lon_bands: 40,
                },
                "sphere.radius",
            ),
            (
                Sphere {
                    radius: -1.0,
                    lat_bands: 40,
                    lon_bands: 40,
                },
                "sphere.radius",
            ),
            (
                Sphere {
                    radius: f32::NAN,
                    lat_bands: 40,
                    lon_bands: 40,
                },
                "sphere.radius",
            ),
            (
                Sphere {
                    radius: f32::INFINITY,
                    lat_bands: 40,
                    lon_bands: 40,
                },
                "sphere.radius",
            ),
            (
                Sphere {
                    radius: 1.0,
                    lat_bands: 40,
                    lon_bands: MAX_BANDS_PLUS_ONE,
                },
                "sphere.lon_bands",
            ),
        ];
        for (sphere, field) in cases {
            let err = sphere_mesh(&sphere).expect_err("must be refused").to_string();
            assert!(err.contains(field), "error {err:?} should name {field}");
        }
    }

    const MAX_BANDS_PLUS_ONE: u32 = crate::core::components::MAX_BANDS + 1;

    #[test]
    fn measured_deviation_is_below_the_closed_form_bound() {
        for bands in [8u32, 16, 40] {
            let sphere = Sphere::new(1.0, bands, bands).expect("valid");
            let mesh = sphere_mesh(&sphere).expect("mesh");
            let mut worst = 0.0f32;
            for t in 0..mesh.triangle_count() {
                let [a, b, c] = tri(&mesh, t);
                worst = worst.max(1.0 - ((a + b + c) / 3.0).length());
            }
            let bound = sphere_error_bound(1.0, bands) as f32;
            assert!(
                worst > 0.0 && worst <= bound,
                "{bands} bands: centroid deviation {worst} vs bound {bound}"
            );
        }
    }
}
