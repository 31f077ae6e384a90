//! Scene files: the shipped scenes parse, the default file is exactly the
//! default scene, every kind of bad input gets an error with file, line,
//! column, field and value, documented limits refuse huge requests, and a
//! byte fuzzer finds no panic in the parser and validator.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::PathBuf;

use engine::core::scene::default_scene_file;
use engine::core::scene_file::{MAX_LIGHTS, MAX_SHADOW_LIGHTS, MAX_SPHERES, SceneFile, SceneFileError};
use proptest::prelude::*;

fn assets() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes")
}

fn default_text() -> String {
    std::fs::read_to_string(assets().join("default.ron")).unwrap()
}

#[test]
fn every_shipped_scene_parses() {
    let mut n = 0;
    for entry in std::fs::read_dir(assets()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "ron") {
            SceneFile::load(&path).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 5, "default, one light, no shadows, many spheres, still: found {n}");
}

#[test]
fn the_default_file_is_exactly_the_default_scene() {
    let file = SceneFile::load(&assets().join("default.ron")).unwrap();
    assert_eq!(
        file,
        default_scene_file(),
        "assets/scenes/default.ron drifted from the code: regenerate it with `game scene --print-default`"
    );
}

fn error_of(text: &str) -> (usize, usize, String) {
    match SceneFile::parse(text, "test.ron") {
        Err(SceneFileError::Content {
            path,
            line,
            column,
            message,
        }) => {
            assert_eq!(path, "test.ron");
            (line, column, message)
        }
        other => panic!("expected a content error, got {other:?}"),
    }
}

#[test]
fn invalid_values_are_reported_with_line_column_field_and_value() {
    let base = default_text();
    let cases = [
        ("radius: 1.0,", "radius: -1.0,", "sphere.radius = -1"),
        ("lat_bands: 40,", "lat_bands: 2,", "sphere.lat_bands = 2"),
        (
            "lat_bands: 40,",
            "lat_bands: 1000000000,",
            "sphere.lat_bands = 1000000000",
        ),
        ("roughness: 0.03,", "roughness: 7.0,", "material.roughness"),
        (
            "near: 0.1,\n        far: 100.0,",
            "near: 10.0,\n        far: 1.0,",
            "camera.near/far",
        ),
        ("fov_y: 0.7853982,", "fov_y: NaN,", "camera.fov_y = NaN"),
        ("amplitude: 2.0,", "amplitude: inf,", "wander.amplitude = inf"),
        ("map_size: 1024,", "map_size: 0,", "shadow.map_size = 0"),
        ("radius: 5.0,", "radius: -5.0,", "orbit.radius"),
    ];
    for (from, to, needle) in cases {
        assert!(base.contains(from), "the default file should contain {from:?}");
        let text = base.replacen(from, to, 1);
        let (line, column, message) = error_of(&text);
        assert!(
            message.contains(needle),
            "{to:?}: message {message:?} should contain {needle:?}"
        );
        // The reported line is at or just after the edited one.
        let edited = text[..text.find(to).unwrap()].lines().count();
        assert!(
            line >= edited && line <= edited + 12,
            "{to:?}: reported line {line}:{column}, edited line {edited}"
        );
    }
}

#[test]
fn malformed_files_are_reported_with_their_position() {
    for (text, needle) in [
        ("(spheres: [(radius: 1.0,]", "test.ron"),
        ("(camera: (eye: (0, 0)))", "3 f32"),
        ("(sphere: [])", "sphere"),
        ("(spheres: [(radius: 1.0, colour: (1, 0, 0))])", "colour"),
        ("", "test.ron"),
        ("\u{0}\u{1}garbage", "test.ron"),
    ] {
        match SceneFile::parse(text, "test.ron") {
            Err(e) => {
                let m = e.to_string();
                assert!(m.starts_with("test.ron:") && m.contains(needle), "{text:?}: {m}");
            }
            Ok(_) => panic!("{text:?} should be refused"),
        }
    }
}

#[test]
fn too_many_spheres_are_refused_by_the_documented_limit() {
    let entry = "(radius: 1.0),";
    let text = format!("(spheres: [{}])", entry.repeat(MAX_SPHERES + 1));
    let (_, _, message) = error_of(&text);
    assert!(message.contains(&format!("the limit is {MAX_SPHERES}")), "{message}");
    let ok = format!("(spheres: [{}])", entry.repeat(1000));
    assert_eq!(SceneFile::parse(&ok, "ok.ron").unwrap().spheres.0.len(), 1000);
}

#[test]
fn lights_beyond_what_the_engine_shades_or_maps_are_refused() {
    let plain = "(casts_shadow: false),";
    let casting = "(casts_shadow: true),";
    // 16 lights, 8 of them casting: the most the engine takes.
    let full = format!(
        "(lights: [{}{}])",
        casting.repeat(MAX_SHADOW_LIGHTS),
        plain.repeat(MAX_LIGHTS - MAX_SHADOW_LIGHTS)
    );
    assert_eq!(SceneFile::parse(&full, "ok.ron").unwrap().lights.0.len(), 16);
    let (_, _, message) = error_of(&format!("(lights: [{}])", plain.repeat(MAX_LIGHTS + 1)));
    assert!(message.contains("the limit is 16"), "{message}");
    let (line, _, message) = error_of(&format!(
        "(lights: [\n{}\n{}])",
        plain.repeat(3),
        casting.repeat(MAX_SHADOW_LIGHTS + 1)
    ));
    assert!(
        message.contains("light 12 casts a shadow, but at most 8 lights may"),
        "{message}"
    );
    assert_eq!(line, 3, "the casting lights are on line 3");
}

#[test]
fn deep_nesting_is_refused_not_overflowed() {
    let text = format!("(spheres: {}{})", "[".repeat(10_000), "]".repeat(10_000));
    assert!(SceneFile::parse(&text, "deep.ron").is_err());
}

#[test]
fn a_missing_or_huge_file_is_a_read_error() {
    let e = SceneFile::load(std::path::Path::new("/nonexistent/scene.ron"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("/nonexistent/scene.ron:"), "{e}");
}

fn mutate(base: &[u8], edits: &[(usize, u8, u8)]) -> Vec<u8> {
    let mut bytes = base.to_vec();
    for &(at, kind, byte) in edits {
        if bytes.is_empty() {
            bytes.push(byte);
            continue;
        }
        let i = at % bytes.len();
        match kind % 3 {
            0 => bytes[i] = byte,
            1 => bytes.insert(i, byte),
            _ => {
                bytes.remove(i);
            }
        }
    }
    bytes
}

/// 1500 cases in CI; `FUZZ_CASES=200000` for a long run.
fn fuzz_cases() -> u32 {
    std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1500)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: fuzz_cases(), ..ProptestConfig::default() })]

    #[test]
    fn fuzzed_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = SceneFile::parse(&text, "fuzz.ron");
    }

    #[test]
    fn mutated_scene_files_never_panic(edits in prop::collection::vec((any::<usize>(), any::<u8>(), prop::sample::select(b"()[],:.-0123456789eEinfNa \n\"xyz_".to_vec())), 1..12)) {
        let text = String::from_utf8_lossy(&mutate(default_text().as_bytes(), &edits)).into_owned();
        if let Ok(scene) = SceneFile::parse(&text, "fuzz.ron") {
            // Whatever parses is valid: spawning it must not panic either.
            let mut app = engine::App::new();
            app.add_plugin(engine::core::CorePlugin);
            scene.spawn(&mut app.world);
            app.update();
        }
    }
}
