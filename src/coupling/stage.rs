//! The stages of one coupled step, in execution order, and their accumulated wall times.
//!
//! 1. [`Stage::Fluid`]: fused stream–collide with forcing.
//! 2. [`Stage::Monitor`]: divergence check and field statistics (every `monitor.every` steps).
//! 3. [`Stage::Observe`]: the observer (recording, progress).

use std::time::Duration;

/// One stage of the step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Fused stream–collide sweep.
    Fluid,
    /// Divergence monitor and statistics.
    Monitor,
    /// Observer callbacks.
    Observe,
}

impl Stage {
    /// Every stage in execution order.
    pub const ALL: [Stage; 3] = [Stage::Fluid, Stage::Monitor, Stage::Observe];

    /// The stage's name in summaries (`fluid`, `monitor`, `observe`).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Fluid => "fluid",
            Stage::Monitor => "monitor",
            Stage::Observe => "observe",
        }
    }
}

/// Wall time accumulated per stage.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageTimings {
    totals: [Duration; 3],
}

impl StageTimings {
    /// Adds `d` to `stage`.
    pub fn add(&mut self, stage: Stage, d: Duration) {
        self.totals[stage as usize] += d;
    }

    /// Total wall time of `stage`.
    pub fn get(&self, stage: Stage) -> Duration {
        self.totals[stage as usize]
    }

    /// `(name, seconds)` for every stage, in execution order.
    pub fn seconds(&self) -> Vec<(&'static str, f64)> {
        Stage::ALL.iter().map(|s| (s.name(), self.get(*s).as_secs_f64())).collect()
    }
}
