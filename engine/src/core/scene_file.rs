//! Scenes as data: RON files (see `assets/scenes/` and `docs/scene-format.md`).
//!
//! Every value is validated while it is parsed — a [`Validated`] wrapper
//! runs the component's own `validate()` inside deserialization — so an
//! invalid value is reported like a syntax error: with the file, line and
//! column, and the field and value at fault. Lists have documented limits
//! ([`MAX_SPHERES`], …) enforced while they are read, and files have a size
//! limit, so no file can make the engine allocate without bound.

use std::fmt;
use std::marker::PhantomData;
use std::path::Path;

use bevy_ecs::prelude::*;
use glam::{Vec2, Vec3};
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};

use super::components::*;
use super::motion::{ColorCycle, Orbit, Spin, Wander};
use super::scene::default_camera;
use super::validate::Validate;
use crate::error::SceneError;

/// Most spheres a scene file may hold.
pub const MAX_SPHERES: usize = 100_000;
/// Most planes a scene file may hold.
pub const MAX_PLANES: usize = 1_024;
/// Most lights a scene file may hold, and most of them that may cast
/// shadows: the limits of [`super::limits`].
pub use super::limits::{MAX_LIGHTS, MAX_SHADOW_LIGHTS};
/// Largest scene file read, bytes.
pub const MAX_FILE_BYTES: u64 = 64 * 1024 * 1024;
/// Deepest nesting the parser follows.
pub const MAX_NESTING: usize = 64;

/// A value that passed its `validate()` while being parsed.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Validated<T>(pub T);

impl<'de, T: Deserialize<'de> + Validate> Deserialize<'de> for Validated<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let value = T::deserialize(d)?;
        value.validate().map_err(de::Error::custom)?;
        Ok(Validated(value))
    }
}

/// A list of at most `MAX` entries, refused while it is read when longer.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Bounded<T, const MAX: usize>(pub Vec<T>);

impl<T, const MAX: usize> Default for Bounded<T, MAX> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

/// A limit on a list that depends on the entries before (e.g. how many
/// cast shadows), checked entry by entry while the list is read.
pub trait ListLimit {
    /// What the check remembers of the entries so far.
    type Seen: Default;
    /// Whether entry `index` (from 0) may follow; the message says why not.
    fn admit(_seen: &mut Self::Seen, _index: usize, _next: &Self) -> Result<(), String> {
        Ok(())
    }
}

impl<T: ListLimit> ListLimit for Validated<T> {
    type Seen = T::Seen;
    fn admit(seen: &mut Self::Seen, index: usize, next: &Self) -> Result<(), String> {
        T::admit(seen, index, &next.0)
    }
}

impl ListLimit for SphereEntry {
    type Seen = ();
}

impl ListLimit for PlaneEntry {
    type Seen = ();
}

impl ListLimit for LightEntry {
    /// Casting lights so far.
    type Seen = usize;
    fn admit(casting: &mut usize, index: usize, next: &Self) -> Result<(), String> {
        if next.casts_shadow {
            if *casting == MAX_SHADOW_LIGHTS {
                return Err(format!(
                    "light {} casts a shadow, but at most {MAX_SHADOW_LIGHTS} lights may (the engine has \
                     {MAX_SHADOW_LIGHTS} shadow maps): set casts_shadow: false on the others",
                    index + 1
                ));
            }
            *casting += 1;
        }
        Ok(())
    }
}

impl<'de, T: Deserialize<'de> + ListLimit, const MAX: usize> Deserialize<'de> for Bounded<T, MAX> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T, const MAX: usize>(PhantomData<T>);
        impl<'de, T: Deserialize<'de> + ListLimit, const MAX: usize> Visitor<'de> for V<T, MAX> {
            type Value = Bounded<T, MAX>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "a list of at most {MAX} entries")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut items = Vec::new();
                let mut seen = T::Seen::default();
                while let Some(item) = seq.next_element()? {
                    if items.len() == MAX {
                        return Err(de::Error::custom(format!(
                            "more than {MAX} entries: the limit is {MAX}"
                        )));
                    }
                    T::admit(&mut seen, items.len(), &item).map_err(de::Error::custom)?;
                    items.push(item);
                }
                Ok(Bounded(items))
            }
        }
        d.deserialize_seq(V::<T, MAX>(PhantomData))
    }
}

/// Field-level checks, so an error points at the value itself.
mod field {
    use super::*;

    fn check<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
        d: D,
        ok: impl FnOnce(&T) -> Result<(), SceneError>,
    ) -> Result<T, D::Error> {
        let v = T::deserialize(d)?;
        ok(&v).map_err(de::Error::custom)?;
        Ok(v)
    }

    pub fn radius<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
        check(d, |v: &f32| SceneError::positive("sphere.radius", f64::from(*v)))
    }

    pub fn lat_bands<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
        check(d, |v: &u32| {
            SceneError::count(
                "sphere.lat_bands",
                u64::from(*v),
                u64::from(MIN_BANDS),
                u64::from(MAX_BANDS),
            )
        })
    }

    pub fn lon_bands<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
        check(d, |v: &u32| {
            SceneError::count(
                "sphere.lon_bands",
                u64::from(*v),
                u64::from(MIN_BANDS),
                u64::from(MAX_BANDS),
            )
        })
    }

    pub fn position<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
        check(d, |v: &Vec3| SceneError::finite_vec3("position", *v))
    }

    pub fn half_extent<'de, D: Deserializer<'de>>(d: D) -> Result<Vec2, D::Error> {
        check(d, |v: &Vec2| Plane { half_extent: *v }.validate())
    }
}

fn one() -> bool {
    true
}
fn forty() -> u32 {
    40
}
fn pi() -> f32 {
    std::f32::consts::PI
}
fn five_percent() -> f32 {
    0.05
}

/// A sphere entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereEntry {
    /// Name shown in the state JSON.
    #[serde(default)]
    pub name: Option<String>,
    /// Radius (> 0).
    #[serde(deserialize_with = "field::radius")]
    pub radius: f32,
    /// Latitude bands (3 ..= 4096), default 40.
    #[serde(default = "forty", deserialize_with = "field::lat_bands")]
    pub lat_bands: u32,
    /// Longitude bands (3 ..= 4096), default 40.
    #[serde(default = "forty", deserialize_with = "field::lon_bands")]
    pub lon_bands: u32,
    /// Material, default grey dielectric.
    #[serde(default)]
    pub material: Validated<Material>,
    /// Position (or wander origin), default the origin.
    #[serde(default, deserialize_with = "field::position")]
    pub position: Vec3,
    /// How spin combines with the position, default `Local`.
    #[serde(default)]
    pub pivot: Pivot,
    /// Sums of sines added to the position.
    #[serde(default)]
    pub wander: Option<Validated<Wander>>,
    /// Rotation over time.
    #[serde(default)]
    pub spin: Option<Validated<Spin>>,
    /// Drawn into shadow maps, default true.
    #[serde(default = "one")]
    pub casts_shadow: bool,
}

/// A plane entry (a rectangle in its local XZ plane, normal +Y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneEntry {
    /// Name.
    #[serde(default)]
    pub name: Option<String>,
    /// Half size along X and Z (> 0).
    #[serde(deserialize_with = "field::half_extent")]
    pub half_extent: Vec2,
    /// Position.
    #[serde(default, deserialize_with = "field::position")]
    pub position: Vec3,
    /// Material.
    #[serde(default)]
    pub material: Validated<Material>,
    /// Drawn into shadow maps, default false.
    #[serde(default)]
    pub casts_shadow: bool,
}

/// A point light entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightEntry {
    /// Name.
    #[serde(default)]
    pub name: Option<String>,
    /// Position (ignored while an orbit moves it).
    #[serde(default, deserialize_with = "field::position")]
    pub position: Vec3,
    /// Linear colour, default white (a colour cycle overrides it).
    #[serde(default = "white")]
    pub color: Vec3,
    /// Radiance scale, default π.
    #[serde(default = "pi")]
    pub intensity: f32,
    /// Ambient fraction, default 0.05.
    #[serde(default = "five_percent")]
    pub ambient: f32,
    /// Renders a shadow map, default true.
    #[serde(default = "one")]
    pub casts_shadow: bool,
    /// Its orthographic shadow box, default 20 × 20, near 0.1, far 50, aimed at the origin.
    #[serde(default)]
    pub shadow_box: ShadowBox,
    /// Circular motion.
    #[serde(default)]
    pub orbit: Option<Validated<Orbit>>,
    /// Colour over time.
    #[serde(default)]
    pub color_cycle: Option<Validated<ColorCycle>>,
}

fn white() -> Vec3 {
    Vec3::ONE
}

impl Default for Validated<Material> {
    fn default() -> Self {
        Validated(Material::default())
    }
}

/// A whole scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// The camera, default the engine's default camera.
    #[serde(default = "camera")]
    pub camera: Validated<Camera>,
    /// Spheres (at most [`MAX_SPHERES`]).
    #[serde(default)]
    pub spheres: Bounded<Validated<SphereEntry>, MAX_SPHERES>,
    /// Planes (at most [`MAX_PLANES`]).
    #[serde(default)]
    pub planes: Bounded<Validated<PlaneEntry>, MAX_PLANES>,
    /// Lights (at most [`MAX_LIGHTS`]).
    #[serde(default)]
    pub lights: Bounded<Validated<LightEntry>, MAX_LIGHTS>,
    /// Ripple parameters, default the original's.
    #[serde(default)]
    pub ripple: Validated<Ripple>,
    /// Shadow parameters, default map 1024², factor 0.7.
    #[serde(default)]
    pub shadow: Validated<ShadowSettings>,
    /// How spheres are drawn, default [`SphereMode::Exact`] (`Mesh` is the seed's tessellation).
    #[serde(default)]
    pub sphere_mode: SphereMode,
}

fn camera() -> Validated<Camera> {
    Validated(default_camera())
}

impl Default for Validated<Ripple> {
    fn default() -> Self {
        Validated(Ripple::default())
    }
}

impl Default for Validated<ShadowSettings> {
    fn default() -> Self {
        Validated(ShadowSettings::default())
    }
}

impl Validate for SphereEntry {
    fn validate(&self) -> Result<(), SceneError> {
        Sphere {
            radius: self.radius,
            lat_bands: self.lat_bands,
            lon_bands: self.lon_bands,
        }
        .validate()?;
        SceneError::finite_vec3("sphere.position", self.position)
    }
}

impl Validate for PlaneEntry {
    fn validate(&self) -> Result<(), SceneError> {
        Plane {
            half_extent: self.half_extent,
        }
        .validate()?;
        SceneError::finite_vec3("plane.position", self.position)
    }
}

impl LightEntry {
    /// The light component this entry describes.
    pub fn light(&self) -> PointLight {
        PointLight {
            color: self.color,
            intensity: self.intensity,
            ambient: self.ambient,
            casts_shadow: self.casts_shadow,
            shadow_box: self.shadow_box,
        }
    }
}

impl Validate for LightEntry {
    fn validate(&self) -> Result<(), SceneError> {
        self.light().validate()?;
        SceneError::finite_vec3("light.position", self.position)
    }
}

impl Validate for Ripple {
    fn validate(&self) -> Result<(), SceneError> {
        SceneError::finite("ripple.amplitude", f64::from(self.amplitude))?;
        SceneError::finite("ripple.frequency", f64::from(self.frequency))?;
        SceneError::finite("ripple.speed", f64::from(self.speed))?;
        SceneError::finite("ripple.noise_scale", f64::from(self.noise_scale))
    }
}

impl Validate for ShadowSettings {
    fn validate(&self) -> Result<(), SceneError> {
        ShadowSettings::validate(self)
    }
}

/// The entities a [`SceneFile`] spawned, in file order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpawnedScene {
    /// The camera.
    pub camera: Entity,
    /// Spheres.
    pub spheres: Vec<Entity>,
    /// Planes.
    pub planes: Vec<Entity>,
    /// Lights.
    pub lights: Vec<Entity>,
}

/// A scene file that could not be used: where, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneFileError {
    /// The file could not be read.
    #[error("{path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// Malformed or invalid content.
    #[error("{path}:{line}:{column}: {message}")]
    Content {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong, with the field and value where known.
        message: String,
    },
}

impl SceneFile {
    /// Parses and validates RON text; `path` names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, SceneFileError> {
        ron::Options::default()
            .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
            .with_recursion_limit(MAX_NESTING)
            .from_str::<SceneFile>(text)
            .map_err(|e| SceneFileError::Content {
                path: path.to_string(),
                line: e.span.start.line,
                column: e.span.start.col,
                message: e.code.to_string(),
            })
    }

    /// Reads, parses and validates a file (at most [`MAX_FILE_BYTES`]).
    pub fn load(path: &Path) -> Result<Self, SceneFileError> {
        let shown = path.display().to_string();
        let read = |message: String| SceneFileError::Read {
            path: shown.clone(),
            message,
        };
        let size = std::fs::metadata(path).map_err(|e| read(e.to_string()))?.len();
        if size > MAX_FILE_BYTES {
            return Err(read(format!(
                "{size} bytes is larger than the {MAX_FILE_BYTES}-byte limit for scene files"
            )));
        }
        let text = std::fs::read_to_string(path).map_err(|e| read(e.to_string()))?;
        Self::parse(&text, &shown)
    }

    /// Pretty RON for this scene.
    pub fn to_ron(&self) -> String {
        let config = ron::ser::PrettyConfig::default().extensions(ron::extensions::Extensions::IMPLICIT_SOME);
        ron::ser::to_string_pretty(self, config).unwrap_or_default()
    }

    /// Spawns the scene into `world` and sets its ripple and shadow resources.
    pub fn spawn(&self, world: &mut World) -> SpawnedScene {
        let mut spawned = SpawnedScene {
            camera: world.spawn((Name::new("camera"), self.camera.0)).id(),
            spheres: Vec::new(),
            planes: Vec::new(),
            lights: Vec::new(),
        };
        for (i, Validated(s)) in self.spheres.0.iter().enumerate() {
            let mut e = world.spawn((
                Name::new(s.name.clone().unwrap_or_else(|| format!("sphere {}", i + 1))),
                Sphere {
                    radius: s.radius,
                    lat_bands: s.lat_bands,
                    lon_bands: s.lon_bands,
                },
                s.material.0,
                Transform {
                    translation: s.position,
                    pivot: s.pivot,
                    ..Transform::default()
                },
                GlobalTransform::default(),
            ));
            if let Some(w) = &s.wander {
                let mut w = w.0.clone();
                w.origin += s.position;
                e.insert(w);
            }
            if let Some(spin) = &s.spin {
                e.insert(spin.0);
            }
            if s.casts_shadow {
                e.insert(ShadowCaster);
            }
            spawned.spheres.push(e.id());
        }
        for (i, Validated(p)) in self.planes.0.iter().enumerate() {
            let mut e = world.spawn((
                Name::new(p.name.clone().unwrap_or_else(|| format!("plane {}", i + 1))),
                Plane {
                    half_extent: p.half_extent,
                },
                p.material.0,
                Transform::from_translation(p.position),
                GlobalTransform::default(),
            ));
            if p.casts_shadow {
                e.insert(ShadowCaster);
            }
            spawned.planes.push(e.id());
        }
        for (i, Validated(l)) in self.lights.0.iter().enumerate() {
            let mut e = world.spawn((
                Name::new(l.name.clone().unwrap_or_else(|| format!("light {}", i + 1))),
                l.light(),
                Transform::from_translation(l.position),
                GlobalTransform::default(),
            ));
            if let Some(o) = &l.orbit {
                e.insert(o.0);
            }
            if let Some(c) = &l.color_cycle {
                e.insert(c.0);
            }
            spawned.lights.push(e.id());
        }
        world.insert_resource(self.ripple.0);
        world.insert_resource(self.shadow.0);
        world.insert_resource(self.sphere_mode);
        spawned
    }
}
