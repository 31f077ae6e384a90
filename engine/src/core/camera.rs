//! Which camera a frame is seen through, decided in one place for everyone
//! who needs to know: the renderer, the ground truth and the scene state all
//! call [`active_camera`], so they never disagree about the view.

use bevy_ecs::prelude::*;

use super::components::Camera;

/// The camera a frame is seen through: among the cameras whose parameters
/// are valid, the one spawned first (lowest entity index; the generation
/// breaks ties). `None` when no camera is valid; the renderer then clears
/// the frame and draws nothing.
pub fn active_camera<'a>(cameras: impl IntoIterator<Item = (Entity, &'a Camera)>) -> Option<(Entity, Camera)> {
    cameras
        .into_iter()
        .filter(|(_, c)| c.validate().is_ok())
        .min_by_key(|(e, _)| (e.index_u32(), *e))
        .map(|(e, c)| (e, *c))
}

/// [`active_camera`] of the cameras in `world`.
pub fn active_camera_in(world: &mut World) -> Option<(Entity, Camera)> {
    let mut query = world.query::<(Entity, &Camera)>();
    active_camera(query.iter(world))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::core::scene::default_camera;

    #[test]
    fn the_first_valid_camera_is_the_one_seen_through() {
        let mut world = World::new();
        let broken = world
            .spawn(Camera {
                near: -1.0,
                ..default_camera()
            })
            .id();
        let first = world.spawn(default_camera()).id();
        let second = world
            .spawn(Camera {
                fov_y: 0.5,
                ..default_camera()
            })
            .id();
        let (chosen, camera) = active_camera_in(&mut world).unwrap();
        assert_eq!(chosen, first, "broken {broken}, first {first}, second {second}");
        assert_eq!(camera, default_camera());
        world.despawn(first);
        assert_eq!(active_camera_in(&mut world).unwrap().0, second);
        world.despawn(second);
        assert_eq!(active_camera_in(&mut world), None, "the broken camera is never chosen");
    }
}
