//! The shaders, composed as the engine composes them (naga_oil), and the Rust
//! side checked against them:
//!
//! * every module composes and validates, and a broken file is reported with
//!   its path and line;
//! * every file in `shaders/` is a library file or an entry, says its import
//!   path, and is imported by something;
//! * every `@group/@binding` matches the Rust binding table;
//! * every `Gpu*` twin has the WGSL struct's fields, in order, at the same
//!   offsets, of the same types, and the same size;
//! * the vertex layout is `GpuVertex`'s and matches `VertexIn`'s locations;
//! * the compute workgroup size and the pipeline constants are what the
//!   Rust side dispatches and sets.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::collections::BTreeSet;
use std::mem::{offset_of, size_of};

use engine::render::bindings::TABLE;
use engine::render::gpu_types::*;
use engine::render::shaders::{self, LIBRARY, MODULES, ShaderEntry, composed_name};
use glam::{Mat4, Vec3, Vec4};

fn composed(entry: &ShaderEntry) -> naga::Module {
    entry.compose().unwrap_or_else(|e| panic!("{e}"))
}

fn module(name: &str) -> naga::Module {
    composed(MODULES.iter().find(|m| m.name == name).expect("module exists"))
}

/// naga_oil's names of library items end in a decoration of their module's path.
fn undecorated(name: &str) -> &str {
    name.split("X_naga_oil_mod_X").next().unwrap_or(name)
}

#[test]
fn every_module_composes_and_validates() {
    for entry in MODULES {
        let module = composed(entry);
        assert!(!module.entry_points.is_empty(), "{} has no entry point", entry.name);
    }
}

#[test]
fn a_broken_shader_is_reported_with_its_file_and_line() {
    let source = "#import engine::brdf::cook_torrance\n\n@compute @workgroup_size(1)\nfn main() {\n    let x: f32 = cook_torrance(1u);\n}\n";
    let e = shaders::compose("probe", "shaders/probe.wgsl", source).expect_err("a wrong argument type");
    assert!(e.report.contains("shaders/probe.wgsl:5"), "{}", e.report);
    let source = "#import engine::nowhere::thing\n\n@compute @workgroup_size(1)\nfn main() {\n    thing();\n}\n";
    let e = shaders::compose("probe", "shaders/probe.wgsl", source).expect_err("no such module");
    assert!(e.report.contains("engine::nowhere"), "{}", e.report);
}

/// `#import` paths named in `source`.
fn imports(source: &str) -> BTreeSet<String> {
    source
        .lines()
        .filter_map(|l| l.trim().strip_prefix("#import "))
        .map(|rest| rest.split("::{").next().unwrap_or(rest).trim().to_owned())
        .map(|path| {
            // `engine::noise::ripple_noise` imports from `engine::noise`.
            match LIBRARY
                .iter()
                .find(|(p, _)| path == *p || path.starts_with(&format!("{p}::")))
            {
                Some((p, _)) => (*p).to_owned(),
                None => path,
            }
        })
        .collect()
}

#[test]
fn every_shader_file_is_in_the_library_or_an_entry_and_is_imported() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shaders");
    let mut imported = BTreeSet::new();
    for entry in MODULES {
        imported.extend(imports(entry.file.source));
    }
    for (_, file) in LIBRARY {
        imported.extend(imports(file.source));
    }
    for entry in std::fs::read_dir(&dir).expect("shaders/ exists") {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if !name.ends_with(".wgsl") {
            continue;
        }
        let path = format!("shaders/{name}");
        if MODULES.iter().any(|m| m.file.path == path) {
            continue;
        }
        let (import_path, file) = LIBRARY
            .iter()
            .find(|(_, f)| f.path == path)
            .unwrap_or_else(|| panic!("{path} is neither an entry nor in the library"));
        assert!(
            file.source.contains(&format!("#define_import_path {import_path}")),
            "{path} must declare `#define_import_path {import_path}`"
        );
        assert!(
            imported.contains(*import_path),
            "{path} ({import_path}) is imported by nothing"
        );
    }
}

#[test]
fn bindings_in_the_shaders_match_the_rust_table() {
    for entry in MODULES {
        let module = composed(entry);
        let mut seen = 0;
        for (_, var) in module.global_variables.iter() {
            let (Some(name), Some(binding)) = (&var.name, &var.binding) else {
                continue;
            };
            let row = TABLE
                .iter()
                .find(|b| b.module == entry.name && composed_name(b.declared_in, b.name) == *name)
                .unwrap_or_else(|| panic!("{}: `{}` is not in the binding table", entry.name, undecorated(name)));
            assert_eq!(
                (binding.group, binding.binding),
                (row.group, row.binding),
                "{}: `{}` is @group({}) @binding({}) in WGSL but ({}, {}) in Rust",
                entry.name,
                row.name,
                binding.group,
                binding.binding,
                row.group,
                row.binding
            );
            seen += 1;
        }
        let expected = TABLE.iter().filter(|b| b.module == entry.name).count();
        assert_eq!(
            seen, expected,
            "{}: the table lists {expected} bindings, the shader has {seen}",
            entry.name
        );
    }
}

/// The WGSL spelling of a Rust type, for comparing fields.
trait Wgsl {
    fn wgsl() -> String;
}

impl Wgsl for f32 {
    fn wgsl() -> String {
        "f32".into()
    }
}
impl Wgsl for u32 {
    fn wgsl() -> String {
        "u32".into()
    }
}
impl Wgsl for i32 {
    fn wgsl() -> String {
        "i32".into()
    }
}
impl Wgsl for Vec4 {
    fn wgsl() -> String {
        "vec4<f32>".into()
    }
}
impl Wgsl for Vec3 {
    fn wgsl() -> String {
        "vec3<f32>".into()
    }
}

impl Wgsl for Mat4 {
    fn wgsl() -> String {
        "mat4x4<f32>".into()
    }
}
impl Wgsl for GpuLight {
    fn wgsl() -> String {
        "Light".into()
    }
}
impl<T: Wgsl, const N: usize> Wgsl for [T; N] {
    fn wgsl() -> String {
        format!("array<{}, {N}>", T::wgsl())
    }
}

fn wgsl_of<S, T: Wgsl>(_field: fn(&S) -> &T) -> String {
    T::wgsl()
}

/// (name, offset, WGSL type) of each listed field of a Rust struct.
macro_rules! rust_fields {
    ($ty:ty { $($field:ident),* $(,)? }) => {
        vec![$((
            stringify!($field).to_owned(),
            offset_of!($ty, $field) as u32,
            wgsl_of(|s: &$ty| &s.$field),
        )),*]
    };
}

fn type_name(module: &naga::Module, ty: naga::Handle<naga::Type>) -> String {
    let t = &module.types[ty];
    let scalar = |s: naga::Scalar| match (s.kind, s.width) {
        (naga::ScalarKind::Float, 4) => "f32".to_owned(),
        (naga::ScalarKind::Uint, 4) => "u32".to_owned(),
        (naga::ScalarKind::Sint, 4) => "i32".to_owned(),
        other => format!("{other:?}"),
    };
    match &t.inner {
        naga::TypeInner::Scalar(s) => scalar(*s),
        naga::TypeInner::Vector { size, scalar: s } => format!("vec{}<{}>", *size as u8, scalar(*s)),
        naga::TypeInner::Matrix {
            columns,
            rows,
            scalar: s,
        } => {
            format!("mat{}x{}<{}>", *columns as u8, *rows as u8, scalar(*s))
        }
        naga::TypeInner::Array {
            base,
            size: naga::ArraySize::Constant(n),
            ..
        } => format!("array<{}, {n}>", type_name(module, *base)),
        naga::TypeInner::Struct { .. } => undecorated(t.name.as_deref().unwrap_or("?")).to_owned(),
        other => format!("{other:?}"),
    }
}

/// (name, offset, WGSL type) of each member of WGSL struct `name`, and its size.
fn wgsl_fields(module: &naga::Module, name: &str) -> (Vec<(String, u32, String)>, u32) {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref().map(undecorated) == Some(name))
        .unwrap_or_else(|| panic!("struct {name} not found"));
    let naga::TypeInner::Struct { members, .. } = &ty.inner else {
        panic!("{name} is not a struct");
    };
    let fields = members
        .iter()
        .map(|m| (m.name.clone().unwrap_or_default(), m.offset, type_name(module, m.ty)))
        .collect();
    (fields, layouter[handle].size)
}

#[test]
fn gpu_twins_match_the_wgsl_structs_field_by_field() {
    let lit = module("lit");
    let shadow = module("shadow");
    let cull = module("cull");
    let disks = module("disks");
    let splats = module("splats");
    let twins = [
        (
            &splats,
            "SplatJob",
            size_of::<GpuSplatJob>(),
            rust_fields!(GpuSplatJob {
                first,
                count,
                ripple,
                base
            }),
        ),
        (
            &splats,
            "SplatView",
            size_of::<GpuSplatView>(),
            rust_fields!(GpuSplatView {
                corner,
                step_x,
                step_y,
                width,
                height,
                spheres,
                pool
            }),
        ),
        (
            &disks,
            "DiskJob",
            size_of::<GpuDiskJob>(),
            rust_fields!(GpuDiskJob {
                clip_from_world,
                first,
                count,
                layer,
                size,
                constant_bias,
                slope_bias,
                bias_only_deeper
            }),
        ),
        (
            &disks,
            "MergeView",
            size_of::<GpuMergeView>(),
            rust_fields!(GpuMergeView {
                layer,
                size,
                pad_a,
                pad_b
            }),
        ),
        (
            &lit,
            "Object",
            size_of::<GpuObject>(),
            rust_fields!(GpuObject {
                row_x,
                row_y,
                row_z,
                base_color,
                roughness_metallic
            }),
        ),
        (
            &lit,
            "View",
            size_of::<GpuView>(),
            rust_fields!(GpuView {
                clip_from_world,
                eye,
                ripple_amplitude,
                ripple_frequency,
                ripple_phase,
                noise_scale,
                light_count,
                shadow_factor,
                pad_a,
                pad_b
            }),
        ),
        (
            &lit,
            "Light",
            size_of::<GpuLight>(),
            rust_fields!(GpuLight {
                clip_from_world,
                map_from_world,
                position,
                radiance,
                ambient,
                shadow_layer,
                pad_a,
                pad_b,
                pad_c
            }),
        ),
        (
            &lit,
            "Lights",
            size_of::<GpuLights>(),
            rust_fields!(GpuLights { items }),
        ),
        (
            &shadow,
            "ShadowView",
            size_of::<GpuShadowView>(),
            rust_fields!(GpuShadowView { clip_from_world }),
        ),
        (
            &cull,
            "CullView",
            size_of::<GpuCullView>(),
            rust_fields!(GpuCullView {
                clip_from_world,
                eye,
                right,
                up,
                forward,
                tan_to_ndc,
                across_x,
                across_y,
                key_per_unit,
                depth_a,
                depth_b,
                bias_constant,
                bias_slope,
                bias_texels,
                columns,
                rows,
                first_tile,
                count,
                first0,
                count0,
                first1,
                count1,
                first_block
            }),
        ),
    ];
    for (module, name, rust_size, rust) in twins {
        let (wgsl, wgsl_size) = wgsl_fields(module, name);
        assert_eq!(
            rust, wgsl,
            "struct {name}: Rust fields (name, offset, type) differ from WGSL's"
        );
        assert_eq!(rust_size as u32, wgsl_size, "struct {name}: Rust and WGSL sizes differ");
    }
    assert_eq!(
        size_of::<GpuShadowViewSlot>() as u64,
        UNIFORM_STRIDE,
        "one shadow view per dynamic-offset slot"
    );
}

#[test]
fn the_rust_side_of_a_twin_sees_a_swap() {
    // The comparison itself: two f32 fields in the other order differ.
    #[repr(C)]
    struct Swapped {
        metallic: f32,
        roughness: f32,
    }
    let swapped = rust_fields!(Swapped { metallic, roughness });
    let (wgsl, _) = wgsl_fields(&module("lit"), "Object");
    assert_ne!(swapped[..], wgsl[3..5], "a swap must not look like the WGSL struct");
}

#[test]
fn the_vertex_layout_is_the_vertex_struct_and_vertex_in() {
    assert_eq!(VERTEX_STRIDE, size_of::<GpuVertex>() as u64);
    assert_eq!(INSTANCE_STRIDE, size_of::<GpuInstance>() as u64);
    let offsets: Vec<u64> = VERTEX_ATTRIBUTES.iter().map(|a| a.offset).collect();
    assert_eq!(
        offsets,
        [
            offset_of!(GpuVertex, position) as u64,
            offset_of!(GpuVertex, normal) as u64
        ]
    );
    let format = |f: wgpu::VertexFormat| match f {
        wgpu::VertexFormat::Float32x3 => "vec3<f32>",
        wgpu::VertexFormat::Uint32 => "u32",
        _ => "other",
    };
    let rust: Vec<(u32, &str)> = VERTEX_ATTRIBUTES
        .iter()
        .chain(&INSTANCE_ATTRIBUTES)
        .map(|a| (a.shader_location, format(a.format)))
        .collect();
    for name in ["shadow", "lit"] {
        let m = module(name);
        let (fields, _) = wgsl_fields(&m, "VertexIn");
        let ty = m
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref().map(undecorated) == Some("VertexIn"))
            .unwrap()
            .1;
        let naga::TypeInner::Struct { members, .. } = &ty.inner else {
            unreachable!()
        };
        let wgsl: Vec<(u32, &str)> = members
            .iter()
            .zip(&fields)
            .map(|(member, (_, _, t))| match member.binding {
                Some(naga::Binding::Location { location, .. }) => (location, t.as_str()),
                _ => panic!("{name}: VertexIn.{:?} has no location", member.name),
            })
            .collect();
        assert_eq!(
            rust, wgsl,
            "{name}: vertex attributes (location, type) differ from VertexIn"
        );
    }
}

#[test]
fn compute_workgroup_size_matches_the_dispatch() {
    let m = module("compute");
    let ep = m
        .entry_points
        .iter()
        .find(|e| e.name == "double_index")
        .expect("entry point");
    assert_eq!(ep.workgroup_size, [engine::render::compute::WORKGROUP_SIZE, 1, 1]);
}

/// The `const NAME: TYPE = VALUE;` lines of a shader file's source (naga
/// folds constants into their uses, so they are read from the text).
fn declared_consts(source: &str) -> Vec<String> {
    source
        .lines()
        .filter(|l| l.starts_with("const "))
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_occlusion_tests_constants_are_the_rust_ones() {
    use engine::render::{gpu_occlusion, occlusion};
    let cull = MODULES.iter().find(|m| m.name == "cull").expect("the cull module");
    let consts = declared_consts(cull.file.source);
    for wanted in [
        format!("const LIT_DISK: f32 = {:?};", occlusion::LIT_DISK),
        format!("const SHADOW_DISK: f32 = {:?};", occlusion::SHADOW_DISK),
        format!("const WIDE: f32 = {:?};", occlusion::CROSS_WIDE),
        format!("const NARROW: f32 = {:?};", occlusion::CROSS_NARROW),
        format!("const WORKGROUP_SIZE: u32 = {}u;", gpu_occlusion::WORKGROUP_SIZE),
        format!("const PACK_BLOCK: u32 = {}u;", engine::render::batches::PACK_BLOCK),
    ] {
        assert!(consts.contains(&wanted), "cull.wgsl lacks `{wanted}`: has {consts:?}");
    }
    let m = module("cull");
    for name in ["cover", "test"] {
        let ep = m.entry_points.iter().find(|e| e.name == name).expect("entry point");
        assert_eq!(ep.workgroup_size, [gpu_occlusion::WORKGROUP_SIZE, 1, 1], "{name}");
    }
    // The compaction's workgroup is a block (its scan is over `sums`, one per thread).
    for name in ["tally", "offsets", "pack"] {
        let ep = m.entry_points.iter().find(|e| e.name == name).expect("entry point");
        assert_eq!(ep.workgroup_size, [engine::render::batches::PACK_BLOCK, 1, 1], "{name}");
    }
    let (_, object) = LIBRARY
        .iter()
        .find(|(path, _)| *path == "engine::object")
        .expect("engine::object in the library");
    let hidden = format!("const HIDDEN: u32 = 0x{HIDDEN_INSTANCE:08x}u;");
    assert!(
        declared_consts(object.source).contains(&hidden),
        "object.wgsl's HIDDEN against HIDDEN_INSTANCE: want `{hidden}`"
    );
}

#[test]
fn the_shadow_disks_workgroup_is_the_rust_one() {
    use engine::render::shadow_disks::WORKGROUP_SIZE;
    let disks = MODULES.iter().find(|m| m.name == "disks").expect("the disks module");
    let wanted = format!("const WORKGROUP_SIZE: u32 = {WORKGROUP_SIZE}u;");
    assert!(
        declared_consts(disks.file.source).contains(&wanted),
        "disks.wgsl lacks `{wanted}`"
    );
    let m = module("disks");
    let ep = m.entry_points.iter().find(|e| e.name == "disks").expect("entry point");
    assert_eq!(ep.workgroup_size, [WORKGROUP_SIZE, 1, 1]);
}

#[test]
fn the_splats_workgroups_are_the_rust_ones() {
    use engine::render::lit_splats::{SHADE_TILE, TILE, WALK_GROUPS_X, WORKGROUP_SIZE};
    let splats = MODULES.iter().find(|m| m.name == "splats").expect("the splats module");
    for wanted in [
        format!("const WORKGROUP_SIZE: u32 = {WORKGROUP_SIZE}u;"),
        format!("const SHADE_TILE: u32 = {SHADE_TILE}u;"),
        format!("const WALK_GROUPS_X: u32 = {WALK_GROUPS_X}u;"),
        format!("const TILE: u32 = {TILE}u;"),
    ] {
        assert!(
            declared_consts(splats.file.source).contains(&wanted),
            "splats.wgsl lacks `{wanted}`"
        );
    }
    let m = module("splats");
    for (entry, size) in [
        ("splat_plan", [WORKGROUP_SIZE, 1, 1]),
        ("splat_args", [1, 1, 1]),
        ("splat_count", [WORKGROUP_SIZE, 1, 1]),
        ("splat_walk", [WORKGROUP_SIZE, 1, 1]),
        ("splat_shade", [SHADE_TILE, SHADE_TILE, 1]),
    ] {
        let ep = m.entry_points.iter().find(|e| e.name == entry).expect("entry point");
        assert_eq!(ep.workgroup_size, size, "{entry}");
    }
    // The pipelines set these by name.
    let names: Vec<_> = m.overrides.iter().filter_map(|(_, o)| o.name.clone()).collect();
    for wanted in ["NOISE_KIND", "SHADOW_FILTER", "SAMPLES", "IDS_PASS"] {
        assert!(
            names.iter().any(|n| n == wanted),
            "override {wanted} missing; have {names:?}"
        );
    }
}

#[test]
fn pipeline_constants_and_limits_are_the_rust_ones() {
    let m = module("lit");
    // Pipelines set these by name: they must keep their plain names after composition.
    let names: Vec<_> = m.overrides.iter().filter_map(|(_, o)| o.name.clone()).collect();
    for wanted in ["RIPPLE", "NOISE_KIND", "SHADOW_FILTER"] {
        assert!(
            names.iter().any(|n| n == wanted),
            "override {wanted} missing; have {names:?}"
        );
    }
    assert!(m.entry_points.iter().any(|e| e.name == "vs_lit") && m.entry_points.iter().any(|e| e.name == "fs_lit"));
    let (lights, _) = wgsl_fields(&m, "Lights");
    let items = &lights.last().expect("Lights has fields").2;
    assert_eq!(
        *items,
        format!("array<Light, {MAX_LIGHTS}>"),
        "the WGSL lights array holds MAX_LIGHTS = {MAX_LIGHTS} lights"
    );
}

#[test]
fn the_exact_spheres_polygon_has_the_rust_sides() {
    // The draw's vertex count comes from exact::SIDES, the corners from the
    // WGSL constant: a mismatch would draw a polygon with missing or
    // repeated triangles. (naga folds the constant into its uses, so it is
    // read from the source.)
    let (_, sphere) = LIBRARY
        .iter()
        .find(|(path, _)| *path == "engine::sphere")
        .expect("engine::sphere in the library");
    use engine::render::exact;
    let declared: Vec<&str> = sphere
        .source
        .lines()
        .filter(|l| {
            ["const SIDES", "#if", "#else", "#endif"]
                .iter()
                .any(|p| l.starts_with(p))
        })
        .collect();
    let sample_mask = format!("const SIDES: u32 = {}u;", exact::SIDES);
    let alpha = format!("const SIDES: u32 = {}u;", exact::SIDES_ALPHA_TO_COVERAGE);
    assert_eq!(
        declared,
        ["#ifdef SAMPLE_MASK", &sample_mask, "#else", &alpha, "#endif"],
        "shaders/sphere.wgsl's SIDES against engine::render::exact's"
    );
    let all = shaders::ShaderFeatures::ALL;
    assert_eq!(exact::sides(all), exact::SIDES);
    let gl = shaders::ShaderFeatures {
        sample_mask: false,
        ..all
    };
    assert_eq!(exact::sides(gl), exact::SIDES_ALPHA_TO_COVERAGE);
    assert_eq!(exact::vertices(6), 12);
}

#[test]
fn every_module_composes_and_validates_with_every_optional_feature() {
    for entry in MODULES {
        let module = entry
            .compose_for(shaders::ShaderFeatures::ALL)
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(!module.entry_points.is_empty(), "{} has no entry point", entry.name);
    }
    // The exact spheres' fragment shaders declare their depth conservative
    // only where the device can honour it.
    let early = |features| {
        let lit = MODULES.iter().find(|m| m.name == "lit").unwrap();
        let module = lit.compose_for(features).unwrap();
        let ep = module.entry_points.iter().find(|e| e.name == "fs_lit_sphere").unwrap();
        ep.early_depth_test
    };
    assert_eq!(
        early(shaders::ShaderFeatures::ALL),
        Some(naga::EarlyDepthTest::Allow {
            conservative: naga::ConservativeDepth::GreaterEqual
        })
    );
    assert_eq!(early(shaders::ShaderFeatures::default()), None);
}
