//! Wire types of the HTTP API (`api/openapi.yaml`): the OGC API – Processes `statusInfo` of a
//! job, links, and RFC 9457 problem details.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde_json::{Value, json};

use crate::scenario::{Issue, Severity, Validated};
use crate::service::db::JobRow;
use crate::service::jobs::{MeasuredSpeed, estimate_mlups, speed_class};

/// A link (OGC / RFC 8288 style).
#[derive(Clone, Debug, Serialize)]
pub struct Link {
    /// Target URL (absolute path).
    pub href: String,
    /// Relation.
    pub rel: String,
    /// Media type of the target.
    #[serde(rename = "type")]
    pub media_type: String,
    /// Title.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub title: Option<String>,
}

impl Link {
    /// A link to `href` with relation `rel` and media type `media_type`.
    pub fn new(href: String, rel: &str, media_type: &str) -> Self {
        Link { href, rel: rel.into(), media_type: media_type.into(), title: None }
    }
}

/// The status of a job (OGC API – Processes Part 1, `statusInfo`), plus the derived lattice
/// parameters and the cost estimate.
#[derive(Clone, Debug, Serialize)]
pub struct StatusInfo {
    /// Job id (UUIDv7).
    #[serde(rename = "jobID")]
    pub job_id: String,
    /// Always `slurry-run`.
    #[serde(rename = "processID")]
    pub process_id: &'static str,
    /// Always `process`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// accepted | running | successful | failed | dismissed.
    pub status: &'static str,
    /// State or reason, human readable.
    pub message: String,
    /// Percent done.
    pub progress: u8,
    /// RFC 3339.
    pub created: String,
    /// RFC 3339, once running.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub started: Option<String>,
    /// RFC 3339, once ended.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finished: Option<String>,
    /// RFC 3339, last change.
    pub updated: String,
    /// The scenario's name.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Derived lattice parameters.
    pub lattice: Value,
    /// Cost estimate.
    pub estimate: Value,
    /// self, monitor (events), results.
    pub links: Vec<Link>,
    /// The warnings the run raised while it ran (Mach, overlap, unconverged IBM steps), each
    /// with its count and first step, once it has ended (from its summary).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<Value>,
    /// The principal it belongs to.
    #[serde(skip_serializing_if = "String::is_empty")]
    pub owner: String,
    /// When retention removed its files (RFC 3339); its status stays.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expired: Option<String>,
}

impl StatusInfo {
    /// The status of `row`, with `progress` overriding the stored one while it runs.
    pub fn of(row: &JobRow, progress: Option<u8>) -> Self {
        let d: Value = serde_json::from_str(&row.derived).unwrap_or(Value::Null);
        let base = format!("/v1/jobs/{}", row.id);
        let mut links = vec![
            Link::new(base.clone(), "self", "application/json"),
            Link::new(format!("{base}/events"), "monitor", "text/event-stream"),
        ];
        if row.status.is_final() {
            links.push(Link::new(
                format!("{base}/results"),
                "http://www.opengis.net/def/rel/ogc/1.0/results",
                "application/json",
            ));
        }
        StatusInfo {
            job_id: row.id.clone(),
            process_id: "slurry-run",
            kind: "process",
            status: row.status.name(),
            message: row.message.clone(),
            progress: if row.status.is_final() {
                row.progress
            } else {
                progress.unwrap_or(row.progress)
            },
            created: row.created.clone(),
            started: row.started.clone(),
            finished: row.finished.clone(),
            updated: row.updated.clone(),
            name: row.name.clone(),
            lattice: d["lattice"].clone(),
            estimate: d["estimate"].clone(),
            links,
            warnings: run_warnings(row),
            owner: row.owner.clone(),
            expired: row.expired.clone(),
        }
    }
}

/// The run-time warnings in the stored summary of `row` (none before it ends).
fn run_warnings(row: &JobRow) -> Vec<Value> {
    let summary: Option<Value> = row.summary.as_deref().and_then(|s| serde_json::from_str(s).ok());
    let Some(Value::Array(all)) = summary.map(|mut s| s["warnings"].take()) else {
        return Vec::new();
    };
    all.into_iter().filter(|w| w["origin"] == "run").collect()
}

/// How far an assumed speed may be off, either way (2 ×): the development machine's figures
/// against another machine, another load, another recording rate.
pub const ASSUMED_SPREAD: f64 = 2.0;

/// How far a measured speed is taken to be off at least, either way (1.25 ×): the load of the
/// other jobs sharing the cores changes from one run to the next.
pub const MEASURED_SPREAD: f64 = 1.25;

/// The derived parameters, estimate and warnings of a validated scenario (stored with the job
/// and returned by validation). The estimate assumes the development machine's speed for the
/// scene's kind ([`estimate_mlups`]); [`crate::service::jobs::Jobs::derived`] replaces it by
/// the speed measured on the service's own jobs where it has one.
pub fn derived_of(v: &Validated) -> Value {
    let d = &v.derived;
    let cells = (d.nx as u64).saturating_mul(d.ny as u64);
    let particles = v.particles.as_ref().map_or(0, |p| p.disks.len());
    let mlups = estimate_mlups(v);
    let class = speed_class(v);
    let t = d.cell_updates() as f64 / (mlups * 1e6);
    json!({
        "lattice": d,
        "estimate": {
            "steps": d.steps,
            "cells": cells,
            "particles": particles,
            "memory_bytes": d.lattice_bytes,
            "cell_updates": d.cell_updates(),
            "expected_wall_time_s": t,
            "expected_wall_time_range_s": [t / ASSUMED_SPREAD, t * ASSUMED_SPREAD],
            "assumed_mlups": mlups,
            "class": class,
            "basis": "assumed",
            "basis_detail": format!(
                "no {class} job has succeeded on this service yet: the speed the 2-core development machine reaches for the kind, which can be off by {ASSUMED_SPREAD}× either way"
            ),
        },
        "warnings": v.warnings.iter().filter(|w| w.severity == Severity::Warning).collect::<Vec<&Issue>>(),
    })
}

/// Replaces an estimate's assumed speed (as [`derived_of`] makes it) by one measured on the
/// service's jobs of its kind: the median gives the expected time; the range runs from the
/// fastest job's speed to the slowest's, widened to at least [`MEASURED_SPREAD`] either way.
pub fn measured_estimate(e: &mut Value, m: &MeasuredSpeed) {
    let cu = e["cell_updates"].as_f64().unwrap_or(0.0);
    let at = |mlups: f64| cu / (mlups * 1e6);
    let t = at(m.median);
    let range = [at(m.fastest).min(t / MEASURED_SPREAD), at(m.slowest).max(t * MEASURED_SPREAD)];
    let class = e["class"].as_str().unwrap_or("").to_string();
    e["expected_wall_time_s"] = json!(t);
    e["expected_wall_time_range_s"] = json!(range);
    e["assumed_mlups"] = json!(m.median);
    e["basis"] = json!("measured");
    e["measured_jobs"] = json!(m.jobs);
    e["basis_detail"] = json!(format!(
        "the median speed of the {} newest successful {class} job(s) on this service, {:.0} MLUPS (slowest {:.0}, fastest {:.0})",
        m.jobs, m.median, m.slowest, m.fastest
    ));
}

/// An RFC 9457 problem (`application/problem+json`).
#[derive(Clone, Debug, Serialize)]
pub struct Problem {
    /// Problem type URI.
    #[serde(rename = "type")]
    pub kind: String,
    /// Short summary.
    pub title: String,
    /// HTTP status.
    pub status: u16,
    /// What happened here.
    pub detail: String,
    /// Validation issues: `{pointer, detail}` per issue.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<Value>,
    /// Seconds to wait before retrying (429, 503).
    #[serde(skip)]
    pub retry_after: Option<u32>,
}

impl Problem {
    /// A problem with `status`, a `slug` naming its type, a title and a detail.
    pub fn new(status: StatusCode, slug: &str, title: &str, detail: impl Into<String>) -> Self {
        Problem {
            kind: format!("https://slurry.invalid/problems/{slug}"),
            title: title.into(),
            status: status.as_u16(),
            detail: detail.into(),
            errors: Vec::new(),
            retry_after: None,
        }
    }

    /// 401: no token, or one that authenticates nobody.
    /// Its `WWW-Authenticate` challenge (RFC 6750 §3) follows from its type.
    pub fn unauthorized(invalid: bool) -> Self {
        if invalid {
            Problem::new(
                StatusCode::UNAUTHORIZED,
                "invalid-token",
                "Unauthorized",
                "the bearer token is unknown, revoked or malformed",
            )
        } else {
            Problem::new(
                StatusCode::UNAUTHORIZED,
                "unauthorized",
                "Unauthorized",
                "send Authorization: Bearer TOKEN (made by `slurry token create`)",
            )
        }
    }

    /// 403: the token's scope does not allow this.
    pub fn forbidden(detail: impl Into<String>) -> Self {
        Problem::new(StatusCode::FORBIDDEN, "forbidden", "Forbidden", detail)
    }

    /// 429 with `Retry-After`: a per-principal quota is used up.
    pub fn too_many(detail: impl Into<String>, retry_after: u32) -> Self {
        let mut p = Problem::new(StatusCode::TOO_MANY_REQUESTS, "quota", "Quota exceeded", detail);
        p.retry_after = Some(retry_after);
        p
    }

    /// 404 for an unknown job.
    pub fn no_job(id: &str) -> Self {
        Problem::new(StatusCode::NOT_FOUND, "not-found", "Not found", format!("no job {id}"))
    }

    /// 422 with every validation issue.
    pub fn invalid(issues: &[Issue]) -> Self {
        let errors: Vec<Value> = issues
            .iter()
            .filter(|i| i.severity == Severity::Error)
            .map(|i| {
                json!({
                    "pointer": i.pointer,
                    "detail": i.message,
                    "value": i.value,
                    "allowed": i.allowed,
                })
            })
            .collect();
        let mut p = Problem::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid-scenario",
            "Invalid scenario",
            format!("{} issue(s); see errors", errors.len()),
        );
        p.errors = errors;
        p
    }

    /// 503 with `Retry-After` (seconds).
    pub fn unavailable(
        slug: &str,
        title: &str,
        detail: impl Into<String>,
        retry_after: u32,
    ) -> Self {
        let mut p = Problem::new(StatusCode::SERVICE_UNAVAILABLE, slug, title, detail);
        p.retry_after = Some(retry_after);
        p
    }

    /// 500 with nothing internal in it (the cause goes to the log).
    pub fn internal(cause: &dyn std::fmt::Display) -> Self {
        tracing::error!(error = %cause, "internal error");
        Problem::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "Internal error",
            "the service failed; the cause is in its log",
        )
    }
}

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        let status = StatusCode::from_u16(self.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        let body = serde_json::to_vec(&self).unwrap_or_default();
        let mut r = (status, body).into_response();
        r.headers_mut()
            .insert(header::CONTENT_TYPE, HeaderValue::from_static("application/problem+json"));
        if let Some(s) = self.retry_after {
            r.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if status == StatusCode::UNAUTHORIZED {
            let c = if self.kind.ends_with("/invalid-token") {
                r#"Bearer realm="slurry", error="invalid_token""#
            } else {
                r#"Bearer realm="slurry""#
            };
            r.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static(c));
        }
        r
    }
}
