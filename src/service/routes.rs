//! The routes of `api/openapi.yaml`.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::sync::Arc;

use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderName, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Extension, Router};
use serde::Deserialize;
use serde_json::{Value, json};
use sha2::Digest;
use tower::ServiceExt;
use tower_http::cors::{AllowOrigin, Any, CorsLayer};
use tower_http::services::ServeFile;
use tracing::Instrument;

use crate::scenario;
use crate::service::ServiceConfig;
use crate::service::auth::{Keyring, Principal, Scope};
use crate::service::dashboard;
use crate::service::db::EventRow;
use crate::service::db::{IdempotencyRow, JobRow, JobStatus};
use crate::service::dto::{Link, Problem, StatusInfo};
use crate::service::jobs::{Cancelled, Jobs, Origin, SubmitError};
use crate::service::metrics::{Metrics, route_of};

/// The OpenAPI document as written (`api/openapi.yaml`, in YAML's JSON-compatible flow style).
pub const OPENAPI: &str = include_str!("../../api/openapi.yaml");

/// The OpenAPI document as JSON, self-contained: `api/openapi.yaml` without its comment lines,
/// with the scenario schema (`api/scenario.schema.json`, which the file refers to) inlined as
/// `components.schemas.Scenario` and its definitions beside it, so that a client generator or
/// a fuzzer needs nothing else.
pub fn openapi_json() -> Result<Value, serde_json::Error> {
    let text: String =
        OPENAPI.lines().filter(|l| !l.trim_start().starts_with('#')).collect::<Vec<_>>().join("\n");
    let mut doc: Value = serde_json::from_str(&text)?;
    let mut schema = serde_json::to_value(scenario::json_schema())?;
    let defs = schema.as_object_mut().and_then(|o| o.remove("$defs"));
    if let Some(o) = schema.as_object_mut() {
        o.remove("$schema");
        o.remove("$id");
    }
    let schemas = &mut doc["components"]["schemas"];
    if let Some(Value::Object(defs)) = defs {
        for (name, d) in defs {
            schemas[format!("Scenario{name}")] = d;
        }
    }
    schemas["Scenario"] = schema;
    // A sweep's base scenario by name: one of the bundled ones.
    let names: Vec<&str> = scenario::BUNDLED.iter().map(|(n, _)| *n).collect();
    if let Some(alt) = schemas["SweepRequest"]["properties"]["scenario"]["oneOf"].get_mut(1) {
        alt["enum"] = json!(names);
    }
    retarget_refs(&mut doc);
    Ok(doc)
}

/// Points every `$ref` at the inlined scenario schema: the file's `scenario.schema.json` at
/// `Scenario`, the schema's own `#/$defs/X` at `ScenarioX`.
fn retarget_refs(v: &mut Value) {
    match v {
        Value::Object(o) => {
            if let Some(Value::String(r)) = o.get_mut("$ref") {
                if r == "scenario.schema.json" {
                    *r = "#/components/schemas/Scenario".into();
                } else if let Some(name) = r.strip_prefix("#/$defs/") {
                    *r = format!("#/components/schemas/Scenario{name}");
                }
            }
            o.values_mut().for_each(retarget_refs);
        }
        Value::Array(a) => a.iter_mut().for_each(retarget_refs),
        _ => {}
    }
}

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    /// The jobs.
    pub jobs: Arc<Jobs>,
    /// The configuration.
    pub config: Arc<ServiceConfig>,
    /// The token and link key.
    pub keys: Arc<Keyring>,
    /// The metrics.
    pub metrics: Arc<Metrics>,
}

/// Media type of MCAP files.
pub const MCAP_MEDIA_TYPE: &str = "application/vnd.mcap";

/// The service's router.
pub fn router(state: AppState) -> Router {
    let cors = cors_layer(&state.config.cors_origins);
    let limit = state.config.max_body_bytes;
    Router::new()
        .route("/", get(dashboard::page))
        .route("/dashboard.js", get(dashboard::script))
        .route("/dashboard.css", get(dashboard::style))
        .route("/favicon.svg", get(dashboard::icon))
        .route("/healthz", get(health))
        .route("/metrics", get(metrics))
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
        .layer(axum::middleware::from_fn_with_state(state.clone(), authenticate))
        .layer(DefaultBodyLimit::max(limit))
        .layer(cors)
        .layer(axum::middleware::from_fn_with_state(state.clone(), observe))
        .with_state(state)
}

/// CORS for browser clients on `origins` (`*` for any, which [`ServiceConfig::check`] allows
/// only without authentication): what a dashboard or a viewer needs, reading and submitting
/// with a bearer token, an idempotency key, a resumed event stream or a range.
fn cors_layer(origins: &[String]) -> CorsLayer {
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::from(Any)
    } else {
        AllowOrigin::list(origins.iter().filter_map(|o| HeaderValue::from_str(o).ok()))
    };
    CorsLayer::new()
        .allow_origin(allow)
        .allow_methods([Method::GET, Method::HEAD, Method::POST, Method::DELETE, Method::OPTIONS])
        .allow_headers([
            header::AUTHORIZATION,
            header::CONTENT_TYPE,
            header::RANGE,
            header::IF_RANGE,
            HeaderName::from_static("idempotency-key"),
            HeaderName::from_static("last-event-id"),
        ])
        .expose_headers([
            header::ACCEPT_RANGES,
            header::CONTENT_RANGE,
            header::CONTENT_LENGTH,
            header::ETAG,
            header::LOCATION,
            header::RETRY_AFTER,
            HeaderName::from_static("x-request-id"),
        ])
        .allow_private_network(true)
}

/// The request id: the client's `X-Request-Id` if it is a short token, else a new UUIDv7.
fn request_id(headers: &HeaderMap) -> String {
    headers
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .filter(|v| {
            (1..=64).contains(&v.len())
                && v.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_.".contains(&b))
        })
        .map_or_else(|| uuid::Uuid::now_v7().simple().to_string(), str::to_string)
}

/// Every request: an id (returned as `X-Request-Id`, and as `requestId` in a problem body),
/// a log line through `tracing`, and its count, latency and bytes in the metrics.
async fn observe(State(s): State<AppState>, req: Request, next: Next) -> Response {
    let id = request_id(req.headers());
    let route = route_of(req.uri().path());
    let method = req.method().clone();
    let start = std::time::Instant::now();
    let span = tracing::info_span!("request", id = %id, method = %method, route);
    let mut resp = next.run(req).instrument(span).await;
    let problem = resp
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|c| c.as_bytes() == b"application/problem+json");
    if problem {
        let (mut parts, body) = resp.into_parts();
        let bytes = axum::body::to_bytes(body, 1 << 20).await.unwrap_or_default();
        let mut v: Value = serde_json::from_slice(&bytes).unwrap_or_else(|_| json!({}));
        if let Some(o) = v.as_object_mut() {
            o.insert("requestId".into(), json!(id));
        }
        parts.headers.remove(header::CONTENT_LENGTH);
        resp = Response::from_parts(parts, Body::from(serde_json::to_vec(&v).unwrap_or_default()));
    }
    if let Ok(h) = HeaderValue::from_str(&id) {
        resp.headers_mut().insert(HeaderName::from_static("x-request-id"), h);
    }
    let status = resp.status().as_u16();
    let bytes = resp
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok())
        .or_else(|| axum::body::HttpBody::size_hint(resp.body()).exact())
        .unwrap_or(0);
    let secs = start.elapsed().as_secs_f64();
    s.metrics.request(route, method.as_str(), status, secs, bytes);
    tracing::info!(request_id = %id, method = %method, route, status, ms = secs * 1e3, "request");
    resp
}

/// The scope a request needs: validating reads, every other write submits.
fn needed_scope(method: &Method, path: &str) -> Scope {
    let reads = matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS);
    if reads || path == "/v1/scenarios/validate" { Scope::Read } else { Scope::Submit }
}

/// The bearer token of `Authorization`: `None` if absent, `Some(None)` if malformed.
fn bearer(headers: &HeaderMap) -> Option<Option<String>> {
    let v = headers.get(header::AUTHORIZATION)?;
    let token = v.to_str().ok().and_then(|v| {
        let (scheme, rest) = v.trim().split_once(' ')?;
        scheme.eq_ignore_ascii_case("bearer").then(|| rest.trim().to_string())
    });
    Some(token.filter(|t| !t.is_empty()))
}

/// The `access` query value of a signed artifact link, with the job id it is for.
fn signed_link(method: &Method, uri: &axum::http::Uri) -> Option<(String, String)> {
    if !matches!(*method, Method::GET | Method::HEAD) {
        return None;
    }
    let segs: Vec<&str> = uri.path().split('/').collect();
    let ["", "v1", "jobs", id, "artifacts", _] = segs.as_slice() else { return None };
    let id = canonical_id(id)?;
    let access = uri.query()?.split('&').find_map(|kv| kv.strip_prefix("access="))?;
    Some((id, access.to_string()))
}

/// Seconds since the Unix epoch.
fn unix_now() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

/// Every `/v1` route needs a bearer token (unless the service runs with `--no-auth`, whose
/// one principal is an admin) or, for a job's artifacts, a signed link; the token's scope
/// must allow the request (403 if not). `/healthz` and `/metrics` are open.
async fn authenticate(State(s): State<AppState>, mut req: Request, next: Next) -> Response {
    let path = req.uri().path().to_string();
    if !(path == "/v1" || path.starts_with("/v1/")) {
        return next.run(req).await;
    }
    let principal = if !s.config.auth {
        Principal::local()
    } else {
        match bearer(req.headers()) {
            Some(Some(token)) => {
                let (keys, jobs) = (Arc::clone(&s.keys), Arc::clone(&s.jobs));
                match blocking(move || keys.verify(jobs.db(), &token)).await {
                    Ok(Ok(Some(p))) => p,
                    Ok(Ok(None)) => return Problem::unauthorized(true).into_response(),
                    Ok(Err(e)) => return Problem::internal(&e).into_response(),
                    Err(p) => return p.into_response(),
                }
            }
            Some(None) => return Problem::unauthorized(true).into_response(),
            None => match signed_link(req.method(), req.uri()) {
                Some((id, access)) if s.keys.check_link(&id, &access, unix_now()) => {
                    Principal { name: String::new(), scope: Scope::Read, only_job: Some(id) }
                }
                Some(_) => return Problem::unauthorized(true).into_response(),
                None => return Problem::unauthorized(false).into_response(),
            },
        }
    };
    let need = needed_scope(req.method(), &path);
    if principal.scope < need {
        return Problem::forbidden(format!(
            "this token's scope is {}; {} {path} needs {}",
            principal.scope.name(),
            req.method(),
            need.name()
        ))
        .into_response();
    }
    req.extensions_mut().insert(principal);
    next.run(req).await
}

/// The canonical (lower-case, hyphenated) form of a job or sweep id given in any of the
/// forms UUIDs are written in; `None` if it is not a UUID.
pub fn canonical_id(raw: &str) -> Option<String> {
    uuid::Uuid::try_parse(raw).ok().map(|u| u.hyphenated().to_string())
}

async fn metrics(State(s): State<AppState>) -> Response {
    let jobs = Arc::clone(&s.jobs);
    let counts = blocking(move || {
        let c = jobs.db().status_counts()?;
        let q = jobs.db().queued_count()?;
        Ok::<_, crate::service::db::DbError>((c, q))
    })
    .await;
    match counts {
        Ok(Ok((c, q))) => (
            [(header::CONTENT_TYPE, "application/openmetrics-text; version=1.0.0; charset=utf-8")],
            s.metrics.render(&c, q, s.jobs.running_cell_updates_per_s()),
        )
            .into_response(),
        Ok(Err(e)) => Problem::internal(&e).into_response(),
        Err(p) => p.into_response(),
    }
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

/// The job row `raw` (an id in any UUID form), read off the async threads; 404 if there is
/// none or it is not `p`'s to see (no existence leaks).
async fn job_row(s: &AppState, p: &Principal, raw: &str) -> Result<JobRow, Problem> {
    let Some(id) = canonical_id(raw) else { return Err(Problem::no_job(raw)) };
    let jobs = Arc::clone(&s.jobs);
    match blocking(move || jobs.db().get(&id)).await? {
        Ok(Some(row)) if p.sees(&row.owner, &row.id) => Ok(row),
        Ok(_) => Err(Problem::no_job(raw)),
        Err(e) => Err(Problem::internal(&e)),
    }
}

/// The `Idempotency-Key` of a request (draft-ietf-httpapi-idempotency-key-header): 1 to 255
/// printable ASCII characters; 400 if malformed.
fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, Problem> {
    let Some(v) = headers.get("idempotency-key") else { return Ok(None) };
    // The value as sent, quotes and all (the draft's sf-string form is one such key).
    let key = v.to_str().ok().map(|k| k.trim().to_string());
    match key {
        Some(k) if (1..=255).contains(&k.len()) && k.bytes().all(|b| (0x21..0x7f).contains(&b)) => {
            Ok(Some(k))
        }
        _ => Err(Problem::new(
            StatusCode::BAD_REQUEST,
            "bad-idempotency-key",
            "Bad Idempotency-Key",
            "an Idempotency-Key is 1 to 255 printable ASCII characters",
        )),
    }
}

/// SHA-256 (hex) of a route and the canonical JSON of a body: two requests with the same key
/// are the same request if these agree.
fn fingerprint(route: &str, body: &Value) -> String {
    let mut h = sha2::Sha256::new();
    h.update(route.as_bytes());
    h.update([0]);
    h.update(body.to_string().as_bytes());
    crate::service::auth::hex(&h.finalize())
}

/// How long an idempotency key is remembered (24 h).
const KEY_LIFETIME_S: u64 = 24 * 3600;

/// What a request with a used key gets: the first request's job or sweep (`Ok(Some)`), or
/// 422 if the body differs.
async fn replay(
    s: &AppState,
    p: &Principal,
    key: &str,
    print: &str,
) -> Result<Option<IdempotencyRow>, Problem> {
    let since = crate::output::recorder::rfc3339(
        std::time::SystemTime::now() - std::time::Duration::from_secs(KEY_LIFETIME_S),
    );
    let (jobs, owner, key2) = (Arc::clone(&s.jobs), p.name.clone(), key.to_string());
    let found = blocking(move || jobs.db().idempotency(&owner, &key2, &since))
        .await?
        .map_err(|e| Problem::internal(&e))?;
    match found {
        Some(row) if row.fingerprint == print => Ok(Some(row)),
        Some(_) => Err(Problem::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "idempotency-key-reused",
            "Idempotency-Key reused",
            format!("the Idempotency-Key {key:?} was used for another request in the last 24 h"),
        )),
        None => Ok(None),
    }
}

/// A submission's body as `POST /v1/jobs` and `POST /v1/sweeps` both read it: the JSON, the
/// request's `Idempotency-Key`, the fingerprint of route and body, and the key's row to store
/// with what it makes.
struct Intake {
    value: Value,
    key: Option<String>,
    print: String,
    stored: Option<IdempotencyRow>,
}

/// Go on with a new submission, or answer as the key's first request did (the id it made).
enum Admit {
    New(Intake),
    Replay(String),
}

/// Reads a submission: the key (400 if malformed), the media type (415), the body (400, 413),
/// and, with a key already used by `p` with the same body, what that request made (422 if the
/// body differs).
async fn intake(
    s: &AppState,
    p: &Principal,
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
    route: &str,
    kind: &str,
) -> Result<Admit, Problem> {
    let key = idempotency_key(headers)?;
    require_json(headers)?;
    let s2 = s.clone();
    let value = blocking(move || parse_body(&s2, body)).await??;
    let print = fingerprint(route, &value);
    let mut stored = None;
    if let Some(k) = &key {
        if let Some(first) = replay(s, p, k, &print).await? {
            return Ok(Admit::Replay(first.target));
        }
        stored = Some(IdempotencyRow {
            owner: p.name.clone(),
            key: k.clone(),
            fingerprint: print.clone(),
            kind: kind.into(),
            target: String::new(),
            created: crate::service::jobs::now(),
        });
    }
    Ok(Admit::New(Intake { value, key, print, stored }))
}

/// What applies to `p`'s submissions.
fn origin_of(s: &AppState, p: &Principal, key: Option<IdempotencyRow>) -> Origin {
    Origin {
        owner: p.name.clone(),
        quota: (p.scope != Scope::Admin).then_some(s.config.quota),
        idempotency: key,
    }
}

/// The problem a refused submission gets.
fn submit_problem(e: SubmitError, what: &str) -> Problem {
    match e {
        SubmitError::QueueFull { limit } => Problem::unavailable(
            "queue-full",
            "Queue full",
            format!("the queue ({limit} jobs) has no room for {what}; nothing was queued"),
            30,
        ),
        SubmitError::ShuttingDown => Problem::unavailable(
            "shutting-down",
            "Shutting down",
            "the service is stopping; retry later",
            10,
        ),
        SubmitError::CostQuota { asked, limit, .. } if asked > limit => Problem::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "over-quota",
            "Larger than the quota",
            format!(
                "{what} asks for {asked:.3e} cell updates, more than your whole quota ({limit:.3e}); make it coarser or shorter"
            ),
        ),
        e @ (SubmitError::JobQuota { .. } | SubmitError::CostQuota { .. }) => {
            Problem::too_many(format!("{e}; retry once some have ended"), 60)
        }
        SubmitError::KeyInUse => Problem::new(
            StatusCode::CONFLICT,
            "idempotency-key-in-use",
            "Idempotency-Key in use",
            "a concurrent request with this Idempotency-Key is being processed; retry",
        ),
        SubmitError::Db(e) => Problem::internal(&e),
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
    Extension(p): Extension<Principal>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    use crate::service::sweeps::{CreateError, SweepRequest, create};
    let Intake { value, key, print, stored } =
        match intake(&s, &p, &headers, body, "/v1/sweeps", "sweep").await {
            Ok(Admit::New(i)) => i,
            Ok(Admit::Replay(target)) => return replayed_sweep(s, p, target).await,
            Err(pr) => return pr.into_response(),
        };
    let origin = origin_of(&s, &p, stored);
    let s2 = s.clone();
    let made = blocking(move || {
        let req: SweepRequest = serde_path_to_error::deserialize(scenario::strict::Strict(value))
            .map_err(|e| {
            let pointer = scenario::path_to_pointer(e.path());
            Some(Problem::invalid(&[scenario::Issue {
                pointer,
                severity: scenario::Severity::Error,
                message: e.into_inner().to_string(),
                value: None,
                allowed: Some("see SweepRequest in api/openapi.yaml".into()),
            }]))
        })?;
        let jobs = Arc::clone(&s2.jobs);
        create(&s2.jobs, req, |v| jobs.derived(v), &origin).map_err(|e| match e {
            CreateError::Invalid(issues) => Some(Problem::invalid(&issues)),
            // A concurrent request with the same key made its sweep first.
            CreateError::Queue(SubmitError::KeyInUse) => None,
            CreateError::Queue(e) => Some(submit_problem(e, "every point of the sweep")),
            CreateError::Db(e) => Some(Problem::internal(&e)),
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
        Ok(Err(None)) => match replay(&s, &p, key.as_deref().unwrap_or(""), &print).await {
            Ok(Some(first)) => replayed_sweep(s, p, first.target).await,
            Ok(None) => submit_problem(SubmitError::KeyInUse, "the sweep").into_response(),
            Err(pr) => pr.into_response(),
        },
        Ok(Err(Some(pr))) | Err(pr) => pr.into_response(),
    }
}

fn no_sweep(id: &str) -> Problem {
    Problem::new(StatusCode::NOT_FOUND, "not-found", "No such sweep", format!("no sweep {id}"))
}

/// What the first request with an idempotency key got: 201 and the sweep's status.
async fn replayed_sweep(s: AppState, p: Principal, id: String) -> Response {
    let mut r = get_sweep(State(s), Extension(p), Path(id.clone())).await;
    if r.status() == StatusCode::OK {
        *r.status_mut() = StatusCode::CREATED;
        if let Ok(loc) = HeaderValue::from_str(&format!("/v1/sweeps/{id}")) {
            r.headers_mut().insert(header::LOCATION, loc);
        }
    }
    r
}

/// The sweep row `raw`, if `p` may see it.
fn sweep_row(
    jobs: &Jobs,
    p: &Principal,
    raw: &str,
) -> Result<crate::service::db::SweepRow, Problem> {
    let id = canonical_id(raw).ok_or_else(|| no_sweep(raw))?;
    let row = jobs.db().get_sweep(&id).map_err(|e| Problem::internal(&e))?;
    row.filter(|r| p.sees(&r.owner, &r.id)).ok_or_else(|| no_sweep(raw))
}

async fn get_sweep(
    State(s): State<AppState>,
    Extension(p): Extension<Principal>,
    Path(id): Path<String>,
) -> Response {
    let jobs = Arc::clone(&s.jobs);
    let r = blocking(move || {
        let row = sweep_row(&jobs, &p, &id)?;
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
    Extension(p): Extension<Principal>,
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
        let row = sweep_row(&jobs, &p, &id)?;
        let id = row.id.clone();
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
    let v = match accept_async(&s, &headers, body).await {
        Ok(v) => v,
        Err(p) => return p.into_response(),
    };
    let jobs = Arc::clone(&s.jobs);
    match blocking(move || jobs.derived(&v)).await {
        Ok(mut d) => {
            d["valid"] = json!(true);
            axum::Json(d).into_response()
        }
        Err(p) => p.into_response(),
    }
}

async fn submit(
    State(s): State<AppState>,
    Extension(p): Extension<Principal>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    let Intake { value, key, print, stored } =
        match intake(&s, &p, &headers, body, "/v1/jobs", "job").await {
            Ok(Admit::New(i)) => i,
            Ok(Admit::Replay(target)) => return replayed_job(&s, &p, &target).await,
            Err(pr) => return pr.into_response(),
        };
    let s2 = s.clone();
    let v = match blocking(move || {
        scenario::from_value(value, s2.jobs.limits()).map_err(|e| Problem::invalid(&e.issues()))
    })
    .await
    {
        Ok(Ok(v)) => v,
        Ok(Err(pr)) | Err(pr) => return pr.into_response(),
    };
    let jobs = Arc::clone(&s.jobs);
    let origin = origin_of(&s, &p, stored);
    let r = tokio::task::spawn_blocking(move || jobs.submit(&v, jobs.derived(&v), &origin)).await;
    match r {
        Ok(Ok(row)) => created(&s, &row),
        // A concurrent request with the same key made its job first: answer as it was.
        Ok(Err(SubmitError::KeyInUse)) => {
            match replay(&s, &p, key.as_deref().unwrap_or(""), &print).await {
                Ok(Some(first)) => replayed_job(&s, &p, &first.target).await,
                Ok(None) => submit_problem(SubmitError::KeyInUse, "this job").into_response(),
                Err(pr) => pr.into_response(),
            }
        }
        Ok(Err(e)) => submit_problem(e, "this job").into_response(),
        Err(e) => Problem::internal(&e).into_response(),
    }
}

/// What the first request with an idempotency key got: 201 and the job's status.
async fn replayed_job(s: &AppState, p: &Principal, id: &str) -> Response {
    match job_row(s, p, id).await {
        Ok(job) => created(s, &job),
        Err(pr) => pr.into_response(),
    }
}

/// 201 with the job's status and its `Location`.
fn created(s: &AppState, row: &JobRow) -> Response {
    let info = StatusInfo::of(row, s.jobs.progress(&row.id));
    let mut resp = (StatusCode::CREATED, axum::Json(info)).into_response();
    if let Ok(loc) = HeaderValue::from_str(&format!("/v1/jobs/{}", row.id)) {
        resp.headers_mut().insert(header::LOCATION, loc);
    }
    resp
}

#[derive(Deserialize)]
struct ListQuery {
    status: Option<String>,
    limit: Option<u32>,
    offset: Option<u64>,
}

async fn list_jobs(
    State(s): State<AppState>,
    Extension(p): Extension<Principal>,
    q: Result<Query<ListQuery>, axum::extract::rejection::QueryRejection>,
) -> Response {
    let q = match q {
        Ok(Query(q)) => q,
        Err(e) => {
            return Problem::new(
                StatusCode::BAD_REQUEST,
                "bad-request",
                "Bad request",
                format!("bad query string: {}", e.body_text()),
            )
            .into_response();
        }
    };
    if let Some(l) = q.limit.filter(|l| !(1..=1000).contains(l)) {
        return Problem::new(
            StatusCode::BAD_REQUEST,
            "bad-request",
            "Bad request",
            format!("limit {l} is outside 1 to 1000"),
        )
        .into_response();
    }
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
    if let Some(o) = q.offset.filter(|o| i64::try_from(*o).is_err()) {
        return Problem::new(
            StatusCode::BAD_REQUEST,
            "bad-request",
            "Bad request",
            format!("offset {o} is beyond 2^63 − 1"),
        )
        .into_response();
    }
    let limit = q.limit.unwrap_or(50);
    let offset = q.offset.unwrap_or(0);
    let jobs = Arc::clone(&s.jobs);
    let owner = p.owner_filter().map(str::to_string);
    let listed =
        match blocking(move || jobs.db().list(status, owner.as_deref(), limit, offset)).await {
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
            if offset.saturating_add(u64::from(limit)) < total {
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

async fn get_job(
    State(s): State<AppState>,
    Extension(p): Extension<Principal>,
    Path(id): Path<String>,
) -> Response {
    match job_row(&s, &p, &id).await {
        Ok(row) => axum::Json(StatusInfo::of(&row, s.jobs.progress(&row.id))).into_response(),
        Err(p) => p.into_response(),
    }
}

async fn delete_job(
    State(s): State<AppState>,
    Extension(p): Extension<Principal>,
    Path(id): Path<String>,
) -> Response {
    let id = match job_row(&s, &p, &id).await {
        Ok(row) => row.id,
        Err(pr) => return pr.into_response(),
    };
    let jobs = Arc::clone(&s.jobs);
    let id2 = id.clone();
    let r = tokio::task::spawn_blocking(move || jobs.cancel(&id2)).await;
    match r {
        Ok(Ok(Some(Cancelled::Removed))) => StatusCode::NO_CONTENT.into_response(),
        Ok(Ok(Some(how))) => match job_row(&s, &p, &id).await {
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

fn sse_event(e: &EventRow) -> SseEvent {
    SseEvent::default().id(e.id.to_string()).event(&e.kind).data(&e.data)
}

/// How often a stream looks for new events of a job another process runs (0.25 s); events
/// this process stores wake it at once.
pub const EVENT_POLL: std::time::Duration = std::time::Duration::from_millis(250);

/// Events read from the store at a time.
const EVENT_PAGE: u32 = 500;

struct Stream {
    jobs: Arc<Jobs>,
    id: String,
    buf: VecDeque<EventRow>,
    last: u64,
    ended: bool,
    stop: tokio::sync::watch::Receiver<bool>,
}

/// The `Last-Event-ID` of a resumed stream: 0 if absent, 400 unless a decimal integer.
fn last_event_id(headers: &HeaderMap) -> Result<u64, Problem> {
    let Some(v) = headers.get("last-event-id") else { return Ok(0) };
    let text = v.to_str().unwrap_or("");
    if !text.is_empty() && text.bytes().all(|b| b.is_ascii_digit()) {
        // Beyond every id there can be: resume after all of them.
        return Ok(text.parse::<u64>().unwrap_or(u64::MAX));
    }
    Err(Problem::new(
        StatusCode::BAD_REQUEST,
        "bad-last-event-id",
        "Bad Last-Event-ID",
        format!("Last-Event-ID {text:?} is not an event id (a decimal integer)"),
    ))
}

async fn events(
    State(s): State<AppState>,
    Extension(p): Extension<Principal>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Response {
    let after = match last_event_id(&headers) {
        Ok(a) => a,
        Err(pr) => return pr.into_response(),
    };
    let row = match job_row(&s, &p, &id).await {
        Ok(r) => r,
        Err(pr) => return pr.into_response(),
    };
    let id = row.id.clone();
    let mut buf = VecDeque::new();
    if row.status.is_final() {
        // A job that ended before events were stored has none: its final state, as two
        // events; `done` always.
        let jobs = Arc::clone(&s.jobs);
        let id2 = id.clone();
        match blocking(move || jobs.db().events(&id2, 0, 1)).await {
            Ok(Ok(evs)) if evs.is_empty() => {
                let st = json!({"status": row.status.name(), "message": row.message}).to_string();
                if after < 1 {
                    buf.push_back(EventRow { id: 1, kind: "status".into(), data: st.clone() });
                }
                buf.push_back(EventRow { id: 2, kind: "done".into(), data: st });
            }
            Ok(Ok(_)) => {}
            Ok(Err(e)) => return Problem::internal(&e).into_response(),
            Err(p) => return p.into_response(),
        }
    }
    let stop = s.jobs.stopping();
    let state = Stream { jobs: Arc::clone(&s.jobs), id, buf, last: after, ended: false, stop };
    let stream = futures_util::stream::unfold(state, |mut st| async move {
        loop {
            if st.ended {
                return None;
            }
            if let Some(e) = st.buf.pop_front() {
                // Events the reader has seen are skipped; `done` never is, so a stream whose
                // job has ended always ends with it, whatever Last-Event-ID said.
                if e.id <= st.last && e.kind != "done" {
                    continue;
                }
                st.last = st.last.max(e.id);
                st.ended = e.kind == "done";
                return Some((Ok::<_, Infallible>(sse_event(&e)), st));
            }
            if *st.stop.borrow() {
                return None; // shutting down: end the stream so the server can stop
            }
            // Listen before reading, so an event stored meanwhile is not missed.
            let jobs = Arc::clone(&st.jobs);
            let stored = jobs.events_stored().notified();
            tokio::pin!(stored);
            stored.as_mut().enable();
            let (j, id, last) = (Arc::clone(&st.jobs), st.id.clone(), st.last);
            match blocking(move || j.db().events(&id, last, EVENT_PAGE)).await {
                Ok(Ok(evs)) if !evs.is_empty() => {
                    st.buf.extend(evs);
                    continue;
                }
                Ok(Ok(_)) => {}
                Ok(Err(e)) => {
                    tracing::warn!(job = %st.id, error = %e, "reading events");
                    return None;
                }
                Err(_) => return None,
            }
            tokio::select! {
                _ = &mut stored => {},
                _ = tokio::time::sleep(EVENT_POLL) => {},
                _ = st.stop.changed() => return None,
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

/// 410 for a job whose files retention removed.
fn expired(row: &JobRow, when: &str) -> Problem {
    Problem::new(
        StatusCode::GONE,
        "expired",
        "Files expired",
        format!(
            "job {} ended {}; its files were removed at {when} (retention)",
            row.id,
            row.status.name()
        ),
    )
}

/// The row of a job whose results can be served: 404 as [`job_row`], 409 while it has not
/// ended, 410 once retention removed its files.
async fn ended_row(s: &AppState, p: &Principal, raw: &str) -> Result<JobRow, Problem> {
    let row = job_row(s, p, raw).await?;
    if !row.status.is_final() {
        return Err(not_ready(&row.id, row.status));
    }
    if let Some(when) = &row.expired {
        return Err(expired(&row, when));
    }
    Ok(row)
}

/// How long a signed artifact link in `/results` stays valid (7 days).
const LINK_LIFETIME_S: u64 = 7 * 24 * 3600;

async fn results(
    State(s): State<AppState>,
    Extension(p): Extension<Principal>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Response {
    let row = match ended_row(&s, &p, &id).await {
        Ok(r) => r,
        Err(p) => return p.into_response(),
    };
    let id = row.id.clone();
    let base = format!("/v1/jobs/{id}/artifacts");
    let has = |name: &'static str| {
        let (jobs, id) = (Arc::clone(&s.jobs), id.clone());
        async move {
            match jobs.objects() {
                Some(o) => o.head(&id, name).await.map(|m| m.is_some()),
                None => Ok(jobs.job_dir(&id).join(name).exists()),
            }
        }
    };
    let (recorded, described, laid_out) =
        match tokio::try_join!(has("run.mcap"), has("summary.json"), has("run.layout.json")) {
            Ok(all) => all,
            Err(e) => return Problem::internal(&e).into_response(),
        };
    let mut links = Vec::new();
    let mut viewer = Value::Null;
    if recorded {
        let mut l = Link::new(format!("{base}/run.mcap"), "enclosure", MCAP_MEDIA_TYPE);
        l.title = Some("the run's MCAP recording".into());
        links.push(l);
        // A viewer cannot send a bearer token: with authentication on, the links carry a
        // signature that lets it read this job's artifacts for a week.
        let access = if s.config.auth {
            format!("?access={}", s.keys.sign_link(&id, unix_now() + LINK_LIFETIME_S))
        } else {
            String::new()
        };
        let root = format!("{}{base}", base_url(&s, &headers));
        let url = format!("{root}/run.mcap{access}");
        let ds = format!("ds=remote-file&ds.url={}", encode_component(&url));
        viewer = json!({
            "foxglove": format!("https://app.foxglove.dev/view?{ds}"),
            "lichtblick": format!("https://lichtblick-suite.github.io/lichtblick/?{ds}"),
            "url": url,
        });
        if laid_out {
            let layout = format!("{root}/layout.json{access}");
            viewer["lichtblick"] = json!(format!(
                "https://lichtblick-suite.github.io/lichtblick/?{ds}&layoutUrl={}",
                encode_component(&layout)
            ));
            viewer["layout"] = json!(layout);
            viewer["layoutHelp"] = json!(
                "Lichtblick 1.28 or later applies the layout from its link (layoutUrl); otherwise download layout.json and import it from the viewer's Layouts menu (Import from file)."
            );
            let mut l = Link::new(format!("{base}/layout.json"), "alternate", "application/json");
            l.title = Some(
                "a viewer layout made for the scene (import it in Lichtblick or Foxglove)".into(),
            );
            links.push(l);
        }
    }
    if described {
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
    Extension(p): Extension<Principal>,
    Path((id, name)): Path<(String, String)>,
    mut req: Request,
) -> Response {
    let (media, name) = match name.as_str() {
        "run.mcap" => (MCAP_MEDIA_TYPE, name),
        "summary.json" => ("application/json", name),
        // (Kept beside the recording as `run.layout.json`, as `slurry run` writes it.)
        "layout.json" => ("application/json", "run.layout.json".to_string()),
        _ => {
            return Problem::new(
                StatusCode::NOT_FOUND,
                "not-found",
                "Not found",
                format!("job artifacts are run.mcap, layout.json and summary.json, not {name}"),
            )
            .into_response();
        }
    };
    let row = match ended_row(&s, &p, &id).await {
        Ok(r) => r,
        Err(p) => return p.into_response(),
    };
    let id = row.id.clone();
    let missing = || {
        Problem::new(
            StatusCode::NOT_FOUND,
            "not-found",
            "Not found",
            format!("job {id} has no {name} (it ended before recording)"),
        )
        .into_response()
    };
    if let Some(o) = s.jobs.objects() {
        return match o.head(&id, &name).await {
            Ok(Some(meta)) => serve_object(o, &id, &name, media, &meta, req).await,
            Ok(None) => missing(),
            Err(e) => Problem::internal(&e).into_response(),
        };
    }
    let path = s.jobs.job_dir(&id).join(&name);
    if !path.exists() {
        return missing();
    }
    let etag = std::fs::metadata(&path).ok().map(|m| validators(&m));
    if let Some((etag, modified)) = &etag {
        sanitize_range(req.headers_mut(), etag, modified);
    }
    // The summary and the layout are a few kilobytes of JSON: always whole (a range of either
    // is no JSON).
    let whole = name.ends_with(".json");
    if whole {
        req.headers_mut().remove(header::RANGE);
    }
    match ServeFile::new(&path).oneshot(req).await {
        Ok(r) => {
            let mut r = r.map(Body::new);
            if r.status().is_success() {
                r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
                if whole {
                    r.headers_mut().insert(header::ACCEPT_RANGES, HeaderValue::from_static("none"));
                }
                if let Some(tag) = etag.and_then(|(t, _)| HeaderValue::from_str(&t).ok()) {
                    r.headers_mut().insert(header::ETAG, tag);
                }
            }
            r
        }
        Err(e) => Problem::internal(&e).into_response(),
    }
}

/// A file's strong entity tag (its length and modification time) and its `Last-Modified`.
fn validators(m: &std::fs::Metadata) -> (String, String) {
    let mtime = m.modified().unwrap_or(std::time::UNIX_EPOCH);
    validators_of(m.len(), mtime)
}

/// The validators of `len` bytes last modified at `mtime`.
fn validators_of(len: u64, mtime: std::time::SystemTime) -> (String, String) {
    let ns = mtime.duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    (format!("\"{len:x}-{ns:x}\""), httpdate::fmt_http_date(mtime))
}

/// What a single `bytes=` range of a `len`-byte file asks for (RFC 9110 §14.1.2): `None` if
/// the header does not parse (it is then ignored), `Some(Err(()))` if it cannot be satisfied
/// (416), else the half-open byte range, clipped to the file.
fn byte_range(v: &str, len: u64) -> Option<Result<std::ops::Range<u64>, ()>> {
    let spec = v.trim().get(6..)?.trim();
    let (a, b) = spec.split_once('-')?;
    let num = |t: &str| -> Option<u64> {
        let t = t.trim();
        (!t.is_empty() && t.bytes().all(|c| c.is_ascii_digit())).then(|| t.parse().ok())?
    };
    match (a.trim().is_empty(), b.trim().is_empty()) {
        // bytes=-N: the last N bytes.
        (true, false) => {
            let n = num(b)?;
            Some(if n == 0 || len == 0 { Err(()) } else { Ok(len.saturating_sub(n)..len) })
        }
        (false, true) => {
            let first = num(a)?;
            Some(if first >= len { Err(()) } else { Ok(first..len) })
        }
        (false, false) => {
            let (first, last) = (num(a)?, num(b)?);
            if last < first {
                return None;
            }
            Some(if first >= len { Err(()) } else { Ok(first..last.saturating_add(1).min(len)) })
        }
        (true, true) => None,
    }
}

/// Serves job `id`'s file `name` from the object store as [`ServeFile`] serves one on disk:
/// one byte range (206, or 416 past the end), `If-Range`, `If-None-Match`,
/// `If-Modified-Since`, HEAD; the body streamed from the store.
async fn serve_object(
    o: &crate::service::objects::Objects,
    id: &str,
    name: &str,
    media: &'static str,
    meta: &object_store::ObjectMeta,
    mut req: Request,
) -> Response {
    let mtime = std::time::SystemTime::from(meta.last_modified);
    let (etag, modified) = validators_of(meta.size, mtime);
    let whole = name.ends_with(".json");
    let h = req.headers_mut();
    sanitize_range(h, &etag, &modified);
    if whole {
        h.remove(header::RANGE);
    }
    let base = |status: StatusCode| {
        let mut r = Response::builder()
            .status(status)
            .header(header::ETAG, &etag)
            .header(header::LAST_MODIFIED, &modified)
            .header(header::ACCEPT_RANGES, if whole { "none" } else { "bytes" });
        if status != StatusCode::NOT_MODIFIED {
            r = r.header(header::CONTENT_TYPE, media);
        }
        r
    };
    let text = |n: header::HeaderName| h.get(n).and_then(|v| v.to_str().ok()).map(str::to_string);
    let not_modified = match (text(header::IF_NONE_MATCH), text(header::IF_MODIFIED_SINCE)) {
        (Some(tags), _) => tags.split(',').any(|t| {
            let t = t.trim();
            t == "*" || t.trim_start_matches("W/") == etag
        }),
        (None, Some(since)) => httpdate::parse_http_date(&since)
            .is_ok_and(|since| mtime.duration_since(since).map_or(true, |d| d.as_secs() == 0)),
        (None, None) => false,
    };
    if not_modified {
        return base(StatusCode::NOT_MODIFIED).body(Body::empty()).unwrap_or_default();
    }
    let range = text(header::RANGE).and_then(|r| byte_range(&r, meta.size));
    let (status, range) = match range {
        Some(Err(())) => {
            return base(StatusCode::RANGE_NOT_SATISFIABLE)
                .header(header::CONTENT_RANGE, format!("bytes */{}", meta.size))
                .body(Body::empty())
                .unwrap_or_default();
        }
        Some(Ok(r)) => (StatusCode::PARTIAL_CONTENT, r),
        None => (StatusCode::OK, 0..meta.size),
    };
    let mut r = base(status).header(header::CONTENT_LENGTH, range.end - range.start);
    if status == StatusCode::PARTIAL_CONTENT {
        r = r.header(
            header::CONTENT_RANGE,
            format!("bytes {}-{}/{}", range.start, range.end.saturating_sub(1), meta.size),
        );
    }
    if req.method() == Method::HEAD || range.is_empty() {
        return r.body(Body::empty()).unwrap_or_default();
    }
    match o.read(id, name, Some(range)).await {
        Ok(stream) => r.body(Body::from_stream(stream)).unwrap_or_default(),
        Err(e) => Problem::internal(&e).into_response(),
    }
}

/// Makes a request's range headers mean what RFC 9110 says before the file service sees
/// them: a `Range` of another unit than bytes, or of several ranges, is ignored (the whole
/// file, 200; §14.2 lets a server ignore any Range); an `If-Range` whose validator is not the
/// file's current entity tag or `Last-Modified`, exactly, drops the `Range` (§13.1.5: the
/// whole, changed file).
fn sanitize_range(h: &mut HeaderMap, etag: &str, modified: &str) {
    let single_bytes = h.get(header::RANGE).and_then(|v| v.to_str().ok()).is_some_and(|v| {
        let v = v.trim();
        v.len() > 6 && v[..6].eq_ignore_ascii_case("bytes=") && !v.contains(',')
    });
    if !single_bytes {
        h.remove(header::RANGE);
    }
    if let Some(v) = h.remove(header::IF_RANGE) {
        let v = v.to_str().unwrap_or("").trim();
        let fresh = if v.starts_with('"') { v == etag } else { v == modified };
        if !fresh {
            h.remove(header::RANGE);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_kept_only_when_single_bytes_and_fresh() {
        let range = |r: &str, if_range: Option<&str>| {
            let mut h = HeaderMap::new();
            h.insert(header::RANGE, HeaderValue::from_str(r).expect("value"));
            if let Some(v) = if_range {
                h.insert(header::IF_RANGE, HeaderValue::from_str(v).expect("value"));
            }
            sanitize_range(&mut h, "\"a-1\"", "Mon, 21 Dec 2026 10:00:00 GMT");
            assert!(h.get(header::IF_RANGE).is_none());
            h.get(header::RANGE).map(|v| v.to_str().expect("str").to_string())
        };
        assert_eq!(range("bytes=0-9", None).as_deref(), Some("bytes=0-9"));
        assert_eq!(range("items=0-1", None), None);
        assert_eq!(range("bytes=0-1,5-6", None), None);
        assert_eq!(range("bytes=0-9", Some("\"a-1\"")).as_deref(), Some("bytes=0-9"));
        assert_eq!(range("bytes=0-9", Some("\"stale\"")), None);
        assert_eq!(range("bytes=0-9", Some("W/\"a-1\"")), None, "weak tags never match");
        assert!(range("bytes=0-9", Some("Mon, 21 Dec 2026 10:00:00 GMT")).is_some());
        assert_eq!(range("bytes=0-9", Some("Sun, 20 Dec 2026 10:00:00 GMT")), None);
    }

    #[test]
    fn byte_ranges_read_as_rfc_9110_says() {
        let r = |v: &str| byte_range(v, 100);
        assert_eq!(r("bytes=0-9"), Some(Ok(0..10)));
        assert_eq!(r("bytes=90-200"), Some(Ok(90..100)), "clipped to the file");
        assert_eq!(r("bytes=95-"), Some(Ok(95..100)));
        assert_eq!(r("bytes=-8"), Some(Ok(92..100)), "the last 8 bytes");
        assert_eq!(r("bytes=-500"), Some(Ok(0..100)), "a suffix longer than the file");
        assert_eq!(r("bytes=100-"), Some(Err(())), "past the end: 416");
        assert_eq!(r("bytes=-0"), Some(Err(())));
        assert_eq!(r("bytes=9-0"), None, "last before first: ignored");
        assert_eq!(r("bytes=a-b"), None);
        assert_eq!(r("bytes=-"), None);
        assert_eq!(byte_range("bytes=0-", 0), Some(Err(())), "an empty file has no byte");
    }

    #[test]
    fn ids_are_canonical_whatever_their_form() {
        let id = "0193e1a2-7b3c-7def-8abc-0123456789ab";
        for raw in [id, &id.to_uppercase(), &format!("{{{id}}}"), &id.replace('-', "")] {
            assert_eq!(canonical_id(raw).as_deref(), Some(id), "{raw}");
        }
        assert_eq!(canonical_id("../etc/passwd"), None);
    }

    #[test]
    fn the_served_document_is_self_contained() {
        let v = openapi_json().expect("document");
        fn refs(v: &Value, out: &mut Vec<String>) {
            match v {
                Value::Object(o) => {
                    if let Some(Value::String(r)) = o.get("$ref") {
                        out.push(r.clone());
                    }
                    o.values().for_each(|x| refs(x, out));
                }
                Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
                _ => {}
            }
        }
        let mut all = Vec::new();
        refs(&v, &mut all);
        assert!(all.len() > 20);
        for r in all {
            let pointer = r.strip_prefix('#').unwrap_or_else(|| panic!("{r} is not local"));
            assert!(v.pointer(pointer).is_some_and(Value::is_object), "{r} resolves to nothing");
        }
    }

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
