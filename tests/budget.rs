//! The frame budget: the frontier's invariants and files, the controller
//! driven by synthetic frame times (settling, a step change in load, steady
//! load, a frontier that mispredicts, a budget nothing meets), its ECS step on
//! a bare World, a check of its rules on any trace of frames, and on the
//! software adapter the controller running real frames: under budgets that
//! leave the noise no say, and under a calibrated one where every move must
//! be one its rules allow.

use std::collections::VecDeque;

use bevy_ecs::prelude::*;
use bevy_ecs::system::RunSystemOnce;
use engine::budget::step::{BudgetState, budget_step};
use engine::budget::{
    BudgetStatus, Controller, FrameBudget, Frontier, FrontierKey, FrontierPoint, FrontierSource, Step, Tuning,
};
use engine::core::components::{ShadowFilter, ShadowSettings, Sphere, SphereMode};
use engine::render::RenderSettings;
use engine::render::data::FrameCount;
use engine::render::quality::Quality;
use engine::render::timing::{GpuTimings, PassTime};

fn key() -> FrontierKey {
    FrontierKey {
        adapter: "test adapter".into(),
        driver: "test driver 1.0".into(),
        backend: "Vulkan".into(),
        width: 320,
        height: 240,
    }
}

/// Point `i` of a synthetic frontier: distinct knobs, the given time and error.
fn point(i: u32, ms: f64, flip: f64) -> FrontierPoint {
    FrontierPoint {
        quality: Quality {
            bands: 8 + i,
            map_size: 256 << (i % 4),
            filter: ShadowFilter::Hardware2x2,
            msaa: if i.is_multiple_of(2) { 1 } else { 4 },
            lod: false,
            mode: SphereMode::Exact,
            scale: 100 - 10 * (i % 3),
        },
        ms,
        flip,
    }
}

/// Six points, 2 to 20 ms, FLIP 0.05 down to 0.003.
fn frontier() -> Frontier {
    let points = [
        (2.0, 0.05),
        (3.0, 0.03),
        (5.0, 0.015),
        (8.0, 0.008),
        (12.0, 0.005),
        (20.0, 0.003),
    ];
    let measured: Vec<FrontierPoint> = points
        .iter()
        .enumerate()
        .map(|(i, &(ms, flip))| point(i as u32, ms, flip))
        .collect();
    Frontier::from_measured(key(), FrontierSource::Calibrated, "GPU timestamps", &measured).expect("a valid frontier")
}

#[test]
fn a_budget_of_zero_negative_nan_or_infinite_is_refused() {
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, -0.0, 1e9] {
        assert!(FrameBudget::new(bad).is_err(), "{bad} was accepted");
    }
    let mut b = FrameBudget::new(16.6).expect("a budget");
    assert!(b.set(f64::NAN).is_err());
    assert_eq!(b.ms(), 16.6, "a refused change keeps the old budget");
    b.set(8.0).expect("a budget");
    assert_eq!(b.ms(), 8.0);
}

#[test]
fn the_frontier_keeps_only_undominated_points_cheapest_first() {
    // By hand: (1, .10) (2, .05) (3, .07)✗ dominated by (2, .05) (4, .02)
    // (4, .03)✗ same time, worse (5, .02)✗ slower, no better (6, .01).
    let measured = [
        point(0, 4.0, 0.02),
        point(1, 1.0, 0.10),
        point(2, 3.0, 0.07),
        point(3, 2.0, 0.05),
        point(4, 4.0, 0.03),
        point(5, 5.0, 0.02),
        point(6, 6.0, 0.01),
    ];
    let f = Frontier::from_measured(key(), FrontierSource::Calibrated, "GPU timestamps", &measured).expect("valid");
    let kept: Vec<(f64, f64)> = f.points.iter().map(|p| (p.ms, p.flip)).collect();
    assert_eq!(kept, [(1.0, 0.10), (2.0, 0.05), (4.0, 0.02), (6.0, 0.01)]);
    assert_eq!(
        f.points[2].quality, measured[0].quality,
        "the right knobs kept with their figures"
    );
    assert_eq!(f.most_accurate_within(0.5), None);
    assert_eq!(f.most_accurate_within(4.0), Some(2));
    assert_eq!(f.most_accurate_within(5.9), Some(2));
    assert_eq!(f.most_accurate_within(100.0), Some(3));
    let bad = [point(0, f64::NAN, 0.1)];
    assert!(Frontier::from_measured(key(), FrontierSource::Calibrated, "x", &bad).is_err());
    assert!(Frontier::from_measured(key(), FrontierSource::Calibrated, "x", &[]).is_err());
}

#[test]
fn frontier_files_round_trip_and_bad_ones_say_why() {
    let dir = std::env::temp_dir().join(format!("budget-test-{}", std::process::id()));
    let path = dir.join("nested").join(key().file_name());
    let f = frontier();
    f.save(&path).expect("saved");
    assert_eq!(Frontier::load(&path).expect("loaded"), f);
    assert!(key().file_name().ends_with("-320x240.json"), "{}", key().file_name());
    assert!(!key().file_name().contains(' '));

    std::fs::write(&path, "{ \"version\": 1, \"points\": [").expect("written");
    let e = Frontier::load(&path).expect_err("truncated").to_string();
    assert!(e.contains("not a frontier file") && e.contains("line"), "{e}");

    let mut unordered = f.clone();
    unordered.points.swap(1, 2);
    std::fs::write(&path, serde_json::to_string(&unordered).expect("json")).expect("written");
    let e = Frontier::load(&path).expect_err("out of order").to_string();
    assert!(e.contains("frontier order"), "{e}");

    let mut old = f.clone();
    old.version = 0;
    std::fs::write(&path, serde_json::to_string(&old).expect("json")).expect("written");
    assert!(Frontier::load(&path).expect_err("old").to_string().contains("version"));
    let e = Frontier::load(&dir.join("missing.json"))
        .expect_err("missing")
        .to_string();
    assert!(e.contains("missing.json"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_built_in_frontier_is_a_valid_frontier_over_every_knob() {
    let f = Frontier::built_in(key());
    f.validate().expect("valid");
    assert_eq!(f.source, FrontierSource::BuiltIn);
    assert_eq!(f.key, key(), "the caller's key attached");
    assert!(f.points.len() >= 4, "{} points", f.points.len());
    assert!(
        f.points.iter().any(|p| p.quality.scale < 100),
        "a render scale below 1 is on it"
    );
    assert!(f.points.iter().any(|p| p.quality.msaa > 1));
}

/// A simulated GPU: point `i` costs `load × cost[i]` ms, ±`noise`
/// (deterministic), and each frame's time arrives `LATE` frames after it is drawn.
struct Sim {
    controller: Controller,
    frontier: Frontier,
    cost: Vec<f64>,
    load: f64,
    noise: f64,
    /// Work no knob changes (a window's overlay), reported as such.
    fixed: f64,
    frame: u64,
    rng: u64,
    queue: VecDeque<(u64, f64)>,
    /// Per frame drawn: (time, point).
    drawn: Vec<(f64, usize)>,
    unreachable_said: u32,
}

const LATE: usize = 2;

impl Sim {
    fn new(frontier: Frontier, budget: f64) -> Self {
        let cost = frontier.points.iter().map(|p| p.ms).collect();
        Self {
            controller: Controller::new(&frontier, budget, 1, Tuning::default()),
            frontier,
            cost,
            load: 1.0,
            noise: 0.04,
            fixed: 0.0,
            frame: 0,
            rng: 0x9e37_79b9_7f4a_7c15,
            queue: VecDeque::new(),
            drawn: Vec::new(),
            unreachable_said: 0,
        }
    }

    fn jitter(&mut self) -> f64 {
        self.rng = self
            .rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = (self.rng >> 11) as f64 / (1u64 << 53) as f64;
        1.0 + self.noise * (2.0 * u - 1.0)
    }

    fn run(&mut self, frames: u64) {
        for _ in 0..frames {
            self.frame += 1;
            if self.queue.len() > LATE
                && let Some((measured, ms)) = self.queue.pop_front()
            {
                match self
                    .controller
                    .observe(&self.frontier, self.frame, measured, ms, self.fixed)
                {
                    Step::Unreachable => self.unreachable_said += 1,
                    Step::Switch { .. } | Step::Stay => {}
                }
            }
            let i = self.controller.index();
            let ms = self.fixed + self.load * self.cost[i] * self.jitter();
            self.queue.push_back((self.frame, ms));
            self.drawn.push((ms, i));
        }
    }

    fn within(&self, from: usize, budget: f64, slack: f64) -> f64 {
        let frames = &self.drawn[from..];
        frames.iter().filter(|(ms, _)| *ms <= slack * budget).count() as f64 / frames.len() as f64
    }
}

#[test]
fn the_controller_settles_on_the_most_accurate_point_that_fits() {
    // Budget 10 ms: 8 ms fits, 12 does not; from the cheapest it must climb there.
    let mut sim = Sim::new(frontier(), 10.0);
    sim.controller = Controller::new(&sim.frontier, 10.0, 1, Tuning::default());
    assert_eq!(sim.controller.index(), 3, "it starts at the calibrated choice");
    sim.run(400);
    assert_eq!(sim.controller.index(), 3);
    assert!(sim.within(30, 10.0, 1.1) >= 0.95);
    assert_eq!(sim.controller.switches(), 0, "no switch under steady load");
    // Starting from a too-dear point, it comes down within a few frames.
    let mut sim = Sim::new(frontier(), 10.0);
    sim.load = 3.0;
    // Ten measurements of warm-up are ignored, then three over budget.
    sim.run(20);
    assert!(
        sim.controller.index() < 3,
        "still at {} after 20 frames at 3× load",
        sim.controller.index()
    );
}

/// Frames from `from` until `n` frames in a row are within the budget.
fn frames_to_settle(sim: &Sim, from: usize, budget: f64, n: usize) -> Option<usize> {
    let mut run = 0;
    for (k, (ms, _)) in sim.drawn[from..].iter().enumerate() {
        run = if *ms <= budget { run + 1 } else { 0 };
        if run == n {
            return Some(k + 1 - n);
        }
    }
    None
}

#[test]
fn a_step_in_load_lowers_quality_within_frames_and_its_end_raises_it_again() {
    let mut sim = Sim::new(frontier(), 10.0);
    sim.run(200);
    assert_eq!(sim.controller.index(), 3);
    sim.load = 2.5; // 8 ms becomes 20: the right point is now 3 ms × 2.5 = 7.5 ms (index 1).
    let step = sim.drawn.len();
    sim.run(300);
    let settle = frames_to_settle(&sim, step, 10.0, 20).expect("it settles");
    assert!(settle <= 10, "{settle} frames to get within budget after the load step");
    assert_eq!(
        sim.controller.index(),
        1,
        "2.5 × 3 = 7.5 ms fits, 2.5 × 5 = 12.5 does not"
    );
    sim.load = 1.0;
    let back = sim.drawn.len();
    sim.run(400);
    assert_eq!(sim.controller.index(), 3, "quality rises again when the load goes");
    let raised = sim.drawn[back..].iter().position(|&(_, i)| i == 3).expect("back at 3");
    // Bars from the step down last 120 frames; the climb then needs 12 frames of room.
    assert!(
        raised <= 120 + 2 * 12 + 2 * LATE,
        "back at the 8 ms point after {raised} frames"
    );
}

#[test]
fn steady_load_at_a_boundary_switches_rarely() {
    // With a 14.1 ms budget the 12 ms point is predicted at 0.85 of it: under
    // ±8 % noise it seems to fit one moment and not the next. The controller
    // may climb to it once; it must not go back and forth.
    let budget = 12.0 / 0.85;
    let mut sim = Sim::new(frontier(), budget);
    sim.noise = 0.08;
    sim.run(600);
    assert!(
        sim.controller.switches() <= 2,
        "{} switches in 600 frames",
        sim.controller.switches()
    );
    assert!(sim.within(0, budget, 1.1) >= 0.95);
}

#[test]
fn a_point_that_mispredicts_is_retried_ever_more_rarely() {
    // Point 4 really costs 1.6× its calibrated 12 ms: predicted to fit a 16 ms
    // budget under a fill of 0.85 (the others are true), it never does.
    let mut sim = Sim::new(frontier(), 16.0);
    sim.cost[4] *= 1.6;
    sim.run(1200);
    let switches = sim.controller.switches();
    // Each try is three switches (up to 4; down to 2, since the prediction
    // from 4's 19.2 ms errs on the dear side; up to 3), and the bars after
    // the tries grow 120, 240, 480, 960 frames: four tries in 1200 frames.
    assert!(switches <= 12, "{switches} switches");
    assert_eq!(sim.controller.index(), 3);
    assert!(sim.within(0, 16.0, 1.1) >= 0.95, "{}", sim.within(0, 16.0, 1.1));
}

#[test]
fn a_fixed_cost_like_the_overlay_comes_off_the_budget_and_is_not_scaled() {
    // 20 ms of overlay in a 30 ms budget leaves 10 for the knobs: the 8 ms
    // point, as with a 10 ms budget and no overlay. Scaling the whole 28 ms
    // frame by the points' ratios would have predicted 42 ms for it.
    let mut sim = Sim::new(frontier(), 30.0);
    sim.fixed = 20.0;
    sim.controller = Controller::new(&sim.frontier, 30.0, 1, Tuning::default());
    sim.run(600);
    assert_eq!(sim.controller.index(), 3);
    assert!(sim.within(30, 30.0, 1.1) >= 0.95);
    // And with 25 ms of it, only the 3 ms point fits the 5 ms left (× 0.85).
    let mut sim = Sim::new(frontier(), 30.0);
    sim.fixed = 25.0;
    sim.run(600);
    assert_eq!(sim.controller.index(), 1);
}

#[test]
fn a_budget_nothing_meets_runs_the_cheapest_and_says_so_once() {
    let mut sim = Sim::new(frontier(), 1.0);
    sim.run(300);
    assert_eq!(sim.controller.index(), 0);
    assert!(sim.controller.unreachable());
    assert_eq!(sim.unreachable_said, 1);
    // A new budget that fits lifts it, and the controller climbs.
    let f = sim.frontier.clone();
    let step = sim.controller.set_budget(&f, 10.0, sim.frame);
    assert!(matches!(step, Step::Switch { from: 0, .. }), "{step:?}");
    assert!(!sim.controller.unreachable());
    sim.run(200);
    assert_eq!(sim.controller.index(), 3);
}

/// A bare World with what the controller's step reads: no GPU.
fn bare_world() -> World {
    let mut world = World::new();
    world.insert_resource(BudgetState::with_tuning(Tuning {
        warm_up: 0,
        ..Tuning::default()
    }));
    world.insert_resource(RenderSettings::default());
    world.insert_resource(ShadowSettings::default());
    world.insert_resource(FrameCount(0));
    world.insert_resource(GpuTimings {
        supported: true,
        ..GpuTimings::default()
    });
    world.spawn(Sphere::new(1.0, 32, 32).expect("a sphere"));
    world
}

#[test]
fn the_step_applies_the_chosen_point_to_the_world_and_follows_timings() {
    let mut world = bare_world();
    let f = frontier();
    world.insert_resource(f.clone());
    world.insert_resource(FrameBudget::new(10.0).expect("a budget"));
    world.run_system_once(budget_step).expect("runs");
    let status = world.resource::<BudgetStatus>().clone();
    assert_eq!(status.index, 3);
    let q = f.points[3].quality;
    let settings = world.resource::<RenderSettings>();
    assert_eq!((settings.msaa, settings.render_scale), (q.msaa, q.scale as f32 / 100.0));
    assert_eq!(world.resource::<ShadowSettings>().map_size, q.map_size);
    assert_eq!(*world.resource::<SphereMode>(), q.mode);
    let bands: Vec<u32> = world.query::<&Sphere>().iter(&world).map(|s| s.lat_bands).collect();
    assert_eq!(bands, [q.bands]);
    // Frames of 30 ms arrive: after five the step goes down to the cheapest.
    for frame in 1..=6 {
        world.resource_mut::<FrameCount>().0 = frame + 2;
        *world.resource_mut::<GpuTimings>() = GpuTimings {
            supported: true,
            frame,
            passes: vec![PassTime { label: "lit", ms: 30.0 }],
        };
        world.run_system_once(budget_step).expect("runs");
    }
    let status = world.resource::<BudgetStatus>().clone();
    // From 30 ms at the 8 ms point even the 2 ms one is predicted at
    // max(30 × 2 / 8, 30 − 6) = 24 ms: nothing fits 8.5, so the cheapest.
    assert_eq!(status.index, 0, "{status:?}");
    assert_eq!(status.last_ms, Some(30.0));
    assert_eq!(
        world.resource::<ShadowSettings>().map_size,
        f.points[0].quality.map_size
    );
    // The same timings seen again are not a new measurement.
    let switches = status.switches;
    world.run_system_once(budget_step).expect("runs");
    assert_eq!(world.resource::<BudgetStatus>().switches, switches);
}

#[test]
fn without_a_budget_or_a_frontier_the_step_does_nothing() {
    let mut world = bare_world();
    world.insert_resource(frontier());
    world.run_system_once(budget_step).expect("runs");
    assert!(world.get_resource::<BudgetStatus>().is_none());
    assert_eq!(*world.resource::<RenderSettings>(), RenderSettings::default());
}

/// What one frame under the budget showed.
#[derive(Debug, Clone, Copy)]
struct Frame {
    /// The GPU time of a frame that arrived this frame, if one did: the
    /// step takes at most one a frame, so these are exactly what it was fed.
    measured: Option<f64>,
    /// The point in use after it.
    index: usize,
    switches: u64,
    unreachable: bool,
    /// Pipelines the frame created.
    pipelines: u32,
}

/// Frames whose timestamps may still arrive after a switch (drawn before
/// it, so ignored by the controller): two queued and the readback's lag.
const LAG: usize = 4;

/// Checks `trace`, frames run under a fixed `budget` with no overlay, against
/// the rules the controller documents, whatever the frames cost. The rules
/// are checked by what they imply for the frames the test saw since the
/// point was last changed, a superset of those the controller counts (it
/// ignores its warm-up, the first frames after a switch and frames drawn
/// before it):
///
/// * a step **down** (or "cannot be met" at the cheapest point) needs the
///   median of 5 or the 90th percentile of at least 12 over the budget:
///   at least two frames over it;
/// * a step **up** needs the 90th percentile of at least 12 frames within
///   85 % of the budget: at least 11 frames there;
/// * a point whose frames are **all over** the budget, for longer than the
///   frames the controller ignores and the 5 it takes the median of, must
///   have been left (or said to be out of reach) by then.
fn check_rules(trace: &[Frame], budget: f64, start: usize) -> Result<(), String> {
    let tuning = Tuning::default();
    let fewest_under = |n: usize| ((n - 1) as f64 * tuning.quantile).round() as usize + 1;
    let mut index = start;
    let mut unreachable = false;
    let mut seen: Vec<f64> = Vec::new();
    let mut first = true;
    for (i, f) in trace.iter().enumerate() {
        seen.extend(f.measured);
        let over = seen.iter().filter(|&&t| t > budget).count();
        if f.index < index || (f.unreachable && !unreachable && f.index == index) {
            if over < 2 {
                return Err(format!(
                    "frame {i}: stepped down from {index} to {} with {over} of {} frames since the last move over the {budget:.3} ms budget: {seen:?}",
                    f.index,
                    seen.len()
                ));
            }
        } else if f.index > index {
            let under = seen.iter().filter(|&&t| t <= tuning.fill_up * budget).count();
            let needed = fewest_under(tuning.up_after);
            if seen.len() < tuning.up_after || under < needed {
                return Err(format!(
                    "frame {i}: stepped up from {index} to {} with {under} of {} frames within {:.0} % of the budget (it needs {} frames, {needed} within): {seen:?}",
                    f.index,
                    seen.len(),
                    100.0 * tuning.fill_up,
                    tuning.up_after
                ));
            }
        } else {
            let ignored = if first {
                tuning.warm_up as usize
            } else {
                tuning.after_switch as usize
            };
            let stuck = ignored + LAG + tuning.down_after;
            let tail = seen.iter().rev().take(stuck);
            if !f.unreachable && seen.len() >= stuck && tail.clone().all(|&t| t > budget) {
                return Err(format!(
                    "frame {i}: still at {index} after {stuck} frames over the {budget:.3} ms budget: {seen:?}"
                ));
            }
        }
        if f.index != index {
            seen.clear();
            first = false;
        }
        index = f.index;
        unreachable = f.unreachable;
    }
    Ok(())
}

/// A trace at point `index`, one frame measured per entry.
fn trace_of(index: usize, times: &[f64]) -> Vec<Frame> {
    times
        .iter()
        .map(|&t| Frame {
            measured: Some(t),
            index,
            switches: 0,
            unreachable: false,
            pipelines: 0,
        })
        .collect()
}

#[test]
fn the_rule_check_refuses_moves_without_cause_and_a_point_kept_over_budget() {
    // Under a 10 ms budget, frames of 5 ms: staying is right.
    let calm = trace_of(1, &[5.0; 40]);
    assert_eq!(check_rules(&calm, 10.0, 1), Ok(()));
    // One slow frame, then down: without cause.
    let mut wrong_down = trace_of(1, &[5.0, 5.0, 12.0, 5.0]);
    wrong_down.extend(trace_of(0, &[5.0]));
    let e = check_rules(&wrong_down, 10.0, 1).expect_err("a step down on one slow frame");
    assert!(e.contains("stepped down from 1 to 0 with 1 of 5"), "{e}");
    // Three slow frames in a row: the median of 5 is over, down is right.
    let mut right_down = trace_of(1, &[5.0, 5.0, 12.0, 13.0, 14.0]);
    right_down.extend(trace_of(0, &[5.0; 3]));
    assert_eq!(check_rules(&right_down, 10.0, 1), Ok(()));
    // Up on the eleventh frame within 85 %: too soon; on the twelfth, allowed.
    let mut early_up = trace_of(0, &[5.0; 10]);
    early_up.extend(trace_of(1, &[5.0]));
    let e = check_rules(&early_up, 10.0, 0).expect_err("up after eleven frames");
    assert!(e.contains("stepped up from 0 to 1 with 11 of 11 frames"), "{e}");
    let mut up = trace_of(0, &[5.0; 11]);
    up.extend(trace_of(1, &[5.0; 3]));
    assert_eq!(check_rules(&up, 10.0, 0), Ok(()));
    // Twelve frames, two of them over 85 %: ten within is too few.
    let mut slow_up = trace_of(0, &[5.0, 9.0, 5.0, 9.5, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0]);
    slow_up.extend(trace_of(1, &[5.0]));
    let e = check_rules(&slow_up, 10.0, 0).expect_err("up over slow frames");
    assert!(e.contains("with 10 of 12 frames"), "{e}");
    // Every frame over the budget, past the warm-up, and the point kept.
    let stuck = trace_of(2, &[15.0; 30]);
    let e = check_rules(&stuck, 10.0, 2).expect_err("kept over budget");
    assert!(e.contains("still at 2 after 19 frames"), "{e}");
    // At the cheapest point, saying so is the right answer.
    let mut said = trace_of(0, &[15.0; 30]);
    for f in &mut said[8..] {
        f.unreachable = true;
    }
    assert_eq!(check_rules(&said, 10.0, 0), Ok(()));
}

mod on_the_software_adapter {
    use super::*;
    use engine::budget::BudgetPlugin;
    use engine::core::scene::spawn_default_scene;
    use engine::core::spawner::SphereSpawner;
    use engine::headless::{HeadlessOptions, HeadlessRenderer};
    use engine::lab::calibrate::{CalibrationOptions, calibrate};
    use engine::render::context::GpuContext;

    const SIZE: (u32, u32) = (320, 240);
    const IN_FLIGHT: usize = 2;

    /// Configurations that get both dearer and more accurate, knob by knob.
    fn ladder() -> Vec<Quality> {
        let d = Quality::engine_default();
        let e = Quality { lod: false, ..d }.exact();
        vec![
            Quality {
                msaa: 1,
                scale: 25,
                map_size: 256,
                filter: ShadowFilter::SingleTap,
                ..e
            },
            Quality {
                msaa: 1,
                scale: 50,
                map_size: 512,
                ..e
            },
            Quality { msaa: 1, ..e },
            e,
        ]
    }

    /// A renderer of the default scene under `budget` over `frontier`.
    fn under_budget(ctx: &GpuContext, frontier: &Frontier, budget: f64) -> HeadlessRenderer {
        let mut r = HeadlessRenderer::with_context(
            ctx.clone(),
            HeadlessOptions {
                width: SIZE.0,
                height: SIZE.1,
                format: wgpu::TextureFormat::Rgba8UnormSrgb,
                msaa: 4,
            },
        )
        .expect("a renderer");
        r.app.add_plugin(BudgetPlugin);
        r.app
            .insert_resource(frontier.clone())
            .insert_resource(FrameBudget::new(budget).expect("a budget"));
        spawn_default_scene(r.world());
        r
    }

    /// Renders `n` frames from frame `k` on, at most two queued.
    fn frames(r: &mut HeadlessRenderer, k: &mut u32, n: u32) -> Vec<Frame> {
        let mut out = Vec::new();
        let mut seen = r.world().get_resource::<BudgetStatus>().map_or(0, |s| s.last_frame);
        for _ in 0..n {
            r.set_time(1.0 + f64::from(*k) / 60.0).expect("time");
            r.render().expect("a frame");
            *k += 1;
            r.wait_for_queue(IN_FLIGHT);
            let s = r.world().resource::<BudgetStatus>().clone();
            // A frame's time counts once, the frame step that took it.
            let fresh = s.last_frame > seen;
            seen = s.last_frame;
            out.push(Frame {
                measured: if fresh { s.last_ms } else { None },
                index: s.index,
                switches: s.switches,
                unreachable: s.unreachable,
                pipelines: r.stats().pipelines_created,
            });
        }
        out
    }

    /// Asserts that the knobs of `q` are what the world renders with.
    fn assert_runs(r: &mut HeadlessRenderer, q: &Quality, what: &str) {
        let world = r.world();
        let settings = world.resource::<RenderSettings>();
        assert_eq!(
            (settings.msaa, settings.render_scale),
            (q.msaa, q.scale_fraction()),
            "{what}: MSAA and render scale"
        );
        let shadow = world.resource::<ShadowSettings>();
        assert_eq!(
            (shadow.map_size, shadow.filter),
            (q.map_size, q.filter),
            "{what}: shadow map"
        );
        assert_eq!(*world.resource::<SphereMode>(), q.mode, "{what}: sphere mode");
    }

    /// The ladder with made-up times of 1 to 4 ms: under a budget far above
    /// every real frame, or far below, no choice depends on them.
    fn made_up() -> Frontier {
        let measured: Vec<FrontierPoint> = ladder()
            .into_iter()
            .enumerate()
            .map(|(i, quality)| FrontierPoint {
                quality,
                ms: 1.0 + i as f64,
                flip: 0.04 / (1.0 + i as f64),
            })
            .collect();
        Frontier::from_measured(key(), FrontierSource::Calibrated, "made up", &measured).expect("a frontier")
    }

    /// A budget no frame comes near, and one every frame misses.
    const ROOMY: f64 = 10_000.0;
    const STARVED: f64 = 0.001;

    /// On real frames, with budgets that leave no choice to the noise of the
    /// machine: the most accurate point runs and a load leaves it there; a
    /// budget cut far below any frame moves to the cheapest at once and says
    /// within 30 frames that it cannot be met; the budget raised again brings
    /// the most accurate point back at once. The frames carry timings, and
    /// after the first 40 none creates a pipeline, switches included.
    #[test]
    fn budgets_move_the_point_on_real_frames_without_compiling() {
        for ctx in engine_tests::adapters() {
            let name = ctx.describe();
            let f = made_up();
            let top = f.points.len() - 1;
            let mut r = under_budget(&ctx, &f, ROOMY);
            let mut k = 0;
            let warm = frames(&mut r, &mut k, 40);
            assert!(
                warm.iter().all(|f| f.index == top && !f.unreachable),
                "{name}: {warm:?}"
            );
            assert_runs(&mut r, &f.points[top].quality, &name);

            r.world().resource_mut::<SphereSpawner>().spawn = 200;
            let loaded = frames(&mut r, &mut k, 60);
            assert!(
                loaded
                    .iter()
                    .all(|f| f.index == top && !f.unreachable && f.switches == 0),
                "{name}: a load within a roomy budget moved the point: {loaded:?}"
            );
            let timed = loaded.iter().filter(|f| f.measured.is_some()).count();
            assert!(timed >= 30, "{name}: {timed} of 60 frames timed: {loaded:?}");

            r.world().resource_mut::<FrameBudget>().set(STARVED).expect("a budget");
            let starved = frames(&mut r, &mut k, 40);
            assert!(
                starved.iter().all(|f| f.index == 0),
                "{name}: a starved budget runs the cheapest point from its first frame: {starved:?}"
            );
            assert_runs(&mut r, &f.points[0].quality, &name);
            let said = starved.iter().position(|f| f.unreachable);
            assert!(
                said.is_some_and(|n| n < 30) && starved.last().is_some_and(|f| f.unreachable),
                "{name}: the budget was not said to be out of reach: {starved:?}"
            );

            r.world().resource_mut::<SphereSpawner>().remove = 200;
            r.world().resource_mut::<FrameBudget>().set(ROOMY).expect("a budget");
            let back = frames(&mut r, &mut k, 20);
            assert!(
                back.iter().all(|f| f.index == top && !f.unreachable),
                "{name}: a roomy budget again runs the most accurate point: {back:?}"
            );
            assert_runs(&mut r, &f.points[top].quality, &name);
            let compiled: u32 = loaded.iter().chain(&starved).chain(&back).map(|f| f.pipelines).sum();
            assert_eq!(compiled, 0, "{name}: pipelines created after the first 40 frames");
        }
    }

    /// On real frames, with a calibration and a budget where the noise of a
    /// shared two-core machine decides (twice a middle point's calibrated
    /// time; the same frames were seen to take 2× to 5× as long seconds
    /// after their calibration): the controller starts where its rule says
    /// and every move it makes over 40 + 300 frames, a step of 200 spheres
    /// and their removal is one its rules allow ([`check_rules`]); no frame
    /// after the first 40 creates a pipeline. Where it ends and how many
    /// frames fit is the machine's doing: `game bench budget` measures that.
    #[test]
    fn on_real_frames_the_controller_moves_only_as_its_rules_allow() {
        for ctx in engine_tests::adapters() {
            let name = ctx.describe();
            let options = CalibrationOptions {
                error_width: SIZE.0,
                spp: 2,
                frames: 8,
                candidates: ladder(),
                ..CalibrationOptions::new(&ctx, SIZE.0, SIZE.1)
            };
            let calibration = calibrate(
                &ctx,
                &options,
                &|w| {
                    spawn_default_scene(w);
                },
                &mut |_, _, _| {},
            )
            .expect("a calibration");
            assert_eq!(
                calibration.measured.len(),
                ladder().len(),
                "{name}: every candidate measured"
            );
            let f = &calibration.frontier;
            f.validate().expect("a valid frontier");
            for p in &f.points {
                assert!(
                    calibration.measured.contains(p),
                    "{name}: frontier points are measured ones"
                );
            }
            let table: Vec<String> = calibration
                .measured
                .iter()
                .map(|p| format!("{:.3} ms FLIP {:.4} {}", p.ms, p.flip, p.quality.label()))
                .collect();
            let budget = 2.0 * f.points[f.points.len() / 2].ms;
            let start = f
                .most_accurate_within(budget * Tuning::default().fill_down)
                .unwrap_or(0);
            let mut r = under_budget(&ctx, f, budget);
            let mut k = 0;
            let settle = frames(&mut r, &mut k, 40);
            let steady = frames(&mut r, &mut k, 300);
            r.world().resource_mut::<SphereSpawner>().spawn = 200;
            let loaded = frames(&mut r, &mut k, 120);
            r.world().resource_mut::<SphereSpawner>().remove = 200;
            let light = frames(&mut r, &mut k, 200);
            let trace: Vec<Frame> = [settle, steady.clone(), loaded, light].concat();

            let mut times: Vec<f64> = steady.iter().filter_map(|f| f.measured).collect();
            times.sort_by(f64::total_cmp);
            let within = times.iter().filter(|&&t| t <= 1.1 * budget).count() as f64 / times.len().max(1) as f64;
            eprintln!(
                "{name}: budget {budget:.3} ms over {table:#?}: started at {start}, steady median {:.3} ms, {:.0} % within 1.1× the budget, {} switches in all, ended at {}",
                times.get(times.len() / 2).copied().unwrap_or(f64::NAN),
                100.0 * within,
                trace.last().map_or(0, |f| f.switches),
                trace.last().map_or(0, |f| f.index)
            );
            assert_eq!(
                trace[0].index, start,
                "{name}: the first frame runs the point the budget chooses"
            );
            assert!(times.len() >= 100, "{name}: only {} of 300 frames timed", times.len());
            if let Err(e) = check_rules(&trace, budget, start) {
                panic!("{name}: budget {budget:.3} ms over {table:#?}: {e}");
            }
            let compiled: u32 = trace[40..].iter().map(|f| f.pipelines).sum();
            assert_eq!(compiled, 0, "{name}: pipelines created after the first 40 frames");
        }
    }
}

#[test]
fn without_timestamps_the_step_measures_wall_time_between_frames() {
    let mut world = bare_world();
    *world.resource_mut::<GpuTimings>() = GpuTimings::default(); // supported: false
    let f = frontier();
    world.insert_resource(f.clone());
    world.insert_resource(FrameBudget::new(10.0).expect("a budget"));
    // Frames 25 ms or more apart (a sleep is a lower bound) for a 10 ms budget.
    for frame in 0..8 {
        world.resource_mut::<FrameCount>().0 = frame;
        world.run_system_once(budget_step).expect("runs");
        std::thread::sleep(std::time::Duration::from_millis(25));
    }
    let status = world.resource::<BudgetStatus>().clone();
    assert_eq!(status.source, engine::budget::FrameTimeSource::CpuWall);
    assert!(status.last_ms.is_some_and(|ms| ms >= 25.0), "{status:?}");
    assert_eq!(
        status.index, 0,
        "25 ms frames push a 10 ms budget to the cheapest: {status:?}"
    );
    assert!(status.unreachable || status.switches >= 1, "{status:?}");
}
