//! The stages of one coupled step, in execution order, and their accumulated wall times.
//!
//! 1. [`Stage::MapSolids`]: particle geometry → covered cells (skipped for fixed particles
//!    after the first step, and for scenes without particles).
//! 2. [`Stage::Fluid`]: fused stream–collide with forcing; covered cells collide as
//!    partially saturated cells.
//! 3. [`Stage::HydroForces`]: per-cell forces reduced to a force and torque per particle.
//! 4. [`Stage::Dem`]: DEM sub-steps with the hydrodynamic forces held fixed (skipped when every
//!    particle is fixed).
//! 5. [`Stage::Monitor`]: divergence check and field statistics (every `monitor.every` steps).
//! 6. [`Stage::Observe`]: the observer (recording, progress).

use std::time::Duration;

/// One stage of the step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Particle geometry mapped onto the lattice.
    MapSolids,
    /// Fused stream–collide sweep.
    Fluid,
    /// Hydrodynamic force and torque per particle.
    HydroForces,
    /// DEM sub-steps.
    Dem,
    /// Divergence monitor and statistics.
    Monitor,
    /// Observer callbacks.
    Observe,
}

impl Stage {
    /// Every stage in execution order.
    pub const ALL: [Stage; 6] = [
        Stage::MapSolids,
        Stage::Fluid,
        Stage::HydroForces,
        Stage::Dem,
        Stage::Monitor,
        Stage::Observe,
    ];

    /// The stage's name in summaries (`fluid`, `monitor`, `observe`).
    pub fn name(self) -> &'static str {
        match self {
            Stage::MapSolids => "map_solids",
            Stage::Fluid => "fluid",
            Stage::HydroForces => "hydro_forces",
            Stage::Dem => "dem",
            Stage::Monitor => "monitor",
            Stage::Observe => "observe",
        }
    }
}

/// Wall time accumulated per stage.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageTimings {
    totals: [Duration; 6],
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

    /// Saves or restores the totals in nanoseconds ([`crate::state`]), so a resumed run's
    /// stage times cover the whole run.
    pub fn visit_state(&mut self, v: &mut dyn crate::state::Visit) {
        let mut ns: Vec<u64> =
            self.totals.iter().map(|d| d.as_nanos().min(u128::from(u64::MAX)) as u64).collect();
        v.u64s("timings.stage_ns", &mut ns);
        if v.restoring() {
            for (t, n) in self.totals.iter_mut().zip(ns) {
                *t = Duration::from_nanos(n);
            }
        }
    }

    /// `(name, seconds)` for every stage, in execution order.
    pub fn seconds(&self) -> Vec<(&'static str, f64)> {
        Stage::ALL.iter().map(|s| (s.name(), self.get(*s).as_secs_f64())).collect()
    }
}
