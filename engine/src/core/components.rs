//! Scene components and the scene-wide resources they are shaded with.
//!
//! Plain data (glam and numbers) only: no GPU handles. Constructors validate
//! and return [`SceneError`] naming the field and value at fault; the renderer
//! validates again before building anything, so a component built by hand with
//! bad values is skipped with a log line rather than a panic.

use bevy_ecs::change_detection::ContiguousRef;
use bevy_ecs::prelude::*;
use glam::{Mat4, Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::error::SceneError;

/// Fewest latitude or longitude bands a sphere may have.
pub const MIN_BANDS: u32 = 3;
/// Most bands a sphere may have: 4096² quads is already 2 × 10⁸ indices.
pub const MAX_BANDS: u32 = 4096;

/// A tessellated sphere, centred on its entity's origin.
///
/// ```
/// use engine::prelude::*;
///
/// let seed = Sphere::new(1.0, 40, 40).expect("the original's 40 × 40 sphere");
/// assert_eq!((seed.lat_bands, seed.lon_bands), (40, 40));
/// // What a user can get wrong is an error naming the field, not a panic.
/// let err = Sphere::new(1.0, 2, 40).unwrap_err().to_string();
/// assert!(err.contains("sphere.lat_bands"), "{err}");
/// assert!(Sphere::new(-1.0, 40, 40).is_err());
/// ```
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[component(summary_tick)]
pub struct Sphere {
    /// Radius in world units.
    pub radius: f32,
    /// Bands from pole to pole (θ steps).
    pub lat_bands: u32,
    /// Bands around the equator (φ steps).
    pub lon_bands: u32,
}

impl Sphere {
    /// A validated sphere.
    pub fn new(radius: f32, lat_bands: u32, lon_bands: u32) -> Result<Self, SceneError> {
        let s = Self {
            radius,
            lat_bands,
            lon_bands,
        };
        s.validate()?;
        Ok(s)
    }

    /// Checks radius (finite, > 0) and band counts (`MIN_BANDS..=MAX_BANDS`).
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::positive("sphere.radius", f64::from(self.radius))?;
        let (lo, hi) = (u64::from(MIN_BANDS), u64::from(MAX_BANDS));
        SceneError::count("sphere.lat_bands", u64::from(self.lat_bands), lo, hi)?;
        SceneError::count("sphere.lon_bands", u64::from(self.lon_bands), lo, hi)?;
        Ok(())
    }
}

/// A flat rectangle in its local XZ plane with normal +Y: the shadow receiver.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[component(summary_tick)]
pub struct Plane {
    /// Half its size along local X and Z.
    pub half_extent: Vec2,
}

impl Plane {
    /// Checks that both half extents are finite and positive.
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::positive("plane.half_extent.x", f64::from(self.half_extent.x))?;
        SceneError::positive("plane.half_extent.y", f64::from(self.half_extent.y))
    }
}

/// Metallic-roughness PBR material.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[component(summary_tick)]
#[serde(default, deny_unknown_fields)]
pub struct Material {
    /// Linear base colour (albedo for dielectrics, F0 for metals).
    pub base_color: Vec3,
    /// Perceptual roughness in [0, 1]; α = roughness².
    pub roughness: f32,
    /// 0 for dielectrics (F0 = 0.04), 1 for metals (F0 = base colour).
    pub metallic: f32,
    /// Whether the water-like ripple perturbs this material's normals.
    pub ripple: bool,
}

impl Material {
    /// Checks colour and factors are finite and in [0, 1].
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::finite_vec3("material.base_color", self.base_color)?;
        for (field, v) in [
            ("material.roughness", self.roughness),
            ("material.metallic", self.metallic),
        ] {
            SceneError::finite(field, f64::from(v))?;
            if !(0.0..=1.0).contains(&v) {
                return Err(SceneError::Inconsistent {
                    field,
                    detail: format!("{v} must be between 0 and 1"),
                });
            }
        }
        Ok(())
    }
}

impl Default for Material {
    fn default() -> Self {
        Self {
            base_color: Vec3::splat(0.8),
            roughness: 0.5,
            metallic: 0.0,
            ripple: false,
        }
    }
}

/// How a [`Transform`]'s rotation combines with its translation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Pivot {
    /// `world_from_local = T · R`: the object turns about its own centre.
    #[default]
    Local,
    /// `world_from_local = R · T`: the rotation is applied after the translation,
    /// so the centre itself swings about the world origin (the original program).
    WorldOrigin,
}

/// Position and orientation, written by the motion systems.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation in world units.
    pub translation: Vec3,
    /// Orientation.
    pub rotation: Quat,
    /// Order of rotation and translation.
    pub pivot: Pivot,
}

impl Default for Transform {
    fn default() -> Self {
        Self::from_translation(Vec3::ZERO)
    }
}

/// The bits of [`Quat::IDENTITY`], +0 in x, y and z.
const IDENTITY_BITS: [u32; 4] = [0, 0, 0, 0x3f80_0000];

impl Transform {
    /// A transform with no rotation.
    pub fn from_translation(translation: Vec3) -> Self {
        Self {
            translation,
            rotation: Quat::IDENTITY,
            pivot: Pivot::Local,
        }
    }

    /// The matrix from local to world space.
    ///
    /// Built in f64 and rounded to f32 once, so its rotation part is
    /// orthonormal to within f32 rounding of each element (about 1e-7)
    /// instead of accumulating the f32 products' errors. The quaternion is
    /// not normalised first: the rotation matrix of q with s = 2/|q|² in
    /// place of 2 is that of q/|q| (no square root); a zero or non-finite
    /// quaternion gives no rotation.
    #[inline]
    pub fn world_from_local(&self) -> Mat4 {
        // No rotation about its own centre (the field's spheres, any prop
        // that only moves): the general way below gives the translation
        // matrix, +0 off the diagonal, so it is built as that directly.
        if self.pivot == Pivot::Local && self.rotation.to_array().map(f32::to_bits) == IDENTITY_BITS {
            return Mat4::from_translation(self.translation);
        }
        self.rotated()
    }

    /// [`Self::world_from_local`] the general way, whatever the rotation.
    #[inline]
    fn rotated(&self) -> Mat4 {
        let q = self.rotation.as_dquat();
        let n = q.length_squared();
        let (q, s) = if n > 0.0 && n.is_finite() {
            (q, 2.0 / n)
        } else {
            (glam::DQuat::IDENTITY, 2.0)
        };
        let (x, y, z, w) = (q.x, q.y, q.z, q.w);
        let (xs, ys, zs) = (x * s, y * s, z * s);
        let (wx, wy, wz) = (w * xs, w * ys, w * zs);
        let (xx, xy, xz) = (x * xs, x * ys, x * zs);
        let (yy, yz, zz) = (y * ys, y * zs, z * zs);
        let r = glam::DMat3::from_cols(
            glam::DVec3::new(1.0 - (yy + zz), xy + wz, xz - wy),
            glam::DVec3::new(xy - wz, 1.0 - (xx + zz), yz + wx),
            glam::DVec3::new(xz + wy, yz - wx, 1.0 - (xx + yy)),
        );
        let t = self.translation.as_dvec3();
        // T·R keeps R and puts t in the last column; R·T puts R·t there.
        let w = match self.pivot {
            Pivot::Local => t,
            Pivot::WorldOrigin => r * t,
        };
        Mat4::from_cols(
            r.x_axis.as_vec3().extend(0.0),
            r.y_axis.as_vec3().extend(0.0),
            r.z_axis.as_vec3().extend(0.0),
            w.as_vec3().extend(1.0),
        )
    }
}

/// The world matrix computed from [`Transform`] each update; what the renderer reads.
#[derive(Component, Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct GlobalTransform {
    /// Local to world.
    pub world_from_local: Mat4,
}

impl GlobalTransform {
    /// The world position of the local origin.
    pub fn translation(&self) -> Vec3 {
        self.world_from_local.w_axis.truncate()
    }
}

/// Marks an entity drawn into shadow maps.
#[derive(Component, Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct ShadowCaster;

/// The box a shadow-casting light renders its orthographic depth map over.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowBox {
    /// Half the box's width (light-space x), world units.
    pub half_width: f32,
    /// Half the box's height (light-space y).
    pub half_height: f32,
    /// Near plane distance from the light.
    pub near: f32,
    /// Far plane distance from the light.
    pub far: f32,
    /// Where the light looks; the box's axis passes through it.
    pub target: Vec3,
}

impl Default for ShadowBox {
    /// The seed's box: 20 × 20, near 0.1, far 50, aimed at the origin.
    fn default() -> Self {
        Self {
            half_width: 10.0,
            half_height: 10.0,
            near: 0.1,
            far: 50.0,
            target: Vec3::ZERO,
        }
    }
}

impl ShadowBox {
    /// Checks extents positive and `0 < near < far`.
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::positive("shadow_box.half_width", f64::from(self.half_width))?;
        SceneError::positive("shadow_box.half_height", f64::from(self.half_height))?;
        SceneError::positive("shadow_box.near", f64::from(self.near))?;
        SceneError::positive("shadow_box.far", f64::from(self.far))?;
        SceneError::finite_vec3("shadow_box.target", self.target)?;
        if self.near >= self.far {
            return Err(SceneError::Inconsistent {
                field: "shadow_box.near/far",
                detail: format!("near {} must be less than far {}", self.near, self.far),
            });
        }
        Ok(())
    }
}

/// A point light at its entity's [`GlobalTransform`] translation.
///
/// Like the original, it has no distance falloff: `color × intensity` is the
/// radiance arriving at every surface. Each light adds its own ambient term
/// `ambient × color × base colour`.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[component(summary_tick)]
pub struct PointLight {
    /// Linear colour, each channel in [0, 1] (driven by a colour cycle in the default scene).
    pub color: Vec3,
    /// Radiance scale. π makes a white Lambertian surface facing the light
    /// exactly as bright as the light's colour.
    pub intensity: f32,
    /// Ambient fraction of the colour.
    pub ambient: f32,
    /// Whether the light renders a shadow map and its light is attenuated by it.
    pub casts_shadow: bool,
    /// The orthographic box of its shadow map.
    pub shadow_box: ShadowBox,
}

impl PointLight {
    /// Checks colour, intensity and ambient are finite and non-negative, and the box.
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::finite_vec3("light.color", self.color)?;
        for (field, v) in [("light.intensity", self.intensity), ("light.ambient", self.ambient)] {
            SceneError::finite(field, f64::from(v))?;
            if v < 0.0 {
                return Err(SceneError::Inconsistent {
                    field,
                    detail: format!("{v} must not be negative"),
                });
            }
        }
        self.shadow_box.validate()
    }
}

/// A perspective camera looking from `eye` at `target`.
#[derive(Component, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[component(summary_tick)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Position.
    pub eye: Vec3,
    /// Point looked at.
    pub target: Vec3,
    /// Preferred up direction (a fallback is chosen when it is parallel to the view).
    pub up: Vec3,
    /// Vertical field of view, radians.
    pub fov_y: f32,
    /// Near plane distance.
    pub near: f32,
    /// Far plane distance.
    pub far: f32,
}

impl Camera {
    /// Checks finite vectors, eye ≠ target, fov in (0, π), `0 < near < far`.
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::finite_vec3("camera.eye", self.eye)?;
        SceneError::finite_vec3("camera.target", self.target)?;
        SceneError::finite_vec3("camera.up", self.up)?;
        SceneError::positive("camera.near", f64::from(self.near))?;
        SceneError::positive("camera.far", f64::from(self.far))?;
        SceneError::positive("camera.fov_y", f64::from(self.fov_y))?;
        if self.fov_y >= std::f32::consts::PI {
            return Err(SceneError::Inconsistent {
                field: "camera.fov_y",
                detail: format!("{} rad must be less than π", self.fov_y),
            });
        }
        if self.near >= self.far {
            return Err(SceneError::Inconsistent {
                field: "camera.near/far",
                detail: format!("near {} must be less than far {}", self.near, self.far),
            });
        }
        if (self.target - self.eye).length_squared() == 0.0 {
            return Err(SceneError::Inconsistent {
                field: "camera.eye/target",
                detail: "eye and target must differ".into(),
            });
        }
        Ok(())
    }
}

/// Which noise offsets the ripple's phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum NoiseKind {
    /// Smooth value noise on an integer lattice, hashed with PCG: identical on
    /// every GPU and on the CPU, and stable at any coordinate.
    #[default]
    Value,
    /// The original's `frac(sin(dot(p, (12.9898, 78.233))) · 43758.5453)`, kept for comparison.
    SeedHash,
}

/// The water-like ripple on the normals of materials with `ripple: true`.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ripple {
    /// Strength of the normal perturbation (0 disables it).
    pub amplitude: f32,
    /// Spatial frequency, radians per world unit.
    pub frequency: f32,
    /// Temporal speed, radians per second.
    pub speed: f32,
    /// The noise that offsets the phase.
    pub noise: NoiseKind,
    /// World units to noise-lattice units. The original used 0.1 with a
    /// per-pixel hash; smooth noise at 0.1 would be almost constant over a unit
    /// sphere, so the default lattice is 0.5 world units (scale 2).
    pub noise_scale: f32,
}

impl Default for Ripple {
    /// The original's ripple: frequency 10, speed 2, amplitude 0.1.
    fn default() -> Self {
        Self {
            amplitude: 0.1,
            frequency: 10.0,
            speed: 2.0,
            noise: NoiseKind::Value,
            noise_scale: 2.0,
        }
    }
}

/// How spheres are drawn: as tessellated UV meshes (the seed's 40 × 40
/// sphere, with level of detail), or exactly, ray-cast in the fragment shader
/// of every pass over one bounding quad per sphere. A sphere the exact mode
/// cannot draw from its quad (the camera inside it or close to it, a sphere
/// crossing the near plane, a non-uniform scale) is drawn as its mesh.
///
/// The default is `Exact`, as the measured frontier says: against the CPU
/// ground truth (`game bench accuracy --quick --width 640 --height 360`, on
/// lavapipe) it took 10.4 ms a frame against the mesh default's 16.8, with
/// FLIP 0.0036 against 0.0037, silhouette IoU 0.9962 against 0.9953, shadow
/// IoU 0.9919 against 0.9879, and no mesh error (docs/accuracy.md).
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum SphereMode {
    /// UV meshes of the sphere's bands (or fewer, with level of detail): the
    /// seed's 40 × 40 sphere.
    Mesh,
    /// Ray-cast: the exact silhouette, hit point, normal and depth.
    #[default]
    Exact,
}

impl SphereMode {
    /// Both modes, mesh first.
    pub const ALL: [SphereMode; 2] = [Self::Mesh, Self::Exact];

    /// A short name for logs, tables and panels.
    pub fn label(self) -> &'static str {
        match self {
            Self::Mesh => "mesh",
            Self::Exact => "exact",
        }
    }
}

/// What a pixel that no surface covers shows: linear RGB, opaque. A property
/// of the scene (the ground truth shows it too), the original's black by default.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ClearColor(pub Vec3);

/// How shadow maps are made and applied.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowSettings {
    /// Side of each square depth map, texels.
    pub map_size: u32,
    /// How much of a light's direct contribution survives in its shadow (the original: 0.7).
    pub factor: f32,
    /// Constant depth bias, in units of the depth format's resolution.
    pub constant_bias: i32,
    /// Slope-scaled depth bias.
    pub slope_bias: f32,
    /// How the map is sampled.
    pub filter: ShadowFilter,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        Self {
            map_size: 1024,
            factor: 0.7,
            constant_bias: 2,
            slope_bias: 2.0,
            filter: ShadowFilter::Hardware2x2,
        }
    }
}

/// How a shadow map is sampled: more taps, softer and less aliased edges, more
/// texture reads per pixel. Selected by the lit pipeline's `SHADOW_FILTER` override.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum ShadowFilter {
    /// One texel, compared exactly (`textureLoad`): hard, aliased edges.
    SingleTap,
    /// One comparison sample: the hardware blends the 2 × 2 nearest comparisons.
    #[default]
    Hardware2x2,
    /// 3 × 3 comparison samples one texel apart (each a hardware 2 × 2): 9 reads.
    Pcf3x3,
    /// 5 × 5 comparison samples one texel apart: 25 reads.
    Pcf5x5,
}

impl ShadowFilter {
    /// Every filter, cheapest first.
    pub const ALL: [ShadowFilter; 4] = [Self::SingleTap, Self::Hardware2x2, Self::Pcf3x3, Self::Pcf5x5];

    /// The value of the shader's `SHADOW_FILTER` override.
    pub fn shader_value(self) -> f64 {
        match self {
            Self::SingleTap => 0.0,
            Self::Hardware2x2 => 1.0,
            Self::Pcf3x3 => 3.0,
            Self::Pcf5x5 => 5.0,
        }
    }

    /// A short name for logs and panels.
    pub fn label(self) -> &'static str {
        match self {
            Self::SingleTap => "single tap",
            Self::Hardware2x2 => "hardware 2×2",
            Self::Pcf3x3 => "PCF 3×3",
            Self::Pcf5x5 => "PCF 5×5",
        }
    }
}

impl ShadowSettings {
    /// Checks the map size (16..=8192), a factor in [0, 1] and finite biases.
    pub fn validate(&self) -> Result<(), SceneError> {
        SceneError::count("shadow.map_size", u64::from(self.map_size), 16, 8192)?;
        SceneError::finite("shadow.factor", f64::from(self.factor))?;
        SceneError::finite("shadow.slope_bias", f64::from(self.slope_bias))?;
        if !(0.0..=1.0).contains(&self.factor) {
            return Err(SceneError::Inconsistent {
                field: "shadow.factor",
                detail: format!("{} must be between 0 and 1", self.factor),
            });
        }
        Ok(())
    }
}

/// Computes [`GlobalTransform`] from [`Transform`] after motion has run, for
/// transforms that changed (or were added) only.
pub fn propagate_transforms(mut query: Query<(Ref<Transform>, &mut GlobalTransform)>) {
    use super::columns::{for_each_table, write_column};
    for_each_table(&mut query, |(transforms, globals)| {
        let (transforms, ticks) = ContiguousRef::split(transforms);
        let (changed, last_run, this_run) = (ticks.changed(), ticks.last_run(), ticks.this_run());
        write_column(globals, |rows| {
            let range = rows.range();
            for (k, (transform, tick)) in transforms[range.clone()].iter().zip(&changed[range]).enumerate() {
                if tick.is_newer_than(last_run, this_run) {
                    rows.set(k, |global| &mut global.world_from_local, transform.world_from_local());
                }
            }
        });
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(m: Mat4) -> [u32; 16] {
        m.to_cols_array().map(f32::to_bits)
    }

    #[test]
    fn an_unrotated_transform_gives_the_general_ways_bits_and_the_translation_matrix() {
        let translations = [
            Vec3::ZERO,
            Vec3::new(-0.0, 0.0, -0.0),
            Vec3::new(1.5, -2.25, 1e7),
            Vec3::new(f32::MIN_POSITIVE, -3e-39, 123.456),
        ];
        let rotations = [
            Quat::IDENTITY,
            // Not the identity's bits: the general way, still no rotation.
            Quat::from_xyzw(-0.0, 0.0, 0.0, 1.0),
            Quat::from_xyzw(0.0, 0.0, 0.0, 2.0),
            Quat::from_rotation_y(0.7),
        ];
        for translation in translations {
            for rotation in rotations {
                for pivot in [Pivot::Local, Pivot::WorldOrigin] {
                    let t = Transform {
                        translation,
                        rotation,
                        pivot,
                    };
                    assert_eq!(bits(t.world_from_local()), bits(t.rotated()), "{t:?}");
                }
            }
            let unrotated = Transform::from_translation(translation).world_from_local();
            let [x, y, z] = translation.to_array();
            let by_hand =
                Mat4::from_cols_array(&[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, x, y, z, 1.0]);
            assert_eq!(bits(unrotated), bits(by_hand), "{translation:?}");
        }
    }
}
