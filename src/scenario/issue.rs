//! The vocabulary of validation: an [`Issue`] names the field by JSON pointer (RFC 6901), with
//! the offending value and the allowed range; a [`Collector`] gathers them in the order the
//! checks run.

use serde::Serialize;
use serde_json::{Value, json};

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

/// The issues found so far, in the order the checks found them.
#[derive(Debug, Default)]
pub(crate) struct Collector {
    pub(crate) issues: Vec<Issue>,
}

impl Collector {
    /// Records an error at `pointer`: `value` is not in `allowed`.
    pub(crate) fn error(
        &mut self,
        pointer: &str,
        message: impl Into<String>,
        value: Value,
        allowed: &str,
    ) {
        self.issues.push(Issue {
            pointer: pointer.into(),
            severity: Severity::Error,
            message: message.into(),
            value: Some(value),
            allowed: Some(allowed.into()),
        });
    }

    /// Records a warning at `pointer`.
    pub(crate) fn warn(&mut self, pointer: &str, message: impl Into<String>, value: Value) {
        self.issues.push(Issue {
            pointer: pointer.into(),
            severity: Severity::Warning,
            message: message.into(),
            value: Some(value),
            allowed: None,
        });
    }

    /// Whether `v` is positive and finite; records an error naming `what` if not.
    pub(crate) fn positive(&mut self, pointer: &str, v: f64, what: &str) -> bool {
        if v.is_finite() && v > 0.0 {
            true
        } else {
            self.error(pointer, format!("{what} must be positive and finite"), json!(v), "> 0");
            false
        }
    }

    /// Whether both components are finite; records an error if not.
    pub(crate) fn finite_vec(&mut self, pointer: &str, v: [f64; 2]) -> bool {
        if v.iter().all(|c| c.is_finite()) {
            true
        } else {
            self.error(pointer, "components must be finite", json!(v), "finite numbers");
            false
        }
    }

    /// Whether an error has been recorded.
    pub(crate) fn has_errors(&self) -> bool {
        self.issues.iter().any(|i| i.severity == Severity::Error)
    }
}
