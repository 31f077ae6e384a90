//! [`PrepareSet::Camera`](super::PrepareSet::Camera): the lights this frame
//! shades, in the uniform's order, and each casting light's orthographic box
//! as the test a draw item goes through ([`BoxTest`]). The objects step
//! ([`super::objects`]) runs that test on every item while it prepares it —
//! the item's centre and radius are at hand there, in the same parallel
//! chunks — and gathers what each box holds ([`BoxContents`]); the lights
//! step ([`super::lights`]) then fits each map to its box's contents without
//! another pass over the draw list.

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use glam::{Mat4, Vec2, Vec3, Vec4};

use crate::core::components::{GlobalTransform, PointLight, ShadowSettings};
use crate::core::limits::MAX_LIGHTS;
use crate::core::math;

/// Texels of margin around the casters' rectangle: the widest filter
/// (5 × 5 taps of 2 × 2) reaches 3 texels out.
pub const FIT_MARGIN_TEXELS: f32 = 4.0;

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
    reach: Vec3,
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
            reach: Vec3::from_array(rows.map(|r| r.truncate().length())),
        }
    }

    /// The NDC x and y of `centre` when the sphere (`centre`, `radius`)
    /// touches the box (conservative near its edges and corners, as
    /// [`math::sphere_in_frustum`]); `None` when it lies wholly outside.
    #[inline]
    pub fn place(&self, centre: Vec3, radius: f32) -> Option<Vec2> {
        let (at, inside, _) = self.place_and_near(centre, radius, 0.0);
        inside.then_some(at)
    }

    /// [`BoxTest::place`]'s NDC x and y and whether the sphere touches the
    /// box, and whether it touches the box grown by `grow` world units on
    /// every side (a sphere `grow` larger): one transform for both.
    #[inline]
    pub fn place_and_near(&self, centre: Vec3, radius: f32, grow: f32) -> (Vec2, bool, bool) {
        let p = centre.extend(1.0);
        let c = Vec3::new(self.rows[0].dot(p), self.rows[1].dot(p), self.rows[2].dot(p));
        let within = |r: Vec3| c.x.abs() <= 1.0 + r.x && c.y.abs() <= 1.0 + r.y && c.z >= -r.z && c.z <= 1.0 + r.z;
        let inside = within(self.reach * radius);
        let near = inside || within(self.reach * (radius + grow));
        (Vec2::new(c.x, c.y), inside, near)
    }
}

/// The rectangle of the light's NDC (x, y in [−1, 1]) that the casters
/// (`(centre, radius)`) inside its box cover, grown by `margin` (NDC units),
/// clamped to the box; `None` when there is none.
pub fn casters_rectangle(
    clip_from_world: &Mat4,
    box_half: (f32, f32),
    casters: impl Iterator<Item = (Vec3, f32)>,
    margin: f32,
) -> Option<[f32; 4]> {
    let mut rect = Rect::EMPTY;
    for (centre, radius) in casters {
        let c = clip_from_world.project_point3(centre);
        rect.grow_at(c.truncate(), box_half, radius, margin);
    }
    rect.clamped()
}

/// A rectangle of a light's NDC being grown caster by caster; empty at first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect([f32; 4]);

impl Rect {
    /// Holds nothing.
    pub const EMPTY: Self = Self([f32::MAX, f32::MAX, f32::MIN, f32::MIN]);

    /// Grown to hold a caster of `radius` whose centre is at NDC `c`, plus `margin`.
    #[inline]
    fn grow_at(&mut self, c: Vec2, box_half: (f32, f32), radius: f32, margin: f32) {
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

    /// Clamped to the box, `[x0, y0, x1, y1]`; `None` when empty or outside it.
    pub fn clamped(self) -> Option<[f32; 4]> {
        let [x0, y0, x1, y1] = self.0;
        let r = [x0.max(-1.0), y0.max(-1.0), x1.min(1.0), y1.min(1.0)];
        (r[0] < r[2] && r[1] < r[3]).then_some(r)
    }
}

/// What one casting light's box holds this frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxContents {
    /// The casters' rectangle.
    pub rect: Rect,
    /// A caster is inside.
    pub caster: bool,
    /// An object in view is inside.
    pub in_view: bool,
}

impl Default for BoxContents {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl BoxContents {
    /// Nothing inside.
    pub const EMPTY: Self = Self {
        rect: Rect::EMPTY,
        caster: false,
        in_view: false,
    };

    /// What two parts of the draw list put in the same box.
    pub fn merge(self, other: Self) -> Self {
        Self {
            rect: self.rect.union(other.rect),
            caster: self.caster || other.caster,
            in_view: self.in_view || other.in_view,
        }
    }
}

/// What every box holds, indexed by light (its bit): one per shaded light,
/// [`BoxContents::EMPTY`] for those that cast no shadow.
pub type Contents = [BoxContents; MAX_LIGHTS];

/// A casting light's whole box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightBox {
    /// Its orthographic clip-from-world.
    pub clip_from_world: Mat4,
    /// The same box as the test of what is inside it.
    pub test: BoxTest,
    /// Its half width and half height, world units.
    pub half: (f32, f32),
    /// How far beyond the box, world units, a caster is still batched for
    /// its map ([`NEAR_FRACTION`] of the box's larger half extent).
    pub grow: f32,
}

/// The margin around a light's box within which casters are batched for
/// its map, as a fraction of the box's larger half extent. The batches
/// hold every caster near the box, so a caster that enters the box
/// rebuilds them only once the box has moved that far since the last
/// rebuild (a caster that leaves it never does: drawn outside its map, it
/// is clipped).
pub const NEAR_FRACTION: f32 = 0.3;

/// A light shaded this frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadedLight {
    /// Its entity.
    pub entity: Entity,
    /// The light.
    pub light: PointLight,
    /// Its world position.
    pub position: Vec3,
    /// Its whole box, when it casts a shadow.
    pub shadow_box: Option<LightBox>,
}

/// The frame's lights before the draw list exists, and what the objects
/// step found inside their boxes.
#[derive(Resource, Debug, Default)]
pub struct LightBoxes {
    /// The lights shaded, by entity index (spawn order), at most
    /// [`MAX_LIGHTS`]: the `i`-th is the uniform's `i`-th and bit `1 << i`
    /// of [`DrawItem::boxes`](super::draw_list::DrawItem::boxes).
    pub shaded: Vec<ShadedLight>,
    /// Valid lights past [`MAX_LIGHTS`], not shaded.
    pub unshaded: u32,
    /// The casters' rectangle's margin, NDC units of the whole box.
    pub margin: f32,
    /// What each shaded light's box holds: written by the objects step.
    pub contents: Contents,
}

impl LightBoxes {
    /// The bits of the boxes that hold the sphere (`centre`, `radius`) and
    /// of those it is near (inside each grown by its [`LightBox::grow`]),
    /// with what it adds to each box that holds it (`in_view`, and a
    /// caster's place in the rectangle) gathered into `contents`.
    #[inline]
    pub fn hold(&self, centre: Vec3, radius: f32, in_view: bool, casts: bool, contents: &mut Contents) -> (u16, u16) {
        let (mut bits, mut near_bits) = (0u16, 0u16);
        for (bit, light) in self.shaded.iter().enumerate() {
            let Some(b) = &light.shadow_box else { continue };
            let (at, inside, near) = b.test.place_and_near(centre, radius, b.grow);
            near_bits |= u16::from(near) << bit;
            if !inside {
                continue;
            }
            bits |= 1 << bit;
            let c = &mut contents[bit];
            c.in_view |= in_view;
            if casts {
                c.caster = true;
                c.rect.grow_at(at, b.half, radius, self.margin);
            }
        }
        (bits, near_bits)
    }
}

/// Lists the valid lights by entity index (each invalid one reported once)
/// and makes each casting light's box test; clears what the boxes held.
pub fn prepare_light_boxes(
    lights: Query<(Entity, &PointLight, &GlobalTransform)>,
    shadow: Res<ShadowSettings>,
    mut boxes: ResMut<LightBoxes>,
    mut reported: Local<HashSet<Entity>>,
) {
    let mut valid: Vec<_> = lights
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
    valid.sort_by_key(|(e, _, _)| e.index_u32());
    let boxes = &mut *boxes;
    boxes.unshaded = valid.len().saturating_sub(MAX_LIGHTS) as u32;
    boxes.margin = FIT_MARGIN_TEXELS * 2.0 / shadow.map_size.max(16) as f32;
    boxes.contents = [BoxContents::EMPTY; MAX_LIGHTS];
    boxes.shaded.clear();
    boxes
        .shaded
        .extend(valid.iter().take(MAX_LIGHTS).map(|(entity, light, global)| {
            let position = global.translation();
            let shadow_box = light.casts_shadow.then(|| {
                let clip = math::light_clip_from_world(position, &light.shadow_box);
                let half = (light.shadow_box.half_width, light.shadow_box.half_height);
                LightBox {
                    clip_from_world: clip,
                    test: BoxTest::new(&clip),
                    half,
                    grow: NEAR_FRACTION * half.0.max(half.1),
                }
            });
            ShadedLight {
                entity: *entity,
                light: **light,
                position,
                shadow_box,
            }
        }));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::components::ShadowBox;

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
    fn an_item_is_held_by_the_boxes_it_touches_and_grows_the_casters_rectangle() {
        let b = ShadowBox::default();
        let light = |at: Vec3, casts_shadow: bool| {
            let clip = math::light_clip_from_world(at, &b);
            ShadedLight {
                entity: Entity::PLACEHOLDER,
                light: PointLight {
                    casts_shadow,
                    ..crate::core::scene::default_light()
                },
                position: at,
                shadow_box: casts_shadow.then(|| LightBox {
                    clip_from_world: clip,
                    test: BoxTest::new(&clip),
                    half: (b.half_width, b.half_height),
                    grow: 1.0,
                }),
            }
        };
        let above = Vec3::new(0.5, 8.0, 0.3);
        let boxes = LightBoxes {
            shaded: vec![
                light(above, true),
                light(Vec3::new(-6.0, 2.0, 4.0), false),
                light(above, true),
            ],
            unshaded: 0,
            margin: 0.0,
            contents: [BoxContents::EMPTY; MAX_LIGHTS],
        };
        let mut contents = boxes.contents;
        // Inside both casting boxes (bits 0 and 2; bit 1's light casts none).
        let (centre, radius) = (Vec3::new(1.0, 0.5, -1.0), 0.5);
        assert_eq!(boxes.hold(centre, radius, false, true, &mut contents), (0b101, 0b101));
        // Far outside every box: no bit, nothing added.
        let before = contents;
        assert_eq!(boxes.hold(Vec3::splat(500.0), 1.0, true, true, &mut contents), (0, 0));
        assert_eq!(contents, before);
        // Just outside the box's side (x in the light's view), within its
        // grown margin of 1: near it, not in it, nothing added.
        let clip = boxes.shaded[0].shadow_box.expect("a casting light").clip_from_world;
        let side = clip.inverse().project_point3(Vec3::new(1.0, 0.0, 0.5));
        let right = (clip.inverse().project_point3(Vec3::new(1.5, 0.0, 0.5)) - side).normalize();
        let just_out = side + right * 0.6;
        assert_eq!(boxes.hold(just_out, 0.1, true, true, &mut contents), (0, 0b101));
        assert_eq!(boxes.hold(side + right * 1.3, 0.1, true, true, &mut contents), (0, 0));
        assert_eq!(contents, before);
        // A receiver in view inside: marks in-view, grows no rectangle.
        assert_eq!(boxes.hold(Vec3::ZERO, 0.1, true, false, &mut contents), (0b101, 0b101));
        let expected = casters_rectangle(
            &clip,
            (b.half_width, b.half_height),
            [(centre, radius)].into_iter(),
            0.0,
        );
        for bit in [0, 2] {
            let c = contents[bit];
            assert!(c.caster && c.in_view, "{bit}: {c:?}");
            // The same rectangle, to the rounding of the two projections.
            let (got, want) = (c.rect.clamped().expect("a rectangle"), expected.expect("a rectangle"));
            assert!(
                got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-5),
                "{bit}: {got:?} against {want:?}"
            );
        }
        assert_eq!(contents[1], BoxContents::EMPTY);
        // Two halves of a list merge to what one pass over it gathers.
        let mut half_a = [BoxContents::EMPTY; MAX_LIGHTS];
        let mut half_b = half_a;
        boxes.hold(centre, radius, false, true, &mut half_a);
        boxes.hold(Vec3::ZERO, 0.1, true, false, &mut half_b);
        assert_eq!(half_a[0].merge(half_b[0]), contents[0]);
    }
}
