//! Error types. Everything a user can cause (bad scene parameters, no adapter,
//! an unwritable output) is an error value naming what was wrong, never a panic.

use thiserror::Error;

/// A scene parameter that cannot be used, with the field and the value at fault.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SceneError {
    /// A count (bands, sizes) below its minimum or above its maximum.
    #[error("{field} = {value} is out of range: it must be between {min} and {max}")]
    CountOutOfRange {
        /// Which field, e.g. `sphere.lat_bands`.
        field: &'static str,
        /// The value given.
        value: u64,
        /// Smallest allowed value.
        min: u64,
        /// Largest allowed value.
        max: u64,
    },
    /// A real number that must be finite and strictly positive.
    #[error("{field} = {value} must be finite and greater than zero")]
    NotPositive {
        /// Which field.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// A real number that must be finite (NaN and infinities are refused).
    #[error("{field} = {value} must be a finite number")]
    NotFinite {
        /// Which field.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// Two values that must be ordered, such as `near < far`.
    #[error("{field}: {detail}")]
    Inconsistent {
        /// Which field or pair of fields.
        field: &'static str,
        /// What is wrong with them.
        detail: String,
    },
}

impl SceneError {
    /// Checks that `value` is finite and greater than zero.
    pub fn positive(field: &'static str, value: f64) -> Result<(), SceneError> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(SceneError::NotPositive { field, value })
        }
    }

    /// Checks that `value` is finite.
    pub fn finite(field: &'static str, value: f64) -> Result<(), SceneError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(SceneError::NotFinite { field, value })
        }
    }

    /// Checks that every component of a vector is finite.
    pub fn finite_vec3(field: &'static str, v: glam::Vec3) -> Result<(), SceneError> {
        for c in v.to_array() {
            SceneError::finite(field, f64::from(c))?;
        }
        Ok(())
    }

    /// Checks that `min <= value <= max`.
    pub fn count(field: &'static str, value: u64, min: u64, max: u64) -> Result<(), SceneError> {
        if (min..=max).contains(&value) {
            Ok(())
        } else {
            Err(SceneError::CountOutOfRange { field, value, min, max })
        }
    }
}

/// Failures of the engine as a whole: devices, rendering, files.
#[derive(Debug, Error)]
pub enum EngineError {
    /// The scene is invalid.
    #[error("invalid scene: {0}")]
    Scene(#[from] SceneError),
    /// No adapter was found on any backend that was tried.
    #[error(
        "no graphics adapter found (backends tried: {tried}). On Linux without a GPU, \
         install Mesa's software drivers (`apt-get install mesa-vulkan-drivers` for lavapipe; \
         llvmpipe GL comes with libgl1-mesa-dri), or choose another backend with WGPU_BACKEND=vulkan|gl"
    )]
    NoAdapter {
        /// The backends that were asked, in order.
        tried: String,
    },
    /// `WGPU_BACKEND` names no backend this build supports.
    #[error("WGPU_BACKEND={0:?} names no backend this build supports (use vulkan, gl, dx12 or metal)")]
    UnknownBackend(String),
    /// The adapter refused to create a device.
    #[error("the adapter {adapter} could not create a device: {source}")]
    RequestDevice {
        /// Adapter name and backend.
        adapter: String,
        /// wgpu's reason.
        source: wgpu::RequestDeviceError,
    },
    /// An offscreen target this adapter cannot hold, refused before anything is created.
    #[error(
        "a {width}×{height} target at {samples}× MSAA does not fit {adapter}: {reason}; \
         its targets would take about {total_mib} MiB in all (lower --width/--height or --msaa)"
    )]
    TargetTooLarge {
        /// Width asked for, pixels.
        width: u32,
        /// Height asked for, pixels.
        height: u32,
        /// MSAA samples the adapter would use.
        samples: u32,
        /// Adapter name and backend.
        adapter: String,
        /// Which limit it passes.
        reason: String,
        /// Estimated memory of all the targets, MiB.
        total_mib: u64,
    },
    /// A window surface could not be created or configured.
    #[error("window surface: {0}")]
    Surface(String),
    /// The GPU reported a validation or out-of-memory error while the engine did `doing`.
    #[error("GPU error while {doing}: {message}")]
    Gpu {
        /// What the engine was doing.
        doing: String,
        /// wgpu's message.
        message: String,
    },
    /// The device was lost (driver reset, or destroyed).
    #[error("the GPU device was lost: {0}")]
    DeviceLost(String),
    /// A readback did not complete.
    #[error("GPU readback failed: {0}")]
    Readback(String),
    /// A calibration measured nothing usable (a time or an error not finite).
    #[error("calibration: {0}")]
    Calibration(String),
    /// A file could not be written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The reason.
        source: std::io::Error,
    },
    /// An image could not be encoded.
    #[error("{path}: {message}")]
    Image {
        /// The file.
        path: String,
        /// The reason.
        message: String,
    },
}
