//! The WGSL sources, embedded at compile time from `shaders/` and composed
//! into modules (WGSL has no includes: a module is its files in order).
//! `tests/shaders.rs` validates every module with naga and checks the Rust
//! twins and binding table against them, so a broken shader fails `cargo test`.

/// One file of `shaders/`.
#[derive(Debug, Clone, Copy)]
pub struct ShaderFile {
    /// File name under `shaders/`.
    pub name: &'static str,
    /// Its text.
    pub source: &'static str,
}

macro_rules! shader_file {
    ($name:literal) => {
        ShaderFile {
            name: $name,
            source: include_str!(concat!("../../../shaders/", $name)),
        }
    };
}

/// Per-object struct and vertex input.
pub const OBJECT: ShaderFile = shader_file!("object.wgsl");
/// The shadow pass's vertex shader.
pub const SHADOW: ShaderFile = shader_file!("shadow.wgsl");
/// View, lights, shadow maps and the shadow rule.
pub const LIGHTS: ShaderFile = shader_file!("lights.wgsl");
/// Ripple noise.
pub const NOISE: ShaderFile = shader_file!("noise.wgsl");
/// Cook-Torrance BRDF.
pub const BRDF: ShaderFile = shader_file!("brdf.wgsl");
/// The lit pass.
pub const LIT: ShaderFile = shader_file!("lit.wgsl");
/// The compute job.
pub const COMPUTE: ShaderFile = shader_file!("compute.wgsl");

/// Every file, so a test can check that each one belongs to a module.
pub const ALL_FILES: &[ShaderFile] = &[OBJECT, SHADOW, LIGHTS, NOISE, BRDF, LIT, COMPUTE];

/// A shader module: a name and the files it is made of.
#[derive(Debug, Clone, Copy)]
pub struct ShaderModuleDesc {
    /// Label, also used by the binding table.
    pub name: &'static str,
    /// Files, concatenated in order.
    pub files: &'static [ShaderFile],
}

impl ShaderModuleDesc {
    /// The composed WGSL source.
    pub fn source(&self) -> String {
        self.files.iter().map(|f| f.source).collect::<Vec<_>>().join("\n")
    }

    /// Compiles it on `device`.
    pub fn create(&self, device: &wgpu::Device) -> wgpu::ShaderModule {
        device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(self.name),
            source: wgpu::ShaderSource::Wgsl(self.source().into()),
        })
    }
}

/// The shadow pass module (`vs_shadow`).
pub const SHADOW_MODULE: ShaderModuleDesc = ShaderModuleDesc {
    name: "shadow",
    files: &[OBJECT, SHADOW],
};
/// The lit pass module (`vs_lit`, `fs_lit`).
pub const LIT_MODULE: ShaderModuleDesc = ShaderModuleDesc {
    name: "lit",
    files: &[OBJECT, LIGHTS, NOISE, BRDF, LIT],
};
/// The compute module (`double_index`).
pub const COMPUTE_MODULE: ShaderModuleDesc = ShaderModuleDesc {
    name: "compute",
    files: &[COMPUTE],
};

/// Every module.
pub const MODULES: &[ShaderModuleDesc] = &[SHADOW_MODULE, LIT_MODULE, COMPUTE_MODULE];
