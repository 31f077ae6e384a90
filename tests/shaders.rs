//! Every WGSL module validates with naga, every file in `shaders/` belongs to
//! a module, and the Rust side agrees with the shaders: the binding table,
//! the size of each `Gpu*` twin, the compute workgroup size and the names of
//! the override constants the pipelines set.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use engine::render::bindings::TABLE;
use engine::render::gpu_types::*;
use engine::render::shaders::{ALL_FILES, MODULES, ShaderModuleDesc};

fn parse(desc: &ShaderModuleDesc) -> (naga::Module, naga::valid::ModuleInfo) {
    let source = desc.source();
    let module = naga::front::wgsl::parse_str(&source)
        .unwrap_or_else(|e| panic!("module {} does not parse:\n{}", desc.name, e.emit_to_string(&source)));
    let info = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .unwrap_or_else(|e| panic!("module {} does not validate:\n{}", desc.name, e.emit_to_string(&source)));
    (module, info)
}

fn module(name: &str) -> naga::Module {
    let desc = MODULES.iter().find(|m| m.name == name).expect("module exists");
    parse(desc).0
}

#[test]
fn every_module_validates() {
    for desc in MODULES {
        parse(desc);
    }
}

#[test]
fn every_shader_file_is_embedded_and_used() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shaders");
    for entry in std::fs::read_dir(&dir).expect("shaders/ exists") {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if !name.ends_with(".wgsl") {
            continue;
        }
        let file = ALL_FILES
            .iter()
            .find(|f| f.name == name)
            .unwrap_or_else(|| panic!("shaders/{name} is not embedded"));
        let on_disk = std::fs::read_to_string(dir.join(&name)).unwrap();
        assert_eq!(
            file.source, on_disk,
            "shaders/{name} changed since the engine was built"
        );
        assert!(
            MODULES.iter().any(|m| m.files.iter().any(|f| f.name == name)),
            "shaders/{name} belongs to no module"
        );
    }
}

#[test]
fn bindings_in_the_shaders_match_the_rust_table() {
    for desc in MODULES {
        let module = parse(desc).0;
        let mut seen = 0;
        for (_, var) in module.global_variables.iter() {
            let (Some(name), Some(binding)) = (&var.name, &var.binding) else {
                continue;
            };
            let entry = TABLE
                .iter()
                .find(|(m, n, _, _)| *m == desc.name && n == name)
                .unwrap_or_else(|| panic!("{}: `{name}` is not in the binding table", desc.name));
            assert_eq!(
                (binding.group, binding.binding),
                (entry.2, entry.3),
                "{}: `{name}` is @group({}) @binding({}) in WGSL but ({}, {}) in Rust",
                desc.name,
                binding.group,
                binding.binding,
                entry.2,
                entry.3
            );
            seen += 1;
        }
        let expected = TABLE.iter().filter(|(m, ..)| *m == desc.name).count();
        assert_eq!(
            seen, expected,
            "{}: the table lists {expected} bindings, the shader has {seen}",
            desc.name
        );
    }
}

fn wgsl_struct_size(module: &naga::Module, name: &str) -> u32 {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, _) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("struct {name} not found"));
    layouter[handle].size
}

#[test]
fn gpu_twins_have_the_wgsl_sizes() {
    let lit = module("lit");
    let shadow = module("shadow");
    for (module, name, rust) in [
        (&lit, "Object", std::mem::size_of::<GpuObject>()),
        (&lit, "View", std::mem::size_of::<GpuView>()),
        (&lit, "Light", std::mem::size_of::<GpuLight>()),
        (&lit, "Lights", std::mem::size_of::<GpuLights>()),
        (&shadow, "ShadowView", std::mem::size_of::<GpuShadowView>()),
    ] {
        assert_eq!(
            wgsl_struct_size(module, name) as usize,
            rust,
            "struct {name}: WGSL and Rust sizes differ"
        );
    }
    assert_eq!(
        std::mem::size_of::<GpuLights>(),
        MAX_LIGHTS * std::mem::size_of::<GpuLight>(),
        "the lights buffer holds MAX_LIGHTS lights"
    );
    assert_eq!(
        std::mem::size_of::<GpuObject>() % 16,
        0,
        "storage array stride of Object"
    );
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
    assert_eq!(
        engine::render::compute::SEED_LEN / engine::render::compute::WORKGROUP_SIZE,
        16,
        "the seed dispatches 16 groups"
    );
}

#[test]
fn pipeline_overrides_exist_in_the_lit_shader() {
    let m = module("lit");
    let names: Vec<_> = m.overrides.iter().filter_map(|(_, o)| o.name.clone()).collect();
    for wanted in ["RIPPLE", "NOISE_KIND"] {
        assert!(
            names.iter().any(|n| n == wanted),
            "override {wanted} missing; have {names:?}"
        );
    }
    assert!(m.entry_points.iter().any(|e| e.name == "vs_lit") && m.entry_points.iter().any(|e| e.name == "fs_lit"));
    let max_lights = m
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some("MAX_LIGHTS"))
        .expect("MAX_LIGHTS");
    let value = &m.global_expressions[max_lights.1.init];
    assert!(
        matches!(value, naga::Expression::Literal(naga::Literal::U32(n)) if *n as usize == MAX_LIGHTS),
        "MAX_LIGHTS in WGSL is {value:?}, Rust says {MAX_LIGHTS}"
    );
}
