//! The order of a batch's instances: as the draw list lists them, or nearest
//! first ([`DrawOrder::FrontToBack`]). Under the depth test a fragment behind
//! one already drawn is rejected, before it is shaded where the pipeline
//! allows it (the exact spheres through their conservative depth), so
//! drawing the nearest first shades an overlapped pixel about once instead
//! of once per object that improves on it. The order changes no pixel —
//! each keeps its nearest surface either way — so it is a hint that may lag
//! the motion: [`super::batches`] redoes it when a batch is rebuilt or when
//! its pass's view direction has turned past [`REORDER_COS`].
//!
//! The key of an object is its nearest depth along the pass's view direction
//! ([`view_direction`]); [`order_by_key`] buckets the keys by a counting
//! sort, linear in the instances: no comparison sort.

use bevy_ecs::prelude::*;
use glam::{Mat4, Vec3};

/// How the instances of each batch are ordered. Nearest first by default:
/// on the H100 and H200 it took the crowded cloud of 10 000 exact spheres
/// from 16.3 to 9.5 ms of GPU a frame and changed nothing below 1 000
/// spheres (docs/performance.md, "Front to back").
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DrawOrder {
    /// In the draw list's order (the objects' storage order).
    AsListed,
    /// Nearest first along each pass's view direction: the camera's for the
    /// lit pass, each light's for its shadow layer.
    #[default]
    FrontToBack,
}

/// Buckets of the counting sort: a batch's depth range in 4 096 steps.
pub const BUCKETS: usize = 4096;

/// A batch is ordered again when its pass's view direction has turned by
/// more than about 5° (the cosine of the angle) since it was last ordered.
pub const REORDER_COS: f32 = 0.996_2;

/// The world-space unit direction along which `clip_from_world`'s depth
/// grows: a perspective projection's w row (the view depth), an
/// orthographic one's z row (its w row has no direction). Zero for a
/// degenerate matrix.
pub fn view_direction(clip_from_world: &Mat4) -> Vec3 {
    let w = clip_from_world.row(3).truncate();
    let row = if w == Vec3::ZERO {
        clip_from_world.row(2).truncate()
    } else {
        w
    };
    row.normalize_or_zero()
}

/// Memory the ordering keeps from frame to frame.
#[derive(Debug, Default)]
pub struct OrderScratch {
    keys: Vec<f32>,
    buckets: Vec<u16>,
    starts: Vec<u32>,
    out: Vec<u32>,
}

/// Reorders `slots` by `key(slot)`, smallest first, bucketed into
/// [`BUCKETS`] steps of the keys' range; within a bucket the slots keep
/// their order, and slots of non-finite key go last. Nothing moves when
/// fewer than two keys are finite or all are equal.
pub fn order_by_key(slots: &mut [u32], key: impl Fn(u32) -> f32, scratch: &mut OrderScratch) {
    let OrderScratch {
        keys,
        buckets,
        starts,
        out,
    } = scratch;
    keys.clear();
    keys.extend(slots.iter().map(|&s| key(s)));
    let (lo, hi) = keys
        .iter()
        .filter(|k| k.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &k| {
            (lo.min(k), hi.max(k))
        });
    // No finite key leaves lo = +∞ > hi = −∞.
    if lo >= hi {
        return;
    }
    // The last bucket holds the non-finite keys.
    let scale = (BUCKETS - 1) as f32 / (hi - lo);
    buckets.clear();
    buckets.extend(keys.iter().map(|&k| {
        if k.is_finite() {
            (((k - lo) * scale) as usize).min(BUCKETS - 1) as u16
        } else {
            BUCKETS as u16
        }
    }));
    starts.clear();
    starts.resize(BUCKETS + 2, 0);
    for &b in buckets.iter() {
        starts[usize::from(b) + 1] += 1;
    }
    for i in 1..starts.len() {
        starts[i] += starts[i - 1];
    }
    out.clear();
    out.resize(slots.len(), 0);
    for (&slot, &b) in slots.iter().zip(buckets.iter()) {
        let at = &mut starts[usize::from(b)];
        out[*at as usize] = slot;
        *at += 1;
    }
    slots.copy_from_slice(out);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_come_out_nearest_first_equal_buckets_in_their_order_and_non_finite_last() {
        // Keys by slot: slot 4 and 2 share the smallest bucket, 7 has NaN.
        let key = |s: u32| match s {
            4 => 1.0,
            2 => 1.0,
            9 => 5.0,
            3 => 3.0,
            7 => f32::NAN,
            _ => 2.0,
        };
        let mut slots = [9, 7, 4, 3, 0, 2];
        order_by_key(&mut slots, key, &mut OrderScratch::default());
        assert_eq!(slots, [4, 2, 0, 3, 9, 7]);
    }

    #[test]
    fn equal_or_missing_keys_leave_the_order_alone() {
        let mut scratch = OrderScratch::default();
        let mut slots = [5, 1, 3];
        order_by_key(&mut slots, |_| 2.5, &mut scratch);
        assert_eq!(slots, [5, 1, 3]);
        order_by_key(&mut slots, |s| if s == 1 { 0.0 } else { f32::NAN }, &mut scratch);
        assert_eq!(slots, [5, 1, 3]);
        order_by_key(&mut [], |_| 0.0, &mut scratch);
    }

    #[test]
    fn a_perspective_view_deepens_along_its_forward_axis_and_an_orthographic_one_along_its_own() {
        let eye = Vec3::new(1.0, 2.0, 3.0);
        let forward = Vec3::new(0.3, -0.2, -1.0).normalize();
        let view = crate::core::math::look_at(eye, eye + forward, Vec3::Y);
        let perspective = glam::camera::rh::proj::directx::perspective(0.8, 1.5, 0.1, 100.0) * view;
        assert!(view_direction(&perspective).dot(forward) > 0.999_99);
        let ortho = glam::camera::rh::proj::directx::orthographic(-5.0, 5.0, -5.0, 5.0, 0.1, 50.0) * view;
        assert!(view_direction(&ortho).dot(forward) > 0.999_99);
        assert_eq!(view_direction(&Mat4::ZERO), Vec3::ZERO);
    }
}
