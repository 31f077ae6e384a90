//! GPU meshes, built once per distinct shape and shared: every sphere of the
//! same bands (any radius: the mesh is the unit sphere, scaled by the
//! object's matrix) uses one vertex and index buffer, and so do equal planes.
//! A mesh no frame has drawn for a while is freed.

use std::collections::HashMap;

use bevy_ecs::prelude::*;
use wgpu::util::DeviceExt;

use super::context::GpuContext;
use crate::core::mesh::MeshData;
use crate::error::SceneError;

/// Identifies a mesh by the parameters it is built from. Ordered, so draws
/// can be grouped by mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MeshKey {
    /// A UV sphere of radius 1.
    Sphere {
        /// Latitude bands.
        lat: u32,
        /// Longitude bands.
        lon: u32,
    },
    /// A plane.
    Plane {
        /// `half_extent.x.to_bits()`.
        x_bits: u32,
        /// `half_extent.y.to_bits()`.
        z_bits: u32,
    },
}

/// Whether `key` is a sphere of the LOD ladder (same bands both ways).
fn is_lod_level(key: &MeshKey) -> bool {
    matches!(key, MeshKey::Sphere { lat, lon } if lat == lon && super::lod::LOD_LADDER.contains(lat))
}

/// A mesh on the GPU: interleaved position + normal, u32 indices.
pub struct GpuMesh {
    /// Vertex buffer.
    pub vertices: wgpu::Buffer,
    /// Index buffer.
    pub indices: wgpu::Buffer,
    /// Index count.
    pub index_count: u32,
    /// The last frame that drew it.
    last_used: u64,
}

/// Frames a mesh may go unused before it is freed.
pub const MESH_GRACE_FRAMES: u64 = 120;

/// Bytes per vertex: position and normal, three f32 each.
pub const VERTEX_STRIDE: u64 = 24;

/// Vertex attributes: `@location(0) position`, `@location(1) normal`.
pub const VERTEX_ATTRIBUTES: [wgpu::VertexAttribute; 2] = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];

/// Instance attribute: `@location(2) slot`, the object's index in the objects storage buffer.
pub const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![2 => Uint32];

/// Bytes per instance: one `u32` slot.
pub const INSTANCE_STRIDE: u64 = 4;

/// The vertex buffers every mesh pipeline reads: the mesh's interleaved
/// vertices (slot 0) and the draw's instance slots (slot 1).
pub const VERTEX_BUFFERS: &[Option<wgpu::VertexBufferLayout<'static>>] = &[
    Some(wgpu::VertexBufferLayout {
        array_stride: VERTEX_STRIDE,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &VERTEX_ATTRIBUTES,
    }),
    Some(wgpu::VertexBufferLayout {
        array_stride: INSTANCE_STRIDE,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes: &INSTANCE_ATTRIBUTES,
    }),
];

/// The vertex stage of a pipeline drawing these meshes with `entry_point` of `module`.
pub fn mesh_vertex_state<'a>(module: &'a wgpu::ShaderModule, entry_point: &'a str) -> wgpu::VertexState<'a> {
    wgpu::VertexState {
        module,
        entry_point: Some(entry_point),
        compilation_options: Default::default(),
        buffers: VERTEX_BUFFERS,
    }
}

/// Triangle lists, counter-clockwise front faces, back faces culled (meshes are closed or one-sided).
pub const MESH_PRIMITIVE: wgpu::PrimitiveState = wgpu::PrimitiveState {
    topology: wgpu::PrimitiveTopology::TriangleList,
    strip_index_format: None,
    front_face: wgpu::FrontFace::Ccw,
    cull_mode: Some(wgpu::Face::Back),
    unclipped_depth: false,
    polygon_mode: wgpu::PolygonMode::Fill,
    conservative: false,
};

/// All meshes built so far.
#[derive(Resource, Default)]
pub struct MeshCache {
    meshes: HashMap<MeshKey, GpuMesh>,
}

impl MeshCache {
    /// The mesh for `key`, if built.
    pub fn get(&self, key: &MeshKey) -> Option<&GpuMesh> {
        self.meshes.get(key)
    }

    /// Number of distinct meshes.
    pub fn len(&self) -> usize {
        self.meshes.len()
    }

    /// Whether no mesh was built.
    pub fn is_empty(&self) -> bool {
        self.meshes.is_empty()
    }

    /// Builds and uploads the mesh for `key` unless present, and marks it used
    /// in `frame`; returns the bytes uploaded.
    pub fn ensure(
        &mut self,
        ctx: &GpuContext,
        key: MeshKey,
        frame: u64,
        build: impl FnOnce() -> Result<MeshData, SceneError>,
    ) -> Result<u64, SceneError> {
        if let Some(mesh) = self.meshes.get_mut(&key) {
            mesh.last_used = frame;
            return Ok(0);
        }
        let data = build()?;
        let interleaved: Vec<[f32; 6]> = data
            .positions
            .iter()
            .zip(&data.normals)
            .map(|(p, n)| [p[0], p[1], p[2], n[0], n[1], n[2]])
            .collect();
        let vertices = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mesh vertices"),
            contents: bytemuck::cast_slice(&interleaved),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let indices = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mesh indices"),
            contents: bytemuck::cast_slice(&data.indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        let bytes = vertices.size() + indices.size();
        self.meshes.insert(
            key,
            GpuMesh {
                vertices,
                indices,
                index_count: data.indices.len() as u32,
                last_used: frame,
            },
        );
        Ok(bytes)
    }

    /// Frees meshes no frame has drawn for [`MESH_GRACE_FRAMES`], so shapes
    /// that come and go (planes of ever-new sizes, spheres of odd bands)
    /// don't accumulate. The spheres of the LOD ladder stay once built: a
    /// sphere wandering across a level boundary must not rebuild its mesh.
    pub fn evict_unused(&mut self, frame: u64) -> usize {
        let before = self.meshes.len();
        self.meshes
            .retain(|key, m| is_lod_level(key) || frame.saturating_sub(m.last_used) <= MESH_GRACE_FRAMES);
        before - self.meshes.len()
    }
}
