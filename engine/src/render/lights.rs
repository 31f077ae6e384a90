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

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use bytemuck::Zeroable;
use glam::{Mat4, Vec4};

use super::context::GpuContext;
use super::data::{RenderSettings, Work};
use super::draw_list::{DrawItem, DrawList};
use super::gpu_types::{GpuLight, GpuLights, MAX_LIGHTS, MAX_SHADOW_LIGHTS};
use super::parallel;
use super::upload::DirtyUpload;
use crate::core::components::{GlobalTransform, PointLight, ShadowSettings};
use crate::core::math;

/// A shadow map this frame renders: its light's box as a matrix and as
/// planes, and the map's own matrix, fitted to the casters inside the box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowLayer {
    /// The light's orthographic clip-from-world (its whole box).
    pub clip_from_world: Mat4,
    /// The same box as the test of what is inside it.
    pub inside: BoxTest,
    /// The map's clip-from-world: the box narrowed across its axis to the
    /// casters' rectangle (with a margin for the filter).
    pub map_from_world: Mat4,
    /// The map side this layer needs for the texel density `map_size`
    /// texels across the whole box would give: at most `map_size`.
    pub texels: u32,
    /// Its light's bit in [`PreparedLights::holds`].
    pub light_bit: u16,
}

/// A light's orthographic box as the test each draw item goes through: the
/// three rows of its clip-from-world that give a world point's NDC x, y and
/// depth (the fourth is (0, 0, 0, 1): no divide), and how many NDC units
/// one world unit is along each. One affine transform per item then both
/// decides whether the item's sphere touches the box and places it in the
/// casters' rectangle, where the six plane tests and a projection did that
/// before: the same inequalities as [`math::sphere_in_frustum`] over
/// [`math::frustum_planes`] (each plane of an orthographic box is a row,
/// or the fourth row minus one, normalised by that row's length).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxTest {
    rows: [Vec4; 3],
    reach: glam::Vec3,
}

impl BoxTest {
    /// The test of the box of `clip_from_world`, an orthographic (affine)
    /// matrix with depth in 0..1, as [`math::light_clip_from_world`] makes
    /// (its fourth row is not read). A matrix that is not finite (a light
    /// placed on its own target) holds nothing, as its planes did.
    pub fn new(clip_from_world: &Mat4) -> Self {
        let m = clip_from_world.transpose();
        let rows = [m.x_axis, m.y_axis, m.z_axis];
        Self {
            rows,
            reach: glam::Vec3::from_array(rows.map(|r| r.truncate().length())),
        }
    }

    /// The NDC x and y of `centre` when the sphere (`centre`, `radius`)
    /// touches the box (conservative near its edges and corners, as
    /// [`math::sphere_in_frustum`]); `None` when it lies wholly outside.
    #[inline]
    pub fn place(&self, centre: glam::Vec3, radius: f32) -> Option<glam::Vec2> {
        let p = centre.extend(1.0);
        let c = glam::Vec3::new(self.rows[0].dot(p), self.rows[1].dot(p), self.rows[2].dot(p));
        let r = self.reach * radius;
        let inside = c.x.abs() <= 1.0 + r.x && c.y.abs() <= 1.0 + r.y && c.z >= -r.z && c.z <= 1.0 + r.z;
        inside.then_some(glam::Vec2::new(c.x, c.y))
    }
}

/// Texels of margin around the casters' rectangle: the widest filter
/// (5 × 5 taps of 2 × 2) reaches 3 texels out.
pub const FIT_MARGIN_TEXELS: f32 = 4.0;

/// The rectangle of the light's NDC (x, y in [−1, 1]) that the casters
/// (`(centre, radius)`) inside its box cover, grown by `margin` (NDC units),
/// clamped to the box; `None` when there is none.
pub fn casters_rectangle(
    clip_from_world: &Mat4,
    box_half: (f32, f32),
    casters: impl Iterator<Item = (glam::Vec3, f32)>,
    margin: f32,
) -> Option<[f32; 4]> {
    let mut rect = Rect::EMPTY;
    for (centre, radius) in casters {
        rect.grow(clip_from_world, box_half, centre, radius, margin);
    }
    rect.clamped()
}

/// A rectangle of a light's NDC being grown caster by caster; empty at first.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rect([f32; 4]);

impl Rect {
    const EMPTY: Self = Self([f32::MAX, f32::MAX, f32::MIN, f32::MIN]);

    /// Grown to hold the caster at `centre` of `radius`, plus `margin`.
    fn grow(&mut self, clip_from_world: &Mat4, box_half: (f32, f32), centre: glam::Vec3, radius: f32, margin: f32) {
        let c = clip_from_world.project_point3(centre);
        self.grow_at(c.truncate(), box_half, radius, margin);
    }

    /// Grown to hold a caster of `radius` whose centre is at NDC `c`, plus `margin`.
    #[inline]
    fn grow_at(&mut self, c: glam::Vec2, box_half: (f32, f32), radius: f32, margin: f32) {
        let (rx, ry) = (radius / box_half.0 + margin, radius / box_half.1 + margin);
        let r = &mut self.0;
        r[0] = r[0].min(c.x - rx);
        r[1] = r[1].min(c.y - ry);
        r[2] = r[2].max(c.x + rx);
        r[3] = r[3].max(c.y + ry);
    }

    /// The union of two.
    fn union(self, other: Self) -> Self {
        let (a, b) = (self.0, other.0);
        Self([a[0].min(b[0]), a[1].min(b[1]), a[2].max(b[2]), a[3].max(b[3])])
    }

    /// Clamped to the box; `None` when empty or outside it.
    fn clamped(self) -> Option<[f32; 4]> {
        let [x0, y0, x1, y1] = self.0;
        let r = [x0.max(-1.0), y0.max(-1.0), x1.min(1.0), y1.min(1.0)];
        (r[0] < r[2] && r[1] < r[3]).then_some(r)
    }
}

/// What one casting light's box holds this frame, gathered over the draw list.
#[derive(Debug, Clone, Copy)]
struct BoxContents {
    /// The casters' rectangle.
    rect: Rect,
    /// A caster is inside.
    caster: bool,
    /// An object in view is inside.
    in_view: bool,
}

impl BoxContents {
    const EMPTY: Self = Self {
        rect: Rect::EMPTY,
        caster: false,
        in_view: false,
    };

    fn merge(self, other: Self) -> Self {
        Self {
            rect: self.rect.union(other.rect),
            caster: self.caster || other.caster,
            in_view: self.in_view || other.in_view,
        }
    }
}

/// For every item, the bits of the `boxes` (indexed by bit) that hold it;
/// and per box, what it holds. One pass over the items, on the compute pool.
fn fill_boxes(
    items: &[DrawItem],
    boxes: &[Option<(ShadowLayer, (f32, f32))>],
    margin: f32,
) -> (Vec<u16>, Vec<BoxContents>) {
    let per_chunk = parallel::map_chunks(items, |_, chunk| {
        let mut contents = vec![BoxContents::EMPTY; boxes.len()];
        let holds: Vec<u16> = chunk
            .iter()
            .map(|d| {
                let mut bits = 0u16;
                for (bit, b) in boxes.iter().enumerate() {
                    let Some((layer, half)) = b else { continue };
                    let Some(at) = layer.inside.place(d.centre, d.radius) else {
                        continue;
                    };
                    bits |= 1 << bit;
                    let c = &mut contents[bit];
                    c.in_view |= d.in_view;
                    if d.casts_shadow {
                        c.caster = true;
                        c.rect.grow_at(at, *half, d.radius, margin);
                    }
                }
                bits
            })
            .collect();
        (holds, contents)
    });
    let mut holds = Vec::with_capacity(items.len());
    let mut contents = vec![BoxContents::EMPTY; boxes.len()];
    for (h, c) in per_chunk {
        holds.extend(h);
        for (all, one) in contents.iter_mut().zip(c) {
            *all = all.merge(one);
        }
    }
    (holds, contents)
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

impl ShadowLayer {
    /// Whether `item`'s bounds touch this light's box.
    pub fn holds(&self, item: &DrawItem) -> bool {
        self.inside.place(item.centre, item.radius).is_some()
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
    /// Per draw item, a bit per shaded light (its index in the uniform)
    /// whose shadow box holds it.
    pub holds: Vec<u16>,
    /// Whether the layers or the items their boxes hold differ from the
    /// last frame's: with the draw list's own change, what decides whether
    /// the batches are rebuilt.
    pub holds_changed: bool,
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
            holds: Vec::new(),
            holds_changed: true,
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
/// casters inside its box.
pub fn prepare_lights(
    inputs: LightSettings,
    lights: Query<(Entity, &PointLight, &GlobalTransform)>,
    draws: Res<DrawList>,
    mut prepared: ResMut<PreparedLights>,
    mut reported: Local<HashSet<Entity>>,
    mut work: MessageWriter<Work>,
) {
    let LightSettings { ctx, settings, shadow } = inputs;
    let cull = !settings.skip.forced();
    let full_size = shadow.map_size.max(16);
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
    let before = std::mem::take(&mut prepared.shadow_layers);
    // Each casting light's whole box, then what each box holds: one pass
    // over the draw list for all of them.
    let margin = FIT_MARGIN_TEXELS * 2.0 / full_size as f32;
    let boxes: Vec<Option<(ShadowLayer, (f32, f32))>> = sorted
        .iter()
        .take(MAX_LIGHTS)
        .enumerate()
        .map(|(bit, (_, light, global))| {
            light.casts_shadow.then(|| {
                let clip = math::light_clip_from_world(global.translation(), &light.shadow_box);
                let layer = ShadowLayer {
                    clip_from_world: clip,
                    inside: BoxTest::new(&clip),
                    map_from_world: clip,
                    texels: full_size,
                    light_bit: 1 << bit,
                };
                (layer, (light.shadow_box.half_width, light.shadow_box.half_height))
            })
        })
        .collect();
    let (holds, contents) = fill_boxes(&draws.items, &boxes, margin);
    for (slot, (_, light, global)) in sorted.iter().take(MAX_LIGHTS).enumerate() {
        let position = global.translation();
        let mut layer = -1;
        let mut clip = Mat4::IDENTITY;
        let mut map = Mat4::IDENTITY;
        if let Some((mut candidate, _)) = boxes[slot] {
            clip = candidate.clip_from_world;
            map = clip;
            let held = contents[slot];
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
        debug_assert!(light.casts_shadow || boxes[slot].is_none());
        uniform.items[slot] = GpuLight {
            clip_from_world: clip,
            map_from_world: map,
            position: position.extend(1.0),
            radiance: (light.color * light.intensity).extend(0.0),
            ambient: (light.color * light.ambient).extend(0.0),
            shadow_layer: layer,
            pad_a: 0,
            pad_b: 0,
            pad_c: 0,
        };
    }
    let bits_of = |layers: &[ShadowLayer]| layers.iter().map(|l| l.light_bit).collect::<Vec<_>>();
    prepared.holds_changed =
        draws.membership_changed || holds != prepared.holds || bits_of(&before) != bits_of(&prepared.shadow_layers);
    prepared.holds = holds;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::components::ShadowBox;
    use glam::Vec3;

    #[test]
    fn the_box_test_decides_as_the_six_planes_and_places_as_the_projection() {
        // Spheres scattered in and around two lights' boxes (one from above,
        // one low and to the side), against the plane test of the same box.
        let b = ShadowBox::default();
        let mut seed = 0x2545_f491_u32;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed as f32 / u32::MAX as f32
        };
        let (mut inside, mut outside) = (0, 0);
        for light in [Vec3::new(0.5, 8.0, 0.3), Vec3::new(-6.0, 2.0, 4.0)] {
            let clip = math::light_clip_from_world(light, &b);
            let planes = math::frustum_planes(clip);
            let test = BoxTest::new(&clip);
            for _ in 0..20_000 {
                let centre = Vec3::new(next(), next(), next()) * 60.0 - 30.0;
                let radius = next() * 3.0;
                // Far enough from every plane that rounding cannot decide.
                let clear = planes
                    .iter()
                    .all(|p| (p.truncate().dot(centre) + p.w + radius).abs() > 1e-3);
                if !clear {
                    continue;
                }
                let by_planes = math::sphere_in_frustum(&planes, centre, radius);
                let placed = test.place(centre, radius);
                assert_eq!(placed.is_some(), by_planes, "{centre} r {radius}");
                if let Some(at) = placed {
                    inside += 1;
                    let c = clip.project_point3(centre);
                    assert!((at - c.truncate()).abs().max_element() < 1e-5, "{at} against {c}");
                } else {
                    outside += 1;
                }
            }
        }
        assert!(inside > 1000 && outside > 1000, "{inside} inside, {outside} outside");
        // A box that is not finite holds nothing, as its NaN planes did.
        let nan = BoxTest::new(&Mat4::NAN);
        assert_eq!(nan.place(Vec3::ZERO, 1.0), None);
        assert!(!math::sphere_in_frustum(
            &math::frustum_planes(Mat4::NAN),
            Vec3::ZERO,
            1.0
        ));
    }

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
