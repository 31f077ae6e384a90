//! Command-line interface: `game [window flags]` and `game render [flags]`.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// The seed scene — a wandering, spinning, rippling sphere under two orbiting
/// coloured lights, casting a real shadow — in a window or headless.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None, args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// Headless rendering instead of a window.
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Window options (when no subcommand is given).
    #[command(flatten)]
    pub window: WindowArgs,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render frames headless to a PNG (and the scene state to JSON).
    Render(RenderArgs),
    /// Scene files: print the default scene as RON, or check files.
    Scene(SceneArgs),
    /// Benchmarks: `bench skip` compares skipping unneeded work with doing
    /// everything every frame, per scene variant.
    Bench(BenchArgs),
    /// Advance the scene to 10³, 10⁶ and 10⁹ s and report every moving
    /// quantity's worst deviation from its f64 closed form (no GPU needed).
    Stress(StressArgs),
    /// Print both schedules' systems in run order with their sets (the
    /// window's frame, or `render`'s with --headless).
    Schedule(ScheduleArgs),
    /// Measure this adapter's time-against-error frontier for `--budget-ms`
    /// (a shortened accuracy sweep) and store it.
    Calibrate(CalibrateArgs),
}

/// `--budget-ms` and where its frontier comes from (window and `render`).
#[derive(Args, Debug, Clone, Default)]
pub struct BudgetArgs {
    /// Keep each frame's GPU time (CPU time without timestamp queries) within
    /// this many milliseconds by running the most accurate configuration of
    /// the adapter's measured frontier that fits; overrides --msaa and --spheres.
    #[arg(long, value_parser = parse_budget, allow_hyphen_values = true)]
    pub budget_ms: Option<f64>,
    /// The frontier file for --budget-ms (written there when calibrating);
    /// default: the user's cache directory, one file per adapter, driver and size.
    #[arg(long)]
    pub frontier: Option<PathBuf>,
    /// Where no frontier file exists, use the built-in one instead of
    /// calibrating first (about half a minute on the software adapter).
    #[arg(long)]
    pub no_calibrate: bool,
}

/// Options of `game calibrate`.
#[derive(Args, Debug, Clone)]
pub struct CalibrateArgs {
    /// Output width the frontier is for.
    #[arg(long, default_value_t = 1280, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub width: u32,
    /// Output height the frontier is for.
    #[arg(long, default_value_t = 720, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub height: u32,
    /// Where to write it; default: the user's cache directory (where
    /// --budget-ms looks), one file per adapter, driver and size.
    #[arg(long)]
    pub frontier: Option<PathBuf>,
    /// Timed frames per configuration.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub frames: u32,
}

/// Options of `game schedule`.
#[derive(Args, Debug, Clone)]
pub struct ScheduleArgs {
    /// The frame of `game render` (no overlay, no window surface) instead of the window's.
    #[arg(long)]
    pub headless: bool,
}

/// Options of `game stress`.
#[derive(Args, Debug, Clone)]
pub struct StressArgs {
    /// Times to test, seconds.
    #[arg(long, value_delimiter = ',', default_values_t = [0.0, 1e3, 1e6, 1e9], value_parser = parse_time)]
    pub times: Vec<f64>,
    /// Samples per time and approach.
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u32).range(2..=1_000_000))]
    pub samples: u32,
    /// Also write the Markdown table to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Exit 1 if any length deviates by more than 1e-5 world units or any angle by more than 1e-5 rad.
    #[arg(long)]
    pub check: bool,
}

/// Presentation modes.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PresentMode {
    /// Vsync, never tears (always supported).
    Fifo,
    /// Low latency without tearing, where supported.
    Mailbox,
    /// No vsync; may tear.
    Immediate,
}

impl From<PresentMode> for wgpu::PresentMode {
    fn from(m: PresentMode) -> Self {
        match m {
            PresentMode::Fifo => wgpu::PresentMode::Fifo,
            PresentMode::Mailbox => wgpu::PresentMode::Mailbox,
            PresentMode::Immediate => wgpu::PresentMode::Immediate,
        }
    }
}

/// Options of the interactive window.
#[derive(Args, Debug, Clone)]
pub struct WindowArgs {
    /// Window width in logical pixels.
    #[arg(long, default_value_t = 800, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub width: u32,
    /// Window height in logical pixels.
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub height: u32,
    /// MSAA samples per pixel (the adapter may support fewer).
    #[arg(long, default_value_t = 4, value_parser = parse_msaa)]
    pub msaa: u32,
    /// How spheres are drawn: `mesh` (UV meshes with level of detail) or
    /// `exact` (ray-cast); default the scene file's `sphere_mode` (exact).
    #[arg(long, value_enum)]
    pub spheres: Option<SpheresArg>,
    /// How frames are presented.
    #[arg(long, value_enum, default_value_t = PresentMode::Fifo)]
    pub present_mode: PresentMode,
    /// Close the window by itself after this many redraws, presented or
    /// skipped as unchanged (for tests and demos).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub exit_after_frames: Option<u64>,
    /// Start with time paused (Space resumes).
    #[arg(long)]
    pub start_paused: bool,
    /// Scene time to start from, seconds.
    #[arg(long, default_value_t = 0.0, value_parser = parse_time)]
    pub time: f64,
    /// A RON scene file instead of the default scene (see assets/scenes/).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Testing: destroy the GPU device after this many frames, to exercise device-loss handling.
    #[arg(long, hide = true)]
    pub lose_device_after: Option<u64>,
    /// Where F12 writes screenshots.
    #[arg(long, default_value = "screenshots")]
    pub screenshot_dir: PathBuf,
    /// Start with the panel hidden (H shows it).
    #[arg(long)]
    pub hide_panel: bool,
    /// Steps to run as if typed, `;`-separated: `wait N` (event-loop
    /// iterations), `resize WxH`, `minimize`, `restore`, `pause`, `step`,
    /// `screenshot`, `spawn`, `remove`, `panel`, `reset-camera`, `fullscreen`, `quit`.
    #[arg(long, value_parser = parse_script)]
    pub script: Option<crate::script::Script>,
    /// A frame budget and its frontier.
    #[command(flatten)]
    pub budget: BudgetArgs,
}

fn parse_script(s: &str) -> Result<crate::script::Script, String> {
    crate::script::parse(s).map(crate::script::Script)
}

/// Options of `game render`.
#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// Image width in pixels.
    #[arg(long, default_value_t = 800, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub height: u32,
    /// Scene time of the first frame, seconds.
    #[arg(long, default_value_t = 0.0, value_parser = parse_time)]
    pub time: f64,
    /// Frames to render, `--step` seconds apart; the files written are of the last.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub frames: u64,
    /// Seconds between frames.
    #[arg(long, default_value_t = 1.0 / 60.0, value_parser = parse_time)]
    pub step: f64,
    /// MSAA samples per pixel.
    #[arg(long, default_value_t = 4, value_parser = parse_msaa)]
    pub msaa: u32,
    /// How spheres are drawn: `mesh` (UV meshes with level of detail) or
    /// `exact` (ray-cast); default the scene file's `sphere_mode` (exact).
    #[arg(long, value_enum)]
    pub spheres: Option<SpheresArg>,
    /// Where to write the PNG.
    #[arg(long, default_value = "frame.png")]
    pub out: PathBuf,
    /// Where to write the exact scene state of the last frame, as JSON.
    #[arg(long)]
    pub state: Option<PathBuf>,
    /// Print the frame counters (passes, draws, dispatches, uploads, waits, …)
    /// of each frame; with --budget-ms also the configuration and frame time.
    #[arg(long)]
    pub stats: bool,
    /// A RON scene file instead of the default scene (see assets/scenes/).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Testing: destroy the GPU device after this many frames, to exercise device-loss handling.
    #[arg(long, hide = true)]
    pub lose_device_after: Option<u64>,
    /// A frame budget and its frontier.
    #[command(flatten)]
    pub budget: BudgetArgs,
}

/// `--spheres`: how spheres are drawn.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpheresArg {
    /// Tessellated UV meshes, with level of detail.
    Mesh,
    /// Ray-cast over a bounding hexagon: the exact silhouette, normal and depth.
    Exact,
}

impl SpheresArg {
    /// The engine's mode.
    pub fn mode(self) -> engine::core::components::SphereMode {
        match self {
            Self::Mesh => engine::core::components::SphereMode::Mesh,
            Self::Exact => engine::core::components::SphereMode::Exact,
        }
    }
}

fn parse_msaa(s: &str) -> Result<u32, String> {
    match s.parse::<u32>() {
        Ok(n @ (1 | 2 | 4 | 8 | 16)) => Ok(n),
        _ => Err(format!("{s:?} is not a sample count: use 1, 2, 4, 8 or 16")),
    }
}

/// A target size, `WIDTHxHEIGHT`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Size(pub u32, pub u32);

fn parse_size(s: &str) -> Result<Size, String> {
    let bad = || format!("{s:?} is not a size: use WIDTHxHEIGHT, each 1 to 16384, e.g. 1280x720");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let side = |v: &str| v.parse::<u32>().ok().filter(|v| (1..=16384).contains(v));
    Ok(Size(side(w).ok_or_else(bad)?, side(h).ok_or_else(bad)?))
}

fn parse_budget(s: &str) -> Result<f64, String> {
    let ms = s.parse::<f64>().map_err(|e| format!("{s:?} is not a number: {e}"))?;
    engine::budget::FrameBudget::new(ms)
        .map(|b| b.ms())
        .map_err(|e| e.to_string())
}

fn parse_time(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(t) if t.is_finite() && t >= 0.0 => Ok(t),
        Ok(t) => Err(format!("{t} is not a time: use a finite number of seconds ≥ 0")),
        Err(e) => Err(format!("{s:?} is not a number: {e}")),
    }
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(t) if t.is_finite() && t > 0.0 && t <= 86_400.0 => Ok(t),
        Ok(t) => Err(format!("{t} is not a time limit: use seconds above 0, at most 86400")),
        Err(e) => Err(format!("{s:?} is not a number: {e}")),
    }
}

/// Which benchmark.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchKind {
    /// Frame time with skipping on and with everything every frame, per scene variant.
    Skip,
    /// Many frames while the scene changes; host memory and live GPU objects per cycle.
    Soak,
    /// Run time against error: quality knobs swept, each configuration timed
    /// and compared with the CPU ground truth; writes a table, a CSV and a plot.
    Accuracy,
    /// Frame cost: GPU time per pass, CPU time and fps at 720p, 1080p and
    /// 4K against the clear-and-resolve floor, and scaling with spheres and bands.
    Perf,
    /// Frame budgets: per `--budgets` value, the frame time the controller
    /// reaches, the configuration it settles on and that configuration's error.
    Budget,
}

/// The instance order `bench perf` measures with.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PerfOrder {
    /// As the draw list lists them.
    Listed,
    /// Nearest first per pass.
    FrontToBack,
}

impl PerfOrder {
    /// The renderer's setting.
    pub fn draw_order(self) -> engine::render::draw_order::DrawOrder {
        match self {
            Self::Listed => engine::render::draw_order::DrawOrder::AsListed,
            Self::FrontToBack => engine::render::draw_order::DrawOrder::FrontToBack,
        }
    }
}

/// In which passes `bench perf` culls hidden exact spheres.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PerfOcclusion {
    /// Every exact sphere of a pass is drawn.
    Off,
    /// Hidden exact spheres are left out of the shadow maps.
    Shadows,
    /// … and of the lit pass (the renderer's default).
    All,
}

impl PerfOcclusion {
    /// The renderer's setting.
    pub fn culling(self) -> engine::render::occlusion::OcclusionCulling {
        use engine::render::occlusion::OcclusionCulling;
        match self {
            Self::Off => OcclusionCulling::Off,
            Self::Shadows => OcclusionCulling::ShadowMaps,
            Self::All => OcclusionCulling::Everywhere,
        }
    }
}

/// Where `bench perf` runs the occlusion test.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PerfOcclusionOn {
    /// A compute pass flags the hidden spheres (the renderer's default).
    Gpu,
    /// The CPU leaves them out of the instances it uploads.
    Cpu,
}

impl PerfOcclusionOn {
    /// The renderer's setting.
    pub fn device(self) -> engine::render::occlusion::OcclusionDevice {
        use engine::render::occlusion::OcclusionDevice;
        match self {
            Self::Gpu => OcclusionDevice::Gpu,
            Self::Cpu => OcclusionDevice::Cpu,
        }
    }
}

/// What `bench perf`'s draws do with the spheres the GPU's test hides.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PerfHidden {
    /// Left out of indirect draws over the packed slots (the default).
    Packed,
    /// Drawn, their polygons collapsed in the vertex shader.
    Collapsed,
}

impl PerfHidden {
    /// The renderer's setting.
    pub fn hidden(self) -> engine::render::gpu_occlusion::HiddenSpheres {
        use engine::render::gpu_occlusion::HiddenSpheres;
        match self {
            Self::Packed => HiddenSpheres::Packed,
            Self::Collapsed => HiddenSpheres::Collapsed,
        }
    }
}

/// Where `bench perf` rasterises the exact spheres' shadow depths.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PerfShadowRaster {
    /// In compute for maps with very many exact casters, on a GPU (the default).
    Auto,
    /// In compute for maps with a few hundred exact casters or more.
    Compute,
    /// As fragments, always.
    Fragment,
}

impl PerfShadowRaster {
    /// The renderer's setting.
    pub fn raster(self) -> engine::render::shadow_disks::ShadowRaster {
        use engine::render::shadow_disks::ShadowRaster;
        match self {
            Self::Auto => ShadowRaster::Auto,
            Self::Compute => ShadowRaster::Compute,
            Self::Fragment => ShadowRaster::Fragment,
        }
    }
}

/// How `bench perf`'s passes with a merge over their whole target start.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PerfMergeStart {
    /// A clear, then the merge through the depth test.
    Clear,
    /// No clear: the merge writes every texel or sample first (the default).
    Cover,
}

/// How `bench perf` splits a frame's commands into command buffers.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PerfEncoders {
    /// One encoder for the frame, finished on the submitting thread (the default).
    One,
    /// One a part of the frame (shadows, lit, the rest), finished side by side.
    Parts,
}

impl PerfEncoders {
    /// The renderer's setting.
    pub fn split(self) -> engine::render::data::CommandSplit {
        use engine::render::data::CommandSplit;
        match self {
            Self::One => CommandSplit::One,
            Self::Parts => CommandSplit::ByPart,
        }
    }
}

impl PerfMergeStart {
    /// The renderer's setting.
    pub fn start(self) -> engine::render::data::MergeStart {
        use engine::render::data::MergeStart;
        match self {
            Self::Clear => MergeStart::Clear,
            Self::Cover => MergeStart::Cover,
        }
    }
}

/// Where `bench perf` rasterises and shades the lit pass's exact spheres.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PerfLitRaster {
    /// In compute where the lit pass has a crowd of exact spheres, on a GPU (the default).
    Auto,
    /// In compute whenever the lit pass has an exact sphere.
    Compute,
    /// As fragments, always.
    Fragment,
}

impl PerfLitRaster {
    /// The renderer's setting.
    pub fn raster(self) -> engine::render::lit_splats::LitRaster {
        use engine::render::lit_splats::LitRaster;
        match self {
            Self::Auto => LitRaster::Auto,
            Self::Compute => LitRaster::Compute,
            Self::Fragment => LitRaster::Fragment,
        }
    }
}

/// A part of `bench perf`.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PerfPart {
    /// The default scene at each target size, beside the clear-and-resolve floor.
    Targets,
    /// Sphere scaling in the spawner's crowded cloud (with the peer).
    Cloud,
    /// Sphere scaling in the field, every sphere in view.
    Field,
    /// The largest cloud of meshes again, LOD off.
    NoLod,
    /// One sphere's bands, 8 to 256.
    Bands,
}

impl PerfPart {
    /// Every part, in the order they run.
    pub const ALL: [PerfPart; 5] = [Self::Targets, Self::Cloud, Self::Field, Self::NoLod, Self::Bands];
}

impl std::fmt::Display for PerfPart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.to_possible_value().expect("no variant is skipped");
        f.write_str(v.get_name())
    }
}

/// Options of `game bench`.
#[derive(Args, Debug, Clone)]
pub struct BenchArgs {
    /// The benchmark to run.
    #[arg(value_enum)]
    pub kind: BenchKind,
    /// `skip`: timed frames per variant and mode (after 10 warm-up frames);
    /// `soak`: frames in all (rounded up to whole 400-frame cycles).
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=10_000_000))]
    pub frames: u32,
    /// Target width.
    #[arg(long, default_value_t = 1280, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub width: u32,
    /// Target height.
    #[arg(long, default_value_t = 720, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub height: u32,
    /// Also write the Markdown table to this file (`accuracy`: also the CSV
    /// and PNG beside it, same name; default `accuracy.md`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// `accuracy`: scene times compared with the ground truth, seconds.
    #[arg(long, value_delimiter = ',', default_values_t = [1.3, 3.0, 7.7], value_parser = parse_time)]
    pub times: Vec<f64>,
    /// `perf`: the largest sphere count (1, 10, 100, … up to this).
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub max_spheres: u32,
    /// `accuracy`: only five configurations (default, original, 8 bands, 1× MSAA, exact spheres);
    /// `perf`: one 320 × 240 target. A smoke test.
    #[arg(long)]
    pub quick: bool,
    /// `accuracy`: the ground truth's samples per pixel are this squared (stratified).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(4..=16))]
    pub spp: u32,
    /// `perf`: the targets to measure, `WxH,WxH` (default 1280x720,
    /// 1920x1080, 3840x2160; 320x240 with `--quick`); the sphere and band
    /// scaling then run at the last one.
    #[arg(long, value_delimiter = ',', value_parser = parse_size)]
    pub sizes: Vec<Size>,
    /// `perf`: the peer engine's binary (`../shared/peers/bevy-sphere`),
    /// run after the engine on each target and cloud size, for a side-by-side column.
    #[arg(long)]
    pub peer: Option<PathBuf>,
    /// `perf`: MSAA samples of every measurement (1, 2, 4 or 8; an adapter
    /// without the count uses the next lower it has). The peer runs only
    /// beside 4, its own setting.
    #[arg(long, default_value_t = 4, value_parser = parse_msaa)]
    pub msaa: u32,
    /// `perf`: frames the peer times (after its 30 of warm-up). It queues
    /// frames without a limit, so a short run ends before its GPU catches
    /// up: on the H200, 20 frames of 10 000 spheres read 6.4 ms a frame,
    /// 200 read 9.9 ms.
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub peer_frames: u32,
    /// `perf`: seconds one run of the peer may take before it is stopped
    /// (its cell then reads "—" and the run goes on).
    #[arg(long, default_value_t = 120.0, value_parser = parse_seconds)]
    pub peer_timeout: f64,
    /// `perf`: which parts to run (default all): `targets` (the default
    /// scene per size, beside the floor), `cloud` and `field` (the sphere
    /// scaling in each layout), `no-lod` (the largest cloud of meshes with
    /// LOD off), `bands`.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = PerfPart::ALL)]
    pub parts: Vec<PerfPart>,
    /// `perf`: which sphere modes the targets, cloud and field rows
    /// measure (default both): `exact` alone skips the meshes, whose
    /// 100 000-sphere cloud takes seconds a frame on a software adapter.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [SpheresArg::Mesh, SpheresArg::Exact])]
    pub modes: Vec<SpheresArg>,
    /// `perf`: the order of each batch's instances in every measurement:
    /// `listed` (the objects' storage order) or `front-to-back` (nearest
    /// first per pass, so the depth test rejects hidden fragments before
    /// they are shaded).
    #[arg(long, value_enum, default_value_t = PerfOrder::FrontToBack)]
    pub order: PerfOrder,
    /// `perf`: where the exact spheres nearer ones hide are left out:
    /// `all` (the shadow maps and the lit pass, the renderer's default),
    /// `shadows` (the shadow maps only) or `off`.
    #[arg(long, value_enum, default_value_t = PerfOcclusion::All)]
    pub occlusion: PerfOcclusion,
    /// `perf`: where that test runs: `gpu` (a compute pass, the renderer's
    /// default where the adapter has compute shaders) or `cpu`.
    #[arg(long, value_enum, default_value_t = PerfOcclusionOn::Gpu)]
    pub occlusion_on: PerfOcclusionOn,
    /// `perf`: what the draws do with the spheres the GPU's test hides:
    /// `packed` (left out of indirect draws, the renderer's default where
    /// the adapter draws indirectly) or `collapsed` (drawn, their polygons
    /// collapsed in the vertex shader).
    #[arg(long, value_enum, default_value_t = PerfHidden::Packed)]
    pub hidden: PerfHidden,
    /// `perf`: where the exact spheres' shadow depths are rasterised:
    /// `auto` (in compute for each shadow map with 8 192 exact casters or
    /// more, on a GPU: the renderer's default), `compute` (for each map with
    /// 256 or more) or `fragment`.
    #[arg(long, value_enum, default_value_t = PerfShadowRaster::Auto)]
    pub shadow_raster: PerfShadowRaster,
    /// `perf`: where the lit pass's exact spheres are rasterised and shaded:
    /// `auto` (in compute where the lit pass has 100 exact spheres or
    /// more, on a GPU: the renderer's default), `compute` (whenever it has
    /// one) or `fragment`.
    #[arg(long, value_enum, default_value_t = PerfLitRaster::Auto)]
    pub lit_raster: PerfLitRaster,
    /// `perf`: how a pass whose merge covers its whole target (a shadow map
    /// whose disks ran in compute, a lit pass whose spheres were splatted)
    /// starts: `cover` (no clear: the merge writes every texel or sample
    /// first; the renderer's default) or `clear` (a clear, then the merge
    /// through the depth test).
    #[arg(long, value_enum, default_value_t = PerfMergeStart::Cover)]
    pub merge_start: PerfMergeStart,
    /// `perf`: how a frame's commands are split into command buffers:
    /// `one` (one encoder, finished on the submitting thread; the
    /// renderer's default) or `parts` (one a part of the frame: the shadow
    /// maps, the lit pass, the rest, finished side by side on the engine's
    /// pool).
    #[arg(long, value_enum, default_value_t = PerfEncoders::One)]
    pub encoders: PerfEncoders,
    /// `budget`: the budgets to run, milliseconds (e.g. 1,2,4,8 on a GPU).
    #[arg(long, value_delimiter = ',', default_values_t = [30.0, 60.0, 120.0], value_parser = parse_budget)]
    pub budgets: Vec<f64>,
    /// `budget`: the frontier file (default: as `--budget-ms`, calibrating where there is none).
    #[arg(long)]
    pub frontier: Option<PathBuf>,
    /// `perf`: measure nothing; redraw the scaling plot (`--out`'s PNG) from
    /// this CSV of an earlier run, e.g. one made on another machine.
    #[arg(long)]
    pub replot: Option<PathBuf>,
}

/// Options of `game scene`.
#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// Print the default scene as RON (a starting point for your own).
    #[arg(long, conflicts_with = "check")]
    pub print_default: bool,
    /// Parse and validate these files; report every error with file, line and column.
    #[arg(long, num_args = 1..)]
    pub check: Vec<PathBuf>,
}
