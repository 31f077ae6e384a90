//! The `game` binary as a user runs it: `render` writes a PNG and the scene
//! state, bad input exits 2 with a message naming the value, no display exits
//! 2 pointing to `render`, and under Xvfb the window opens and presents.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};

fn game() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_game"));
    c.env("RUST_LOG", "warn");
    c
}

fn out_dir(test: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(test);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn help_lists_the_window_flags_and_render() {
    let o = game().arg("--help").output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for word in ["render", "--msaa", "--present-mode", "--width"] {
        assert!(text.contains(word), "--help does not mention {word}:\n{text}");
    }
    let o = game().args(["render", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    for word in ["--time", "--frames", "--out", "--state", "--height"] {
        assert!(text.contains(word), "render --help does not mention {word}:\n{text}");
    }
}

#[test]
fn render_writes_the_picture_and_the_scene_state() {
    let dir = out_dir("render");
    let (png, json) = (dir.join("f.png"), dir.join("s.json"));
    let o = game()
        .args(["render", "--width", "320", "--height", "200", "--time", "3"])
        .arg("--out")
        .arg(&png)
        .arg("--state")
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "render failed: {}", stderr(&o));
    let img = image::open(&png).expect("a PNG").to_rgba8();
    assert_eq!(img.dimensions(), (320, 200));
    assert!(
        img.pixels()
            .filter(|p| p.0[0] as u32 + p.0[1] as u32 + p.0[2] as u32 > 60)
            .count()
            > 10_000,
        "the picture is mostly black"
    );
    let state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(state["time"]["seconds"], 3.0);
    assert_eq!(state["compute"]["all_equal_2i"], true);
    assert_eq!(state["target"]["width"], 320);
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left behind: {leftovers:?}");
}

#[test]
fn bad_input_exits_2_with_a_message_naming_the_value() {
    let dir = out_dir("bad");
    let png = dir.join("x.png");
    let cases: &[(&[&str], &str)] = &[
        (&["render", "--width", "0"], "0"),
        (&["render", "--time", "nan"], "NaN"),
        (&["render", "--time", "-1"], "-1"),
        (&["render", "--msaa", "3"], "3"),
        (&["render", "--frames", "0"], "0"),
        (&["render", "--height", "abc"], "abc"),
    ];
    for (args, needle) in cases {
        let o = game().args(*args).arg("--out").arg(&png).output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?} should exit 2; stderr: {}",
            stderr(&o)
        );
        assert!(
            stderr(&o).contains(needle),
            "{args:?}: message should name {needle:?}: {}",
            stderr(&o)
        );
    }
    assert!(!png.exists(), "no file may be written for bad input");
}

#[test]
fn an_unwritable_output_is_refused_before_rendering() {
    let o = game()
        .args(["render", "--out", "/nonexistent-folder/f.png"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("cannot write /nonexistent-folder/f.png"),
        "{}",
        stderr(&o)
    );
    assert!(
        !stderr(&o).contains("adapter:"),
        "it should fail before choosing an adapter"
    );
}

#[test]
fn a_folder_as_output_is_refused_before_rendering() {
    let dir = out_dir("folder_out");
    for args in [
        vec!["render", "--out", dir.to_str().unwrap()],
        vec!["render", "--out", "f.png", "--state", dir.to_str().unwrap()],
    ] {
        let o = game().current_dir(&dir).args(&args).output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("is a directory"), "{args:?}: {err}");
        assert!(
            !err.contains("adapter:"),
            "{args:?} should fail before choosing an adapter: {err}"
        );
    }
    assert!(!dir.join("f.png").exists(), "nothing may be rendered");
}

#[test]
fn a_target_larger_than_the_adapter_allows_is_refused_before_any_gpu_work() {
    let dir = out_dir("huge_target");
    let png = dir.join("huge.png");
    let o = game()
        .args(["render", "--width", "16384", "--height", "16384", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("16384×16384 target"), "the message names the size: {err}");
    assert!(
        err.contains("MiB in all"),
        "the message estimates the targets' memory: {err}"
    );
    assert!(
        err.contains("largest texture side") || err.contains("in one allocation"),
        "the message names the adapter's limit: {err}"
    );
    assert!(!err.contains("GPU error"), "nothing may reach the GPU: {err}");
    assert!(!err.contains("adapter:"), "no renderer may be created: {err}");
    assert!(!png.exists());
}

#[test]
fn without_a_display_the_window_exits_2_and_points_to_render() {
    let o = game()
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("game render"), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
}

struct Xvfb(Child, String);

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// An Xvfb server on a display number it picks itself (`-displayfd`), so
/// parallel tests and parallel test runs never share or steal one; returns
/// once the server has said it is ready.
fn start_xvfb() -> Xvfb {
    use std::io::BufRead;
    let mut child = Command::new("Xvfb")
        .args(["-displayfd", "1", "-screen", "0", "1024x768x24", "-nolisten", "tcp"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("Xvfb is needed for the window test: apt-get install xvfb (.ci/run installs it)");
    let mut line = String::new();
    let stdout = child.stdout.take().expect("Xvfb's stdout");
    std::io::BufReader::new(stdout)
        .read_line(&mut line)
        .expect("Xvfb reports its display");
    let n: u32 = line
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("Xvfb printed {line:?}, not a display number"));
    Xvfb(child, format!(":{n}"))
}

#[test]
fn the_window_opens_and_presents_frames_under_xvfb() {
    let o = window(&["--exit-after-frames", "15", "--width", "320", "--height", "240"]);
    assert_window_said(&o, "window closed after 15 presented frames (0 skipped");
}

/// The window ran, closed cleanly and said `expected` on the way out.
fn assert_window_said(o: &Output, expected: &str) {
    let err = stderr(o);
    assert!(o.status.success(), "the window failed: {err}");
    assert!(err.contains(expected), "expected {expected:?}: {err}");
}

#[test]
fn stress_reports_deviations_within_1e_5_at_a_billion_seconds() {
    let o = game()
        .args(["stress", "--times", "0,1e9", "--samples", "50", "--check"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("| 1e9 | jumps | sphere wander offset |"), "{out}");
    assert!(out.contains("worst engine deviation"), "{out}");
    let o = game().args(["stress", "--times", "nan"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// The window on a display of its own under Xvfb, with `args`.
fn window(args: &[&str]) -> Output {
    let xvfb = start_xvfb();
    game()
        .env("DISPLAY", &xvfb.1)
        .env_remove("WAYLAND_DISPLAY")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_paused_window_presents_once_and_then_skips_unchanged_frames() {
    let o = window(&[
        "--start-paused",
        "--hide-panel",
        "--exit-after-frames",
        "12",
        "--width",
        "320",
        "--height",
        "240",
    ]);
    assert_window_said(&o, "after 1 presented frames (11 skipped as unchanged");
}

#[test]
fn render_takes_a_scene_file_and_reports_a_bad_one_with_its_position() {
    let dir = out_dir("scene");
    let assets = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes");
    let png = dir.join("still.png");
    let o = game()
        .args(["render", "--width", "96", "--height", "72", "--scene"])
        .arg(assets.join("still.ron"))
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(png.exists());
    let bad = dir.join("bad.ron");
    std::fs::write(&bad, "(\n  spheres: [\n    (radius: 0.0),\n  ],\n)\n").unwrap();
    let o = game()
        .args(["render", "--scene"])
        .arg(&bad)
        .arg("--out")
        .arg(dir.join("x.png"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains(&format!("{}:3:", bad.display())) && err.contains("sphere.radius = 0"),
        "{err}"
    );
    assert!(!dir.join("x.png").exists(), "nothing is written for a bad scene");
    let o = game()
        .args(["scene", "--check"])
        .arg(assets.join("default.ron"))
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stdout).contains("default.ron: ok"));
}

#[test]
fn a_lost_device_ends_render_and_the_window_with_a_clear_message() {
    let dir = out_dir("lost");
    let o = game()
        .args(["render", "--frames", "5", "--lose-device-after", "2"])
        .arg("--out")
        .arg(dir.join("x.png"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("the GPU device was lost"), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    let o = window(&[
        "--lose-device-after",
        "3",
        "--exit-after-frames",
        "50",
        "--width",
        "160",
        "--height",
        "120",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains("the GPU device was lost") && err.contains("the window closes"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn an_unknown_backend_is_an_error_naming_it() {
    let dir = out_dir("backend");
    let o = game()
        .env("WGPU_BACKEND", "quantum")
        .args(["render"])
        .arg("--out")
        .arg(dir.join("x.png"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("WGPU_BACKEND=\"quantum\""), "{}", stderr(&o));
}

/// Presented and skipped frame counts from the window's closing line.
fn frame_counts(err: &str) -> (u64, u64) {
    let line = err
        .lines()
        .find(|l| l.starts_with("window closed after"))
        .unwrap_or_else(|| panic!("{err}"));
    let numbers: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    (numbers[0], numbers[1])
}

#[test]
fn a_paused_window_with_the_panel_open_settles_and_skips_frames() {
    let o = window(&[
        "--start-paused",
        "--exit-after-frames",
        "40",
        "--width",
        "480",
        "--height",
        "360",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "the window failed: {err}");
    let (presented, skipped) = frame_counts(&err);
    assert!(
        (1..=8).contains(&presented),
        "egui should settle after a few frames: {err}"
    );
    assert_eq!(presented + skipped, 40, "{err}");
}

fn load(path: &std::path::Path) -> image::RgbaImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
}

/// Mean absolute difference per channel, and the share of pixels differing by more than `tolerance`.
fn difference(a: &image::RgbaImage, b: &image::RgbaImage, columns: std::ops::Range<u32>, tolerance: u8) -> (f64, f64) {
    assert_eq!(a.dimensions(), b.dimensions());
    let (mut sum, mut over, mut n) = (0u64, 0u64, 0u64);
    for y in 0..a.height() {
        for x in columns.clone() {
            let (p, q) = (a.get_pixel(x, y), b.get_pixel(x, y));
            let d = (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap();
            sum += (0..3).map(|c| u64::from(p[c].abs_diff(q[c]))).sum::<u64>();
            over += u64::from(d > tolerance);
            n += 1;
        }
    }
    (sum as f64 / (3 * n) as f64, over as f64 / n as f64)
}

/// The real-window test of the interactive scene: frames, resizes down to
/// 0 × 0, minimise and restore, a sphere spawned and removed through the
/// spawner system, and screenshots through the F12 path, each compared with
/// a headless render of the same scene time.
#[test]
fn the_window_survives_resizes_spawns_and_screenshots_the_scene() {
    // On each backend that has an adapter here: lavapipe's Vulkan surface can
    // be copied from, llvmpipe's GL surface cannot (screenshots go offscreen).
    let ran: Vec<&str> = ["vulkan", "gl"].into_iter().filter(|b| window_session(b)).collect();
    assert!(!ran.is_empty(), "no backend could open the window");
    eprintln!("window session passed on: {ran:?}");
}

/// Runs the scripted session on `backend`; false when it has no adapter here.
fn window_session(backend: &str) -> bool {
    let xvfb = start_xvfb();
    let dir = out_dir(&format!("window_script_{backend}"));
    let shots = dir.join("shots");
    let _ = std::fs::remove_dir_all(&shots);
    let (w, h) = (480, 360);
    let script = format!(
        "wait 10; screenshot; wait 3; resize 320x240; wait 3; resize 0x0; wait 3; minimize; wait 3; restore; \
         resize {w}x{h}; wait 5; panel; spawn; wait 5; screenshot; wait 3; remove; wait 5; screenshot; wait 3; quit"
    );
    let o = game()
        .env("DISPLAY", &xvfb.1)
        .env("WGPU_BACKEND", backend)
        .env_remove("WAYLAND_DISPLAY")
        .args([
            "--start-paused",
            "--time",
            "3",
            "--width",
            &w.to_string(),
            "--height",
            &h.to_string(),
        ])
        .arg("--screenshot-dir")
        .arg(&shots)
        .args(["--script", &script])
        .output()
        .unwrap();
    let err = stderr(&o);
    if err.contains("no adapter can present") {
        return false;
    }
    assert!(o.status.success(), "the window failed on {backend}: {err}");
    assert!(err.contains("0 rendered while minimised"), "{err}");
    let out = String::from_utf8_lossy(&o.stdout);
    let paths: Vec<PathBuf> = out
        .lines()
        .filter_map(|l| l.strip_prefix("screenshot: "))
        .map(PathBuf::from)
        .collect();
    assert_eq!(paths.len(), 3, "three screenshots printed: {out}\n{err}");

    let reference = dir.join("headless.png");
    let r = game()
        .env("WGPU_BACKEND", backend)
        .args([
            "render",
            "--time",
            "3",
            "--width",
            &w.to_string(),
            "--height",
            &h.to_string(),
            "--out",
        ])
        .arg(&reference)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", stderr(&r));
    let reference = load(&reference);
    let [with_panel, with_sphere, restored] = [0, 1, 2].map(|i| load(&paths[i]));
    for shot in [&with_panel, &with_sphere, &restored] {
        assert_eq!(shot.dimensions(), (w, h), "the screenshot has the window's size");
    }
    // Panel hidden, spawned sphere removed: the window shows what `render` renders.
    let (mean, share) = difference(&restored, &reference, 0..w, 8);
    assert!(
        mean < 1.0 && share < 0.01,
        "window vs headless: mean {mean:.3}, {:.2}% over 8 levels",
        share * 100.0
    );
    // The panel covers the left of the first screenshot and nothing else.
    let (panel_mean, _) = difference(&with_panel, &reference, 0..200, 8);
    assert!(
        panel_mean > 5.0,
        "no panel drawn: mean difference {panel_mean:.2} on the left"
    );
    let (right_mean, right_share) = difference(&with_panel, &reference, 340..w, 8);
    assert!(
        right_mean < 1.0 && right_share < 0.01,
        "the panel's frame differs on the right: {right_mean:.3}"
    );
    // The spawned sphere is in the second, and is gone from the third.
    let (_, sphere_share) = difference(&with_sphere, &reference, 0..w, 24);
    assert!(
        sphere_share > 0.002,
        "no spawned sphere visible: {:.3}% changed",
        sphere_share * 100.0
    );
    true
}

#[test]
fn bench_accuracy_writes_the_table_the_csv_and_the_plot() {
    let dir = out_dir("bench_accuracy");
    let md = dir.join("quick.md");
    let o = game()
        .args([
            "bench", "accuracy", "--quick", "--width", "96", "--height", "64", "--frames", "2", "--times", "3",
        ])
        .arg("--out")
        .arg(&md)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(&md).unwrap();
    assert!(table.contains("**default**") && table.contains("frontier"), "{table}");
    let csv = std::fs::read_to_string(md.with_extension("csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(
        lines[0].starts_with("mode,bands,map_size,filter,msaa,lod,ms_per_frame"),
        "{csv}"
    );
    assert!(lines.len() >= 6, "one row per configuration: {csv}");
    // The exact spheres' row: no tessellation, so no mesh error.
    let exact = lines
        .iter()
        .find(|l| l.starts_with("exact,"))
        .expect("an exact-spheres row");
    let fields: Vec<&str> = exact.split(',').collect();
    assert_eq!((fields[14], fields[15]), ("0.000000", "0.000000"), "{exact}");
    let png = image::open(md.with_extension("png")).unwrap();
    assert_eq!((png.width(), png.height()), (1000, 640));
    let o = game().args(["bench", "accuracy", "--spp", "99"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "a bad sample count is refused");
}

/// HiDPI: at scale factor 1.5 a 400 × 300 logical window is 600 × 450
/// physical pixels, and the screenshot (panel included) has that size; the
/// fullscreen toggle and mouse-free camera reset go through without harm.
#[test]
fn the_window_respects_the_scale_factor() {
    let dir = out_dir("hidpi");
    let shots = dir.join("shots");
    let _ = std::fs::remove_dir_all(&shots);
    let xvfb = start_xvfb();
    let o = game()
        .env("DISPLAY", &xvfb.1)
        .env("WINIT_X11_SCALE_FACTOR", "1.5")
        .env_remove("WAYLAND_DISPLAY")
        .args(["--start-paused", "--width", "400", "--height", "300"])
        .arg("--screenshot-dir")
        .arg(&shots)
        .args([
            "--script",
            "wait 5; fullscreen; wait 3; fullscreen; reset-camera; wait 5; screenshot; wait 2; quit",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let path = out
        .lines()
        .find_map(|l| l.strip_prefix("screenshot: "))
        .expect("a screenshot path");
    let shot = load(std::path::Path::new(path));
    assert_eq!(shot.dimensions(), (600, 450), "physical pixels at scale 1.5");
}

/// A stand-in for the peer engine at `path`: a shell script running `body`.
fn stand_in_peer(path: &std::path::Path, body: &str) -> std::path::PathBuf {
    std::fs::write(path, format!("#!/bin/sh\n{body}\n")).unwrap();
    std::fs::set_permissions(path, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    path.to_owned()
}

/// `game bench perf --quick --frames 2` beside `peer`, writing `md`, with
/// `extra` arguments; `PEER_DRAIN=1`, as the peer is meant to be run.
fn bench_perf_quick(peer: &std::path::Path, md: &std::path::Path, extra: &[&str]) -> std::process::Output {
    game()
        .env("PEER_DRAIN", "1")
        .args(["bench", "perf", "--quick", "--frames", "2"])
        .args(extra)
        .arg("--peer")
        .arg(peer)
        .arg("--out")
        .arg(md)
        .output()
        .unwrap()
}

#[test]
fn bench_perf_writes_the_table_the_csv_and_the_plot() {
    let dir = out_dir("bench_perf");
    let md = dir.join("quick.md");
    // A stand-in for the peer engine: prints its timing line as the Bevy
    // peer does with its clock drained.
    let peer = stand_in_peer(
        &dir.join("peer.sh"),
        // With 9 extra spheres it hangs: `--peer-timeout` must stop it and go on.
        "[ \"$PEER_N\" = 9 ] && exec sleep 60\necho \"args $* n=$PEER_N\"\necho \"bevy peer: $3 frames, 40.000 ms/frame, 25 fps, drained\"",
    );
    let o = bench_perf_quick(&peer, &md, &["--max-spheres", "10", "--peer-timeout", "3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(&md).unwrap();
    for row in [
        "| 320×240 | mesh |",
        "| 320×240 | exact |",
        "| 1 spheres | cloud | mesh | 4 |",
        "| 10 spheres | cloud | exact |",
        "| 10 spheres | field | mesh |",
        "| 10 spheres | field | exact |",
        "| 10 spheres, LOD off |",
        "| 256 bands |",
    ] {
        assert!(table.contains(row), "{row} missing: {table}");
    }
    // Ten spheres are far fewer than 3 × 10 draws: one per mesh and pass.
    let cell = |prefix: &str, column: usize| -> String {
        table
            .lines()
            .find(|l| l.starts_with(prefix))
            .and_then(|l| l.split('|').nth(column))
            .map(|c| c.trim().to_owned())
            .unwrap_or_else(|| panic!("no row {prefix}: {table}"))
    };
    let draws: u32 = cell("| 10 spheres | cloud | mesh |", 4).parse().expect("a draw count");
    assert!(draws < 3 * 10, "{draws} draws for 10 spheres: {table}");
    // The peer's 40 ms (25 fps) is in the peer column of the targets and of the cloud rows,
    // except where it hung and was stopped.
    assert_eq!(cell("| 320×240 | exact |", 11), "25.0", "{table}");
    assert_eq!(cell("| 1 spheres | cloud | mesh |", 9), "25.0", "{table}");
    assert_eq!(cell("| 10 spheres | cloud | mesh |", 9), "—", "{table}");
    assert!(stderr(&o).contains("peer stopped after 3 s"), "{}", stderr(&o));
    assert_eq!(
        cell("| 10 spheres | field | mesh |", 9),
        "—",
        "the peer has no field: {table}"
    );
    let csv = std::fs::read_to_string(md.with_extension("csv")).unwrap();
    // Header, two targets and the peer's, four series of two counts, the
    // cloud without LOD, six band counts, the peer's one cloud count that finished.
    assert_eq!(csv.lines().count(), 1 + 3 + 8 + 1 + 6 + 1, "{csv}");
    assert!(image::open(md.with_extension("png")).is_ok());
    // The plot can be redrawn from the CSV alone (a run made on another machine).
    let again = dir.join("replot.md");
    let _ = std::fs::remove_file(again.with_extension("png"));
    let o = game()
        .args(["bench", "perf", "--replot"])
        .arg(md.with_extension("csv"))
        .arg("--out")
        .arg(&again)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(image::open(again.with_extension("png")).is_ok());
    let o = game()
        .args(["bench", "perf", "--replot", "/nonexistent.csv"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "a missing CSV is refused: {}", stderr(&o));
    let o = game()
        .args(["bench", "perf", "--quick", "--peer", "/nonexistent-peer"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "a missing peer is refused: {}", stderr(&o));
}

#[test]
fn bench_perf_runs_only_the_parts_asked_and_the_peer_on_the_engines_backend() {
    let dir = out_dir("bench_perf_parts");
    let md = dir.join("targets.md");
    let backend_file = dir.join("backend.txt");
    let args_file = dir.join("args.txt");
    let _ = std::fs::remove_file(&backend_file);
    let _ = std::fs::remove_file(md.with_extension("png"));
    // A peer that reports its timing and then crashes, as the Bevy peer can
    // while shutting down; it notes the backend it was given. It is the
    // peer as given: its clock not drained.
    let peer = stand_in_peer(
        &dir.join("crashing-peer.sh"),
        &format!(
            "printf %s \"$WGPU_BACKEND\" > '{}'\nprintf %s \"$*\" > '{}'\necho \"bevy peer: $3 frames, 50.000 ms/frame, 20 fps\"\necho 'corrupted double-linked list' >&2\nkill -ABRT $$",
            backend_file.display(),
            args_file.display()
        ),
    );
    let o = bench_perf_quick(&peer, &md, &["--parts", "targets", "--peer-frames", "7"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let log = stderr(&o);
    let table = std::fs::read_to_string(&md).unwrap();
    assert!(table.contains("| 320×240 | exact |"), "{table}");
    assert!(
        !table.contains("| spheres ("),
        "only the targets were asked for: {table}"
    );
    assert!(!table.contains("bands"), "only the targets were asked for: {table}");
    assert!(!md.with_extension("png").exists(), "no scaling, so no plot");
    // The timing it printed before crashing is kept, and the crash is told.
    let row = table.lines().find(|l| l.starts_with("| 320×240 | exact |")).unwrap();
    assert_eq!(row.split('|').nth(11).map(str::trim), Some("20.0*"), "{table}");
    assert!(log.contains("then it failed"), "{log}");
    // Its figure is marked as not drained, and the log says so.
    assert!(table.contains("marked * is the peer's clock not drained"), "{table}");
    assert!(log.contains("the peer did not drain its clock"), "{log}");
    // It ran on the engine's backend (or the one the user set).
    let given = std::fs::read_to_string(&backend_file).expect("the peer ran");
    let adapter = log
        .lines()
        .find(|l| l.starts_with("adapter: "))
        .expect("the adapter line");
    let expected = std::env::var("WGPU_BACKEND").unwrap_or_else(|_| {
        let backend = adapter.rsplit_once('(').map(|(_, b)| b).unwrap_or("");
        backend.split(',').next().unwrap_or("").to_lowercase()
    });
    assert_eq!(given, expected, "{adapter}");
    assert!(
        ["vulkan", "gl"].contains(&given.as_str()) || std::env::var("WGPU_BACKEND").is_ok(),
        "{given}"
    );
    // It timed the frames asked for, at the target's size and the maps' 2048².
    let args = std::fs::read_to_string(&args_file).expect("the peer ran");
    assert_eq!(args, "320 240 7 2048");
    // Beside another MSAA than its own 4×, the peer is not run.
    std::fs::remove_file(&args_file).unwrap();
    let o = bench_perf_quick(&peer, &md, &["--parts", "targets", "--msaa", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("not run beside 2×"), "{}", stderr(&o));
    assert!(!args_file.exists(), "the peer ran beside 2× MSAA");
    let table = std::fs::read_to_string(&md).unwrap();
    assert!(table.contains("2× MSAA"), "{table}");
    // Nearest first is the default, and the table says so.
    assert!(table.contains("instances nearest first per pass"), "{table}");
    // The instances in storage order when asked: the table says so.
    let o = bench_perf_quick(&peer, &md, &["--parts", "targets", "--order", "listed"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(&md).unwrap();
    assert!(table.contains("instances in storage order"), "{table}");
    let o = game()
        .args(["bench", "perf", "--quick", "--order", "sideways"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    // An unknown part is refused.
    let o = game()
        .args(["bench", "perf", "--quick", "--parts", "sky"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    // One mode when asked: the exact rows, no mesh row.
    let o = bench_perf_quick(&peer, &md, &["--parts", "targets", "--modes", "exact"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(&md).unwrap();
    assert!(table.contains("| 320×240 | exact |"), "{table}");
    assert!(
        !table.contains("| 320×240 | mesh |"),
        "only exact was asked for: {table}"
    );
    let o = game()
        .args(["bench", "perf", "--quick", "--modes", "voxels"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn bench_perf_stopped_midway_keeps_what_it_measured() {
    let dir = out_dir("bench_perf_stopped");
    let md = dir.join("stopped.md");
    let _ = std::fs::remove_file(&md);
    // A peer that, on the cloud of 10, kills the benchmark that started it:
    // the run stops there, as under a time limit or on a machine taken back.
    let peer = stand_in_peer(
        &dir.join("killing-peer.sh"),
        "[ \"$PEER_N\" = 9 ] && kill -9 $PPID && exit 0\necho \"bevy peer: $3 frames, 40.000 ms/frame, 25 fps\"",
    );
    let o = bench_perf_quick(&peer, &md, &["--max-spheres", "10", "--parts", "targets,cloud"]);
    assert!(!o.status.success(), "the run was to be stopped: {}", stderr(&o));
    let table = std::fs::read_to_string(&md).expect("the report so far");
    assert!(table.contains("*Partial:"), "{table}");
    for row in [
        "| 320×240 | exact |",
        "| 1 spheres | cloud | mesh |",
        "| 1 spheres | cloud | exact |",
    ] {
        assert!(table.contains(row), "{row} missing: {table}");
    }
    assert!(!table.contains("| 10 spheres |"), "not measured yet: {table}");
    let csv = std::fs::read_to_string(md.with_extension("csv")).unwrap();
    // Header, two targets and the peer's, the two cloud rows of 1 sphere and the peer's.
    assert_eq!(csv.lines().count(), 1 + 3 + 2 + 1, "{csv}");
}

/// The README's listing of a frame, between its two markers.
fn readme_schedule() -> String {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    let begin = "<!-- game schedule: begin -->\n";
    let end = "<!-- game schedule: end -->";
    let start = readme.find(begin).expect("README has the schedule's begin marker") + begin.len();
    let stop = readme[start..].find(end).expect("and its end marker") + start;
    let block = readme[start..stop].trim();
    block
        .strip_prefix("```text\n")
        .and_then(|b| b.strip_suffix("```"))
        .unwrap_or(block)
        .to_string()
}

/// Each system of a `game schedule` listing with the sets it is under
/// (`Render/Prepare/Objects/prepare_objects`), sorted: what two listings
/// share whatever the order of the systems a set leaves unordered.
fn systems_by_set(listing: &str) -> Vec<String> {
    let depth = |l: &str| l.len() - l.trim_start().len();
    let lines: Vec<&str> = listing.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut sets: Vec<(usize, &str)> = Vec::new();
    let mut systems = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        while sets.last().is_some_and(|&(d, _)| d >= depth(line)) {
            sets.pop();
        }
        if lines.get(i + 1).is_some_and(|next| depth(next) > depth(line)) {
            sets.push((depth(line), line.trim()));
        } else {
            let path: Vec<&str> = sets.iter().map(|&(_, name)| name).collect();
            systems.push(format!("{}/{}", path.join("/"), line.trim()));
        }
    }
    systems.sort();
    systems
}

#[test]
fn a_listings_systems_by_set_ignore_the_order_within_a_set_and_not_the_set() {
    let a = "Render\n  Need\n    one\n    two\n  Begin\n    three\n";
    let b = "Render\n  Need\n    two\n    one\n  Begin\n    three\n";
    let c = "Render\n  Need\n    one\n  Begin\n    two\n    three\n";
    assert_eq!(
        systems_by_set(a),
        ["Render/Begin/three", "Render/Need/one", "Render/Need/two"]
    );
    assert_eq!(systems_by_set(a), systems_by_set(b));
    assert_ne!(systems_by_set(a), systems_by_set(c));
}

#[test]
fn game_schedule_lists_both_schedules_as_the_readme_shows_them() {
    let o = game().arg("schedule").output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let listing = String::from_utf8_lossy(&o.stdout).into_owned();
    let readme = readme_schedule();
    if listing.contains("record_lit_splats") {
        assert_eq!(
            readme, listing,
            "README.md's \"shape of a frame\" is out of date: paste `game schedule`'s output between its markers"
        );
    } else {
        // An adapter without the lit splats (no compute: a GL one): the
        // README's systems but that one, each under the same sets; the
        // order of the systems a set leaves unordered may differ.
        let without: String = readme
            .lines()
            .filter(|l| l.trim() != "record_lit_splats")
            .map(|l| format!("{l}\n"))
            .collect();
        assert_eq!(
            systems_by_set(&without),
            systems_by_set(&listing),
            "README.md's \"shape of a frame\" lists other systems or sets than `game schedule`"
        );
    }
    // The order a frame needs, whatever the listing's layout.
    let at = |name: &str| {
        listing
            .lines()
            .position(|l| l.trim() == name)
            .unwrap_or_else(|| panic!("{name} is not listed:\n{listing}"))
    };
    let frame = [
        "Update",
        "advance_time",
        "wander_system",
        "Render",
        "detect_changes",
        "prepare_view",
        "prepare_objects",
        "prepare_lights",
        "prepare_batches",
        "shadow_pass",
        "lit_pass",
        "overlay_pass",
        "submit_frame",
        "present_surface",
    ];
    for pair in frame.windows(2) {
        assert!(
            at(pair[0]) < at(pair[1]),
            "{} must run before {}:\n{listing}",
            pair[0],
            pair[1]
        );
    }
    // The headless frame has neither the overlay nor the window surface.
    let o = game().args(["schedule", "--headless"]).output().unwrap();
    let headless = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && headless.contains("lit_pass"), "{headless}");
    assert!(
        !headless.contains("overlay_pass") && !headless.contains("present_surface"),
        "{headless}"
    );
}

#[test]
fn a_budget_that_is_not_one_is_refused_with_exit_2() {
    for bad in ["0", "-1", "NaN", "inf", "fast"] {
        for args in [vec!["render", "--budget-ms", bad], vec!["--budget-ms", bad]] {
            let o = game().args(&args).output().unwrap();
            assert_eq!(o.status.code(), Some(2), "{args:?} was accepted: {}", stderr(&o));
            let err = stderr(&o);
            assert!(
                err.contains("not a frame budget") || err.contains("not a number"),
                "{args:?}: {err}"
            );
        }
    }
}

#[test]
fn render_under_a_budget_calibrates_once_reuses_the_frontier_and_reports_each_frame() {
    let dir = out_dir("budget");
    let frontier = dir.join("frontier.json");
    let _ = std::fs::remove_file(&frontier);
    let (png, json) = (dir.join("f.png"), dir.join("s.json"));
    let run = |extra: &[&str]| {
        game()
            .args([
                "render", "--width", "160", "--height", "120", "--frames", "30", "--stats",
            ])
            .args(["--budget-ms", "40"])
            .arg("--frontier")
            .arg(&frontier)
            .arg("--out")
            .arg(&png)
            .arg("--state")
            .arg(&json)
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run(&[]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("a short calibration first") && err.contains("calibrated in"),
        "{err}"
    );
    let text = std::fs::read_to_string(&frontier).expect("the frontier was written");
    let saved: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let points = saved["points"].as_array().expect("points");
    assert!(!points.is_empty());
    assert_eq!(saved["key"]["width"], 160);
    // Every frame's line names the configuration it ran.
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.lines().next().is_some_and(|h| h.contains("configuration")), "{out}");
    let frames: Vec<&str> = out.lines().skip(1).collect();
    assert_eq!(frames.len(), 30, "{out}");
    assert!(frames.iter().all(|l| l.contains("MSAA")), "{out}");
    let state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(state["budget"]["budget_ms"], 40.0);
    let label = state["budget"]["label"].as_str().expect("a label");
    assert!(
        out.lines().last().is_some_and(|l| l.ends_with(label)),
        "{label} vs {out}"
    );

    // The second run reads the file instead of calibrating.
    let o = run(&[]);
    let err = stderr(&o);
    assert!(
        o.status.success() && !err.contains("calibration") && err.contains("frontier: "),
        "{err}"
    );

    // A broken file is refused with its path and reason, exit 2.
    std::fs::write(&frontier, "{ not json").unwrap();
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a frontier file"), "{}", stderr(&o));

    // With no file and --no-calibrate, the built-in frontier.
    std::fs::remove_file(&frontier).unwrap();
    let o = run(&["--no-calibrate"]);
    assert!(o.status.success() && stderr(&o).contains("built in"), "{}", stderr(&o));
    assert!(
        !frontier.exists(),
        "the built-in frontier is not written as if measured"
    );
}

#[test]
fn bench_budget_writes_the_table_the_step_the_csv_and_the_plot() {
    let dir = out_dir("bench-budget");
    let out = dir.join("budget.md");
    for f in ["budget.md", "budget.csv", "budget.png", "frontier.json"] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    let o = game()
        .args([
            "bench",
            "budget",
            "--width",
            "96",
            "--height",
            "64",
            "--frames",
            "20",
            "--budgets",
            "50,100",
        ])
        .arg("--frontier")
        .arg(dir.join("frontier.json"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(&out).unwrap();
    assert!(md.contains("| budget ms | reached ms (median)"), "{md}");
    assert_eq!(
        md.lines()
            .filter(|l| l.starts_with("| 50 |") || l.starts_with("| 100 |"))
            .count(),
        2,
        "{md}"
    );
    assert!(md.contains("1000 spheres spawned, quality lowered after"), "{md}");
    let csv = std::fs::read_to_string(dir.join("budget.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let png = image::open(dir.join("budget.png")).expect("a plot").to_rgba8();
    assert_eq!(png.dimensions(), (1100, 480));
}
