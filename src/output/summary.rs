//! The run summary (JSON): how the run ended, what it cost, and the state it ended in (SI).

use serde::Serialize;

use crate::coupling::{ParticleState, RunReport};
use crate::output::RunWarning;
use crate::scenario::{Derived, Issue, Severity, Validated};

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
    /// Storage float of the populations (`f64`, `f32`).
    pub precision: String,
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

/// One particle at the end of the run (SI units).
#[derive(Clone, Debug, Serialize)]
pub struct ParticleSummary {
    /// Particle id.
    pub id: u32,
    /// Centre [m].
    pub position: [f64; 2],
    /// Velocity [m/s].
    pub velocity: [f64; 2],
    /// Angular velocity [rad/s].
    pub omega: f64,
    /// Hydrodynamic force [N/m].
    pub hydro_force: [f64; 2],
    /// Time of the first contact with a wall or another disk [s].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_contact: Option<f64>,
}

/// A fixed particle at the end of the run (SI units).
#[derive(Clone, Debug, Serialize)]
pub struct FixedSummary {
    /// Particle id.
    pub id: u32,
    /// Centre [m].
    pub position: [f64; 2],
    /// Hydrodynamic force [N/m].
    pub hydro_force: [f64; 2],
    /// Hydrodynamic torque [N·m/m].
    pub hydro_torque: f64,
}

/// A warning of the run: found at validation, or raised while it ran.
#[derive(Clone, Debug, Serialize)]
pub struct WarningSummary {
    /// `validation` (found before the run) or `run` (raised while it ran).
    pub origin: &'static str,
    /// Where, what, and the value (as validation reports issues).
    #[serde(flatten)]
    pub issue: Issue,
    /// Run-time warnings: `mach`, `overlap` or `ibm_unconverged`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kind: Option<&'static str>,
    /// Run-time warnings: how often it held (see [`RunWarning::count`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub count: Option<u64>,
    /// Run-time warnings: the step at which it first held.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_step: Option<u64>,
}

/// The particles at the end of the run.
#[derive(Clone, Debug, Serialize)]
pub struct ParticlesSummary {
    /// Number of particles.
    pub count: usize,
    /// DEM sub-steps per fluid step.
    pub substeps: u32,
    /// Fluid steps whose DEM had to search contacts every sub-step (a disk outran the step's
    /// contact skin; normally 0).
    pub full_search_steps: u64,
    /// Lattice cells covered at the last step.
    pub covered_cells: usize,
    /// Largest particle speed seen [m/s].
    pub peak_speed: f64,
    /// Sum of the hydrodynamic forces on all particles [N/m].
    pub total_hydro_force: [f64; 2],
    /// IBM iterations (IBM runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ibm: Option<IbmSummary>,
    /// Final state of each moving particle.
    pub moving: Vec<ParticleSummary>,
    /// Final hydrodynamic force on each fixed particle, when there are at most 32 of them
    /// (absent otherwise: a bed's total is `total_hydro_force`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub fixed: Vec<FixedSummary>,
}

/// IBM iteration statistics.
#[derive(Clone, Debug, Serialize)]
pub struct IbmSummary {
    /// Mean iterations per step.
    pub iterations_mean: f64,
    /// Most iterations in one step.
    pub iterations_max: u32,
    /// Steps in which some particle missed the tolerance.
    pub unconverged_steps: u64,
    /// Largest final marker slip (lattice velocity).
    pub residual_max: f64,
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
    /// Validation warnings, then the run-time ones (with their counts and first step).
    pub warnings: Vec<WarningSummary>,
    /// The particles, when the scene has any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub particles: Option<ParticlesSummary>,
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
                precision: v.derived.precision.clone(),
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
            warnings: v
                .warnings
                .iter()
                .map(|i| WarningSummary {
                    origin: "validation",
                    issue: i.clone(),
                    kind: None,
                    count: None,
                    first_step: None,
                })
                .collect(),
            particles: r.particles.as_ref().map(|p| ParticlesSummary {
                count: p.count,
                substeps: p.substeps,
                full_search_steps: p.full_search_steps,
                covered_cells: p.covered_cells,
                peak_speed: p.peak_speed,
                total_hydro_force: [p.total_hydro_force.x, p.total_hydro_force.y],
                ibm: p.ibm.map(|b| IbmSummary {
                    iterations_mean: b.iterations_mean,
                    iterations_max: b.iterations_max,
                    unconverged_steps: b.unconverged_steps,
                    residual_max: b.residual_max,
                }),
                moving: p
                    .moving
                    .iter()
                    .map(|s| ParticleSummary {
                        id: s.id,
                        position: [s.position.x, s.position.y],
                        velocity: [s.velocity.x, s.velocity.y],
                        omega: s.omega,
                        hydro_force: [s.hydro_force.x, s.hydro_force.y],
                        first_contact: s.first_contact,
                    })
                    .collect(),
                fixed: p.fixed.iter().map(fixed_summary).collect(),
            }),
        }
    }

    /// Adds the run-time warnings `run` after the validation's. An unconverged-IBM warning
    /// counts every step that missed the tolerance (the run's own count), not only the reported
    /// ones.
    pub fn with_run_warnings(mut self, run: &[RunWarning]) -> Self {
        let ibm_steps =
            self.particles.as_ref().and_then(|p| p.ibm.as_ref()).map(|b| b.unconverged_steps);
        for w in run {
            let count = match (w.kind, ibm_steps) {
                ("ibm_unconverged", Some(n)) => n.max(w.count),
                _ => w.count,
            };
            self.warnings.push(WarningSummary {
                origin: "run",
                issue: Issue {
                    pointer: w.pointer.into(),
                    severity: Severity::Warning,
                    message: w.message.clone(),
                    value: None,
                    allowed: None,
                },
                kind: Some(w.kind),
                count: Some(count),
                first_step: Some(w.first_step),
            });
        }
        self
    }
}

fn fixed_summary(s: &ParticleState) -> FixedSummary {
    FixedSummary {
        id: s.id,
        position: [s.position.x, s.position.y],
        hydro_force: [s.hydro_force.x, s.hydro_force.y],
        hydro_torque: s.hydro_torque,
    }
}
