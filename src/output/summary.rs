//! The run summary (JSON): how the run ended, what it cost, and the state it ended in (SI).

use serde::Serialize;

use crate::coupling::RunReport;
use crate::scenario::{Derived, Issue, Validated};

/// Lattice parameters of the run.
#[derive(Clone, Debug, Serialize)]
pub struct LatticeSummary {
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Lattice spacing [m].
    pub h: f64,
    /// Time step [s].
    pub dt: f64,
    /// Relaxation time.
    pub tau: f64,
    /// Largest Mach number seen at the last check (or estimated, if no check ran).
    pub mach_max: f64,
    /// Collision model.
    pub collision: String,
}

/// Fluid state at the end of the run (SI units).
#[derive(Clone, Debug, Serialize)]
pub struct FluidSummary {
    /// Volume-averaged velocity [m/s].
    pub mean_velocity: [f64; 2],
    /// Largest speed [m/s].
    pub max_speed: f64,
    /// Relative mass change since the start.
    pub mass_drift: f64,
    /// Lattice density range (ρ/ρ₀).
    pub density_range: [f64; 2],
}

/// The run summary written by `slurry run --summary`.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// `completed`, `stopped`, `diverged` or `failed`.
    pub status: String,
    /// Why the run did not complete (absent when it did).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Steps completed.
    pub steps: u64,
    /// Steps requested.
    pub steps_requested: u64,
    /// Simulated time [s].
    pub sim_time: f64,
    /// Wall time [s].
    pub wall_time: f64,
    /// Million lattice updates per second.
    pub mlups: f64,
    /// Lattice parameters.
    pub lattice: LatticeSummary,
    /// Final fluid state.
    pub fluid: FluidSummary,
    /// Wall time per stage [s].
    pub stage_times: serde_json::Map<String, serde_json::Value>,
    /// Everything derived at validation.
    pub derived: Derived,
    /// Validation warnings.
    pub warnings: Vec<Issue>,
}

impl RunSummary {
    /// Summarises a finished run of a validated scenario.
    pub fn new(v: &Validated, r: &RunReport) -> Self {
        let u = &v.units;
        let s = &r.final_stats;
        let stage_times = r
            .timings
            .seconds()
            .into_iter()
            .map(|(k, t)| (k.to_string(), serde_json::json!(t)))
            .collect();
        RunSummary {
            status: r.status.name().into(),
            reason: r.status.reason(),
            steps: r.steps,
            steps_requested: v.derived.steps,
            sim_time: r.sim_time,
            wall_time: r.wall_time,
            mlups: r.mlups,
            lattice: LatticeSummary {
                nx: v.derived.nx,
                ny: v.derived.ny,
                h: u.h,
                dt: u.dt,
                tau: v.derived.tau,
                mach_max: s.max_mach(),
                collision: v.derived.collision.clone(),
            },
            fluid: FluidSummary {
                mean_velocity: [
                    u.velocity_to_si(s.mean_velocity[0]),
                    u.velocity_to_si(s.mean_velocity[1]),
                ],
                max_speed: u.velocity_to_si(s.max_speed),
                mass_drift: r.mass_drift,
                density_range: s.density_range,
            },
            stage_times,
            derived: v.derived.clone(),
            warnings: v.warnings.clone(),
        }
    }
}
