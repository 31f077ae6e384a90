//! What the viewer's panel, keys and scripts change, separate from how they
//! are drawn: [`SceneControls`] is a snapshot of every adjustable parameter
//! read from the World, edited by the panel, and written back field by field
//! (only what differs, so an untouched panel changes nothing and an idle scene
//! keeps skipping frames); [`Command`] is an action such as pause or spawn,
//! applied by [`apply`]. Both are tested without a window.

use bevy_ecs::prelude::*;
use engine::core::camera_control::CameraInput;
use engine::core::components::{Material, PointLight, Ripple, ShadowSettings, Sphere};
use engine::core::motion::{ColorCycle, Orbit};
use engine::core::spawner::SphereSpawner;
use engine::core::time::{Clock, Time};
use engine::render::RenderSettings;

/// Seconds one "step" advances a paused scene.
pub const STEP_SECONDS: f64 = 1.0 / 60.0;

/// An action from a key, a button or a script line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Space: stop or restart time.
    TogglePause,
    /// Period: pause, then advance one 1/60 s step.
    StepFrame,
    /// F12: save the next frame as a PNG.
    Screenshot,
    /// Esc.
    Quit,
    /// F.
    ToggleFullscreen,
    /// H: show or hide the panel.
    TogglePanel,
    /// R: the camera's starting pose.
    ResetCamera,
    /// N (or +): one more wandering sphere.
    SpawnSphere,
    /// Delete (or −): remove the newest spawned sphere.
    RemoveSphere,
    /// The panel's budget field: a new frame budget, milliseconds.
    SetBudget(f64),
}

impl Command {
    /// The command of a key, by its logical name (`"Space"`, `"F12"`, `"h"`, …).
    pub fn from_key(key: &winit::keyboard::Key) -> Option<Self> {
        use winit::keyboard::{Key, NamedKey};
        match key {
            Key::Named(NamedKey::Space) => Some(Self::TogglePause),
            Key::Named(NamedKey::F12) => Some(Self::Screenshot),
            Key::Named(NamedKey::Escape) => Some(Self::Quit),
            Key::Named(NamedKey::Delete) => Some(Self::RemoveSphere),
            Key::Character(c) => match c.as_str() {
                "." => Some(Self::StepFrame),
                "f" | "F" => Some(Self::ToggleFullscreen),
                "h" | "H" => Some(Self::TogglePanel),
                "r" | "R" => Some(Self::ResetCamera),
                "n" | "N" | "+" => Some(Self::SpawnSphere),
                "-" => Some(Self::RemoveSphere),
                _ => None,
            },
            _ => None,
        }
    }
}

/// Time scale of the real clock, kept while paused so resuming restores it.
#[derive(Resource, Debug, Clone, Copy, PartialEq)]
pub struct TimeScale(pub f64);

impl Default for TimeScale {
    fn default() -> Self {
        Self(1.0)
    }
}

/// Applies a World-side command (the window handles screenshot, quit,
/// fullscreen and the panel itself). Returns whether it was one.
pub fn apply(world: &mut World, command: Command) -> bool {
    let now = world.resource::<Time>().seconds;
    let scale = world.get_resource::<TimeScale>().copied().unwrap_or_default().0;
    match command {
        Command::TogglePause => {
            let paused = world.resource::<Clock>().is_paused();
            let clock = if paused { real_clock(now, scale) } else { Clock::Manual };
            log::info!("{} at t = {now:.3} s", if paused { "resumed" } else { "paused" });
            world.insert_resource(clock);
        }
        Command::StepFrame => {
            world.insert_resource(Clock::Manual);
            world.resource_mut::<Time>().set_seconds(now + STEP_SECONDS);
        }
        Command::ResetCamera => world.resource_mut::<CameraInput>().reset = true,
        Command::SpawnSphere => world.resource_mut::<SphereSpawner>().spawn += 1,
        Command::RemoveSphere => world.resource_mut::<SphereSpawner>().remove += 1,
        Command::SetBudget(ms) => match world.get_resource_mut::<engine::budget::FrameBudget>() {
            Some(mut budget) => {
                if let Err(e) = budget.set(ms) {
                    log::warn!("{e}");
                    return false;
                }
                log::info!("frame budget {ms:.2} ms");
            }
            None => return false,
        },
        Command::Screenshot | Command::Quit | Command::ToggleFullscreen | Command::TogglePanel => return false,
    }
    true
}

fn real_clock(from: f64, scale: f64) -> Clock {
    match Clock::real_from(from) {
        Clock::Real { start, offset, .. } => Clock::Real { start, scale, offset },
        other => other,
    }
}

/// A colour cycle switched off from the panel, kept to switch it on again.
#[derive(Component, Debug, Clone, Copy)]
pub struct StashedColorCycle(pub ColorCycle);

/// One light's adjustable parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightControls {
    /// The light.
    pub entity: Entity,
    /// Its light component (colour, intensity, casts_shadow, …).
    pub light: PointLight,
    /// Whether its colour cycles (a fixed colour otherwise).
    pub cycling: bool,
    /// Its orbit, if it has one.
    pub orbit: Option<Orbit>,
}

/// One sphere's adjustable parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereControls {
    /// The sphere.
    pub entity: Entity,
    /// Radius and bands.
    pub sphere: Sphere,
    /// Its material.
    pub material: Material,
}

/// Every parameter the panel shows.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneControls {
    /// Ripple amplitude, frequency, speed, noise.
    pub ripple: Ripple,
    /// Shadow factor, biases, map size, filter.
    pub shadow: ShadowSettings,
    /// MSAA samples requested.
    pub msaa: u32,
    /// Time scale of the real clock.
    pub time_scale: f64,
    /// Whether time stands still.
    pub paused: bool,
    /// The lights, in entity order.
    pub lights: Vec<LightControls>,
    /// The spheres, in entity order.
    pub spheres: Vec<SphereControls>,
}

impl SceneControls {
    /// The current values in `world`.
    pub fn read(world: &mut World) -> Self {
        let mut lights: Vec<LightControls> = world
            .query::<(Entity, &PointLight, Option<&ColorCycle>, Option<&Orbit>)>()
            .iter(world)
            .map(|(entity, light, cycle, orbit)| LightControls {
                entity,
                light: *light,
                cycling: cycle.is_some(),
                orbit: orbit.copied(),
            })
            .collect();
        lights.sort_by_key(|l| l.entity);
        let mut spheres: Vec<SphereControls> = world
            .query::<(Entity, &Sphere, &Material)>()
            .iter(world)
            .map(|(entity, sphere, material)| SphereControls {
                entity,
                sphere: *sphere,
                material: *material,
            })
            .collect();
        spheres.sort_by_key(|s| s.entity);
        Self {
            ripple: *world.resource::<Ripple>(),
            shadow: *world.resource::<ShadowSettings>(),
            msaa: world.resource::<RenderSettings>().msaa,
            time_scale: world.get_resource::<TimeScale>().copied().unwrap_or_default().0,
            paused: world.resource::<Clock>().is_paused(),
            lights,
            spheres,
        }
    }

    /// Writes what differs from `before` (the snapshot the edits started from)
    /// into `world`. Values a component rejects (checked by the engine's
    /// validation systems) are reported there, not here.
    pub fn write(&self, before: &Self, world: &mut World) {
        if self.ripple != before.ripple {
            *world.resource_mut::<Ripple>() = self.ripple;
        }
        if self.shadow != before.shadow {
            *world.resource_mut::<ShadowSettings>() = self.shadow;
        }
        if self.msaa != before.msaa {
            world.resource_mut::<RenderSettings>().msaa = self.msaa;
        }
        if self.time_scale != before.time_scale {
            world.insert_resource(TimeScale(self.time_scale));
            if !world.resource::<Clock>().is_paused() {
                let now = world.resource::<Time>().seconds;
                world.insert_resource(real_clock(now, self.time_scale));
            }
        }
        if self.paused != before.paused {
            apply(world, Command::TogglePause);
        }
        for (new, old) in self.lights.iter().zip(&before.lights) {
            let Ok(mut entity) = world.get_entity_mut(new.entity) else {
                continue;
            };
            if new.light != old.light {
                if let Some(mut light) = entity.get_mut::<PointLight>() {
                    *light = new.light;
                }
                // A colour picked by hand stops the cycle that would overwrite it.
                if new.light.color != old.light.color && new.cycling {
                    stop_cycle(&mut entity);
                }
            }
            if new.cycling != old.cycling {
                if new.cycling {
                    if let Some(StashedColorCycle(cycle)) = entity.take::<StashedColorCycle>() {
                        entity.insert(cycle);
                    } else {
                        entity.insert(ColorCycle::half_sine([0.0, 2.0, 4.0]));
                    }
                } else {
                    stop_cycle(&mut entity);
                }
            }
            if new.orbit != old.orbit
                && let Some(orbit) = new.orbit
            {
                entity.insert(orbit);
            }
        }
        for (new, old) in self.spheres.iter().zip(&before.spheres) {
            let Ok(mut entity) = world.get_entity_mut(new.entity) else {
                continue;
            };
            if new.sphere != old.sphere {
                entity.insert(new.sphere);
            }
            if new.material != old.material {
                entity.insert(new.material);
            }
        }
    }
}

fn stop_cycle(entity: &mut EntityWorldMut<'_>) {
    if let Some(cycle) = entity.take::<ColorCycle>() {
        entity.insert(StashedColorCycle(cycle));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine::App;
    use engine::core::CorePlugin;
    use engine::core::scene::spawn_default_scene;
    use engine::core::spawner::Spawned;
    use glam::Vec3;

    fn app() -> App {
        let mut app = App::new();
        app.add_plugin(CorePlugin);
        app.world.init_resource::<RenderSettings>();
        spawn_default_scene(&mut app.world);
        app.update();
        app
    }

    fn edit(app: &mut App, change: impl FnOnce(&mut SceneControls)) {
        let before = SceneControls::read(&mut app.world);
        let mut after = before.clone();
        change(&mut after);
        after.write(&before, &mut app.world);
        app.update();
    }

    #[test]
    fn ripple_and_shadow_controls_reach_their_resources() {
        let mut app = app();
        edit(&mut app, |c| {
            c.ripple.amplitude = 0.25;
            c.ripple.noise = engine::core::components::NoiseKind::SeedHash;
            c.shadow.map_size = 2048;
            c.shadow.filter = engine::core::components::ShadowFilter::Pcf5x5;
            c.msaa = 1;
        });
        let ripple = app.world.resource::<Ripple>();
        assert_eq!(ripple.amplitude, 0.25);
        assert_eq!(ripple.noise, engine::core::components::NoiseKind::SeedHash);
        let shadow = app.world.resource::<ShadowSettings>();
        assert_eq!(shadow.map_size, 2048);
        assert_eq!(shadow.filter, engine::core::components::ShadowFilter::Pcf5x5);
        assert_eq!(app.world.resource::<RenderSettings>().msaa, 1);
    }

    #[test]
    fn light_controls_reach_the_light_and_its_orbit() {
        let mut app = app();
        let first = SceneControls::read(&mut app.world).lights[0].entity;
        edit(&mut app, |c| {
            let l = &mut c.lights[0];
            l.light.intensity = 1.5;
            l.light.casts_shadow = false;
            l.light.color = Vec3::new(0.0, 1.0, 0.0);
            if let Some(o) = l.orbit.as_mut() {
                o.radius = 7.0;
                o.height = 2.0;
            }
        });
        let light = app.world.get::<PointLight>(first).expect("light");
        assert_eq!(light.intensity, 1.5);
        assert!(!light.casts_shadow);
        // The picked colour survives the update: its cycle was stopped, not overwriting it.
        assert_eq!(light.color, Vec3::new(0.0, 1.0, 0.0));
        assert!(app.world.get::<ColorCycle>(first).is_none());
        let orbit = app.world.get::<Orbit>(first).expect("orbit");
        assert_eq!((orbit.radius, orbit.height), (7.0, 2.0));
        let position = app
            .world
            .get::<engine::core::components::GlobalTransform>(first)
            .expect("transform");
        let horizontal = position.translation() - Vec3::new(orbit.centre.x, position.translation().y, orbit.centre.z);
        assert!(
            (horizontal.length() - 7.0).abs() < 1e-4,
            "orbit radius {}",
            horizontal.length()
        );

        edit(&mut app, |c| c.lights[0].cycling = true);
        assert!(app.world.get::<ColorCycle>(first).is_some(), "cycle restored");
    }

    #[test]
    fn sphere_controls_reach_sphere_and_material() {
        let mut app = app();
        let sphere = SceneControls::read(&mut app.world).spheres[0].entity;
        edit(&mut app, |c| {
            c.spheres[0].sphere.radius = 2.0;
            c.spheres[0].sphere.lat_bands = 64;
            c.spheres[0].material.roughness = 0.9;
            c.spheres[0].material.metallic = 1.0;
        });
        let s = app.world.get::<Sphere>(sphere).expect("sphere");
        assert_eq!((s.radius, s.lat_bands), (2.0, 64));
        let m = app.world.get::<Material>(sphere).expect("material");
        assert_eq!((m.roughness, m.metallic), (0.9, 1.0));
    }

    #[test]
    fn an_untouched_panel_changes_nothing() {
        let mut app = app();
        let ticks = |world: &mut World| {
            let mut t = vec![
                world.resource_ref::<Ripple>().last_changed(),
                world.resource_ref::<ShadowSettings>().last_changed(),
                world.resource_ref::<RenderSettings>().last_changed(),
            ];
            let entities: Vec<Entity> = world.query_filtered::<Entity, With<PointLight>>().iter(world).collect();
            for e in entities {
                t.push(world.entity(e).get_ref::<PointLight>().expect("light").last_changed());
            }
            let entities: Vec<Entity> = world.query_filtered::<Entity, With<Sphere>>().iter(world).collect();
            for e in entities {
                t.push(world.entity(e).get_ref::<Sphere>().expect("sphere").last_changed());
                t.push(world.entity(e).get_ref::<Material>().expect("material").last_changed());
            }
            t
        };
        let before_ticks = ticks(&mut app.world);
        let clock_paused = app.world.resource::<Clock>().is_paused();
        let before = SceneControls::read(&mut app.world);
        before.clone().write(&before, &mut app.world);
        assert_eq!(ticks(&mut app.world), before_ticks);
        assert_eq!(app.world.resource::<Clock>().is_paused(), clock_paused);
    }

    #[test]
    fn time_scale_pause_and_step_reach_the_clock() {
        let mut app = app();
        edit(&mut app, |c| c.paused = true);
        assert!(app.world.resource::<Clock>().is_paused());
        let t = app.world.resource::<Time>().seconds;
        apply(&mut app.world, Command::StepFrame);
        app.update();
        assert_eq!(app.world.resource::<Time>().seconds, t + STEP_SECONDS);
        edit(&mut app, |c| {
            c.time_scale = 3.0;
            c.paused = false;
        });
        match *app.world.resource::<Clock>() {
            Clock::Real { scale, offset, .. } => {
                assert_eq!(scale, 3.0);
                assert_eq!(offset, t + STEP_SECONDS);
            }
            other => panic!("expected a real clock, got {other:?}"),
        }
    }

    #[test]
    fn spawn_and_remove_commands_add_and_remove_a_sphere() {
        let mut app = app();
        let count = |app: &mut App| app.world.query::<&Sphere>().iter(&app.world).count();
        let before = count(&mut app);
        apply(&mut app.world, Command::SpawnSphere);
        apply(&mut app.world, Command::SpawnSphere);
        app.update();
        assert_eq!(count(&mut app), before + 2);
        let spawned: Vec<u32> = app.world.query::<&Spawned>().iter(&app.world).map(|s| s.0).collect();
        assert_eq!(spawned.len(), 2);
        apply(&mut app.world, Command::RemoveSphere);
        app.update();
        assert_eq!(count(&mut app), before + 1);
        // Removing more than were spawned never touches the scene's own sphere.
        for _ in 0..3 {
            apply(&mut app.world, Command::RemoveSphere);
        }
        app.update();
        assert_eq!(count(&mut app), before);
    }

    #[test]
    fn keys_map_to_commands() {
        use winit::keyboard::{Key, NamedKey, SmolStr};
        let ch = |s: &str| Key::Character(SmolStr::new(s));
        assert_eq!(
            Command::from_key(&Key::Named(NamedKey::Space)),
            Some(Command::TogglePause)
        );
        assert_eq!(Command::from_key(&Key::Named(NamedKey::F12)), Some(Command::Screenshot));
        assert_eq!(Command::from_key(&Key::Named(NamedKey::Escape)), Some(Command::Quit));
        assert_eq!(Command::from_key(&ch(".")), Some(Command::StepFrame));
        assert_eq!(Command::from_key(&ch("f")), Some(Command::ToggleFullscreen));
        assert_eq!(Command::from_key(&ch("H")), Some(Command::TogglePanel));
        assert_eq!(Command::from_key(&ch("r")), Some(Command::ResetCamera));
        assert_eq!(Command::from_key(&ch("n")), Some(Command::SpawnSphere));
        assert_eq!(Command::from_key(&ch("x")), None);
    }
}
