// Per-object data and the vertex layout shared by the shadow and lit passes.
// Every object's `Object` lives in one storage buffer at a stable slot; each
// instanced draw reads the slots of its instances from an instance-rate
// vertex buffer, so one draw covers every object of a mesh in a pass.
// Rust twins: engine::render::gpu_types::GpuObject and GpuVertex (layouts
// checked by a test).

#define_import_path engine::object

// 64 bytes, written every frame for every object that moves: the first
// three rows of its local-to-world matrix (the fourth of an affine matrix is
// (0, 0, 0, 1)), its linear base colour, and its roughness (low 16 bits)
// and metallic (high 16 bits) as unsigned normalised 16-bit values
// (`pack2x16unorm`).
struct Object {
    row_x: vec4<f32>,
    row_y: vec4<f32>,
    row_z: vec4<f32>,
    base_color: vec3<f32>,
    roughness_metallic: u32,
}

@group(1) @binding(0) var<storage, read> objects: array<Object>;

// Set in an instance's slot by the GPU's occlusion test (cull.wgsl) on an
// exact sphere nearer ones hide: its polygon is collapsed, off the view.
// Rust twin: engine::render::gpu_types::HIDDEN_INSTANCE.
const HIDDEN: u32 = 0x80000000u;

// Where a hidden sphere's every corner goes: outside the clip volume, so
// its triangles are clipped away before rasterisation.
const COLLAPSED: vec4<f32> = vec4<f32>(2.0, 2.0, 2.0, 1.0);

// What an exact sphere's polygon vertex reads: which corner (engine::sphere::SIDES), and
// per instance the object's slot.
struct QuadIn {
    @builtin(vertex_index) index: u32,
    @location(2) slot: u32,
}

// The object's local-to-world matrix.
fn object_matrix(object: Object) -> mat4x4<f32> {
    return transpose(mat4x4<f32>(object.row_x, object.row_y, object.row_z, vec4<f32>(0.0, 0.0, 0.0, 1.0)));
}

// Its roughness (x) and metallic (y) factors.
fn object_factors(object: Object) -> vec2<f32> {
    return unpack2x16unorm(object.roughness_metallic);
}

// An exact sphere's centre (xyz) and radius (w) from its object's matrix:
// the translation, and the (uniform) scale of the unit sphere (the length
// of the matrix's first column).
fn sphere_of(object: Object) -> vec4<f32> {
    let centre = vec3<f32>(object.row_x.w, object.row_y.w, object.row_z.w);
    let column_x = vec3<f32>(object.row_x.x, object.row_y.x, object.row_z.x);
    return vec4<f32>(centre, length(column_x));
}

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // Per instance: the object's slot in `objects`.
    @location(2) slot: u32,
}

// `normal` (local) turned into world space by the inverse transpose of the
// upper 3 × 3 of `m`, up to a positive factor: its cofactor matrix, whose
// columns are cross products of m's columns, times the sign of m's
// determinant. Exact for any invertible matrix (non-uniform scales and
// mirrors included), with no inverse; the caller normalises.
fn normal_to_world(m: mat4x4<f32>, normal: vec3<f32>) -> vec3<f32> {
    let a = m[0].xyz;
    let b = m[1].xyz;
    let c = m[2].xyz;
    let bc = cross(b, c);
    let n = bc * normal.x + cross(c, a) * normal.y + cross(a, b) * normal.z;
    return select(n, -n, dot(a, bc) < 0.0);
}
