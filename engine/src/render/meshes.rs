//! GPU meshes, built once per distinct shape and shared: every sphere of the
//! same bands (any radius: the mesh is the unit sphere, scaled by the
//! object's matrix) uses one vertex and index buffer, and so do equal planes.
//! A mesh no frame has drawn for a while is freed. [`prepare_meshes`] builds
//! the meshes of this frame's draw list that are not built yet
//! ([`PrepareSet::Objects`](super::PrepareSet::Objects), after the draw list).

use std::collections::HashMap;

use bevy_ecs::prelude::*;
use glam::Vec2;

use super::context::GpuContext;
use super::data::{FrameCount, Work};
use super::draw_list::{DrawList, MeshKey};
use super::gpu_types::{GpuVertex, INSTANCE_ATTRIBUTES, INSTANCE_STRIDE, VERTEX_ATTRIBUTES, VERTEX_STRIDE};
use super::upload;
use crate::core::components::{Plane, Sphere};
use crate::core::mesh::{self, MeshData};
use crate::error::SceneError;

impl MeshKey {
    /// The mesh this key names.
    pub fn build(&self) -> Result<MeshData, SceneError> {
        match *self {
            MeshKey::SphereExact => Err(SceneError::Inconsistent {
                field: "mesh",
                detail: "an exact sphere is ray-cast, it has no mesh".into(),
            }),
            MeshKey::Sphere { lat, lon } => mesh::sphere_mesh(&Sphere::new(1.0, lat, lon)?),
            MeshKey::Plane { x_bits, z_bits } => mesh::plane_mesh(&Plane {
                half_extent: Vec2::new(f32::from_bits(x_bits), f32::from_bits(z_bits)),
            }),
        }
    }
}

/// Builds the meshes the draw list names and frees those no frame has drawn for a while.
pub fn prepare_meshes(
    ctx: Res<GpuContext>,
    frame: Res<FrameCount>,
    draws: Res<DrawList>,
    mut meshes: ResMut<MeshCache>,
    mut work: MessageWriter<Work>,
) {
    let mut done = Work::default();
    for &mesh in &draws.meshes {
        match meshes.ensure(&ctx, mesh, frame.0) {
            Ok(w) => done += w,
            Err(e) => log::error!("the mesh {mesh:?} cannot be built: {e}"),
        }
    }
    meshes.evict_unused(frame.0);
    done.send(&mut work);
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
    /// in `frame`; returns the work of building it (none when it was there).
    pub fn ensure(&mut self, ctx: &GpuContext, key: MeshKey, frame: u64) -> Result<Work, SceneError> {
        if let Some(mesh) = self.meshes.get_mut(&key) {
            mesh.last_used = frame;
            return Ok(Work::default());
        }
        let data = key.build()?;
        let interleaved: Vec<GpuVertex> = data
            .positions
            .iter()
            .zip(&data.normals)
            .map(|(&position, &normal)| GpuVertex { position, normal })
            .collect();
        let (vertices, mut work) = upload::buffer_with(ctx, "mesh vertices", wgpu::BufferUsages::VERTEX, &interleaved);
        let (indices, index_work) = upload::buffer_with(ctx, "mesh indices", wgpu::BufferUsages::INDEX, &data.indices);
        work += index_work;
        self.meshes.insert(
            key,
            GpuMesh {
                vertices,
                indices,
                index_count: data.indices.len() as u32,
                last_used: frame,
            },
        );
        Ok(work)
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
