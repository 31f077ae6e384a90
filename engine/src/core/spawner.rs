//! Spheres added and removed while the scene runs, through a system:
//! [`SphereSpawner`] holds requests (from a key, a panel button or a script),
//! and [`spawn_requested_spheres`] turns them into entities with their own
//! wander path, spin and material, or despawns the newest of them.

use bevy_ecs::prelude::*;
use glam::Vec3;

use super::components::{GlobalTransform, Material, Pivot, ShadowCaster, Sphere, Transform};
use super::motion::{SineTerm, Spin, Wander, WanderTerms};
use super::noise::pcg;

/// Requests and the spheres spawned so far.
#[derive(Resource, Debug, Default)]
pub struct SphereSpawner {
    /// Spheres to add at the next update.
    pub spawn: u32,
    /// Spawned spheres to remove (newest first) at the next update.
    pub remove: u32,
    /// The spheres this spawner added, oldest first.
    pub spawned: Vec<Entity>,
    /// Spheres ever spawned: the seed of the next one's path and colour.
    pub serial: u32,
}

/// Marks a sphere added by the spawner.
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spawned(pub u32);

/// A number in [0, 1) from `seed`, `k`.
fn unit(seed: u32, k: u32) -> f64 {
    f64::from(pcg(seed.wrapping_mul(16).wrapping_add(k))) / 4_294_967_296.0
}

/// The components of spawned sphere number `n`: a radius 0.3–0.7 sphere
/// wandering (two terms per axis) about a point within 4 units of the origin,
/// spinning, with a colour, roughness and metalness of its own.
pub fn spawned_sphere(n: u32) -> (Sphere, Material, Wander, Spin) {
    let u = |k| unit(n, k);
    let axis = |k: u32| {
        WanderTerms::from_slice(&[
            SineTerm {
                amplitude: 0.5 + u(k),
                rate: 0.3 + u(k + 1),
                phase: std::f64::consts::TAU * u(k + 2),
            },
            SineTerm {
                amplitude: 0.3 * u(k + 3),
                rate: 1.0 + u(k + 4),
                phase: 0.0,
            },
        ])
    };
    let origin = Vec3::new((8.0 * u(0) - 4.0) as f32, 0.0, (8.0 * u(1) - 4.0) as f32);
    let hue = u(2) as f32;
    let sphere = Sphere {
        radius: (0.3 + 0.4 * u(3)) as f32,
        lat_bands: 32,
        lon_bands: 32,
    };
    let material = Material {
        base_color: hue_to_rgb(hue),
        roughness: (0.2 + 0.7 * u(4)) as f32,
        metallic: if u(5) < 0.3 { 1.0 } else { 0.0 },
        ripple: u(6) < 0.5,
    };
    let wander = Wander {
        origin,
        axes: [
            axis(7),
            axis(12),
            axis(7)
                .into_iter()
                .map(|t| SineTerm {
                    amplitude: 0.5 * t.amplitude,
                    ..t
                })
                .collect(),
        ],
    };
    let spin = Spin {
        axis: Vec3::new(u(13) as f32 - 0.5, 1.0, u(14) as f32 - 0.5),
        rate: 0.5 + u(15),
        phase: 0.0,
    };
    (sphere, material, wander, spin)
}

/// A saturated colour of hue `h` in [0, 1).
fn hue_to_rgb(h: f32) -> Vec3 {
    let c = |offset: f32| (((h + offset) * 6.0).rem_euclid(6.0) - 3.0).abs().clamp(1.0, 2.0) - 1.0;
    Vec3::new(c(0.0), c(2.0 / 3.0), c(1.0 / 3.0)) * 0.8 + 0.1
}

/// Spawns and despawns as requested, then clears the requests.
pub fn spawn_requested_spheres(
    mut commands: Commands,
    mut spawner: ResMut<SphereSpawner>,
    live: Query<(), With<Spawned>>,
) {
    if spawner.spawn == 0 && spawner.remove == 0 {
        return;
    }
    // Entities removed by others (a script, a test) are forgotten first.
    spawner.spawned.retain(|e| live.contains(*e));
    let (remove, spawn) = (std::mem::take(&mut spawner.remove), std::mem::take(&mut spawner.spawn));
    let mut removed = 0;
    for _ in 0..remove {
        if let Some(entity) = spawner.spawned.pop() {
            commands.entity(entity).despawn();
            removed += 1;
        }
    }
    for _ in 0..spawn {
        let n = spawner.serial;
        spawner.serial += 1;
        let (sphere, material, wander, spin) = spawned_sphere(n);
        let entity = commands
            .spawn((
                sphere,
                material,
                wander,
                spin,
                Transform {
                    pivot: Pivot::Local,
                    ..Transform::default()
                },
                GlobalTransform::default(),
                ShadowCaster,
                Spawned(n),
            ))
            .id();
        spawner.spawned.push(entity);
    }
    log::info!(
        "spawner: {spawn} added, {removed} removed; {} spawned spheres now",
        spawner.spawned.len()
    );
}
