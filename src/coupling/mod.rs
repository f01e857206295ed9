//! The time loop: one [`Simulation`] owns the solvers, runs the stages of each step in their
//! documented order ([`stage`]), checks for divergence, and reports to an [`Observer`].

pub mod observer;
pub mod stage;

use std::time::{Duration, Instant};

pub use observer::{Control, FnObserver, Frame, NullObserver, Observer};
pub use stage::{Stage, StageTimings};

use crate::lbm::{FieldStats, LbmError, LbmSolver, MonitorLimits};
use crate::units::UnitSystem;

/// How often and how strictly the run is watched.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MonitorConfig {
    /// Steps between divergence checks (≥ 1, default 100).
    pub every: u64,
    /// Admissible ranges.
    pub limits: MonitorLimits,
}

impl Default for MonitorConfig {
    fn default() -> Self {
        MonitorConfig { every: 100, limits: MonitorLimits::default() }
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum RunStatus {
    /// All requested steps done.
    Completed,
    /// The observer asked to stop (cancellation).
    Stopped,
    /// The monitor found the run diverging; the state after `step` was not reported.
    Diverged(LbmError),
    /// The observer failed.
    Failed(String),
}

impl RunStatus {
    /// Short name (`completed`, `stopped`, `diverged`, `failed`).
    pub fn name(&self) -> &'static str {
        match self {
            RunStatus::Completed => "completed",
            RunStatus::Stopped => "stopped",
            RunStatus::Diverged(_) => "diverged",
            RunStatus::Failed(_) => "failed",
        }
    }

    /// Why the run did not complete, if it did not.
    pub fn reason(&self) -> Option<String> {
        match self {
            RunStatus::Completed => None,
            RunStatus::Stopped => Some("stopped by request".into()),
            RunStatus::Diverged(e) => Some(e.to_string()),
            RunStatus::Failed(m) => Some(m.clone()),
        }
    }
}

/// What a run reports when it ends.
#[derive(Clone, Debug)]
pub struct RunReport {
    /// How it ended.
    pub status: RunStatus,
    /// Steps completed.
    pub steps: u64,
    /// Simulated time [s].
    pub sim_time: f64,
    /// Wall time of the loop [s].
    pub wall_time: f64,
    /// Million lattice-cell updates per second of wall time.
    pub mlups: f64,
    /// Field statistics at the last healthy check (lattice units).
    pub final_stats: FieldStats,
    /// Relative mass change since the start, `(M − M₀)/M₀`.
    pub mass_drift: f64,
    /// Wall time per stage.
    pub timings: StageTimings,
}

/// A runnable simulation: the fluid, its scales and its schedule.
pub struct Simulation {
    fluid: LbmSolver<f64>,
    units: UnitSystem,
    total_steps: u64,
    monitor: MonitorConfig,
    observe_every: u64,
    timings: StageTimings,
    initial_mass: f64,
    last_stats: FieldStats,
}

impl Simulation {
    /// A simulation of `total_steps` steps of `fluid`, observed every `observe_every` steps.
    pub fn new(
        fluid: LbmSolver<f64>,
        units: UnitSystem,
        total_steps: u64,
        monitor: MonitorConfig,
        observe_every: u64,
    ) -> Self {
        let (stats, _) = fluid.scan(&monitor.limits);
        Simulation {
            fluid,
            units,
            total_steps,
            monitor: MonitorConfig { every: monitor.every.max(1), ..monitor },
            observe_every: observe_every.max(1),
            timings: StageTimings::default(),
            initial_mass: stats.mass,
            last_stats: stats,
        }
    }

    /// The fluid solver.
    pub fn fluid(&self) -> &LbmSolver<f64> {
        &self.fluid
    }

    /// The unit scales.
    pub fn units(&self) -> &UnitSystem {
        &self.units
    }

    /// Steps the run will take in all.
    pub fn total_steps(&self) -> u64 {
        self.total_steps
    }

    /// Runs every remaining step, reporting to `observer`.
    pub fn run<O: Observer>(&mut self, observer: &mut O) -> RunReport {
        let start = Instant::now();
        let first_step = self.fluid.steps();
        let status = self.run_loop(observer);
        let wall = start.elapsed().as_secs_f64();
        let steps = self.fluid.steps();
        let cells = (self.fluid.params().nx * self.fluid.params().ny) as f64;
        let done = (steps - first_step) as f64;
        RunReport {
            status,
            steps,
            sim_time: steps as f64 * self.units.dt,
            wall_time: wall,
            mlups: if wall > 0.0 { cells * done / wall / 1e6 } else { 0.0 },
            final_stats: self.last_stats,
            mass_drift: (self.last_stats.mass - self.initial_mass) / self.initial_mass,
            timings: self.timings.clone(),
        }
    }

    fn run_loop<O: Observer>(&mut self, observer: &mut O) -> RunStatus {
        while self.fluid.steps() < self.total_steps {
            let t0 = Instant::now();
            self.fluid.step();
            let t1 = Instant::now();
            self.timings.add(Stage::Fluid, t1 - t0);
            let step = self.fluid.steps();
            let last = step == self.total_steps;
            let mut stats = None;
            if step % self.monitor.every == 0 || last {
                let checked = self.fluid.check(&self.monitor.limits);
                self.timings.add(Stage::Monitor, t1.elapsed());
                match checked {
                    Ok(s) => {
                        self.last_stats = s;
                        stats = Some(s);
                    }
                    Err(e) => return RunStatus::Diverged(e),
                }
            }
            if step % self.observe_every == 0 || last {
                let t2 = Instant::now();
                let frame = Frame {
                    step,
                    sim_time: step as f64 * self.units.dt,
                    dt: self.units.dt,
                    units: &self.units,
                    fluid: &self.fluid,
                    stats: stats.as_ref(),
                    timings: &self.timings,
                };
                let r = observer.observe(&frame);
                self.timings.add(Stage::Observe, t2.elapsed());
                match r {
                    Ok(Control::Continue) => {}
                    Ok(Control::Stop) => return RunStatus::Stopped,
                    Err(e) => return RunStatus::Failed(format!("observer failed: {e}")),
                }
            }
        }
        RunStatus::Completed
    }

    /// Wall time per stage so far.
    pub fn timings(&self) -> &StageTimings {
        &self.timings
    }

    /// Total time spent in the loop's stages.
    pub fn busy_time(&self) -> Duration {
        Stage::ALL.iter().map(|s| self.timings.get(*s)).sum()
    }
}
