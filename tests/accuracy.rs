//! Golden tests: the default scene's GPU frames against the CPU ground truth
//! (`engine::lab::reference`), on each adapter, at several scene times, with the
//! engine's default quality. The thresholds are what the defaults reach on
//! lavapipe and llvmpipe with a margin (see docs/accuracy.md); a failing
//! comparison writes the GPU frame, the truth and FLIP's error map under
//! `target/test-output/accuracy/`.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use engine::core::components::SphereMode;
use engine::core::scene::spawn_default_scene;
use engine::lab::accuracy::{Quality, compare, reference_frame};
use engine::lab::reference::metrics;
use engine_tests::{adapters, save_failure_image};

const SIZE: (u32, u32) = (320, 240);
const TIMES: [f64; 3] = [1.3, 3.0, 7.7];
/// FLIP mean at most (the starting bound is 0.05).
const FLIP_MEAN_MAX: f64 = 0.007;
/// Silhouette IoU at least.
const SILHOUETTE_MIN: f64 = 0.99;
/// Shadow-region IoU at least (the starting bound is 0.95).
const SHADOW_MIN: f64 = 0.975;

fn setup(w: &mut bevy_ecs::world::World) {
    spawn_default_scene(w);
}

#[test]
fn default_scene_matches_the_ground_truth() {
    for ctx in &adapters() {
        for t in TIMES {
            let truth = reference_frame(ctx, SIZE, t, 4, &setup).unwrap();
            let (c, images) = compare(ctx, &truth, t, &Quality::engine_default(), &setup).unwrap();
            eprintln!("{} t = {t}: {c:?}", ctx.describe());
            let ok = c.flip_mean <= FLIP_MEAN_MAX && c.silhouette_iou >= SILHOUETTE_MIN && c.shadow_iou >= SHADOW_MIN;
            if !ok {
                let tag = format!("{:?}_t{t}", ctx.info.backend);
                let to_rgba = |img: &image::RgbImage| image::DynamicImage::ImageRgb8(img.clone()).to_rgba8();
                save_failure_image("accuracy", &format!("{tag}_gpu.png"), &to_rgba(&images.gpu));
                save_failure_image("accuracy", &format!("{tag}_reference.png"), &to_rgba(&images.reference));
                let path = save_failure_image("accuracy", &format!("{tag}_flip.png"), &to_rgba(&images.flip));
                panic!(
                    "{} at t = {t}: FLIP mean {:.4} (≤ {FLIP_MEAN_MAX}), silhouette IoU {:.4} (≥ {SILHOUETTE_MIN}), \
                     shadow IoU {:.4} (≥ {SHADOW_MIN}); images beside {}",
                    ctx.describe(),
                    c.flip_mean,
                    c.silhouette_iou,
                    c.shadow_iou,
                    path.display()
                );
            }
        }
    }
}

/// The truth's own error (16 against 64 samples a pixel) is well below the
/// GPU frame's error against it, so the comparison measures the GPU path.
#[test]
fn the_truths_own_error_is_below_what_it_measures() {
    let ctx = &adapters()[0];
    let t = 3.0;
    let truth16 = reference_frame(ctx, SIZE, t, 4, &setup).unwrap();
    let truth64 = reference_frame(ctx, SIZE, t, 8, &setup).unwrap();
    let srgb = |f: &engine::lab::reference::ReferenceFrame| metrics::srgb_image(f.width, f.height, &f.color);
    let own = metrics::flip(&srgb(&truth64), &srgb(&truth16)).mean;
    let (gpu, _) = compare(ctx, &truth64, t, &Quality::engine_default(), &setup).unwrap();
    eprintln!(
        "truth 16 vs 64 samples: FLIP mean {own:.5}; GPU vs truth: {:.5}",
        gpu.flip_mean
    );
    assert!(
        own < 0.5 * gpu.flip_mean,
        "the truth's own error {own} is not below half the GPU's {}",
        gpu.flip_mean
    );
}

/// Each knob moves its own metric the right way: more bands shrink the mesh
/// error, 4× MSAA lowers FLIP against 1×.
#[test]
fn quality_knobs_move_their_metrics() {
    let ctx = &adapters()[0];
    let t = 1.3;
    let truth = reference_frame(ctx, SIZE, t, 4, &setup).unwrap();
    // Meshes with LOD off, so the bands asked for are the bands drawn.
    let d = Quality {
        lod: false,
        mode: SphereMode::Mesh,
        ..Quality::engine_default()
    };
    let run = |q: Quality| compare(ctx, &truth, t, &q, &setup).unwrap().0;
    let coarse = run(Quality { bands: 8, ..d });
    let fine = run(Quality { bands: 128, ..d });
    assert!(fine.mesh_error < coarse.mesh_error / 100.0);
    // LOD draws far fewer than 128 bands here, within its half-pixel budget:
    // the silhouette stays as good as 128 bands' to within 0.005.
    let lod = run(Quality {
        bands: 128,
        lod: true,
        ..d
    });
    assert!(lod.mesh_error > fine.mesh_error, "LOD should have lowered the bands");
    assert!(
        lod.silhouette_iou > fine.silhouette_iou - 0.005,
        "{} vs {}",
        lod.silhouette_iou,
        fine.silhouette_iou
    );
    assert!(
        fine.silhouette_iou > coarse.silhouette_iou,
        "{} vs {}",
        fine.silhouette_iou,
        coarse.silhouette_iou
    );
    if engine::render::lit::effective_samples(ctx, wgpu::TextureFormat::Rgba16Float, 4) == 4 {
        let aliased = run(Quality { msaa: 1, ..d });
        let smooth = run(Quality { msaa: 4, ..d });
        assert!(
            smooth.flip_mean < aliased.flip_mean,
            "{} vs {}",
            smooth.flip_mean,
            aliased.flip_mean
        );
    }
}

/// What made exact spheres the default: on each adapter, averaged over the
/// three scene times, they beat the seed's mesh (40 bands, LOD) on
/// silhouette IoU and mesh error, and match its FLIP.
#[test]
fn exact_spheres_beat_the_mesh_on_silhouette_and_mesh_error_and_match_its_flip() {
    for ctx in &adapters() {
        let mean = |mode: SphereMode| {
            let q = Quality {
                mode,
                ..Quality::engine_default()
            };
            let runs: Vec<_> = TIMES
                .iter()
                .map(|&t| {
                    let truth = reference_frame(ctx, SIZE, t, 4, &setup).unwrap();
                    compare(ctx, &truth, t, &q, &setup).unwrap().0
                })
                .collect();
            let avg = |f: fn(&engine::lab::accuracy::Comparison) -> f64| runs.iter().map(f).sum::<f64>() / 3.0;
            (avg(|c| c.silhouette_iou), avg(|c| c.mesh_error), avg(|c| c.flip_mean))
        };
        let (exact, mesh) = (mean(SphereMode::Exact), mean(SphereMode::Mesh));
        eprintln!(
            "{}: silhouette IoU {:.5} exact, {:.5} mesh; mesh error {:.2e} / {:.2e}; FLIP {:.5} / {:.5}",
            ctx.describe(),
            exact.0,
            mesh.0,
            exact.1,
            mesh.1,
            exact.2,
            mesh.2
        );
        assert!(
            exact.0 > mesh.0,
            "silhouette IoU {} exact against {} mesh",
            exact.0,
            mesh.0
        );
        assert!(exact.1 == 0.0 && mesh.1 > 0.0, "mesh error {} / {}", exact.1, mesh.1);
        assert!(
            exact.2 <= mesh.2 * 1.05,
            "FLIP {} exact against {} mesh",
            exact.2,
            mesh.2
        );
    }
}
