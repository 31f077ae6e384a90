//! The draw list: what the frame draws, as plain data. [`super::objects`]
//! writes it in `PrepareSet::Objects`; the meshes, the lights' shadow-map
//! choice, the batches and the lit pipelines read it. It depends on nothing
//! else of the renderer, so each of them can read it without depending on
//! the others.

use bevy_ecs::prelude::*;
use glam::Vec3;

/// Identifies a mesh by the parameters it is built from. Ordered, so draws
/// can be grouped by mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MeshKey {
    /// A UV sphere of radius 1.
    Sphere {
        /// Latitude bands.
        lat: u32,
        /// Longitude bands.
        lon: u32,
    },
    /// An exact sphere: no mesh, one bounding hexagon ray-cast in the
    /// fragment shader of each pass ([`crate::core::components::SphereMode::Exact`]).
    SphereExact,
    /// A plane.
    Plane {
        /// `half_extent.x.to_bits()`.
        x_bits: u32,
        /// `half_extent.y.to_bits()`.
        z_bits: u32,
    },
}

impl MeshKey {
    /// Whether it is drawn from a mesh (every key but [`MeshKey::SphereExact`]).
    pub fn has_mesh(&self) -> bool {
        !matches!(self, MeshKey::SphereExact)
    }
}

/// One object to draw this frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawItem {
    /// Which mesh (for a sphere, the unit sphere of its LOD bands, or none: exact).
    pub mesh: MeshKey,
    /// Slot of its `GpuObject` in [`super::objects::ObjectBuffer`].
    pub slot: u32,
    /// Whether it takes the ripple variant of the lit pipeline.
    pub ripple: bool,
    /// Whether it is drawn into shadow maps.
    pub casts_shadow: bool,
    /// Whether it is inside the camera frustum.
    pub in_view: bool,
    /// A bit per shaded light (its index in the `Lights` uniform) whose
    /// shadow box it touches ([`super::light_boxes`]).
    pub boxes: u16,
    /// The same for each box grown by its margin
    /// ([`super::light_boxes::LightBox::grow`]): the shadow layers' batches
    /// hold the casters near their box.
    pub near_boxes: u16,
    /// Bounding sphere centre, world space.
    pub centre: Vec3,
    /// Bounding sphere radius, world units.
    pub radius: f32,
    /// The entity it came from.
    pub entity: Entity,
}

/// This frame's objects, in slot order (the query's order, which stays the
/// same until an entity comes or goes).
#[derive(Resource, Debug, Default)]
pub struct DrawList {
    /// Objects to draw.
    pub items: Vec<DrawItem>,
    /// Whether what the lit pass's batches are built from differs from the
    /// last frame's: the slots, meshes, variants or visibility of the items.
    pub lit_changed: bool,
    /// Whether what the shadow layers' batches are built from differs from
    /// the last frame's: the slots, meshes or casting of the items, or a
    /// caster entered a light's box whose batches do not hold it
    /// ([`ShadowBatched`]). One that leaves a box changes nothing: drawn
    /// outside the map, it is clipped.
    pub shadows_changed: bool,
    /// The distinct meshes the items use, each once, in no set order (exact
    /// spheres use none): gathered by the objects step's parallel chunks, so
    /// the mesh cache is kept without another pass over every item.
    pub meshes: Vec<MeshKey>,
}

/// Per object slot, the bits of the lights' boxes whose shadow batches hold
/// it, as the batches were last built: [`super::batches`] writes it, the
/// objects step reads it to tell a caster that entered a box it is not
/// batched for.
#[derive(Resource, Debug, Default)]
pub struct ShadowBatched {
    /// By slot; a slot past the end is in no batch.
    pub bits: Vec<u16>,
}
