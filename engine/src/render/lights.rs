//! [`PrepareSet::Lights`](super::PrepareSet::Lights): every light (up to
//! [`MAX_LIGHTS`]) into the `Lights` uniform, uploaded when it changes, and the
//! choice of which casting lights get a shadow map (up to
//! [`MAX_SHADOW_LIGHTS`]): those whose box holds a caster and a visible
//! receiver of this frame's draw list. A casting light without either gets no
//! map; its shader applies only the outside-the-box rule (layer −2).
//!
//! Each map is fitted to its casters: its matrix narrows the light's box,
//! across the axis, to the rectangle the casters inside it cover (plus a
//! filter's margin), and its side is what keeps the density of
//! `ShadowSettings::map_size` texels across the whole box over that
//! rectangle. The outside-the-box rule is still evaluated against the whole
//! box; between the rectangle and the box nothing casts, so it is lit.
//!
//! What each box holds was gathered by the objects step, item by item
//! ([`super::light_boxes`]): this step reads a few rectangles, not the draw
//! list.

use bevy_ecs::prelude::*;
use bytemuck::Zeroable;
use glam::{Mat4, Vec4};

use super::context::GpuContext;
use super::data::{RenderSettings, Work};
use super::gpu_types::{GpuLight, GpuLights, MAX_LIGHTS, MAX_SHADOW_LIGHTS};
use super::light_boxes::LightBoxes;
use super::upload::DirtyUpload;
use crate::core::components::ShadowSettings;

/// A shadow map this frame renders: its light's box as a matrix, and the
/// map's own matrix, fitted to the casters inside the box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowLayer {
    /// The light's orthographic clip-from-world (its whole box).
    pub clip_from_world: Mat4,
    /// The map's clip-from-world: the box narrowed across its axis to the
    /// casters' rectangle (with a margin for the filter).
    pub map_from_world: Mat4,
    /// The map side this layer needs for the texel density `map_size`
    /// texels across the whole box would give: at most `map_size`.
    pub texels: u32,
    /// Its light's bit in [`DrawItem::boxes`](super::draw_list::DrawItem::boxes).
    pub light_bit: u16,
}

/// The matrix taking the NDC rectangle `[x0, y0, x1, y1]` onto [−1, 1]²
/// (depth unchanged), applied after `clip_from_world`.
pub fn fitted(clip_from_world: &Mat4, [x0, y0, x1, y1]: [f32; 4]) -> Mat4 {
    let (sx, sy) = (2.0 / (x1 - x0), 2.0 / (y1 - y0));
    let fit = Mat4::from_cols(
        Vec4::new(sx, 0.0, 0.0, 0.0),
        Vec4::new(0.0, sy, 0.0, 0.0),
        Vec4::Z,
        Vec4::new(-(x0 + x1) / (x1 - x0), -(y0 + y1) / (y1 - y0), 0.0, 1.0),
    );
    fit * *clip_from_world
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
    /// Whether the layers (which lights have one, in which order) differ
    /// from the last frame's: with the draw list's own change (which covers
    /// the boxes each item is in), what decides whether the shadow layers'
    /// batches are rebuilt.
    pub layers_changed: bool,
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
            layers_changed: true,
            reported: (0, 0),
        }
    }
}

/// The settings the lights are prepared with.
#[derive(bevy_ecs::system::SystemParam)]
pub struct LightSettings<'w> {
    ctx: Res<'w, GpuContext>,
    settings: Res<'w, RenderSettings>,
    shadow: Res<'w, ShadowSettings>,
}

/// Fills the lights uniform and assigns shadow layers, each fitted to the
/// casters the objects step found inside its box.
pub fn prepare_lights(
    inputs: LightSettings,
    boxes: Res<LightBoxes>,
    mut prepared: ResMut<PreparedLights>,
    mut work: MessageWriter<Work>,
) {
    let LightSettings { ctx, settings, shadow } = inputs;
    let cull = !settings.skip.forced();
    let full_size = shadow.map_size.max(16);
    let unshaded = boxes.unshaded;
    let mut unmapped = 0u32;
    let mut uniform = GpuLights::zeroed();
    let prepared = &mut *prepared;
    let before = std::mem::take(&mut prepared.shadow_layers);
    for (slot, shaded) in boxes.shaded.iter().enumerate() {
        let light = &shaded.light;
        let mut layer = -1;
        let mut clip = Mat4::IDENTITY;
        let mut map = Mat4::IDENTITY;
        if let Some(whole) = &shaded.shadow_box {
            clip = whole.clip_from_world;
            map = clip;
            let mut candidate = ShadowLayer {
                clip_from_world: clip,
                map_from_world: clip,
                texels: full_size,
                light_bit: 1 << slot,
            };
            let held = boxes.contents[slot];
            if let Some(rect) = held.rect.clamped() {
                // The map keeps the density of `full_size` texels across the
                // box (or more, rounded up to a power of two) over the rectangle.
                let across = ((rect[2] - rect[0]).max(rect[3] - rect[1]) / 2.0 * full_size as f32).ceil() as u32;
                candidate.texels = across.next_power_of_two().clamp(16, full_size);
                candidate.map_from_world = fitted(&clip, rect);
                map = candidate.map_from_world;
            }
            let needs_map = !cull || (held.caster && held.in_view);
            layer = -2;
            if needs_map && prepared.shadow_layers.len() == MAX_SHADOW_LIGHTS {
                unmapped += 1;
            } else if needs_map {
                layer = prepared.shadow_layers.len() as i32;
                prepared.shadow_layers.push(candidate);
            }
        }
        debug_assert!(light.casts_shadow || shaded.shadow_box.is_none());
        uniform.items[slot] = GpuLight {
            clip_from_world: clip,
            map_from_world: map,
            position: shaded.position.extend(1.0),
            radiance: (light.color * light.intensity).extend(0.0),
            ambient: (light.color * light.ambient).extend(0.0),
            shadow_layer: layer,
            pad_a: 0,
            pad_b: 0,
            pad_c: 0,
        };
    }
    let bits_of = |layers: &[ShadowLayer]| layers.iter().map(|l| l.light_bit).collect::<Vec<_>>();
    prepared.layers_changed = bits_of(&before) != bits_of(&prepared.shadow_layers);
    prepared.count = boxes.shaded.len() as u32;
    if (unshaded, unmapped) != prepared.reported {
        prepared.reported = (unshaded, unmapped);
        if unshaded > 0 {
            log::error!(
                "{} lights in the scene, more than the {MAX_LIGHTS} the engine shades: the {unshaded} \
                 after the first {MAX_LIGHTS} (by entity index) are not shaded",
                boxes.shaded.len() as u32 + unshaded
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::components::ShadowBox;
    use crate::core::math;
    use crate::render::light_boxes::casters_rectangle;
    use glam::Vec3;

    #[test]
    fn a_fitted_map_covers_its_casters_rectangle_exactly_and_keeps_depth() {
        let b = ShadowBox::default();
        let clip = math::light_clip_from_world(Vec3::new(5.0, 5.0, 0.0), &b);
        let casters = [(Vec3::new(0.5, 1.0, 0.0), 1.0), (Vec3::new(-1.0, 0.0, 1.0), 0.5)];
        let rect = casters_rectangle(&clip, (b.half_width, b.half_height), casters.into_iter(), 0.0)
            .expect("two casters in the box");
        let map = fitted(&clip, rect);
        for (centre, radius) in casters {
            // Each caster's projected disc, by hand: its centre in the box's
            // NDC ± radius / half-extent, lands inside [−1, 1]² of the map.
            let c = clip.project_point3(centre);
            for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                let edge = Vec3::new(c.x + dx * radius / b.half_width, c.y + dy * radius / b.half_height, c.z);
                let in_map = map * clip.inverse() * edge.extend(1.0);
                assert!(in_map.x.abs() <= 1.0 + 1e-5 && in_map.y.abs() <= 1.0 + 1e-5, "{in_map}");
                assert!((in_map.z - c.z).abs() < 1e-6, "depth is unchanged");
            }
        }
        // The rectangle's corners are the map's corners.
        let corner = map * clip.inverse() * Vec4::new(rect[0], rect[1], 0.5, 1.0);
        assert!(
            (corner.x + 1.0).abs() < 1e-5 && (corner.y + 1.0).abs() < 1e-5,
            "{corner}"
        );
        // Nothing inside the box: no rectangle.
        let far = [(Vec3::new(100.0, 0.0, 0.0), 1.0)];
        assert_eq!(
            casters_rectangle(&clip, (b.half_width, b.half_height), far.into_iter(), 0.0),
            None
        );
    }
}
