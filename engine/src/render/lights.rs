//! [`PrepareSet::Lights`](super::PrepareSet::Lights): every light (up to
//! [`MAX_LIGHTS`]) into the `Lights` uniform, uploaded when it changes, and the
//! choice of which casting lights get a shadow map (up to
//! [`MAX_SHADOW_LIGHTS`]): those whose box holds a caster and a visible
//! receiver of this frame's draw list. A casting light without either gets no
//! map; its shader applies only the outside-the-box rule (layer −2).

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use bytemuck::Zeroable;
use glam::{Mat4, Vec4};

use super::context::GpuContext;
use super::data::{RenderSettings, Work};
use super::draw_list::{DrawItem, DrawList};
use super::gpu_types::{GpuLight, GpuLights, MAX_LIGHTS, MAX_SHADOW_LIGHTS};
use super::upload::DirtyUpload;
use crate::core::components::{GlobalTransform, PointLight};
use crate::core::math::{self, sphere_in_frustum};

/// A shadow map this frame renders: its light's box as a matrix and as planes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowLayer {
    /// The light's orthographic clip-from-world.
    pub clip_from_world: Mat4,
    /// Its planes, for deciding what is inside the box.
    pub planes: [Vec4; 6],
}

impl ShadowLayer {
    /// Whether `item`'s bounds touch this light's box.
    pub fn holds(&self, item: &DrawItem) -> bool {
        sphere_in_frustum(&self.planes, item.centre, item.radius)
    }
}

/// The frame's lights.
#[derive(Resource)]
pub struct PreparedLights {
    /// The shadow maps to render, one per layer.
    pub shadow_layers: Vec<ShadowLayer>,
    /// Lights shaded this frame (the view uniform carries the count to the shader).
    pub count: u32,
    /// The `Lights` uniform (lit pass, group 0).
    pub uniform: DirtyUpload<GpuLights>,
    /// The limits' excess last reported, so the log speaks only when it changes.
    reported: (u32, u32),
}

impl PreparedLights {
    /// No lights yet.
    pub fn new(ctx: &GpuContext) -> Self {
        Self {
            shadow_layers: Vec::new(),
            count: 0,
            uniform: DirtyUpload::new(ctx, "lights", wgpu::BufferUsages::UNIFORM, 1),
            reported: (0, 0),
        }
    }
}

/// Fills the lights uniform and assigns shadow layers.
pub fn prepare_lights(
    ctx: Res<GpuContext>,
    settings: Res<RenderSettings>,
    lights: Query<(Entity, &PointLight, &GlobalTransform)>,
    draws: Res<DrawList>,
    mut prepared: ResMut<PreparedLights>,
    mut reported: Local<HashSet<Entity>>,
    mut work: MessageWriter<Work>,
) {
    let cull = !settings.skip.forced();
    let mut sorted: Vec<_> = lights
        .iter()
        .filter(|(entity, light, _)| match light.validate() {
            Ok(()) => true,
            Err(e) => {
                if reported.insert(*entity) {
                    log::error!("light {entity} is not shaded: {e}");
                }
                false
            }
        })
        .collect();
    // Spawn order (the entity index), so the lights beyond the limit are the last spawned.
    sorted.sort_by_key(|(e, _, _)| e.index_u32());
    let unshaded = sorted.len().saturating_sub(MAX_LIGHTS) as u32;
    let mut unmapped = 0u32;
    let mut uniform = GpuLights::zeroed();
    let prepared = &mut *prepared;
    prepared.shadow_layers.clear();
    for (slot, (_, light, global)) in sorted.iter().take(MAX_LIGHTS).enumerate() {
        let position = global.translation();
        let mut layer = -1;
        let mut clip = Mat4::IDENTITY;
        if light.casts_shadow {
            clip = math::light_clip_from_world(position, &light.shadow_box);
            let candidate = ShadowLayer {
                clip_from_world: clip,
                planes: math::frustum_planes(clip),
            };
            let needs_map = !cull
                || (draws.items.iter().any(|d| d.casts_shadow && candidate.holds(d))
                    && draws.items.iter().any(|d| d.in_view && candidate.holds(d)));
            layer = -2;
            if needs_map && prepared.shadow_layers.len() == MAX_SHADOW_LIGHTS {
                unmapped += 1;
            } else if needs_map {
                layer = prepared.shadow_layers.len() as i32;
                prepared.shadow_layers.push(candidate);
            }
        }
        uniform.items[slot] = GpuLight {
            clip_from_world: clip,
            position: position.extend(1.0),
            radiance: (light.color * light.intensity).extend(0.0),
            ambient: (light.color * light.ambient).extend(0.0),
            shadow_layer: layer,
            pad_a: 0,
            pad_b: 0,
            pad_c: 0,
        };
    }
    prepared.count = sorted.len().min(MAX_LIGHTS) as u32;
    if (unshaded, unmapped) != prepared.reported {
        prepared.reported = (unshaded, unmapped);
        if unshaded > 0 {
            log::error!(
                "{} lights in the scene, more than the {MAX_LIGHTS} the engine shades: the {unshaded} \
                 after the first {MAX_LIGHTS} (by entity index) are not shaded",
                sorted.len()
            );
        }
        if unmapped > 0 {
            log::error!(
                "{unmapped} shadow-casting lights need a shadow map beyond the {MAX_SHADOW_LIGHTS} the engine \
                 has: they are shaded without one (only the outside-the-box rule applies)"
            );
        }
    }
    let mut done = prepared.uniform.write_one(&ctx, &uniform, !cull);
    done.lights_unshaded = unshaded;
    done.shadows_unmapped = unmapped;
    done.send(&mut work);
}
