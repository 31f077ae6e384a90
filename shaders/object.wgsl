// Per-object data and the vertex layout shared by the shadow and lit passes.
// Every object's `Object` lives in one storage buffer at a stable slot; each
// instanced draw reads the slots of its instances from an instance-rate
// vertex buffer, so one draw covers every object of a mesh in a pass.
// Rust twins: engine::render::gpu_types::GpuObject and GpuVertex (layouts
// checked by a test).

#define_import_path engine::object

struct Object {
    world_from_local: mat4x4<f32>,
    // Inverse-transpose of world_from_local; w column unused.
    normal_from_local: mat4x4<f32>,
    base_color: vec4<f32>,
    roughness: f32,
    metallic: f32,
    pad_a: f32,
    pad_b: f32,
}

@group(1) @binding(0) var<storage, read> objects: array<Object>;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // Per instance: the object's slot in `objects`.
    @location(2) slot: u32,
}
