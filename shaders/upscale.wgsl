// Render scale: the lit pass drawn at a fraction of the output's size is
// stretched over the whole output by one full-screen triangle, each output
// pixel sampling the smaller image bilinearly at its own centre.

@group(0) @binding(0) var source: texture_2d<f32>;
@group(0) @binding(1) var source_sampler: sampler;

struct Out {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

// Vertex `index` (0..3) of a triangle that covers the clip square [-1, 1]²:
// (-1, -1), (3, -1), (-1, 3); uv runs 0..1 over the square, y down.
@vertex
fn vs_upscale(@builtin(vertex_index) index: u32) -> Out {
    let x = f32((index << 1u) & 2u);
    let y = f32(index & 2u);
    var out: Out;
    out.clip = vec4<f32>(x * 2.0 - 1.0, 1.0 - y * 2.0, 0.0, 1.0);
    out.uv = vec2<f32>(x, y);
    return out;
}

@fragment
fn fs_upscale(in: Out) -> @location(0) vec4<f32> {
    return textureSampleLevel(source, source_sampler, in.uv, 0.0);
}
