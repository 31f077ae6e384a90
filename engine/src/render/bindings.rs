//! Bind group indices and bindings, declared once. The layouts are built from
//! these constants, and [`TABLE`] lists them by WGSL variable (and the
//! library file that declares it) so that `tests/shaders.rs` can check every
//! `@group/@binding` of the composed shaders against them: a binding can't
//! drift between Rust and WGSL unnoticed. Two helpers build a buffer's
//! layout entry and its whole-buffer bind group entry.

/// Group indices.
pub mod group {
    /// Per-view data (lit pass: view, lights, shadow maps; shadow pass: the light's view).
    pub const VIEW: u32 = 0;
    /// Per-object data.
    pub const OBJECT: u32 = 1;
    /// The compute job's storage.
    pub const COMPUTE: u32 = 0;
    /// The GPU occlusion test's views, tiles and instances (group 1 is
    /// [`OBJECT`], bound as in the passes).
    pub const CULL: u32 = 0;
    /// The shadow disks' jobs, depths and instances (group 1 is [`OBJECT`]),
    /// and their merge's view and kept depths.
    pub const DISKS: u32 = 0;
    /// The lit splats' jobs, view, instances and per-sample buffers (groups
    /// 0 and 1 are the lit pass's [`VIEW`] and [`OBJECT`]); their merge's
    /// view and shaded pixels.
    pub const SPLATS: u32 = 2;
    /// The lit splats' plan, bound for the plan's dispatches only.
    pub const SPLAT_PLAN: u32 = 3;
}

/// Bindings in [`group::VIEW`] of the lit pass.
pub mod lit_view {
    /// `View` uniform.
    pub const VIEW: u32 = 0;
    /// `Lights` uniform: every light in one buffer.
    pub const LIGHTS: u32 = 1;
    /// Shadow depth map array.
    pub const SHADOW_MAPS: u32 = 2;
    /// Comparison sampler.
    pub const SHADOW_SAMPLER: u32 = 3;
}

/// Bindings in [`group::VIEW`] of the shadow pass.
pub mod shadow_view {
    /// `ShadowView` uniform, dynamic offset per light.
    pub const SHADOW_VIEW: u32 = 0;
}

/// Bindings in [`group::OBJECT`].
pub mod object {
    /// `objects` storage buffer (`array<Object>`), indexed by instance slot.
    pub const OBJECTS: u32 = 0;
}

/// Bindings of the compute job.
pub mod compute {
    /// `result` storage buffer.
    pub const RESULT: u32 = 0;
}

/// Bindings in [`group::CULL`] of the GPU occlusion test.
pub mod cull {
    /// `views` storage buffer: one `CullView` per culled pass.
    pub const VIEWS: u32 = 0;
    /// `tiles` storage buffer: each pass's hidden count, then their grids.
    pub const TILES: u32 = 1;
    /// `instances`: the instance slots the draws read, flagged in place.
    pub const INSTANCES: u32 = 2;
    /// `packed`: each run's unhidden slots, packed, for its indirect draw.
    pub const PACKED: u32 = 3;
    /// `blocks`: the compaction's block counts, then offsets.
    pub const BLOCKS: u32 = 4;
    /// `draws`: the runs' indirect draws.
    pub const DRAWS: u32 = 5;
}

/// Bindings in [`group::DISKS`] (`disks.wgsl`).
pub mod disks {
    /// `jobs`: one `DiskJob` per shadow layer's run of exact spheres.
    pub const JOBS: u32 = 0;
    /// `depths`: per layer, each texel's nearest depth (complemented).
    pub const DEPTHS: u32 = 1;
    /// `instances`: the instance slots the jobs' runs index.
    pub const INSTANCES: u32 = 2;
    /// `merge_view`: the merged layer, at a dynamic offset.
    pub const MERGE_VIEW: u32 = 3;
    /// `kept`: the same depths, read by the merge.
    pub const KEPT: u32 = 4;
}

/// Bindings in [`group::SPLATS`] (`splats.wgsl`).
pub mod splats {
    /// `jobs`: one `SplatJob` per lit run of exact spheres.
    pub const JOBS: u32 = 0;
    /// `splat_view`: the target's rays and size.
    pub const SPLAT_VIEW: u32 = 1;
    /// `instances`: the instance slots the jobs' runs index.
    pub const INSTANCES: u32 = 2;
    /// `depths`: per sample, the nearest depth (complemented).
    pub const DEPTHS: u32 = 3;
    /// `ids`: per sample, the nearest sphere's id.
    pub const IDS: u32 = 4;
    /// `shaded`: per pixel, colour and depth, and the sample mask.
    pub const SHADED: u32 = 5;
    /// `merged`: the same pixels, read by the merge.
    pub const MERGED: u32 = 6;
    /// `entries`: the walks' work, a chunk of a sphere's tiles each.
    pub const ENTRIES: u32 = 7;
    /// `tile_far`: per screen tile, the farthest depth of its nearest
    /// sphere that covers it whole.
    pub const TILE_FAR: u32 = 8;
    /// `plan` ([`super::group::SPLAT_PLAN`]): the pool's entries taken, and
    /// the walks' indirect dispatch.
    pub const PLAN: u32 = 0;
}

/// Bindings of the render-scale upscale (group 0).
pub mod upscale {
    /// The lit pass's smaller image.
    pub const SOURCE: u32 = 0;
    /// Its bilinear sampler.
    pub const SAMPLER: u32 = 1;
}

/// A layout entry for a buffer at `binding`, seen by `visibility`, of `ty`,
/// at a dynamic offset when `dynamic`.
pub fn buffer_layout(
    binding: u32,
    visibility: wgpu::ShaderStages,
    ty: wgpu::BufferBindingType,
    dynamic: bool,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: dynamic,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A bind group entry binding the whole of `buffer` at `binding`.
pub fn whole_buffer(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

/// One resource variable of a shader module.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Binding {
    /// The shader module (`shaders::ShaderEntry::name`) that binds it.
    pub module: &'static str,
    /// The library file that declares it (its import path), or `None` when
    /// the entry file itself does.
    pub declared_in: Option<&'static str>,
    /// The WGSL variable.
    pub name: &'static str,
    /// `@group`.
    pub group: u32,
    /// `@binding`.
    pub binding: u32,
}

const fn entry(
    module: &'static str,
    declared_in: Option<&'static str>,
    name: &'static str,
    group: u32,
    binding: u32,
) -> Binding {
    Binding {
        module,
        declared_in,
        name,
        group,
        binding,
    }
}

const LIGHTS_WGSL: Option<&str> = Some("engine::lights");
const OBJECT_WGSL: Option<&str> = Some("engine::object");

/// Every resource variable of every module.
pub const TABLE: &[Binding] = &[
    entry("lit", LIGHTS_WGSL, "view", group::VIEW, lit_view::VIEW),
    entry("lit", LIGHTS_WGSL, "lights", group::VIEW, lit_view::LIGHTS),
    entry("lit", LIGHTS_WGSL, "shadow_maps", group::VIEW, lit_view::SHADOW_MAPS),
    entry(
        "lit",
        LIGHTS_WGSL,
        "shadow_sampler",
        group::VIEW,
        lit_view::SHADOW_SAMPLER,
    ),
    entry("lit", OBJECT_WGSL, "objects", group::OBJECT, object::OBJECTS),
    entry("shadow", None, "shadow_view", group::VIEW, shadow_view::SHADOW_VIEW),
    entry("shadow", OBJECT_WGSL, "objects", group::OBJECT, object::OBJECTS),
    entry("compute", None, "result", group::COMPUTE, compute::RESULT),
    entry("cull", None, "views", group::CULL, cull::VIEWS),
    entry("cull", None, "tiles", group::CULL, cull::TILES),
    entry("cull", None, "instances", group::CULL, cull::INSTANCES),
    entry("cull", None, "packed", group::CULL, cull::PACKED),
    entry("cull", None, "blocks", group::CULL, cull::BLOCKS),
    entry("cull", None, "draws", group::CULL, cull::DRAWS),
    entry("cull", OBJECT_WGSL, "objects", group::OBJECT, object::OBJECTS),
    entry("disks", None, "jobs", group::DISKS, disks::JOBS),
    entry("disks", None, "depths", group::DISKS, disks::DEPTHS),
    entry("disks", None, "instances", group::DISKS, disks::INSTANCES),
    entry("disks", None, "merge_view", group::DISKS, disks::MERGE_VIEW),
    entry("disks", None, "kept", group::DISKS, disks::KEPT),
    entry("disks", OBJECT_WGSL, "objects", group::OBJECT, object::OBJECTS),
    entry("splats", None, "jobs", group::SPLATS, splats::JOBS),
    entry("splats", None, "splat_view", group::SPLATS, splats::SPLAT_VIEW),
    entry("splats", None, "instances", group::SPLATS, splats::INSTANCES),
    entry("splats", None, "depths", group::SPLATS, splats::DEPTHS),
    entry("splats", None, "ids", group::SPLATS, splats::IDS),
    entry("splats", None, "shaded", group::SPLATS, splats::SHADED),
    entry("splats", None, "merged", group::SPLATS, splats::MERGED),
    entry("splats", None, "entries", group::SPLATS, splats::ENTRIES),
    entry("splats", None, "tile_far", group::SPLATS, splats::TILE_FAR),
    entry("splats", None, "plan", group::SPLAT_PLAN, splats::PLAN),
    entry("splats", LIGHTS_WGSL, "view", group::VIEW, lit_view::VIEW),
    entry("splats", LIGHTS_WGSL, "lights", group::VIEW, lit_view::LIGHTS),
    entry("splats", LIGHTS_WGSL, "shadow_maps", group::VIEW, lit_view::SHADOW_MAPS),
    entry(
        "splats",
        LIGHTS_WGSL,
        "shadow_sampler",
        group::VIEW,
        lit_view::SHADOW_SAMPLER,
    ),
    entry("splats", OBJECT_WGSL, "objects", group::OBJECT, object::OBJECTS),
    entry("upscale", None, "source", 0, upscale::SOURCE),
    entry("upscale", None, "source_sampler", 0, upscale::SAMPLER),
];
