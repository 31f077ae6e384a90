//! The order a schedule runs its systems in, with the sets each belongs to:
//! what `game schedule` prints, and what the README's "shape of a frame" is
//! checked against. It reads the built schedule, so it shows the order the
//! executor really follows, not the order the plugins were written in.

use std::any::TypeId;
use std::fmt;

use bevy_ecs::schedule::graph::Direction;
use bevy_ecs::schedule::{ApplyDeferred, NodeId, Schedule, ScheduleGraph, ScheduleLabel, SystemSetKey};

use crate::app::App;

/// One system, where it runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScheduledSystem {
    /// The named sets it is in, outermost first (`["Prepare", "Camera"]`).
    pub sets: Vec<String>,
    /// Its short name (`prepare_view`).
    pub name: String,
    /// A sync point bevy inserted after systems with `Commands`, so the
    /// ones after it see their effects (no sets; listed where it runs).
    pub sync_point: bool,
}

/// A schedule's systems in run order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScheduleOrder {
    /// The schedule's label (`Update`, `Render`).
    pub label: String,
    /// Its systems, in the order the (single-threaded) executor runs them.
    pub systems: Vec<ScheduledSystem>,
}

impl App {
    /// The run order of `label`'s systems, building the schedule if it is
    /// not built yet (as its first run would). Fails on an unbuildable
    /// schedule (a cycle, say), with bevy's message.
    pub fn schedule_order(&mut self, label: impl ScheduleLabel) -> Result<ScheduleOrder, String> {
        let name = format!("{label:?}");
        self.world
            .try_schedule_scope(label, |world, schedule| match schedule.initialize(world) {
                Err(e) => Err(e.to_string(schedule.graph(), world)),
                Ok(_) => order_of(name.clone(), schedule),
            })
            .unwrap_or_else(|_| Err(format!("there is no schedule {name}")))
    }
}

fn order_of(label: String, schedule: &Schedule) -> Result<ScheduleOrder, String> {
    let graph = schedule.graph();
    let systems = schedule
        .systems()
        .map_err(|_| format!("{label} is not built"))?
        .map(|(key, system)| ScheduledSystem {
            sets: sets_containing(graph, NodeId::System(key)),
            name: system.name().shortname().to_string(),
            sync_point: system.system_type() == TypeId::of::<ApplyDeferred>(),
        })
        .collect();
    Ok(ScheduleOrder { label, systems })
}

/// The named sets above `node`, outermost first, following the first named
/// parent at each level (the engine puts every system in one chain of sets).
fn sets_containing(graph: &ScheduleGraph, node: NodeId) -> Vec<String> {
    let mut sets = Vec::new();
    let mut at = node;
    while let Some(parent) = named_parent(graph, at) {
        let set = graph
            .system_sets
            .get(parent)
            .map(|s| format!("{s:?}"))
            .unwrap_or_default();
        sets.push(set);
        at = NodeId::Set(parent);
    }
    sets.reverse();
    sets
}

fn named_parent(graph: &ScheduleGraph, node: NodeId) -> Option<SystemSetKey> {
    graph
        .hierarchy()
        .graph()
        .neighbors_directed(node, Direction::Incoming)
        .filter_map(|n| match n {
            NodeId::Set(key) => Some(key),
            NodeId::System(_) => None,
        })
        .find(|&key| {
            graph
                .system_sets
                .get(key)
                .is_some_and(|s| s.system_type().is_none() && !s.is_anonymous())
        })
}

impl fmt::Display for ScheduleOrder {
    /// The schedule as an indented outline: a heading each time the sets
    /// change, then the systems, one a line, in run order. A sync point is
    /// a line `(commands applied)` where it runs, under the open heading.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", self.label)?;
        let mut open: &[String] = &[];
        for system in &self.systems {
            if system.sync_point {
                writeln!(f, "{:indent$}(commands applied)", "", indent = 2 * (open.len() + 1))?;
                continue;
            }
            let shared = open.iter().zip(&system.sets).take_while(|(a, b)| a == b).count();
            for (depth, set) in system.sets.iter().enumerate().skip(shared) {
                writeln!(f, "{:indent$}{set}", "", indent = 2 * (depth + 1))?;
            }
            writeln!(f, "{:indent$}{}", "", system.name, indent = 2 * (system.sets.len() + 1))?;
            open = &system.sets;
        }
        Ok(())
    }
}
