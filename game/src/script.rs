//! A scripted session for tests and demos (`--script "wait 5; spawn; screenshot; quit"`):
//! each step is a key's [`Command`] (sent through the same handler as the
//! key), a window action (resize, minimise, restore) or a wait in event-loop
//! iterations.

use crate::controls::Command;

/// One step of a script.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// A key's command.
    Command(Command),
    /// Resize the window to `w × h` physical pixels (0 × 0 included).
    Resize(u32, u32),
    /// Minimise the window.
    Minimize,
    /// Restore it.
    Restore,
    /// Let this many event-loop iterations pass.
    Wait(u32),
}

/// A parsed script (one command-line value).
#[derive(Debug, Clone, PartialEq)]
pub struct Script(pub Vec<Step>);

/// Parses `;`-separated steps.
pub fn parse(text: &str) -> Result<Vec<Step>, String> {
    text.split(';')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|step| {
            let mut words = step.split_whitespace();
            let head = words.next().unwrap_or_default();
            let arg = words.next();
            let step = match (head, arg) {
                ("wait", Some(n)) => Step::Wait(n.parse().map_err(|e| format!("`{step}`: {e}"))?),
                ("resize", Some(size)) => {
                    let (w, h) = size
                        .split_once('x')
                        .ok_or_else(|| format!("`{step}`: write the size as WIDTHxHEIGHT"))?;
                    let parse = |v: &str| v.parse::<u32>().map_err(|e| format!("`{step}`: {e}"));
                    let (w, h) = (parse(w)?, parse(h)?);
                    if w > 16384 || h > 16384 {
                        return Err(format!("`{step}`: at most 16384 × 16384"));
                    }
                    Step::Resize(w, h)
                }
                ("minimize", None) => Step::Minimize,
                ("restore", None) => Step::Restore,
                ("pause", None) => Step::Command(Command::TogglePause),
                ("step", None) => Step::Command(Command::StepFrame),
                ("screenshot", None) => Step::Command(Command::Screenshot),
                ("quit", None) => Step::Command(Command::Quit),
                ("fullscreen", None) => Step::Command(Command::ToggleFullscreen),
                ("panel", None) => Step::Command(Command::TogglePanel),
                ("reset-camera", None) => Step::Command(Command::ResetCamera),
                ("spawn", None) => Step::Command(Command::SpawnSphere),
                ("remove", None) => Step::Command(Command::RemoveSphere),
                _ => {
                    return Err(format!(
                        "unknown script step `{step}` (use wait N, resize WxH, minimize, restore, pause, step, \
                         screenshot, quit, fullscreen, panel, reset-camera, spawn, remove)"
                    ));
                }
            };
            Ok(step)
        })
        .collect()
}

/// Runs steps one at a time as the event loop turns.
#[derive(Debug, Default)]
pub struct ScriptRunner {
    steps: std::collections::VecDeque<Step>,
    waiting: u32,
}

impl ScriptRunner {
    /// A runner over `steps`.
    pub fn new(steps: Vec<Step>) -> Self {
        Self {
            steps: steps.into(),
            waiting: 0,
        }
    }

    /// The next step due this iteration, if any (waits are consumed here).
    pub fn next(&mut self) -> Option<Step> {
        if self.waiting > 0 {
            self.waiting -= 1;
            return None;
        }
        match self.steps.pop_front()? {
            Step::Wait(n) => {
                self.waiting = n.saturating_sub(1);
                None
            }
            step => Some(step),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_step_and_rejects_nonsense() {
        let steps =
            parse("wait 3; resize 0x0; resize 640x480; minimize; restore; spawn; remove; panel; screenshot; quit")
                .unwrap_or_default();
        assert_eq!(
            steps,
            vec![
                Step::Wait(3),
                Step::Resize(0, 0),
                Step::Resize(640, 480),
                Step::Minimize,
                Step::Restore,
                Step::Command(Command::SpawnSphere),
                Step::Command(Command::RemoveSphere),
                Step::Command(Command::TogglePanel),
                Step::Command(Command::Screenshot),
                Step::Command(Command::Quit),
            ]
        );
        for bad in ["jump", "wait", "wait x", "resize 10", "resize 10x", "resize 99999x1"] {
            assert!(parse(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn waits_take_that_many_iterations() {
        let mut r = ScriptRunner::new(vec![Step::Command(Command::SpawnSphere), Step::Wait(3), Step::Minimize]);
        assert_eq!(r.next(), Some(Step::Command(Command::SpawnSphere)));
        assert_eq!(r.next(), None);
        assert_eq!(r.next(), None);
        assert_eq!(r.next(), None);
        assert_eq!(r.next(), Some(Step::Minimize));
        assert_eq!(r.next(), None);
    }
}
