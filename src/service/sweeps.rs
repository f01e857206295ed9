//! Sweeps through the service: `POST /v1/sweeps` plans the product of settings exactly as
//! `slurry sweep` does, queues one job per point that runs (all or none), and stores which job
//! runs which point. A sweep's state is its jobs'; its files (`sweep.csv`, `sweep.json`,
//! `tradeoff.svg`, `sweep.md`) are made from their stored summaries once every job has ended.
//!
//! Jobs run side by side on the service's workers, so a sweep's wall times include that
//! sharing; for a cost curve to compare with `slurry sweep`, run the service with one worker.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::scenario::{self, Issue, Severity, Validated};
use crate::service::db::{DbError, JobStatus, SweepRow};
use crate::service::jobs::{Jobs, Origin, SubmitError, now};
use crate::sweep::{
    Axis, PointStatus, Probe, ReferenceChoice, RunFacts, Sweep, SweepError, SweepReport,
};

/// The body of `POST /v1/sweeps`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// The base scenario: a scenario object, or the name of a bundled one.
    pub scenario: Value,
    /// What varies, in order (the last varies fastest).
    pub vary: Vec<VaryRequest>,
    /// `auto` (default), `poiseuille`, `sangani-acrivos`, `ergun`, `wan-turek` or
    /// `finest`.
    #[serde(default = "default_reference")]
    pub reference: String,
    /// Target relative errors of the recommendations (default 0.01, 0.05, 0.1).
    #[serde(default)]
    pub targets: Option<Vec<f64>>,
    /// Key naming a point's plot series (default `coupling.method` if varied, else the first).
    #[serde(default)]
    pub series: Option<String>,
}

fn default_reference() -> String {
    "auto".into()
}

/// One varied key.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VaryRequest {
    /// Dotted scenario key.
    pub key: String,
    /// Its values (JSON).
    pub values: Vec<Value>,
}

/// What is stored of a sweep's plan.
#[derive(Debug, Serialize, Deserialize)]
struct Plan {
    base: Value,
    axes: Vec<(String, Vec<String>)>,
    reference: String,
    targets: Vec<f64>,
    series: String,
}

/// One point as stored: the job that runs it, or why none does.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct StoredPoint {
    index: usize,
    settings: Vec<(String, String)>,
    job: Option<String>,
    status: Option<PointStatus>,
    reason: Option<String>,
}

/// Why a sweep was not created.
#[derive(Debug)]
pub enum CreateError {
    /// The request is invalid (JSON pointers into the request body).
    Invalid(Vec<Issue>),
    /// The queue has no room for every point.
    Queue(SubmitError),
    /// The database failed.
    Db(DbError),
}

fn issue(pointer: &str, message: impl Into<String>, value: Value, allowed: &str) -> Issue {
    Issue {
        pointer: pointer.into(),
        severity: Severity::Error,
        message: message.into(),
        value: Some(value),
        allowed: Some(allowed.into()),
    }
}

fn invalid(pointer: &str, e: &SweepError) -> CreateError {
    CreateError::Invalid(vec![issue(pointer, e.to_string(), Value::Null, "see api/openapi.yaml")])
}

fn plan_of(jobs: &Jobs, p: &Plan) -> Result<Sweep, SweepError> {
    let axes = p
        .axes
        .iter()
        .map(|(key, values)| Axis { key: key.clone(), values: values.clone() })
        .collect();
    let choice = ReferenceChoice::parse(&p.reference)?;
    let mut sweep = Sweep::plan(p.base.clone(), axes, choice, *jobs.limits())?;
    sweep.series_key = p.series.clone();
    sweep.targets = p.targets.clone();
    Ok(sweep)
}

/// Plans and queues a sweep; `derived` gives a job's derived parameters.
pub fn create(
    jobs: &Jobs,
    req: SweepRequest,
    derived: impl Fn(&Validated) -> Value,
    origin: &Origin,
) -> Result<(SweepRow, Value), CreateError> {
    let base = match &req.scenario {
        Value::String(name) => match scenario::bundled(name) {
            Some(t) => scenario::parse_value(t).map_err(|e| invalid_scenario(&e))?,
            None => {
                let names: Vec<&str> = scenario::BUNDLED.iter().map(|(n, _)| *n).collect();
                return Err(CreateError::Invalid(vec![issue(
                    "/scenario",
                    "no bundled scenario of that name",
                    json!(name),
                    &names.join(", "),
                )]));
            }
        },
        v => v.clone(),
    };
    if let Err(e) = scenario::from_value(base.clone(), jobs.limits()) {
        return Err(invalid_scenario(&e));
    }
    let mut axes = Vec::new();
    for (k, d) in req.vary.iter().enumerate() {
        let values: Vec<String> = d.values.iter().map(Value::to_string).collect();
        let axis = Axis::parse(&format!("{}={}", d.key, values.join(",")))
            .map_err(|e| invalid(&format!("/vary/{k}"), &e))?;
        axes.push(axis);
    }
    let choice = ReferenceChoice::parse(&req.reference).map_err(|e| invalid("/reference", &e))?;
    let mut sweep =
        Sweep::plan(base.clone(), axes.clone(), choice, *jobs.limits()).map_err(|e| match e {
            SweepError::Reference(_) => invalid("/reference", &e),
            _ => invalid("/vary", &e),
        })?;
    if let Some(s) = &req.series {
        sweep.series_key = s.clone();
    }
    if let Some(t) = &req.targets {
        if let Some(k) = t.iter().position(|t| !(t.is_finite() && *t > 0.0)) {
            return Err(CreateError::Invalid(vec![issue(
                &format!("/targets/{k}"),
                "a target is a positive relative error",
                json!(t[k]),
                "> 0 (0.01 = 1 %)",
            )]));
        }
        sweep.targets = t.clone();
    }
    // Each point: queued as a job, or refused with its reason.
    let mut seen = Vec::new();
    let mut points = Vec::new();
    let mut batch = Vec::new();
    for p in &sweep.points {
        let mut stored = StoredPoint {
            index: p.index,
            settings: p.settings.clone(),
            job: None,
            status: None,
            reason: None,
        };
        match sweep.prepare(p, &mut seen) {
            Err(done) => {
                stored.status = Some(done.status);
                stored.reason = done.reason;
            }
            Ok((v, _)) => {
                // The jobs record, so their recording limit applies.
                match scenario::from_value(v.accepted_json(), jobs.limits()) {
                    Ok(v) => batch.push((points.len(), v)),
                    Err(e) => {
                        stored.status = Some(PointStatus::Invalid);
                        stored.reason = Some(e.to_string());
                    }
                }
            }
        }
        points.push(stored);
    }
    if batch.len() > jobs.queue_limit() {
        return Err(CreateError::Invalid(vec![issue(
            "/vary",
            format!(
                "the sweep has {} runnable points, more than the service's queue holds",
                batch.len()
            ),
            json!(batch.len()),
            &format!(
                "at most {} runnable points (the service's --queue-limit)",
                jobs.queue_limit()
            ),
        )]));
    }
    let with_derived: Vec<(&Validated, Value)> =
        batch.iter().map(|(_, v)| (v, derived(v))).collect();
    let plan = Plan {
        base,
        axes: axes.iter().map(|a| (a.key.clone(), a.values.clone())).collect(),
        reference: sweep.reference.name().into(),
        targets: sweep.targets.clone(),
        series: sweep.series_key.clone(),
    };
    let mut made = None;
    // The sweep row is written with its jobs, in one transaction, before any job is queued.
    jobs.submit_batch(&with_derived, origin, |rows| {
        for ((k, _), row) in batch.iter().zip(rows) {
            points[*k].job = Some(row.id.clone());
        }
        let row = SweepRow {
            id: uuid::Uuid::now_v7().to_string(),
            created: now(),
            plan: serde_json::to_string(&plan).unwrap_or_default(),
            points: serde_json::to_string(&points).unwrap_or_default(),
            owner: origin.owner.clone(),
        };
        made = Some(row.clone());
        Some(row)
    })
    .map_err(CreateError::Queue)?;
    let row = made.ok_or(CreateError::Queue(SubmitError::ShuttingDown))?;
    let status = status(jobs, &row).map_err(CreateError::Db)?;
    Ok((row, status))
}

fn invalid_scenario(e: &scenario::ScenarioError) -> CreateError {
    CreateError::Invalid(
        e.issues()
            .into_iter()
            .map(|mut i| {
                i.pointer = format!("/scenario{}", i.pointer);
                i
            })
            .collect(),
    )
}

fn stored_points(row: &SweepRow) -> Vec<StoredPoint> {
    serde_json::from_str(&row.points).unwrap_or_default()
}

/// The sweep's state: `accepted` (no point started), `running`, `successful` (every job ended;
/// failed runs are results too) or `dismissed` (every job was dismissed), with each point.
pub fn status(jobs: &Jobs, row: &SweepRow) -> Result<Value, DbError> {
    let plan: Value = serde_json::from_str(&row.plan).unwrap_or(Value::Null);
    let mut counts = serde_json::Map::new();
    let mut list = Vec::new();
    let (mut open, mut started, mut ran, mut dismissed) = (0, 0, 0, 0);
    for p in stored_points(row) {
        let (state, message) = match &p.job {
            Some(id) => match jobs.db().get(id)? {
                Some(j) => {
                    ran += 1;
                    match j.status {
                        JobStatus::Accepted => open += 1,
                        JobStatus::Running => {
                            open += 1;
                            started += 1;
                        }
                        JobStatus::Dismissed => dismissed += 1,
                        _ => started += 1,
                    }
                    (j.status.name().to_string(), j.message)
                }
                None => {
                    ran += 1;
                    dismissed += 1;
                    ("dismissed".to_string(), "the job was deleted".to_string())
                }
            },
            None => (
                p.status.unwrap_or(PointStatus::Invalid).to_string(),
                p.reason.clone().unwrap_or_default(),
            ),
        };
        *counts.entry(state.clone()).or_insert(json!(0)) =
            json!(counts.get(&state).and_then(Value::as_u64).unwrap_or(0) + 1);
        let settings: serde_json::Map<String, Value> =
            p.settings.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
        list.push(json!({
            "index": p.index, "settings": settings, "jobID": p.job,
            "status": state, "message": message,
        }));
    }
    let state = if open > 0 {
        if started > 0 { "running" } else { "accepted" }
    } else if ran > 0 && dismissed == ran {
        "dismissed"
    } else {
        "successful"
    };
    let id = &row.id;
    Ok(json!({
        "sweepID": id,
        "status": state,
        "created": row.created,
        "reference": plan["reference"],
        "axes": plan["axes"],
        "counts": counts,
        "points": list,
        "links": [
            {"href": format!("/v1/sweeps/{id}"), "rel": "self", "type": "application/json"},
            {"href": format!("/v1/sweeps/{id}/artifacts/sweep.json"), "rel": "results", "type": "application/json"},
            {"href": format!("/v1/sweeps/{id}/artifacts/sweep.csv"), "rel": "results", "type": "text/csv"},
            {"href": format!("/v1/sweeps/{id}/artifacts/tradeoff.svg"), "rel": "results", "type": "image/svg+xml"},
            {"href": format!("/v1/sweeps/{id}/artifacts/sweep.md"), "rel": "results", "type": "text/markdown"},
        ],
    }))
}

/// The facts of a finished job from its stored summary.
fn facts_of(summary: &Value) -> (RunFacts, Option<Probe>) {
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let status = summary["status"].as_str().and_then(PointStatus::parse);
    let status = status.unwrap_or(PointStatus::Failed);
    let facts = RunFacts {
        completed: status == PointStatus::Completed,
        status,
        reason: summary["reason"].as_str().map(String::from),
        steps: summary["steps"].as_u64().unwrap_or(0),
        wall_time: f(&summary["wall_time"]),
        mlups: f(&summary["mlups"]),
        stage_times: summary["stage_times"]
            .as_object()
            .map(|m| m.iter().map(|(k, v)| (k.clone(), f(v))).collect())
            .unwrap_or_default(),
        ibm_iterations_mean: summary["particles"]["ibm"]["iterations_mean"].as_f64(),
        mean_velocity: [
            f(&summary["fluid"]["mean_velocity"][0]),
            f(&summary["fluid"]["mean_velocity"][1]),
        ],
        max_speed: f(&summary["fluid"]["max_speed"]),
    };
    (facts, serde_json::from_value(summary["probe"].clone()).ok())
}

/// Why a sweep's report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The database failed.
    #[error(transparent)]
    Db(#[from] DbError),
    /// The stored plan no longer plans (a changed limit, or a corrupt row).
    #[error("sweep {0}: its stored plan no longer plans: {1}")]
    Plan(String, String),
}

/// The sweep's report, once every job has ended (`None` before). The points are prepared
/// again from the stored plan under the service's current limits.
pub fn report(
    jobs: &Jobs,
    row: &SweepRow,
    threads: usize,
) -> Result<Option<SweepReport>, ReportError> {
    let plan = serde_json::from_str::<Plan>(&row.plan)
        .map_err(|e| ReportError::Plan(row.id.clone(), e.to_string()))?;
    let sweep =
        plan_of(jobs, &plan).map_err(|e| ReportError::Plan(row.id.clone(), e.to_string()))?;
    let mut seen = Vec::new();
    let mut results = Vec::new();
    for (sp, p) in stored_points(row).iter().zip(&sweep.points) {
        let r = match (sweep.prepare(p, &mut seen), &sp.job) {
            (Err(done), _) => *done,
            (Ok((_, mut out)), None) => {
                out.status = sp.status.unwrap_or(PointStatus::Invalid);
                out.reason = sp.reason.clone();
                out
            }
            (Ok((v, mut out)), Some(id)) => {
                let Some(j) = jobs.db().get(id)? else {
                    out.status = PointStatus::Dismissed;
                    out.reason = Some("the job was deleted".into());
                    results.push(out);
                    continue;
                };
                if !j.status.is_final() {
                    return Ok(None);
                }
                let summary: Option<Value> =
                    j.summary.as_deref().and_then(|s| serde_json::from_str(s).ok());
                match summary.map(|s| facts_of(&s)) {
                    Some((facts, Some(probe))) => sweep.complete(out, &v, &facts, &probe),
                    _ => {
                        // No stored run summary (dismissed before it ran, or an internal
                        // failure): the run's own vocabulary, and the job's message.
                        out.status = match j.status {
                            JobStatus::Dismissed => PointStatus::Stopped,
                            _ => PointStatus::Failed,
                        };
                        out.reason = Some(j.message.clone());
                        out
                    }
                }
            }
        };
        results.push(r);
    }
    let mut report = sweep.finish(&format!("POST /v1/sweeps (sweep {})", row.id), results);
    report.threads = threads;
    Ok(Some(report))
}
