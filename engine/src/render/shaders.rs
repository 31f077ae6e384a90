//! The WGSL sources, embedded at compile time from `shaders/`, and composed
//! with naga_oil: a library file declares its path
//! (`#define_import_path engine::lights`), a file names what it uses of
//! another (`#import engine::lights::{view, shadow_visibility}`), and an
//! entry file (one per pipeline module) is composed with what it imports.
//! Each file reads on its own, and an error names the file and the line.
//!
//! `tests/shaders.rs` composes and validates every entry, checks that every
//! file is used, and checks the Rust twins and binding table against the
//! composed modules, so a broken shader fails `cargo test`.

use std::borrow::Cow;
use std::collections::HashMap;

use naga_oil::compose::{
    ComposableModuleDescriptor, Composer, ComposerError, NagaModuleDescriptor, ShaderDefValue, ShaderLanguage,
    ShaderType,
};

/// One file of `shaders/`.
#[derive(Debug, Clone, Copy)]
pub struct ShaderFile {
    /// Path, for messages: `shaders/<name>`.
    pub path: &'static str,
    /// Its text.
    pub source: &'static str,
}

macro_rules! shader_file {
    ($name:literal) => {
        ShaderFile {
            path: concat!("shaders/", $name),
            source: include_str!(concat!("../../../shaders/", $name)),
        }
    };
}

/// The library: files other files import, each with its import path, in an
/// order where every file comes after the files it imports.
pub const LIBRARY: &[(&str, ShaderFile)] = &[
    ("engine::object", shader_file!("object.wgsl")),
    ("engine::lights", shader_file!("lights.wgsl")),
    ("engine::noise", shader_file!("noise.wgsl")),
    ("engine::brdf", shader_file!("brdf.wgsl")),
    ("engine::sphere", shader_file!("sphere.wgsl")),
    ("engine::shading", shader_file!("shading.wgsl")),
];

/// A pipeline's shader module: a label and its entry file.
#[derive(Debug, Clone, Copy)]
pub struct ShaderEntry {
    /// Label, also used by the binding table.
    pub name: &'static str,
    /// The file with the entry points.
    pub file: ShaderFile,
}

/// The shadow pass module (`vs_shadow`; exact spheres: `vs_shadow_sphere`, `fs_shadow_sphere`).
pub const SHADOW_MODULE: ShaderEntry = ShaderEntry {
    name: "shadow",
    file: shader_file!("shadow.wgsl"),
};
/// The lit pass module (`vs_lit`, `fs_lit`; exact spheres: `vs_lit_sphere`, `fs_lit_sphere`).
pub const LIT_MODULE: ShaderEntry = ShaderEntry {
    name: "lit",
    file: shader_file!("lit.wgsl"),
};
/// The compute module (`double_index`).
pub const COMPUTE_MODULE: ShaderEntry = ShaderEntry {
    name: "compute",
    file: shader_file!("compute.wgsl"),
};

/// The GPU's occlusion test of exact spheres (`cover`, `test`) and the
/// packing of the unhidden (`tally`, `offsets`, `pack`).
pub const CULL_MODULE: ShaderEntry = ShaderEntry {
    name: "cull",
    file: shader_file!("cull.wgsl"),
};

/// The exact spheres' shadow depths in compute (`disks`) and their merge
/// into the maps (`vs_merge`, `fs_merge`).
pub const DISKS_MODULE: ShaderEntry = ShaderEntry {
    name: "disks",
    file: shader_file!("disks.wgsl"),
};

/// The lit pass's exact spheres in compute (`splat_count`, `splat_plan`,
/// `splat_args`, `splat_walk` for the depths and the ids, `splat_shade`) and their merge into its target (`vs_splat_merge`,
/// `fs_splat_merge`).
pub const SPLATS_MODULE: ShaderEntry = ShaderEntry {
    name: "splats",
    file: shader_file!("splats.wgsl"),
};

/// The render-scale upscale: one full-screen triangle.
pub const UPSCALE_MODULE: ShaderEntry = ShaderEntry {
    name: "upscale",
    file: shader_file!("upscale.wgsl"),
};

/// Every module.
pub const MODULES: &[ShaderEntry] = &[
    SHADOW_MODULE,
    LIT_MODULE,
    COMPUTE_MODULE,
    CULL_MODULE,
    DISKS_MODULE,
    SPLATS_MODULE,
    UPSCALE_MODULE,
];

/// A shader that does not compose, with naga_oil's report (file, line, what is wrong).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("shader module `{module}` does not compose:\n{report}")]
pub struct ShaderError {
    /// The module.
    pub module: &'static str,
    /// The report, with the file and line at fault.
    pub report: String,
}

/// The name naga gives `item` of library module `path` in a composed module
/// (an entry's own items keep their names: pass `None`).
pub fn composed_name(path: Option<&str>, item: &str) -> String {
    Composer::decorated_name(path, item)
}

/// What a module is composed for: the optional shader features the device
/// has. Each is a naga_oil shader def (`#ifdef NAME`) and a naga capability.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ShaderFeatures {
    /// `SHADER_EARLY_DEPTH_TEST`: the exact spheres declare their written
    /// depth conservative (`@early_depth_test(greater_equal)`), so the depth
    /// test can run before their fragment shader. Def `EARLY_DEPTH_TEST`.
    pub early_depth_test: bool,
    /// A fragment shader may write `@builtin(sample_mask)`: every backend
    /// but GL, where naga writes `gl_SampleMask` with the wrong type
    /// (gfx-rs/wgpu#4335); there the exact spheres' coverage goes through
    /// alpha to coverage instead. Def `SAMPLE_MASK`.
    pub sample_mask: bool,
}

impl ShaderFeatures {
    /// Every optional feature: what the shader test validates besides none.
    pub const ALL: Self = Self {
        early_depth_test: true,
        sample_mask: true,
    };

    /// The features of `device`, created on `backend`.
    pub fn of(device: &wgpu::Device, backend: wgpu::Backend) -> Self {
        Self {
            early_depth_test: device.features().contains(wgpu::Features::SHADER_EARLY_DEPTH_TEST),
            sample_mask: backend != wgpu::Backend::Gl,
        }
    }

    fn defs(self) -> HashMap<String, ShaderDefValue> {
        let mut defs = HashMap::new();
        for (on, name) in [
            (self.early_depth_test, "EARLY_DEPTH_TEST"),
            (self.sample_mask, "SAMPLE_MASK"),
        ] {
            if on {
                defs.insert(name.to_owned(), ShaderDefValue::Bool(true));
            }
        }
        defs
    }

    fn capabilities(self) -> naga::valid::Capabilities {
        let mut caps = naga::valid::Capabilities::default();
        if self.early_depth_test {
            caps |= naga::valid::Capabilities::EARLY_DEPTH_TEST;
        }
        caps
    }
}

/// Composes the WGSL `source` (read from `path`, for messages) with the
/// library it imports, and validates it: what [`ShaderEntry::compose`] does
/// for the engine's entries, open to other entries (a test's probe kernel).
pub fn compose(module: &'static str, path: &str, source: &str) -> Result<naga::Module, ShaderError> {
    compose_for(module, path, source, ShaderFeatures::default())
}

/// [`compose`] for a device with `features`.
pub fn compose_for(
    module: &'static str,
    path: &str,
    source: &str,
    features: ShaderFeatures,
) -> Result<naga::Module, ShaderError> {
    let mut composer = Composer::default().with_capabilities(features.capabilities());
    let fail = |composer: &Composer, e: ComposerError| ShaderError {
        module,
        report: e.emit_to_string(composer),
    };
    for (import_path, file) in LIBRARY {
        let added = composer.add_composable_module(ComposableModuleDescriptor {
            source: file.source,
            file_path: file.path,
            language: ShaderLanguage::Wgsl,
            as_name: Some((*import_path).to_owned()),
            ..Default::default()
        });
        if let Err(e) = added {
            return Err(fail(&composer, e));
        }
    }
    let composed = composer.make_naga_module(NagaModuleDescriptor {
        source,
        file_path: path,
        shader_type: ShaderType::Wgsl,
        shader_defs: features.defs(),
        ..Default::default()
    });
    composed.map_err(|e| fail(&composer, e))
}

impl ShaderEntry {
    /// Composes the entry with the library and validates it, for a device
    /// without optional shader features.
    pub fn compose(&self) -> Result<naga::Module, ShaderError> {
        self.compose_for(ShaderFeatures::default())
    }

    /// Composes the entry for a device with `features`.
    pub fn compose_for(&self, features: ShaderFeatures) -> Result<naga::Module, ShaderError> {
        compose_for(self.name, self.file.path, self.file.source, features)
    }

    /// Compiles it on `device` for `features` (see [`ShaderFeatures::of`]). A module that does
    /// not compose is a bug the shader test catches; should one reach here
    /// anyway, it is logged and handed to wgpu as it is, whose validation
    /// error then reaches the caller through the device's error log (see
    /// `GpuContext::take_errors`).
    pub fn create(&self, device: &wgpu::Device, features: ShaderFeatures) -> wgpu::ShaderModule {
        let source = match self.compose_for(features) {
            Ok(module) => wgpu::ShaderSource::Naga(Cow::Owned(module)),
            Err(e) => {
                log::error!("{e}");
                wgpu::ShaderSource::Wgsl(Cow::Borrowed(self.file.source))
            }
        };
        device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(self.name),
            source,
        })
    }
}
