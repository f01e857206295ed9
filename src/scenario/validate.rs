//! Validation: wire types → typed, lattice-unit values, collecting every issue with its JSON
//! pointer, the offending value and the allowed range.

use serde::Serialize;
use serde_json::{Value, json};

use super::schema::{
    BoundarySpec, CollisionSpec, CouplingMethodSpec, FieldSpec, InitialSpec, InternalMassSpec,
    KernelSpec, OutputSpec, ParticleSpec, PrecisionSpec, ProfileSpec, RelaxationSpec, ScenarioFile,
    VERSION, WeightingSpec,
};
use crate::coupling::InternalMass;
use crate::coupling::MonitorConfig;
use crate::dem::{ContactModel, Disk};
use crate::ibm::{DeltaKernel, ForcingConfig, Relaxation};
use crate::imb::Weighting;
use crate::lbm::{
    Boundaries, Boundary, CollisionModel, FluidParams, MACH_ACCURACY_LIMIT, MACH_STABILITY_LIMIT,
    MonitorLimits, MrtRates, Precision, Side,
};
use crate::math::Vec2;
use crate::units::{UnitSystem, cell_reynolds};

/// How serious an issue is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// The scenario is rejected.
    Error,
    /// The scenario runs, but accuracy or cost may suffer.
    Warning,
}

/// One finding of validation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Issue {
    /// JSON pointer (RFC 6901) of the offending field.
    pub pointer: String,
    /// Error or warning.
    pub severity: Severity,
    /// What is wrong.
    pub message: String,
    /// The offending value, when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub value: Option<Value>,
    /// What would be accepted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub allowed: Option<String>,
}

impl std::fmt::Display for Issue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(f, "{sev}: {}: {}", self.pointer, self.message)?;
        if let Some(v) = &self.value {
            write!(f, " (value {v})")?;
        }
        if let Some(a) = &self.allowed {
            write!(f, " [allowed: {a}]")?;
        }
        Ok(())
    }
}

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

/// A fluid field of the recording (float32 per cell, SI units); see
/// [`super::schema::FieldSpec`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FieldKind {
    /// `|u|` [m/s].
    Speed,
    /// `u_x` [m/s].
    Ux,
    /// `u_y` [m/s].
    Uy,
    /// Density [kg/m³].
    Density,
    /// `(ρ − ρ₀) c_s²` [Pa].
    Pressure,
    /// `∂u_y/∂x − ∂u_x/∂y` [1/s].
    Vorticity,
    /// Solid area fraction ε ∈ [0, 1].
    SolidFraction,
}

impl FieldKind {
    /// The field's name in `/fluid/grid`.
    pub fn name(self) -> &'static str {
        match self {
            FieldKind::Speed => "speed",
            FieldKind::Ux => "ux",
            FieldKind::Uy => "uy",
            FieldKind::Density => "density",
            FieldKind::Pressure => "pressure",
            FieldKind::Vorticity => "vorticity",
            FieldKind::SolidFraction => "solid_fraction",
        }
    }

    fn from_spec(f: FieldSpec) -> Self {
        match f {
            FieldSpec::Speed => FieldKind::Speed,
            FieldSpec::Ux => FieldKind::Ux,
            FieldSpec::Uy => FieldKind::Uy,
            FieldSpec::Density => FieldKind::Density,
            FieldSpec::Pressure => FieldKind::Pressure,
            FieldSpec::Vorticity => FieldKind::Vorticity,
            FieldSpec::SolidFraction => FieldKind::SolidFraction,
        }
    }
}

/// Largest `/fluid/grid` message accepted [bytes] (4 MiB: viewers read chunks of that size).
pub const MAX_FIELD_MESSAGE_BYTES: u64 = 4 << 20;

/// Default largest `/fluid/grid` extent, in cells, when no field is asked for (256 × 256).
pub const DEFAULT_FIELD_CELLS: u64 = 256 * 256;

/// What a run records, validated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OutputPlan {
    /// Steps between `/particles`, `/solver/stats` and `/scene/particles` messages (≥ 1).
    pub every: u64,
    /// `/particles` on.
    pub particles: bool,
    /// `/solver/stats` on.
    pub stats: bool,
    /// `/scene/*` on.
    pub scene: bool,
    /// Force arrows in `/scene/particles`.
    pub force_arrows: bool,
    /// Fields of `/fluid/grid` (empty: no grid).
    pub fields: Vec<FieldKind>,
    /// Steps between `/fluid/grid` messages (a multiple of `every`).
    pub fields_every: u64,
    /// Cell stride of `/fluid/grid` (≥ 1).
    pub fields_stride: u32,
}

impl OutputPlan {
    /// Columns and rows of the `/fluid/grid` of an `nx × ny` lattice.
    pub fn grid_shape(&self, nx: usize, ny: usize) -> (usize, usize) {
        let s = self.fields_stride.max(1) as usize;
        (nx.div_ceil(s), ny.div_ceil(s))
    }
}

/// Disks the particle list expands to (generators counted, not expanded).
fn disk_count(items: &[ParticleSpec]) -> u64 {
    items
        .iter()
        .map(|p| match p {
            ParticleSpec::Disk { .. } => 1,
            ParticleSpec::Lattice { count, .. } => u64::from(count[0]) * u64::from(count[1]),
        })
        .sum()
}

/// Uncompressed size of a recording [bytes]: per reported frame about 350 bytes of statistics,
/// 460 per disk in `/particles` and 280 per disk in `/scene/particles`; the grids in full.
pub fn recording_bytes(plan: &OutputPlan, nx: usize, ny: usize, steps: u64, disks: u64) -> u64 {
    let frames = steps / plan.every + 1;
    let per_frame = if plan.stats { 350 } else { 0 }
        + if plan.particles { 460 * disks } else { 0 }
        + if plan.scene { 280 * disks } else { 0 };
    let (cols, rows) = plan.grid_shape(nx, ny);
    let grids = if plan.fields.is_empty() { 0 } else { steps / plan.fields_every + 1 };
    let grid_bytes = (cols * rows * 4 * plan.fields.len()) as u64;
    frames.saturating_mul(per_frame).saturating_add(grids.saturating_mul(grid_bytes))
}

fn validate_output(
    c: &mut Collector,
    o: &OutputSpec,
    lattice: Option<(usize, usize)>,
    steps: u64,
    disks: u64,
    max_bytes: u64,
) -> OutputPlan {
    if o.every == 0 {
        c.error("/output/every", "must be at least 1", json!(0), "≥ 1");
    }
    let every = o.every.max(1);
    let fields: Vec<FieldKind> = match &o.fields {
        None => vec![FieldKind::Speed],
        Some(list) => {
            let mut out: Vec<FieldKind> = Vec::new();
            for (k, f) in list.iter().enumerate() {
                let f = FieldKind::from_spec(*f);
                if out.contains(&f) {
                    c.error(
                        &format!("/output/fields/{k}"),
                        "field listed twice",
                        json!(f.name()),
                        "each field once",
                    );
                } else {
                    out.push(f);
                }
            }
            out
        }
    };
    let fields_every = match o.fields_every {
        Some(n) => {
            if n == 0 || n % every != 0 {
                c.error(
                    "/output/fields_every",
                    "must be a positive multiple of /output/every",
                    json!(n),
                    &format!("a multiple of {every}"),
                );
            }
            n.max(every)
        }
        None => (steps / 100).max(1).div_ceil(every) * every,
    };
    let (nx, ny) = lattice.unwrap_or((1, 1));
    let cells = |s: u64| (nx as u64).div_ceil(s) * (ny as u64).div_ceil(s);
    let fields_stride = match o.fields_stride {
        Some(0) => {
            c.error("/output/fields_stride", "must be at least 1", json!(0), "≥ 1");
            1
        }
        Some(s) => s,
        None if o.fields.is_some() => 1,
        None => (1..).find(|&s| cells(s) <= DEFAULT_FIELD_CELLS).unwrap_or(1) as u32,
    };
    let bytes = cells(u64::from(fields_stride)) * 4 * fields.len() as u64;
    if lattice.is_some() && bytes > MAX_FIELD_MESSAGE_BYTES {
        let fit = (1..)
            .find(|&s| cells(s) * 4 * fields.len() as u64 <= MAX_FIELD_MESSAGE_BYTES)
            .unwrap_or(1);
        c.error(
            "/output/fields_stride",
            format!(
                "a /fluid/grid message of {} fields on {}×{} cells is {:.1} MiB, over the 4 MiB a viewer reads in one chunk; use fields_stride ≥ {fit}, or fewer fields",
                fields.len(),
                nx.div_ceil(fields_stride as usize),
                ny.div_ceil(fields_stride as usize),
                bytes as f64 / 1048576.0
            ),
            json!(fields_stride),
            &format!("≥ {fit}"),
        );
    }
    let plan = OutputPlan {
        every,
        particles: o.particles,
        stats: o.stats,
        scene: o.scene,
        force_arrows: o.force_arrows,
        fields,
        fields_every,
        fields_stride,
    };
    let total = recording_bytes(&plan, nx, ny, steps, disks);
    if lattice.is_some() && total > max_bytes {
        // The intervals, scaled alike, that would fit.
        let k = total.div_ceil(max_bytes.max(1));
        c.error(
            "/output",
            format!(
                "the recording would take about {:.1} GiB uncompressed, over the {:.1} GiB limit; record every {} steps and fields every {} (or fewer fields, a larger fields_stride)",
                total as f64 / (1u64 << 30) as f64,
                max_bytes as f64 / (1u64 << 30) as f64,
                every * k,
                plan.fields_every * k
            ),
            json!({"every": every, "fields_every": plan.fields_every}),
            &format!("≤ {max_bytes} bytes"),
        );
    }
    plan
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
    /// IMB weighting.
    pub weighting: Weighting,
    /// Gravity [m/s²].
    pub gravity: Vec2,
    /// Global damping [1/s].
    pub global_damping: f64,
    /// IBM settings, when the coupling is IBM (IMB otherwise).
    pub ibm: Option<IbmConfig>,
}

/// Validated IBM settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IbmConfig {
    /// Markers per disk, if fixed by the scenario.
    pub markers: Option<usize>,
    /// The forcing iteration.
    pub forcing: ForcingConfig,
    /// Internal-fluid treatment.
    pub internal: InternalMass,
    /// Markers this many lattice spacings inside the surface.
    pub retraction: f64,
}

/// Expands the particle list, each disk tagged with the pointer of the item it came from.
fn expand_particles(items: &[ParticleSpec]) -> Vec<(String, Disk)> {
    let mut out = Vec::new();
    for (k, item) in items.iter().enumerate() {
        let ptr = format!("/particles/{k}");
        match item {
            ParticleSpec::Disk { position, radius, density, velocity, omega, fixed } => out.push((
                ptr,
                Disk {
                    radius: *radius,
                    density: *density,
                    position: Vec2::from(*position),
                    velocity: Vec2::from(*velocity),
                    angle: 0.0,
                    omega: *omega,
                    fixed: *fixed,
                },
            )),
            ParticleSpec::Lattice { origin, pitch, count, radius, density, fixed } => {
                for j in 0..count[1] {
                    for i in 0..count[0] {
                        out.push((
                            ptr.clone(),
                            Disk {
                                radius: *radius,
                                density: *density,
                                position: Vec2::new(
                                    origin[0] + i as f64 * pitch[0],
                                    origin[1] + j as f64 * pitch[1],
                                ),
                                velocity: Vec2::ZERO,
                                angle: 0.0,
                                omega: 0.0,
                                fixed: *fixed,
                            },
                        ));
                    }
                }
            }
        }
    }
    out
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

struct Collector {
    issues: Vec<Issue>,
}

impl Collector {
    fn error(&mut self, pointer: &str, message: impl Into<String>, value: Value, allowed: &str) {
        self.issues.push(Issue {
            pointer: pointer.into(),
            severity: Severity::Error,
            message: message.into(),
            value: Some(value),
            allowed: Some(allowed.into()),
        });
    }

    fn warn(&mut self, pointer: &str, message: impl Into<String>, value: Value) {
        self.issues.push(Issue {
            pointer: pointer.into(),
            severity: Severity::Warning,
            message: message.into(),
            value: Some(value),
            allowed: None,
        });
    }

    fn positive(&mut self, pointer: &str, v: f64, what: &str) -> bool {
        if v.is_finite() && v > 0.0 {
            true
        } else {
            self.error(pointer, format!("{what} must be positive and finite"), json!(v), "> 0");
            false
        }
    }

    fn finite_vec(&mut self, pointer: &str, v: [f64; 2]) -> bool {
        if v.iter().all(|c| c.is_finite()) {
            true
        } else {
            self.error(pointer, "components must be finite", json!(v), "finite numbers");
            false
        }
    }
}

fn cells(c: &mut Collector, pointer: &str, length: f64, h: f64) -> Option<usize> {
    let n = length / h;
    let rounded = n.round();
    if rounded < 1.0 {
        c.error(
            pointer,
            "the domain must span at least one cell",
            json!(length),
            &format!("≥ spacing = {h}"),
        );
        return None;
    }
    if (n - rounded).abs() > 1e-6 * rounded.max(1.0) {
        c.error(
            pointer,
            format!("must be a whole number of cells (it is {n:.6} spacings)"),
            json!(length),
            &format!("a multiple of the spacing {h}, e.g. {}", rounded * h),
        );
        return None;
    }
    Some(rounded as usize)
}

/// Validates a parsed scenario. Returns the typed scenario (with its warnings), or every issue
/// found (errors and warnings) when at least one is an error.
pub fn validate(file: ScenarioFile, limits: &ValidationLimits) -> Result<Validated, Vec<Issue>> {
    let mut c = Collector { issues: Vec::new() };
    if file.version != VERSION {
        c.error("/version", "unsupported scenario version", json!(file.version), "1");
    }
    let d = &file.domain;
    let h_ok = c.positive("/domain/spacing", d.spacing, "the lattice spacing");
    let w_ok = c.positive("/domain/width", d.width, "the width");
    let ht_ok = c.positive("/domain/height", d.height, "the height");
    let nx = if h_ok && w_ok { cells(&mut c, "/domain/width", d.width, d.spacing) } else { None };
    let ny =
        if h_ok && ht_ok { cells(&mut c, "/domain/height", d.height, d.spacing) } else { None };

    let fl = &file.fluid;
    let rho_ok = c.positive("/fluid/density", fl.density, "the density");
    let nu_ok = c.positive("/fluid/viscosity", fl.viscosity, "the kinematic viscosity");
    c.finite_vec("/fluid/body_force", fl.body_force);

    // Time step and relaxation time.
    let t = &file.time;
    let mut dt_tau: Option<(f64, f64, &str)> = None;
    match (t.dt, t.tau) {
        (Some(_), Some(_)) => c.error(
            "/time",
            "give either dt or tau, not both",
            json!({"dt": t.dt, "tau": t.tau}),
            "exactly one of /time/dt, /time/tau",
        ),
        (None, None) => {
            c.error("/time", "give dt or tau", Value::Null, "exactly one of /time/dt, /time/tau")
        }
        (Some(dt), None) => {
            if c.positive("/time/dt", dt, "the time step") && h_ok && nu_ok {
                let tau = UnitSystem::tau_from_dt(d.spacing, fl.viscosity, dt);
                dt_tau = Some((dt, tau, "/time/dt"));
            }
        }
        (None, Some(tau)) => {
            if !(tau.is_finite() && tau > 0.5) {
                c.error(
                    "/time/tau",
                    "τ must exceed 1/2 (ν = (τ − ½)/3 in lattice units)",
                    json!(tau),
                    "> 0.5",
                );
            } else if h_ok && nu_ok {
                dt_tau =
                    Some((UnitSystem::dt_from_tau(d.spacing, fl.viscosity, tau), tau, "/time/tau"));
            }
        }
    }
    if let Some((_, tau, ptr)) = dt_tau {
        if tau.is_nan() || tau <= 0.5 {
            c.error(ptr, "the resulting τ must exceed 1/2", json!(tau), "τ > 0.5");
            dt_tau = None;
        } else if tau < 0.51 {
            c.warn(
                ptr,
                format!(
                    "τ = {tau} is close to 1/2: BGK is marginally stable here, prefer TRT or MRT"
                ),
                json!(tau),
            );
        } else if tau > 2.0 {
            c.warn(
                ptr,
                format!(
                    "τ = {tau} is large: wall positions and time accuracy degrade (aim at τ ≤ 1.5)"
                ),
                json!(tau),
            );
        }
    }
    let duration_ok = c.positive("/time/duration", t.duration, "the duration");
    let mut steps = 0;
    if let (Some((dt, _, _)), true) = (dt_tau, duration_ok) {
        let s = (t.duration / dt).round();
        if s < 1.0 {
            c.error(
                "/time/duration",
                "shorter than one time step",
                json!(t.duration),
                &format!("≥ Δt = {dt:e} s"),
            );
        } else if s > limits.max_steps as f64 {
            c.error(
                "/time/duration",
                format!("needs {s:.0} steps"),
                json!(t.duration),
                &format!("≤ {} steps ({:e} s)", limits.max_steps, limits.max_steps as f64 * dt),
            );
        } else {
            steps = s as u64;
        }
    }

    // Collision model.
    let collision = match fl.collision {
        CollisionSpec::Bgk => CollisionModel::Bgk,
        CollisionSpec::Trt => {
            let magic = fl.trt_magic.unwrap_or(3.0 / 16.0);
            if !(magic.is_finite() && magic > 0.0) {
                c.error(
                    "/fluid/trt_magic",
                    "Λ must be positive",
                    json!(magic),
                    "> 0 (3/16 walls, 1/4 stability)",
                );
            }
            CollisionModel::Trt { magic }
        }
        CollisionSpec::Mrt => {
            let r = fl
                .mrt_rates
                .map(|r| MrtRates { s_e: r.s_e, s_eps: r.s_eps, s_q: r.s_q })
                .unwrap_or_default();
            for (name, v) in [("s_e", r.s_e), ("s_eps", r.s_eps), ("s_q", r.s_q)] {
                if !(v.is_finite() && v > 0.0 && v < 2.0) {
                    c.error(
                        &format!("/fluid/mrt_rates/{name}"),
                        "relaxation rate out of range",
                        json!(v),
                        "0 < s < 2",
                    );
                }
            }
            CollisionModel::Mrt(r)
        }
    };
    if fl.trt_magic.is_some() && fl.collision != CollisionSpec::Trt {
        c.warn("/fluid/trt_magic", "ignored: the collision model is not trt", json!(fl.trt_magic));
    }
    if fl.mrt_rates.is_some() && fl.collision != CollisionSpec::Mrt {
        c.warn("/fluid/mrt_rates", "ignored: the collision model is not mrt", Value::Null);
    }

    // Boundaries.
    let b = &d.boundaries;
    let sides = [
        (Side::Left, &b.left),
        (Side::Right, &b.right),
        (Side::Bottom, &b.bottom),
        (Side::Top, &b.top),
    ];
    for ((s1, b1), (s2, b2)) in [(sides[0], sides[1]), (sides[2], sides[3])] {
        let (p1, p2) = (*b1 == BoundarySpec::Periodic, *b2 == BoundarySpec::Periodic);
        if p1 != p2 {
            let (lonely, other) = if p1 { (s1, s2) } else { (s2, s1) };
            c.error(
                &format!("/domain/boundaries/{}", lonely.name()),
                format!("periodic side without its pair: {} is not periodic", other.name()),
                json!("periodic"),
                &format!("both {} and {} periodic, or neither", s1.name(), s2.name()),
            );
        }
    }
    let mut peak: f64 = 0.0;
    for (side, spec) in sides {
        let ptr = format!("/domain/boundaries/{}", side.name());
        let normal = if matches!(side, Side::Left | Side::Right) { 0 } else { 1 };
        match spec {
            BoundarySpec::Wall { velocity } => {
                if c.finite_vec(&format!("{ptr}/velocity"), *velocity) {
                    if velocity[normal] != 0.0 {
                        c.error(
                            &format!("{ptr}/velocity/{normal}"),
                            "a wall may only slide along itself",
                            json!(velocity[normal]),
                            "0",
                        );
                    }
                    peak = peak.max(velocity[0].hypot(velocity[1]));
                }
            }
            BoundarySpec::VelocityInlet { velocity, .. } => {
                if c.finite_vec(&format!("{ptr}/velocity"), *velocity) {
                    peak = peak.max(velocity[0].hypot(velocity[1]));
                }
            }
            BoundarySpec::PressureOutlet { pressure } => {
                if !pressure.is_finite() {
                    c.error(
                        &format!("{ptr}/pressure"),
                        "must be finite",
                        json!(pressure),
                        "finite gauge pressure [Pa]",
                    );
                }
            }
            BoundarySpec::Periodic => {}
        }
    }

    // Peak velocity estimate.
    let walls_across = |axis: usize| {
        if axis == 0 {
            matches!(b.bottom, BoundarySpec::Wall { .. })
                && matches!(b.top, BoundarySpec::Wall { .. })
        } else {
            matches!(b.left, BoundarySpec::Wall { .. })
                && matches!(b.right, BoundarySpec::Wall { .. })
        }
    };
    let open_along = |axis: usize| {
        if axis == 0 {
            !matches!(b.left, BoundarySpec::Periodic)
        } else {
            !matches!(b.bottom, BoundarySpec::Periodic)
        }
    };
    if let InitialSpec::Uniform { velocity } = fl.initial
        && c.finite_vec("/fluid/initial/velocity", velocity)
    {
        peak = peak.max(velocity[0].hypot(velocity[1]));
    }
    if rho_ok && nu_ok {
        for axis in 0..2 {
            let g = fl.body_force[axis] / fl.density;
            if g == 0.0 || !g.is_finite() {
                continue;
            }
            let span = if axis == 0 { d.height } else { d.width };
            if walls_across(axis) {
                peak = peak.max(g.abs() * span * span / (8.0 * fl.viscosity));
            } else if !open_along(axis) {
                peak = peak.max(g.abs() * t.duration.max(0.0));
            }
        }
    }
    if let InitialSpec::ShearLayer { velocity, thickness, perturbation } = fl.initial {
        let ptr = "/fluid/initial";
        if !velocity.is_finite() {
            c.error(
                &format!("{ptr}/velocity"),
                "the shear-layer speed must be finite",
                json!(velocity),
                "a finite speed in m/s",
            );
        } else {
            peak = peak.max(velocity.abs() * (1.0 + perturbation * perturbation).sqrt());
        }
        if !(thickness > 0.0 && thickness <= 0.5) {
            c.error(
                &format!("{ptr}/thickness"),
                "the shear-layer thickness is a fraction of the height",
                json!(thickness),
                "0 < thickness ≤ 0.5",
            );
        }
        if !(0.0..=1.0).contains(&perturbation) {
            c.error(
                &format!("{ptr}/perturbation"),
                "the perturbation is a fraction of the speed",
                json!(perturbation),
                "0 to 1",
            );
        }
        let all_periodic = [&b.left, &b.right, &b.bottom, &b.top]
            .iter()
            .all(|s| matches!(s, BoundarySpec::Periodic));
        if !all_periodic {
            c.error(
                ptr,
                "a shear layer needs periodic sides all round",
                json!("shear_layer"),
                "every side periodic",
            );
        }
    }
    let given = fl.expected_peak_velocity;
    if let Some(v) = given {
        c.positive("/fluid/expected_peak_velocity", v, "the expected peak velocity");
    }
    let peak_velocity = given.unwrap_or(peak);

    // Initial state.
    let mut poiseuille_axis = None;
    if fl.initial == InitialSpec::Poiseuille {
        let axis = if fl.body_force[0] != 0.0 && fl.body_force[1] == 0.0 {
            Some(0)
        } else if fl.body_force[1] != 0.0 && fl.body_force[0] == 0.0 {
            Some(1)
        } else {
            None
        };
        match axis {
            Some(a) if walls_across(a) && !open_along(a) => poiseuille_axis = Some(a),
            _ => c.error(
                "/fluid/initial",
                "a Poiseuille start needs a body force along one axis, walls across it and periodic sides along it",
                json!("poiseuille"),
                "body_force along x with walls at bottom and top and periodic left/right (or the transpose)",
            ),
        }
    }

    // Monitor.
    let m = &file.monitor;
    if m.every == 0 {
        c.error("/monitor/every", "must be at least 1", json!(0), "≥ 1");
    }
    if !(m.density_min > 0.0 && m.density_min < 1.0) {
        c.error(
            "/monitor/density_min",
            "out of range",
            json!(m.density_min),
            "0 < density_min < 1",
        );
    }
    if !(m.density_max > 1.0 && m.density_max.is_finite()) {
        c.error("/monitor/density_max", "out of range", json!(m.density_max), "> 1");
    }
    if !(m.mach_max > 0.0 && m.mach_max <= 1.0) {
        c.error("/monitor/mach_max", "out of range", json!(m.mach_max), "0 < mach_max ≤ 1");
    }
    let output = validate_output(
        &mut c,
        &file.output,
        nx.zip(ny),
        steps,
        disk_count(&file.particles),
        limits.max_recording_bytes,
    );

    // Particles.
    let mut particles = None;
    if !file.particles.is_empty() {
        let cp = &file.coupling;
        let mut ibm = None;
        if cp.method == CouplingMethodSpec::Ibm {
            if !(cp.tolerance.is_finite() && cp.tolerance > 0.0) {
                c.error(
                    "/coupling/tolerance",
                    "must be positive",
                    json!(cp.tolerance),
                    "> 0 (lattice velocity)",
                );
            }
            if cp.max_iterations == 0 {
                c.error("/coupling/max_iterations", "must be at least 1", json!(0), "≥ 1");
            }
            if let Some(n) = cp.markers
                && n < 3
            {
                c.error("/coupling/markers", "a disk needs at least 3 markers", json!(n), "≥ 3");
            }
            if !(0.0..=0.5).contains(&cp.retraction) {
                c.error(
                    "/coupling/retraction",
                    "out of range",
                    json!(cp.retraction),
                    "0 ≤ retraction ≤ 0.5 (lattice spacings)",
                );
            }
            ibm = Some(IbmConfig {
                markers: cp.markers,
                forcing: ForcingConfig {
                    kernel: match cp.kernel {
                        KernelSpec::Hat2 => DeltaKernel::Hat2,
                        KernelSpec::Roma3 => DeltaKernel::Roma3,
                        KernelSpec::Peskin4 => DeltaKernel::Peskin4,
                        KernelSpec::Cosine4 => DeltaKernel::Cosine4,
                    },
                    tolerance: cp.tolerance,
                    max_iterations: cp.max_iterations,
                    relaxation: match cp.relaxation {
                        RelaxationSpec::Cg => Relaxation::ConjugateGradient,
                        RelaxationSpec::Jacobi => Relaxation::Jacobi,
                        RelaxationSpec::None => Relaxation::None,
                    },
                },
                internal: match cp.internal_mass {
                    InternalMassSpec::Grid => InternalMass::Grid,
                    InternalMassSpec::Rigid => InternalMass::Rigid,
                },
                retraction: cp.retraction.clamp(0.0, 0.5),
            });
        }
        // Count before expanding, so a generator cannot exhaust memory.
        let count = disk_count(&file.particles);
        let disks = if count > limits.max_particles {
            c.error(
                "/particles",
                format!("{count} disks"),
                json!(count),
                &format!("≤ {} disks", limits.max_particles),
            );
            Vec::new()
        } else {
            expand_particles(&file.particles)
        };
        let periodic_x = matches!(b.left, BoundarySpec::Periodic);
        let periodic_y = matches!(b.bottom, BoundarySpec::Periodic);
        let mut ok = true;
        for (ptr, disk) in &disks {
            if !(disk.radius.is_finite() && disk.radius > 0.0) {
                c.error(&format!("{ptr}/radius"), "must be positive", json!(disk.radius), "> 0");
                ok = false;
                continue;
            }
            if !(disk.density.is_finite() && disk.density > 0.0) {
                c.error(&format!("{ptr}/density"), "must be positive", json!(disk.density), "> 0");
                ok = false;
            }
            let p = disk.position;
            let r = disk.radius;
            if let (Some(ibm), true) = (&ibm, h_ok) {
                let rm = r / d.spacing - ibm.retraction; // marker ring radius, cells
                let n = ibm.markers.unwrap_or_else(|| crate::ibm::markers::default_count(2.0 * rm));
                let spacing = 2.0 * std::f64::consts::PI * rm / n as f64;
                if spacing < 0.25 {
                    c.error(
                        "/coupling/markers",
                        format!("markers {spacing:.3} h apart: the forcing system is singular"),
                        json!(n),
                        &format!(
                            "≤ {} markers on this disk (spacing ≥ h/4)",
                            (4.0 * std::f64::consts::PI * r / d.spacing).floor()
                        ),
                    );
                } else if spacing > 2.0 {
                    c.warn(
                        "/coupling/markers",
                        format!(
                            "markers {spacing:.2} h apart: fluid leaks between them (aim at ≈ h)"
                        ),
                        json!(n),
                    );
                } else if spacing < 0.5 {
                    c.warn(
                        "/coupling/markers",
                        format!(
                            "markers {spacing:.2} h apart: dense markers slow the forcing iteration"
                        ),
                        json!(n),
                    );
                }
                if ibm.internal == InternalMass::Rigid && disk.density / fl.density < 1.2 {
                    c.warn(
                        "/coupling/internal_mass",
                        format!(
                            "the rigid-body approximation is unstable at ρ_s/ρ_f = {:.3} < 1.2",
                            disk.density / fl.density
                        ),
                        json!("rigid"),
                    );
                }
            }
            if h_ok {
                let dh = 2.0 * r / d.spacing;
                if dh < 4.0 {
                    c.error(
                        &format!("{ptr}/radius"),
                        format!("the disk spans D/h = {dh:.2} cells, too few to resolve"),
                        json!(r),
                        &format!("D/h ≥ 4: radius ≥ {:e} m", 2.0 * d.spacing),
                    );
                    ok = false;
                } else if dh < 10.0 {
                    c.warn(
                        &format!("{ptr}/radius"),
                        format!("D/h = {dh:.2}: forces are known to be inaccurate below 10 cells per diameter"),
                        json!(r),
                    );
                }
            }
            let inside =
                |v: f64, len: f64, periodic: bool| periodic || (v - r >= 0.0 && v + r <= len);
            if !p.x.is_finite()
                || !p.y.is_finite()
                || !inside(p.x, d.width, periodic_x)
                || !inside(p.y, d.height, periodic_y)
            {
                c.error(
                    &format!("{ptr}/position"),
                    format!("disk at ({}, {}) with radius {r} overlaps a wall or lies outside the domain", p.x, p.y),
                    json!([p.x, p.y]),
                    &format!("r ≤ x ≤ {} − r and r ≤ y ≤ {} − r on wall sides", d.width, d.height),
                );
                ok = false;
            }
        }
        if ok {
            let pos: Vec<Vec2> = disks.iter().map(|(_, d)| d.position).collect();
            let rad: Vec<f64> = disks.iter().map(|(_, d)| d.radius).collect();
            let periodic = [periodic_x.then_some(d.width), periodic_y.then_some(d.height)];
            let cell = 2.0 * rad.iter().copied().fold(0.0, f64::max);
            for (i, j) in crate::dem::CellList::new(cell).pairs(&pos, &rad, periodic) {
                let gap = crate::dem::neighbors::separation(pos[i], pos[j], periodic).norm()
                    - rad[i]
                    - rad[j];
                if gap < -1e-9 * rad[i].min(rad[j]) {
                    c.error(
                        &disks[j].0,
                        format!("disk {j} overlaps disk {i} by {:.3e} m at the start", -gap),
                        json!([pos[j].x, pos[j].y]),
                        "disks apart or touching",
                    );
                    break;
                }
            }
        }
        let cs = &file.contact;
        if !(cs.restitution > 0.0 && cs.restitution <= 1.0) {
            c.error("/contact/restitution", "out of range", json!(cs.restitution), "0 < e ≤ 1");
        }
        if !(cs.friction >= 0.0 && cs.friction.is_finite()) {
            c.error("/contact/friction", "out of range", json!(cs.friction), "≥ 0");
        }
        if let Some(k) = cs.stiffness {
            c.positive("/contact/stiffness", k, "the stiffness");
        }
        if cs.substeps == Some(0) {
            c.error("/contact/substeps", "must be at least 1", json!(0), "≥ 1");
        }
        if !(cs.global_damping >= 0.0 && cs.global_damping.is_finite()) {
            c.error("/contact/global_damping", "out of range", json!(cs.global_damping), "≥ 0");
        }
        c.finite_vec("/gravity", file.gravity);
        if ok && c.issues.iter().all(|i| i.severity != Severity::Error) {
            let stiffness = cs.stiffness.unwrap_or_else(|| {
                let m_max = disks
                    .iter()
                    .map(|(_, d)| d.density * std::f64::consts::PI * d.radius * d.radius)
                    .fold(0.0, f64::max);
                let d_min = disks.iter().map(|(_, d)| 2.0 * d.radius).fold(f64::INFINITY, f64::min);
                m_max * (0.1 / (0.01 * d_min)).powi(2)
            });
            particles = Some(ParticlesConfig {
                disks: disks.into_iter().map(|(_, d)| d).collect(),
                contact: ContactModel::new(stiffness, cs.restitution, cs.friction, 1.0 / 3.0),
                substeps: cs.substeps,
                weighting: match file.coupling.weighting {
                    WeightingSpec::NobleTorczynski => Weighting::NobleTorczynski,
                    WeightingSpec::Linear => Weighting::Linear,
                },
                gravity: Vec2::from(file.gravity),
                global_damping: cs.global_damping,
                ibm,
            });
        }
    }

    // Mach, Reynolds and memory: only once the lattice is known.
    let mut result = None;
    if let (Some(nx), Some(ny), Some((dt, tau, dt_ptr)), true) = (nx, ny, dt_tau, rho_ok) {
        let units = UnitSystem { h: d.spacing, dt, rho0: fl.density };
        let mach = units.mach(peak_velocity);
        let mach_ptr = if given.is_some() { "/fluid/expected_peak_velocity" } else { dt_ptr };
        let dt_for = |ma: f64| ma / 3f64.sqrt() * d.spacing / peak_velocity;
        if mach > m.mach_max.min(MACH_STABILITY_LIMIT) {
            c.error(
                mach_ptr,
                format!(
                    "peak speed {peak_velocity:.4e} m/s gives lattice Mach {mach:.3}, beyond the stability limit"
                ),
                json!(if given.is_some() { peak_velocity } else if dt_ptr == "/time/dt" { dt } else { tau }),
                &format!("Ma ≤ {MACH_STABILITY_LIMIT}: Δt ≤ {:.3e} s", dt_for(MACH_STABILITY_LIMIT)),
            );
        } else if mach > MACH_ACCURACY_LIMIT {
            c.warn(
                mach_ptr,
                format!(
                    "lattice Mach {mach:.3} exceeds the accuracy limit {MACH_ACCURACY_LIMIT} (compressibility error ~Ma²); Δt ≤ {:.3e} s keeps it below",
                    dt_for(MACH_ACCURACY_LIMIT)
                ),
                json!(mach),
            );
        }
        let lattice_bytes = lattice_bytes_estimate(&file, nx, ny);
        if lattice_bytes > limits.max_lattice_bytes {
            c.error(
                "/domain/spacing",
                format!("the {nx}×{ny} lattice needs {:.1} MiB", lattice_bytes as f64 / 1048576.0),
                json!(d.spacing),
                &format!(
                    "≤ {:.1} MiB of lattice: spacing ≥ {:.3e} m",
                    limits.max_lattice_bytes as f64 / 1048576.0,
                    d.spacing * (lattice_bytes as f64 / limits.max_lattice_bytes as f64).sqrt()
                ),
            );
        }
        let nu_l = units.viscosity_to_lattice(fl.viscosity);
        let accel = [
            units.force_density_to_lattice(fl.body_force[0]),
            units.force_density_to_lattice(fl.body_force[1]),
        ];
        let cell_re = cell_reynolds(peak_velocity, d.spacing, fl.viscosity);
        let derived = Derived {
            nx,
            ny,
            h: d.spacing,
            dt,
            tau,
            nu_lattice: nu_l,
            peak_velocity,
            peak_velocity_given: given.is_some(),
            mach_max: mach,
            cell_reynolds: cell_re,
            domain_reynolds: peak_velocity * d.width.min(d.height) / fl.viscosity,
            steps,
            collision: collision.name().into(),
            precision: precision_of(fl.precision).name().into(),
            body_force_lattice: accel,
            lattice_bytes,
        };
        let vel = |v: [f64; 2]| [units.velocity_to_lattice(v[0]), units.velocity_to_lattice(v[1])];
        let convert = |side: Side, spec: &BoundarySpec| -> Boundary {
            let len = if matches!(side, Side::Left | Side::Right) { ny } else { nx };
            match spec {
                BoundarySpec::Periodic => Boundary::Periodic,
                BoundarySpec::Wall { velocity } => Boundary::Wall { velocity: vel(*velocity) },
                BoundarySpec::VelocityInlet { velocity, profile } => {
                    let u = vel(*velocity);
                    let profile = (0..len)
                        .map(|j| match profile {
                            ProfileSpec::Uniform => u,
                            ProfileSpec::Parabolic => {
                                let s = j as f64 + 0.5;
                                let k = 4.0 * s * (len as f64 - s) / (len as f64 * len as f64);
                                [u[0] * k, u[1] * k]
                            }
                        })
                        .collect();
                    Boundary::VelocityInlet { profile }
                }
                BoundarySpec::PressureOutlet { pressure } => Boundary::PressureOutlet {
                    density: units.pressure_to_lattice_density(*pressure),
                },
            }
        };
        let boundaries = Boundaries {
            left: convert(Side::Left, &b.left),
            right: convert(Side::Right, &b.right),
            bottom: convert(Side::Bottom, &b.bottom),
            top: convert(Side::Top, &b.top),
        };
        let initial = match (&fl.initial, poiseuille_axis) {
            (InitialSpec::Uniform { velocity }, _) => InitialState::Uniform(vel(*velocity)),
            (InitialSpec::Poiseuille, Some(axis)) => InitialState::Poiseuille {
                axis,
                accel: accel[axis],
                nu: nu_l,
                width: if axis == 0 { ny } else { nx },
            },
            (InitialSpec::ShearLayer { velocity, thickness, perturbation }, _) => {
                InitialState::ShearLayer {
                    speed: units.velocity_to_lattice(*velocity),
                    thickness: *thickness,
                    perturbation: *perturbation,
                    nx,
                    ny,
                }
            }
            _ => InitialState::Rest,
        };
        let fluid = FluidParams { nx, ny, tau, collision, boundaries, body_force: accel };
        let monitor = MonitorConfig {
            every: m.every.max(1),
            limits: MonitorLimits {
                density_min: m.density_min,
                density_max: m.density_max,
                mach_max: m.mach_max,
            },
        };
        result = Some((units, fluid, initial, monitor, derived));
    }

    if c.issues.iter().any(|i| i.severity == Severity::Error) {
        return Err(c.issues);
    }
    match result {
        Some((units, fluid, initial, monitor, derived)) => Ok(Validated {
            precision: precision_of(file.fluid.precision),
            observe_every: output.every,
            output,
            file,
            units,
            fluid,
            initial,
            monitor,
            derived,
            warnings: c.issues,
            particles,
        }),
        None => Err(c.issues),
    }
}

impl Validated {
    /// Whether some disk moves (is not fixed).
    pub fn has_moving_particles(&self) -> bool {
        self.particles.as_ref().is_some_and(|p| p.disks.iter().any(|d| !d.fixed))
    }
}

/// Bytes of the fluid a scenario builds on an `nx × ny` lattice (see
/// [`Derived::lattice_bytes`]): the per-cell buffers, and for IMB the solid map's list of
/// covered cells (a cell and its index per covered cell, up to `π (r/h + 1)²` cells a disk).
fn lattice_bytes_estimate(file: &ScenarioFile, nx: usize, ny: usize) -> u64 {
    let cells = (nx as u64) * (ny as u64);
    let mut bytes = lattice_bytes_per_cell(file) * cells;
    if file.coupling.method == CouplingMethodSpec::Imb && file.domain.spacing > 0.0 {
        let h = file.domain.spacing;
        let covered: f64 = file
            .particles
            .iter()
            .map(|p| {
                let (n, r) = match p {
                    ParticleSpec::Disk { radius, .. } => (1.0, *radius),
                    ParticleSpec::Lattice { count, radius, .. } => {
                        (f64::from(count[0]) * f64::from(count[1]), *radius)
                    }
                };
                n * std::f64::consts::PI * (r.max(0.0) / h + 1.0).powi(2)
            })
            .sum();
        let per_covered = (std::mem::size_of::<crate::lbm::SolidCell>() + 8) as u64;
        // `as` saturates a non-finite or huge estimate; the lattice bounds it anyway.
        bytes += (covered.min(cells as f64) as u64) * per_covered;
    }
    bytes
}

/// Bytes per cell of the fluid a scenario builds (see [`Derived::lattice_bytes`]).
fn lattice_bytes_per_cell(file: &ScenarioFile) -> u64 {
    let b = &file.domain.boundaries;
    let outlet = [&b.left, &b.right, &b.bottom, &b.top]
        .iter()
        .any(|s| matches!(s, BoundarySpec::PressureOutlet { .. }));
    let float = precision_of(file.fluid.precision).bytes() as u64;
    let buffers = if outlet { 2 } else { 1 };
    let coupling = match (disk_count(&file.particles), file.coupling.method) {
        (0, _) => 0,
        (_, CouplingMethodSpec::Imb) => crate::lbm::SOLID_MAP_BYTES_PER_CELL as u64,
        (_, CouplingMethodSpec::Ibm) => 2 * float,
    };
    buffers * 9 * float + coupling
}

/// The solver's precision for the wire form's.
fn precision_of(p: PrecisionSpec) -> Precision {
    match p {
        PrecisionSpec::F64 => Precision::F64,
        PrecisionSpec::F32 => Precision::F32,
    }
}
