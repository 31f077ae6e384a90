//! The engine's dependency direction, enforced on its sources:
//!
//! `fork_join` ← `app`, `error` ← `core` ← `render` ← `headless` ← `lab`,
//! and the ground truth (`lab/reference/`) sees `core` only.
//!
//! * nothing under `core/` names `render`, `headless` or `lab`, nor any
//!   `wgpu` type: a test can tick the core with no device;
//! * the ground truth names neither `render` nor `headless` nor the rest of
//!   the lab, nor `wgpu`: it is an independent implementation;
//! * `render/` and `headless.rs` never name the lab;
//! * the modules of `render/` import each other without a cycle, and none
//!   imports what `render/mod.rs` itself defines (the plugin root sits on top);
//! * only the upload module writes to GPU buffers, so every byte uploaded is
//!   counted in one place.
//!
//! Paths are read from the source text with comments and `#[cfg(test)]`
//! modules removed, so a doc link or a unit test does not count as a
//! dependency. A failure names the file and the path at fault.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn engine_src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../engine/src")
}

/// Every `.rs` file under `dir`, as (path relative to `engine/src`, code).
fn sources(dir: &Path) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let rel = path
                    .strip_prefix(engine_src())
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                out.push((rel, code_of(&std::fs::read_to_string(&path).unwrap())));
            }
        }
    }
    out.sort();
    out
}

/// The text without comments and without the `#[cfg(test)]` module at the end.
fn code_of(text: &str) -> String {
    let text = match text.find("#[cfg(test)]") {
        Some(i) => &text[..i],
        None => text,
    };
    let mut out = String::with_capacity(text.len());
    let mut in_block = false;
    for line in text.lines() {
        let mut line = line;
        if in_block {
            match line.find("*/") {
                Some(i) => {
                    line = &line[i + 2..];
                    in_block = false;
                }
                None => continue,
            }
        }
        if let Some(i) = line.find("/*") {
            in_block = !line[i..].contains("*/");
            line = &line[..i];
        }
        // A `//` inside a string literal is rare here and would only hide code, never invent a path.
        let code = line.find("//").map_or(line, |i| &line[..i]);
        out.push_str(code);
        out.push('\n');
    }
    out
}

/// The identifiers that follow `prefix` (`crate::`, `super::`): `prefix a::b`
/// gives `a`, `prefix {a, b::c}` gives `a` and `b`.
fn heads_after(code: &str, prefix: &str) -> BTreeSet<String> {
    let mut heads = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().next_back();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut item = String::new();
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        heads.extend(ident_at(&item));
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                if depth == 0 {
                    item.push(c);
                }
            }
            heads.extend(ident_at(&item));
        } else {
            heads.extend(ident_at(rest));
        }
    }
    heads
}

fn ident_at(s: &str) -> Option<String> {
    let s = s.trim_start();
    let ident: String = s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
    (!ident.is_empty()).then_some(ident)
}

/// Which crate modules a file may name, by where it lives.
fn allowed_roots(file: &str) -> Option<&'static [&'static str]> {
    if file.starts_with("lab/reference/") {
        Some(&["core", "error"])
    } else if file.starts_with("core/") {
        Some(&["core", "error", "app", "fork_join"])
    } else if file.starts_with("render/") || file == "headless.rs" {
        Some(&["core", "error", "app", "fork_join", "render", "headless"])
    } else if file.starts_with("budget/") {
        Some(&["core", "error", "app", "fork_join", "render", "budget"])
    } else if file == "app.rs" || file == "error.rs" || file == "schedule_order.rs" {
        Some(&["app", "error", "fork_join"])
    } else if file == "fork_join.rs" {
        Some(&["fork_join"])
    } else {
        None
    }
}

#[test]
fn every_layer_names_only_the_layers_below_it() {
    let mut faults = Vec::new();
    for (file, code) in sources(&engine_src()) {
        let Some(allowed) = allowed_roots(&file) else {
            continue;
        };
        for root in heads_after(&code, "crate::") {
            // `crate::for_each_item!` and friends are macros exported at the root.
            let is_macro = code.contains(&format!("crate::{root}!"));
            if !allowed.contains(&root.as_str()) && !is_macro {
                faults.push(format!("{file} names crate::{root} (it may name {allowed:?})"));
            }
        }
        if code.contains("super::super") {
            faults.push(format!("{file} reaches two levels up with super::super"));
        }
        let gpu_free = file.starts_with("core/") || file.starts_with("lab/reference/");
        if gpu_free && code.contains("wgpu") {
            faults.push(format!("{file} names wgpu, but it must stay GPU-free"));
        }
        if file == "headless.rs" || file.starts_with("render/") {
            assert!(!code.contains("lab::"), "{file} names the lab");
        }
    }
    assert!(faults.is_empty(), "dependency direction broken:\n{}", faults.join("\n"));
}

#[test]
fn the_rules_see_a_back_edge_when_there_is_one() {
    // The checker itself: a core file that names the renderer is caught, in
    // every spelling a `use` can take, and a comment is not.
    let code = code_of(
        "use crate::core::math;\nuse crate::{error::SceneError, render::gpu_types::MAX_LIGHTS};\n// crate::lab\n",
    );
    let heads = heads_after(&code, "crate::");
    assert_eq!(heads.into_iter().collect::<Vec<_>>(), ["core", "error", "render"]);
    let code = code_of(
        "fn f() { let n = crate::render::gpu_types::MAX_LIGHTS; }\n#[cfg(test)]\nmod tests { use crate::lab::x; }",
    );
    assert_eq!(
        heads_after(&code, "crate::").into_iter().collect::<Vec<_>>(),
        ["render"]
    );
}

/// The modules of `render/` and which of them each one names.
fn render_graph() -> BTreeMap<String, BTreeSet<String>> {
    let files = sources(&engine_src().join("render"));
    let names: BTreeSet<String> = files
        .iter()
        .map(|(f, _)| f.trim_start_matches("render/").trim_end_matches(".rs").to_owned())
        .collect();
    let mut graph = BTreeMap::new();
    for (file, code) in &files {
        let me = file.trim_start_matches("render/").trim_end_matches(".rs").to_owned();
        let mut edges = BTreeSet::new();
        let mut named = heads_after(code, "crate::render::");
        if me == "mod" {
            // The root names its children directly: `lit::LitPlugin`.
            for n in &names {
                if code.contains(&format!("{n}::")) {
                    named.insert(n.clone());
                }
            }
        } else {
            named.extend(heads_after(code, "super::"));
        }
        for n in named {
            if names.contains(&n) {
                if n != me {
                    edges.insert(n);
                }
            } else if me != "mod" && n != "*" {
                // `super::RenderSet`: an item of render/mod.rs itself.
                edges.insert("mod".to_owned());
            }
        }
        graph.insert(me, edges);
    }
    graph
}

/// A cycle of `graph`, if it has one, as the path around it.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(node.to_owned(), 1);
        path.push(node.to_owned());
        for next in graph.get(node).into_iter().flatten() {
            match state.get(next.as_str()).copied().unwrap_or(0) {
                1 => {
                    let start = path.iter().position(|p| p == next).unwrap_or(0);
                    let mut cycle = path[start..].to_vec();
                    cycle.push(next.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(next, graph, state, path) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(node.to_owned(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for node in graph.keys() {
        if state.get(node.as_str()).copied().unwrap_or(0) == 0
            && let Some(c) = visit(node, graph, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn render_modules_import_each_other_without_a_cycle() {
    let graph = render_graph();
    assert!(graph.len() > 10, "render/ was read: {graph:?}");
    if let Some(cycle) = find_cycle(&graph) {
        panic!("render/ has an import cycle: {}", cycle.join(" → "));
    }
}

#[test]
fn the_cycle_finder_finds_a_planted_cycle() {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let edge = |g: &mut BTreeMap<String, BTreeSet<String>>, a: &str, b: &str| {
        g.entry(a.into()).or_default().insert(b.into());
    };
    edge(&mut graph, "mod", "lit");
    edge(&mut graph, "lit", "data");
    edge(&mut graph, "capture", "data");
    assert_eq!(find_cycle(&graph), None);
    edge(&mut graph, "data", "capture");
    let cycle = find_cycle(&graph).expect("capture → data → capture");
    assert_eq!(cycle.first(), cycle.last(), "{cycle:?}");
    assert!(
        cycle.contains(&"data".to_owned()) && cycle.contains(&"capture".to_owned()),
        "{cycle:?}"
    );
}

#[test]
fn only_the_upload_module_writes_gpu_buffers() {
    for (file, code) in sources(&engine_src()) {
        if file == "render/upload.rs" {
            continue;
        }
        assert!(
            !code.contains("write_buffer(") && !code.contains("create_buffer_init("),
            "{file} writes a GPU buffer itself; go through render::upload so the bytes are counted"
        );
    }
}
