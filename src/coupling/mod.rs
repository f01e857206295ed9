//! The time loop: one [`Simulation`] owns the solvers, runs the stages of each step in their
//! documented order ([`stage`]), checks for divergence, and reports to an [`Observer`].

pub mod ibm_phase;
mod method;
pub mod observer;
pub mod stage;

use std::time::Instant;

pub use method::{Coupling, FixedBoundary, IbmConfig};
pub use observer::{Control, FnObserver, Frame, NullObserver, Observer, ObserverFailure};
pub use stage::{Stage, StageTimings};

use crate::dem::{DemError, DemSolver};
pub use ibm_phase::{IbmCoupling, InternalMass, ParticleUpdate};

use crate::imb::DiskGeometry;
use crate::lbm::{FieldStats, Fluid, FluidParams, LbmError, MonitorLimits, Solids};
use crate::math::{Vec2, visit_vec2s};
use crate::state::{Restorer, Saver, State, StateError, Visit};
use crate::units::UnitSystem;
use method::{Method, alternation, runaway_hint};

/// Whether any of a scene's disks moves (then the coupling runs every step).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Motion {
    /// Every disk is fixed: a bed, whose forces only observers read.
    AllFixed,
    /// Some disk moves.
    SomeMoving,
}

/// Where the solid cells of an IMB coupling stand.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Solid {
    /// Not mapped yet.
    Unmapped,
    /// Mapped; the fluid does not hold these cells yet.
    Mapped,
    /// Mapped, and the fluid holds the current cells.
    OnLattice,
}

/// The particles of a run and their coupling to the fluid.
#[derive(Clone, Debug)]
pub struct ParticlePhase {
    dem: DemSolver,
    coupling: Coupling,
    method: Method,
    substeps: u32,
    motion: Motion,
    solid: Solid,
    exchange: Vec<[f64; 2]>,
    /// The fixed disks' walls, when they are walls of interpolated bounce-back (placed on the
    /// first step).
    walls: Option<crate::imb::DiskWalls>,
    force_lattice: Vec<Vec2>,
    torque_lattice: Vec<f64>,
    hydro_force: Vec<Vec2>,
    hydro_torque: Vec<f64>,
    peak_speed: f64,
    first_contact: Vec<Option<f64>>,
    /// Each disk's velocity [m/s] and spin [rad/s] after the last step (to tell a runaway
    /// that alternates from step to step from one that grows steadily).
    last_motion: Vec<(Vec2, f64)>,
}

impl ParticlePhase {
    /// Particles `dem` coupled by `coupling` to a fluid of `fluid`'s lattice, whose spacing is
    /// `h` [m], with `substeps` DEM steps per fluid step.
    fn new(dem: DemSolver, coupling: Coupling, fluid: &FluidParams, h: f64, substeps: u32) -> Self {
        let n = dem.particles().len();
        let all_fixed = (0..n).all(|i| dem.particles().is_fixed(i));
        let radius: Vec<f64> = (0..n).map(|i| dem.particles().radius(i) / h).collect();
        ParticlePhase {
            method: Method::new(&coupling, &radius, fluid),
            coupling,
            substeps: substeps.max(1),
            motion: if all_fixed { Motion::AllFixed } else { Motion::SomeMoving },
            solid: Solid::Unmapped,
            exchange: Vec::new(),
            walls: None,
            force_lattice: vec![Vec2::ZERO; n],
            torque_lattice: vec![0.0; n],
            hydro_force: vec![Vec2::ZERO; n],
            hydro_torque: vec![0.0; n],
            peak_speed: 0.0,
            first_contact: vec![None; n],
            last_motion: Self::motion_of(&dem),
            dem,
        }
    }

    /// Each disk's velocity and spin now.
    fn motion_of(dem: &DemSolver) -> Vec<(Vec2, f64)> {
        let p = dem.particles();
        (0..p.len()).map(|i| (p.velocity(i), p.omega(i))).collect()
    }

    /// The DEM state.
    pub fn dem(&self) -> &DemSolver {
        &self.dem
    }

    /// How the particles are coupled to the fluid.
    pub fn coupling(&self) -> &Coupling {
        &self.coupling
    }

    fn all_fixed(&self) -> bool {
        self.motion == Motion::AllFixed
    }

    /// Hydrodynamic force on each particle at the last step [N/m].
    pub fn hydro_force(&self) -> &[Vec2] {
        &self.hydro_force
    }

    /// Hydrodynamic torque on each particle at the last step [N·m/m].
    pub fn hydro_torque(&self) -> &[f64] {
        &self.hydro_torque
    }

    /// Largest particle speed seen so far [m/s].
    pub fn peak_speed(&self) -> f64 {
        self.peak_speed
    }

    /// DEM sub-steps per fluid step.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// Number of lattice cells covered at the last mapping (IMB; 0 for IBM).
    pub fn covered_cells(&self) -> usize {
        if let Some(w) = &self.walls {
            return w.body.len();
        }
        match &self.method {
            Method::Imb(imb) => imb.cells().len(),
            Method::Ibm(_) => 0,
        }
    }

    /// IBM convergence of the last step, per particle (empty for IMB).
    pub fn ibm_convergence(&self) -> &[crate::ibm::BodyConvergence] {
        match &self.method {
            Method::Ibm(ibm) => &ibm.convergence,
            Method::Imb(_) => &[],
        }
    }

    /// Saves or restores the particles' state between steps ([`crate::state`]): the DEM's,
    /// the IBM forcing's, the last hydrodynamic loads, and the summary's figures (peak speed,
    /// first contacts; a disk with none saved as NaN). IMB keeps nothing between steps: its
    /// cells are mapped again from the restored disks on the next step.
    fn visit_state(&mut self, v: &mut dyn crate::state::Visit) {
        self.dem.visit_state(v);
        if let Method::Ibm(ibm) = &mut self.method {
            ibm.visit_state(v);
        }
        visit_vec2s(v, "particles.force_lattice", &mut self.force_lattice);
        v.f64s("particles.torque_lattice", &mut self.torque_lattice);
        visit_vec2s(v, "particles.hydro_force", &mut self.hydro_force);
        v.f64s("particles.hydro_torque", &mut self.hydro_torque);
        v.f64("particles.peak_speed", &mut self.peak_speed);
        let mut first: Vec<f64> =
            self.first_contact.iter().map(|t| t.unwrap_or(f64::NAN)).collect();
        v.f64s("particles.first_contact", &mut first);
        if v.restoring() {
            for (slot, t) in self.first_contact.iter_mut().zip(first) {
                *slot = (!t.is_nan()).then_some(t);
            }
            self.solid = Solid::Unmapped;
            self.exchange.clear();
            self.last_motion = Self::motion_of(&self.dem);
        }
    }

    /// Whether the fixed disks are walls of interpolated bounce-back (validation admits it
    /// only when every disk is fixed).
    fn interpolated(&self) -> bool {
        self.coupling.interpolated_walls() && self.all_fixed()
    }

    /// Places the disks on `fluid` as walls of interpolated bounce-back.
    fn place_walls(&mut self, fluid: &mut Fluid, units: &UnitSystem) -> Result<(), ParticleError> {
        let p = self.dem.particles();
        let h = units.h;
        let centre: Vec<Vec2> = (0..p.len()).map(|i| p.position(i).scale(1.0 / h)).collect();
        let radius: Vec<f64> = (0..p.len()).map(|i| p.radius(i) / h).collect();
        let fp = fluid.params();
        let periodic = [fp.boundaries.left.is_periodic(), fp.boundaries.bottom.is_periodic()];
        let walls = crate::imb::DiskWalls::new(&centre, &radius, fp.nx, fp.ny, periodic);
        fluid
            .set_walls(
                &walls.links,
                &walls.body,
                self.coupling.wall_interpolation().unwrap_or_default(),
            )
            .map_err(|e| ParticleError::Walls(e.to_string()))?;
        self.walls = Some(walls);
        self.solid = Solid::OnLattice;
        Ok(())
    }

    fn map(&mut self, units: &UnitSystem) {
        let Method::Imb(imb) = &mut self.method else { return };
        let p = self.dem.particles();
        let n = p.len();
        let h = units.h;
        let centre: Vec<Vec2> = (0..n).map(|i| p.position(i).scale(1.0 / h)).collect();
        let radius: Vec<f64> = (0..n).map(|i| p.radius(i) / h).collect();
        let velocity: Vec<Vec2> = (0..n).map(|i| p.velocity(i).scale(units.dt / h)).collect();
        let omega: Vec<f64> = (0..n).map(|i| p.omega(i) * units.dt).collect();
        imb.map(&DiskGeometry {
            centre: &centre,
            radius: &radius,
            velocity: &velocity,
            omega: &omega,
        });
        // New cells: hand them to the fluid on the coming step.
        self.solid = Solid::Mapped;
    }

    /// The hydrodynamic forces in SI units; IMB's summed from the cells' exchange with the
    /// share of the uniform force density `body` (lattice units) on each disk's area.
    fn reduce(&mut self, units: &UnitSystem, body: [f64; 2]) {
        let p = self.dem.particles();
        if let Some(w) = &self.walls {
            let radius: Vec<f64> = (0..p.len()).map(|i| p.radius(i) / units.h).collect();
            let (f, t) = (&mut self.force_lattice, &mut self.torque_lattice);
            w.reduce(&self.exchange, &radius, Vec2::new(body[0], body[1]), f, t);
        } else if let Method::Imb(imb) = &self.method {
            let centre: Vec<Vec2> =
                (0..p.len()).map(|i| p.position(i).scale(1.0 / units.h)).collect();
            let (f, t) = (&mut self.force_lattice, &mut self.torque_lattice);
            imb.reduce(&self.exchange, &centre, Vec2::new(body[0], body[1]), f, t);
        }
        for i in 0..p.len() {
            let f = self.force_lattice[i];
            self.hydro_force[i] =
                Vec2::new(units.force_per_depth_to_si(f.x), units.force_per_depth_to_si(f.y));
            self.hydro_torque[i] = units.torque_per_depth_to_si(self.torque_lattice[i]);
        }
    }
}

/// Why the particle stages stopped a run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParticleError {
    /// The fixed disks could not be placed as walls on the lattice.
    #[error("the fixed disks cannot be placed as walls: {0}")]
    Walls(String),
    /// The DEM failed.
    #[error(transparent)]
    Dem(#[from] DemError),
    /// The IBM forcing iteration diverged instead of converging.
    #[error(
        "IBM forcing diverged at step {step} for particle {particle}: marker slip {residual:.3e} (lattice velocity) after {iterations} iterations; markers {spacing:.2} h apart — use coupling.relaxation = \"cg\" or about π D/h markers"
    )]
    IbmDiverged {
        /// Fluid step.
        step: u64,
        /// Particle id.
        particle: u32,
        /// Final slip.
        residual: f64,
        /// Iterations done.
        iterations: u32,
        /// Marker spacing in cells.
        spacing: f64,
    },
    /// A disk outran the lattice: the coupling has become unstable (its hydrodynamic force
    /// feeds its own acceleration).
    #[error(
        "particle {particle} ran away at step {step}: its surface moves at up to {speed:.3e} m/s (speed plus spin times radius), {lattice_speed:.3} in lattice units, above the Mach limit's {limit:.3}; {motion}{hint}"
    )]
    Runaway {
        /// Fluid step.
        step: u64,
        /// Particle id.
        particle: u32,
        /// Fastest point of its surface, `|V| + |ω| r` [m/s]: a disk that spins away runs
        /// away as surely as one that flies off.
        speed: f64,
        /// Speed in lattice units.
        lattice_speed: f64,
        /// Largest admissible lattice speed (`mach_max · c_s`).
        limit: f64,
        /// How its last two steps moved it, when its spin or velocity changed sign between
        /// them (a step-to-step alternation; empty otherwise, ending in "; " when not).
        motion: String,
        /// What would help.
        hint: String,
    },
}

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
    /// The observer failed (its error, to downcast).
    Failed(ObserverFailure),
    /// The particles or their coupling misbehaved (overlap too deep, non-finite state, IBM
    /// iteration diverging).
    ParticlesFailed(ParticleError),
}

impl RunStatus {
    /// Short name (`completed`, `stopped`, `diverged`, `failed`).
    pub fn name(&self) -> &'static str {
        match self {
            RunStatus::Completed => "completed",
            RunStatus::Stopped => "stopped",
            RunStatus::Diverged(_) => "diverged",
            RunStatus::Failed(_) | RunStatus::ParticlesFailed(_) => "failed",
        }
    }

    /// Why the run did not complete, if it did not.
    pub fn reason(&self) -> Option<String> {
        match self {
            RunStatus::Completed => None,
            RunStatus::Stopped => Some("stopped by request".into()),
            RunStatus::Diverged(e) => Some(e.to_string()),
            RunStatus::Failed(e) => Some(e.to_string()),
            RunStatus::ParticlesFailed(e) => Some(e.to_string()),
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
    /// The particles at the end, when the scene has any.
    pub particles: Option<ParticleReport>,
}

/// The state of one particle (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleState {
    /// Particle id.
    pub id: u32,
    /// Centre [m].
    pub position: Vec2,
    /// Velocity [m/s].
    pub velocity: Vec2,
    /// Angle [rad].
    pub angle: f64,
    /// Angular velocity [rad/s].
    pub omega: f64,
    /// Hydrodynamic force [N/m].
    pub hydro_force: Vec2,
    /// Hydrodynamic torque [N·m/m].
    pub hydro_torque: f64,
    /// Time of the particle's first contact with a wall or another disk [s], if any (to the
    /// fluid step).
    pub first_contact: Option<f64>,
}

/// IBM iteration statistics of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IbmReport {
    /// Steps taken.
    pub steps: u64,
    /// Mean iterations per step.
    pub iterations_mean: f64,
    /// Most iterations in a step.
    pub iterations_max: u32,
    /// Steps in which some particle did not reach the tolerance.
    pub unconverged_steps: u64,
    /// Largest final marker slip (lattice velocity).
    pub residual_max: f64,
}

/// What a run reports about its particles.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleReport {
    /// Number of particles.
    pub count: usize,
    /// DEM sub-steps per fluid step.
    pub substeps: u32,
    /// Fluid steps whose DEM searched contacts every sub-step ([`DemSolver::full_search_steps`]).
    pub full_search_steps: u64,
    /// Lattice cells covered at the last step.
    pub covered_cells: usize,
    /// IBM iteration statistics (IBM runs only).
    pub ibm: Option<IbmReport>,
    /// Largest particle speed seen [m/s].
    pub peak_speed: f64,
    /// Sum of the hydrodynamic forces on all particles [N/m].
    pub total_hydro_force: Vec2,
    /// Final state of each moving particle (fixed ones are left out).
    pub moving: Vec<ParticleState>,
    /// Final state of each fixed particle (their hydrodynamic forces), when there are at most
    /// [`ParticleReport::FIXED_LISTED`] of them; empty otherwise (a bed's total is
    /// `total_hydro_force`).
    pub fixed: Vec<ParticleState>,
}

impl ParticleReport {
    /// Most fixed particles listed one by one (32).
    pub const FIXED_LISTED: usize = 32;
}

impl ParticlePhase {
    /// The state of particle `i` (SI units).
    pub fn state(&self, i: usize) -> ParticleState {
        let p = self.dem.particles();
        ParticleState {
            id: p.id(i).0,
            position: p.position(i),
            velocity: p.velocity(i),
            angle: p.angle(i),
            omega: p.omega(i),
            hydro_force: self.hydro_force[i],
            hydro_torque: self.hydro_torque[i],
            first_contact: self.first_contact[i],
        }
    }

    fn report(&self) -> ParticleReport {
        let p = self.dem.particles();
        ParticleReport {
            count: p.len(),
            substeps: self.substeps,
            full_search_steps: self.dem.full_search_steps(),
            covered_cells: self.covered_cells(),
            ibm: match &self.method {
                Method::Ibm(ibm) => Some(IbmReport {
                    steps: ibm.steps,
                    iterations_mean: ibm.iterations_sum as f64 / ibm.steps.max(1) as f64,
                    iterations_max: ibm.iterations_max,
                    unconverged_steps: ibm.unconverged_steps,
                    residual_max: ibm.residual_max,
                }),
                Method::Imb(_) => None,
            },
            peak_speed: self.peak_speed,
            total_hydro_force: self.hydro_force.iter().fold(Vec2::ZERO, |a, b| a + *b),
            moving: (0..p.len()).filter(|&i| !p.is_fixed(i)).map(|i| self.state(i)).collect(),
            fixed: {
                let fixed: Vec<usize> = (0..p.len()).filter(|&i| p.is_fixed(i)).collect();
                if fixed.len() <= ParticleReport::FIXED_LISTED {
                    fixed.into_iter().map(|i| self.state(i)).collect()
                } else {
                    Vec::new()
                }
            },
        }
    }
}

/// A runnable simulation: the fluid, its scales and its schedule.
pub struct Simulation {
    fluid: Fluid,
    particles: Option<ParticlePhase>,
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
        fluid: Fluid,
        units: UnitSystem,
        total_steps: u64,
        monitor: MonitorConfig,
        observe_every: u64,
    ) -> Self {
        let (stats, _) = fluid.scan(&monitor.limits);
        Simulation {
            fluid,
            particles: None,
            units,
            total_steps,
            monitor: MonitorConfig { every: monitor.every.max(1), ..monitor },
            observe_every: observe_every.max(1),
            timings: StageTimings::default(),
            initial_mass: stats.mass,
            last_stats: stats,
        }
    }

    /// Adds the disks of `dem`, coupled to the fluid by `coupling`, with `substeps` DEM steps
    /// per fluid step.
    pub fn with_particles(mut self, dem: DemSolver, coupling: Coupling, substeps: u32) -> Self {
        if let Coupling::Imb { solid, .. } = &coupling {
            self.fluid.set_solid_collision(*solid);
        }
        let pp = ParticlePhase::new(dem, coupling, self.fluid.params(), self.units.h, substeps);
        self.particles = Some(pp);
        self
    }

    /// The particles, if the scene has any.
    pub fn particles(&self) -> Option<&ParticlePhase> {
        self.particles.as_ref()
    }

    /// The fluid solver.
    pub fn fluid(&self) -> &Fluid {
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
            particles: self.particles.as_ref().map(ParticlePhase::report),
        }
    }

    fn run_loop<O: Observer>(&mut self, observer: &mut O) -> RunStatus {
        if self.fluid.steps() == 0 {
            // The initial state, so a recording starts at t = 0.
            let t = Instant::now();
            let stats = self.last_stats;
            let r = observer.observe(&Frame {
                step: 0,
                sim_time: 0.0,
                dt: self.units.dt,
                units: &self.units,
                fluid: &self.fluid,
                particles: self.particles.as_ref(),
                stats: Some(&stats),
                initial_mass: self.initial_mass,
                timings: &self.timings,
            });
            self.timings.add(Stage::Observe, t.elapsed());
            match r {
                Ok(Control::Continue) => {}
                Ok(Control::Stop) => return RunStatus::Stopped,
                Err(e) => return RunStatus::Failed(ObserverFailure::new(e)),
            }
        }
        while self.fluid.steps() < self.total_steps {
            // Whether an observer will see the coming step (then fixed particles need their
            // hydrodynamic force; otherwise nothing reads it).
            let next = self.fluid.steps() + 1;
            let seen = next.is_multiple_of(self.observe_every)
                || next.is_multiple_of(self.monitor.every)
                || next == self.total_steps;
            if let Err(e) = self.coupled_step(seen) {
                return RunStatus::ParticlesFailed(e);
            }
            let t1 = Instant::now();
            let step = self.fluid.steps();
            let last = step == self.total_steps;
            let mut stats = None;
            if step.is_multiple_of(self.monitor.every) || last {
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
            // Reported steps, and monitor steps (their field statistics go to the observer).
            if step.is_multiple_of(self.observe_every) || last || stats.is_some() {
                let t2 = Instant::now();
                let frame = Frame {
                    step,
                    sim_time: step as f64 * self.units.dt,
                    dt: self.units.dt,
                    units: &self.units,
                    fluid: &self.fluid,
                    particles: self.particles.as_ref(),
                    stats: stats.as_ref(),
                    initial_mass: self.initial_mass,
                    timings: &self.timings,
                };
                let r = observer.observe(&frame);
                self.timings.add(Stage::Observe, t2.elapsed());
                match r {
                    Ok(Control::Continue) => {}
                    Ok(Control::Stop) => return RunStatus::Stopped,
                    Err(e) => return RunStatus::Failed(ObserverFailure::new(e)),
                }
            }
            if !last && observer.wants_state(step) {
                let t3 = Instant::now();
                let state = self.save_state();
                let r = observer.state(step, state, t3.elapsed().as_secs_f64());
                self.timings.add(Stage::Observe, t3.elapsed());
                match r {
                    Ok(Control::Continue) => {}
                    Ok(Control::Stop) => return RunStatus::Stopped,
                    Err(e) => return RunStatus::Failed(ObserverFailure::new(e)),
                }
            }
        }
        RunStatus::Completed
    }

    /// One step of the stages that move the physics (1–4 of [`stage`]); `seen`: whether an
    /// observer will see its result.
    fn coupled_step(&mut self, seen: bool) -> Result<(), ParticleError> {
        let Some(pp) = self.particles.as_mut() else {
            let t0 = Instant::now();
            self.fluid.step();
            self.timings.add(Stage::Fluid, t0.elapsed());
            return Ok(());
        };
        let t0 = Instant::now();
        let interpolated = pp.interpolated();
        match &mut pp.method {
            Method::Imb(_) if interpolated => {
                if pp.solid == Solid::Unmapped {
                    pp.place_walls(&mut self.fluid, &self.units)?;
                }
            }
            Method::Imb(_) => {
                if !(pp.all_fixed() && pp.solid != Solid::Unmapped) {
                    pp.map(&self.units);
                }
            }
            Method::Ibm(ibm) => {
                ibm.force(&pp.dem, &mut self.fluid, &self.units);
                // A slip of the order of the lattice speed means the iteration ran away.
                if let Some((k, c)) = ibm
                    .convergence
                    .iter()
                    .enumerate()
                    .find(|(_, c)| !(c.residual.is_finite() && c.residual < 0.1))
                {
                    return Err(ParticleError::IbmDiverged {
                        step: self.fluid.steps() + 1,
                        particle: pp.dem.particles().id(k).0,
                        residual: c.residual,
                        iterations: c.iterations,
                        spacing: ibm.spacing(k),
                    });
                }
            }
        }
        let t1 = Instant::now();
        self.timings.add(Stage::MapSolids, t1 - t0);
        // A fixed bed's force is read only by observers: the exchange is summed on the
        // steps they see, and its cells are handed over once.
        let forces = !pp.all_fixed() || seen;
        match &pp.method {
            Method::Imb(_) if pp.walls.is_some() => {
                self.fluid.step();
                if forces {
                    self.fluid.wall_exchange(&mut pp.exchange);
                }
            }
            Method::Imb(imb) => {
                let solids = if pp.all_fixed() && pp.solid == Solid::OnLattice {
                    Solids::Unchanged
                } else {
                    Solids::Cells(imb.cells())
                };
                self.fluid.step_solids(solids, forces.then_some(&mut pp.exchange));
                pp.solid = Solid::OnLattice;
            }
            Method::Ibm(_) => self.fluid.step(),
        }
        let t2 = Instant::now();
        self.timings.add(Stage::Fluid, t2 - t1);
        if let Method::Ibm(ibm) = &mut pp.method {
            let (h, dt) = (self.units.h, self.units.dt);
            ibm.hydro(
                pp.dem.particles(),
                &self.fluid,
                h,
                dt,
                &mut pp.force_lattice,
                &mut pp.torque_lattice,
            );
        }
        if forces {
            pp.reduce(&self.units, self.fluid.params().body_force);
        }
        let t3 = Instant::now();
        self.timings.add(Stage::HydroForces, t3 - t2);
        if !pp.all_fixed() {
            pp.dem.advance(self.units.dt, pp.substeps, &pp.hydro_force, &pp.hydro_torque)?;
            let p = pp.dem.particles();
            let now = (self.fluid.steps()) as f64 * self.units.dt;
            let limit = self.monitor.limits.mach_max * crate::units::CS2.sqrt();
            for i in 0..p.len() {
                let speed = p.velocity(i).norm();
                let surface = speed + p.omega(i).abs() * p.radius(i);
                let lattice_speed = surface * self.units.dt / self.units.h;
                if lattice_speed > limit {
                    let ratio = p.mass(i)
                        / (pp.dem.params().fluid_density
                            * std::f64::consts::PI
                            * p.radius(i)
                            * p.radius(i));
                    return Err(ParticleError::Runaway {
                        step: self.fluid.steps(),
                        particle: p.id(i).0,
                        speed: surface,
                        lattice_speed,
                        limit,
                        motion: alternation(
                            pp.last_motion[i],
                            (p.velocity(i), p.omega(i)),
                            p.radius(i),
                        )
                        .map(|m| format!("{m}; "))
                        .unwrap_or_default(),
                        hint: runaway_hint(
                            &pp.coupling,
                            ratio,
                            self.fluid.params().collision,
                            self.fluid.params().tau,
                        ),
                    });
                }
                pp.peak_speed = pp.peak_speed.max(speed);
                pp.last_motion[i] = (p.velocity(i), p.omega(i));
                if pp.first_contact[i].is_none() && p.contact_force(i) != Vec2::ZERO {
                    pp.first_contact[i] = Some(now);
                }
            }
            self.timings.add(Stage::Dem, t3.elapsed());
        }
        Ok(())
    }

    /// Steps the fluid stage alone, as this scene leaves it when nothing else needs doing: no
    /// monitor, no observer, no force reduction, and for a bed of fixed disks coupled by IMB its
    /// solid cells mapped once and no force exchange kept. This is the scene's own kernel, the
    /// baseline `slurry bench --scenario` times; a run's wall time per step over it is what the
    /// other stages cost. Scenes whose particles move, or that use IBM (whose forcing iterates
    /// each step), have no such kernel: `Err(reason)`, and nothing is stepped. A later
    /// [`Simulation::run`] continues from the steps taken here (without a frame at t = 0; its
    /// monitor, statistics and stage timings do not cover them).
    pub fn step_kernel(&mut self) -> Result<(), &'static str> {
        let Some(pp) = self.particles.as_mut() else {
            self.fluid.step();
            return Ok(());
        };
        if !pp.all_fixed() {
            return Err("its particles move, so the coupling runs every step");
        }
        if !matches!(pp.method, Method::Imb(_)) {
            return Err("IBM iterates its forcing every step");
        }
        if pp.interpolated() {
            if pp.solid == Solid::Unmapped {
                pp.place_walls(&mut self.fluid, &self.units).map_err(|_| "its walls do not fit")?;
            }
            self.fluid.step();
            return Ok(());
        }
        if pp.solid == Solid::Unmapped {
            pp.map(&self.units);
        }
        if let Method::Imb(imb) = &pp.method {
            let solids = if pp.solid == Solid::OnLattice {
                Solids::Unchanged
            } else {
                Solids::Cells(imb.cells())
            };
            self.fluid.step_solids(solids, None);
            pp.solid = Solid::OnLattice;
        }
        Ok(())
    }

    /// The state this simulation carries to its next step ([`crate::state`]): the fluid's,
    /// the particles', the monitor's reference mass and last statistics, and the stage times.
    /// Saved between steps, it resumes the run bit for bit ([`Simulation::restore`]).
    pub fn save_state(&mut self) -> State {
        let mut s = Saver::new();
        self.visit_state(&mut s);
        s.finish()
    }

    /// Continues from `state`, saved by [`Simulation::save_state`] of a simulation built from
    /// the same scenario; the next [`Simulation::run`] takes the remaining steps and ends in
    /// the same state, bit for bit, as the run that saved it would have (on any thread count:
    /// the kernels are deterministic). A state that does not fit leaves this simulation
    /// unusable: build a new one.
    pub fn restore(&mut self, state: State) -> Result<(), StateError> {
        let mut r = Restorer::new(state);
        self.visit_state(&mut r);
        r.finish()?;
        if self.fluid.steps() > self.total_steps {
            return Err(StateError::Invalid {
                name: "fluid.steps".into(),
                reason: format!(
                    "step {} is past this run's {} steps",
                    self.fluid.steps(),
                    self.total_steps
                ),
            });
        }
        Ok(())
    }

    fn visit_state(&mut self, v: &mut dyn Visit) {
        self.fluid.visit_state(v);
        let mut has = self.particles.is_some();
        v.flag("particles", &mut has);
        if has != self.particles.is_some() {
            v.invalid("particles", "the run and the checkpoint disagree on particles".into());
        } else if let Some(pp) = self.particles.as_mut() {
            pp.visit_state(v);
        }
        v.f64("monitor.initial_mass", &mut self.initial_mass);
        let s = &mut self.last_stats;
        let mut stats = [
            s.mass,
            s.kinetic_energy,
            s.mean_velocity[0],
            s.mean_velocity[1],
            s.max_speed,
            s.density_range[0],
            s.density_range[1],
        ];
        v.f64s("monitor.last_stats", &mut stats);
        if v.restoring() {
            *s = FieldStats {
                mass: stats[0],
                kinetic_energy: stats[1],
                mean_velocity: [stats[2], stats[3]],
                max_speed: stats[4],
                density_range: [stats[5], stats[6]],
            };
        }
        self.timings.visit_state(v);
    }

    /// Wall time per stage so far.
    pub fn timings(&self) -> &StageTimings {
        &self.timings
    }
}
