//! Motion systems over whole table columns instead of one entity at a time.
//!
//! Bevy's `par_iter_mut` calls its body once per entity, with each mutable
//! component wrapped in a `Mut` that stamps the row's change tick when it is
//! written. A dense query can instead be walked as slices of its tables'
//! columns: [`for_each_table`] hands a body each table's columns, and
//! [`write_column`] writes one of them in runs of rows ([`Rows`]), in
//! parallel from [`PARALLEL_FROM`] rows, stamping only the rows whose value
//! changed (and the column's summary tick), so `Changed<T>` downstream sees
//! the same rows as with `set_if_neq`.
//!
//! The chunks are this module's own, not bevy's `contiguous_par_iter_mut`:
//! in bevy 0.20.1 that hands each batch's `&T` and `Ref<T>` columns a
//! debug assertion that compares the batch with the whole table, so every
//! debug build (the tests) panics as soon as a table is split.
//!
//! Wander, spin and the world matrices walk their columns this way. On the
//! two-core machine (`cargo bench -p engine --bench ecs_update`, 2026-12-24,
//! alternating with the entity-by-entity build) the update of 100 000
//! spheres read, in medians: with bevy's batches, fourteen pairs, 2.98 ms
//! against 3.64 for the spawner's cloud and 1.61 against 2.09 for `bench
//! perf`'s field; with these runs, six pairs, 3.26 against 3.53 and 1.73
//! against 1.98 (docs/perf/prepare-at-scale.md).

use std::panic::Location;

use bevy_ecs::change_detection::{ContiguousMut, Tick};
use bevy_ecs::query::{ArchetypeFilter, ContiguousQueryData};
use bevy_ecs::system::Query;

use super::motion::{BATCHES_PER_THREAD, PARALLEL_FROM};

/// Runs `body` on each table of a dense query, with the table's columns as
/// slices.
///
/// Density is a property of the query's types: every component and filter
/// stored in tables, as all of the engine's are (the motion systems' tests
/// would see nothing move otherwise). A query that is not dense runs
/// nothing and logs an error naming it.
pub fn for_each_table<'s, D, F>(query: &mut Query<'_, 's, D, F>, body: impl for<'a> FnMut(D::Contiguous<'a, 's>))
where
    D: ContiguousQueryData,
    F: ArchetypeFilter,
{
    match query.contiguous_iter_mut() {
        Ok(tables) => tables.for_each(body),
        Err(e) => log::error!("{}: {e}", std::any::type_name::<Query<'_, 's, D, F>>()),
    }
}

/// A run of one column's rows, `range()` of its table, handed to a
/// [`write_column`] body: [`Self::set`] writes a row and stamps it changed
/// only where its value differs.
pub struct Rows<'a, T> {
    values: &'a mut [T],
    changed: &'a mut [Tick],
    first: usize,
    this_run: Tick,
    stamped: bool,
}

impl<T> Rows<'_, T> {
    /// Which rows of the table these are.
    #[inline]
    pub fn range(&self) -> std::ops::Range<usize> {
        self.first..self.first + self.values.len()
    }

    /// Sets the part of row `k` of these (row `range().start + k` of the
    /// table) that `part` picks to `value`, and stamps the
    /// row changed, only where the two differ: as bevy's `set_if_neq`.
    #[inline]
    pub fn set<V: PartialEq>(&mut self, k: usize, part: impl FnOnce(&mut T) -> &mut V, value: V) {
        let slot = part(&mut self.values[k]);
        if *slot != value {
            *slot = value;
            self.changed[k] = self.this_run;
            self.stamped = true;
        }
    }
}

/// Runs `write` over a table's column in runs of rows ([`Rows`]): all of
/// them at once below [`PARALLEL_FROM`] rows, else on the engine's pool ([`crate::fork_join`]) in
/// [`BATCHES_PER_THREAD`] runs a thread. Where any row was stamped, the
/// column's summary tick moves too (for a component that keeps one), and
/// where bevy tracks who changed a row (its `track_location` feature) the
/// caller is named for the rows stamped.
#[track_caller]
pub fn write_column<T: Send>(column: ContiguousMut<'_, T>, write: impl Fn(&mut Rows<'_, T>) + Sync) {
    let (values, mut ticks) = ContiguousMut::bypass_change_detection_split(column);
    let this_run = ticks.this_run();
    let run = |first: usize, values: &mut [T], changed: &mut [Tick]| {
        let mut rows = Rows {
            values,
            changed,
            first,
            this_run,
            stamped: false,
        };
        write(&mut rows);
        rows.stamped
    };
    let count = values.len();
    let pool = crate::fork_join::global();
    let threads = pool.threads();
    let stamped = if count < PARALLEL_FROM || threads <= 1 {
        run(0, values, ticks.changed_mut())
    } else {
        let chunk = count.div_ceil(threads * BATCHES_PER_THREAD);
        let runs: Vec<_> = values
            .chunks_mut(chunk)
            .zip(ticks.changed_mut().chunks_mut(chunk))
            .enumerate()
            .collect();
        pool.map(runs, |(k, (values, changed))| run(k * chunk, values, changed))
            .contains(&true)
    };
    if !stamped {
        return;
    }
    if ticks.changed_by().into_option().is_some() {
        let stamped: Vec<bool> = ticks.changed().iter().map(|&t| t == this_run).collect();
        if let Some(callers) = ticks.changed_by_mut().into_option() {
            for (caller, stamped) in callers.iter_mut().zip(stamped) {
                if stamped {
                    *caller = Location::caller();
                }
            }
        }
    }
    // Marking no rows at all moves only the column's summary tick (bevy
    // has no other way to move it from here).
    ticks.slice(0..0).mark_all_as_changed();
}

#[cfg(test)]
mod tests {
    use bevy_ecs::prelude::*;
    use glam::Vec3;

    use super::{for_each_table, write_column};
    use crate::core::components::{GlobalTransform, Transform};
    use crate::core::motion::{PARALLEL_FROM, Spin, Wander};
    use crate::core::spawner::spawned_sphere;
    use crate::core::time::Time;
    use crate::core::{CorePlugin, MotionSet};
    use crate::{App, Update};

    /// A marker that puts its entities in a table of their own.
    #[derive(Component)]
    struct OtherTable;

    /// A component that keeps a summary tick per column.
    #[derive(Component, PartialEq, Clone, Copy)]
    #[component(summary_tick)]
    struct Summarised(u32);

    #[test]
    fn writing_rows_moves_a_columns_summary_tick_and_writing_equal_values_does_not() {
        let mut world = World::new();
        for i in 0..10 {
            world.spawn(Summarised(i));
        }
        let set_to = |world: &mut World, value: u32| {
            world.clear_trackers();
            let mut system = IntoSystem::into_system(move |mut q: Query<&mut Summarised>| {
                for_each_table(&mut q, |column| {
                    write_column(column, |rows| {
                        for (k, i) in rows.range().enumerate() {
                            rows.set(k, |s| &mut s.0, value.max(i as u32));
                        }
                    });
                });
            });
            system.initialize(world);
            let _ = system.run((), world);
        };
        let moved = |world: &mut World| {
            let mut state = world.query::<Ref<Summarised>>();
            let q = state.query(world);
            let mut columns = q.contiguous_iter().ok()?;
            let (_, ticks) = bevy_ecs::change_detection::ContiguousRef::split(columns.next()?);
            ticks.summary_tick_is_changed()
        };
        // Rows 0..9 already hold max(0, i): nothing changes, the summary stays.
        set_to(&mut world, 0);
        let quiet = moved(&mut world);
        set_to(&mut world, 5);
        let written = moved(&mut world);
        assert_eq!((quiet, written), (Some(false), Some(true)));
        let values: Vec<u32> = world.query::<&Summarised>().iter(&world).map(|s| s.0).collect();
        assert_eq!(values, [5, 5, 5, 5, 5, 5, 6, 7, 8, 9]);
    }

    /// The entities whose transform and world matrix changed in the last update.
    #[derive(Resource, Default)]
    struct Seen {
        transforms: Vec<Entity>,
        globals: Vec<Entity>,
    }

    fn record(
        transforms: Query<Entity, Changed<Transform>>,
        globals: Query<Entity, Changed<GlobalTransform>>,
        mut seen: ResMut<Seen>,
    ) {
        seen.transforms = transforms.iter().collect();
        seen.globals = globals.iter().collect();
        seen.transforms.sort();
        seen.globals.sort();
    }

    #[test]
    fn column_walks_stamp_exactly_the_rows_they_change_one_by_one_and_in_parallel() {
        crate::fork_join::global();
        for n in [12, 3 * PARALLEL_FROM as u32] {
            let mut app = App::new();
            app.add_plugin(CorePlugin);
            app.world.init_resource::<Seen>();
            app.add_systems(Update, record.after(MotionSet::Propagate));
            let mut moving = Vec::new();
            for i in 0..n {
                let (_, _, wander, spin) = spawned_sphere(i);
                let still = Wander {
                    origin: Vec3::new(i as f32, 1.0, -2.0),
                    axes: Default::default(),
                };
                let base = (Transform::default(), GlobalTransform::default());
                let e = match i % 3 {
                    // At its origin from the first update on: never changed after it.
                    0 => app.world.spawn((base, still)).id(),
                    1 => app.world.spawn((base, wander, spin, OtherTable)).id(),
                    _ => app.world.spawn((base, wander)).id(),
                };
                if i % 3 != 0 {
                    moving.push(e);
                }
            }
            moving.sort();
            for (k, t) in [1.0, 2.5, 2.5].into_iter().enumerate() {
                app.world.resource_mut::<Time>().set_seconds(t);
                app.update();
                let seen = app.world.resource::<Seen>();
                let want = match k {
                    0 => n as usize, // all added: every row is new
                    1 => moving.len(),
                    _ => 0,
                };
                assert_eq!(seen.transforms.len(), want, "n = {n}, update {k}");
                assert_eq!(seen.globals, seen.transforms, "n = {n}, update {k}");
                if k == 1 {
                    assert_eq!(seen.transforms, moving, "n = {n}: only the moving rows");
                }
            }
            // Every row holds its own motion's value, in both tables.
            let mut q = app
                .world
                .query::<(&Wander, Option<&Spin>, &Transform, &GlobalTransform)>();
            for (wander, spin, transform, global) in q.iter(&app.world) {
                assert_eq!(transform.translation, wander.position_at(2.5).as_vec3());
                if let Some(spin) = spin {
                    assert_eq!(transform.rotation, spin.rotation_at(2.5));
                }
                assert_eq!(global.world_from_local, transform.world_from_local());
            }
        }
    }
}
