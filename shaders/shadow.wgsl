// Shadow pass: depth only, rendered once per shadow-casting light with that
// light's orthographic clip_from_world (selected by a dynamic offset).
// Rust twin: GpuShadowView.

#import engine::object::{objects, VertexIn}

struct ShadowView {
    clip_from_world: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> shadow_view: ShadowView;

@vertex
fn vs_shadow(in: VertexIn) -> @builtin(position) vec4<f32> {
    return shadow_view.clip_from_world * objects[in.slot].world_from_local * vec4<f32>(in.position, 1.0);
}
