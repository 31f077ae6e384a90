//! What the lit and shadow passes share to draw exact spheres
//! ([`SphereMode::Exact`](crate::core::components::SphereMode::Exact)): no
//! mesh, a fan of triangles per instance (the regular hexagon that bounds
//! the sphere's silhouette, a square on GL: [`sides`], built in the vertex
//! shader from the object's centre and radius), the instance's object slot read from the
//! same instance buffer as the meshes' (`@location(2) slot`, vertex buffer
//! 1). The hexagon's fragments ray-cast the sphere (`shaders/sphere.wgsl`)
//! and write its exact depth.

use super::gpu_types::{INSTANCE_ATTRIBUTES, INSTANCE_STRIDE};
use super::shaders::ShaderFeatures;

/// Sides of the polygon that bounds an exact sphere where fragments write
/// their sample mask (WGSL twin: `engine::sphere::SIDES` under the
/// `SAMPLE_MASK` def, checked by `tests/shaders.rs`). A hexagon covers 1.10
/// times the circle it bounds, a square 1.27: on the H200 the crowded cloud
/// of 10 000 spheres took 7.35 ms a frame with hexagons against 7.90 with
/// squares, and octagons (1.05) were no faster for half again the vertices
/// (docs/performance.md, "Hexagons").
pub const SIDES: u32 = 6;

/// Sides of the polygon without a sample mask (GL): a square. There the
/// coverage goes through alpha to coverage, whose mask picks samples by the
/// alpha alone, not by where they lie; the rasteriser's own coverage then
/// drops those outside the polygon, and beside a hexagon's six tangent
/// points that lost part of the silhouette (IoU 0.9900 → 0.98995 in the
/// default scene at t = 3 on llvmpipe GL).
pub const SIDES_ALPHA_TO_COVERAGE: u32 = 4;

/// The polygon's sides on a device with `features`.
pub fn sides(features: ShaderFeatures) -> u32 {
    if features.sample_mask {
        SIDES
    } else {
        SIDES_ALPHA_TO_COVERAGE
    }
}

/// Vertices per exact sphere of a `sides`-gon: a fan of `sides − 2` triangles.
pub const fn vertices(sides: u32) -> u32 {
    3 * (sides - 2)
}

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

/// Triangle lists, nothing culled: the hexagon faces its viewer by construction.
pub const PRIMITIVE: wgpu::PrimitiveState = wgpu::PrimitiveState {
    topology: wgpu::PrimitiveTopology::TriangleList,
    strip_index_format: None,
    front_face: wgpu::FrontFace::Ccw,
    cull_mode: None,
    unclipped_depth: false,
    polygon_mode: wgpu::PolygonMode::Fill,
    conservative: false,
};
