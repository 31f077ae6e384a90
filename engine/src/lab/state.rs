//! The exact scene state of a frame, as JSON (`game render --state`): every
//! camera, sphere, plane and light with their parameters and matrices, the
//! ripple and shadow settings, the time and the compute result's checksum, so
//! a tool outside the project can reproduce or check the frame.

use bevy_ecs::prelude::*;
use glam::{Mat4, Vec3};
use serde::Serialize;

use crate::budget::BudgetStatus;
use crate::core::camera::active_camera_in;
use crate::core::components::*;
use crate::core::math;
use crate::core::motion::{ColorCycle, Orbit, Spin, Wander};
use crate::core::time::Time;
use crate::render::RenderSettings;
use crate::render::compute::ComputeResult;
use crate::render::context::GpuContext;
use crate::render::data::FrameTarget;
use crate::render::lit::LitTargets;

/// The camera and its matrices.
#[derive(Debug, Clone, Serialize)]
pub struct CameraState {
    /// Name, if any.
    pub name: Option<String>,
    /// Whether the frame is seen through it ([`crate::core::camera::active_camera`]).
    pub active: bool,
    /// Parameters.
    pub camera: Camera,
    /// View matrix (column-major).
    pub view_from_world: Mat4,
    /// Projection × view for the target's aspect (column-major, depth in [0, 1]).
    pub clip_from_world: Mat4,
}

/// One sphere.
#[derive(Debug, Clone, Serialize)]
pub struct SphereState {
    /// Name, if any.
    pub name: Option<String>,
    /// Shape.
    pub sphere: Sphere,
    /// Material.
    pub material: Material,
    /// Transform as set by motion.
    pub transform: Option<Transform>,
    /// World matrix.
    pub world_from_local: Mat4,
    /// World position of its centre.
    pub centre: Vec3,
    /// Its wander terms.
    pub wander: Option<Wander>,
    /// Its spin.
    pub spin: Option<Spin>,
    /// Whether it casts shadows.
    pub casts_shadow: bool,
}

/// One plane.
#[derive(Debug, Clone, Serialize)]
pub struct PlaneState {
    /// Name, if any.
    pub name: Option<String>,
    /// Shape.
    pub plane: Plane,
    /// Material.
    pub material: Material,
    /// World matrix.
    pub world_from_local: Mat4,
    /// Whether it casts shadows.
    pub casts_shadow: bool,
}

/// One light.
#[derive(Debug, Clone, Serialize)]
pub struct LightState {
    /// Name, if any.
    pub name: Option<String>,
    /// Parameters (colour as of this frame).
    pub light: PointLight,
    /// World position.
    pub position: Vec3,
    /// Its orbit.
    pub orbit: Option<Orbit>,
    /// Its colour cycle.
    pub color_cycle: Option<ColorCycle>,
    /// Orthographic clip-from-world of its shadow map, if it casts.
    pub shadow_clip_from_world: Option<Mat4>,
}

/// The compute job's result, summarised.
#[derive(Debug, Clone, Serialize)]
pub struct ComputeState {
    /// Elements read back.
    pub len: usize,
    /// FNV-1a 64 over the values' little-endian bytes.
    pub checksum_fnv1a64: u64,
    /// Whether every `result[i] == 2·i`.
    pub all_equal_2i: bool,
}

/// The output target.
#[derive(Debug, Clone, Serialize)]
pub struct TargetState {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Format name.
    pub format: String,
    /// MSAA samples requested.
    pub msaa_requested: u32,
    /// MSAA samples used.
    pub msaa_used: u32,
    /// The lit pass's size as a fraction of the output's (render scale).
    pub render_scale: f32,
}

/// Everything about a frame.
#[derive(Debug, Clone, Serialize)]
pub struct SceneState {
    /// Format version of this JSON.
    pub version: u32,
    /// Scene time.
    pub time: Time,
    /// Adapter and backend.
    pub adapter: Option<String>,
    /// Output target.
    pub target: Option<TargetState>,
    /// Cameras, in entity order (`active` marks the one used).
    pub cameras: Vec<CameraState>,
    /// Spheres.
    pub spheres: Vec<SphereState>,
    /// Planes.
    pub planes: Vec<PlaneState>,
    /// Lights, in shading order.
    pub lights: Vec<LightState>,
    /// Ripple parameters.
    pub ripple: Option<Ripple>,
    /// Shadow parameters.
    pub shadow: Option<ShadowSettings>,
    /// Compute result, if read back.
    pub compute: Option<ComputeState>,
    /// The frame budget's controller: the budget, the chosen configuration,
    /// the measured frame time (`None` without a budget).
    pub budget: Option<BudgetStatus>,
}

impl SceneState {
    /// Reads the state from `world`.
    pub fn capture(world: &mut World) -> Self {
        let aspect = world
            .get_resource::<FrameTarget>()
            .map_or(800.0 / 600.0, |t| t.aspect());
        let name = |n: Option<&Name>| n.map(|n| n.as_str().to_owned());

        let active = active_camera_in(world).map(|(e, _)| e);
        let mut cameras: Vec<(Entity, CameraState)> = world
            .query::<(Entity, &Camera, Option<&Name>)>()
            .iter(world)
            .map(|(e, c, n)| {
                (
                    e,
                    CameraState {
                        name: name(n),
                        active: active == Some(e),
                        camera: *c,
                        view_from_world: math::view_from_world(c),
                        clip_from_world: math::camera_clip_from_world(c, aspect),
                    },
                )
            })
            .collect();
        cameras.sort_by_key(|c| c.0);

        let mut spheres: Vec<(Entity, SphereState)> = world
            .query::<(
                Entity,
                &Sphere,
                &Material,
                &GlobalTransform,
                Option<&Transform>,
                Option<&Wander>,
                Option<&Spin>,
                Has<ShadowCaster>,
                Option<&Name>,
            )>()
            .iter(world)
            .map(|(e, s, m, g, t, w, sp, caster, n)| {
                (
                    e,
                    SphereState {
                        name: name(n),
                        sphere: *s,
                        material: *m,
                        transform: t.copied(),
                        world_from_local: g.world_from_local,
                        centre: g.translation(),
                        wander: w.cloned(),
                        spin: sp.copied(),
                        casts_shadow: caster,
                    },
                )
            })
            .collect();
        spheres.sort_by_key(|s| s.0);

        let mut planes: Vec<(Entity, PlaneState)> = world
            .query::<(
                Entity,
                &Plane,
                &Material,
                &GlobalTransform,
                Has<ShadowCaster>,
                Option<&Name>,
            )>()
            .iter(world)
            .map(|(e, p, m, g, caster, n)| {
                (
                    e,
                    PlaneState {
                        name: name(n),
                        plane: *p,
                        material: *m,
                        world_from_local: g.world_from_local,
                        casts_shadow: caster,
                    },
                )
            })
            .collect();
        planes.sort_by_key(|p| p.0);

        let mut lights: Vec<(Entity, LightState)> = world
            .query::<(
                Entity,
                &PointLight,
                &GlobalTransform,
                Option<&Orbit>,
                Option<&ColorCycle>,
                Option<&Name>,
            )>()
            .iter(world)
            .map(|(e, l, g, o, c, n)| {
                (
                    e,
                    LightState {
                        name: name(n),
                        light: *l,
                        position: g.translation(),
                        orbit: o.copied(),
                        color_cycle: c.copied(),
                        shadow_clip_from_world: l
                            .casts_shadow
                            .then(|| math::light_clip_from_world(g.translation(), &l.shadow_box)),
                    },
                )
            })
            .collect();
        lights.sort_by_key(|l| l.0);

        let compute = world.get_resource::<ComputeResult>().and_then(|r| {
            let values = r.values.as_ref()?;
            Some(ComputeState {
                len: values.len(),
                checksum_fnv1a64: r.checksum()?,
                all_equal_2i: values.iter().enumerate().all(|(i, v)| u64::from(*v) == 2 * i as u64),
            })
        });
        let target = world.get_resource::<FrameTarget>().map(|t| TargetState {
            width: t.width,
            height: t.height,
            format: format!("{:?}", t.format),
            msaa_requested: world.get_resource::<RenderSettings>().map_or(1, |s| s.msaa),
            msaa_used: world.get_resource::<LitTargets>().map_or(1, |l| l.samples),
            render_scale: world
                .get_resource::<RenderSettings>()
                .map_or(1.0, |s| s.effective_scale()),
        });

        Self {
            version: 3,
            time: world.get_resource::<Time>().copied().unwrap_or_default(),
            adapter: world.get_resource::<GpuContext>().map(|c| c.describe()),
            target,
            cameras: cameras.into_iter().map(|c| c.1).collect(),
            spheres: spheres.into_iter().map(|s| s.1).collect(),
            planes: planes.into_iter().map(|p| p.1).collect(),
            lights: lights.into_iter().map(|l| l.1).collect(),
            ripple: world.get_resource::<Ripple>().copied(),
            shadow: world.get_resource::<ShadowSettings>().copied(),
            compute,
            budget: world.get_resource::<BudgetStatus>().cloned(),
        }
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }
}
