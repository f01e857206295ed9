//! `--set KEY=VALUE` overrides: replace any scenario key by its dotted path before parsing.
//!
//! The value is parsed as JSON, and taken as a string when it is not JSON (`--set
//! fluid.collision=mrt`). Missing objects along the path are created. Setting one of the
//! mutually exclusive `time.dt` / `time.tau` removes the other, so a scene given with `dt` can
//! be re-run at a chosen `τ`.

use serde_json::{Map, Value};
use thiserror::Error;

/// A malformed override.
#[derive(Debug, Error, PartialEq)]
pub enum OverrideError {
    /// Not of the form `KEY=VALUE`.
    #[error("override `{0}` is not of the form KEY=VALUE")]
    Syntax(String),
    /// The path runs through something that is not an object or array.
    #[error("override `{key}`: `{segment}` is not an object or array in the scenario")]
    NotContainer {
        /// The dotted key.
        key: String,
        /// The segment that could not be entered.
        segment: String,
    },
    /// An array index that is not a number or is out of range.
    #[error("override `{key}`: bad array index `{segment}`")]
    BadIndex {
        /// The dotted key.
        key: String,
        /// The offending segment.
        segment: String,
    },
}

/// Applies `KEY=VALUE` to a scenario value.
pub fn apply_override(doc: &mut Value, assignment: &str) -> Result<(), OverrideError> {
    let (key, raw) =
        assignment.split_once('=').ok_or_else(|| OverrideError::Syntax(assignment.into()))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(OverrideError::Syntax(assignment.into()));
    }
    let value: Value = serde_json::from_str(raw).unwrap_or_else(|_| Value::String(raw.to_string()));
    let segments: Vec<&str> = key.split('.').collect();
    let mut cur = doc;
    for (k, seg) in segments.iter().enumerate() {
        let last = k + 1 == segments.len();
        cur = match cur {
            Value::Object(map) => {
                if last {
                    if segments.len() >= 2 && segments[k - 1] == "time" {
                        let other = match *seg {
                            "dt" => Some("tau"),
                            "tau" => Some("dt"),
                            _ => None,
                        };
                        if let Some(o) = other {
                            map.remove(o);
                        }
                    }
                    map.insert((*seg).to_string(), value);
                    return Ok(());
                }
                map.entry((*seg).to_string()).or_insert_with(|| Value::Object(Map::new()))
            }
            Value::Array(items) => {
                let idx: usize = seg.parse().map_err(|_| OverrideError::BadIndex {
                    key: key.into(),
                    segment: (*seg).into(),
                })?;
                let len = items.len();
                let slot = items.get_mut(idx).ok_or(OverrideError::BadIndex {
                    key: key.into(),
                    segment: format!("{seg} (length {len})"),
                })?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                return Err(OverrideError::NotContainer {
                    key: key.into(),
                    segment: (*seg).into(),
                });
            }
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn sets_nested_keys_and_parses_values() {
        let mut v = json!({"fluid": {"viscosity": 1e-6}, "time": {"dt": 1e-4, "duration": 1.0}});
        apply_override(&mut v, "fluid.collision=mrt").expect("set");
        apply_override(&mut v, "fluid.body_force=[1.5, 0]").expect("set");
        apply_override(&mut v, "time.tau=0.6").expect("set");
        apply_override(&mut v, "output.every=10").expect("set");
        assert_eq!(v["fluid"]["collision"], json!("mrt"));
        assert_eq!(v["fluid"]["body_force"], json!([1.5, 0]));
        assert_eq!(v["time"], json!({"tau": 0.6, "duration": 1.0}));
        assert_eq!(v["output"]["every"], json!(10));
        apply_override(&mut v, "fluid.body_force.1=2").expect("set");
        assert_eq!(v["fluid"]["body_force"], json!([1.5, 2]));
    }

    #[test]
    fn rejects_malformed_overrides() {
        let mut v = json!({"a": 1, "b": [1]});
        assert!(matches!(apply_override(&mut v, "novalue"), Err(OverrideError::Syntax(_))));
        assert!(matches!(apply_override(&mut v, "a.b=1"), Err(OverrideError::NotContainer { .. })));
        assert!(matches!(apply_override(&mut v, "b.5=1"), Err(OverrideError::BadIndex { .. })));
    }
}
