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

/// Spawns the default scene into `world` and records its handles as a
/// [`DefaultScene`] resource.
pub fn spawn_default_scene(world: &mut World) -> DefaultScene {
    let camera = world.spawn((Name::new("camera"), default_camera())).id();
    let sphere = world
        .spawn((
            Name::new("sphere"),
            Sphere {
                radius: 1.0,
                lat_bands: 40,
                lon_bands: 40,
            },
            seed_sphere_material(),
            Transform {
                pivot: Pivot::WorldOrigin,
                ..Transform::default()
            },
            GlobalTransform::default(),
            Wander::seed(),
            Spin {
                axis: Vec3::Y,
                rate: 1.0,
                phase: 0.0,
            },
            ShadowCaster,
        ))
        .id();
    let plane = world
        .spawn((
            Name::new("ground"),
            Plane {
                half_extent: Vec2::splat(10.0),
            },
            Material {
                base_color: Vec3::splat(0.7),
                roughness: 0.8,
                metallic: 0.0,
                ripple: false,
            },
            Transform::from_translation(Vec3::new(0.0, -6.0, 0.0)),
            GlobalTransform::default(),
        ))
        .id();
    let orbit = |angular_speed| Orbit {
        centre: Vec3::ZERO,
        radius: 5.0,
        height: 5.0,
        angular_speed,
        phase: 0.0,
    };
    let light_a = world
        .spawn((
            Name::new("light 1"),
            default_light(),
            orbit(1.0),
            ColorCycle::half_sine([0.0, 2.094, 4.188]),
            Transform::default(),
            GlobalTransform::default(),
        ))
        .id();
    let light_b = world
        .spawn((
            Name::new("light 2"),
            default_light(),
            orbit(-1.0),
            ColorCycle::half_sine([1.0, 3.0, 5.0]),
            Transform::default(),
            GlobalTransform::default(),
        ))
        .id();
    let handles = DefaultScene {
        camera,
        sphere,
        plane,
        lights: [light_a, light_b],
    };
    world.insert_resource(handles);
    handles
}
