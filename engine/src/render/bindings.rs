//! Bind group indices and bindings, declared once. The layouts are built from
//! these constants, and [`TABLE`] lists them by WGSL variable name so that
//! `tests/shaders.rs` can check every `@group/@binding` in the shaders against
//! them: a binding can't drift between Rust and WGSL unnoticed.

/// Group indices.
pub mod group {
    /// Per-view data (lit pass: view, lights, shadow maps; shadow pass: the light's view).
    pub const VIEW: u32 = 0;
    /// Per-object data.
    pub const OBJECT: u32 = 1;
    /// The compute job's storage.
    pub const COMPUTE: u32 = 0;
}

/// Bindings in [`group::VIEW`] of the lit pass.
pub mod lit_view {
    /// `View` uniform.
    pub const VIEW: u32 = 0;
    /// `Lights` uniform: every light in one buffer.
    pub const LIGHTS: u32 = 1;
    /// Shadow depth map array.
    pub const SHADOW_MAPS: u32 = 2;
    /// Comparison sampler.
    pub const SHADOW_SAMPLER: u32 = 3;
}

/// Bindings in [`group::VIEW`] of the shadow pass.
pub mod shadow_view {
    /// `ShadowView` uniform, dynamic offset per light.
    pub const SHADOW_VIEW: u32 = 0;
}

/// Bindings in [`group::OBJECT`].
pub mod object {
    /// `objects` storage buffer (`array<Object>`), indexed by instance slot.
    pub const OBJECTS: u32 = 0;
}

/// Bindings of the compute job.
pub mod compute {
    /// `result` storage buffer.
    pub const RESULT: u32 = 0;
}

/// (shader module, WGSL variable, group, binding) for every resource variable.
pub const TABLE: &[(&str, &str, u32, u32)] = &[
    ("lit", "view", group::VIEW, lit_view::VIEW),
    ("lit", "lights", group::VIEW, lit_view::LIGHTS),
    ("lit", "shadow_maps", group::VIEW, lit_view::SHADOW_MAPS),
    ("lit", "shadow_sampler", group::VIEW, lit_view::SHADOW_SAMPLER),
    ("lit", "objects", group::OBJECT, object::OBJECTS),
    ("shadow", "shadow_view", group::VIEW, shadow_view::SHADOW_VIEW),
    ("shadow", "objects", group::OBJECT, object::OBJECTS),
    ("compute", "result", group::COMPUTE, compute::RESULT),
];
