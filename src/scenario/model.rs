//! The validated scenario: typed values in lattice units (with their SI scales), what the
//! solvers and the recording are built from. Only [`super::validate`] makes them.

use serde::Serialize;

use super::issue::Issue;
use super::plan::OutputPlan;
use super::schema::ScenarioFile;
use crate::coupling::{Coupling, MonitorConfig};
use crate::dem::{ContactModel, Disk};
use crate::lbm::{FluidParams, Precision};
use crate::math::Vec2;
use crate::units::UnitSystem;

/// Limits set by whoever runs scenarios (the CLI or the service), not by the scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValidationLimits {
    /// Largest lattice memory accepted [bytes] (default 4 GiB).
    pub max_lattice_bytes: u64,
    /// Largest number of steps accepted (default 10⁹).
    pub max_steps: u64,
    /// Largest number of disks accepted, generators expanded (default 100 000).
    pub max_particles: u64,
    /// Largest recording accepted, uncompressed [bytes] (default 64 GiB).
    pub max_recording_bytes: u64,
}

impl Default for ValidationLimits {
    fn default() -> Self {
        ValidationLimits {
            max_lattice_bytes: 4 << 30,
            max_steps: 1_000_000_000,
            max_particles: 100_000,
            max_recording_bytes: 64 << 30,
        }
    }
}

/// Parameters derived from the scenario, in SI and lattice units.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Derived {
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Lattice spacing [m].
    pub h: f64,
    /// Time step [s].
    pub dt: f64,
    /// Relaxation time (dimensionless).
    pub tau: f64,
    /// Kinematic viscosity in lattice units `ν Δt/h²`.
    pub nu_lattice: f64,
    /// Peak speed used for the estimates [m/s].
    pub peak_velocity: f64,
    /// Whether `peak_velocity` was given (`true`) or estimated.
    pub peak_velocity_given: bool,
    /// Lattice Mach number of the peak speed.
    pub mach_max: f64,
    /// Cell Reynolds number `u h/ν` of the peak speed.
    pub cell_reynolds: f64,
    /// Reynolds number of the peak speed on the domain's smaller side.
    pub domain_reynolds: f64,
    /// Steps to run.
    pub steps: u64,
    /// Collision model name.
    pub collision: String,
    /// Storage float of the populations (`f64`, `f32`).
    pub precision: String,
    /// Body force in lattice units.
    pub body_force_lattice: [f64; 2],
    /// Lattice memory [bytes]: the population buffers (one streamed in place, two with a
    /// pressure outlet) in the storage precision, plus the solid map of IMB or the force
    /// field of IBM when the scene has particles.
    pub lattice_bytes: u64,
}

impl Derived {
    /// Cell updates the run asks for: cells × steps (saturating).
    pub fn cell_updates(&self) -> u64 {
        (self.nx as u64).saturating_mul(self.ny as u64).saturating_mul(self.steps)
    }
}

/// When a run writes a checkpoint (scenario keys `checkpoint.every`, `checkpoint.interval_s`):
/// after every `every` steps, or after the first step at least `interval_s` seconds of wall
/// time after the last checkpoint, whichever comes first; neither: the caller's default.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CheckpointPlan {
    /// Steps between checkpoints (≥ 1).
    pub every: Option<u64>,
    /// Wall time between checkpoints [s] (> 0).
    pub interval_s: Option<f64>,
}

impl CheckpointPlan {
    /// Wall time between checkpoints when a caller wants them and the scenario does not say
    /// when: 60 s (`run --checkpoint`, the service's jobs).
    pub const DEFAULT_INTERVAL_S: f64 = 60.0;

    /// Whether this plan asks for any checkpoint.
    pub fn is_set(&self) -> bool {
        self.every.is_some() || self.interval_s.is_some()
    }

    /// This plan, or one every [`CheckpointPlan::DEFAULT_INTERVAL_S`] if it asks for none.
    pub fn or_default_interval(self) -> Self {
        if self.is_set() {
            self
        } else {
            CheckpointPlan { interval_s: Some(Self::DEFAULT_INTERVAL_S), ..self }
        }
    }
}

/// A validated scenario, ready to build.
#[derive(Clone, Debug)]
pub struct Validated {
    /// The accepted wire form (with defaults filled in).
    pub file: ScenarioFile,
    /// Unit scales.
    pub units: UnitSystem,
    /// Fluid parameters (lattice units).
    pub fluid: FluidParams,
    /// Storage float of the populations (default f64).
    pub precision: Precision,
    /// Initial velocity field rule (lattice units).
    pub initial: InitialState,
    /// Monitor settings.
    pub monitor: MonitorConfig,
    /// When the run saves its state (none unless the scenario or the caller asks).
    pub checkpoint: CheckpointPlan,
    /// Steps between frames.
    pub observe_every: u64,
    /// What the run records.
    pub output: OutputPlan,
    /// Derived parameters.
    pub derived: Derived,
    /// Warnings (the scenario is valid).
    pub warnings: Vec<Issue>,
    /// The disks and their coupling, when the scene has any.
    pub particles: Option<ParticlesConfig>,
}

impl Validated {
    /// Whether some disk moves (is not fixed).
    pub fn has_moving_particles(&self) -> bool {
        self.particles.as_ref().is_some_and(|p| p.disks.iter().any(|d| !d.fixed))
    }

    /// The coupling of the disks, when the scene has any.
    pub fn coupling(&self) -> Option<&Coupling> {
        self.particles.as_ref().map(|p| &p.coupling)
    }
}

/// Validated particle settings (SI units).
#[derive(Clone, Debug, PartialEq)]
pub struct ParticlesConfig {
    /// Every disk, generators expanded, in order.
    pub disks: Vec<Disk>,
    /// Contact law.
    pub contact: ContactModel,
    /// DEM sub-steps per fluid step, if fixed by the scenario.
    pub substeps: Option<u32>,
    /// Gravity [m/s²].
    pub gravity: Vec2,
    /// Global damping [1/s].
    pub global_damping: f64,
    /// How the disks are coupled to the fluid.
    pub coupling: Coupling,
}

/// The initial fluid state, in lattice units.
#[derive(Clone, Debug, PartialEq)]
pub enum InitialState {
    /// Rest at density 1.
    Rest,
    /// Uniform velocity.
    Uniform([f64; 2]),
    /// Poiseuille profile `u = a/(2ν) s (H − s)` along `axis` (0 = x), across `H` cells.
    Poiseuille {
        /// Flow direction (0 = x, 1 = y).
        axis: usize,
        /// Lattice acceleration along the axis.
        accel: f64,
        /// Lattice viscosity.
        nu: f64,
        /// Channel width in cells.
        width: usize,
    },
    /// Doubly periodic shear layer (Minion & Brown 1997).
    ShearLayer {
        /// Lattice speed `U`.
        speed: f64,
        /// Thickness as a fraction of the height.
        thickness: f64,
        /// Transverse perturbation as a fraction of `U`.
        perturbation: f64,
        /// Cells along x.
        nx: usize,
        /// Cells along y.
        ny: usize,
    },
}

impl InitialState {
    /// `(ρ, u_x, u_y)` of cell `(x, y)`.
    pub fn at(&self, x: usize, y: usize) -> (f64, f64, f64) {
        match *self {
            InitialState::Rest => (1.0, 0.0, 0.0),
            InitialState::Uniform([ux, uy]) => (1.0, ux, uy),
            InitialState::Poiseuille { axis, accel, nu, width } => {
                let s = if axis == 0 { y } else { x } as f64 + 0.5;
                let u = accel / (2.0 * nu) * s * (width as f64 - s);
                if axis == 0 { (1.0, u, 0.0) } else { (1.0, 0.0, u) }
            }
            InitialState::ShearLayer { speed, thickness, perturbation, nx, ny } => {
                let yy = (y as f64 + 0.5) / ny as f64;
                let xx = (x as f64 + 0.5) / nx as f64;
                let ux = if yy <= 0.5 {
                    speed * ((yy - 0.25) / thickness).tanh()
                } else {
                    speed * ((0.75 - yy) / thickness).tanh()
                };
                let uy = perturbation * speed * (2.0 * std::f64::consts::PI * xx).sin();
                (1.0, ux, uy)
            }
        }
    }
}
