//! The controller's decisions, free of the ECS and the GPU so that a test can
//! drive it with any sequence of frame times: [`Controller::observe`] takes
//! one measured frame and says whether to move along the frontier.
//!
//! Its rules, in the frontier's terms (points cheapest first):
//!
//! * **Down** when the median of the last [`Tuning::down_after`] frames is
//!   over the budget (a step in load), or the [`Tuning::quantile`] of the
//!   last [`Tuning::window`] frames is (a point whose frames often miss). It
//!   jumps to the most accurate point predicted within [`Tuning::fill_down`]
//!   of the budget (or the cheapest). A prediction from the time measured
//!   here takes the larger of two models: every point scaled alike (the
//!   calibrated ratio) and every point burdened alike (the calibrated
//!   difference added), so it errs on the dear side either way.
//! * **Up** when the quantile of at least [`Tuning::up_after`] frames, scaled
//!   to the next point, is within [`Tuning::fill_up`] of the budget: to the
//!   most accurate point predicted to fit there. Frame times are judged by a
//!   high quantile, not their mean, because a budget is about the frames that
//!   miss: on a noisy adapter the controller chooses a cheaper point. The hysteresis is the gap
//!   between that fill (85 %) and the budget itself, where the controller
//!   steps down: a point measured anywhere in between is kept.
//! * **Back-off**: a point the controller left is barred from climbing back
//!   for [`Tuning::backoff_frames`]; one it had to leave soon after stepping
//!   up to it is barred for [`Tuning::backoff_frames`], doubled for each such retreat
//!   in a row, so a point that mispredicts is not retried every second.
//! * Measurements of frames drawn before the last switch are ignored (GPU
//!   timestamps arrive a few frames late), and so are the first
//!   [`Tuning::warm_up`] of all and the first [`Tuning::after_switch`] after each switch.

use std::collections::VecDeque;

use super::frontier::Frontier;

/// The controller's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuning {
    /// Frames over budget (their median) before stepping down.
    pub down_after: usize,
    /// Frames of room before stepping up, and the least frames the quantile is taken over.
    pub up_after: usize,
    /// Frames kept per point for the quantile.
    pub window: usize,
    /// The quantile of the kept frames that must fit: with 0.9, nine frames
    /// in ten are within the budget by the controller's own measure.
    pub quantile: f64,
    /// Stepping down, the chosen point's predicted time is at most this fraction of the budget.
    pub fill_down: f64,
    /// Stepping up, the chosen point's predicted time is at most this fraction of the budget.
    pub fill_up: f64,
    /// Frames a point is barred after a retreat from it, doubled per retreat in a row.
    pub backoff_frames: u64,
    /// A stay at a point longer than this many frames makes a later retreat a
    /// change of load, not a misprediction: its back-off starts over.
    pub settled_frames: u64,
    /// Measurements ignored when the controller starts: the first frames
    /// create pipelines and targets and fill caches.
    pub warm_up: u32,
    /// Measurements ignored after each switch (new targets, first touches).
    pub after_switch: u32,
}

impl Default for Tuning {
    fn default() -> Self {
        Self {
            down_after: 5,
            up_after: 12,
            window: 24,
            quantile: 0.9,
            fill_down: 0.85,
            fill_up: 0.85,
            backoff_frames: 120,
            settled_frames: 600,
            warm_up: 10,
            after_switch: 2,
        }
    }
}

/// What [`Controller::observe`] decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Keep the current point.
    Stay,
    /// Move to point `to`.
    Switch {
        /// The point left.
        from: usize,
        /// The point chosen.
        to: usize,
    },
    /// Even the cheapest point is over budget: said once, until it fits again.
    Unreachable,
}

/// The controller's state.
#[derive(Debug, Clone)]
pub struct Controller {
    tuning: Tuning,
    budget_ms: f64,
    index: usize,
    /// The frame from which the current point is drawn.
    since: u64,
    /// Measured times of frames drawn at the current point, newest last.
    recent: VecDeque<f64>,
    /// Per point: barred until this frame.
    barred_until: Vec<u64>,
    /// Per point: retreats from it in a row.
    retreats: Vec<u32>,
    switches: u64,
    unreachable: bool,
    /// Measurements still to ignore.
    skip: u32,
    /// Whether the current point was reached by stepping up (a quick
    /// retreat from it is then a misprediction).
    entered_up: bool,
}

/// The time point `to` is predicted to take when point `from` takes
/// `measured`: the larger of the calibrated ratio applied to it (a load that
/// scales every point alike) and the calibrated difference added to it (a
/// load that costs every point the same), so a prediction errs on the dear side.
fn predict(points: &[super::frontier::FrontierPoint], from: usize, to: usize, measured: f64) -> f64 {
    let (a, b) = (points[from].ms, points[to].ms);
    (measured * b / a).max(measured + (b - a))
}

/// The median of `values` (0 for none).
fn median(values: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The `q` quantile of `values`, nearest rank (0 for none).
fn quantile(values: impl Iterator<Item = f64>, q: f64) -> f64 {
    let mut v: Vec<f64> = values.collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize]
}

impl Controller {
    /// A controller over `frontier` for `budget_ms`, starting at the most
    /// accurate point whose calibrated time fits [`Tuning::fill_down`] of the
    /// budget (the cheapest when none does), from frame `frame`.
    pub fn new(frontier: &Frontier, budget_ms: f64, frame: u64, tuning: Tuning) -> Self {
        let n = frontier.points.len();
        Self {
            tuning,
            budget_ms,
            index: frontier.most_accurate_within(budget_ms * tuning.fill_down).unwrap_or(0),
            since: frame,
            recent: VecDeque::new(),
            barred_until: vec![0; n],
            retreats: vec![0; n],
            switches: 0,
            unreachable: false,
            skip: tuning.warm_up,
            entered_up: false,
        }
    }

    /// The point in use.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Switches so far.
    pub fn switches(&self) -> u64 {
        self.switches
    }

    /// Whether the cheapest point is over budget.
    pub fn unreachable(&self) -> bool {
        self.unreachable
    }

    /// The budget, milliseconds.
    pub fn budget_ms(&self) -> f64 {
        self.budget_ms
    }

    /// The median of the frames measured at the current point, fixed work
    /// excluded, if any.
    pub fn recent_ms(&self) -> Option<f64> {
        (!self.recent.is_empty()).then(|| median(self.recent.iter().copied()))
    }

    /// A new budget from frame `frame` on: the bars are lifted and the point
    /// re-chosen at once, the most accurate one predicted to fit
    /// [`Tuning::fill_down`] of it under the load measured so far (the
    /// calibrated times before any frame is measured).
    pub fn set_budget(&mut self, frontier: &Frontier, budget_ms: f64, frame: u64) -> Step {
        if budget_ms == self.budget_ms || frontier.points.len() != self.barred_until.len() {
            return Step::Stay;
        }
        let measured = self.recent_ms();
        let here = self.index;
        self.budget_ms = budget_ms;
        self.barred_until.fill(0);
        self.retreats.fill(0);
        self.unreachable = false;
        let fits = |i: usize| {
            let t = measured.map_or(frontier.points[i].ms, |m| predict(&frontier.points, here, i, m));
            t <= budget_ms * self.tuning.fill_down
        };
        let to = (0..frontier.points.len()).rev().find(|&i| fits(i)).unwrap_or(0);
        if to == self.index {
            Step::Stay
        } else {
            self.switch(self.index, to, frame)
        }
    }

    /// Takes the time `ms` of frame `measured` (drawn at some earlier frame),
    /// of which `fixed_ms` is work no knob changes (the window's overlay);
    /// `frame` is the frame about to be drawn. Returns the decision; on a
    /// switch the new point is drawn from `frame` on. The knobs' share of
    /// the frame is judged against the budget less the fixed work.
    pub fn observe(&mut self, frontier: &Frontier, frame: u64, measured: u64, ms: f64, fixed_ms: f64) -> Step {
        let fixed = if fixed_ms.is_finite() {
            fixed_ms.clamp(0.0, ms.max(0.0))
        } else {
            0.0
        };
        let ms = ms - fixed;
        if measured < self.since || !ms.is_finite() || ms < 0.0 || frontier.points.len() != self.barred_until.len() {
            return Step::Stay;
        }
        if self.skip > 0 {
            self.skip -= 1;
            return Step::Stay;
        }
        let window = self.tuning.window.max(self.tuning.up_after).max(self.tuning.down_after);
        self.recent.push_back(ms);
        while self.recent.len() > window {
            self.recent.pop_front();
        }
        let points = &frontier.points;
        let budget = self.budget_ms - fixed;
        let n = self.recent.len();
        // The last few frames' median reacts to a step in load; the quantile
        // of the kept frames to a point whose frames often miss.
        let fast = median(self.recent.iter().rev().take(self.tuning.down_after).copied());
        let spread = (n >= self.tuning.up_after).then(|| quantile(self.recent.iter().copied(), self.tuning.quantile));
        let over = n >= self.tuning.down_after && (fast > budget || spread.is_some_and(|q| q > budget));
        if over {
            let measured = fast.max(spread.unwrap_or(0.0));
            let to = (0..self.index)
                .rev()
                .find(|&i| predict(points, self.index, i, measured) <= budget * self.tuning.fill_down)
                .unwrap_or(0);
            if to == self.index {
                if self.unreachable {
                    return Step::Stay;
                }
                self.unreachable = true;
                return Step::Unreachable;
            }
            // A short stay was a misprediction: bar the point for longer each time.
            let from = self.index;
            let stayed = frame.saturating_sub(self.since);
            self.retreats[from] = if self.entered_up && stayed < self.tuning.settled_frames {
                self.retreats[from] + 1
            } else {
                1
            };
            let bar = self.tuning.backoff_frames << self.retreats[from].min(6).saturating_sub(1);
            for b in &mut self.barred_until[from..] {
                *b = (*b).max(frame + bar);
            }
            return self.switch(from, to, frame);
        }
        if self.unreachable && !over {
            self.unreachable = false;
        }
        if let Some(spread) = spread
            && self.index + 1 < points.len()
        {
            let from = self.index;
            let fits = |i: usize| {
                predict(points, from, i, spread) <= budget * self.tuning.fill_up && frame >= self.barred_until[i]
            };
            let mut to = self.index;
            while to + 1 < points.len() && fits(to + 1) {
                to += 1;
            }
            if to > self.index {
                return self.switch(self.index, to, frame);
            }
        }
        Step::Stay
    }

    fn switch(&mut self, from: usize, to: usize, frame: u64) -> Step {
        self.index = to;
        self.since = frame;
        self.recent.clear();
        self.skip = self.tuning.after_switch;
        self.entered_up = to > from;
        self.switches += 1;
        if to < from {
            self.unreachable = false;
        }
        Step::Switch { from, to }
    }
}
