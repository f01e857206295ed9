//! Scenarios: the JSON a user writes (SI units), its strict parsing, its validation into typed
//! lattice-unit values, and building the [`Simulation`] it describes.
//!
//! ```text
//! text ──parse──▶ ScenarioFile (schema) ──validate──▶ Validated ──build──▶ Simulation
//! ```

pub mod overrides;
pub mod schema;
pub mod validate;

use serde_json::Value;
use thiserror::Error;

pub use overrides::{OverrideError, apply_override};
pub use schema::ScenarioFile;
pub use validate::{
    Derived, FieldKind, InitialState, Issue, OutputPlan, ParticlesConfig, Severity, Validated,
    ValidationLimits, validate,
};

use crate::coupling::{IbmCoupling, Method, ParticlePhase, Simulation};
use crate::dem::{DemParams, DemSolver, ParticleSet, WallSet};
use crate::imb::ImbCoupling;
use crate::lbm::{Fluid, LbmError};

/// Why a scenario was not accepted.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// The text is not JSON, or does not fit the schema.
    #[error("{pointer}: {message}")]
    Parse {
        /// JSON pointer of the offending place (`""` for the document).
        pointer: String,
        /// What the parser said.
        message: String,
    },
    /// The scenario parsed but is invalid; every issue found is listed.
    #[error("invalid scenario: {}", .0.iter().filter(|i| i.severity == Severity::Error).map(|i| i.to_string()).collect::<Vec<_>>().join("; "))]
    Invalid(Vec<Issue>),
}

impl ScenarioError {
    /// The issues as a list (a parse error is one issue).
    pub fn issues(&self) -> Vec<Issue> {
        match self {
            ScenarioError::Parse { pointer, message } => vec![Issue {
                pointer: pointer.clone(),
                severity: Severity::Error,
                message: message.clone(),
                value: None,
                allowed: Some("see api/scenario.schema.json".into()),
            }],
            ScenarioError::Invalid(v) => v.clone(),
        }
    }
}

/// Converts a serde path (`a.b[2].c`) to a JSON pointer (`/a/b/2/c`, `~` and `/` escaped).
pub fn path_to_pointer(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for seg in path.iter() {
        out.push('/');
        match seg {
            Segment::Seq { index } => out.push_str(&index.to_string()),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                out.push_str(&key.replace('~', "~0").replace('/', "~1"))
            }
            Segment::Unknown => out.push('?'),
        }
    }
    out
}

/// Parses JSON text into a value (syntax errors carry line and column).
pub fn parse_value(text: &str) -> Result<Value, ScenarioError> {
    serde_json::from_str(text).map_err(|e| ScenarioError::Parse {
        pointer: String::new(),
        message: format!("malformed JSON at line {}, column {}: {e}", e.line(), e.column()),
    })
}

/// Deserialises a JSON value into the wire type, naming the offending field on failure.
pub fn parse_file(value: Value) -> Result<ScenarioFile, ScenarioError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let pointer = path_to_pointer(e.path());
        ScenarioError::Parse { pointer, message: e.into_inner().to_string() }
    })
}

/// Parses and validates a JSON value.
pub fn from_value(value: Value, limits: &ValidationLimits) -> Result<Validated, ScenarioError> {
    let file = parse_file(value)?;
    validate(file, limits).map_err(ScenarioError::Invalid)
}

/// Parses and validates scenario text.
pub fn from_json(text: &str, limits: &ValidationLimits) -> Result<Validated, ScenarioError> {
    from_value(parse_value(text)?, limits)
}

/// The scenarios shipped with Slurry, by name (the files in `scenarios/`).
pub const BUNDLED: &[(&str, &str)] = &[
    ("poiseuille-channel", include_str!("../../scenarios/poiseuille-channel.json")),
    ("inlet-outlet-channel", include_str!("../../scenarios/inlet-outlet-channel.json")),
    ("settling-disk", include_str!("../../scenarios/settling-disk.json")),
    ("packed-bed", include_str!("../../scenarios/packed-bed.json")),
    ("channel-migration", include_str!("../../scenarios/channel-migration.json")),
    ("shear-layer", include_str!("../../scenarios/shear-layer.json")),
];

/// The text of a bundled scenario.
pub fn bundled(name: &str) -> Option<&'static str> {
    BUNDLED.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The JSON Schema of the scenario format (draft 2020-12), as published in
/// `api/scenario.schema.json`.
pub fn json_schema() -> Value {
    serde_json::to_value(schemars::schema_for!(ScenarioFile)).unwrap_or(Value::Null)
}

impl Validated {
    /// Builds the simulation the scenario describes.
    pub fn build(&self) -> Result<Simulation, LbmError> {
        let initial = self.initial.clone();
        let fluid = Fluid::new(self.fluid.clone(), self.precision, |x, y| initial.at(x, y))?;
        let sim = Simulation::new(
            fluid,
            self.units,
            self.derived.steps,
            self.monitor,
            self.observe_every,
        );
        let Some(pc) = &self.particles else { return Ok(sim) };
        let b = &self.fluid.boundaries;
        let (w, h) = (self.file.domain.width, self.file.domain.height);
        let wall = |periodic: bool, at: f64| (!periodic).then_some(at);
        let (px, py) = (b.left.is_periodic(), b.bottom.is_periodic());
        let params = DemParams {
            contact: pc.contact,
            gravity: pc.gravity,
            global_damping: pc.global_damping,
            walls: WallSet {
                left: wall(px, 0.0),
                right: wall(px, w),
                bottom: wall(py, 0.0),
                top: wall(py, h),
            },
            periodic: [px.then_some(w), py.then_some(h)],
            max_overlap_fraction: 0.1,
            fluid_density: self.file.fluid.density,
        };
        let mut set = ParticleSet::default();
        for d in &pc.disks {
            set.push(*d);
        }
        let dem = DemSolver::new(params, set);
        let substeps = pc
            .substeps
            .unwrap_or_else(|| dem.substeps_for(self.units.dt, DemSolver::STEPS_PER_CONTACT));
        let method = match &pc.ibm {
            None => Method::Imb(ImbCoupling::new(
                pc.weighting,
                self.fluid.tau,
                self.fluid.nx,
                self.fluid.ny,
                [px, py],
            )),
            Some(ibm) => {
                // The marker rings, retracted inside the surfaces.
                let radii: Vec<f64> =
                    pc.disks.iter().map(|d| d.radius / self.units.h - ibm.retraction).collect();
                let counts: Vec<usize> = radii
                    .iter()
                    .map(|r| {
                        ibm.markers.unwrap_or_else(|| crate::ibm::markers::default_count(2.0 * r))
                    })
                    .collect();
                let grid =
                    crate::ibm::Grid { nx: self.fluid.nx, ny: self.fluid.ny, periodic: [px, py] };
                Method::Ibm(Box::new(IbmCoupling::new(
                    ibm.forcing,
                    ibm.internal,
                    &radii,
                    &counts,
                    grid,
                )))
            }
        };
        Ok(sim.with_particles(ParticlePhase::new(dem, method, substeps)))
    }

    /// The accepted scenario as JSON (defaults filled in).
    pub fn accepted_json(&self) -> Value {
        serde_json::to_value(&self.file).unwrap_or(Value::Null)
    }
}
