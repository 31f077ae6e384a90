// Per-object data and the vertex layout shared by the shadow and lit passes.
// Rust twin: engine::render::gpu_types::GpuObject (layout checked by a test).

struct Object {
    world_from_local: mat4x4<f32>,
    // Inverse-transpose of world_from_local; w column unused.
    normal_from_local: mat4x4<f32>,
    base_color: vec4<f32>,
    roughness: f32,
    metallic: f32,
    _pad0: f32,
    _pad1: f32,
}

@group(1) @binding(0) var<uniform> object: Object;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
}
