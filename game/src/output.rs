//! Errors of the binary with their exit codes, and writing files atomically:
//! each file is written beside its destination under a temporary name and
//! renamed into place, so an error or a kill never leaves a partial file.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use engine::EngineError;

/// A failure of the binary.
#[derive(Debug)]
pub enum AppError {
    /// Bad input from the user (exit code 2).
    Usage(String),
    /// A failure while running (exit code 3).
    Runtime(String),
    /// A check that did not pass (exit code 1).
    CheckFailed(String),
}

impl AppError {
    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
        match self {
            AppError::Usage(_) => 2,
            AppError::Runtime(_) => 3,
            AppError::CheckFailed(_) => 1,
        }
    }
}

impl fmt::Display for AppError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AppError::Usage(m) | AppError::Runtime(m) | AppError::CheckFailed(m) => f.write_str(m),
        }
    }
}

impl From<EngineError> for AppError {
    fn from(e: EngineError) -> Self {
        match e {
            EngineError::Scene(_) | EngineError::UnknownBackend(_) | EngineError::TargetTooLarge { .. } => {
                AppError::Usage(e.to_string())
            }
            _ => AppError::Runtime(e.to_string()),
        }
    }
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Loads a scene file, or the default scene when `path` is `None`; errors are usage errors (exit 2).
pub fn load_scene(path: Option<&Path>) -> Result<engine::core::scene_file::SceneFile, AppError> {
    match path {
        None => Ok(engine::core::scene::default_scene_file()),
        Some(p) => engine::core::scene_file::SceneFile::load(p).map_err(|e| AppError::Usage(e.to_string())),
    }
}

/// Checks before any rendering that `path` names a file (not a folder) whose
/// folder exists and is writable.
pub fn check_writable(path: &Path) -> Result<(), AppError> {
    if path.is_dir() {
        return Err(AppError::Usage(format!(
            "cannot write {}: it is a directory; give a file name, such as {}",
            path.display(),
            path.join("frame.png").display()
        )));
    }
    let tmp = temp_path(path);
    std::fs::File::create(&tmp)
        .and_then(|_| std::fs::remove_file(&tmp))
        .map_err(|e| AppError::Usage(format!("cannot write {}: {e}", path.display())))
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), AppError> {
    let tmp = temp_path(path);
    let result = std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
        .and_then(|()| std::fs::rename(&tmp, path));
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        AppError::Runtime(format!("cannot write {}: {e}", path.display()))
    })
}

/// Encodes `image` as PNG and writes it atomically.
pub fn write_png(path: &Path, image: &image::RgbaImage) -> Result<(), AppError> {
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgba8(image.clone())
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|e| AppError::Runtime(format!("cannot encode {}: {e}", path.display())))?;
    write_atomic(path, &bytes)
}
