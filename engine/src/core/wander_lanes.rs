//! [`Wander`]'s terms laid out for its hot loop. A `Wander` keeps its terms
//! as a scene file writes them, one [`SineTerm`] after another; evaluating
//! that for 100 000 spheres spends most of its time gathering each pair's
//! rates, phases and amplitudes into SIMD registers. [`WanderLanes`] holds
//! them already gathered, two terms of one axis to a [`TermPair`], and is
//! kept in step with its `Wander` by [`pack_wander_lanes`] whenever the
//! `Wander` is added or changed. The motion system reads only the lanes.
//!
//! The sums are the same operations in the same order as
//! [`Wander::position_at`], so both give the same bits (tested in
//! `motion`'s tests, for 0 to 11 terms an axis).

use bevy_ecs::change_detection::ContiguousRef;
use bevy_ecs::prelude::*;
use glam::DVec3;
use wide::f64x2;

use super::motion::{SineTerm, Wander};
use super::trig::sin_lanes;

/// Two terms of one axis, each parameter of both in one `f64x2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TermPair {
    rate: f64x2,
    phase: f64x2,
    amplitude: f64x2,
}

impl TermPair {
    /// Pads an axis with an odd number of terms. Its angle is 0·t + 0 = +0
    /// at any finite t, its sine +0, and its value −0 · (+0) = −0; since
    /// x + (−0) = x for every x, −0 included, the padded sum keeps every bit.
    pub const PAD: SineTerm = SineTerm::new(-0.0, 0.0, 0.0);

    /// The pair `(a, b)`.
    #[inline]
    pub fn new(a: &SineTerm, b: &SineTerm) -> Self {
        let lanes = |f: fn(&SineTerm) -> f64| f64x2::from([f(a), f(b)]);
        Self {
            rate: lanes(|s| s.rate),
            phase: lanes(|s| s.phase),
            amplitude: lanes(|s| s.amplitude),
        }
    }

    /// Both terms' values at `t`, `[a, b]`, each equal to [`SineTerm::at`] bit for bit.
    #[inline]
    pub fn at(&self, t: f64) -> [f64; 2] {
        let angles = self.rate * f64x2::splat(t) + self.phase;
        (self.amplitude * sin_lanes(angles)).to_array()
    }
}

/// A [`Wander`] as [`TermPair`]s: each axis's first pair inline (padded
/// with [`TermPair::PAD`], so an empty axis has one too), any further pairs
/// on the heap. Added with every `Wander` (a required component) and filled
/// by [`pack_wander_lanes`].
///
/// The spawner's two terms per axis fit inline: the three first pairs are
/// then evaluated side by side, with no loop, and 100 000 of these take
/// 17.6 MB where a general list of pairs took 20.8 MB.
///
/// Where no axis has more than one term (the benchmark's field), a pair
/// per axis would be half padding: the three terms then share two pairs
/// instead, x's and y's in the first, z's in the second, and two
/// evaluations do the work of three.
#[derive(Component, Debug, Clone, PartialEq)]
pub struct WanderLanes {
    first: [TermPair; 3],
    origin: glam::Vec3,
    more: Option<Box<MorePairs>>,
    /// Each axis has one term at most, laid out as (x, y), (z, pad) in
    /// `first[0]` and `first[1]`; `first[2]` unused.
    one_each: bool,
}

/// The pairs after each axis's first, axis after axis.
#[derive(Debug, Clone, PartialEq)]
struct MorePairs {
    pairs: Vec<TermPair>,
    /// Where each axis's pairs end in `pairs`.
    ends: [usize; 3],
}

impl Default for WanderLanes {
    /// No terms: the origin, as an empty `Wander`.
    fn default() -> Self {
        let pad = TermPair::new(&TermPair::PAD, &TermPair::PAD);
        Self {
            first: [pad; 3],
            origin: glam::Vec3::ZERO,
            more: None,
            one_each: false,
        }
    }
}

impl WanderLanes {
    /// The lanes of `wander`.
    pub fn new(wander: &Wander) -> Self {
        let mut lanes = Self::default();
        lanes.set(wander);
        lanes
    }

    /// Refills these lanes from `wander`.
    pub fn set(&mut self, wander: &Wander) {
        let pair = |p: &[SineTerm]| {
            let pad = &TermPair::PAD;
            TermPair::new(p.first().unwrap_or(pad), p.get(1).unwrap_or(pad))
        };
        self.origin = wander.origin;
        let pad = &TermPair::PAD;
        let [x, y, z] = wander.axes.each_ref().map(|a| a.first().unwrap_or(pad));
        self.one_each = wander.axes.iter().all(|a| a.len() <= 1);
        if self.one_each {
            self.first = [TermPair::new(x, y), TermPair::new(z, pad), TermPair::new(pad, pad)];
            self.more = None;
            return;
        }
        let mut pairs = Vec::new();
        let mut ends = [0; 3];
        for ((axis, first), end) in wander.axes.iter().zip(&mut self.first).zip(&mut ends) {
            *first = pair(axis);
            pairs.extend(axis.get(2..).unwrap_or_default().chunks(2).map(pair));
            *end = pairs.len();
        }
        self.more = (!pairs.is_empty()).then(|| Box::new(MorePairs { pairs, ends }));
    }

    /// Position at time `t`: [`Wander::position_at`] of the `Wander` these
    /// lanes were filled from, bit for bit.
    #[inline]
    pub fn position_at(&self, t: f64) -> DVec3 {
        if self.one_each {
            // An axis's sum is −0 + its term (−0 + the pad's −0 when it
            // has none), as the sum of its terms one by one.
            let [x, y] = self.first[0].at(t);
            let [z, _] = self.first[1].at(t);
            return self.origin.as_dvec3() + DVec3::new(-0.0 + x, -0.0 + y, -0.0 + z);
        }
        let mut sums = self.first.map(|p| {
            let [a, b] = p.at(t);
            -0.0 + a + b
        });
        if let Some(more) = &self.more {
            let mut start = 0;
            for (sum, &end) in sums.iter_mut().zip(&more.ends) {
                for pair in &more.pairs[start..end] {
                    let [a, b] = pair.at(t);
                    *sum = *sum + a + b;
                }
                start = end;
            }
        }
        self.origin.as_dvec3() + DVec3::from_array(sums)
    }
}

/// Refills [`WanderLanes`] from each [`Wander`] added or changed since this
/// system last ran. It runs after validation, so a refused `Wander` (removed
/// there) is never packed.
///
/// Most frames change no `Wander`, and `Changed<Wander>` would still compare
/// every entity's change tick to learn that. `Wander` keeps a summary tick
/// per table column, so a frame where no table's summary moved returns
/// before the scan; otherwise the changed ones are found and refilled as
/// before, in parallel when there are many.
pub fn pack_wander_lanes(wanders: Query<Ref<Wander>>, mut query: Query<(&Wander, &mut WanderLanes), Changed<Wander>>) {
    if no_table_changed(&wanders) {
        return;
    }
    let at_most = query.iter().size_hint().1.unwrap_or(usize::MAX);
    crate::for_each_item!(query, at_most, |(wander, mut lanes)| {
        lanes.set(wander);
    });
}

/// True when every table holding a `Wander` says, by its summary tick, that
/// none of its rows changed since this system last ran. A query that cannot
/// be walked by table (never the case for `Wander`, stored in tables) answers
/// false, so the caller scans.
fn no_table_changed(wanders: &Query<Ref<Wander>>) -> bool {
    match wanders.contiguous_iter() {
        Ok(mut tables) => tables.all(|column| ContiguousRef::split(column).1.summary_tick_is_changed() == Some(false)),
        Err(_) => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spawned_spheres_lanes_are_all_inline_and_176_bytes_at_most() {
        let lanes = WanderLanes::new(&crate::core::spawner::spawned_sphere(11).2);
        assert!(lanes.more.is_none(), "two terms an axis fit inline");
        assert!(WanderLanes::new(&Wander::seed()).more.is_some(), "three do not");
        assert!(
            std::mem::size_of::<WanderLanes>() <= 176,
            "{}",
            std::mem::size_of::<WanderLanes>()
        );
    }

    #[test]
    fn one_term_an_axis_takes_two_pairs_and_refilling_switches_layouts_both_ways() {
        let one = |phase| crate::core::motion::WanderTerms::from_slice(&[SineTerm::new(0.1, 1.0, phase)]);
        let field_like = Wander {
            origin: glam::Vec3::new(1.0, 2.0, -3.0),
            axes: [one(0.0), one(1.0), one(2.0)],
        };
        let mut lanes = WanderLanes::new(&field_like);
        assert!(lanes.one_each && lanes.more.is_none(), "{lanes:?}");
        for w in [
            Wander::seed(),
            field_like.clone(),
            crate::core::spawner::spawned_sphere(5).2,
        ] {
            lanes.set(&w);
            assert_eq!(lanes, WanderLanes::new(&w));
            assert_eq!(lanes.one_each, w.axes.iter().all(|a| a.len() <= 1));
            for t in [0.0, 2.5, 1e6 + 0.3] {
                assert_eq!(lanes.position_at(t), w.position_at(t), "t = {t}");
            }
        }
    }

    #[test]
    fn refilling_follows_a_changed_wander() {
        let mut lanes = WanderLanes::new(&Wander::seed());
        let w = crate::core::spawner::spawned_sphere(7).2;
        lanes.set(&w);
        assert_eq!(lanes, WanderLanes::new(&w));
        assert_eq!(lanes.position_at(2.5), w.position_at(2.5));
    }

    #[test]
    fn packing_runs_for_added_and_changed_wanders_only() {
        let mut world = World::new();
        let a = world.spawn(Wander::seed()).id();
        let b = world.spawn(crate::core::spawner::spawned_sphere(3).2).id();
        let mut pack = IntoSystem::into_system(pack_wander_lanes);
        pack.initialize(&mut world);
        let _ = pack.run((), &mut world);
        let lanes = |world: &World, e| world.get::<WanderLanes>(e).cloned();
        assert_eq!(
            lanes(&world, a),
            Some(WanderLanes::new(&Wander::seed())),
            "required and filled"
        );
        if let Some(mut w) = world.get_mut::<Wander>(b) {
            w.origin.x += 1.0;
        }
        let changed = world.get::<Wander>(b).cloned();
        let _ = pack.run((), &mut world);
        assert_eq!(lanes(&world, b), changed.as_ref().map(WanderLanes::new));
        // Lanes edited by hand stay as they are while their Wander does not change.
        if let Some(mut l) = world.get_mut::<WanderLanes>(a) {
            *l = WanderLanes::default();
        }
        let _ = pack.run((), &mut world);
        assert_eq!(lanes(&world, a), Some(WanderLanes::default()));
    }

    /// A marker that puts its entities in a table of their own.
    #[derive(Component)]
    struct OtherTable;

    #[test]
    fn a_change_in_one_table_after_quiet_frames_is_packed() {
        // 400 added wanders are packed in parallel on the first run.
        crate::app::compute_pool();
        let mut world = World::new();
        let spawned = |i| crate::core::spawner::spawned_sphere(i).2;
        for i in 0..200 {
            world.spawn(spawned(i));
        }
        let others: Vec<Entity> = (200..400).map(|i| world.spawn((spawned(i), OtherTable)).id()).collect();
        let mut pack = IntoSystem::into_system(pack_wander_lanes);
        pack.initialize(&mut world);
        for _ in 0..3 {
            let _ = pack.run((), &mut world);
        }
        let middle = others[100];
        if let Some(mut w) = world.get_mut::<Wander>(middle) {
            w.origin.y -= 2.0;
        }
        let _ = pack.run((), &mut world);
        let wander = world.get::<Wander>(middle).cloned();
        assert_eq!(
            world.get::<WanderLanes>(middle).cloned(),
            wander.as_ref().map(WanderLanes::new)
        );
    }
}
