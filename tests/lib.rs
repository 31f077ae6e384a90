//! Helpers for the workspace tests: an independent pinhole camera and ray
//! intersections (written from the textbook, not from the engine's math, so
//! that agreement with the renderer means something), and a place to write
//! the images of a failing test.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::PathBuf;

use bevy_ecs::prelude::*;
use engine::core::components::*;
use engine::render::context::{GpuContext, backend_order};
use glam::Vec3;

/// A device on every adapter this machine has, one per backend (`WGPU_BACKEND`
/// narrows the list): tests run on each, so they pass on lavapipe and llvmpipe alike.
pub fn adapters() -> Vec<GpuContext> {
    let found: Vec<GpuContext> = backend_order()
        .into_iter()
        .filter_map(|b| GpuContext::new_headless_on(&[b]).ok())
        .collect();
    assert!(
        !found.is_empty(),
        "no graphics adapter: install mesa-vulkan-drivers (lavapipe) or Mesa's GL drivers (llvmpipe)"
    );
    let names: Vec<String> = found.iter().map(GpuContext::describe).collect();
    eprintln!("testing on: {}", names.join("; "));
    found
}

/// A pinhole camera: rays through pixel centres, y down in the image.
#[derive(Debug, Clone, Copy)]
pub struct Pinhole {
    pub eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    tan_half: f32,
    width: u32,
    height: u32,
}

impl Pinhole {
    pub fn new(eye: Vec3, target: Vec3, up: Vec3, fov_y: f32, width: u32, height: u32) -> Self {
        let forward = (target - eye).normalize();
        let right = forward.cross(up).normalize();
        let up = right.cross(forward);
        Self {
            eye,
            forward,
            right,
            up,
            tan_half: (fov_y / 2.0).tan(),
            width,
            height,
        }
    }

    /// Unit direction through the centre of pixel (x, y).
    pub fn ray(&self, x: u32, y: u32) -> Vec3 {
        self.ray_at(x as f32 + 0.5, y as f32 + 0.5)
    }

    /// Unit direction through the image point (`px`, `py`), in pixels from
    /// the top-left corner (a pixel's centre is at + 0.5).
    pub fn ray_at(&self, px: f32, py: f32) -> Vec3 {
        let aspect = self.width as f32 / self.height as f32;
        let sx = (2.0 * px / self.width as f32 - 1.0) * self.tan_half * aspect;
        let sy = (1.0 - 2.0 * py / self.height as f32) * self.tan_half;
        (self.forward + self.right * sx + self.up * sy).normalize()
    }

    /// The unit view direction.
    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// Pixel coordinates of a world point (x right, y down), if in front.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32)> {
        let d = p - self.eye;
        let z = d.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        let aspect = self.width as f32 / self.height as f32;
        let sx = d.dot(self.right) / z / (self.tan_half * aspect);
        let sy = d.dot(self.up) / z / self.tan_half;
        Some((
            (sx + 1.0) * 0.5 * self.width as f32,
            (1.0 - sy) * 0.5 * self.height as f32,
        ))
    }

    /// Focal length in pixels.
    pub fn focal_px(&self) -> f32 {
        self.height as f32 / 2.0 / self.tan_half
    }
}

/// Nearest t > 0 where the ray o + t·d (d unit) meets the sphere.
pub fn ray_sphere(o: Vec3, d: Vec3, centre: Vec3, radius: f32) -> Option<f32> {
    let oc = o - centre;
    let b = oc.dot(d);
    let c = oc.length_squared() - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    [-b - s, -b + s].into_iter().find(|t| *t > 1e-4)
}

/// Signed distance, in pixels, by which the ray of a pixel passes inside the
/// sphere's silhouette (positive inside).
pub fn silhouette_margin_px(cam: &Pinhole, d: Vec3, centre: Vec3, radius: f32) -> f32 {
    let oc = centre - cam.eye;
    let along = oc.dot(d);
    let miss = (oc - d * along).length();
    (radius - miss) / along.max(1e-6) * cam.focal_px()
}

/// t > 0 where the ray meets the horizontal plane y = h.
pub fn ray_plane_y(o: Vec3, d: Vec3, h: f32) -> Option<f32> {
    if d.y.abs() < 1e-8 {
        return None;
    }
    let t = (h - o.y) / d.y;
    (t > 0.0).then_some(t)
}

/// A folder for the images of a failing test: `target/test-output/NAME`.
pub fn failure_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../target/test-output")
        .join(name);
    std::fs::create_dir_all(&dir).expect("create test output folder");
    dir
}

/// Writes `image` into the failure folder of `test` and returns its path.
pub fn save_failure_image(test: &str, file: &str, image: &image::RgbaImage) -> PathBuf {
    let path = failure_dir(test).join(file);
    image.save(&path).expect("write failure image");
    path
}

/// A shadow-casting sphere of `bands` × `bands` at `centre`.
pub fn spawn_sphere(world: &mut World, centre: Vec3, radius: f32, bands: u32, material: Material) -> Entity {
    world
        .spawn((
            Sphere::new(radius, bands, bands).unwrap(),
            material,
            Transform::from_translation(centre),
            GlobalTransform::default(),
            ShadowCaster,
        ))
        .id()
}

/// A point light at `position`.
pub fn spawn_light(world: &mut World, position: Vec3, light: PointLight) -> Entity {
    world
        .spawn((light, Transform::from_translation(position), GlobalTransform::default()))
        .id()
}

/// What the device saw, independent of the engine's own counters: wgpu's
/// counts of live objects (its `counters` feature) and — through
/// [`observe_frame`] — the passes the GPU put timestamps on. A pass or an
/// allocation the engine forgets to count still shows here.
///
/// wgpu-hal 30's Vulkan backend counts a texture when it is destroyed but
/// not when it is created, so there the live textures are unknown (`None`)
/// and their memory stands in for them; GL counts textures but no memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeviceCounts {
    pub buffers: isize,
    pub textures: Option<isize>,
    pub texture_bytes: isize,
    pub bind_groups: isize,
    pub pipelines: isize,
}

impl DeviceCounts {
    /// The device's counts now, once its finished work has been cleaned up
    /// (a wait, so objects dropped earlier are gone from the counts).
    pub fn read(ctx: &GpuContext) -> Self {
        let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
        let hal = ctx.device.get_internal_counters().hal;
        Self {
            buffers: hal.buffers.read(),
            textures: (ctx.info.backend != wgpu::Backend::Vulkan).then(|| hal.textures.read()),
            texture_bytes: hal.texture_memory.read(),
            bind_groups: hal.bind_groups.read(),
            pipelines: hal.render_pipelines.read() + hal.compute_pipelines.read(),
        }
    }

    /// What changed from `before` to `self`.
    pub fn since(&self, before: &Self) -> Self {
        Self {
            buffers: self.buffers - before.buffers,
            textures: self.textures.zip(before.textures).map(|(a, b)| a - b),
            texture_bytes: self.texture_bytes - before.texture_bytes,
            bind_groups: self.bind_groups - before.bind_groups,
            pipelines: self.pipelines - before.pipelines,
        }
    }

    /// Nothing new is alive: no buffer, texture, texture memory, bind group or pipeline.
    pub fn nothing_new(&self) -> bool {
        self.buffers <= 0
            && self.textures.is_none_or(|t| t <= 0)
            && self.texture_bytes <= 0
            && self.bind_groups <= 0
            && self.pipelines <= 0
    }
}

/// One frame at `t` with what the device saw of it: the engine's counters,
/// wgpu's, and the labels of the passes the GPU timed in that frame (`None`
/// where the adapter has no timestamp queries).
pub fn observe_frame(
    r: &mut engine::headless::HeadlessRenderer,
    t: f64,
) -> (engine::render::FrameStats, DeviceCounts, Option<Vec<&'static str>>) {
    let ctx = r.context().clone();
    r.set_time(t).unwrap();
    let before = DeviceCounts::read(&ctx);
    r.render().unwrap();
    let stats = r.stats();
    let seen = DeviceCounts::read(&ctx).since(&before);
    // Timestamps arrive after the GPU finished the frame: read them at the
    // next frame's readback (an unchanged frame, which records nothing).
    r.render().unwrap();
    let timings = r.world().resource::<engine::render::timing::GpuTimings>().clone();
    let labels = timings.supported.then(|| {
        if timings.frame == stats.frame {
            timings.passes.iter().map(|p| p.label).collect()
        } else {
            Vec::new()
        }
    });
    (stats, seen, labels)
}

/// Runs `kernel` (WGSL composed with the engine's shader library; entry
/// `probe`, `@group(0) @binding(0)` an input `array<vec4<f32>>`, binding 1 a
/// read-write output `array<vec4<f32>>` of `outputs_per_input` entries per
/// input) on `ctx` over `inputs`, and returns the outputs.
pub fn gpu_probe(ctx: &GpuContext, kernel: &str, inputs: &[[f32; 4]], outputs_per_input: usize) -> Vec<[f32; 4]> {
    use wgpu::util::DeviceExt;
    let module = engine::render::shaders::compose("probe", "tests/lib.rs", kernel).unwrap_or_else(|e| panic!("{e}"));
    let d = &ctx.device;
    let module = d.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("probe"),
        source: wgpu::ShaderSource::Naga(std::borrow::Cow::Owned(module)),
    });
    let pipeline = d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("probe"),
        layout: None,
        module: &module,
        entry_point: Some("probe"),
        compilation_options: Default::default(),
        cache: None,
    });
    let input = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(inputs),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let size = (inputs.len() * outputs_per_input * 16) as u64;
    let output = d.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let readback = d.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: input.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: output.as_entire_binding(),
            },
        ],
    });
    let mut encoder = d.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups((inputs.len() as u32).div_ceil(64), 1, 1);
    }
    encoder.copy_buffer_to_buffer(&output, 0, &readback, 0, size);
    ctx.queue.submit([encoder.finish()]);
    readback.map_async(wgpu::MapMode::Read, .., |r| r.unwrap());
    d.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let out = bytemuck::cast_slice::<u8, [f32; 4]>(&readback.get_mapped_range(..).unwrap()).to_vec();
    ctx.take_errors("running a probe kernel").unwrap();
    out
}

/// The first `len` u32 of `buffer` (which must allow `COPY_SRC`), read
/// back after everything submitted so far.
pub fn read_u32s(ctx: &GpuContext, buffer: &wgpu::Buffer, len: usize) -> Vec<u32> {
    let size = (len * 4) as u64;
    let readback = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test readback"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    encoder.copy_buffer_to_buffer(buffer, 0, &readback, 0, size);
    ctx.queue.submit([encoder.finish()]);
    readback.map_async(wgpu::MapMode::Read, .., |r| r.unwrap());
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let out = bytemuck::cast_slice::<u8, u32>(&readback.get_mapped_range(..).unwrap()).to_vec();
    ctx.take_errors("reading a buffer back").unwrap();
    out
}

/// Each of the first `layers` layers of a square `Depth32Float` array
/// texture of side `size` (which must allow `COPY_SRC`), read back after
/// everything submitted so far, row by row; `None` where the adapter cannot
/// copy a depth texture to a buffer (GL).
pub fn read_depth_layers(ctx: &GpuContext, texture: &wgpu::Texture, size: u32, layers: u32) -> Option<Vec<Vec<f32>>> {
    let copies = wgpu::DownlevelFlags::DEPTH_TEXTURE_AND_BUFFER_COPIES;
    if !ctx.adapter.get_downlevel_capabilities().flags.contains(copies) {
        return None;
    }
    let row = (size * 4).div_ceil(256) * 256;
    let bytes = u64::from(row) * u64::from(size);
    (0..layers)
        .map(|layer| {
            let readback = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("test depth readback"),
                size: bytes,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: 0, y: 0, z: layer },
                    aspect: wgpu::TextureAspect::DepthOnly,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row),
                        rows_per_image: Some(size),
                    },
                },
                wgpu::Extent3d {
                    width: size,
                    height: size,
                    depth_or_array_layers: 1,
                },
            );
            ctx.queue.submit([encoder.finish()]);
            readback.map_async(wgpu::MapMode::Read, .., |r| r.unwrap());
            ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
            let data = readback.get_mapped_range(..).unwrap();
            let texels = (0..size as usize)
                .flat_map(|y| {
                    let start = y * row as usize;
                    bytemuck::cast_slice::<u8, f32>(&data[start..start + size as usize * 4]).to_vec()
                })
                .collect();
            ctx.take_errors("reading a depth texture back").unwrap();
            texels
        })
        .collect::<Vec<_>>()
        .into()
}
