//! What the lit and shadow passes share to draw exact spheres
//! ([`SphereMode::Exact`](crate::core::components::SphereMode::Exact)): no
//! mesh, six vertices (two triangles: the sphere's bounding quad, built in
//! the vertex shader from the object's centre and radius) per instance, the
//! instance's object slot read from the same instance buffer as the meshes'
//! (`@location(2) slot`, vertex buffer 1). The quad's fragments ray-cast the
//! sphere (`shaders/sphere.wgsl`) and write its exact depth.

use super::gpu_types::{INSTANCE_ATTRIBUTES, INSTANCE_STRIDE};

/// Vertices per exact sphere: two triangles.
pub const QUAD_VERTICES: u32 = 6;

/// Triangles per exact sphere.
pub const QUAD_TRIANGLES: u64 = 2;

/// The vertex buffers of an exact-sphere pipeline: none per vertex (slot 0
/// unused, so the instance slots sit in slot 1 as for meshes), the
/// instances' object slots in slot 1.
pub const VERTEX_BUFFERS: &[Option<wgpu::VertexBufferLayout<'static>>] = &[
    None,
    Some(wgpu::VertexBufferLayout {
        array_stride: INSTANCE_STRIDE,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes: &INSTANCE_ATTRIBUTES,
    }),
];

/// The vertex stage of an exact-sphere pipeline: `entry_point` of `module`.
pub fn vertex_state<'a>(module: &'a wgpu::ShaderModule, entry_point: &'a str) -> wgpu::VertexState<'a> {
    wgpu::VertexState {
        module,
        entry_point: Some(entry_point),
        compilation_options: Default::default(),
        buffers: VERTEX_BUFFERS,
    }
}

/// Triangle lists, nothing culled: the quad faces its viewer by construction.
pub const PRIMITIVE: wgpu::PrimitiveState = wgpu::PrimitiveState {
    topology: wgpu::PrimitiveTopology::TriangleList,
    strip_index_format: None,
    front_face: wgpu::FrontFace::Ccw,
    cull_mode: None,
    unclipped_depth: false,
    polygon_mode: wgpu::PolygonMode::Fill,
    conservative: false,
};
