//! Motion systems over whole table columns instead of one entity at a time.
//!
//! Bevy's `par_iter_mut` calls its body once per entity, with each mutable
//! component wrapped in a `Mut` that stamps the row's change tick when it is
//! written. A dense query can instead be walked as slices of its table's
//! columns (`contiguous_par_iter_mut`): [`for_each_column`] runs a body over
//! such slices, in the same parallel batches as [`crate::for_each_item!`],
//! and [`Written::set`] stamps only the rows whose value changed, so
//! `Changed<T>` downstream sees the same rows as before.
//!
//! Wander, spin and the world matrices walk their columns this way. On the
//! two-core machine, six alternating runs of `cargo bench -p engine --bench
//! ecs_update` (2026-12-24) gave the update of 100 000 spheres a median of
//! 3.3 ms against 3.9 ms entity by entity for the spawner's cloud (five of
//! six pairs faster), and 1.64 ms against 2.16 ms for `bench perf`'s field
//! (all six faster).

use std::panic::Location;

use bevy_ecs::batching::BatchingStrategy;
use bevy_ecs::change_detection::{ContiguousComponentTicksMut, ContiguousMut};
use bevy_ecs::query::{ArchetypeFilter, ContiguousQueryData};
use bevy_ecs::system::Query;

use super::motion::{BATCHES_PER_THREAD, PARALLEL_FROM};

/// A mutable column's values and the means to stamp a row changed.
pub struct Written<'w, T> {
    values: &'w mut [T],
    ticks: ContiguousComponentTicksMut<'w>,
    /// The column's summary tick (where its component keeps one) was moved.
    summary_moved: bool,
}

impl<'w, T> Written<'w, T> {
    /// Splits a contiguous column into its values and ticks, stamping none.
    #[inline]
    pub fn new(column: ContiguousMut<'w, T>) -> Self {
        let (values, ticks) = ContiguousMut::bypass_change_detection_split(column);
        Self {
            values,
            ticks,
            summary_moved: false,
        }
    }

    /// The rows' values, to read.
    #[inline]
    pub fn values(&self) -> &[T] {
        self.values
    }

    /// Sets the part of row `i` that `part` picks to `value`, and stamps the
    /// row changed, only where the two differ: as bevy's `set_if_neq`.
    #[inline]
    #[track_caller]
    pub fn set<V: PartialEq>(&mut self, i: usize, part: impl FnOnce(&mut T) -> &mut V, value: V) {
        let slot = part(&mut self.values[i]);
        if *slot != value {
            *slot = value;
            let now = self.ticks.this_run();
            self.ticks.changed_mut()[i] = now;
            if let Some(callers) = self.ticks.changed_by_mut().into_option() {
                callers[i] = Location::caller();
            }
            if !self.summary_moved {
                // Marking no rows at all moves only the column's summary
                // tick, for a component that keeps one (bevy has no other
                // way to move it from here).
                self.ticks.reborrow().slice(0..0).mark_all_as_changed();
                self.summary_moved = true;
            }
        }
    }
}

/// Runs `body` over each batch of a dense query's rows, as slices of its
/// table's columns: in parallel batches ([`BATCHES_PER_THREAD`] a thread)
/// from [`PARALLEL_FROM`] rows, one table at a time below.
///
/// Density is a property of the query's types: every component and filter
/// stored in tables, as all of the engine's are (the motion systems' tests
/// would see nothing move otherwise). A query that is not dense runs
/// nothing and logs an error naming it.
pub fn for_each_column<'s, D, F>(
    query: &mut Query<'_, 's, D, F>,
    rows: usize,
    body: impl for<'a> Fn(D::Contiguous<'a, 's>) + Send + Sync + Clone,
) where
    D: ContiguousQueryData,
    F: ArchetypeFilter,
{
    let walked = if rows >= PARALLEL_FROM {
        query.contiguous_par_iter_mut().map(|par| {
            par.batching_strategy(BatchingStrategy::new().batches_per_thread(BATCHES_PER_THREAD))
                .for_each(body)
        })
    } else {
        query.contiguous_iter_mut().map(|columns| columns.for_each(body))
    };
    if let Err(e) = walked {
        log::error!("{}: {e}", std::any::type_name::<Query<'_, 's, D, F>>());
    }
}

#[cfg(test)]
mod tests {
    use bevy_ecs::prelude::*;
    use glam::Vec3;

    use super::{Written, for_each_column};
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
                for_each_column(&mut q, 10, |column| {
                    let mut column = Written::new(column);
                    for i in 0..column.values().len() {
                        column.set(i, |s| &mut s.0, value.max(i as u32));
                    }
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
        crate::app::compute_pool();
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
