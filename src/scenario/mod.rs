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
pub mod strict;

use serde_json::Value;
use thiserror::Error;

pub use check::validate;
pub use issue::{Issue, Severity};
pub use model::{
    CheckpointPlan, Derived, InitialState, ParticlesConfig, Validated, ValidationLimits,
};
pub use overrides::{OverrideError, apply_override};
pub use plan::{FieldKind, OutputPlan, ParticleFields, SCENE_ONE_ENTITY_ABOVE, recording_bytes};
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

/// A JSON value whose objects hold each key once: RFC 8259 §4 leaves repeated names
/// undefined and serde_json keeps the last silently, so a scenario with `"tau"` twice would
/// run with whichever came second.
struct UniqueKeys(Value);

impl<'de> serde::Deserialize<'de> for UniqueKeys {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(UniqueKeysVisitor).map(UniqueKeys)
    }
}

struct UniqueKeysVisitor;

impl<'de> serde::de::Visitor<'de> for UniqueKeysVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_string()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = Vec::new();
        while let Some(UniqueKeys(v)) = seq.next_element()? {
            out.push(v);
        }
        Ok(Value::Array(out))
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = serde_json::Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if out.contains_key(&key) {
                return Err(serde::de::Error::custom(format!("the key {key:?} appears twice")));
            }
            let UniqueKeys(v) = map.next_value()?;
            out.insert(key, v);
        }
        Ok(Value::Object(out))
    }
}

/// Parses JSON text into a value (syntax errors carry line and column); an object with a
/// key twice is refused.
pub fn parse_value(text: &str) -> Result<Value, ScenarioError> {
    serde_json::from_str::<UniqueKeys>(text).map(|u| u.0).map_err(|e| ScenarioError::Parse {
        pointer: String::new(),
        message: format!("malformed JSON at line {}, column {}: {e}", e.line(), e.column()),
    })
}

/// The pointer of a deserialisation error: the path where it happened, and, for a missing
/// or unknown field, the field itself (`/domain/spacing`, not `/domain`). The path already
/// ends at an unknown key where the error came from reading it (a plain object), but not where
/// the object was buffered first (a tagged variant): the key is added only where it is not the
/// path's last segment.
fn error_pointer(path: &serde_path_to_error::Path, message: &str) -> String {
    let mut pointer = path_to_pointer(path);
    let unknown = message.starts_with("unknown field `");
    let field = ["missing field `", "unknown field `"]
        .iter()
        .find_map(|p| message.strip_prefix(p))
        .and_then(|rest| rest.split('`').next());
    if let Some(f) = field {
        let seg = format!("/{}", f.replace('~', "~0").replace('/', "~1"));
        if !(unknown && pointer.ends_with(&seg)) {
            pointer.push_str(&seg);
        }
    }
    pointer
}

/// Deserialises a JSON value into the wire type, naming the offending field on failure.
pub fn parse_file(value: Value) -> Result<ScenarioFile, ScenarioError> {
    serde_path_to_error::deserialize(strict::Strict(value)).map_err(|e| {
        let message = e.inner().to_string();
        let pointer = error_pointer(e.path(), &message);
        ScenarioError::Parse { pointer, message }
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
    ("many-disks", include_str!("../../scenarios/many-disks.json")),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn issue_pointers(v: Value) -> Vec<String> {
        match from_value(v, &ValidationLimits::default()) {
            Ok(_) => Vec::new(),
            Err(e) => e.issues().into_iter().map(|i| i.pointer).collect(),
        }
    }

    fn bundled_value(name: &str) -> Value {
        parse_value(bundled(name).expect("bundled")).expect("json")
    }

    #[test]
    fn a_key_given_twice_is_refused() {
        assert!(parse_value(r#"{"a": 1, "b": {"c": 2, "d": [1, {"e": 3}]}}"#).is_ok());
        for text in [r#"{"a": 1, "a": 2}"#, r#"{"b": [{"c": 1, "c": 1}]}"#] {
            let e = parse_value(text).expect_err(text);
            assert!(e.to_string().contains("appears twice"), "{e}");
        }
        // Numbers keep their kind.
        let v = parse_value(r#"{"i": -3, "u": 18446744073709551615, "f": 0.1}"#).expect("json");
        assert_eq!(
            (v["i"].as_i64(), v["u"].as_u64(), v["f"].as_f64()),
            (Some(-3), Some(u64::MAX), Some(0.1))
        );
    }

    #[test]
    fn missing_and_unknown_fields_are_pointed_at_themselves() {
        let mut v = bundled_value("settling-disk");
        v["domain"].as_object_mut().expect("domain").remove("spacing");
        assert_eq!(issue_pointers(v), vec!["/domain/spacing".to_string()]);
        let mut v = bundled_value("settling-disk");
        v["particles"][0]["colour"] = serde_json::json!("red");
        assert_eq!(issue_pointers(v), vec!["/particles/0/colour".to_string()]);
        // In a plain object as in a tagged variant, once (not `/fluid/tau/tau`).
        let mut v = bundled_value("settling-disk");
        v["fluid"]["tau"] = serde_json::json!(3);
        assert_eq!(issue_pointers(v), vec!["/fluid/tau".to_string()]);
        let mut v = bundled_value("settling-disk");
        v["bogus"] = serde_json::json!(1);
        assert_eq!(issue_pointers(v), vec!["/bogus".to_string()]);
    }

    #[test]
    fn a_variant_without_fields_takes_no_fields() {
        let mut v = bundled_value("poiseuille-channel");
        v["fluid"]["initial"] = serde_json::json!({"type": "rest"});
        assert!(issue_pointers(v.clone()).is_empty());
        v["fluid"]["initial"] = serde_json::json!({"type": "rest", "velocity": [1, 2]});
        assert_eq!(issue_pointers(v), vec!["/fluid/initial/velocity".to_string()]);
        let mut v = bundled_value("shear-layer");
        v["domain"]["boundaries"]["left"] = serde_json::json!({"type": "periodic", "x": 1});
        assert_eq!(issue_pointers(v), vec!["/domain/boundaries/left/x".to_string()]);
    }

    #[test]
    fn names_and_descriptions_are_bounded() {
        let mut v = bundled_value("settling-disk");
        v["name"] = serde_json::json!("n".repeat(201));
        v["description"] = serde_json::json!("d".repeat(4001));
        assert_eq!(issue_pointers(v), vec!["/name".to_string(), "/description".to_string()]);
        let schema = serde_json::to_value(json_schema()).expect("schema");
        assert_eq!(schema["properties"]["name"]["maxLength"], 200);
        assert_eq!(schema["$defs"]["DomainSpec"]["properties"]["spacing"]["exclusiveMinimum"], 0);
    }
}
