//! Rust twins of the WGSL structs, one per struct, with the same field names
//! and explicit padding. `tests/shaders.rs` checks each size against naga's
//! layout of the WGSL struct.

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec4};

/// Most lights the lit pass shades (`MAX_LIGHTS` in `lights.wgsl`): the size
/// of the lights buffer. Scene files with more are refused; a world
/// with more shades the first by entity index (spawn order) and reports the rest.
pub const MAX_LIGHTS: usize = 16;
/// Most lights with a shadow map: layers of the shadow-map array. Casting
/// lights beyond it are refused in scene files and reported once at run time.
pub const MAX_SHADOW_LIGHTS: usize = 8;
/// Stride between dynamic-offset uniforms; 256 is every adapter's maximum
/// `min_uniform_buffer_offset_alignment`.
pub const UNIFORM_STRIDE: u64 = 256;

/// `Object` in `object.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuObject {
    /// Local to world.
    pub world_from_local: Mat4,
    /// Inverse transpose of `world_from_local`.
    pub normal_from_local: Mat4,
    /// Linear base colour, alpha unused.
    pub base_color: Vec4,
    /// Perceptual roughness.
    pub roughness: f32,
    /// Metallic factor.
    pub metallic: f32,
    /// Padding.
    pub _pad0: f32,
    /// Padding.
    pub _pad1: f32,
}

/// `ShadowView` in `shadow.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuShadowView {
    /// The light's orthographic clip-from-world.
    pub clip_from_world: Mat4,
}

/// `View` in `lights.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuView {
    /// Camera clip-from-world.
    pub clip_from_world: Mat4,
    /// Camera position, w = 1.
    pub eye: Vec4,
    /// Ripple amplitude.
    pub ripple_amplitude: f32,
    /// Ripple spatial frequency.
    pub ripple_frequency: f32,
    /// (time · speed) mod 2π.
    pub ripple_phase: f32,
    /// Noise lattice scale.
    pub noise_scale: f32,
    /// Lights in use.
    pub light_count: u32,
    /// Direct light kept in shadow.
    pub shadow_factor: f32,
    /// Padding.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
}

/// `Light` in `lights.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuLight {
    /// Shadow map clip-from-world.
    pub clip_from_world: Mat4,
    /// World position, w = 1.
    pub position: Vec4,
    /// colour × intensity.
    pub radiance: Vec4,
    /// colour × ambient.
    pub ambient: Vec4,
    /// Layer in the shadow map array; −1: casts no shadow; −2: casts, but no map
    /// was needed (only the outside-the-box rule applies).
    pub shadow_layer: i32,
    /// Padding.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
    /// Padding.
    pub _pad2: u32,
}

/// `Lights` in `lights.wgsl`: every light in one buffer (a uniform binding);
/// entries past `GpuView::light_count` are ignored.
pub type GpuLights = [GpuLight; MAX_LIGHTS];
