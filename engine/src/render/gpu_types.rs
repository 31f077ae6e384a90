//! Rust twins of the WGSL structs, one per struct, with the same field names
//! in the same order and explicit padding, and the vertex layout the mesh
//! pipelines read, derived from [`GpuVertex`] itself. `tests/shaders.rs`
//! checks every field's offset and type against naga's layout of the WGSL
//! struct, so a field swapped or retyped on one side fails a test.

use std::mem::{offset_of, size_of};

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3, Vec4};

/// The scene's limits size the lights buffer and the shadow-map array.
pub use crate::core::limits::{MAX_LIGHTS, MAX_SHADOW_LIGHTS};

/// Stride between dynamic-offset uniforms; 256 is every adapter's maximum
/// `min_uniform_buffer_offset_alignment`.
pub const UNIFORM_STRIDE: u64 = 256;

/// `Object` in `object.wgsl`: 64 bytes, written every frame for every
/// object that moves.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuObject {
    /// The first row of the local-to-world matrix (an affine matrix: its
    /// fourth row is (0, 0, 0, 1), not stored). The vertex shader derives
    /// the normal's transform from the matrix (the cofactor matrix of its
    /// upper 3 × 3), so no inverse is computed or uploaded per object.
    pub row_x: Vec4,
    /// Its second row.
    pub row_y: Vec4,
    /// Its third row.
    pub row_z: Vec4,
    /// Linear base colour.
    pub base_color: Vec3,
    /// Roughness (low 16 bits) and metallic (high 16 bits), each as WGSL's
    /// `pack2x16unorm` packs it ([`pack_unorm16x2`]).
    pub roughness_metallic: u32,
}

impl GpuObject {
    /// The object of `world_from_local` (affine) with `base_color`,
    /// `roughness` and `metallic` (each in [0, 1]).
    #[inline]
    pub fn new(world_from_local: &Mat4, base_color: Vec3, roughness: f32, metallic: f32) -> Self {
        let rows = world_from_local.transpose();
        Self {
            row_x: rows.x_axis,
            row_y: rows.y_axis,
            row_z: rows.z_axis,
            base_color,
            roughness_metallic: pack_unorm16x2(roughness, metallic),
        }
    }

    /// Its local-to-world matrix.
    pub fn world_from_local(&self) -> Mat4 {
        Mat4::from_cols(self.row_x, self.row_y, self.row_z, Vec4::W).transpose()
    }
}

/// `a` and `b` as WGSL's `pack2x16unorm` packs them: each clamped to [0, 1],
/// scaled by 65 535 and rounded, `a` in the low 16 bits. `unpack2x16unorm`
/// gives back each within 1 / 131 070, 0 and 1 exactly.
#[inline]
pub fn pack_unorm16x2(a: f32, b: f32) -> u32 {
    // The value is at least ½ (NaN is clamped to NaN, which casts to 0,
    // as its floor would), so truncating is flooring: a conversion where
    // `floor` is a function call on baseline x86-64 (no SSE4.1).
    let q = |v: f32| (0.5 + 65535.0 * v.clamp(0.0, 1.0)) as u32;
    q(a) | (q(b) << 16)
}

/// `VertexIn` in `object.wgsl` (its per-vertex part): what a mesh's vertex
/// buffer holds, interleaved.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuVertex {
    /// Local position.
    pub position: [f32; 3],
    /// Local unit normal.
    pub normal: [f32; 3],
}

/// `@location`s of [`GpuVertex`], with their offsets taken from the struct.
pub const VERTEX_ATTRIBUTES: [wgpu::VertexAttribute; 2] = [
    wgpu::VertexAttribute {
        format: wgpu::VertexFormat::Float32x3,
        offset: offset_of!(GpuVertex, position) as u64,
        shader_location: 0,
    },
    wgpu::VertexAttribute {
        format: wgpu::VertexFormat::Float32x3,
        offset: offset_of!(GpuVertex, normal) as u64,
        shader_location: 1,
    },
];

/// Bytes per vertex: the size of [`GpuVertex`].
pub const VERTEX_STRIDE: u64 = size_of::<GpuVertex>() as u64;

/// The instance-rate input of `VertexIn`: the object's slot in `objects`.
pub type GpuInstance = u32;

/// `@location(2) slot`, per instance.
pub const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 1] = [wgpu::VertexAttribute {
    format: wgpu::VertexFormat::Uint32,
    offset: 0,
    shader_location: 2,
}];

/// Bytes per instance: the size of [`GpuInstance`].
pub const INSTANCE_STRIDE: u64 = size_of::<GpuInstance>() as u64;

/// `HIDDEN` in `object.wgsl`: the bit of an instance slot that the GPU's
/// occlusion test sets on an exact sphere it found hidden; the vertex
/// shaders then collapse its polygon.
pub const HIDDEN_INSTANCE: GpuInstance = 1 << 31;

/// `CullView` in `cull.wgsl`: one pass of the GPU's occlusion test (built by
/// `occlusion::CullView::gpu`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuCullView {
    /// The pass's clip-from-world.
    pub clip_from_world: Mat4,
    /// The eye, w = 1, for a perspective pass; zero for an orthographic one.
    pub eye: Vec4,
    /// A perspective pass's right axis (unit), w = 0.
    pub right: Vec4,
    /// Its up axis.
    pub up: Vec4,
    /// Its forward axis.
    pub forward: Vec4,
    /// (scale x, offset x, scale y, offset y) from a tangent to NDC.
    pub tan_to_ndc: Vec4,
    /// NDC half-extent per world unit across the axis at key 1, x.
    pub across_x: f32,
    /// The same, y.
    pub across_y: f32,
    /// Key units per world unit along the axis.
    pub key_per_unit: f32,
    /// NDC depth is `depth_a + depth_b / key` in perspective.
    pub depth_a: f32,
    /// See `depth_a`.
    pub depth_b: f32,
    /// Shadow pass: constant bias.
    pub bias_constant: f32,
    /// Shadow pass: slope-scaled bias.
    pub bias_slope: f32,
    /// Shadow pass: texels across the map.
    pub bias_texels: u32,
    /// Grid columns.
    pub columns: u32,
    /// Grid rows.
    pub rows: u32,
    /// The grid's first tile in the tiles buffer.
    pub first_tile: u32,
    /// Exact spheres tested: `count0 + count1`.
    pub count: u32,
    /// First instance of the first run.
    pub first0: u32,
    /// Instances of the first run.
    pub count0: u32,
    /// First instance of the second run.
    pub first1: u32,
    /// Instances of the second run.
    pub count1: u32,
    /// Its first word in the compaction's block sums.
    pub first_block: u32,
    /// Up to the struct's 16-byte alignment.
    pub _pad: [u32; 3],
}

/// `ShadowView` in `shadow.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuShadowView {
    /// The light's orthographic clip-from-world.
    pub clip_from_world: Mat4,
}

/// One [`GpuShadowView`] at its [`UNIFORM_STRIDE`] slot of the shadow views
/// buffer, which the shadow pass binds at a dynamic offset per light.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuShadowViewSlot {
    /// The view.
    pub view: GpuShadowView,
    /// Up to the stride.
    pub _pad: [Vec4; 12],
}

/// `DiskJob` in `disks.wgsl`: one shadow layer's run of exact spheres,
/// rasterised in compute.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuDiskJob {
    /// The layer's clip-from-world (its [`GpuShadowView`]'s).
    pub clip_from_world: Mat4,
    /// First instance of the run.
    pub first: u32,
    /// Instances of the run.
    pub count: u32,
    /// The layer.
    pub layer: u32,
    /// The maps' side in texels.
    pub size: u32,
    /// Constant bias, in units of the depth's resolution at its exponent.
    pub constant_bias: f32,
    /// Slope-scaled bias.
    pub slope_bias: f32,
    /// 1 when neither bias is negative (a biased depth is never nearer).
    pub bias_only_deeper: u32,
    /// Up to the struct's 16-byte alignment.
    pub _pad: u32,
}

/// `MergeView` in `disks.wgsl`: which layer's kept depths a merge writes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuMergeView {
    /// The layer.
    pub layer: u32,
    /// The maps' side in texels.
    pub size: u32,
    /// Padding.
    pub pad_a: u32,
    /// Padding.
    pub pad_b: u32,
}

/// One [`GpuMergeView`] at its [`UNIFORM_STRIDE`] slot, bound at a dynamic
/// offset per layer.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuMergeViewSlot {
    /// The view.
    pub view: GpuMergeView,
    /// Up to the stride.
    pub _pad: [Vec4; 15],
}

const _: () = assert!(size_of::<GpuMergeViewSlot>() as u64 == UNIFORM_STRIDE);

/// `SplatJob` in `splats.wgsl`: one lit run of exact spheres, rasterised
/// and shaded in compute.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuSplatJob {
    /// First instance of the run.
    pub first: u32,
    /// Instances of the run.
    pub count: u32,
    /// 1: the ripple variant.
    pub ripple: u32,
    /// Its first sphere's own entry: the spheres of the jobs before it.
    pub base: u32,
}

/// `SplatView` in `splats.wgsl`: the lit target's rays and size.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuSplatView {
    /// The unnormalised direction of the ray through the target's top-left corner.
    pub corner: Vec4,
    /// Its change per pixel rightwards.
    pub step_x: Vec4,
    /// Its change per pixel downwards.
    pub step_y: Vec4,
    /// The target's width in pixels.
    pub width: u32,
    /// Its height.
    pub height: u32,
    /// The jobs' spheres: their own entries come first.
    pub spheres: u32,
    /// The entries of the pool after them.
    pub pool: u32,
}

/// `View` in `lights.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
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
    /// Lights in use (entries of [`GpuLights`] past it are ignored).
    pub light_count: u32,
    /// Direct light kept in shadow.
    pub shadow_factor: f32,
    /// Padding.
    pub pad_a: u32,
    /// Padding.
    pub pad_b: u32,
}

/// `Light` in `lights.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuLight {
    /// The light's whole shadow box as a clip-from-world (the seed's
    /// outside-the-box rule is evaluated against it).
    pub clip_from_world: Mat4,
    /// The shadow map's clip-from-world: the box narrowed across the light's
    /// axis to the casters inside it (equal to `clip_from_world` when unfitted).
    pub map_from_world: Mat4,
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
    pub pad_a: u32,
    /// Padding.
    pub pad_b: u32,
    /// Padding.
    pub pad_c: u32,
}

/// `Lights` in `lights.wgsl`: every light in one uniform buffer; entries past
/// [`GpuView::light_count`] are ignored.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuLights {
    /// The lights, [`MAX_LIGHTS`] of them.
    pub items: [GpuLight; MAX_LIGHTS],
}

/// What every moving object costs the upload each frame.
const _: () = assert!(size_of::<GpuObject>() == 64);

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    #[test]
    fn unorm16_pairs_unpack_within_half_a_step_with_both_ends_exact() {
        // WGSL's unpack2x16unorm: each 16-bit half over 65 535.
        let unpack = |p: u32| [(p & 0xffff) as f32 / 65535.0, (p >> 16) as f32 / 65535.0];
        assert_eq!(unpack(pack_unorm16x2(0.0, 1.0)), [0.0, 1.0]);
        assert_eq!(unpack(pack_unorm16x2(1.0, 0.0)), [1.0, 0.0]);
        for k in 0..=1000 {
            let (a, b) = (k as f32 / 1000.0, 1.0 - (k as f32 / 1000.0).powi(3));
            let [ua, ub] = unpack(pack_unorm16x2(a, b));
            assert!((ua - a).abs() <= 0.5 / 65535.0 + 1e-7, "{a} came back {ua}");
            assert!((ub - b).abs() <= 0.5 / 65535.0 + 1e-7, "{b} came back {ub}");
        }
        // Out of range is clamped, as the WGSL built-in does.
        assert_eq!(unpack(pack_unorm16x2(-0.5, 7.0)), [0.0, 1.0]);
        // Every value lands where `floor(0.5 + 65 535 v)` puts it, the
        // steps' midpoints and their neighbours included.
        for k in 0..=65535u32 * 4 {
            let v = k as f32 / (65535.0 * 4.0);
            for v in [v.next_down(), v, v.next_up()].map(|v| v.clamp(0.0, 1.0)) {
                let want = (0.5 + 65535.0 * v).floor() as u32;
                assert_eq!(pack_unorm16x2(v, 0.0), want, "{v}");
            }
        }
    }

    #[test]
    fn an_objects_three_rows_give_back_its_affine_matrix_bit_for_bit() {
        let m = Mat4::from_scale_rotation_translation(
            Vec3::new(0.3, 1.7, 2.0),
            Quat::from_axis_angle(Vec3::new(1.0, -2.0, 0.5).normalize(), 0.9),
            Vec3::new(-4.0, 12.5, 3.25),
        );
        let o = GpuObject::new(&m, Vec3::new(0.1, 0.2, 0.3), 0.25, 0.75);
        assert_eq!(
            o.world_from_local().to_cols_array().map(f32::to_bits),
            m.to_cols_array().map(f32::to_bits)
        );
        // Row i holds the matrix's i-th row: its translation in `w`.
        assert_eq!([o.row_x.w, o.row_y.w, o.row_z.w], [-4.0, 12.5, 3.25]);
        assert_eq!(o.roughness_metallic, pack_unorm16x2(0.25, 0.75));
    }
}
