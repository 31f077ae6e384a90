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
//! ([`view_direction`]); [`order_runs`] buckets the keys by a counting
//! sort, linear in the instances: no comparison sort. The batches of every
//! pass are ordered together, each large one in parts, on the engine's
//! pool, with the order one part gives.

use bevy_ecs::prelude::*;
use glam::{Mat4, Vec3};

use super::parallel;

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

/// Fewest slots a part of an ordering takes: a batch of at least two
/// parts is ordered in parts on the engine's pool.
pub const PART: usize = 8192;

/// One batch to order: its slots, and the key of every slot, by slot
/// (`keys[s]`; a slot past the end has no key, as a NaN one).
#[derive(Debug)]
pub struct Run<'a> {
    /// The batch's slots, reordered in place.
    pub slots: &'a mut [u32],
    /// Each slot's key: its nearest depth along the pass's view direction.
    pub keys: &'a [f32],
}

/// Memory the ordering keeps from frame to frame.
#[derive(Debug, Default)]
pub struct OrderScratch {
    parts: Vec<PartScratch>,
    totals: Vec<u32>,
}

/// One part's memory: its slots' keys and buckets, its slots ordered by
/// bucket, and where each bucket of them ends.
#[derive(Debug, Default)]
struct PartScratch {
    keys: Vec<f32>,
    buckets: Vec<u16>,
    ends: Vec<u32>,
    sorted: Vec<u32>,
}

impl PartScratch {
    /// Where bucket `b` lies in `sorted`.
    fn bucket(&self, b: usize) -> std::ops::Range<usize> {
        let start = if b == 0 { 0 } else { self.ends[b - 1] as usize };
        start..self.ends[b] as usize
    }
}

/// Reorders each run's slots by key, smallest first, bucketed into
/// [`BUCKETS`] steps of the run's range of keys; within a bucket the slots
/// keep their order, and slots of non-finite key go last. Nothing moves in
/// a run with fewer than two finite keys or all of them equal. Every run
/// is cut into parts of at least [`PART`] slots (at most one a thread of
/// the engine's pool), and the parts of all runs go to the pool together.
pub fn order_runs(runs: Vec<Run<'_>>, scratch: &mut OrderScratch) {
    let threads = crate::fork_join::global().threads();
    order_runs_in_parts(runs, scratch, |n| (n / PART).clamp(1, threads));
}

/// [`order_runs`], a run of `n` slots cut into `parts(n)` parts of about
/// equal length, in three rounds of tasks over the parts of every run:
/// 1. each part finds its slots' keys and their range;
/// 2. each part buckets its keys by its run's range, counts each bucket
///    and orders its own slots by bucket (a counting sort in memory of
///    its own);
/// 3. each run's buckets, as many slots in each task as in a part, are
///    filled with every part's slots of that bucket in the parts' order,
///    each task into its own stretch of the run.
///
/// So every bucket holds part 0's slots first, then part 1's, each part's
/// in its order: the order that one part gives.
pub fn order_runs_in_parts(mut runs: Vec<Run<'_>>, scratch: &mut OrderScratch, parts: impl Fn(usize) -> usize) {
    let OrderScratch { parts: memory, totals } = scratch;
    // The parts: each run's range of them, and each part's run and slots.
    let mut layout: Vec<(usize, std::ops::Range<usize>)> = Vec::new();
    let mut of_run = Vec::with_capacity(runs.len());
    for (r, run) in runs.iter().enumerate() {
        let n = run.slots.len();
        let first = layout.len();
        if n >= 2 {
            let size = n.div_ceil(parts(n).clamp(1, n));
            layout.extend((0..n).step_by(size).map(|s| (r, s..(s + size).min(n))));
        }
        of_run.push(first..layout.len());
    }
    memory.resize_with(layout.len(), PartScratch::default);
    let memory = &mut memory[..layout.len()];
    // 1: keys, and their range.
    let jobs = layout.iter().zip(memory.iter_mut()).map(|((r, range), part)| {
        let run = &runs[*r];
        (&run.slots[range.clone()], run.keys, part)
    });
    let ranges = parallel::map_passes(jobs, |(slots, keys, part)| {
        let mut range = (f32::INFINITY, f32::NEG_INFINITY);
        part.keys.clear();
        part.keys.extend(slots.iter().map(|&s| {
            let k = keys.get(s as usize).copied().unwrap_or(f32::NAN);
            if k.is_finite() {
                range = (range.0.min(k), range.1.max(k));
            }
            k
        }));
        range
    });
    let mut spans = vec![(f32::INFINITY, f32::NEG_INFINITY); runs.len()];
    for ((r, _), (lo, hi)) in layout.iter().zip(ranges) {
        spans[*r] = (spans[*r].0.min(lo), spans[*r].1.max(hi));
    }
    // No finite key leaves lo = +∞ > hi = −∞: such a run, or one of equal
    // keys, stays as it is.
    let moves = |r: usize| spans[r].0 < spans[r].1;
    // 2: each part's buckets, counted and ordered in its own memory.
    let jobs = layout
        .iter()
        .zip(memory.iter_mut())
        .filter(|((r, _), _)| moves(*r))
        .map(|((r, range), part)| (&runs[*r].slots[range.clone()], spans[*r], part));
    parallel::map_passes(jobs, |(slots, (lo, hi), part)| {
        // The last bucket holds the non-finite keys.
        let scale = (BUCKETS - 1) as f32 / (hi - lo);
        let PartScratch {
            keys,
            buckets,
            ends,
            sorted,
        } = part;
        buckets.clear();
        buckets.extend(keys.iter().map(|&k| {
            if k.is_finite() {
                (((k - lo) * scale) as usize).min(BUCKETS - 1) as u16
            } else {
                BUCKETS as u16
            }
        }));
        // Counts, shifted by one, then summed: each bucket's start; each
        // slot placed then moves its bucket's start on, to its end.
        ends.clear();
        ends.resize(BUCKETS + 2, 0);
        for &b in buckets.iter() {
            ends[usize::from(b) + 1] += 1;
        }
        for i in 1..ends.len() {
            ends[i] += ends[i - 1];
        }
        sorted.clear();
        sorted.resize(slots.len(), 0);
        for (&slot, &b) in slots.iter().zip(buckets.iter()) {
            let at = &mut ends[usize::from(b)];
            sorted[*at as usize] = slot;
            *at += 1;
        }
    });
    // 3: each moving run cut into stretches of whole buckets, as many as
    // it has parts, each filled from every part.
    let mut jobs = Vec::new();
    for (r, run) in runs.iter_mut().enumerate() {
        if !moves(r) {
            continue;
        }
        let parts = &memory[of_run[r].clone()];
        totals.clear();
        totals.resize(BUCKETS + 1, 0);
        for part in parts {
            for (b, total) in totals.iter_mut().enumerate() {
                *total += part.bucket(b).len() as u32;
            }
        }
        let n = run.slots.len();
        let mut rest = &mut *run.slots;
        let (mut first, mut filled) = (0, 0);
        for k in 1..=parts.len() {
            // Whole buckets up to about k / parts of the run.
            let target = n * k / parts.len();
            let mut end = first;
            let mut count = 0;
            while end <= BUCKETS && (filled + count < target || k == parts.len()) {
                count += totals[end] as usize;
                end += 1;
            }
            let (stretch, after) = std::mem::take(&mut rest).split_at_mut(count);
            rest = after;
            jobs.push((stretch, first..end, parts));
            first = end;
            filled += count;
        }
    }
    parallel::map_passes(jobs, |(stretch, buckets, parts)| {
        let mut at = 0;
        for b in buckets {
            for part in parts {
                let from = &part.sorted[part.bucket(b)];
                stretch[at..at + from.len()].copy_from_slice(from);
                at += from.len();
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `slots` ordered as one run in `parts` parts, each slot's key `key(slot)`.
    fn ordered(slots: &[u32], key: impl Fn(u32) -> f32, parts: usize, scratch: &mut OrderScratch) -> Vec<u32> {
        let keys: Vec<f32> = (0..=slots.iter().copied().max().unwrap_or(0)).map(key).collect();
        let mut out = slots.to_vec();
        order_runs_in_parts(
            vec![Run {
                slots: &mut out,
                keys: &keys,
            }],
            scratch,
            |_| parts,
        );
        out
    }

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
        let got = ordered(&[9, 7, 4, 3, 0, 2], key, 1, &mut OrderScratch::default());
        assert_eq!(got, [4, 2, 0, 3, 9, 7]);
    }

    #[test]
    fn equal_or_missing_keys_leave_the_order_alone() {
        let mut scratch = OrderScratch::default();
        assert_eq!(ordered(&[5, 1, 3], |_| 2.5, 1, &mut scratch), [5, 1, 3]);
        let one_finite = |s| if s == 1 { 0.0 } else { f32::NAN };
        assert_eq!(ordered(&[5, 1, 3], one_finite, 2, &mut scratch), [5, 1, 3]);
        assert!(ordered(&[], |_| 0.0, 1, &mut scratch).is_empty());
    }

    #[test]
    fn every_split_into_parts_gives_a_stable_sort_by_bucket() {
        // Keys with ties, NaNs and infinities, slots not in key order.
        let key = |s: u32| match s % 97 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            _ => ((s.wrapping_mul(2_654_435_761) >> 20) % 700) as f32 * 0.25 - 30.0,
        };
        let slots: Vec<u32> = (0..10_000).rev().collect();
        // What the order must be: each key's bucket by the documented rule
        // (its range over BUCKETS steps, the non-finite last), then std's
        // stable sort by bucket.
        let finite: Vec<f32> = slots.iter().map(|&s| key(s)).filter(|k| k.is_finite()).collect();
        let lo = finite.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = finite.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let bucket = |k: f32| {
            if k.is_finite() {
                (((k - lo) * ((BUCKETS - 1) as f32 / (hi - lo))) as usize).min(BUCKETS - 1)
            } else {
                BUCKETS
            }
        };
        let mut expected = slots.clone();
        expected.sort_by_key(|&s| bucket(key(s)));
        let finite_keys: Vec<f32> = expected.iter().map(|&s| key(s)).take_while(|k| k.is_finite()).collect();
        assert!(finite_keys.windows(2).all(|w| w[0] <= w[1]), "nearest first");
        // One scratch, reused by every split and length.
        let mut scratch = OrderScratch::default();
        for parts in [1, 2, 3, 7, 16] {
            assert_eq!(ordered(&slots, key, parts, &mut scratch), expected, "{parts} parts");
        }
        // Fewer slots than parts ask for, and uneven splits.
        for (len, parts) in [(9, 4), (3, 8), (12, 5)] {
            let few = &slots[..len];
            let by_one = ordered(few, key, 1, &mut OrderScratch::default());
            assert_eq!(
                ordered(few, key, parts, &mut scratch),
                by_one,
                "{len} slots in {parts} parts"
            );
        }
    }

    #[test]
    fn runs_ordered_together_come_out_as_each_would_alone() {
        // Three passes' keys over the same slots; four runs: a large one in
        // parts, a small one, one whose keys are all equal (it stays), and
        // one with a slot past its keys' end (no key: last).
        let n = 3 * PART as u32 + 17;
        let keys: Vec<Vec<f32>> = (0..3u32)
            .map(|p| (0..n).map(|s| ((s * (p + 3)) % 1009) as f32 - 0.5 * p as f32).collect())
            .collect();
        let flat = vec![4.0f32; n as usize];
        let mut large: Vec<u32> = (0..n).rev().collect();
        let mut small: Vec<u32> = vec![40, 3, 900, 17, 5];
        let mut level: Vec<u32> = vec![8, 2, 6];
        let mut past: Vec<u32> = vec![n + 5, 11, 2];
        let alone = |slots: &[u32], keys: &[f32]| {
            let mut out = slots.to_vec();
            order_runs_in_parts(vec![Run { slots: &mut out, keys }], &mut OrderScratch::default(), |_| 1);
            out
        };
        let expected = [
            alone(&large, &keys[0]),
            alone(&small, &keys[1]),
            level.clone(),
            alone(&past, &keys[2]),
        ];
        assert_eq!(expected[3], [2, 11, n + 5]);
        let runs = vec![
            Run {
                slots: &mut large,
                keys: &keys[0],
            },
            Run {
                slots: &mut small,
                keys: &keys[1],
            },
            Run {
                slots: &mut level,
                keys: &flat,
            },
            Run {
                slots: &mut past,
                keys: &keys[2],
            },
        ];
        order_runs(runs, &mut OrderScratch::default());
        assert_eq!([large, small, level, past], expected);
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
