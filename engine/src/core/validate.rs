//! Input is checked where it enters: whenever a scene component is added or
//! changed, [`reject_invalid`] validates it; an invalid one is removed from
//! its entity, logged with the field and value at fault, and recorded in
//! [`RejectedInput`], so no NaN or impossible value ever reaches motion or
//! the GPU, whoever spawned it (a scene file, the UI, user code).

use bevy_ecs::change_detection::ContiguousRef;
use bevy_ecs::prelude::*;

use super::components::{Camera, Material, Plane, PointLight, Sphere};
use super::motion::{ColorCycle, Orbit, Spin, Wander};
use crate::error::SceneError;

/// A component that can check its own values.
pub trait Validate {
    /// Ok, or the first field at fault with its value.
    fn validate(&self) -> Result<(), SceneError>;
}

macro_rules! validate_by_method {
    ($($t:ty),*) => {$(
        impl Validate for $t {
            fn validate(&self) -> Result<(), SceneError> {
                <$t>::validate(self)
            }
        }
    )*};
}
validate_by_method!(
    Sphere, Plane, Material, PointLight, Camera, Wander, Spin, Orbit, ColorCycle
);

/// Components refused so far, in order: which entity, which component, why.
#[derive(Resource, Debug, Default)]
pub struct RejectedInput(pub Vec<(Entity, &'static str, SceneError)>);

/// Removes `T` from every entity where it was added or changed with invalid values.
///
/// Finding the changed ones would be a pass over every entity with a `T`
/// (bevy compares each one's change tick). The scene components keep a
/// summary tick per table column (`#[component(summary_tick)]`: the newest
/// change to any of its rows), so a table where no `T` changed since this
/// system last ran is skipped whole, and only the tables with a change are
/// scanned, row by row. Refusals are reported in entity order.
pub fn reject_invalid<T: Component + Validate>(
    query: Query<(Entity, Ref<T>)>,
    mut commands: Commands,
    mut rejected: ResMut<RejectedInput>,
) {
    let mut refused = Vec::new();
    let mut check = |entity: Entity, component: &T| {
        if let Err(e) = component.validate() {
            refused.push((entity, e));
        }
    };
    match query.contiguous_iter() {
        Ok(tables) => {
            for (entities, components) in tables {
                let (components, ticks) = ContiguousRef::split(components);
                if ticks.summary_tick_is_changed() == Some(false) {
                    continue;
                }
                for ((entity, component), changed) in entities.iter().zip(components).zip(ticks.is_changed_iter()) {
                    if changed {
                        check(*entity, component);
                    }
                }
            }
        }
        // Only a component stored in sparse sets makes a query not dense.
        Err(_) => {
            for (entity, component) in &query {
                if component.is_changed() {
                    check(entity, &component);
                }
            }
        }
    }
    refused.sort_by_key(|(entity, _)| entity.index());
    for (entity, e) in refused {
        let name = std::any::type_name::<T>().rsplit("::").next().unwrap_or("component");
        log::error!("entity {entity}: {name} refused: {e}");
        commands.entity(entity).remove::<T>();
        rejected.0.push((entity, name, e));
    }
}
