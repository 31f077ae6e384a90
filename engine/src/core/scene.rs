//! The default scene: the original program's sphere, lights and camera, plus
//! the ground plane it lacked, so that its shadow can be seen.
//!
//! | entity | what |
//! | --- | --- |
//! | sphere | radius 1, 40 × 40 bands, wander and spin of the original (spin applied after the translation) |
//! | plane  | 20 × 20 at y = −6, below the sphere's lowest reach (−4.5 − 1) |
//! | light 1 | orbit radius 5, height 5, ω = +1, colour ½(sin(t + βₖ) + 1), β = (0, 2.094, 4.188) |
//! | light 2 | the same orbit with ω = −1, β = (1, 3, 5) |
//! | camera | fov 45°, near 0.1, far 100; the original's (0, 0, −10) raised to (0, 4, −11), looking at (0, −1.5, 0), to see the plane |

use bevy_ecs::prelude::*;
use glam::{Vec2, Vec3};

use super::components::*;
use super::motion::{ColorCycle, Orbit, Spin, Wander};
use super::scene_file::{Bounded, LightEntry, PlaneEntry, SceneFile, SphereEntry, Validated};

/// Handles of the entities [`spawn_default_scene`] made.
#[derive(Resource, Debug, Clone, Copy)]
pub struct DefaultScene {
    /// The camera.
    pub camera: Entity,
    /// The wandering sphere.
    pub sphere: Entity,
    /// The ground plane.
    pub plane: Entity,
    /// The two orbiting lights.
    pub lights: [Entity; 2],
}

/// Latitude and longitude bands of the default scene's sphere (the original's 40).
pub const DEFAULT_SPHERE_BANDS: u32 = 40;

/// The original's sphere material: roughness 0.03, dielectric, rippled.
pub fn seed_sphere_material() -> Material {
    Material {
        base_color: Vec3::new(0.85, 0.85, 0.85),
        roughness: 0.03,
        metallic: 0.0,
        ripple: true,
    }
}

/// The default camera.
pub fn default_camera() -> Camera {
    Camera {
        eye: Vec3::new(0.0, 4.0, -11.0),
        target: Vec3::new(0.0, -1.5, 0.0),
        up: Vec3::Y,
        fov_y: 45f32.to_radians(),
        near: 0.1,
        far: 100.0,
    }
}

/// A light of the default scene: radiance π × colour, ambient 5 %, casting shadows.
pub fn default_light() -> PointLight {
    PointLight {
        color: Vec3::ONE,
        intensity: std::f32::consts::PI,
        ambient: 0.05,
        casts_shadow: true,
        shadow_box: ShadowBox::default(),
    }
}

/// The default scene as data: what `assets/scenes/default.ron` holds.
pub fn default_scene_file() -> SceneFile {
    let light = |name: &str, angular_speed, phases| {
        let l = default_light();
        Validated(LightEntry {
            name: Some(name.into()),
            position: Vec3::ZERO,
            color: l.color,
            intensity: l.intensity,
            ambient: l.ambient,
            casts_shadow: l.casts_shadow,
            shadow_box: l.shadow_box,
            orbit: Some(Validated(Orbit {
                centre: Vec3::ZERO,
                radius: 5.0,
                height: 5.0,
                angular_speed,
                phase: 0.0,
            })),
            color_cycle: Some(Validated(ColorCycle::half_sine(phases))),
        })
    };
    SceneFile {
        camera: Validated(default_camera()),
        spheres: Bounded(vec![Validated(SphereEntry {
            name: Some("sphere".into()),
            radius: 1.0,
            lat_bands: DEFAULT_SPHERE_BANDS,
            lon_bands: DEFAULT_SPHERE_BANDS,
            material: Validated(seed_sphere_material()),
            position: Vec3::ZERO,
            pivot: Pivot::WorldOrigin,
            wander: Some(Validated(Wander::seed())),
            spin: Some(Validated(Spin {
                axis: Vec3::Y,
                rate: 1.0,
                phase: 0.0,
            })),
            casts_shadow: true,
        })]),
        planes: Bounded(vec![Validated(PlaneEntry {
            name: Some("ground".into()),
            half_extent: Vec2::splat(10.0),
            position: Vec3::new(0.0, -6.0, 0.0),
            material: Validated(Material {
                base_color: Vec3::splat(0.7),
                roughness: 0.8,
                metallic: 0.0,
                ripple: false,
            }),
            casts_shadow: false,
        })]),
        lights: Bounded(vec![
            light("light 1", 1.0, [0.0, 2.094, 4.188]),
            light("light 2", -1.0, [1.0, 3.0, 5.0]),
        ]),
        ripple: Validated(Ripple::default()),
        shadow: Validated(ShadowSettings::default()),
        sphere_mode: SphereMode::default(),
    }
}

/// Spawns the default scene into `world` and records its handles as a
/// [`DefaultScene`] resource.
pub fn spawn_default_scene(world: &mut World) -> DefaultScene {
    let spawned = default_scene_file().spawn(world);
    let handles = DefaultScene {
        camera: spawned.camera,
        sphere: spawned.spheres[0],
        plane: spawned.planes[0],
        lights: [spawned.lights[0], spawned.lights[1]],
    };
    world.insert_resource(handles);
    handles
}
