//! Run time against error: the quality knobs ([`Quality`]), a GPU frame of a
//! scene with the masks the metrics need, its comparison with the
//! [`crate::lab::reference`] ground truth ([`compare`]), and the GPU time of a
//! configuration ([`gpu_time`]).
//!
//! The masks come from extra renders of the same scene, not from the frame's
//! colours: the silhouette from a render where every sphere is white and
//! lit only by ambient 1 and everything else is black (its pixels are the MSAA
//! coverage, compared with the truth's as areas, [`metrics::area_iou`]), the cast shadows from one render per light with ambient 0 and
//! shadow factor 0, with and without the casters (a pixel the casters darken
//! below half is in their shadow).

use bevy_ecs::prelude::*;
use glam::{DVec3, Vec3};

use crate::core::components::*;
use crate::core::mesh::sphere_error_bound;
use crate::core::motion::ColorCycle;
use crate::error::EngineError;
use crate::headless::{HeadlessOptions, HeadlessRenderer};
use crate::lab::reference::metrics::{self, Flip};
use crate::lab::reference::{ReferenceFrame, ReferenceScene};
use crate::render::capture::CapturePixels;
use crate::render::context::GpuContext;
use crate::render::draw_list::{DrawList, MeshKey};
pub use crate::render::quality::Quality;

/// Every error metric of one frame against the truth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Comparison {
    /// FLIP mean.
    pub flip_mean: f64,
    /// FLIP 99th percentile.
    pub flip_p99: f64,
    /// RMSE of linear RGB.
    pub rmse: f64,
    /// IoU of the sphere silhouettes as areas: Σ min / Σ max of each pixel's
    /// coverage (the GPU's MSAA samples, the truth's stratified ones).
    pub silhouette_iou: f64,
    /// IoU of the cast-shadow regions on the receivers.
    pub shadow_iou: f64,
    /// The mesh's measured radial error, world units (sphere of the scene's first radius).
    pub mesh_error: f64,
    /// The closed form r(1 − cos(√2·π/n)).
    pub mesh_bound: f64,
}

/// The images behind a comparison, for failure reports and the README.
pub struct ComparisonImages {
    /// The GPU frame, sRGB.
    pub gpu: image::RgbImage,
    /// The truth, sRGB.
    pub reference: image::RgbImage,
    /// FLIP's error map.
    pub flip: image::RgbImage,
}

/// A scene builder: spawns the scene into a fresh World.
pub type SceneSetup<'a> = &'a dyn Fn(&mut World);

/// A float-target renderer of `setup`'s scene at `quality` (what the metrics read).
fn renderer(
    ctx: &GpuContext,
    width: u32,
    height: u32,
    quality: &Quality,
    setup: SceneSetup,
) -> Result<HeadlessRenderer, EngineError> {
    renderer_in(ctx, (width, height), wgpu::TextureFormat::Rgba16Float, quality, setup)
}

fn renderer_in(
    ctx: &GpuContext,
    (width, height): (u32, u32),
    format: wgpu::TextureFormat,
    quality: &Quality,
    setup: SceneSetup,
) -> Result<HeadlessRenderer, EngineError> {
    let mut r = HeadlessRenderer::with_context(
        ctx.clone(),
        HeadlessOptions {
            width,
            height,
            format,
            msaa: quality.msaa,
        },
    )?;
    setup(r.world());
    quality.apply(r.world());
    Ok(r)
}

fn linear(pixels: CapturePixels) -> Result<Vec<[f32; 4]>, EngineError> {
    match pixels {
        CapturePixels::LinearF32(px) => Ok(px),
        CapturePixels::Rgba8(_) => Err(EngineError::Readback("expected a float capture".into())),
    }
}

/// A GPU frame in linear RGBA with its silhouette and cast-shadow masks.
struct GpuFrame {
    linear: Vec<[f32; 4]>,
    /// How the first sphere was drawn: the latitude bands of its mesh (LOD
    /// may lower them), or `None` when it was drawn exactly.
    drawn_bands: Option<Option<u32>>,
    /// Each pixel's sphere coverage, 0 to 1 (the MSAA samples that hit).
    coverage: Vec<f64>,
    shadow: Vec<bool>,
}

/// Renders `setup`'s scene at `time` with `quality`: the frame and its two masks.
fn gpu_frame(
    ctx: &GpuContext,
    (width, height): (u32, u32),
    time: f64,
    quality: &Quality,
    setup: SceneSetup,
) -> Result<GpuFrame, EngineError> {
    let mut r = renderer(ctx, width, height, quality, setup)?;
    let frame = linear(r.render_at(time)?.pixels)?;
    let drawn_bands = r
        .world()
        .resource::<DrawList>()
        .items
        .iter()
        .find_map(|d| match d.mesh {
            MeshKey::Sphere { lat, .. } => Some(Some(lat)),
            MeshKey::SphereExact => Some(None),
            MeshKey::Plane { .. } => None,
        });

    // Silhouette: white spheres under ambient 1, everything else black.
    let mut r = renderer(ctx, width, height, quality, setup)?;
    {
        let w = r.world();
        let lights = w.query::<&PointLight>().iter(w).count().max(1) as f32;
        let cycles: Vec<Entity> = w.query_filtered::<Entity, With<ColorCycle>>().iter(w).collect();
        for e in cycles {
            w.entity_mut(e).remove::<ColorCycle>();
        }
        for mut l in w.query::<&mut PointLight>().iter_mut(w) {
            l.color = Vec3::ONE;
            l.intensity = 0.0;
            l.ambient = 1.0 / lights;
        }
        for (mut m, sphere) in w.query::<(&mut Material, Option<&Sphere>)>().iter_mut(w) {
            m.base_color = if sphere.is_some() { Vec3::ONE } else { Vec3::ZERO };
            m.ripple = false;
        }
        *w.resource_mut::<ClearColor>() = ClearColor(Vec3::ZERO);
    }
    let coverage: Vec<f64> = linear(r.render_at(time)?.pixels)?
        .iter()
        .map(|p| f64::from(p[0]).clamp(0.0, 1.0))
        .collect();
    let silhouette: Vec<bool> = coverage.iter().map(|c| *c >= 0.5).collect();

    // Cast shadows: per light, alone, ambient 0, factor 0; with and without casters.
    let mut shadow = vec![false; silhouette.len()];
    let light_count = {
        let mut r = renderer(ctx, width, height, quality, setup)?;
        let w = r.world();
        w.query::<&PointLight>().iter(w).count()
    };
    for k in 0..light_count {
        let mut pair = Vec::new();
        for keep_casters in [true, false] {
            let mut r = renderer(ctx, width, height, quality, setup)?;
            {
                let w = r.world();
                let mut lights: Vec<Entity> = w.query_filtered::<Entity, With<PointLight>>().iter(w).collect();
                lights.sort();
                for (i, e) in lights.into_iter().enumerate() {
                    if let Some(mut l) = w.get_mut::<PointLight>(e) {
                        l.ambient = 0.0;
                        if i != k {
                            l.intensity = 0.0;
                        }
                    }
                }
                w.resource_mut::<ShadowSettings>().factor = 0.0;
                if !keep_casters {
                    let casters: Vec<Entity> = w.query_filtered::<Entity, With<ShadowCaster>>().iter(w).collect();
                    for e in casters {
                        w.entity_mut(e).remove::<ShadowCaster>();
                    }
                }
            }
            pair.push(linear(r.render_at(time)?.pixels)?);
        }
        let luminance = |p: &[f32; 4]| 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
        for (i, (with, without)) in pair[0].iter().zip(&pair[1]).enumerate() {
            let lit = luminance(without);
            if !silhouette[i] && lit > 1e-4 && luminance(with) < 0.5 * lit {
                shadow[i] = true;
            }
        }
    }
    Ok(GpuFrame {
        linear: frame,
        drawn_bands,
        coverage,
        shadow,
    })
}

/// Renders the truth for the scene `setup` builds, at `time`, with `n × n` samples a pixel.
pub fn reference_frame(
    ctx: &GpuContext,
    (width, height): (u32, u32),
    time: f64,
    n: u32,
    setup: SceneSetup,
) -> Result<ReferenceFrame, EngineError> {
    let mut r = renderer(ctx, 16, 16, &Quality::engine_default(), setup)?;
    r.set_time(time)?;
    let truth =
        ReferenceScene::from_world(r.world()).ok_or_else(|| EngineError::Readback("the scene has no camera".into()))?;
    Ok(truth.render(width, height, n))
}

/// Compares a GPU frame of `setup` at `time` with `quality` against `truth`
/// (rendered with [`reference_frame`] at the same size and time).
pub fn compare(
    ctx: &GpuContext,
    truth: &ReferenceFrame,
    time: f64,
    quality: &Quality,
    setup: SceneSetup,
) -> Result<(Comparison, ComparisonImages), EngineError> {
    let (w, h) = (truth.width, truth.height);
    let GpuFrame {
        linear: frame,
        drawn_bands,
        coverage,
        shadow,
    } = gpu_frame(ctx, (w, h), time, quality, setup)?;
    let reference_srgb = metrics::srgb_image(w, h, &truth.color);
    let gpu_linear: Vec<DVec3> = frame
        .iter()
        .map(|p| DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    let gpu_srgb = metrics::srgb_image(w, h, &gpu_linear);
    let Flip { mean, p99, map } = metrics::flip(&reference_srgb, &gpu_srgb);
    let truth_coverage: Vec<f64> = truth.info.iter().map(|i| i.sphere).collect();
    let truth_shadow: Vec<bool> = truth.info.iter().map(|i| i.cast_shadow >= 0.5).collect();
    let radius = {
        let mut r = renderer(ctx, 16, 16, quality, setup)?;
        let world = r.world();
        world.query::<&Sphere>().iter(world).next().map_or(1.0, |s| s.radius)
    };
    // An exact sphere has no tessellation: its surface is the sphere's own
    // equation, so its mesh error and bound are 0 (what f32 rounding leaves
    // shows in the silhouette IoU and FLIP).
    let (mesh_error, mesh_bound) = match drawn_bands.unwrap_or(Some(quality.bands)) {
        Some(bands) => {
            let sphere = Sphere::new(radius, bands, bands)?;
            (metrics::mesh_radial_error(&sphere)?, sphere_error_bound(radius, bands))
        }
        None => (0.0, 0.0),
    };
    Ok((
        Comparison {
            flip_mean: mean,
            flip_p99: p99,
            rmse: metrics::rmse(&truth.color, &frame),
            silhouette_iou: metrics::area_iou(&truth_coverage, &coverage),
            shadow_iou: metrics::iou(&truth_shadow, &shadow),
            mesh_error,
            mesh_bound,
        },
        ComparisonImages {
            gpu: gpu_srgb,
            reference: reference_srgb,
            flip: map,
        },
    ))
}

/// FLIP mean of one GPU frame of `setup` at `time` with `quality` against
/// `truth` (same size and time): the one metric a calibration needs, from
/// one render instead of [`compare`]'s masks.
pub fn flip_mean(
    ctx: &GpuContext,
    truth: &ReferenceFrame,
    time: f64,
    quality: &Quality,
    setup: SceneSetup,
) -> Result<f64, EngineError> {
    let (w, h) = (truth.width, truth.height);
    let mut r = renderer(ctx, w, h, quality, setup)?;
    let frame = linear(r.render_at(time)?.pixels)?;
    let gpu: Vec<DVec3> = frame
        .iter()
        .map(|p| DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    let reference_srgb = metrics::srgb_image(w, h, &truth.color);
    Ok(metrics::flip(&reference_srgb, &metrics::srgb_image(w, h, &gpu)).mean)
}

/// The configurations as this adapter runs them: a sample count it lacks
/// falls back to the next lower one (for the float target the metrics read),
/// and configurations that become equal are kept once, in their first place.
pub fn as_run(ctx: &GpuContext, list: impl IntoIterator<Item = Quality>) -> Vec<Quality> {
    let format = wgpu::TextureFormat::Rgba16Float;
    let mut seen = std::collections::HashSet::new();
    list.into_iter()
        .map(|q| Quality {
            msaa: crate::render::lit::effective_samples(ctx, format, q.msaa),
            ..q
        })
        .filter(|q| seen.insert(*q))
        .collect()
}

/// How a frame time was measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum TimeSource {
    /// The sum of the passes' GPU timestamps.
    GpuTimestamps,
    /// CPU wall time of render and wait (no timestamp queries here).
    CpuWall,
}

/// Mean GPU milliseconds per frame of `setup`'s animated scene at `quality`
/// over `frames` frames (see [`crate::lab::perf::measure`]), in the final sRGB
/// output format; CPU wall time per frame where the adapter has no timestamps.
pub fn gpu_time(
    ctx: &GpuContext,
    size: (u32, u32),
    quality: &Quality,
    frames: u32,
    setup: SceneSetup,
) -> Result<(f64, TimeSource), EngineError> {
    let scene = |w: &mut World| {
        setup(w);
        quality.apply(w);
    };
    let cost = crate::lab::perf::measure(ctx, size, quality.msaa, frames, &scene)?;
    Ok(match cost.gpu_ms {
        Some(ms) => (ms, TimeSource::GpuTimestamps),
        None => (1e3 / cost.fps, TimeSource::CpuWall),
    })
}
