//! Input is checked where it enters: whenever a scene component is added or
//! changed, [`reject_invalid`] validates it; an invalid one is removed from
//! its entity, logged with the field and value at fault, and recorded in
//! [`RejectedInput`], so no NaN or impossible value ever reaches motion or
//! the GPU, whoever spawned it (a scene file, the UI, user code).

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
/// Finding the changed ones is a pass over every entity with a `T` (bevy
/// compares each one's change tick): from [`super::motion::PARALLEL_FROM`]
/// entities the pass is split over the compute pool.
pub fn reject_invalid<T: Component + Validate>(
    query: Query<(Entity, &T), Changed<T>>,
    mut commands: Commands,
    mut rejected: ResMut<RejectedInput>,
) {
    let at_most = query.iter().size_hint().1.unwrap_or(usize::MAX);
    let mut refused = Vec::new();
    if at_most >= super::motion::PARALLEL_FROM {
        let found = std::sync::Mutex::new(Vec::new());
        query.par_iter().for_each(|(entity, component)| {
            if let Err(e) = component.validate() {
                found
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .push((entity, e));
            }
        });
        refused = found.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
        // The pool's order is not the entities': report them by index, as
        // the sequential pass over a table would.
        refused.sort_by_key(|(entity, _)| entity.index());
    } else {
        for (entity, component) in &query {
            if let Err(e) = component.validate() {
                refused.push((entity, e));
            }
        }
    }
    for (entity, e) in refused {
        let name = std::any::type_name::<T>().rsplit("::").next().unwrap_or("component");
        log::error!("entity {entity}: {name} refused: {e}");
        commands.entity(entity).remove::<T>();
        rejected.0.push((entity, name, e));
    }
}
