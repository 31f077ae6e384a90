//! The frame's plain data, shared by every render module and owned by none:
//! the settings, the target the frame renders into, the encoder the passes
//! record into, the frame's need, and what the frame did ([`Work`]).
//!
//! Nothing here runs a system, and this module imports no other render
//! module but the device ([`super::context`]): every feature depends on it,
//! it depends on no feature. How the data moves through a frame is
//! [`super::schedule`]'s business.

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use super::context::GpuContext;
use crate::error::{EngineError, SceneError};

/// Whether the engine skips work the frame doesn't need.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum SkipMode {
    /// Skip unchanged frames, unchanged uploads, culled draws, unneeded shadow
    /// maps and repeated dispatches; never wait for the GPU unless asked.
    #[default]
    WhenUnneeded,
    /// Everything every frame, as the original did: every pass, every upload,
    /// no culling, the dispatch and a CPU wait for its result. For comparison.
    Never,
}

impl SkipMode {
    /// Whether everything is done every frame.
    pub fn forced(self) -> bool {
        self == Self::Never
    }
}

/// How a pass starts whose merge triangle covers its whole target: a shadow
/// layer whose exact spheres' depths the disks rasterised in compute
/// ([`super::shadow_disks`]), a lit pass whose exact spheres the splats took
/// ([`super::lit_splats`]).
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MergeStart {
    /// The pass clears its target, then its merge writes what compute kept,
    /// through the depth test. Each texel is written twice. The
    /// default until the H200 call of 2026-12-24 20:23 measured
    /// [`MergeStart::Cover`] against it.
    Clear,
    /// No clear: the merge writes every texel or sample first, untested,
    /// what compute kept or what the clear would have left, and the pass
    /// loads and stores its target. Each texel is written once, where a
    /// clear costs about as much as a triangle over the target (a GPU with
    /// few fragment units). The default: on the H200, 10 000 spheres took
    /// 4.13–4.15 ms a frame against the clear's 5.21–5.23, the shadow pass
    /// 0.62 against 1.22 and the lit pass 1.60 against 2.16
    /// (docs/perf/merge-start.md).
    #[default]
    Cover,
}

impl MergeStart {
    /// Whether the merge stands in for the clear.
    pub fn covers(self) -> bool {
        self == Self::Cover
    }
}

/// Frame-wide render settings.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderSettings {
    /// Requested MSAA samples (1, 2, 4, 8); the adapter may give fewer.
    pub msaa: u32,
    /// Whether unneeded work is skipped.
    pub skip: SkipMode,
    /// The lit pass's size as a fraction of the output's, per side: below 1
    /// it renders into a smaller target that [`super::scale`] upscales.
    /// Clamped to [`RenderSettings::MIN_RENDER_SCALE`]..=1; NaN means 1.
    #[serde(default = "full_scale")]
    pub render_scale: f32,
}

fn full_scale() -> f32 {
    1.0
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            msaa: 4,
            skip: SkipMode::WhenUnneeded,
            render_scale: 1.0,
        }
    }
}

impl RenderSettings {
    /// The smallest render scale used: a quarter of each side.
    pub const MIN_RENDER_SCALE: f32 = 0.25;

    /// The render scale in use: clamped, NaN as 1.
    pub fn effective_scale(&self) -> f32 {
        if self.render_scale.is_nan() {
            1.0
        } else {
            self.render_scale.clamp(Self::MIN_RENDER_SCALE, 1.0)
        }
    }

    /// The lit pass's size for an output of `width × height`: each side
    /// scaled and rounded, at least 1.
    pub fn lit_size(&self, width: u32, height: u32) -> (u32, u32) {
        let s = self.effective_scale();
        if s >= 1.0 {
            return (width, height);
        }
        let side = |v: u32| ((v as f32 * s).round() as u32).clamp(1, v.max(1));
        (side(width), side(height))
    }
}

/// The texture this frame's lit pass resolves into: an offscreen texture
/// (headless) or the window's surface texture. Its size and format are part
/// of the picture (a change of either is a change of the frame); the texture
/// itself may be a new one every frame (a swapchain's) without being a change.
#[derive(Resource)]
pub struct FrameTarget {
    /// The texture (needed for readback); `None` until one is set.
    pub texture: Option<wgpu::Texture>,
    /// Its view.
    pub view: Option<wgpu::TextureView>,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Its format.
    pub format: wgpu::TextureFormat,
}

impl FrameTarget {
    /// A target of this size and format with no texture yet (a window's,
    /// before its first frame is acquired).
    pub fn unset(width: u32, height: u32, format: wgpu::TextureFormat) -> Self {
        Self {
            texture: None,
            view: None,
            width,
            height,
            format,
        }
    }

    /// An offscreen target of `width × height`, readable back.
    pub fn offscreen(
        ctx: &GpuContext,
        width: u32,
        height: u32,
        format: wgpu::TextureFormat,
    ) -> Result<Self, EngineError> {
        let max = u64::from(ctx.device.limits().max_texture_dimension_2d);
        SceneError::count("target.width", u64::from(width), 1, max)?;
        SceneError::count("target.height", u64::from(height), 1, max)?;
        let texture = ctx.allocating(&format!("creating the {width}×{height} {format:?} target"), || {
            ctx.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("offscreen target"),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        })?;
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Ok(Self {
            texture: Some(texture),
            view: Some(view),
            width,
            height,
            format,
        })
    }

    /// Width over height (1 for an empty target).
    pub fn aspect(&self) -> f32 {
        if self.height == 0 {
            1.0
        } else {
            self.width as f32 / self.height as f32
        }
    }

    /// Whether `self` has the size and format of `other`.
    pub fn same_shape(&self, width: u32, height: u32, format: wgpu::TextureFormat) -> bool {
        (self.width, self.height, self.format) == (width, height, format)
    }
}

/// The lit pass's output when the render scale is below 1: a texture of the
/// scaled size that [`super::scale`] creates and upscales into the output.
#[derive(Resource, Default)]
pub struct ScaledTarget {
    /// The view the lit pass renders (or resolves) into; `None` at scale 1.
    pub view: Option<wgpu::TextureView>,
    /// The upscale's bind group over it.
    pub group: Option<wgpu::BindGroup>,
    /// Its size, pixels.
    pub size: (u32, u32),
    /// Its format (the output's).
    pub format: Option<wgpu::TextureFormat>,
}

/// Which part of the frame a recording system's commands belong to, in the
/// order the parts record. With [`CommandSplit::ByPart`] each part is a
/// command buffer of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum CommandPart {
    /// The occlusion test and the shadow maps (`RenderSet::Cull`, `RenderSet::Shadow`).
    Shadows,
    /// The lit pass, its splats and the upscale (`RenderSet::Lit`).
    Lit,
    /// What records after the lit pass: the overlay, the compute job, the
    /// readback copies and the timestamps' resolve.
    Rest,
}

impl CommandPart {
    fn label(self) -> &'static str {
        match self {
            Self::Shadows => "frame: shadows",
            Self::Lit => "frame: lit",
            Self::Rest => "frame: rest",
        }
    }
}

/// How the frame's commands are split into command buffers. wgpu 30 records
/// a pass as a list and validates and encodes it for the driver in
/// `CommandEncoder::finish`; several encoders can be finished on several
/// threads at once, and one submit takes them in order.
///
/// Measured on two H100 hosts (2026-12-24 22:05 and 22:17,
/// docs/perf/command-split.md), 100 000 exact spheres: one encoder's finish
/// took 0.30–0.37 ms; the three parts side by side 0.26–0.33, each part
/// slower beside the others (0.17–0.23 + 0.22–0.29 + 0.03–0.04) than its
/// share alone, and the submit of three buffers 0.03–0.04 ms longer. Net,
/// 0.02 ms of the frame, for more CPU time in all: so one encoder stays
/// the default.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CommandSplit {
    /// One encoder for the whole frame, finished on the submitting thread
    /// (the default).
    #[default]
    One,
    /// One encoder a [`CommandPart`] that records anything, finished side
    /// by side on the engine's pool at the submit.
    ByPart,
}

/// The command encoders of the frame being recorded: the one recording now,
/// and those of the [`CommandPart`]s before it, sealed.
#[derive(Resource, Default)]
pub struct FrameEncoder {
    device: Option<wgpu::Device>,
    split: CommandSplit,
    /// The encoder recording now, the part it records and whether a
    /// system has been handed it.
    current: Option<(wgpu::CommandEncoder, CommandPart, bool)>,
    sealed: Vec<wgpu::CommandEncoder>,
}

impl FrameEncoder {
    /// Opens a frame that records, split as `split`; what was left of the
    /// frame before is dropped.
    pub fn begin(&mut self, device: &wgpu::Device, split: CommandSplit) {
        let first = CommandPart::Shadows;
        let encoder = Self::open(device, split, first);
        *self = Self {
            device: Some(device.clone()),
            split,
            current: Some((encoder, first, false)),
            sealed: Vec::new(),
        };
    }

    fn open(device: &wgpu::Device, split: CommandSplit, part: CommandPart) -> wgpu::CommandEncoder {
        let label = match split {
            CommandSplit::One => "frame",
            CommandSplit::ByPart => part.label(),
        };
        device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
    }

    /// The encoder that `part`'s commands record into; `None` outside a
    /// frame, or in a frame that records nothing. Split by part, asking for
    /// a later part than the one recording seals that one (unless nothing
    /// was handed out of it, which is then kept for the new part) and opens
    /// the next; asking for an earlier one records into the current
    /// encoder, so commands stay in the order they were recorded.
    pub fn get(&mut self, part: CommandPart) -> Option<&mut wgpu::CommandEncoder> {
        let (device, split) = (self.device.as_ref()?, self.split);
        let moves_on = split == CommandSplit::ByPart && self.current.as_ref().is_some_and(|c| c.1 < part);
        if moves_on && let Some((encoder, _, used)) = self.current.take() {
            if used {
                self.sealed.push(encoder);
                self.current = Some((Self::open(device, split, part), part, true));
            } else {
                self.current = Some((encoder, part, true));
            }
        }
        let (encoder, _, used) = self.current.as_mut()?;
        *used = true;
        Some(encoder)
    }

    /// Whether the frame records.
    pub fn is_recording(&self) -> bool {
        self.current.is_some()
    }

    /// Every encoder of the frame, in the order they recorded, closing it.
    pub fn take(&mut self) -> Vec<wgpu::CommandEncoder> {
        let mut all = std::mem::take(&mut self.sealed);
        all.extend(self.current.take().map(|(encoder, ..)| encoder));
        self.device = None;
        all
    }
}

/// Frames the render schedule has run (drawn or not); the current one while it runs.
#[derive(Resource, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameCount(pub u64);

/// Why a frame is drawn. Each feature says so itself, in
/// [`super::RenderSet::Need`]; the reasons of the last drawn frame stay
/// readable (a window uses them to tell a moving scene from a redraw of its
/// own overlay).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NeedReason {
    /// No frame was drawn yet.
    First,
    /// A scene component or resource changed, or time moved the ripple.
    Scene,
    /// Render settings, the target's size or format, or level of detail changed.
    Settings,
    /// Pixels were asked for and none are kept from the last drawn frame.
    Capture,
    /// The overlay's shapes changed.
    Overlay,
    /// Everything is drawn every frame ([`SkipMode::Never`]).
    Forced,
    /// Asked for by a caller (a window owing a present, a user's system).
    Requested,
}

impl NeedReason {
    fn bit(self) -> u8 {
        1 << self as u8
    }
}

/// Whether this frame must draw, or at least record commands; and why.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameNeed {
    draw: u8,
    record: bool,
    last_drawn: u8,
}

impl Default for FrameNeed {
    fn default() -> Self {
        Self {
            draw: NeedReason::First.bit(),
            record: false,
            last_drawn: 0,
        }
    }
}

impl FrameNeed {
    /// The picture must be drawn this frame, because of `why`.
    pub fn draw(&mut self, why: NeedReason) {
        self.draw |= why.bit();
    }

    /// Commands must be recorded and submitted this frame (a compute job),
    /// whether or not the picture is drawn.
    pub fn record(&mut self) {
        self.record = true;
    }

    /// Whether the picture is drawn this frame.
    pub fn drawing(&self) -> bool {
        self.draw != 0
    }

    /// Whether this frame records commands (it draws, or something asked to record).
    pub fn recording(&self) -> bool {
        self.drawing() || self.record
    }

    /// Whether `why` is among the reasons this frame is drawn.
    pub fn because(&self, why: NeedReason) -> bool {
        self.draw & why.bit() != 0
    }

    /// Whether the last drawn frame was drawn for `why`.
    pub fn last_drawn_because(&self, why: NeedReason) -> bool {
        self.last_drawn & why.bit() != 0
    }

    /// Whether the last drawn frame was drawn for anything but `why`.
    pub fn last_drawn_for_more_than(&self, why: NeedReason) -> bool {
        self.last_drawn & !why.bit() != 0
    }

    /// The frame is over: nothing is needed until something says so.
    pub fn finish(&mut self) {
        if self.draw != 0 {
            self.last_drawn = self.draw;
        }
        self.draw = 0;
        self.record = false;
    }
}

/// The index of the last frame's submission, for a caller that paces its
/// frames (waits for the one before last, as a swapchain would); `None`
/// when the frame submitted nothing.
#[derive(Resource, Debug, Default)]
pub struct LastSubmission(pub Option<wgpu::SubmissionIndex>);

/// The CPU time of the last frame's hand-over to the GPU and of what
/// follows it, measured by `schedule::submit_frame` and
/// `schedule::finish_frame`: `finish` is `CommandEncoder::finish` (wgpu
/// validates and encodes the recorded passes there), `submit` is
/// `Queue::submit` (the staged uploads' copies, and wgpu's clean-up of
/// finished frames), `after` the rest of the frame (present, the
/// readbacks' polls, the stats). All zero when the frame submitted
/// nothing. What `bench perf` splits its CPU column by.
#[derive(Resource, Debug, Default, Clone, Copy, PartialEq)]
pub struct SubmitCpu {
    /// `CommandEncoder::finish`: of every encoder, side by side when there
    /// are several, until the last is done.
    pub finish: std::time::Duration,
    /// Each encoder's own finish, on the thread that ran it, in the order
    /// submitted (at most one a [`CommandPart`]; zero past the last).
    pub finish_each: [std::time::Duration; 3],
    /// `Queue::submit`.
    pub submit: std::time::Duration,
    /// From the end of the submit to the end of the frame.
    pub after: std::time::Duration,
    /// When the submit returned, for `after`.
    pub submitted: Option<std::time::Instant>,
}

/// What a system did for the frame. Each system adds up its own and sends
/// it as a message; `schedule::gather_stats` sums the frame's messages into
/// [`FrameStats`]. No system writes another's counters.
#[derive(Message, Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Work {
    /// Render and compute passes recorded.
    pub passes: u32,
    /// Shadow passes among them.
    pub shadow_passes: u32,
    /// Lit passes among them.
    pub lit_passes: u32,
    /// Draw calls (each instanced draw counts once).
    pub draws: u32,
    /// Objects drawn, summed over passes (instances of the draws; an
    /// indirect draw over packed slots counts its whole run, the hidden
    /// included, since only the GPU knows how many it drew: `occluded`
    /// says how many).
    pub instances: u32,
    /// Triangles submitted in draws (all passes, all instances, counted as
    /// `instances` are).
    pub triangles: u64,
    /// Objects drawn in the lit pass with the ripple variant.
    pub ripple_draws: u32,
    /// Objects drawn in the lit pass with the ripple-free variant.
    pub plain_draws: u32,
    /// Objects outside the camera frustum, not drawn in the lit pass.
    pub culled: u32,
    /// Exact spheres left out of a pass because nearer exact spheres hide
    /// them ([`super::occlusion`]), summed over passes.
    pub occluded: u32,
    /// Compute dispatches.
    pub dispatches: u32,
    /// Bytes written with `queue.write_buffer` or at buffer creation.
    pub bytes_uploaded: u64,
    /// Pipelines created.
    pub pipelines_created: u32,
    /// Buffers and textures created.
    pub resources_created: u32,
    /// Readbacks completed.
    pub readbacks: u32,
    /// Times the CPU waited for the GPU.
    pub gpu_waits: u32,
    /// Queue submissions.
    pub submits: u32,
    /// Command buffers in them ([`CommandSplit`]).
    pub command_buffers: u32,
    /// Readback copies recorded (pixels, compute results).
    pub readbacks_recorded: u32,
    /// Lights beyond [`crate::core::limits::MAX_LIGHTS`], not shaded (an error is logged).
    pub lights_unshaded: u32,
    /// Casting lights that needed a shadow map beyond
    /// [`crate::core::limits::MAX_SHADOW_LIGHTS`] and got none (an error is logged).
    pub shadows_unmapped: u32,
    /// Passes whose batches were grouped again (the lit pass's and each
    /// shadow layer's; none on a frame whose draw list kept what each pass
    /// draws, [`super::batches`]).
    pub batches_built: u32,
    /// Passes whose instances were ordered again nearest first.
    pub passes_ordered: u32,
}

impl Work {
    /// Whether nothing was counted.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// Work that is only `bytes` uploaded.
    pub fn upload(bytes: u64) -> Self {
        Self {
            bytes_uploaded: bytes,
            ..Self::default()
        }
    }

    /// Work that is only `count` buffers or textures created.
    pub fn created(count: u32) -> Self {
        Self {
            resources_created: count,
            ..Self::default()
        }
    }

    /// Sends `self` unless it is empty.
    pub fn send(self, messages: &mut MessageWriter<Work>) {
        if !self.is_empty() {
            messages.write(self);
        }
    }
}

impl std::ops::AddAssign for Work {
    fn add_assign(&mut self, o: Self) {
        self.passes += o.passes;
        self.shadow_passes += o.shadow_passes;
        self.lit_passes += o.lit_passes;
        self.draws += o.draws;
        self.instances += o.instances;
        self.triangles += o.triangles;
        self.ripple_draws += o.ripple_draws;
        self.plain_draws += o.plain_draws;
        self.culled += o.culled;
        self.occluded += o.occluded;
        self.dispatches += o.dispatches;
        self.bytes_uploaded += o.bytes_uploaded;
        self.pipelines_created += o.pipelines_created;
        self.resources_created += o.resources_created;
        self.readbacks += o.readbacks;
        self.gpu_waits += o.gpu_waits;
        self.submits += o.submits;
        self.command_buffers += o.command_buffers;
        self.readbacks_recorded += o.readbacks_recorded;
        self.lights_unshaded += o.lights_unshaded;
        self.shadows_unmapped += o.shadows_unmapped;
        self.batches_built += o.batches_built;
        self.passes_ordered += o.passes_ordered;
    }
}

/// What the last frame did: its number and the sum of its systems' [`Work`].
/// Written once per frame, by `schedule::gather_stats`, and by nothing else.
#[derive(Resource, Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FrameStats {
    /// Frames rendered so far (this one included).
    pub frame: u64,
    /// Everything the frame's systems counted.
    #[serde(flatten)]
    pub work: Work,
}

impl std::ops::Deref for FrameStats {
    type Target = Work;

    /// The counters read as the stats' own fields (`stats.draws`): the frame
    /// number is the only thing a frame knows beyond its systems' work.
    fn deref(&self) -> &Work {
        &self.work
    }
}
