//! Occlusion culling of exact spheres: per pass, the exact spheres that
//! nearer exact spheres hide entirely are left out of its draws, so a crowd
//! seen along a light (a shadow map) or through the camera (both by
//! default, see [`OcclusionCulling`]) costs the spheres that can
//! show, not every sphere behind them.
//!
//! The test is conservative and does not depend on the instances' order. A
//! coarse grid of tiles over the pass's NDC square (sized to the pass's
//! median sphere, [`CullView::fitted`]) holds, per tile, the farthest depth
//! key at which some exact sphere surely covers the whole tile: for each
//! sphere, the tiles inside two rectangles inscribed in its disk through the
//! centre, across the pass's view axis, get the key of that disk (rays
//! through the disk meet the sphere before it; in a shadow map, the front
//! of the sphere at the disk's edge plus the most bias the pipeline adds
//! there). A sphere is hidden when every tile its silhouette's bounding
//! rectangle touches holds a key nearer, by a margin wider than the depth
//! buffer's step, than the sphere's own nearest point. Whatever hides it is
//! either drawn or hidden in turn by a sphere nearer still, so leaving
//! hidden spheres out changes no sample: the image is the same bit for bit
//! (`tests/exact_spheres.rs` renders both on every adapter present).
//!
//! Two phases, each parallel over the instances: every sphere lowers the
//! keys of the tiles it covers (in a grid per task, merged by a minimum),
//! then every sphere is tested against the finished grid — first against
//! the farthest key of each block of 4 × 4 tiles under its rectangle, a few
//! reads that settle most hidden spheres, then tile by tile.
//!
//! The same test runs on the GPU by default ([`OcclusionDevice`];
//! `shaders/cull.wgsl`, a port of [`CullView::footprint`], `covered`,
//! [`OcclusionGrid::cover`] and [`OcclusionGrid::hides`] over atomics, with no
//! blocks): the CPU then only fits each pass's grid ([`CullView::fitted`]) and
//! hands the view over ([`CullView::gpu`]). On both software adapters the
//! GPU hides exactly the spheres the CPU does (`tests/exact_spheres.rs`).
//!
//! Keys grow with depth along the view axis: for a perspective pass the
//! clip-space w (the view depth), for an orthographic one the clip-space z
//! (the stored depth itself). A pass whose matrix has skewed axes, an
//! oblique depth or a negative shadow bias is not culled.

use bevy_ecs::prelude::*;
use glam::{Mat4, Vec3, Vec4};

use super::gpu_types::GpuCullView;

/// In which passes exact spheres hidden behind other exact spheres are
/// culled (where the test runs: [`OcclusionDevice`]). No sample changes
/// either way; what differs is what the test costs against the GPU it saves
/// (docs/performance.md, "Occlusion culling"). In
/// the shadow maps, seen along the light through every layer of a crowd at
/// a shadow map's resolution, the saving is large. In the lit pass the
/// front-to-back order already rejects most hidden fragments early, but not
/// their vertices: with hexagons (four triangles a sphere), culling it too
/// took the crowded cloud of 100 000 spheres from 52.5 to 69.2 fps on the
/// H200, for 1.6 ms more CPU, and changed nothing at 10 000.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OcclusionCulling {
    /// Every exact sphere in a pass's batches is drawn.
    Off,
    /// Culled in the shadow maps only.
    ShadowMaps,
    /// Culled in the shadow maps and the lit pass (the default).
    #[default]
    Everywhere,
}

/// Where the test runs. Either way it is the same test and no sample
/// changes; what differs is who pays for it.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OcclusionDevice {
    /// On the CPU, in parallel over the engine's pool, the culled passes'
    /// instances uploaded without the hidden spheres
    /// ([`Culler::cull`]).
    Cpu,
    /// On the GPU (the default where the adapter has compute shaders): a
    /// compute pass per frame over every culled pass
    /// (`shaders/cull.wgsl`, `render::gpu_occlusion`) flags each hidden
    /// sphere's instance slot, and the vertex shaders collapse its polygon.
    /// The CPU only fits each pass's grid from a sample of 64 spheres.
    #[default]
    Gpu,
}

/// Tile columns of a pass's grid at most; its rows follow the pass's
/// aspect, so tiles are about square in pixels (16 pixels at 1920 × 1080).
pub const GRID_COLUMNS: u32 = 128;

/// Tile columns at least.
pub const MIN_COLUMNS: u32 = 16;

/// The tiles a pass's median sphere is to be across its radius
/// ([`CullView::fitted`]).
pub const TILES_PER_RADIUS: f32 = 2.5;

/// A pass with fewer exact spheres than this is drawn whole: too few to hide
/// enough to pay for the test.
pub const MIN_SPHERES: usize = 64;

/// A pass whose test hides less than this fraction of its exact spheres
/// (a field in which none overlaps) is drawn whole for the next
/// [`REST_FRAMES`] frames before it is tested again: the test costs CPU
/// whether it hides anything or not.
pub const MIN_HIDDEN: f32 = 0.05;

/// See [`MIN_HIDDEN`]. Each test of a resting pass is a frame with the
/// test's whole cost (about 2.5 ms a shadow map at 100 000 spheres on the
/// H100 machine): every 30th frame, half a second at 60 fps.
pub const REST_FRAMES: u32 = 30;

/// Fewest exact spheres a part of the CPU's test builds its grid from:
/// each part fills a grid of its own, and the grids are merged after, so
/// a part must be worth a grid's merge.
const GRID_PART: usize = 2048;

/// Fraction of the radius of the disk through a sphere's centre that a lit
/// pass counts as covered: slack for the sample rays' reconstruction and the
/// radius's rounding on the GPU.
pub const LIT_DISK: f32 = 0.98;

/// The same for a shadow map (at most: it also stays two texels inside the
/// rim), whose slope-scaled bias grows without bound toward the silhouette;
/// the disk's key is the sphere's front at its edge plus that bias there.
/// 0.9 left out the most of the test crowd's casters of 0.7, 0.8 and 0.9.
pub const SHADOW_DISK: f32 = 0.9;

/// A shadow pass's depth bias as its pipeline writes it (see `shadow.wgsl`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowBias {
    /// Constant bias in steps of the depth's resolution at its exponent.
    pub constant: f32,
    /// Slope-scaled bias.
    pub slope: f32,
    /// Texels across the map (the least the map has: fewer texels, bigger
    /// texels, a bigger slope bound).
    pub texels: u32,
}

/// How one pass sees a bounding sphere: its matrix, split into what the
/// culling needs.
#[derive(Debug, Clone, Copy)]
pub struct CullView {
    clip_from_world: Mat4,
    /// The eye, for a perspective pass.
    eye: Option<Vec3>,
    /// A perspective pass's view axes (right, up, forward; unit, orthogonal)
    /// and, per NDC axis, `ndc = scale · tan + offset` of a direction whose
    /// tangent against the forward axis is `tan`.
    basis: [Vec3; 3],
    tan_to_ndc: [(f32, f32); 2],
    /// Key units per world unit along the axis.
    key_per_unit: f32,
    /// NDC half-extent per world unit across the axis, for x and y, at key 1.
    across: [f32; 2],
    /// NDC depth as `a + b / key` (perspective) or `key` (orthographic).
    depth: (f32, f32),
    /// Shadow bias, for an orthographic pass.
    bias: Option<ShadowBias>,
    columns: u32,
    rows: u32,
}

/// `x > floor`, false for NaN (as are the next two).
fn above(x: f32, floor: f32) -> bool {
    x > floor
}

fn at_least(x: f32, floor: f32) -> bool {
    x >= floor
}

fn at_most(x: f32, ceiling: f32) -> bool {
    x <= ceiling
}

fn orthogonal(a: Vec3, b: Vec3) -> bool {
    a.dot(b).abs() <= 1e-4 * a.length() * b.length()
}

fn grid_rows(columns: u32, across: [f32; 2]) -> u32 {
    // NDC x spans the width, y the height; tiles square in pixels.
    let rows = columns as f32 * across[0] / across[1];
    if rows.is_finite() {
        (rows.round() as u32).clamp(4, 4 * GRID_COLUMNS)
    } else {
        columns
    }
}

impl CullView {
    /// A perspective pass seen from `eye` through `clip_from_world`, whose
    /// depth is a function of the view depth w alone; `None` for any other
    /// matrix (skewed, oblique or degenerate).
    pub fn perspective(clip_from_world: Mat4, eye: Vec3) -> Option<Self> {
        let [r0, r1, r2, r3] = [0, 1, 2, 3].map(|i| clip_from_world.row(i));
        let w_axis = r3.truncate();
        let key_per_unit = w_axis.length();
        if !above(key_per_unit, 0.0) || !key_per_unit.is_finite() {
            return None;
        }
        let forward = w_axis / key_per_unit;
        let perp = |r: Vec4| r.truncate() - r.truncate().dot(forward) * forward;
        let (x, y) = (perp(r0), perp(r1));
        // Depth a function of w alone: z = a·w + b, its row a multiple of w's
        // plus a constant.
        let a = r2.truncate().dot(forward) / key_per_unit;
        let rest = r2.truncate() - a * w_axis;
        if !orthogonal(x, y) || rest.length() > 1e-5 * r2.truncate().length().max(1e-20) {
            return None;
        }
        let b = r2.w - a * r3.w;
        let across = [x.length(), y.length()];
        let view = Self {
            clip_from_world,
            eye: Some(eye),
            basis: [x / across[0], y / across[1], forward],
            tan_to_ndc: [
                (across[0] / key_per_unit, r0.truncate().dot(forward) / key_per_unit),
                (across[1] / key_per_unit, r1.truncate().dot(forward) / key_per_unit),
            ],
            key_per_unit,
            across,
            depth: (a, b),
            bias: None,
            columns: GRID_COLUMNS,
            rows: grid_rows(GRID_COLUMNS, across),
        };
        // The eye sits where w is 0.
        let at_eye = clip_from_world * eye.extend(1.0);
        (at_eye.w.abs() <= 1e-3 * (1.0 + eye.length() * key_per_unit) && view.finite()).then_some(view)
    }

    /// An orthographic pass (a shadow map) through `clip_from_world`, its
    /// depth written with `bias`; `None` for a skewed, perspective or
    /// degenerate matrix, or a negative bias.
    pub fn orthographic(clip_from_world: Mat4, bias: ShadowBias) -> Option<Self> {
        let [r0, r1, r2, r3] = [0, 1, 2, 3].map(|i| clip_from_world.row(i));
        if r3 != Vec4::W || !at_least(bias.constant, 0.0) || !at_least(bias.slope, 0.0) || bias.texels == 0 {
            return None;
        }
        let z_axis = r2.truncate();
        let key_per_unit = z_axis.length();
        if !above(key_per_unit, 0.0) || !key_per_unit.is_finite() {
            return None;
        }
        let (x, y) = (r0.truncate(), r1.truncate());
        if !orthogonal(x, y) || !orthogonal(x, z_axis) || !orthogonal(y, z_axis) {
            return None;
        }
        let across = [x.length(), y.length()];
        let view = Self {
            clip_from_world,
            eye: None,
            basis: [x / x.length(), y / y.length(), z_axis / key_per_unit],
            tan_to_ndc: [(0.0, 0.0); 2],
            key_per_unit,
            across,
            depth: (1.0, 0.0),
            bias: Some(bias),
            columns: GRID_COLUMNS,
            rows: grid_rows(GRID_COLUMNS, across),
        };
        view.finite().then_some(view)
    }

    fn finite(&self) -> bool {
        self.clip_from_world.is_finite()
            && self.across.iter().all(|a| a.is_finite() && *a > 0.0)
            && self.depth.0.is_finite()
            && self.depth.1.is_finite()
    }

    /// The same view over a grid whose tiles are about [`TILES_PER_RADIUS`]
    /// across the median radius of the spheres `sample` gives (centre,
    /// radius), between [`MIN_COLUMNS`] and [`GRID_COLUMNS`] columns: finer
    /// tiles would cost more per sphere and hide little more, coarser ones
    /// would leave the crowd's spheres too small to cover a tile.
    pub fn fitted(mut self, sample: impl Iterator<Item = Vec4>) -> Self {
        let mut radii: Vec<f32> = sample
            .filter_map(|b| {
                let clip = self.clip_from_world * b.truncate().extend(1.0);
                let scale = if self.eye.is_some() { clip.w } else { 1.0 };
                let r = b.w * self.across[0] / scale;
                (r.is_finite() && r > 0.0).then_some(r)
            })
            .collect();
        if radii.is_empty() {
            return self;
        }
        let middle = radii.len() / 2;
        let median = *radii.select_nth_unstable_by(middle, f32::total_cmp).1;
        // An NDC radius r is r · columns / 2 tiles.
        let columns = (2.0 * TILES_PER_RADIUS / median).round();
        self.columns = if columns.is_finite() {
            (columns as u32).clamp(MIN_COLUMNS, GRID_COLUMNS)
        } else {
            GRID_COLUMNS
        };
        self.rows = grid_rows(self.columns, self.across);
        self
    }

    /// The grid's size: columns, rows.
    pub fn grid(&self) -> (u32, u32) {
        (self.columns, self.rows)
    }

    /// The view as `cull.wgsl` reads it: its grid's tiles from `first_tile`
    /// of the tiles buffer, its exact spheres the instances of the `runs`
    /// (first, count), its block sums (the compaction's) from `first_block`.
    pub fn gpu(&self, first_tile: u32, first_block: u32, runs: [(u32, u32); 2]) -> GpuCullView {
        let bias = self.bias.unwrap_or(ShadowBias {
            constant: 0.0,
            slope: 0.0,
            texels: 0,
        });
        let [right, up, forward] = self.basis.map(|v| v.extend(0.0));
        let [(sx, ox), (sy, oy)] = self.tan_to_ndc;
        GpuCullView {
            clip_from_world: self.clip_from_world,
            eye: self.eye.map_or(Vec4::ZERO, |e| e.extend(1.0)),
            right,
            up,
            forward,
            tan_to_ndc: Vec4::new(sx, ox, sy, oy),
            across_x: self.across[0],
            across_y: self.across[1],
            key_per_unit: self.key_per_unit,
            depth_a: self.depth.0,
            depth_b: self.depth.1,
            bias_constant: bias.constant,
            bias_slope: bias.slope,
            bias_texels: bias.texels,
            columns: self.columns,
            rows: self.rows,
            first_tile,
            count: runs[0].1 + runs[1].1,
            first0: runs[0].0,
            count0: runs[0].1,
            first1: runs[1].0,
            count1: runs[1].1,
            first_block,
            _pad: [0; 3],
        }
    }

    /// NDC depth at `key`.
    fn depth_at(&self, key: f32) -> f32 {
        if self.eye.is_some() {
            self.depth.0 + self.depth.1 / key
        } else {
            key
        }
    }

    /// How far apart two keys near `key` must be for the depth buffer to
    /// hold them apart: several steps of a 24-bit depth, at least a
    /// hundred-thousandth of the key, plus `radius`'s rounding.
    fn margin(&self, key: f32, radius: f32) -> f32 {
        // d(depth)/d(key): −b / key² in perspective, 1 orthographic.
        let slope = if self.eye.is_some() {
            (self.depth.1 / (key * key)).abs()
        } else {
            1.0
        };
        let step = 8.0 / 16_777_216.0 / slope.max(1e-30);
        step.max(1e-5 * key.abs()) + 1e-6 + 1e-3 * radius * self.key_per_unit
    }

    /// What the grid needs of the sphere (`centre`, `radius`): the tiles its
    /// silhouette may touch and its threshold key, and the tiles it surely
    /// covers with their key. `None` when it is not to be culled (behind the
    /// eye, outside the grid, before the near plane, not finite).
    pub fn footprint(&self, centre: Vec3, radius: f32) -> Option<Footprint> {
        if !above(radius, 0.0) || !centre.is_finite() || !radius.is_finite() {
            return None;
        }
        let clip = self.clip_from_world * centre.extend(1.0);
        let key = if self.eye.is_some() { clip.w } else { clip.z };
        let reach = radius * self.key_per_unit;
        let near = key - reach;
        let scale = if self.eye.is_some() { clip.w } else { 1.0 };
        if !above(near, 0.0) || !above(scale, 0.0) || !at_least(self.depth_at(near), 1e-6) {
            return None;
        }
        let centre_ndc = glam::Vec2::new(clip.x, clip.y) / scale;
        let touched = match self.eye {
            // The bounding quad's rectangle: a perspective silhouette is an
            // ellipse stretched away from the centre of the view.
            Some(eye) => {
                let (lo, hi) = self.perspective_bounds(eye, centre, radius)?;
                let (a, b) = (self.tile_at(lo), self.tile_at(hi));
                TileShape::rectangle((a + b) * 0.5, (b - a) * 0.5 + 1e-3)
            }
            // Along the axis, the silhouette is the disk of radius r.
            None => TileShape::rectangle(self.tile_at(centre_ndc), self.tiles_across(radius * 1.001, 1.0) + 1e-3),
        };
        if !touched.meets(self.columns, self.rows) {
            return None;
        }
        let threshold = near - self.margin(near, radius);
        let covered = self.covered(centre_ndc, key, scale, radius);
        Some(Footprint {
            touched,
            threshold: ordered(threshold),
            covered,
        })
    }

    /// The NDC rectangle that holds the sphere's perspective silhouette:
    /// per axis, the two planes through the eye and the other screen axis
    /// that touch the sphere (the tangent of each against the forward axis,
    /// `(x L ± r z) / (z L ∓ x r)` with `L = √(x² + z² − r²)` in view
    /// coordinates), the radius widened a thousandth. `None` when the eye is
    /// inside the sphere or a tangent plane is not in front of it.
    fn perspective_bounds(&self, eye: Vec3, centre: Vec3, radius: f32) -> Option<(glam::Vec2, glam::Vec2)> {
        let d = centre - eye;
        let [right, up, forward] = self.basis;
        let z = d.dot(forward);
        let r = radius * 1.001;
        let mut lo = [0.0; 2];
        let mut hi = [0.0; 2];
        for (axis, x) in [d.dot(right), d.dot(up)].into_iter().enumerate() {
            let l2 = x * x + z * z - r * r;
            if !above(l2, 0.0) {
                return None;
            }
            let l = l2.sqrt();
            let (top, bottom) = (z * l - x * r, z * l + x * r);
            if !above(top, 0.0) || !above(bottom, 0.0) {
                return None;
            }
            let (scale, offset) = self.tan_to_ndc[axis];
            hi[axis] = scale * (x * l + r * z) / top + offset;
            lo[axis] = scale * (x * l - r * z) / bottom + offset;
        }
        let (lo, hi) = (glam::Vec2::from(lo), glam::Vec2::from(hi));
        (lo.is_finite() && hi.is_finite()).then_some((lo, hi))
    }

    /// Tile coordinates (x, y) of an NDC point, continuous.
    fn tile_at(&self, ndc: glam::Vec2) -> glam::Vec2 {
        (ndc + 1.0) * 0.5 * glam::Vec2::new(self.columns as f32, self.rows as f32)
    }

    /// Tiles across (x, y) of `length` world units across the axis at `scale`
    /// (the clip w; 1 orthographic).
    fn tiles_across(&self, length: f32, scale: f32) -> glam::Vec2 {
        glam::Vec2::new(self.across[0], self.across[1])
            * (length / scale)
            * 0.5
            * glam::Vec2::new(self.columns as f32, self.rows as f32)
    }

    /// The tiles inside the sphere's disk through its centre across the axis
    /// (radius [`LIT_DISK`] × r; [`SHADOW_DISK`] × r in a shadow map, with
    /// the key of the sphere's front over that disk plus the most bias the
    /// pipeline adds there), and the key no sample's written depth there
    /// exceeds; `None` when the disk's depth is past the far plane.
    fn covered(&self, centre_ndc: glam::Vec2, key: f32, scale: f32, radius: f32) -> Option<(TileShape, u32)> {
        let (disk, key) = match self.bias {
            None => (LIT_DISK * radius, key),
            Some(bias) => {
                // World size of a texel, and where the slope is read: the
                // derivatives span a texel's neighbour. The disk stays two
                // texels inside the rim, where the slope is finite.
                let texel = 2.0 / (bias.texels as f32 * self.across[0].min(self.across[1]));
                let rho = (SHADOW_DISK * radius).min(0.98 * radius - 2.0 * texel);
                let reach = rho + 2.0 * texel;
                if !above(rho, 0.0) {
                    return None;
                }
                let front = (radius * radius - rho * rho).sqrt();
                // Depth per texel at `reach` on the sphere, in key units.
                let slope = reach / (radius * radius - reach * reach).sqrt() * texel * self.key_per_unit;
                let bias_key = bias.constant / 8_388_608.0 + bias.slope * slope;
                (rho, key - front * self.key_per_unit + bias_key)
            }
        };
        if !at_most(self.depth_at(key), 1.0 - 1e-6) || !key.is_finite() {
            return None;
        }
        let shape = TileShape::ellipse(self.tile_at(centre_ndc), self.tiles_across(disk, scale) - 1e-3);
        Some((shape, ordered(key)))
    }
}

/// A region of the grid, in continuous tile coordinates (tile (x, y) spans
/// x..x + 1, y..y + 1): an axis-aligned ellipse, or a rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileShape {
    centre: glam::Vec2,
    radii: glam::Vec2,
    rectangle: bool,
}

impl TileShape {
    /// The ellipse of `centre` and semi-axes `radii`.
    pub fn ellipse(centre: glam::Vec2, radii: glam::Vec2) -> Self {
        Self {
            centre,
            radii,
            rectangle: false,
        }
    }

    /// The rectangle of `centre` and half-sizes `radii`.
    pub fn rectangle(centre: glam::Vec2, radii: glam::Vec2) -> Self {
        Self {
            centre,
            radii,
            rectangle: true,
        }
    }

    /// Whether its bounding box overlaps a grid of `columns` × `rows`.
    fn meets(&self, columns: u32, rows: u32) -> bool {
        let (lo, hi) = (self.centre - self.radii, self.centre + self.radii);
        lo.is_finite() && hi.is_finite() && hi.x > 0.0 && hi.y > 0.0 && lo.x < columns as f32 && lo.y < rows as f32
    }

    /// The rows it may reach, clamped to `rows`.
    fn rows(&self, rows: u32) -> std::ops::Range<u32> {
        let lo = floor(self.centre.y - self.radii.y).max(0) as u32;
        let hi = ceil(self.centre.y + self.radii.y).clamp(0, rows as i32) as u32;
        lo..hi.max(lo)
    }

    /// Row `y`'s columns `x0..x1` (clamped to `columns`) whose tiles it
    /// touches, or with `inside` holds wholly.
    fn span(&self, y: u32, inside: bool, columns: u32) -> std::ops::Range<u32> {
        let (top, bottom) = (y as f32 - self.centre.y, y as f32 + 1.0 - self.centre.y);
        let half = if self.rectangle {
            let within = if inside {
                top >= -self.radii.y && bottom <= self.radii.y
            } else {
                bottom > -self.radii.y && top < self.radii.y
            };
            if within { self.radii.x } else { -1.0 }
        } else {
            // The row's point farthest from the centre (inside) or nearest.
            let dy = if inside {
                top.abs().max(bottom.abs())
            } else if top <= 0.0 && bottom >= 0.0 {
                0.0
            } else {
                top.abs().min(bottom.abs())
            };
            let t2 = dy * dy / (self.radii.y * self.radii.y);
            if t2 < 1.0 {
                self.radii.x * (1.0 - t2).sqrt()
            } else {
                -1.0
            }
        };
        if !at_least(half, 0.0) {
            return 0..0;
        }
        let (lo, hi) = (self.centre.x - half, self.centre.x + half);
        let (x0, x1) = if inside {
            (ceil(lo), floor(hi))
        } else {
            (floor(lo), ceil(hi))
        };
        let x0 = x0.max(0) as u32;
        let x1 = x1.clamp(0, columns as i32) as u32;
        x0..x1.max(x0)
    }
}

/// `x.floor()` as an integer, without the library call `f32::floor` is on
/// x86-64's baseline (no SSE4.1): tiles are small numbers. Saturates.
fn floor(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x { i - 1 } else { i }
}

/// `x.ceil()` as an integer, the same way.
fn ceil(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) < x { i + 1 } else { i }
}

/// One sphere as the grid sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Every tile its silhouette may touch.
    pub touched: TileShape,
    /// It is hidden where a tile's key is below this ([`ordered`]).
    pub threshold: u32,
    /// The tiles it surely covers, and their key ([`ordered`]).
    pub covered: Option<(TileShape, u32)>,
}

/// `key` as a u32 whose order is the float's (negative keys below positive).
pub fn ordered(key: f32) -> u32 {
    let bits = key.to_bits();
    if bits & 0x8000_0000 != 0 {
        !bits
    } else {
        bits | 0x8000_0000
    }
}

/// The cross of rectangles a covering disk lowers ([`OcclusionGrid::cover`]):
/// half-sizes of (WIDE, NARROW) and (NARROW, WIDE) of the ellipse's radii.
pub const CROSS_WIDE: f32 = 0.851;
/// See [`CROSS_WIDE`].
pub const CROSS_NARROW: f32 = 0.526;

/// Tiles a side of a block of [`OcclusionGrid`]'s coarse level.
const BLOCK: u32 = 4;

/// The grid of one pass: each tile's nearest covering key, [`ordered`];
/// once built, also each block of `BLOCK` × `BLOCK` tiles' farthest key, so
/// a sphere whose touched rectangle lies under blocks all nearer than its
/// threshold is hidden after a few reads instead of one per tile.
#[derive(Debug, Default, Clone)]
pub struct OcclusionGrid {
    columns: u32,
    rows: u32,
    tiles: Vec<u32>,
    /// Per block, row by row, the greatest key of its tiles; empty until
    /// [`Self::finish`] (and after a reset), when only the tiles are read.
    blocks: Vec<u32>,
}

impl OcclusionGrid {
    /// Empties the grid for `columns` × `rows` tiles: nothing covers anything.
    pub fn reset(&mut self, (columns, rows): (u32, u32)) {
        (self.columns, self.rows) = (columns, rows);
        self.tiles.clear();
        self.tiles.resize((columns * rows) as usize, u32::MAX);
        self.blocks.clear();
    }

    /// Builds the coarse level from the finished tiles: each block's
    /// greatest key (blocks at the grid's edge over the tiles it has).
    pub fn finish(&mut self) {
        let block_columns = self.columns.div_ceil(BLOCK) as usize;
        self.blocks.clear();
        self.blocks
            .resize(block_columns * self.rows.div_ceil(BLOCK) as usize, 0);
        for y in 0..self.rows {
            let blocks = &mut self.blocks[(y / BLOCK) as usize * block_columns..][..block_columns];
            let row = &self.tiles[(y * self.columns) as usize..][..self.columns as usize];
            for (block, tiles) in blocks.iter_mut().zip(row.chunks(BLOCK as usize)) {
                *block = tiles.iter().fold(*block, |m, &t| m.max(t));
            }
        }
    }

    fn row(&self, y: u32) -> &[u32] {
        let start = (y * self.columns) as usize;
        &self.tiles[start..start + self.columns as usize]
    }

    /// Lowers to `key`, where they hold more, the tiles wholly inside
    /// `shape`'s two inscribed rectangles of half-sizes (0.851, 0.526) and
    /// (0.526, 0.851) of its radii (cos and sin of 31.7°, the angle at which
    /// the cross covers most of an ellipse: 79 % of it, against a square's 64 %).
    /// Two loops over whole rows each, no square root per row.
    pub fn cover(&mut self, shape: &TileShape, key: u32) {
        let radii = shape.radii;
        for half in [
            radii * glam::Vec2::new(CROSS_WIDE, CROSS_NARROW),
            radii * glam::Vec2::new(CROSS_NARROW, CROSS_WIDE),
        ] {
            let (lo, hi) = (shape.centre - half, shape.centre + half);
            let x0 = ceil(lo.x).max(0) as usize;
            let x1 = floor(hi.x).clamp(0, self.columns as i32) as usize;
            let y0 = ceil(lo.y).max(0) as u32;
            let y1 = floor(hi.y).clamp(0, self.rows as i32) as u32;
            if x1 <= x0 {
                continue;
            }
            for y in y0..y1 {
                let start = (y * self.columns) as usize;
                for tile in &mut self.tiles[start + x0..start + x1] {
                    *tile = (*tile).min(key);
                }
            }
        }
    }

    /// Lowers each tile to `other`'s where that is nearer (the grids the
    /// same size).
    fn merge(&mut self, other: &OcclusionGrid) {
        for (tile, theirs) in self.tiles.iter_mut().zip(&other.tiles) {
            *tile = (*tile).min(*theirs);
        }
    }

    /// Whether every tile `shape` touches holds a key below `threshold`
    /// (and it touches one).
    pub fn hides(&self, shape: &TileShape, threshold: u32) -> bool {
        let rows = shape.rows(self.rows);
        if shape.rectangle {
            // Every row of a rectangle has the same span.
            let span = rows.clone().next().map_or(0..0, |y| shape.span(y, false, self.columns));
            let (a, b) = (span.start as usize, span.end as usize);
            if span.is_empty() {
                return false;
            }
            // The blocks over the rectangle hold at least its tiles' keys:
            // all below the threshold, so are the tiles.
            if !self.blocks.is_empty() {
                let block_columns = self.columns.div_ceil(BLOCK) as usize;
                let (bx0, bx1) = (a / BLOCK as usize, (b - 1) / BLOCK as usize);
                let (by0, by1) = (rows.start / BLOCK, (rows.end - 1) / BLOCK);
                let under = (by0..=by1).all(|by| {
                    let start = by as usize * block_columns;
                    self.blocks[start + bx0..=start + bx1].iter().all(|&m| m < threshold)
                });
                if under {
                    return true;
                }
            }
            return rows.clone().all(|y| self.row(y)[a..b].iter().all(|&t| t < threshold));
        }
        let mut any = false;
        for y in rows {
            let span = shape.span(y, false, self.columns);
            if span.is_empty() {
                continue;
            }
            if !self.row(y)[span.start as usize..span.end as usize]
                .iter()
                .all(|&t| t < threshold)
            {
                return false;
            }
            any = true;
        }
        any
    }
}

/// What the test of a sphere needs once the grid is built: the tiles its
/// silhouette touches, and its threshold (0 for one never hidden).
#[derive(Debug, Clone, Copy)]
struct Probe {
    touched: TileShape,
    threshold: u32,
}

/// What culling keeps between frames: the pass's instances and the grid.
#[derive(Debug, Default)]
pub struct Culler {
    grid: OcclusionGrid,
    slots: Vec<u32>,
}

impl Culler {
    /// The slots of each of `runs` that `view` may show, each run in its
    /// order; every run's spheres may hide every run's. `bounds(slot)` is a
    /// slot's sphere (centre, radius), `None` for one that is never culled
    /// and hides nothing.
    ///
    /// The grid is built by as many jobs as the engine's pool ([`crate::fork_join`]) has threads,
    /// each into a grid of its own (no atomics, no shared cache lines),
    /// merged after; then the spheres are tested in parallel chunks.
    pub fn cull(
        &mut self,
        view: &CullView,
        runs: &[&[u32]],
        bounds: &(impl Fn(u32) -> Option<Vec4> + Sync),
    ) -> Vec<Vec<u32>> {
        self.slots.clear();
        for run in runs {
            self.slots.extend_from_slice(run);
        }
        let step = (self.slots.len() / 64).max(1);
        let view = &view.fitted(self.slots.iter().step_by(step).filter_map(|&s| bounds(s)));
        let size = view.grid();
        let build = |slots: &[u32]| {
            let mut grid = OcclusionGrid::default();
            grid.reset(size);
            let probes: Vec<Probe> = slots
                .iter()
                .map(
                    |&slot| match bounds(slot).and_then(|b| view.footprint(b.truncate(), b.w)) {
                        Some(f) => {
                            if let Some((shape, key)) = f.covered {
                                grid.cover(&shape, key);
                            }
                            Probe {
                                touched: f.touched,
                                threshold: f.threshold,
                            }
                        }
                        None => Probe {
                            touched: TileShape::rectangle(glam::Vec2::ZERO, glam::Vec2::ZERO),
                            threshold: 0,
                        },
                    },
                )
                .collect();
            (grid, probes)
        };
        let pool = crate::fork_join::global();
        let chunk = self.slots.len().div_ceil(pool.threads()).max(GRID_PART);
        let parts: Vec<(OcclusionGrid, Vec<Probe>)> = if self.slots.len() <= chunk {
            vec![build(&self.slots)]
        } else {
            pool.map(self.slots.chunks(chunk).collect(), build)
        };
        let (grids, probes): (Vec<OcclusionGrid>, Vec<Vec<Probe>>) = parts.into_iter().unzip();
        let mut grids = grids.into_iter();
        let Some(grid) = grids.next() else {
            return runs.iter().map(|_| Vec::new()).collect();
        };
        self.grid = grid;
        for grid in grids {
            self.grid.merge(&grid);
        }
        self.grid.finish();
        // Each part tests its own probes, and gives each run's kept slots of
        // its range; the runs are then those parts' lists end to end.
        let mut bounds_of_runs = Vec::with_capacity(runs.len());
        let mut start = 0;
        for run in runs {
            bounds_of_runs.push(start..start + run.len());
            start += run.len();
        }
        let (grid, slots, runs_at) = (&self.grid, &self.slots, &bounds_of_runs);
        let test = |part: usize, probes: &[Probe]| -> Vec<Vec<u32>> {
            let first = part * chunk;
            runs_at
                .iter()
                .map(|run| {
                    let (a, b) = (run.start.max(first), run.end.min(first + probes.len()));
                    (a..b)
                        .filter(|&i| {
                            let p = &probes[i - first];
                            p.threshold == 0 || !grid.hides(&p.touched, p.threshold)
                        })
                        .map(|i| slots[i])
                        .collect()
                })
                .collect()
        };
        let tested: Vec<Vec<Vec<u32>>> = if probes.len() == 1 {
            vec![test(0, &probes[0])]
        } else {
            pool.map(probes.iter().enumerate().collect(), |(part, probes)| test(part, probes))
        };
        let mut out: Vec<Vec<u32>> = runs.iter().map(|r| Vec::with_capacity(r.len())).collect();
        for part in tested {
            for (run, kept) in out.iter_mut().zip(part) {
                run.extend_from_slice(&kept);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::math::look_at;

    fn camera(eye: Vec3, target: Vec3) -> CullView {
        let clip =
            glam::camera::rh::proj::directx::perspective(0.8, 16.0 / 9.0, 0.1, 100.0) * look_at(eye, target, Vec3::Y);
        CullView::perspective(clip, eye).expect("a plain camera is culled")
    }

    fn light() -> CullView {
        let eye = Vec3::new(0.0, 10.0, 0.0);
        let clip = glam::camera::rh::proj::directx::orthographic(-10.0, 10.0, -10.0, 10.0, 0.1, 30.0)
            * look_at(eye, Vec3::ZERO, Vec3::Z);
        let bias = ShadowBias {
            constant: 2.0,
            slope: 2.0,
            texels: 1024,
        };
        CullView::orthographic(clip, bias).expect("a plain light box is culled")
    }

    /// The slots `view` keeps of `spheres`, one run.
    fn kept(view: &CullView, spheres: &[Vec4]) -> Vec<u32> {
        let slots: Vec<u32> = (0..spheres.len() as u32).collect();
        let bounds = |s: u32| spheres.get(s as usize).copied();
        Culler::default().cull(view, &[&slots], &bounds).remove(0)
    }

    #[test]
    fn a_sphere_right_behind_a_bigger_one_is_culled_and_the_front_one_kept() {
        let view = camera(Vec3::new(0.0, 0.0, 10.0), Vec3::ZERO);
        let spheres = [Vec4::new(0.0, 0.0, 0.0, 0.3), Vec4::new(0.0, 0.0, 4.0, 1.5)];
        assert_eq!(kept(&view, &spheres), [1]);
        // From above (the light), the small one sits beside the big one's
        // footprint, not under it: both kept.
        assert_eq!(kept(&light(), &spheres), [0, 1]);
        // Under it along the light's axis, it is culled there too.
        let stacked = [Vec4::new(0.0, 0.0, 0.0, 0.3), Vec4::new(0.0, 4.0, 0.0, 1.5)];
        assert_eq!(kept(&light(), &stacked), [1]);
    }

    #[test]
    fn a_sphere_peeking_past_an_edge_or_in_front_is_kept() {
        let view = camera(Vec3::new(0.0, 0.0, 10.0), Vec3::ZERO);
        // Off to the side enough for its edge to show past the big one.
        let peeking = [Vec4::new(1.9, 0.0, 0.0, 1.0), Vec4::new(0.0, 0.0, 4.0, 1.5)];
        assert_eq!(kept(&view, &peeking), [0, 1]);
        // Past the big one's silhouette along its diagonal, where a square
        // drawn around a disk any wider than the sphere's would reach.
        let diagonal = [Vec4::new(2.0, 2.0, 0.0, 0.1), Vec4::new(0.0, 0.0, 4.0, 1.5)];
        assert_eq!(kept(&view, &diagonal), [0, 1]);
        // Inside the silhouette on the same diagonal, it is culled.
        let within = [Vec4::new(0.8, 0.8, 0.0, 0.1), Vec4::new(0.0, 0.0, 4.0, 1.5)];
        assert_eq!(kept(&view, &within), [1]);
        // Two equal spheres side by side, neither behind the other.
        let beside = [Vec4::new(-1.0, 0.0, 0.0, 0.9), Vec4::new(1.0, 0.0, 0.0, 0.9)];
        assert_eq!(kept(&view, &beside), [0, 1]);
        // Inside the front sphere, nearer than its disk through the centre:
        // hidden in truth, but nothing proves it, so it is kept.
        let inside = [Vec4::new(0.0, 0.0, 4.3, 0.2), Vec4::new(0.0, 0.0, 4.0, 1.5)];
        assert_eq!(kept(&view, &inside), [0, 1]);
    }

    #[test]
    fn what_cannot_be_projected_is_kept_and_hides_nothing() {
        let view = camera(Vec3::new(0.0, 0.0, 10.0), Vec3::ZERO);
        let spheres = [
            Vec4::new(0.0, 0.0, 0.0, 0.3),
            Vec4::new(0.0, 0.0, 4.0, f32::NAN),
            Vec4::new(0.0, 0.0, 9.95, 0.2),
            Vec4::new(0.0, 0.0, 20.0, 1.0),
        ];
        // NaN, one crossing the near plane and one behind the eye: none
        // hides the small one, none is culled.
        assert_eq!(kept(&view, &spheres), [0, 1, 2, 3]);
        // A skewed matrix or a negative bias turns culling off for the pass.
        let skew = Mat4::from_cols(Vec4::X, Vec4::new(0.5, 1.0, 0.0, 0.0), Vec4::Z, Vec4::W);
        let clip = glam::camera::rh::proj::directx::perspective(0.8, 1.0, 0.1, 100.0) * skew;
        assert!(CullView::perspective(clip, Vec3::ZERO).is_none());
        let bias = ShadowBias {
            constant: -1.0,
            slope: 0.0,
            texels: 64,
        };
        assert!(CullView::orthographic(Mat4::IDENTITY, bias).is_none());
    }

    /// Entry distance of the ray (`origin`, unit `dir`) into the sphere, in
    /// f64, from the quadratic: the oracle the culling is checked against.
    fn entry(origin: Vec3, dir: Vec3, sphere: Vec4) -> Option<f64> {
        let (o, d) = (origin.as_dvec3(), dir.as_dvec3());
        let oc = o - sphere.truncate().as_dvec3();
        let b = oc.dot(d);
        let c = oc.length_squared() - f64::from(sphere.w).powi(2);
        let disc = b * b - c;
        (disc >= 0.0).then(|| -b - disc.sqrt()).filter(|t| *t > 0.0)
    }

    /// A crowd of `n` spheres in a 10 × 4 × 10 box, radius 0.2–0.7.
    fn crowd(n: u32) -> Vec<Vec4> {
        let mut state = 0x9e37_79b9_u32;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state as f32 / u32::MAX as f32
        };
        (0..n)
            .map(|_| {
                Vec4::new(
                    10.0 * next() - 5.0,
                    4.0 * next() - 2.0,
                    10.0 * next() - 5.0,
                    0.2 + 0.5 * next(),
                )
            })
            .collect()
    }

    /// Every ray through a culled sphere (a grid over its disk across the
    /// ray's axis, to just inside its rim) meets a kept sphere first.
    fn assert_hidden_by_kept(spheres: &[Vec4], kept: &[u32], ray: impl Fn(Vec3) -> (Vec3, Vec3)) -> usize {
        let kept_spheres: Vec<Vec4> = kept.iter().map(|&s| spheres[s as usize]).collect();
        let mut culled = 0;
        for (slot, s) in spheres.iter().enumerate() {
            if kept.contains(&(slot as u32)) {
                continue;
            }
            culled += 1;
            let (_, axis) = ray(s.truncate());
            let u = axis.any_orthonormal_vector();
            let v = axis.cross(u);
            for i in -6..=6 {
                for j in -6..=6 {
                    let (a, b) = (i as f32 / 6.0, j as f32 / 6.0);
                    let len = (a * a + b * b).sqrt();
                    let scale = if len > 1.0 { 0.999 / len } else { 0.999 };
                    let through = s.truncate() + (u * a + v * b) * scale * s.w;
                    let (origin, dir) = ray(through);
                    let t = entry(origin, dir, *s).expect("the ray goes through the sphere");
                    let nearest = kept_spheres
                        .iter()
                        .filter_map(|k| entry(origin, dir, *k))
                        .fold(f64::INFINITY, f64::min);
                    assert!(
                        nearest < t,
                        "culled sphere {slot} {s} shows along {dir} through {through}"
                    );
                }
            }
        }
        culled
    }

    #[test]
    fn every_culled_sphere_of_a_crowd_is_hidden_by_kept_ones_along_every_ray() {
        let spheres = crowd(3000);
        let eye = Vec3::new(0.0, 3.0, 14.0);
        let view = camera(eye, Vec3::ZERO);
        let kept_lit = kept(&view, &spheres);
        let culled = assert_hidden_by_kept(&spheres, &kept_lit, |p| (eye, (p - eye).normalize()));
        assert!(culled > 1000, "only {culled} of 3000 culled from the camera");
        let down = Vec3::new(0.0, -1.0, 0.0);
        let kept_shadow = kept(&light(), &spheres);
        let culled = assert_hidden_by_kept(&spheres, &kept_shadow, |p| (p - down * 20.0, down));
        assert!(culled > 300, "only {culled} of 3000 culled from the light");
    }

    #[test]
    fn the_blocks_answer_only_what_the_tiles_would() {
        // 10 × 9 tiles of key 10: blocks of 4 × 4, the last column and row of
        // blocks partial.
        let mut grid = OcclusionGrid::default();
        grid.reset((10, 9));
        let v = glam::Vec2::new;
        let all = TileShape::rectangle(v(5.0, 4.5), v(5.0, 4.5));
        grid.cover(&TileShape::ellipse(v(5.0, 4.5), v(100.0, 100.0)), 10);
        let rect = |x0: f32, y0: f32, x1: f32, y1: f32| {
            TileShape::rectangle(v(x0 + x1, y0 + y1) * 0.5, v(x1 - x0, y1 - y0) * 0.5 - 1e-3)
        };
        // One far tile (column 3, row 0) in the first block, outside a
        // rectangle of columns 0–2, rows 0–2.
        grid.tiles[3] = 1000;
        grid.finish();
        assert_eq!(grid.blocks.len(), 3 * 3);
        assert_eq!(grid.blocks[0], 1000, "the first block holds its far tile");
        assert_eq!(grid.blocks[1], 10);
        // The block over the rectangle is too far, the tiles are not: hidden.
        assert!(grid.hides(&rect(0.0, 0.0, 3.0, 3.0), 100));
        // With the far tile inside it, not.
        assert!(!grid.hides(&rect(0.0, 0.0, 4.0, 3.0), 100));
        // Blocks all near (columns 4–9, rows 4–8, the partial ones included): hidden.
        assert!(grid.hides(&rect(4.0, 4.0, 10.0, 9.0), 100));
        // The whole grid: the far tile shows through.
        assert!(!grid.hides(&all, 100));
        // Unfinished (after a reset), the tiles alone answer the same.
        let tiles = grid.tiles.clone();
        grid.reset((10, 9));
        grid.tiles = tiles;
        assert!(grid.blocks.is_empty());
        assert!(grid.hides(&rect(0.0, 0.0, 3.0, 3.0), 100));
        assert!(!grid.hides(&rect(0.0, 0.0, 4.0, 3.0), 100));
    }

    #[test]
    fn tiles_and_grid_agree_on_who_hides_whom() {
        let mut grid = OcclusionGrid::default();
        grid.reset((8, 6));
        let v = glam::Vec2::new;
        // A circle of radius 2.6 about (3, 3) holds columns 1–4 of rows 2
        // and 3, and columns 2–3 of rows 1 and 4.
        let circle = TileShape::ellipse(v(3.0, 3.0), v(2.6, 2.6));
        grid.cover(&circle, ordered(2.0));
        let rect = |x0: f32, y0: f32, x1: f32, y1: f32| {
            TileShape::rectangle(v(x0 + x1, y0 + y1) * 0.5, v(x1 - x0, y1 - y0) * 0.5)
        };
        assert!(
            grid.hides(&rect(2.0, 1.0, 4.0, 5.0), ordered(2.5)),
            "the middle columns"
        );
        assert!(grid.hides(&rect(1.0, 2.0, 5.0, 4.0), ordered(2.5)), "the middle rows");
        assert!(
            !grid.hides(&rect(1.0, 1.0, 2.0, 2.0), ordered(2.5)),
            "a corner tile is not wholly inside"
        );
        assert!(
            !grid.hides(&rect(2.0, 2.0, 4.0, 4.0), ordered(2.0)),
            "equal keys do not hide"
        );
        // A touched circle reaches the tiles its edge crosses: radius 0.9
        // about (3, 3) touches the four tiles around it only.
        assert!(grid.hides(&TileShape::ellipse(v(3.0, 3.0), v(0.9, 0.9)), ordered(2.5)));
        assert!(
            !grid.hides(&TileShape::ellipse(v(3.0, 3.0), v(2.1, 0.9)), ordered(2.5)),
            "reaches column 0"
        );
        // Nearer cover wins; shapes past the grid's edge are clamped, and one
        // wholly outside touches nothing, so hides nothing.
        grid.cover(&TileShape::ellipse(v(7.0, 5.0), v(3.0, 3.0)), ordered(-1.0));
        assert!(grid.hides(&rect(6.0, 4.0, 9.0, 7.0), ordered(-0.5)));
        assert!(!grid.hides(&rect(9.0, 1.0, 10.0, 2.0), u32::MAX));
        // A reset forgets everything.
        grid.reset((2, 2));
        assert!(!grid.hides(&rect(0.0, 0.0, 1.0, 1.0), u32::MAX));
        assert!(ordered(-3.0) < ordered(-2.0) && ordered(-0.0) <= ordered(0.0) && ordered(1.0) < ordered(1.5));
    }
}
