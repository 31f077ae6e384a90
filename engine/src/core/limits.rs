//! The scene's hard limits: how many lights the engine shades and how many of
//! them get a shadow map. They belong to the scene, not to the GPU code: scene
//! files are refused past them, the renderer sizes its buffers by them
//! (`render::gpu_types`), and the ground truth shades as many lights as the
//! renderer does.

/// Most lights the lit pass shades (`MAX_LIGHTS` in `lights.wgsl`). Scene
/// files with more are refused; a world with more shades the first by entity
/// index (spawn order) and reports the rest.
pub const MAX_LIGHTS: usize = 16;

/// Most lights with a shadow map: layers of the shadow-map array. Casting
/// lights beyond it are refused in scene files and reported once at run time.
pub const MAX_SHADOW_LIGHTS: usize = 8;
