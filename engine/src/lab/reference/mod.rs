//! Ground truth: an independent CPU renderer of the same scene state, in
//! f64, sharing none of the GPU path's approximations. Rays from a pinhole
//! camera meet the spheres and planes analytically (exact normals, no
//! tessellation), shading is [`shade`]'s f64 twin of the lit pass, and each
//! light's shadow is a ray cast, not a map: a point is in shadow when it lies
//! outside the light's box (the seed's rule) or when a caster lies between it
//! and the light along the box's axis. The seed's shadow is an orthographic
//! projection, so the ray runs parallel to the box axis, towards the light's
//! image plane. Each pixel averages `n × n` stratified, jittered samples over
//! its area, which is the box filter MSAA approximates.
//!
//! [`ReferenceScene::from_world`] reads the live World (after an update), so
//! any scene the engine renders can be checked; [`metrics`] compares frames.

pub mod metrics;
pub mod shade;

use bevy_ecs::prelude::*;
use glam::{DVec3, Vec3};

use crate::core::camera::active_camera_in;
use crate::core::components::*;
use crate::core::limits::MAX_LIGHTS;
use crate::core::math::usable_up;
use crate::core::time::{Time, ripple_phase};
use shade::{RippleParams, cook_torrance, ripple_normal};

/// A sphere as the truth sees it: centre and radius.
#[derive(Debug, Clone, Copy)]
pub struct RefSphere {
    /// World centre.
    pub centre: DVec3,
    /// Radius.
    pub radius: f64,
    /// Its material.
    pub material: RefMaterial,
    /// Whether it blocks light.
    pub casts: bool,
}

/// A bounded plane: centre, unit normal, in-plane axes and half extents.
#[derive(Debug, Clone, Copy)]
pub struct RefPlane {
    /// Centre.
    pub centre: DVec3,
    /// Unit normal (local +Y).
    pub normal: DVec3,
    /// Unit local X and Z in world space.
    pub axes: [DVec3; 2],
    /// Half sizes along them.
    pub half: [f64; 2],
    /// Its material.
    pub material: RefMaterial,
    /// Whether it blocks light.
    pub casts: bool,
}

/// A material in f64.
#[derive(Debug, Clone, Copy)]
pub struct RefMaterial {
    /// Linear base colour.
    pub base: DVec3,
    /// Perceptual roughness.
    pub roughness: f64,
    /// Metalness.
    pub metallic: f64,
    /// Whether the ripple applies.
    pub ripple: bool,
}

impl From<&Material> for RefMaterial {
    fn from(m: &Material) -> Self {
        Self {
            base: m.base_color.as_dvec3(),
            roughness: f64::from(m.roughness),
            metallic: f64::from(m.metallic),
            ripple: m.ripple,
        }
    }
}

/// A light with its shadow frame.
#[derive(Debug, Clone, Copy)]
pub struct RefLight {
    /// Position.
    pub position: DVec3,
    /// Colour × intensity.
    pub radiance: DVec3,
    /// Colour × ambient fraction.
    pub ambient: DVec3,
    /// The shadow box's frame, when the light casts: right, up, forward (unit),
    /// half width, half height, near, far.
    pub shadow: Option<([DVec3; 3], f64, f64, f64, f64)>,
}

/// Everything the truth needs, extracted from a World.
#[derive(Debug, Clone)]
pub struct ReferenceScene {
    /// Camera eye.
    pub eye: DVec3,
    /// Unit forward, right, up of the camera.
    pub basis: [DVec3; 3],
    /// tan(fov_y / 2).
    pub tan_half_fov: f64,
    /// Near and far distances along forward.
    pub near_far: (f64, f64),
    /// Spheres.
    pub spheres: Vec<RefSphere>,
    /// Planes.
    pub planes: Vec<RefPlane>,
    /// Lights (the first 8, as the GPU shades).
    pub lights: Vec<RefLight>,
    /// The ripple.
    pub ripple: RippleParams,
    /// Direct light kept in shadow.
    pub shadow_factor: f64,
    /// Background, linear.
    pub clear: DVec3,
}

/// What one pixel of the truth is made of, besides its colour.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PixelInfo {
    /// Fraction of samples that hit a sphere.
    pub sphere: f64,
    /// Fraction of samples on a plane that some caster shadows (inside its box).
    pub cast_shadow: f64,
}

/// A rendered ground-truth frame.
#[derive(Debug, Clone)]
pub struct ReferenceFrame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Linear RGB per pixel, row-major.
    pub color: Vec<DVec3>,
    /// Coverage per pixel.
    pub info: Vec<PixelInfo>,
}

enum Hit {
    Sphere(usize),
    Plane(usize),
}

impl ReferenceScene {
    /// The scene in `world` as the next render would draw it: through the
    /// renderer's camera ([`crate::core::camera::active_camera`]), with up to
    /// [`MAX_LIGHTS`] lights in entity order, like the renderer. `None`
    /// without a valid camera.
    pub fn from_world(world: &mut World) -> Option<Self> {
        let (_, camera) = active_camera_in(world)?;
        let eye = camera.eye.as_dvec3();
        let forward = (camera.target - camera.eye).normalize().as_dvec3();
        let up = usable_up(camera.target - camera.eye, camera.up).as_dvec3();
        let right = forward.cross(up).normalize();
        let up = right.cross(forward);
        let spheres = world
            .query::<(&Sphere, &Material, &GlobalTransform, Option<&ShadowCaster>)>()
            .iter(world)
            .map(|(s, m, g, c)| RefSphere {
                centre: g.world_from_local.transform_point3(Vec3::ZERO).as_dvec3(),
                radius: f64::from(s.radius),
                material: m.into(),
                casts: c.is_some(),
            })
            .collect();
        let planes = world
            .query::<(&Plane, &Material, &GlobalTransform, Option<&ShadowCaster>)>()
            .iter(world)
            .map(|(p, m, g, c)| {
                let w = g.world_from_local.as_dmat4();
                RefPlane {
                    centre: w.transform_point3(DVec3::ZERO),
                    normal: w.transform_vector3(DVec3::Y).normalize(),
                    axes: [
                        w.transform_vector3(DVec3::X).normalize(),
                        w.transform_vector3(DVec3::Z).normalize(),
                    ],
                    half: [f64::from(p.half_extent.x), f64::from(p.half_extent.y)],
                    material: m.into(),
                    casts: c.is_some(),
                }
            })
            .collect();
        let mut lights: Vec<(Entity, PointLight, Vec3)> = world
            .query::<(Entity, &PointLight, &GlobalTransform)>()
            .iter(world)
            .map(|(e, l, g)| (e, *l, g.translation()))
            .collect();
        lights.sort_by_key(|(e, _, _)| e.index_u32());
        let lights = lights
            .into_iter()
            .take(MAX_LIGHTS)
            .map(|(_, l, p)| {
                let b = l.shadow_box;
                let shadow = l.casts_shadow.then(|| {
                    let d = b.target - p;
                    let f = d.normalize_or(Vec3::NEG_Y).as_dvec3();
                    let u = usable_up(d, Vec3::Y).as_dvec3();
                    let r = f.cross(u).normalize();
                    let u = r.cross(f);
                    (
                        [r, u, f],
                        f64::from(b.half_width),
                        f64::from(b.half_height),
                        f64::from(b.near),
                        f64::from(b.far),
                    )
                });
                RefLight {
                    position: p.as_dvec3(),
                    radiance: (l.color * l.intensity).as_dvec3(),
                    ambient: (l.color * l.ambient).as_dvec3(),
                    shadow,
                }
            })
            .collect();
        let ripple = *world.resource::<Ripple>();
        let t = world.resource::<Time>().seconds;
        let clear = world
            .get_resource::<ClearColor>()
            .map_or(DVec3::ZERO, |c| c.0.as_dvec3());
        Some(Self {
            eye,
            basis: [forward, right, up],
            tan_half_fov: f64::from(camera.fov_y * 0.5).tan(),
            near_far: (f64::from(camera.near), f64::from(camera.far)),
            spheres,
            planes,
            lights,
            ripple: RippleParams {
                amplitude: f64::from(ripple.amplitude),
                frequency: f64::from(ripple.frequency),
                phase: if ripple.amplitude != 0.0 {
                    f64::from(ripple_phase(t, ripple.speed))
                } else {
                    0.0
                },
                noise_scale: f64::from(ripple.noise_scale),
                noise: ripple.noise,
            },
            shadow_factor: f64::from(world.resource::<ShadowSettings>().factor.clamp(0.0, 1.0)),
            clear,
        })
    }

    /// The nearest surface along `o + t·d` with t in (`t_min`, `t_max`).
    fn intersect(&self, o: DVec3, d: DVec3, t_min: f64, t_max: f64, casters_only: bool) -> Option<(f64, Hit)> {
        let mut best: Option<(f64, Hit)> = None;
        for (i, s) in self.spheres.iter().enumerate() {
            if casters_only && !s.casts {
                continue;
            }
            let oc = o - s.centre;
            let b = oc.dot(d);
            let c = oc.length_squared() - s.radius * s.radius;
            let disc = b * b - c;
            if disc < 0.0 {
                continue;
            }
            let sq = disc.sqrt();
            for t in [-b - sq, -b + sq] {
                if t > t_min && t < t_max && best.as_ref().is_none_or(|(bt, _)| t < *bt) {
                    best = Some((t, Hit::Sphere(i)));
                    break;
                }
            }
        }
        for (i, p) in self.planes.iter().enumerate() {
            if casters_only && !p.casts {
                continue;
            }
            let denom = p.normal.dot(d);
            if denom.abs() < 1e-12 {
                continue;
            }
            let t = (p.centre - o).dot(p.normal) / denom;
            if t <= t_min || t >= t_max || best.as_ref().is_some_and(|(bt, _)| t >= *bt) {
                continue;
            }
            let rel = o + d * t - p.centre;
            if rel.dot(p.axes[0]).abs() <= p.half[0] && rel.dot(p.axes[1]).abs() <= p.half[1] {
                best = Some((t, Hit::Plane(i)));
            }
        }
        best
    }

    /// Visibility of `light`'s direct term at `p` (1 lit, the factor in shadow),
    /// and whether a caster (not the outside-the-box rule) caused the shadow.
    fn visibility(&self, light: &RefLight, p: DVec3) -> (f64, bool) {
        let Some(([r, u, f], hw, hh, near, far)) = light.shadow else {
            return (1.0, false);
        };
        let rel = p - light.position;
        let (x, y, z) = (rel.dot(r), rel.dot(u), rel.dot(f));
        if x.abs() > hw || y.abs() > hh || z < near || z > far {
            return (self.shadow_factor, false);
        }
        // Towards the light's image plane, parallel to the box axis; only
        // casters between the point and the box's near plane count.
        let eps = 1e-6 * (1.0 + p.length());
        match self.intersect(p, -f, eps, z - near, true) {
            Some(_) => (self.shadow_factor, true),
            None => (1.0, false),
        }
    }

    /// Radiance and coverage of one camera ray.
    fn trace(&self, d: DVec3) -> (DVec3, bool, bool) {
        let forward = self.basis[0];
        let cos = d.dot(forward);
        let (near, far) = self.near_far;
        // Clip like the rasterizer: only depths (along forward) in [near, far].
        let Some((t, hit)) = self.intersect(self.eye, d, near / cos, far / cos, false) else {
            return (self.clear, false, false);
        };
        let p = self.eye + d * t;
        let (n, material, on_sphere) = match hit {
            Hit::Sphere(i) => {
                let s = &self.spheres[i];
                ((p - s.centre) / s.radius, s.material, true)
            }
            Hit::Plane(i) => {
                let pl = &self.planes[i];
                // One-sided like the mesh (back faces are culled).
                if pl.normal.dot(d) > 0.0 {
                    return (self.clear, false, false);
                }
                (pl.normal, pl.material, false)
            }
        };
        let n = if material.ripple && self.ripple.amplitude != 0.0 {
            ripple_normal(n, p, &self.ripple)
        } else {
            n
        };
        let v = (self.eye - p).normalize_or(n);
        let mut color = DVec3::ZERO;
        let mut cast = false;
        for light in &self.lights {
            let l = (light.position - p).normalize_or(n);
            color += light.ambient * material.base;
            let direct = cook_torrance(n, v, l, material.base, material.roughness, material.metallic) * light.radiance;
            let (vis, by_caster) = self.visibility(light, p);
            cast |= by_caster && !on_sphere;
            color += direct * vis;
        }
        (color, on_sphere, cast)
    }

    /// Renders `width × height` with `n × n` stratified samples per pixel, on all cores.
    pub fn render(&self, width: u32, height: u32, n: u32) -> ReferenceFrame {
        let (w, h) = (width as usize, height as usize);
        let n = n.max(1);
        let mut color = vec![DVec3::ZERO; w * h];
        let mut info = vec![PixelInfo::default(); w * h];
        let threads = std::thread::available_parallelism()
            .map_or(1, |c| c.get())
            .min(h.max(1));
        let rows_per = h.div_ceil(threads);
        std::thread::scope(|scope| {
            for (chunk, (colors, infos)) in color
                .chunks_mut(rows_per * w)
                .zip(info.chunks_mut(rows_per * w))
                .enumerate()
            {
                scope.spawn(move || {
                    for (i, (c, inf)) in colors.iter_mut().zip(infos.iter_mut()).enumerate() {
                        let row = chunk * rows_per + i / w;
                        let col = i % w;
                        (*c, *inf) = self.pixel(col as u32, row as u32, width, height, n);
                    }
                });
            }
        });
        ReferenceFrame {
            width,
            height,
            color,
            info,
        }
    }

    fn pixel(&self, x: u32, y: u32, width: u32, height: u32, n: u32) -> (DVec3, PixelInfo) {
        let aspect = f64::from(width) / f64::from(height);
        let [forward, right, up] = self.basis;
        let mut sum = DVec3::ZERO;
        let (mut sphere, mut cast) = (0u32, 0u32);
        for j in 0..n {
            for i in 0..n {
                // Stratified: one jittered sample per sub-square; the jitter is a
                // hash of the pixel and stratum, so frames are reproducible.
                let hash =
                    crate::core::noise::pcg(x.wrapping_mul(73_856_093) ^ y.wrapping_mul(19_349_663) ^ (j * n + i));
                let jx = f64::from(hash & 0xffff) / 65_536.0;
                let jy = f64::from(hash >> 16) / 65_536.0;
                let sx = (f64::from(x) + (f64::from(i) + jx) / f64::from(n)) / f64::from(width);
                let sy = (f64::from(y) + (f64::from(j) + jy) / f64::from(n)) / f64::from(height);
                let ndc_x = 2.0 * sx - 1.0;
                let ndc_y = 1.0 - 2.0 * sy;
                let d = (forward + right * (ndc_x * self.tan_half_fov * aspect) + up * (ndc_y * self.tan_half_fov))
                    .normalize();
                let (c, on_sphere, in_cast_shadow) = self.trace(d);
                sum += c;
                sphere += u32::from(on_sphere);
                cast += u32::from(in_cast_shadow);
            }
        }
        let count = f64::from(n * n);
        (
            sum / count,
            PixelInfo {
                sphere: f64::from(sphere) / count,
                cast_shadow: f64::from(cast) / count,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn scene_with(sphere: RefSphere, lights: Vec<RefLight>) -> ReferenceScene {
        ReferenceScene {
            eye: DVec3::new(0.0, 0.0, -5.0),
            basis: [DVec3::Z, DVec3::NEG_X, DVec3::Y],
            tan_half_fov: (0.5f64).tan(),
            near_far: (0.1, 100.0),
            spheres: vec![sphere],
            planes: vec![],
            lights,
            ripple: RippleParams {
                amplitude: 0.0,
                frequency: 0.0,
                phase: 0.0,
                noise_scale: 1.0,
                noise: NoiseKind::Value,
            },
            shadow_factor: 0.7,
            clear: DVec3::ZERO,
        }
    }

    /// A rough dielectric sphere under one light: along many camera rays the
    /// radiance equals the closed form written out here, ambient + E·[(1 − F)
    /// base/π (n·l) + D G F / (4 n·v)] with, at roughness 1, D = 1/π and
    /// G = g(n·v) g(n·l), g(x) = 2x/(x + 1) — the Lambert sphere plus its
    /// closed-form lobe, at the exact hit point and normal.
    #[test]
    fn a_rough_sphere_matches_the_closed_form_along_every_ray() {
        let light_pos = DVec3::new(3.0, 4.0, -6.0);
        let light = RefLight {
            position: light_pos,
            radiance: DVec3::splat(PI),
            ambient: DVec3::splat(0.05),
            shadow: None,
        };
        let base = DVec3::new(0.8, 0.5, 0.2);
        let sphere = RefSphere {
            centre: DVec3::ZERO,
            radius: 1.0,
            material: RefMaterial {
                base,
                roughness: 1.0,
                metallic: 0.0,
                ripple: false,
            },
            casts: true,
        };
        let scene = scene_with(sphere, vec![light]);
        let eye = scene.eye;
        let mut checked = 0;
        for i in 0..41 {
            for j in 0..41 {
                let d = DVec3::new(f64::from(i - 20) * 0.011, f64::from(j - 20) * 0.011, 1.0).normalize();
                let (got, on_sphere, _) = scene.trace(d);
                // Hit point by hand: |eye + t d|² = 1.
                let b = eye.dot(d);
                let disc = b * b - (eye.length_squared() - 1.0);
                if disc < 0.0 {
                    assert!(!on_sphere);
                    continue;
                }
                let p = eye + d * (-b - disc.sqrt());
                let n = p;
                let l = (light_pos - p).normalize();
                let v = (eye - p).normalize();
                let (nl, nv) = (n.dot(l), n.dot(v));
                let mut expected = DVec3::splat(0.05) * base;
                if nl > 0.0 {
                    let h = (v + l).normalize();
                    let f = 0.04 + 0.96 * (1.0 - v.dot(h)).powi(5);
                    let g = |x: f64| 2.0 * x / (x + 1.0);
                    let spec = (1.0 / PI) * g(nv.max(1e-4)) * g(nl) * f / (4.0 * nv.max(1e-4));
                    expected += (base * (1.0 - f) / PI * nl + DVec3::splat(spec)) * PI;
                }
                assert!(
                    (got - expected).abs().max_element() < 1e-9,
                    "ray {d}: {got} vs {expected}"
                );
                checked += 1;
            }
        }
        assert!(checked > 800, "most rays hit the sphere ({checked})");
    }

    /// White furnace for the specular lobe: with F = 1 (F0 = 1, metallic
    /// white), the directional albedo ∫ D·G·F/(4 n·v n·l) · n·l dω over the
    /// hemisphere never exceeds 1 (no energy is created); a near-mirror at
    /// normal incidence keeps almost all of it; and, as for every
    /// single-scattering microfacet model, energy is lost towards grazing view
    /// (more so with the k = (r + 1)²/8 Schlick-Smith of the seed), so a
    /// near-mirror's albedo falls as the view tilts.
    #[test]
    fn the_specular_lobe_conserves_energy() {
        let n = DVec3::Z;
        for roughness in [0.2, 0.5, 0.8, 1.0] {
            let mut last = f64::INFINITY;
            for view_deg in [0.0f64, 45.0, 75.0] {
                let v = DVec3::new(view_deg.to_radians().sin(), 0.0, view_deg.to_radians().cos());
                let (nt, np) = (600, 600);
                let mut albedo = 0.0;
                for i in 0..nt {
                    let theta = (f64::from(i) + 0.5) / f64::from(nt) * PI / 2.0;
                    for j in 0..np {
                        let phi = (f64::from(j) + 0.5) / f64::from(np) * 2.0 * PI;
                        let l = DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
                        let value = cook_torrance(n, v, l, DVec3::ONE, roughness, 1.0).x;
                        albedo += value * theta.sin() * (PI / 2.0 / f64::from(nt)) * (2.0 * PI / f64::from(np));
                    }
                }
                assert!(
                    albedo <= 1.0 + 2e-3,
                    "roughness {roughness}, view {view_deg}°: albedo {albedo} > 1"
                );
                if roughness == 0.2 {
                    assert!(
                        albedo < last,
                        "a near-mirror loses energy towards grazing view: {albedo} after {last}"
                    );
                    if view_deg == 0.0 {
                        assert!(
                            albedo > 0.98,
                            "a near-mirror at normal incidence keeps its energy: {albedo}"
                        );
                    }
                }
                last = albedo;
            }
        }
    }

    #[test]
    fn a_caster_between_point_and_light_shadows_it_along_the_box_axis() {
        let light = RefLight {
            position: DVec3::new(0.0, 10.0, 0.0),
            radiance: DVec3::ONE,
            ambient: DVec3::ZERO,
            shadow: Some(([DVec3::X, DVec3::Z, DVec3::NEG_Y], 10.0, 10.0, 0.1, 50.0)),
        };
        let sphere = RefSphere {
            centre: DVec3::ZERO,
            radius: 1.0,
            material: RefMaterial {
                base: DVec3::ONE,
                roughness: 0.5,
                metallic: 0.0,
                ripple: false,
            },
            casts: true,
        };
        let scene = scene_with(sphere, vec![light]);
        let l = &scene.lights[0];
        assert_eq!(
            scene.visibility(l, DVec3::new(0.0, -5.0, 0.0)),
            (0.7, true),
            "under the sphere"
        );
        assert_eq!(
            scene.visibility(l, DVec3::new(0.0, -5.0, 0.99)),
            (0.7, true),
            "just inside its disc"
        );
        assert_eq!(
            scene.visibility(l, DVec3::new(0.0, -5.0, 1.01)),
            (1.0, false),
            "just outside it"
        );
        assert_eq!(
            scene.visibility(l, DVec3::new(11.0, -5.0, 0.0)),
            (0.7, false),
            "outside the box"
        );
        assert_eq!(
            scene.visibility(l, DVec3::new(0.0, 1.0, 0.0)),
            (1.0, false),
            "the lit top of the sphere"
        );
    }
}
