//! The quality knobs as one value, [`Quality`]: what `bench accuracy` sweeps,
//! what a frame-budget frontier lists, and what the budget controller
//! switches between. [`Quality::apply`] writes them into a world.

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use super::data::RenderSettings;
use super::lod::LodSettings;
use crate::core::components::{ShadowFilter, ShadowSettings, Sphere, SphereMode};

/// The knobs that trade time for error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Quality {
    /// Latitude and longitude bands of every sphere.
    pub bands: u32,
    /// Shadow map side.
    pub map_size: u32,
    /// Shadow filter.
    pub filter: ShadowFilter,
    /// MSAA samples requested.
    pub msaa: u32,
    /// Level of detail at its default 0.5 px: `bands` is then the most a
    /// sphere gets, and fewer are drawn where they are within the budget.
    pub lod: bool,
    /// How spheres are drawn: meshes of `bands` (with `lod`), or exactly
    /// (`bands` and `lod` then only matter for a sphere that falls back to its mesh).
    pub mode: SphereMode,
    /// The lit pass's size, percent of the output's per side (25 to 100),
    /// upscaled to the output ([`RenderSettings::render_scale`]).
    #[serde(default = "full_scale")]
    pub scale: u32,
}

fn full_scale() -> u32 {
    100
}

impl Quality {
    /// The original program's settings: 40 × 40 bands, 8× MSAA, a 1024² map (one hardware tap).
    pub const ORIGINAL: Quality = Quality {
        bands: 40,
        map_size: 1024,
        filter: ShadowFilter::Hardware2x2,
        msaa: 8,
        lod: false,
        mode: SphereMode::Mesh,
        scale: 100,
    };

    /// The engine's defaults: the scene's bands and the default shadow and render settings.
    pub fn engine_default() -> Self {
        Quality {
            bands: crate::core::scene::DEFAULT_SPHERE_BANDS,
            map_size: ShadowSettings::default().map_size,
            filter: ShadowSettings::default().filter,
            msaa: RenderSettings::default().msaa,
            lod: LodSettings::default().enabled(),
            mode: SphereMode::default(),
            scale: 100,
        }
    }

    /// Exact spheres, with the other knobs of `self`.
    pub fn exact(self) -> Self {
        Quality {
            mode: SphereMode::Exact,
            ..self
        }
    }

    /// The render scale as a fraction.
    pub fn scale_fraction(&self) -> f32 {
        self.scale.clamp(25, 100) as f32 / 100.0
    }

    /// Sets the knobs in `world`: every sphere's bands, the shadow settings,
    /// MSAA, render scale, level of detail, the sphere mode. A resource is
    /// written only where its value changes, so an unchanged knob is not a
    /// change of the picture.
    pub fn apply(&self, world: &mut World) {
        for mut sphere in world.query::<&mut Sphere>().iter_mut(world) {
            if (sphere.lat_bands, sphere.lon_bands) != (self.bands, self.bands) {
                sphere.lat_bands = self.bands;
                sphere.lon_bands = self.bands;
            }
        }
        if let Some(mut shadow) = world.get_resource_mut::<ShadowSettings>()
            && (shadow.map_size, shadow.filter) != (self.map_size, self.filter)
        {
            shadow.map_size = self.map_size;
            shadow.filter = self.filter;
        }
        let (msaa, scale) = (self.msaa, self.scale_fraction());
        if let Some(mut settings) = world.get_resource_mut::<RenderSettings>()
            && (settings.msaa, settings.render_scale) != (msaa, scale)
        {
            settings.msaa = msaa;
            settings.render_scale = scale;
        }
        let lod = if self.lod {
            LodSettings::default()
        } else {
            LodSettings::OFF
        };
        if world.get_resource::<LodSettings>() != Some(&lod) {
            world.insert_resource(lod);
        }
        if world.get_resource::<SphereMode>() != Some(&self.mode) {
            world.insert_resource(self.mode);
        }
    }

    /// A compact label: `bands 40 · map 1024 · hardware 2×2 · 4× MSAA`,
    /// `… · LOD` with LOD, `… · 50 %` below full scale; `exact · map 1024 · …`
    /// for exact spheres.
    pub fn label(&self) -> String {
        let geometry = match self.mode {
            SphereMode::Mesh => format!("bands {}", self.bands),
            SphereMode::Exact => "exact".to_owned(),
        };
        format!(
            "{geometry} · map {} · {} · {}× MSAA{}{}",
            self.map_size,
            self.filter.label(),
            self.msaa,
            if self.lod && self.mode == SphereMode::Mesh {
                " · LOD"
            } else {
                ""
            },
            if self.scale < 100 {
                format!(" · {} %", self.scale)
            } else {
                String::new()
            }
        )
    }
}
