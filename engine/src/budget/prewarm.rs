//! Pipelines of the other configurations, built ahead: on the first frame
//! under a budget (and again if the output format changes) the lit
//! pipelines of every point of the frontier (each ripple variant, each
//! geometry the point can draw) and, below full render scale, the upscale
//! pipeline are created, so no switch, to a neighbour or further, compiles
//! anything. A frontier has at most a few dozen points, sharing most keys
//! (the sample count, the shadow filter): lavapipe builds them in well under
//! a second.

use bevy_ecs::prelude::*;

use super::BudgetStatus;
use super::frontier::Frontier;
use crate::core::components::{Ripple, SphereMode};
use crate::render::context::GpuContext;
use crate::render::data::{FrameTarget, Work};
use crate::render::lit::{LitKey, LitPipelines, effective_samples};
use crate::render::scale::UpscalePipelines;

/// Builds every point's pipelines when a budget starts or the output format changes.
pub fn prewarm_neighbours(
    (ctx, target, ripple): (Res<GpuContext>, Res<FrameTarget>, Res<Ripple>),
    (status, frontier): (Option<Res<BudgetStatus>>, Option<Res<Frontier>>),
    (mut lit, mut upscale): (ResMut<LitPipelines>, ResMut<UpscalePipelines>),
    // The frontier's length and the format the pipelines were built for.
    mut done_for: Local<Option<(usize, wgpu::TextureFormat)>>,
    mut work: MessageWriter<Work>,
) {
    // Only once a budget runs: the controller's first step writes the status.
    let (Some(_), Some(frontier)) = (status, frontier) else {
        return;
    };
    let at = (frontier.points.len(), target.format);
    if *done_for == Some(at) && !frontier.is_changed() {
        return;
    }
    *done_for = Some(at);
    let mut done = Work::default();
    for point in &frontier.points {
        let q = point.quality;
        let samples = effective_samples(&ctx, target.format, q.msaa);
        // An exact point still draws a sphere that crosses the near plane as a mesh.
        let geometries: &[bool] = if q.mode == SphereMode::Exact {
            &[true, false]
        } else {
            &[false]
        };
        for &exact in geometries {
            for variant in [false, true] {
                let key = LitKey {
                    format: target.format,
                    samples,
                    ripple: variant,
                    noise: ripple.noise,
                    shadow_filter: q.filter,
                    exact,
                };
                done.pipelines_created += u32::from(lit.ensure(&ctx, key));
            }
        }
        if q.scale < 100 {
            done.pipelines_created += u32::from(upscale.ensure(&ctx, target.format));
        }
    }
    done.send(&mut work);
}
