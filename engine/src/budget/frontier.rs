//! The time-against-error frontier of one adapter at one resolution: the
//! configurations no other configuration beats in both GPU time and FLIP
//! error, cheapest first. Measured by `game calibrate` (the lab's
//! [`calibrate`](../lab/calibrate/index.html)), stored as a small JSON file
//! keyed by adapter, driver and resolution, or taken from the built-in table
//! ([`Frontier::built_in`]) where there is no time to measure one.

use std::path::Path;

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::render::quality::Quality;

/// The file format's version; a file of another version is refused.
pub const FORMAT_VERSION: u32 = 1;

/// What a frontier was measured on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrontierKey {
    /// Adapter name (`wgpu::AdapterInfo::name`).
    pub adapter: String,
    /// Driver and its version (`driver`, `driver_info`).
    pub driver: String,
    /// Backend (Vulkan, Gl, …).
    pub backend: String,
    /// Output width, pixels.
    pub width: u32,
    /// Output height, pixels.
    pub height: u32,
}

impl FrontierKey {
    /// The key of `info` at `width × height`.
    pub fn of(info: &wgpu::AdapterInfo, width: u32, height: u32) -> Self {
        Self {
            adapter: info.name.clone(),
            driver: format!("{} {}", info.driver, info.driver_info).trim().to_owned(),
            backend: format!("{:?}", info.backend),
            width,
            height,
        }
    }

    /// A file name for this key: its parts with every character outside
    /// `[A-Za-z0-9.-]` as `_`, e.g. `llvmpipe_LLVM_15.0.6_256_bits-Vulkan-1280x720.json`.
    pub fn file_name(&self) -> String {
        let clean = |s: &str| -> String {
            let mut out: String = s
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            out.truncate(60);
            out
        };
        format!(
            "{}-{}-{}-{}x{}.json",
            clean(&self.adapter),
            clean(&self.driver),
            clean(&self.backend),
            self.width,
            self.height
        )
    }
}

/// Where a frontier's numbers come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FrontierSource {
    /// Measured on this adapter by a calibration.
    Calibrated,
    /// The built-in table: measured once on the software adapter (see
    /// `assets/frontier/builtin.json`), its times only an order and ratios here.
    BuiltIn,
}

/// One configuration on the frontier.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrontierPoint {
    /// The knobs.
    pub quality: Quality,
    /// GPU milliseconds per frame of the calibration scene (CPU wall time where
    /// the adapter has no timestamps; see [`Frontier::time_source`]).
    pub ms: f64,
    /// FLIP mean against the ground truth at the calibration's scene time.
    pub flip: f64,
}

/// A frontier: cheapest first, each point more accurate than the one before.
#[derive(Resource, Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// What it was measured on.
    pub key: FrontierKey,
    /// Measured here, or built in.
    pub source: FrontierSource,
    /// How the times were taken: "GPU timestamps" or "CPU wall".
    pub time_source: String,
    /// The points, by increasing time and decreasing error.
    pub points: Vec<FrontierPoint>,
}

/// Why a frontier cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum FrontierError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What failed.
        source: std::io::Error,
    },
    /// The file is not a frontier.
    #[error("{path}: not a frontier file: {message}")]
    Parse {
        /// The file.
        path: String,
        /// serde_json's message, with line and column.
        message: String,
    },
    /// The content is not a usable frontier.
    #[error("{0}")]
    Invalid(String),
}

impl Frontier {
    /// The frontier of `measured`: the points no other point beats (at most
    /// as slow and at most as wrong, one of them strictly), cheapest first.
    /// Refuses an empty list and any time or error that is not finite and ≥ 0.
    pub fn from_measured(
        key: FrontierKey,
        source: FrontierSource,
        time_source: &str,
        measured: &[FrontierPoint],
    ) -> Result<Self, FrontierError> {
        check_points(measured)?;
        let frontier = Self {
            version: FORMAT_VERSION,
            key,
            source,
            time_source: time_source.to_owned(),
            points: pareto(measured),
        };
        frontier.validate()?;
        Ok(frontier)
    }

    /// Checks the invariants: the version, at least one point, finite
    /// positive times increasing strictly, finite errors decreasing strictly.
    pub fn validate(&self) -> Result<(), FrontierError> {
        if self.version != FORMAT_VERSION {
            return Err(FrontierError::Invalid(format!(
                "frontier format version {} (this engine reads {FORMAT_VERSION}): calibrate again",
                self.version
            )));
        }
        if self.points.is_empty() {
            return Err(FrontierError::Invalid("the frontier has no points".into()));
        }
        check_points(&self.points)?;
        for (i, pair) in self.points.windows(2).enumerate() {
            if !(pair[1].ms > pair[0].ms && pair[1].flip < pair[0].flip) {
                return Err(FrontierError::Invalid(format!(
                    "points {i} and {} are not in frontier order (time must rise and error fall): {} ms / FLIP {} then {} ms / FLIP {}",
                    i + 1,
                    pair[0].ms,
                    pair[0].flip,
                    pair[1].ms,
                    pair[1].flip
                )));
            }
        }
        Ok(())
    }

    /// Reads and validates a frontier file.
    pub fn load(path: &Path) -> Result<Self, FrontierError> {
        let text = std::fs::read_to_string(path).map_err(|source| FrontierError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let frontier: Frontier = serde_json::from_str(&text).map_err(|e| FrontierError::Parse {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        frontier.validate()?;
        Ok(frontier)
    }

    /// Writes the frontier as JSON, through a temporary file renamed into
    /// place so a reader never sees half a file; creates the directory.
    pub fn save(&self, path: &Path) -> Result<(), FrontierError> {
        let io = |source| FrontierError::Io {
            path: path.display().to_string(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let json = serde_json::to_string_pretty(self).map_err(|e| FrontierError::Invalid(e.to_string()))?;
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, json + "\n").map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// The built-in frontier, `key` attached: the table measured once on
    /// lavapipe at 1280 × 720 (`assets/frontier/builtin.json`). Its order of
    /// the knobs holds broadly (fewer samples, a smaller map, a lower render
    /// scale are cheaper); its times are ratios the controller rescales by
    /// what it measures.
    pub fn built_in(key: FrontierKey) -> Self {
        let mut frontier: Frontier =
            serde_json::from_str(BUILT_IN).expect("assets/frontier/builtin.json is a frontier (a test checks it)");
        frontier.key = key;
        frontier.source = FrontierSource::BuiltIn;
        frontier
    }

    /// The most accurate point whose time is at most `ms`, if any.
    pub fn most_accurate_within(&self, ms: f64) -> Option<usize> {
        self.points.iter().rposition(|p| p.ms <= ms)
    }

    /// The index of the point with these knobs, if it is on the frontier.
    pub fn index_of(&self, quality: &Quality) -> Option<usize> {
        self.points.iter().position(|p| p.quality == *quality)
    }
}

/// The built-in table's text.
pub const BUILT_IN: &str = include_str!("../../../assets/frontier/builtin.json");

fn check_points(points: &[FrontierPoint]) -> Result<(), FrontierError> {
    for p in points {
        if !(p.ms.is_finite() && p.ms > 0.0 && p.flip.is_finite() && p.flip >= 0.0) {
            return Err(FrontierError::Invalid(format!(
                "{}: time {} ms and FLIP {} must be finite, the time above 0 and the error at least 0",
                p.quality.label(),
                p.ms,
                p.flip
            )));
        }
    }
    Ok(())
}

/// The non-dominated points of `measured`, by increasing time: a point is
/// dropped when another is at most as slow and at most as wrong, and
/// strictly better in one (of equal points the first is kept).
pub fn pareto(measured: &[FrontierPoint]) -> Vec<FrontierPoint> {
    let mut sorted: Vec<FrontierPoint> = measured.to_vec();
    sorted.sort_by(|a, b| a.ms.total_cmp(&b.ms).then(a.flip.total_cmp(&b.flip)));
    let mut out: Vec<FrontierPoint> = Vec::new();
    for p in sorted {
        // Sorted by time: p is dominated exactly when a point kept so far is
        // at least as accurate (kept points are at most as slow).
        // Of equal times the most accurate sorts first, so the others drop too.
        if out.last().is_none_or(|best| p.flip < best.flip) {
            out.push(p);
        }
    }
    out
}
