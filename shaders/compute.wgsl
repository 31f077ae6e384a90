// The seed's compute job: result[i] = 2·i over a storage buffer, 64 threads
// per workgroup. Rust side: engine::render::compute (WORKGROUP_SIZE).

@group(0) @binding(0) var<storage, read_write> result: array<u32>;

@compute @workgroup_size(64, 1, 1)
fn double_index(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < arrayLength(&result) {
        result[id.x] = id.x * 2u;
    }
}
