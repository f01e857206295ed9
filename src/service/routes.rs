//! The routes of `api/openapi.yaml`.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::sync::Arc;

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderName, HeaderValue, Method, StatusCode, header};
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::{Value, json};
use tower::ServiceExt;
use tower_http::cors::{Any, CorsLayer};
use tower_http::services::ServeFile;

use crate::scenario;
use crate::service::ServiceConfig;
use crate::service::db::JobStatus;
use crate::service::dto::{Link, Problem, StatusInfo, derived_of};
use crate::service::jobs::{Cancelled, Event, Jobs, SubmitError};

/// The OpenAPI document as written (`api/openapi.yaml`, in YAML's JSON-compatible flow style).
pub const OPENAPI: &str = include_str!("../../api/openapi.yaml");

/// The OpenAPI document as JSON: `api/openapi.yaml` without its comment lines.
pub fn openapi_json() -> Result<Value, serde_json::Error> {
    let text: String =
        OPENAPI.lines().filter(|l| !l.trim_start().starts_with('#')).collect::<Vec<_>>().join("\n");
    serde_json::from_str(&text)
}

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    /// The jobs.
    pub jobs: Arc<Jobs>,
    /// The configuration.
    pub config: Arc<ServiceConfig>,
}

/// Media type of MCAP files.
pub const MCAP_MEDIA_TYPE: &str = "application/vnd.mcap";

/// The service's router.
pub fn router(state: AppState) -> Router {
    // Browsers on other origins (a hosted viewer) may read, never submit or delete.
    let cors = CorsLayer::new()
        .allow_origin(Any)
        .allow_methods([Method::GET, Method::HEAD, Method::OPTIONS])
        .allow_headers([header::RANGE, HeaderName::from_static("last-event-id")])
        .expose_headers([
            header::ACCEPT_RANGES,
            header::CONTENT_RANGE,
            header::CONTENT_LENGTH,
            header::ETAG,
            header::LOCATION,
        ])
        .allow_private_network(true);
    let limit = state.config.max_body_bytes;
    Router::new()
        .route("/healthz", get(health))
        .route("/v1/openapi.json", get(openapi))
        .route("/v1/scenarios", get(list_scenarios))
        .route("/v1/scenarios/validate", post(validate))
        .route("/v1/scenarios/{name}", get(get_scenario))
        .route("/v1/jobs", post(submit).get(list_jobs))
        .route("/v1/jobs/{id}", get(get_job).delete(delete_job))
        .route("/v1/jobs/{id}/events", get(events))
        .route("/v1/jobs/{id}/results", get(results))
        .route("/v1/jobs/{id}/artifacts/{name}", get(artifact).head(artifact))
        .route("/v1/sweeps", post(create_sweep))
        .route("/v1/sweeps/{id}", get(get_sweep))
        .route("/v1/sweeps/{id}/artifacts/{name}", get(sweep_artifact))
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(limit))
        .layer(cors)
        .with_state(state)
}

async fn not_found(req: Request) -> Problem {
    Problem::new(
        StatusCode::NOT_FOUND,
        "not-found",
        "Not found",
        format!("no route {} {}", req.method(), req.uri().path()),
    )
}

/// Runs blocking work (the database, validation) off the async threads.
async fn blocking<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> Result<T, Problem> {
    tokio::task::spawn_blocking(f).await.map_err(|e| Problem::internal(&e))
}

/// The job row `id`, read off the async threads; 404 if there is none.
async fn job_row(s: &AppState, id: &str) -> Result<crate::service::db::JobRow, Problem> {
    let jobs = Arc::clone(&s.jobs);
    let id2 = id.to_string();
    match blocking(move || jobs.db().get(&id2)).await? {
        Ok(Some(row)) => Ok(row),
        Ok(None) => Err(Problem::no_job(id)),
        Err(e) => Err(Problem::internal(&e)),
    }
}

async fn health(State(s): State<AppState>) -> Response {
    let jobs = Arc::clone(&s.jobs);
    let queued = match blocking(move || jobs.db().queued_count()).await {
        Ok(q) => q,
        Err(p) => return p.into_response(),
    };
    match queued {
        Ok(q) => axum::Json(json!({"status": "ok", "workers": s.config.workers, "queued": q}))
            .into_response(),
        Err(e) => Problem::internal(&e).into_response(),
    }
}

async fn openapi() -> Response {
    match openapi_json() {
        Ok(v) => axum::Json(v).into_response(),
        Err(e) => Problem::internal(&e).into_response(),
    }
}

async fn list_scenarios() -> axum::Json<Value> {
    let items: Vec<Value> = scenario::BUNDLED
        .iter()
        .map(|(name, text)| {
            let v: Value = serde_json::from_str(text).unwrap_or(Value::Null);
            json!({
                "name": name,
                "description": v["description"],
                "links": [Link::new(format!("/v1/scenarios/{name}"), "self", "application/json")],
            })
        })
        .collect();
    axum::Json(json!({"scenarios": items}))
}

async fn get_scenario(Path(name): Path<String>) -> Response {
    match scenario::bundled(&name) {
        Some(text) => ([(header::CONTENT_TYPE, "application/json")], text).into_response(),
        None => Problem::new(
            StatusCode::NOT_FOUND,
            "not-found",
            "Not found",
            format!("no bundled scenario {name}"),
        )
        .into_response(),
    }
}

/// The body as a validated scenario, or the problem that stops it (400, 413, 415, 422),
/// validated off the async threads.
async fn accept_async(
    s: &AppState,
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<scenario::Validated, Problem> {
    require_json(headers)?;
    let s2 = s.clone();
    blocking(move || accept(&s2, body)).await?
}

fn accept(
    s: &AppState,
    body: Result<Bytes, BytesRejection>,
) -> Result<scenario::Validated, Problem> {
    let value = parse_body(s, body)?;
    scenario::from_value(value, s.jobs.limits()).map_err(|e| Problem::invalid(&e.issues()))
}

/// 415 unless the request says `Content-Type: application/json`.
fn require_json(headers: &HeaderMap) -> Result<(), Problem> {
    let json = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"));
    if json {
        return Ok(());
    }
    Err(Problem::new(
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
        "unsupported-media-type",
        "Unsupported media type",
        "send the request as Content-Type: application/json",
    ))
}

/// The body as JSON, or the problem that stops it (400, 413).
fn parse_body(s: &AppState, body: Result<Bytes, BytesRejection>) -> Result<Value, Problem> {
    let body = body.map_err(|e| match e {
        BytesRejection::FailedToBufferBody(_) => Problem::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "too-large",
            "Request body too large",
            format!("the body exceeds {} bytes", s.config.max_body_bytes),
        ),
        other => {
            Problem::new(StatusCode::BAD_REQUEST, "bad-request", "Bad request", other.body_text())
        }
    })?;
    let text = std::str::from_utf8(&body).map_err(|e| {
        Problem::new(StatusCode::BAD_REQUEST, "malformed-json", "Malformed JSON", e.to_string())
    })?;
    scenario::parse_value(text).map_err(|e| {
        Problem::new(StatusCode::BAD_REQUEST, "malformed-json", "Malformed JSON", e.to_string())
    })
}

async fn create_sweep(
    State(s): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    use crate::service::sweeps::{CreateError, SweepRequest, create};
    let s2 = s.clone();
    let made = blocking(move || {
        require_json(&headers)?;
        let value = parse_body(&s2, body)?;
        let req: SweepRequest = serde_path_to_error::deserialize(value).map_err(|e| {
            let pointer = scenario::path_to_pointer(e.path());
            Problem::invalid(&[scenario::Issue {
                pointer,
                severity: scenario::Severity::Error,
                message: e.into_inner().to_string(),
                value: None,
                allowed: Some("see SweepRequest in api/openapi.yaml".into()),
            }])
        })?;
        create(&s2.jobs, req, derived_of).map_err(|e| match e {
            CreateError::Invalid(issues) => Problem::invalid(&issues),
            CreateError::Queue(SubmitError::QueueFull { limit }) => {
                Problem::unavailable("queue-full", "Queue full", format!("the queue ({limit} jobs) has no room for every point of the sweep; nothing was queued"), 30)
            }
            CreateError::Queue(SubmitError::ShuttingDown) => {
                Problem::unavailable("shutting-down", "Shutting down", "the service is stopping; retry later", 10)
            }
            CreateError::Queue(SubmitError::Db(e)) | CreateError::Db(e) => Problem::internal(&e),
        })
    })
    .await;
    match made {
        Ok(Ok((row, status))) => {
            let mut resp = (StatusCode::CREATED, axum::Json(status)).into_response();
            if let Ok(loc) = HeaderValue::from_str(&format!("/v1/sweeps/{}", row.id)) {
                resp.headers_mut().insert(header::LOCATION, loc);
            }
            resp
        }
        Ok(Err(p)) | Err(p) => p.into_response(),
    }
}

fn no_sweep(id: &str) -> Problem {
    Problem::new(StatusCode::NOT_FOUND, "not-found", "No such sweep", format!("no sweep {id}"))
}

async fn get_sweep(State(s): State<AppState>, Path(id): Path<String>) -> Response {
    let jobs = Arc::clone(&s.jobs);
    let r = blocking(move || {
        let row = jobs.db().get_sweep(&id).map_err(|e| Problem::internal(&e))?;
        let row = row.ok_or_else(|| no_sweep(&id))?;
        crate::service::sweeps::status(&jobs, &row).map_err(|e| Problem::internal(&e))
    })
    .await;
    match r {
        Ok(Ok(v)) => axum::Json(v).into_response(),
        Ok(Err(p)) | Err(p) => p.into_response(),
    }
}

async fn sweep_artifact(
    State(s): State<AppState>,
    Path((id, name)): Path<(String, String)>,
) -> Response {
    let media = match name.as_str() {
        "sweep.json" => "application/json",
        "sweep.csv" => "text/csv; charset=utf-8",
        "tradeoff.svg" => "image/svg+xml",
        "sweep.md" => "text/markdown; charset=utf-8",
        _ => {
            return Problem::new(
                StatusCode::NOT_FOUND,
                "not-found",
                "No such artifact",
                format!("a sweep has sweep.json, sweep.csv, tradeoff.svg and sweep.md, not {name}"),
            )
            .into_response();
        }
    };
    let jobs = Arc::clone(&s.jobs);
    let threads = s.config.threads;
    let r = blocking(move || {
        let row = jobs.db().get_sweep(&id).map_err(|e| Problem::internal(&e))?;
        let row = row.ok_or_else(|| no_sweep(&id))?;
        let report = crate::service::sweeps::report(&jobs, &row, threads)
            .map_err(|e| Problem::internal(&e))?;
        let report = report.ok_or_else(|| {
            Problem::new(
                StatusCode::CONFLICT,
                "not-finished",
                "Sweep not finished",
                format!("some of the sweep's jobs have not ended; follow GET /v1/sweeps/{id}"),
            )
        })?;
        Ok::<String, Problem>(match name.as_str() {
            "sweep.json" => serde_json::to_string_pretty(&report).unwrap_or_default(),
            "sweep.csv" => crate::sweep::write_csv(&report),
            "tradeoff.svg" => crate::sweep::write_svg(&report),
            _ => crate::sweep::write_markdown(&report, "tradeoff.svg"),
        })
    })
    .await;
    match r {
        Ok(Ok(text)) => ([(header::CONTENT_TYPE, media)], text).into_response(),
        Ok(Err(p)) | Err(p) => p.into_response(),
    }
}

async fn validate(
    State(s): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    match accept_async(&s, &headers, body).await {
        Ok(v) => {
            let mut d = derived_of(&v);
            d["valid"] = json!(true);
            axum::Json(d).into_response()
        }
        Err(p) => p.into_response(),
    }
}

async fn submit(
    State(s): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    let v = match accept_async(&s, &headers, body).await {
        Ok(v) => v,
        Err(p) => return p.into_response(),
    };
    let jobs = Arc::clone(&s.jobs);
    let derived = derived_of(&v);
    let r = tokio::task::spawn_blocking(move || jobs.submit(&v, derived)).await;
    match r {
        Ok(Ok(row)) => {
            let info = StatusInfo::of(&row, None);
            let mut resp = (StatusCode::CREATED, axum::Json(info)).into_response();
            if let Ok(loc) = HeaderValue::from_str(&format!("/v1/jobs/{}", row.id)) {
                resp.headers_mut().insert(header::LOCATION, loc);
            }
            resp
        }
        Ok(Err(SubmitError::QueueFull { limit })) => Problem::unavailable(
            "queue-full",
            "Queue full",
            format!("{limit} jobs are waiting; retry later"),
            30,
        )
        .into_response(),
        Ok(Err(SubmitError::ShuttingDown)) => Problem::unavailable(
            "shutting-down",
            "Shutting down",
            "the service is stopping; retry later",
            10,
        )
        .into_response(),
        Ok(Err(SubmitError::Db(e))) => Problem::internal(&e).into_response(),
        Err(e) => Problem::internal(&e).into_response(),
    }
}

#[derive(Deserialize)]
struct ListQuery {
    status: Option<String>,
    limit: Option<u32>,
    offset: Option<u64>,
}

async fn list_jobs(
    State(s): State<AppState>,
    q: Result<Query<ListQuery>, axum::extract::rejection::QueryRejection>,
) -> Response {
    let Ok(Query(q)) = q else {
        return Problem::new(
            StatusCode::BAD_REQUEST,
            "bad-request",
            "Bad request",
            "bad query string",
        )
        .into_response();
    };
    let status = match q.status.as_deref() {
        None => None,
        Some(name) => match JobStatus::parse(name) {
            Some(st) => Some(st),
            None => {
                return Problem::new(
                    StatusCode::BAD_REQUEST,
                    "bad-request",
                    "Bad request",
                    format!("status {name:?} is not one of accepted, running, successful, failed, dismissed"),
                )
                .into_response();
            }
        },
    };
    let limit = q.limit.unwrap_or(50).clamp(1, 1000);
    let offset = q.offset.unwrap_or(0);
    let jobs = Arc::clone(&s.jobs);
    let listed = match blocking(move || jobs.db().list(status, limit, offset)).await {
        Ok(l) => l,
        Err(p) => return p.into_response(),
    };
    match listed {
        Ok((rows, total)) => {
            let jobs: Vec<StatusInfo> =
                rows.iter().map(|r| StatusInfo::of(r, s.jobs.progress(&r.id))).collect();
            let filter = q.status.map(|st| format!("&status={st}")).unwrap_or_default();
            let mut links = vec![Link::new(
                format!("/v1/jobs?limit={limit}&offset={offset}{filter}"),
                "self",
                "application/json",
            )];
            if offset + u64::from(limit) < total {
                links.push(Link::new(
                    format!("/v1/jobs?limit={limit}&offset={}{filter}", offset + u64::from(limit)),
                    "next",
                    "application/json",
                ));
            }
            if offset > 0 {
                links.push(Link::new(
                    format!(
                        "/v1/jobs?limit={limit}&offset={}{filter}",
                        offset.saturating_sub(u64::from(limit))
                    ),
                    "prev",
                    "application/json",
                ));
            }
            axum::Json(json!({"jobs": jobs, "total": total, "links": links})).into_response()
        }
        Err(e) => Problem::internal(&e).into_response(),
    }
}

async fn get_job(State(s): State<AppState>, Path(id): Path<String>) -> Response {
    match job_row(&s, &id).await {
        Ok(row) => axum::Json(StatusInfo::of(&row, s.jobs.progress(&id))).into_response(),
        Err(p) => p.into_response(),
    }
}

async fn delete_job(State(s): State<AppState>, Path(id): Path<String>) -> Response {
    let jobs = Arc::clone(&s.jobs);
    let id2 = id.clone();
    let r = tokio::task::spawn_blocking(move || jobs.cancel(&id2)).await;
    match r {
        Ok(Ok(Some(Cancelled::Removed))) => StatusCode::NO_CONTENT.into_response(),
        Ok(Ok(Some(how))) => match job_row(&s, &id).await {
            Ok(row) => {
                let mut info = StatusInfo::of(&row, s.jobs.progress(&id));
                let code = if how == Cancelled::Requested {
                    info.message =
                        "cancellation requested; the run stops at its next reported step".into();
                    StatusCode::ACCEPTED
                } else {
                    StatusCode::OK
                };
                (code, axum::Json(info)).into_response()
            }
            Err(p) => p.into_response(),
        },
        Ok(Ok(None)) => Problem::no_job(&id).into_response(),
        Ok(Err(e)) => Problem::internal(&e).into_response(),
        Err(e) => Problem::internal(&e).into_response(),
    }
}

fn sse_event(e: &Event) -> SseEvent {
    SseEvent::default().id(e.id.to_string()).event(e.kind).data(e.data.to_string())
}

struct Stream {
    jobs: Arc<Jobs>,
    id: String,
    buf: VecDeque<Event>,
    rx: Option<tokio::sync::broadcast::Receiver<Event>>,
    last: u64,
    ended: bool,
    stop: tokio::sync::watch::Receiver<bool>,
}

async fn events(State(s): State<AppState>, Path(id): Path<String>, headers: HeaderMap) -> Response {
    let after = headers
        .get("last-event-id")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok())
        .unwrap_or(0);
    let (buf, rx) = match s.jobs.subscribe(&id, after) {
        Some((past, rx, done)) => (VecDeque::from(past), (!done).then_some(rx)),
        None => match job_row(&s, &id).await {
            // Ended before this process started: its final state, as two events.
            Ok(row) => {
                let st = json!({"status": row.status.name(), "message": row.message});
                let first = s.jobs.first_event_id();
                let evs = [
                    Event { id: first, kind: "status", data: st.clone() },
                    Event { id: first + 1, kind: "done", data: st },
                ];
                // (Jobs that have not ended always have a live stream.)
                let past: VecDeque<Event> = evs.into_iter().filter(|e| e.id > after).collect();
                (past, None)
            }
            Err(p) => return p.into_response(),
        },
    };
    let stop = s.jobs.stopping();
    let state = Stream { jobs: Arc::clone(&s.jobs), id, buf, rx, last: after, ended: false, stop };
    let stream = futures_util::stream::unfold(state, |mut st| async move {
        loop {
            if st.ended {
                return None;
            }
            if let Some(e) = st.buf.pop_front() {
                if e.id <= st.last {
                    continue;
                }
                st.last = e.id;
                st.ended = e.kind == "done";
                return Some((Ok::<_, Infallible>(sse_event(&e)), st));
            }
            if *st.stop.borrow() {
                return None; // shutting down: end the stream so the server can stop
            }
            let rx = st.rx.as_mut()?;
            let next = tokio::select! {
                e = rx.recv() => e,
                _ = st.stop.changed() => return None,
            };
            match next {
                Ok(e) => st.buf.push_back(e),
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {
                    // Fell behind: catch up from the history.
                    match st.jobs.subscribe(&st.id, st.last) {
                        Some((past, rx, _)) => {
                            st.buf.extend(past);
                            st.rx = Some(rx);
                        }
                        None => return None,
                    }
                }
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return None,
            }
        }
    });
    Sse::new(stream).keep_alive(KeepAlive::default()).into_response()
}

/// Percent-encodes a URL for use as a query value (RFC 3986 unreserved characters kept).
fn encode_component(s: &str) -> String {
    let mut out = String::new();
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

fn base_url(s: &AppState, headers: &HeaderMap) -> String {
    if let Some(u) = &s.config.public_url {
        return u.trim_end_matches('/').to_string();
    }
    let host = headers.get(header::HOST).and_then(|h| h.to_str().ok()).unwrap_or("localhost");
    let proto = headers
        .get("x-forwarded-proto")
        .and_then(|h| h.to_str().ok())
        .filter(|p| *p == "https")
        .unwrap_or("http");
    format!("{proto}://{host}")
}

fn not_ready(id: &str, status: JobStatus) -> Problem {
    Problem::new(
        StatusCode::CONFLICT,
        "not-ready",
        "Result not ready",
        format!("job {id} is {}; results exist once it has ended", status.name()),
    )
}

async fn results(
    State(s): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Response {
    let row = match job_row(&s, &id).await {
        Ok(r) => r,
        Err(p) => return p.into_response(),
    };
    if !row.status.is_final() {
        return not_ready(&id, row.status).into_response();
    }
    let base = format!("/v1/jobs/{id}/artifacts");
    let dir = s.jobs.job_dir(&id);
    let mut links = Vec::new();
    let mut viewer = Value::Null;
    if dir.join("run.mcap").exists() {
        let mut l = Link::new(format!("{base}/run.mcap"), "enclosure", MCAP_MEDIA_TYPE);
        l.title = Some("the run's MCAP recording".into());
        links.push(l);
        let url = format!("{}{base}/run.mcap", base_url(&s, &headers));
        viewer = json!({
            "foxglove": format!("https://app.foxglove.dev/view?ds=remote-file&ds.url={}", encode_component(&url)),
            "lichtblick": format!("https://lichtblick-suite.github.io/lichtblick/?ds=remote-file&ds.url={}", encode_component(&url)),
            "url": url,
        });
    }
    if dir.join("summary.json").exists() {
        links.push(Link::new(format!("{base}/summary.json"), "describedby", "application/json"));
    }
    let summary: Value =
        row.summary.as_deref().and_then(|t| serde_json::from_str(t).ok()).unwrap_or(Value::Null);
    axum::Json(json!({
        "jobID": id,
        "status": row.status.name(),
        "message": row.message,
        "links": links,
        "viewer": viewer,
        "summary": summary,
    }))
    .into_response()
}

async fn artifact(
    State(s): State<AppState>,
    Path((id, name)): Path<(String, String)>,
    req: Request,
) -> Response {
    let media = match name.as_str() {
        "run.mcap" => MCAP_MEDIA_TYPE,
        "summary.json" => "application/json",
        _ => {
            return Problem::new(
                StatusCode::NOT_FOUND,
                "not-found",
                "Not found",
                format!("job artifacts are run.mcap and summary.json, not {name}"),
            )
            .into_response();
        }
    };
    let row = match job_row(&s, &id).await {
        Ok(r) => r,
        Err(p) => return p.into_response(),
    };
    if !row.status.is_final() {
        return not_ready(&id, row.status).into_response();
    }
    let path = s.jobs.job_dir(&id).join(&name);
    if !path.exists() {
        return Problem::new(
            StatusCode::NOT_FOUND,
            "not-found",
            "Not found",
            format!("job {id} has no {name} (it ended before recording)"),
        )
        .into_response();
    }
    match ServeFile::new(&path).oneshot(req).await {
        Ok(r) => {
            let mut r = r.map(Body::new);
            if r.status().is_success() {
                r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
            }
            r
        }
        Err(e) => Problem::internal(&e).into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_percent_encoded() {
        assert_eq!(encode_component("http://h:1/a b?x"), "http%3A%2F%2Fh%3A1%2Fa%20b%3Fx");
    }

    #[test]
    fn the_openapi_document_parses_and_names_every_route() {
        let v = openapi_json().expect("api/openapi.yaml is JSON-style YAML");
        let paths = v["paths"].as_object().expect("paths");
        for p in [
            "/healthz",
            "/v1/openapi.json",
            "/v1/scenarios",
            "/v1/scenarios/validate",
            "/v1/scenarios/{name}",
            "/v1/jobs",
            "/v1/jobs/{id}",
            "/v1/jobs/{id}/events",
            "/v1/jobs/{id}/results",
            "/v1/jobs/{id}/artifacts/{name}",
        ] {
            assert!(paths.contains_key(p), "{p}");
        }
    }
}
