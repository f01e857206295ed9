//! Scenarios: the JSON a user writes (SI units), its strict parsing, its validation into typed
//! lattice-unit values, and building the [`Simulation`] it describes.
//!
//! ```text
//! text ──parse──▶ ScenarioFile (schema) ──validate──▶ Validated ──build──▶ Simulation
//! ```

mod build;
mod check;
mod issue;
mod model;
pub mod overrides;
pub mod plan;
pub mod schema;

use serde_json::Value;
use thiserror::Error;

pub use check::validate;
pub use issue::{Issue, Severity};
pub use model::{
    CheckpointPlan, Derived, InitialState, ParticlesConfig, Validated, ValidationLimits,
};
pub use overrides::{OverrideError, apply_override};
pub use plan::{FieldKind, OutputPlan};
pub use schema::ScenarioFile;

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
    ("square-array", include_str!("../../scenarios/square-array.json")),
    ("cylinder-channel", include_str!("../../scenarios/cylinder-channel.json")),
    ("channel-lift", include_str!("../../scenarios/channel-lift.json")),
    ("sedimentation", include_str!("../../scenarios/sedimentation.json")),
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
