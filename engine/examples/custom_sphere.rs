//! Adds a user sphere, orbiting through the default scene, and renders the
//! frame at t = 3 s to `custom_sphere.png`.
//!
//! `cargo run --release -p engine --example custom_sphere`

use engine::headless::{HeadlessOptions, HeadlessRenderer};
use engine::prelude::*;
use glam::Vec3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut r, _scene) = HeadlessRenderer::with_default_scene(HeadlessOptions::default())?;
    r.world().spawn((
        Sphere::new(0.5, 32, 32)?,
        Material {
            base_color: Vec3::new(0.9, 0.2, 0.1),
            roughness: 0.3,
            metallic: 0.0,
            ripple: false,
        },
        Transform::default(),
        GlobalTransform::default(),
        ShadowCaster,
        Orbit {
            centre: Vec3::ZERO,
            radius: 3.0,
            height: -2.0,
            angular_speed: 0.5,
            phase: 0.0,
        },
    ));
    let frame = r.render_at(3.0)?;
    frame.to_rgba8().save("custom_sphere.png")?;
    println!("wrote custom_sphere.png ({} draws)", r.stats().draws);
    Ok(())
}
