//! How a frame runs: the [`RenderSet`]s of the [`Render`] schedule and the
//! [`PrepareSet`]s inside `Prepare`, each configured once and chained, and the
//! systems that frame the passes — find out whether the frame is needed,
//! begin it, submit it, add up what it did and close it.
//!
//! The flow is one way. In [`RenderSet::Need`] every feature says whether it
//! needs the frame ([`FrameNeed`]); [`detect_changes`] speaks for the scene.
//! [`begin_frame`] opens an encoder only then. Prepare systems each write
//! their own resource from the ones before them; passes record; systems send
//! what they did as [`Work`] messages and [`gather_stats`] alone writes
//! [`FrameStats`].

use bevy_ecs::message::Messages;
use bevy_ecs::prelude::*;

use super::context::GpuContext;
use super::data::{
    CommandSplit, FrameCount, FrameEncoder, FrameNeed, FrameStats, FrameTarget, LastSubmission, NeedReason,
    RenderSettings, SubmitCpu, Work,
};
use crate::app::{App, Plugin, Render};
use crate::core::components::*;
use crate::core::time::Time;

/// The order of a frame. Configured once, chained; systems join with `.in_set`.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RenderSet {
    /// Each feature raises the frame's need: the scene ([`detect_changes`]),
    /// a capture, the overlay, level of detail, the compute job, a window.
    Need,
    /// The encoder (only when the frame records), timestamp slots, and the
    /// target of this frame (a window acquires its surface texture here).
    Begin,
    /// Components → `Gpu*` uploads, targets, pipelines, bind groups, in [`PrepareSet`] order.
    Prepare,
    /// The GPU's occlusion test of exact spheres, before any pass draws them.
    Cull,
    /// One depth pass per shadow map.
    Shadow,
    /// The lit ripple pass into the frame's output.
    Lit,
    /// UI drawn over the output (the window's egui panel), when added.
    Overlay,
    /// The compute job, when its inputs are new.
    Compute,
    /// Copies for readback, recorded after every pass: the frame's pixels
    /// when asked, the timestamps.
    Copy,
    /// `queue.submit`.
    Submit,
    /// A window presents its surface texture.
    Present,
    /// Collect readbacks: poll; wait only for a requested capture.
    Readback,
    /// Add up the frame's work into [`FrameStats`] and close the frame.
    Finish,
}

/// The order inside [`RenderSet::Prepare`]. Each step reads what the steps
/// before it wrote and writes only its own resources.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PrepareSet {
    /// The camera used this frame, its matrices and frustum, the view uniform.
    Camera,
    /// The draw list (culling, level of detail), the objects buffer, the meshes.
    Objects,
    /// The lights uniform and which lights get a shadow map.
    Lights,
    /// Instanced draws per pass and the instance buffer.
    Batches,
    /// Shadow maps, the lit pass's targets and pipelines.
    Targets,
    /// Bind groups over the buffers and textures of the steps before.
    BindGroups,
}

/// Run condition: the frame draws.
pub fn frame_drawn(need: Res<FrameNeed>) -> bool {
    need.drawing()
}

/// Configures the sets and adds the frame's own systems.
pub struct SchedulePlugin;

impl Plugin for SchedulePlugin {
    fn build(&self, app: &mut App) {
        app.edit_schedule(Render, |s| {
            s.configure_sets(
                (
                    RenderSet::Need,
                    RenderSet::Begin,
                    RenderSet::Prepare,
                    RenderSet::Cull,
                    RenderSet::Shadow,
                    RenderSet::Lit,
                    RenderSet::Overlay,
                    RenderSet::Compute,
                    RenderSet::Copy,
                    RenderSet::Submit,
                    RenderSet::Present,
                    RenderSet::Readback,
                    RenderSet::Finish,
                )
                    .chain(),
            );
            s.configure_sets(
                (
                    PrepareSet::Camera,
                    PrepareSet::Objects,
                    PrepareSet::Lights,
                    PrepareSet::Batches,
                    PrepareSet::Targets,
                    PrepareSet::BindGroups,
                )
                    .chain()
                    .in_set(RenderSet::Prepare)
                    .run_if(frame_drawn),
            );
        });
        app.world.init_resource::<RenderSettings>();
        app.world.init_resource::<FrameNeed>();
        app.world.init_resource::<FrameCount>();
        app.world.init_resource::<FrameEncoder>();
        app.world.init_resource::<CommandSplit>();
        app.world.init_resource::<FrameStats>();
        app.world.init_resource::<LastSubmission>();
        app.world.init_resource::<SubmitCpu>();
        app.world.init_resource::<Messages<Work>>();
        // Work messages are summed and needs are OR-ed: in what order systems
        // send or raise them does not matter, so those conflicts are no
        // ambiguity. Nothing reads the need before `Begin`, nor the messages
        // before `Finish`.
        app.world.allow_ambiguous_resource::<Messages<Work>>();
        app.world.allow_ambiguous_resource::<FrameNeed>();
        app.add_systems(Render, detect_changes.in_set(RenderSet::Need));
        app.add_systems(Render, begin_frame.in_set(RenderSet::Begin));
        app.add_systems(Render, submit_frame.in_set(RenderSet::Submit));
        app.add_systems(Render, (gather_stats, finish_frame).chain().in_set(RenderSet::Finish));
    }
}

/// Everything the picture depends on that lives in components.
type Visual = Or<(
    Changed<GlobalTransform>,
    Changed<Sphere>,
    Changed<Plane>,
    Changed<Material>,
    Changed<PointLight>,
    Changed<Camera>,
    Changed<ShadowCaster>,
)>;

/// Components whose removal changes the picture.
#[derive(bevy_ecs::system::SystemParam)]
pub struct Removals<'w, 's> {
    spheres: RemovedComponents<'w, 's, Sphere>,
    planes: RemovedComponents<'w, 's, Plane>,
    lights: RemovedComponents<'w, 's, PointLight>,
    cameras: RemovedComponents<'w, 's, Camera>,
    casters: RemovedComponents<'w, 's, ShadowCaster>,
}

impl Removals<'_, '_> {
    fn any(&mut self) -> bool {
        // Read every reader, so none carries old removals into the next frame.
        let counts = [
            self.spheres.read().count(),
            self.planes.read().count(),
            self.lights.read().count(),
            self.cameras.read().count(),
            self.casters.read().count(),
        ];
        counts.iter().any(|&n| n > 0)
    }
}

/// The scene's resources the picture depends on.
#[derive(bevy_ecs::system::SystemParam)]
pub struct SceneResources<'w> {
    time: Res<'w, Time>,
    ripple: Res<'w, Ripple>,
    shadow: Res<'w, ShadowSettings>,
    clear: Res<'w, ClearColor>,
    sphere_mode: Res<'w, SphereMode>,
}

/// The scene's part of the need: a frame is drawn when anything that affects
/// the picture changed since this system last ran (once per frame, at its
/// start), or when the render settings or the target's shape did. Time alone
/// changes the picture only through the ripple. Features raise their own needs.
pub fn detect_changes(
    changed: Query<(), Visual>,
    mut removed: Removals,
    scene: SceneResources,
    settings: Res<RenderSettings>,
    target: Res<FrameTarget>,
    mut need: ResMut<FrameNeed>,
    mut last_time: Local<Option<f64>>,
) {
    let time_matters = scene.ripple.amplitude != 0.0 && *last_time != Some(scene.time.seconds);
    *last_time = Some(scene.time.seconds);
    let removed = removed.any();
    if removed
        || !changed.is_empty()
        || time_matters
        || scene.ripple.is_changed()
        || scene.shadow.is_changed()
        || scene.clear.is_changed()
        || scene.sphere_mode.is_changed()
    {
        need.draw(NeedReason::Scene);
    }
    if settings.is_changed() || target.is_changed() {
        need.draw(NeedReason::Settings);
    }
    if settings.skip.forced() {
        need.draw(NeedReason::Forced);
    }
}

/// Starts a frame: its number, and a fresh encoder when it records anything
/// (split into command buffers as [`CommandSplit`] says).
pub fn begin_frame(
    ctx: Res<GpuContext>,
    need: Res<FrameNeed>,
    split: Res<CommandSplit>,
    mut count: ResMut<FrameCount>,
    mut encoder: ResMut<FrameEncoder>,
) {
    count.0 += 1;
    encoder.take();
    if need.recording() {
        encoder.begin(&ctx.device, *split);
    }
}

/// Submits the frame's commands, if it recorded any, in one submit, and
/// times the two halves of that ([`SubmitCpu`]). Several encoders
/// ([`CommandSplit::ByPart`]) are finished side by side on the engine's
/// pool. The CPU does not wait here.
pub fn submit_frame(
    ctx: Res<GpuContext>,
    mut encoder: ResMut<FrameEncoder>,
    mut last: ResMut<LastSubmission>,
    mut cpu: ResMut<SubmitCpu>,
    mut work: MessageWriter<Work>,
) {
    *cpu = SubmitCpu::default();
    let encoders = encoder.take();
    let count = encoders.len() as u32;
    last.0 = (count > 0).then(|| {
        let timed = |encoder: wgpu::CommandEncoder| {
            let t = std::time::Instant::now();
            (encoder.finish(), t.elapsed())
        };
        let t0 = std::time::Instant::now();
        let finished = if count == 1 {
            encoders.into_iter().map(timed).collect()
        } else {
            crate::fork_join::global().map(encoders, timed)
        };
        let t1 = std::time::Instant::now();
        let mut finish_each = [std::time::Duration::ZERO; 3];
        for (each, (_, took)) in finish_each.iter_mut().zip(&finished) {
            *each = *took;
        }
        let index = ctx.queue.submit(finished.into_iter().map(|(commands, _)| commands));
        let t2 = std::time::Instant::now();
        *cpu = SubmitCpu {
            finish: t1 - t0,
            finish_each,
            submit: t2 - t1,
            after: std::time::Duration::ZERO,
            submitted: Some(t2),
        };
        index
    });
    if last.0.is_some() {
        work.write(Work {
            submits: 1,
            command_buffers: count,
            ..Work::default()
        });
    }
}

/// Adds up the frame's [`Work`] messages into [`FrameStats`]: the one writer of it.
/// Work done between frames (a caller waiting for the compute job) counts
/// in the frame after it.
pub fn gather_stats(count: Res<FrameCount>, mut messages: ResMut<Messages<Work>>, mut stats: ResMut<FrameStats>) {
    let mut work = Work::default();
    for w in messages.drain() {
        work += w;
    }
    *stats = FrameStats { frame: count.0, work };
}

/// After the frame: nothing is needed until something says so. Closes
/// [`SubmitCpu::after`].
pub fn finish_frame(mut need: ResMut<FrameNeed>, mut cpu: ResMut<SubmitCpu>) {
    need.finish();
    if let Some(submitted) = cpu.submitted.take() {
        cpu.after = submitted.elapsed();
    }
}
