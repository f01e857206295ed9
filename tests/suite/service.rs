//! The HTTP job service, started for real on port 0 and driven by a real HTTP client: submit →
//! events → successful → download (full and ranged) → the file parses; cancelling; every error
//! status with its problem body; a restart on the same data dir; 20 concurrent submissions;
//! and the routes and statuses of `api/openapi.yaml` against what the server answers.

use slurry::service::db::JobStore as _;
use std::collections::BTreeSet;
use std::path::PathBuf;

use crate::common::physics_messages;
use futures_util::StreamExt;
use serde_json::{Value, json};
use slurry::scenario::{self, ValidationLimits};
use slurry::service::{RunningService, ServiceConfig, spawn};

pub fn data_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("slurry-service-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

pub fn config(dir: &std::path::Path) -> ServiceConfig {
    ServiceConfig {
        data_dir: dir.to_path_buf(),
        workers: 2,
        queue_limit: 64,
        threads: 2,
        limits: ValidationLimits::default(),
        max_body_bytes: 64 << 10,
        cancel_on_shutdown: true,
        public_url: None,
        // These tests drive the open (loopback) service; tests/suite/access.rs the guarded one.
        auth: false,
        cors_origins: vec!["*".into()],
        ..ServiceConfig::default()
    }
}

/// The settling disk with IMB coupling, which stays stable on the coarse grids these service
/// tests use (IBM at D/h = 6.25 is not: its hydrodynamic force turns unstable within 50 steps).
pub fn settling(sets: &[&str]) -> Value {
    let mut v =
        scenario::parse_value(scenario::bundled("settling-disk").expect("bundled")).expect("json");
    scenario::apply_override(&mut v, "coupling.method=\"imb\"").expect("imb");
    for s in sets {
        scenario::apply_override(&mut v, s).expect("override");
    }
    v
}

/// 100 steps on 50 × 150 cells: a fraction of a second.
pub fn quick() -> Value {
    settling(&["domain.spacing=0.0004", "time.duration=0.16", "output.fields_every=10"])
}

/// Thousands of steps on 100 × 300 cells: runs long enough to be caught running.
pub fn long() -> Value {
    settling(&["domain.spacing=0.0002", "time.duration=20", "output.every=5"])
}

pub struct Api {
    pub base: String,
    pub http: reqwest::Client,
}

impl Api {
    /// A client of the service at `base` (`http://HOST:PORT`).
    pub fn at(base: &str) -> Self {
        Api { base: base.into(), http: reqwest::Client::new() }
    }

    fn new(s: &RunningService) -> Self {
        Api { base: format!("http://{}", s.addr), http: reqwest::Client::new() }
    }

    fn with_token(s: &RunningService, token: Option<&str>) -> Self {
        let http = slurry::service::client::http_client(token).expect("client");
        Api { base: format!("http://{}", s.addr), http }
    }

    pub async fn post(&self, path: &str, body: &Value) -> reqwest::Response {
        self.http
            .post(format!("{}{path}", self.base))
            .header("content-type", "application/json")
            .body(body.to_string())
            .send()
            .await
            .expect("post")
    }

    pub async fn get(&self, path: &str) -> reqwest::Response {
        self.http.get(format!("{}{path}", self.base)).send().await.expect("get")
    }

    pub async fn submit(&self, body: &Value) -> String {
        let r = self.post("/v1/jobs", body).await;
        assert_eq!(r.status(), 201);
        let v: Value = r.json().await.expect("json");
        v["jobID"].as_str().expect("id").to_string()
    }

    /// Reads the job's events until `until` returns true or the stream ends; returns them
    /// as (id, kind, data).
    pub async fn events_until(
        &self,
        id: &str,
        last_event_id: Option<u64>,
        mut until: impl FnMut(&str, &Value) -> bool,
    ) -> Vec<(u64, String, Value)> {
        let mut req = self.http.get(format!("{}/v1/jobs/{id}/events", self.base));
        if let Some(l) = last_event_id {
            req = req.header("last-event-id", l.to_string());
        }
        let r = req.send().await.expect("events");
        assert_eq!(r.status(), 200);
        assert!(r.headers()["content-type"].to_str().expect("ct").starts_with("text/event-stream"));
        let mut stream = r.bytes_stream();
        let (mut buf, mut out) = (String::new(), Vec::new());
        let (mut eid, mut kind, mut data) = (0u64, String::new(), String::new());
        while let Some(chunk) = stream.next().await {
            buf.push_str(&String::from_utf8_lossy(&chunk.expect("chunk")));
            while let Some(nl) = buf.find('\n') {
                let line = buf[..nl].to_string();
                buf.drain(..=nl);
                if let Some(v) = line.strip_prefix("id:") {
                    eid = v.trim().parse().expect("event id");
                } else if let Some(v) = line.strip_prefix("event:") {
                    kind = v.trim().into();
                } else if let Some(v) = line.strip_prefix("data:") {
                    data.push_str(v.trim_start());
                } else if line.is_empty() && !kind.is_empty() {
                    let v: Value = serde_json::from_str(&data).expect("event data");
                    let stop = until(&kind, &v);
                    out.push((eid, std::mem::take(&mut kind), v));
                    data.clear();
                    if stop {
                        return out;
                    }
                }
            }
        }
        out
    }

    pub async fn wait_done(&self, id: &str) -> Value {
        let evs = self.events_until(id, None, |k, _| k == "done").await;
        let (_, kind, data) = evs.last().expect("events").clone();
        assert_eq!(kind, "done", "{evs:?}");
        data
    }
}

pub fn mcap_status(bytes: &[u8]) -> String {
    let summary = mcap::Summary::read(bytes).expect("summary").expect("has summary");
    let result = summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(bytes, i).expect("metadata"))
        .find(|m| m.name == "result")
        .expect("result metadata");
    result.metadata["status"].clone()
}

async fn assert_problem(r: reqwest::Response, status: u16) -> Value {
    assert_eq!(r.status().as_u16(), status);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    let p: Value = r.json().await.expect("problem json");
    assert_eq!(p["status"], status);
    assert!(p["title"].is_string() && p["detail"].is_string() && p["type"].is_string(), "{p}");
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn submit_follow_and_download_full_and_ranged() {
    let dir = data_dir("flow");
    let s = spawn("127.0.0.1:0", config(&dir)).await.expect("start");
    let api = Api::new(&s);
    let r = api.post("/v1/jobs", &quick()).await;
    assert_eq!(r.status(), 201);
    let loc = r.headers()["location"].to_str().expect("location").to_string();
    let info: Value = r.json().await.expect("json");
    let id = info["jobID"].as_str().expect("id").to_string();
    assert_eq!(loc, format!("/v1/jobs/{id}"));
    assert_eq!(uuid::Uuid::parse_str(&id).expect("uuid").get_version_num(), 7);
    assert_eq!(info["status"], "accepted");
    assert_eq!(info["estimate"]["steps"], 100);
    assert_eq!(info["lattice"]["nx"], 50);

    let evs = api.events_until(&id, None, |k, _| k == "done").await;
    let ids: Vec<u64> = evs.iter().map(|e| e.0).collect();
    assert!(ids.windows(2).all(|w| w[1] > w[0]), "{ids:?}");
    let kinds: BTreeSet<&str> = evs.iter().map(|e| e.1.as_str()).collect();
    assert!(kinds.contains("status") && kinds.contains("progress"), "{kinds:?}");
    let (last_id, kind, done) = evs.last().expect("done").clone();
    assert_eq!((kind.as_str(), done["status"].as_str()), ("done", Some("successful")));
    // Resuming after the last-but-one event replays only the last.
    let again = api.events_until(&id, Some(last_id - 1), |k, _| k == "done").await;
    assert_eq!(again.len(), 1);
    assert_eq!(again[0].0, last_id);

    let job: Value = api.get(&format!("/v1/jobs/{id}")).await.json().await.expect("json");
    assert_eq!((job["status"].as_str(), job["progress"].as_u64()), (Some("successful"), Some(100)));
    assert!(job["finished"].is_string() && job["started"].is_string());

    let res: Value = api.get(&format!("/v1/jobs/{id}/results")).await.json().await.expect("json");
    assert_eq!(res["summary"]["status"], "completed");
    let url = res["viewer"]["url"].as_str().expect("url");
    assert!(url.ends_with(&format!("/v1/jobs/{id}/artifacts/run.mcap")), "{url}");
    assert!(
        res["viewer"]["foxglove"]
            .as_str()
            .expect("link")
            .contains("ds=remote-file&ds.url=http%3A%2F%2F")
    );

    let art = format!("{}/v1/jobs/{id}/artifacts/run.mcap", api.base);
    let full = api.http.get(&art).send().await.expect("get");
    assert_eq!(full.status(), 200);
    let h = full.headers().clone();
    assert_eq!(h["content-type"], "application/vnd.mcap");
    assert_eq!(h["accept-ranges"], "bytes");
    assert!(h.contains_key("etag") && h.get("content-encoding").is_none());
    let bytes = full.bytes().await.expect("body");
    assert_eq!(h["content-length"].to_str().expect("len"), bytes.len().to_string());
    assert_eq!(mcap_status(&bytes), "completed");
    let part = api.http.get(&art).header("range", "bytes=8-99").send().await.expect("range");
    assert_eq!(part.status(), 206);
    assert_eq!(
        part.headers()["content-range"].to_str().expect("cr"),
        format!("bytes 8-99/{}", bytes.len())
    );
    assert_eq!(part.bytes().await.expect("part").as_ref(), &bytes[8..100]);
    let head = api.http.head(&art).send().await.expect("head");
    assert_eq!(head.status(), 200);
    assert_eq!(head.headers()["content-length"].to_str().expect("len"), bytes.len().to_string());
    // A viewer on another origin may ask for ranges.
    let pre = api
        .http
        .request(reqwest::Method::OPTIONS, &art)
        .header("origin", "https://viewer.example")
        .header("access-control-request-method", "GET")
        .header("access-control-request-headers", "range")
        .send()
        .await
        .expect("preflight");
    assert!(pre.status().is_success());
    let allow = pre.headers()["access-control-allow-headers"].to_str().expect("ah").to_lowercase();
    assert!(allow.contains("range"), "{allow}");

    // The first estimate assumed a speed (nothing had run here); the next one of the kind
    // takes the speed this job measured, and says so.
    assert_eq!(info["estimate"]["basis"], "assumed");
    let v: Value = api.post("/v1/scenarios/validate", &quick()).await.json().await.expect("json");
    let e = &v["estimate"];
    assert_eq!((e["basis"].as_str(), e["measured_jobs"].as_u64()), (Some("measured"), Some(1)));
    let mlups = res["summary"]["mlups"].as_f64().expect("mlups");
    assert_eq!(e["assumed_mlups"].as_f64(), Some(mlups));
    let t = e["cell_updates"].as_f64().expect("cell updates") / (mlups * 1e6);
    assert!((e["expected_wall_time_s"].as_f64().expect("t") - t).abs() <= 1e-9 * t, "{e}");
    let range: Vec<f64> =
        serde_json::from_value(e["expected_wall_time_range_s"].clone()).expect("range");
    assert!(
        (range[0] - t / 1.25).abs() <= 1e-9 * t && (range[1] - t * 1.25).abs() <= 1e-9 * t,
        "{e}"
    );
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_running_job_leaves_a_valid_recording() {
    let dir = data_dir("cancel");
    let s = spawn("127.0.0.1:0", config(&dir)).await.expect("start");
    let api = Api::new(&s);
    let id = api.submit(&long()).await;
    // Wait until it is running and has progressed.
    api.events_until(&id, None, |k, v| k == "progress" && v["step"].as_u64() > Some(0)).await;
    let r = api.http.delete(format!("{}/v1/jobs/{id}", api.base)).send().await.expect("delete");
    assert_eq!(r.status(), 202);
    let done = api.wait_done(&id).await;
    assert_eq!(done["status"], "dismissed");
    let job: Value = api.get(&format!("/v1/jobs/{id}")).await.json().await.expect("json");
    assert_eq!(job["status"], "dismissed");
    assert!(job["progress"].as_u64().expect("progress") < 100);
    let bytes =
        api.get(&format!("/v1/jobs/{id}/artifacts/run.mcap")).await.bytes().await.expect("mcap");
    assert_eq!(mcap_status(&bytes), "stopped");
    // Deleting an ended job removes it and its files.
    let r = api.http.delete(format!("{}/v1/jobs/{id}", api.base)).send().await.expect("delete");
    assert_eq!(r.status(), 204);
    assert_problem(api.get(&format!("/v1/jobs/{id}")).await, 404).await;
    assert!(!dir.join("jobs").join(&id).exists());
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_is_a_problem_with_its_status() {
    let dir = data_dir("errors");
    let mut cfg = config(&dir);
    cfg.workers = 1;
    cfg.queue_limit = 1;
    cfg.max_body_bytes = 8 << 10;
    let s = spawn("127.0.0.1:0", cfg).await.expect("start");
    let api = Api::new(&s);
    // 422 with every issue and its pointer.
    let bad = settling(&["time.tau=0.4", "fluid.density=-1"]);
    let p = assert_problem(api.post("/v1/jobs", &bad).await, 422).await;
    let pointers: Vec<&str> = p["errors"]
        .as_array()
        .expect("errors")
        .iter()
        .filter_map(|e| e["pointer"].as_str())
        .collect();
    assert!(pointers.contains(&"/time/tau") && pointers.contains(&"/fluid/density"), "{p}");
    let p = assert_problem(api.post("/v1/scenarios/validate", &bad).await, 422).await;
    assert!(p["errors"][0]["detail"].is_string());
    // 400 malformed JSON.
    let r = api
        .http
        .post(format!("{}/v1/jobs", api.base))
        .header("content-type", "application/json")
        .body("{\"version\": 1,")
        .send()
        .await
        .expect("post");
    assert_problem(r, 400).await;
    // 413 over the body limit (nothing is queued).
    let mut huge = quick();
    huge["description"] = json!("x".repeat(20_000));
    assert_problem(api.post("/v1/jobs", &huge).await, 413).await;
    // 404 unknown job, route and scenario.
    assert_problem(api.get("/v1/jobs/01890000-0000-7000-8000-000000000000").await, 404).await;
    assert_problem(api.get("/v1/nothing").await, 404).await;
    assert_problem(api.get("/v1/scenarios/nope").await, 404).await;
    // 400 unknown status filter.
    assert_problem(api.get("/v1/jobs?status=done").await, 400).await;
    // One job running, one queued: the third gets 503 with Retry-After; the queued one's
    // artifact is not ready (409).
    let running = api.submit(&long()).await;
    api.events_until(&running, None, |k, v| k == "status" && v["status"] == "running").await;
    let queued = api.submit(&quick()).await;
    let r = api.post("/v1/jobs", &quick()).await;
    assert!(r.headers().contains_key("retry-after"));
    assert_problem(r, 503).await;
    assert_problem(api.get(&format!("/v1/jobs/{queued}/artifacts/run.mcap")).await, 409).await;
    assert_problem(api.get(&format!("/v1/jobs/{running}/results")).await, 409).await;
    // Dismissing the queued one answers at once.
    let r = api.http.delete(format!("{}/v1/jobs/{queued}", api.base)).send().await.expect("delete");
    assert_eq!(r.status(), 200);
    let v: Value = r.json().await.expect("json");
    assert_eq!(v["status"], "dismissed");
    // Validation without running.
    let r = api.post("/v1/scenarios/validate", &quick()).await;
    assert_eq!(r.status(), 200);
    let v: Value = r.json().await.expect("json");
    assert_eq!((v["valid"].as_bool(), v["estimate"]["cells"].as_u64()), (Some(true), Some(7500)));
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_finds_every_job_reruns_the_queued_and_the_interrupted() {
    let dir = data_dir("restart");
    let mut cfg = config(&dir);
    cfg.workers = 1;
    let s = spawn("127.0.0.1:0", cfg.clone()).await.expect("start");
    let api = Api::new(&s);
    let done = api.submit(&quick()).await;
    assert_eq!(api.wait_done(&done).await["status"], "successful");
    let running = api.submit(&long()).await;
    api.events_until(&running, None, |k, v| k == "status" && v["status"] == "running").await;
    let queued = api.submit(&quick()).await;
    // Shut down cancelling: the running job ends dismissed, the queued one stays queued.
    s.shutdown().await.expect("shutdown");
    // A job that was running when a process died (its row says running).
    let crashed = {
        let db = slurry::service::db::SqliteStore::open(&dir.join("jobs.sqlite")).expect("db");
        let mut row = db.get(&done).expect("get").expect("row");
        row.id = uuid::Uuid::now_v7().to_string();
        row.status = slurry::service::db::JobStatus::Running;
        row.summary = None;
        db.insert(&row).expect("insert");
        row.id
    };
    let s = spawn("127.0.0.1:0", cfg).await.expect("restart");
    let api = Api::new(&s);
    // The interrupted job had no checkpoint yet: it starts over, first.
    assert_eq!(api.wait_done(&crashed).await["status"], "successful");
    assert_eq!(api.wait_done(&queued).await["status"], "successful");
    let list: Value = api.get("/v1/jobs").await.json().await.expect("json");
    assert_eq!(list["total"], 4);
    let status = |id: &str| {
        list["jobs"]
            .as_array()
            .expect("jobs")
            .iter()
            .find(|j| j["jobID"] == id)
            .map(|j| (j["status"].clone(), j["message"].clone()))
            .expect("listed")
    };
    assert_eq!(status(&done).0, "successful");
    assert_eq!(status(&running).0, "dismissed");
    assert_eq!(status(&crashed).0, "successful");
    // The finished job's file survived the restart.
    let bytes =
        api.get(&format!("/v1/jobs/{done}/artifacts/run.mcap")).await.bytes().await.expect("mcap");
    assert_eq!(mcap_status(&bytes), "completed");
    // Its events, from the database: the final state.
    let evs = api.events_until(&done, None, |k, _| k == "done").await;
    assert_eq!(evs.last().expect("done").2["status"], "successful");
    // Filter and pages.
    let page: Value =
        api.get("/v1/jobs?status=successful&limit=1").await.json().await.expect("json");
    assert_eq!((page["total"].as_u64(), page["jobs"].as_array().map(Vec::len)), (Some(3), Some(1)));
    assert!(page["links"].as_array().expect("links").iter().any(|l| l["rel"] == "next"));
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_concurrent_submissions_on_two_workers_all_complete() {
    let dir = data_dir("twenty");
    let mut cfg = config(&dir);
    cfg.queue_limit = 20;
    let s = spawn("127.0.0.1:0", cfg).await.expect("start");
    let api = std::sync::Arc::new(Api::new(&s));
    let body = settling(&["domain.spacing=0.0004", "time.duration=0.08", "output.fields=[]"]);
    let tasks: Vec<_> = (0..20)
        .map(|_| {
            let api = std::sync::Arc::clone(&api);
            let body = body.clone();
            tokio::spawn(async move { api.submit(&body).await })
        })
        .collect();
    let mut ids = BTreeSet::new();
    for t in tasks {
        ids.insert(t.await.expect("task"));
    }
    assert_eq!(ids.len(), 20);
    for id in &ids {
        assert_eq!(api.wait_done(id).await["status"], "successful", "{id}");
    }
    let list: Value =
        api.get("/v1/jobs?status=successful&limit=100").await.json().await.expect("json");
    let listed: BTreeSet<String> = list["jobs"]
        .as_array()
        .expect("jobs")
        .iter()
        .map(|j| j["jobID"].as_str().expect("id").to_string())
        .collect();
    assert_eq!(listed, ids);
    let api = std::sync::Arc::try_unwrap(api).unwrap_or_else(|_| panic!("api shared"));
    drop(api);
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_openapi_contract_is_what_the_server_does() {
    let spec = slurry::service::routes::openapi_json().expect("spec");
    let dir = data_dir("contract");
    let mut cfg = config(&dir);
    cfg.workers = 1;
    cfg.queue_limit = 1;
    cfg.max_body_bytes = 8 << 10;
    cfg.auth = true;
    cfg.cors_origins = vec!["https://dash.example".into()];
    cfg.quota.max_active_jobs = 1;
    let mint = |name: &str, scope| {
        std::fs::create_dir_all(&dir).expect("dir");
        let db = slurry::service::db::SqliteStore::open(&dir.join("jobs.sqlite")).expect("db");
        let keys = slurry::service::auth::Keyring::open(&dir).expect("key");
        keys.create_token(&db, name, scope, "2026-12-21T00:00:00Z").expect("token").0
    };
    use slurry::service::auth::Scope;
    let (root, ann, reader) =
        (mint("ops", Scope::Admin), mint("ann", Scope::Submit), mint("ann", Scope::Read));
    let s = spawn("127.0.0.1:0", cfg).await.expect("start");
    // The admin drives the contract; no quota applies to it.
    let api = Api::with_token(&s, Some(&root));
    let served: Value = api.get("/v1/openapi.json").await.json().await.expect("json");
    assert_eq!(served, spec);

    // Every (path, method, status) the server is seen to answer, with the body checked
    // against the declared schema's required properties.
    let mut seen: BTreeSet<(String, String, String)> = BTreeSet::new();
    let schemas = spec["components"]["schemas"].clone();
    let check = |path: &str,
                 method: &str,
                 status: u16,
                 body: Option<&Value>,
                 seen: &mut BTreeSet<(String, String, String)>| {
        let op = &spec["paths"][path][method];
        assert!(op.is_object(), "{method} {path} is not in the contract");
        let resp = &op["responses"][status.to_string()];
        assert!(resp.is_object(), "{method} {path} answered {status}, not in the contract");
        if let (Some(b), Some(content)) = (body, resp["content"].as_object()) {
            for media in content.values() {
                if let Some(r) = media["schema"]["$ref"].as_str() {
                    let name = r.rsplit('/').next().expect("name");
                    for req in schemas[name]["required"].as_array().into_iter().flatten() {
                        let k = req.as_str().expect("key");
                        assert!(
                            b.get(k).is_some(),
                            "{method} {path} {status}: {name} needs {k}: {b}"
                        );
                    }
                }
            }
        }
        seen.insert((path.into(), method.into(), status.to_string()));
    };
    async fn json_of(r: reqwest::Response) -> (u16, Option<Value>) {
        let st = r.status().as_u16();
        let b = r.bytes().await.expect("body");
        (st, serde_json::from_slice(&b).ok())
    }
    let (st, b) = json_of(api.get("/healthz").await).await;
    check("/healthz", "get", st, b.as_ref(), &mut seen);
    let r = api.get("/metrics").await;
    check("/metrics", "get", r.status().as_u16(), None, &mut seen);
    // Without a token every /v1 operation is 401.
    let anon = Api::new(&s);
    let unknown = "01890000-0000-7000-8000-000000000000";
    for (path, ops) in spec["paths"].as_object().expect("paths") {
        if !path.starts_with("/v1/") {
            continue;
        }
        let url =
            format!("{}{}", anon.base, path.replace("{id}", unknown).replace("{name}", "run.mcap"));
        for method in ops.as_object().expect("ops").keys() {
            let m = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()).expect("method");
            let r = anon.http.request(m, &url).json(&quick()).send().await.expect("anon");
            let st = r.status().as_u16();
            let b: Option<Value> = r.json().await.ok();
            assert_eq!(st, 401, "{method} {path}");
            check(path, method, st, b.as_ref(), &mut seen);
        }
    }
    // A read token may not submit or cancel (403); over the job quota a principal gets 429.
    let read = Api::with_token(&s, Some(&reader));
    let own = Api::with_token(&s, Some(&ann));
    let sweep_body =
        json!({"scenario": quick(), "vary": [{"key": "time.duration", "values": [0.16]}]});
    for (path, body) in [("/v1/jobs", quick()), ("/v1/sweeps", sweep_body.clone())] {
        let (st, b) = json_of(read.post(path, &body).await).await;
        assert_eq!(st, 403);
        check(path, "post", st, b.as_ref(), &mut seen);
    }
    let anns = own.submit(&long()).await;
    // Running, so the queue has room and only the quota refuses.
    api.events_until(&anns, None, |k, v| k == "status" && v["status"] == "running").await;
    for (path, body) in [("/v1/jobs", quick()), ("/v1/sweeps", sweep_body.clone())] {
        let (st, b) = json_of(own.post(path, &body).await).await;
        assert_eq!(st, 429, "{path}");
        check(path, "post", st, b.as_ref(), &mut seen);
        // A malformed Idempotency-Key is 400.
        let r = own.http.post(format!("{}{path}", own.base)).header("idempotency-key", "a b");
        let (st, b) = json_of(r.json(&body).send().await.expect("post")).await;
        assert_eq!(st, 400, "{path}");
        check(path, "post", st, b.as_ref(), &mut seen);
    }
    let r = read.http.delete(format!("{}/v1/jobs/{anns}", read.base)).send().await.expect("del");
    let (st, b) = json_of(r).await;
    assert_eq!(st, 403);
    check("/v1/jobs/{id}", "delete", st, b.as_ref(), &mut seen);
    let r = api.http.delete(format!("{}/v1/jobs/{anns}", api.base)).send().await.expect("del");
    assert!(r.status().is_success());
    api.wait_done(&anns).await;
    let (st, b) = json_of(api.get("/v1/openapi.json").await).await;
    check("/v1/openapi.json", "get", st, b.as_ref(), &mut seen);
    let (st, b) = json_of(api.get("/v1/scenarios").await).await;
    check("/v1/scenarios", "get", st, b.as_ref(), &mut seen);
    for name in ["settling-disk", "nope"] {
        let (st, b) = json_of(api.get(&format!("/v1/scenarios/{name}")).await).await;
        check("/v1/scenarios/{name}", "get", st, b.as_ref(), &mut seen);
    }
    let mut huge = quick();
    huge["description"] = json!("x".repeat(20_000));
    let bad = settling(&["time.tau=0.4"]);
    for path in ["/v1/scenarios/validate", "/v1/jobs"] {
        for body in [&bad, &huge] {
            let (st, b) = json_of(api.post(path, body).await).await;
            check(path, "post", st, b.as_ref(), &mut seen);
        }
        let url = format!("{}{path}", api.base);
        let r = api.http.post(&url).header("content-type", "application/json").body("{").send();
        let (st, b) = json_of(r.await.expect("post")).await;
        check(path, "post", st, b.as_ref(), &mut seen);
        let r = api.http.post(&url).header("content-type", "text/plain").body(quick().to_string());
        let (st, b) = json_of(r.send().await.expect("post")).await;
        check(path, "post", st, b.as_ref(), &mut seen);
    }
    let (st, b) = json_of(api.post("/v1/scenarios/validate", &quick()).await).await;
    check("/v1/scenarios/validate", "post", st, b.as_ref(), &mut seen);
    // A finished job, a running one, a queued one, and a refused one.
    let r = api.post("/v1/jobs", &quick()).await;
    let (st, b) = json_of(r).await;
    check("/v1/jobs", "post", st, b.as_ref(), &mut seen);
    let done = b.expect("body")["jobID"].as_str().expect("id").to_string();
    api.wait_done(&done).await;
    let running = api.submit(&long()).await;
    api.events_until(&running, None, |k, v| k == "status" && v["status"] == "running").await;
    // A sweep of one point takes the queue's one place: its job is the queued one, and its
    // files wait for it.
    let (st, b) = json_of(api.post("/v1/sweeps", &sweep_body).await).await;
    check("/v1/sweeps", "post", st, b.as_ref(), &mut seen);
    let b = b.expect("sweep");
    let sweep = b["sweepID"].as_str().expect("sweep id").to_string();
    let queued = b["points"][0]["jobID"].as_str().expect("job id").to_string();
    let (st, b) = json_of(api.get(&format!("/v1/sweeps/{sweep}/artifacts/sweep.csv")).await).await;
    assert_eq!(st, 409);
    check("/v1/sweeps/{id}/artifacts/{name}", "get", st, b.as_ref(), &mut seen);
    let (st, b) = json_of(api.post("/v1/jobs", &quick()).await).await;
    check("/v1/jobs", "post", st, b.as_ref(), &mut seen);
    let (st, b) = json_of(api.post("/v1/sweeps", &sweep_body).await).await;
    assert_eq!(st, 503, "no room for the sweep: nothing queued");
    check("/v1/sweeps", "post", st, b.as_ref(), &mut seen);
    for bad in [
        json!({"scenario": quick(), "vary": []}),
        json!({"scenario": "nope", "vary": [{"key": "time.tau", "values": [0.8]}]}),
        json!({"scenario": quick(), "vary": [{"key": "time.tau", "values": [0.8]}], "reference": "ergun"}),
        json!({"vary": 3}),
    ] {
        let (st, b) = json_of(api.post("/v1/sweeps", &bad).await).await;
        assert_eq!(st, 422, "{bad}: {b:?}");
        check("/v1/sweeps", "post", st, b.as_ref(), &mut seen);
    }
    let huge_sweep = json!({"scenario": huge, "vary": [{"key": "time.tau", "values": [0.8]}]});
    let (st, b) = json_of(api.post("/v1/sweeps", &huge_sweep).await).await;
    check("/v1/sweeps", "post", st, b.as_ref(), &mut seen);
    let url = format!("{}/v1/sweeps", api.base);
    let r = api.http.post(&url).header("content-type", "application/json").body("{").send();
    let (st, b) = json_of(r.await.expect("post")).await;
    check("/v1/sweeps", "post", st, b.as_ref(), &mut seen);
    let r = api.http.post(&url).header("content-type", "text/plain").body(sweep_body.to_string());
    let (st, b) = json_of(r.send().await.expect("post")).await;
    check("/v1/sweeps", "post", st, b.as_ref(), &mut seen);
    for q in ["", "?status=running", "?status=nope"] {
        let (st, b) = json_of(api.get(&format!("/v1/jobs{q}")).await).await;
        check("/v1/jobs", "get", st, b.as_ref(), &mut seen);
    }
    for id in [done.as_str(), unknown] {
        let (st, b) = json_of(api.get(&format!("/v1/jobs/{id}")).await).await;
        check("/v1/jobs/{id}", "get", st, b.as_ref(), &mut seen);
        let (st, b) = json_of(api.get(&format!("/v1/jobs/{id}/results")).await).await;
        check("/v1/jobs/{id}/results", "get", st, b.as_ref(), &mut seen);
    }
    let (st, b) = json_of(api.get(&format!("/v1/jobs/{running}/results")).await).await;
    check("/v1/jobs/{id}/results", "get", st, b.as_ref(), &mut seen);
    let r = api.get(&format!("/v1/jobs/{done}/events")).await;
    check("/v1/jobs/{id}/events", "get", r.status().as_u16(), None, &mut seen);
    let (st, b) = json_of(api.get(&format!("/v1/jobs/{unknown}/events")).await).await;
    check("/v1/jobs/{id}/events", "get", st, b.as_ref(), &mut seen);
    let r =
        api.http.get(format!("{}/v1/jobs/{done}/events", api.base)).header("last-event-id", "x");
    let (st, b) = json_of(r.send().await.expect("events")).await;
    check("/v1/jobs/{id}/events", "get", st, b.as_ref(), &mut seen);
    let art = |id: &str, name: &str| format!("{}/v1/jobs/{id}/artifacts/{name}", api.base);
    for (id, name, range) in [
        (done.as_str(), "run.mcap", None),
        (done.as_str(), "summary.json", None),
        (done.as_str(), "run.mcap", Some("bytes=0-9")),
        (done.as_str(), "run.mcap", Some("bytes=999999999-")),
        (done.as_str(), "other.bin", None),
        (unknown, "run.mcap", None),
        (running.as_str(), "run.mcap", None),
    ] {
        let mut req = api.http.get(art(id, name));
        if let Some(r) = range {
            req = req.header("range", r);
        }
        let r = req.send().await.expect("get");
        let st = r.status().as_u16();
        let b: Option<Value> = if st >= 400 { r.json().await.ok() } else { None };
        check("/v1/jobs/{id}/artifacts/{name}", "get", st, b.as_ref(), &mut seen);
        let h = api.http.head(art(id, name)).send().await.expect("head");
        if range.is_none() {
            check("/v1/jobs/{id}/artifacts/{name}", "head", h.status().as_u16(), None, &mut seen);
        }
    }
    // Retention removed the finished job's files: 410, its status stays.
    let db = slurry::service::db::SqliteStore::open(&dir.join("jobs.sqlite")).expect("db");
    assert!(db.expire(&done, "2026-12-21T00:00:00Z").expect("expire"));
    drop(db);
    let (st, b) = json_of(api.get(&format!("/v1/jobs/{done}/results")).await).await;
    check("/v1/jobs/{id}/results", "get", st, b.as_ref(), &mut seen);
    let (st, b) = json_of(api.get(&format!("/v1/jobs/{done}/artifacts/run.mcap")).await).await;
    check("/v1/jobs/{id}/artifacts/{name}", "get", st, b.as_ref(), &mut seen);
    let h = api.http.head(art(&done, "run.mcap")).send().await.expect("head");
    check("/v1/jobs/{id}/artifacts/{name}", "head", h.status().as_u16(), None, &mut seen);
    assert_eq!((st, h.status().as_u16()), (410, 410));
    for id in [queued.as_str(), running.as_str(), done.as_str(), unknown] {
        let r = api.http.delete(format!("{}/v1/jobs/{id}", api.base)).send().await.expect("delete");
        let (st, b) = json_of(r).await;
        check("/v1/jobs/{id}", "delete", st, b.as_ref(), &mut seen);
    }
    // The sweep's only job was dismissed: it has ended, and so its files exist.
    for id in [sweep.as_str(), unknown] {
        let (st, b) = json_of(api.get(&format!("/v1/sweeps/{id}")).await).await;
        check("/v1/sweeps/{id}", "get", st, b.as_ref(), &mut seen);
    }
    for (id, name) in
        [(sweep.as_str(), "sweep.json"), (sweep.as_str(), "nope"), (unknown, "sweep.csv")]
    {
        let (st, b) = json_of(api.get(&format!("/v1/sweeps/{id}/artifacts/{name}")).await).await;
        check("/v1/sweeps/{id}/artifacts/{name}", "get", st, b.as_ref(), &mut seen);
    }
    // Every status the contract declares was seen.
    let mut declared = BTreeSet::new();
    for (path, ops) in spec["paths"].as_object().expect("paths") {
        for (method, op) in ops.as_object().expect("ops") {
            for status in op["responses"].as_object().expect("responses").keys() {
                declared.insert((path.clone(), method.clone(), status.clone()));
            }
        }
    }
    let missing: Vec<_> = declared.difference(&seen).collect();
    assert!(missing.is_empty(), "declared but never answered: {missing:?}");
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_with_open_streams_lets_the_running_job_finish_and_keeps_the_queued() {
    let dir = data_dir("drain");
    let mut cfg = config(&dir);
    cfg.workers = 1;
    cfg.cancel_on_shutdown = false;
    let s = spawn("127.0.0.1:0", cfg).await.expect("start");
    let api = std::sync::Arc::new(Api::new(&s));
    let running = api.submit(&settling(&["domain.spacing=0.0002", "time.duration=0.4"])).await;
    api.events_until(&running, None, |k, v| k == "status" && v["status"] == "running").await;
    let queued = api.submit(&quick()).await;
    // A client follows the queued job; the service must still be able to stop.
    let (open_tx, open_rx) = tokio::sync::oneshot::channel();
    let follower = {
        let api = std::sync::Arc::clone(&api);
        let q = queued.clone();
        let mut open = Some(open_tx);
        tokio::spawn(async move {
            api.events_until(&q, None, |k, _| {
                if let Some(t) = open.take() {
                    let _ = t.send(()); // the stream is open: its first event arrived
                }
                k == "done"
            })
            .await
        })
    };
    open_rx.await.expect("stream open");
    s.shutdown().await.expect("shutdown");
    let seen = follower.await.expect("follower");
    assert!(seen.iter().all(|e| e.1 != "done"), "the queued job did not run: {seen:?}");
    let db = slurry::service::db::SqliteStore::open(&dir.join("jobs.sqlite")).expect("db");
    let status = |id: &str| db.get(id).expect("get").expect("row").status;
    assert_eq!(status(&running), slurry::service::db::JobStatus::Successful);
    assert_eq!(status(&queued), slurry::service::db::JobStatus::Accepted);
    drop(db);
    std::fs::remove_dir_all(&dir).expect("clean");
}

/// A sweep through the service is the command line's sweep: the same points, one job each (the
/// invalid ones none), the same errors against the analytic Poiseuille profile, and its files
/// once every job has ended.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sweep_through_the_service_measures_what_the_command_line_measures() {
    use slurry::sweep::{Axis, ReferenceChoice, Sweep};
    let dir = data_dir("sweep");
    let s = spawn("127.0.0.1:0", config(&dir)).await.expect("start");
    let api = Api::new(&s);
    let body = json!({
        "scenario": "poiseuille-channel",
        "vary": [
            {"key": "domain.spacing", "values": [0.0001, 0.00005, -1]},
            {"key": "fluid.collision", "values": ["bgk", "trt"]}
        ]
    });
    // A mistyped field is named by its JSON pointer.
    let bad = json!({"scenario": "poiseuille-channel", "vary": [{"key": 1, "values": [1]}]});
    let r = api.post("/v1/sweeps", &bad).await;
    assert_eq!(r.status(), 422);
    let p: Value = r.json().await.expect("problem");
    assert_eq!(p["errors"][0]["pointer"], "/vary/0/key", "{p}");
    let r = api.post("/v1/sweeps", &body).await;
    assert_eq!(r.status(), 201);
    let created: Value = r.json().await.expect("json");
    let sweep = created["sweepID"].as_str().expect("id").to_string();
    let points = created["points"].as_array().expect("points").clone();
    assert_eq!(points.len(), 6);
    for p in &points[4..] {
        assert_eq!(p["status"], "invalid", "{p}");
        assert!(p["jobID"].is_null());
        assert!(p["message"].as_str().expect("why").contains("/domain/spacing"), "{p}");
    }
    for p in &points[..4] {
        let id = p["jobID"].as_str().expect("job");
        assert_eq!(api.wait_done(id).await["status"], "successful");
    }
    let st: Value = api.get(&format!("/v1/sweeps/{sweep}")).await.json().await.expect("json");
    assert_eq!(st["status"], "successful", "{st}");
    assert_eq!(st["counts"]["successful"], 4);
    let report: Value = api
        .get(&format!("/v1/sweeps/{sweep}/artifacts/sweep.json"))
        .await
        .json()
        .await
        .expect("report");
    let base = scenario::parse_value(scenario::bundled("poiseuille-channel").expect("bundled"))
        .expect("json");
    let axes = vec![
        Axis::parse("domain.spacing=0.0001,0.00005,-1").expect("axis"),
        Axis::parse("fluid.collision=bgk,trt").expect("axis"),
    ];
    let local = Sweep::plan(base, axes, ReferenceChoice::Auto, ValidationLimits::default())
        .expect("plan")
        .run("local", |_| {});
    assert_eq!(report["reference"], "poiseuille");
    for (k, p) in local.points.iter().enumerate() {
        let remote = &report["points"][k];
        assert_eq!(remote["status"], p.status.as_str(), "point {k}");
        match p.error {
            Some(e) => {
                let r = remote["error"].as_f64().expect("error");
                assert!((r - e).abs() <= 1e-12 * e, "point {k}: service {r} vs command line {e}");
            }
            None => assert!(remote["error"].is_null()),
        }
    }
    let csv = api.get(&format!("/v1/sweeps/{sweep}/artifacts/sweep.csv")).await;
    assert_eq!(csv.headers()["content-type"], "text/csv; charset=utf-8");
    assert_eq!(csv.text().await.expect("csv").lines().count(), 7);
    let svg = api.get(&format!("/v1/sweeps/{sweep}/artifacts/tradeoff.svg")).await;
    assert!(svg.text().await.expect("svg").starts_with("<svg"));
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_status_carries_the_warnings_its_run_raised() {
    // One sweep a step of plain conjugate gradients cannot meet a tolerance of 1e-12: every
    // step is unconverged (the preconditioned default would solve the lone disk in that sweep).
    let dir = data_dir("warned");
    let s = spawn("127.0.0.1:0", config(&dir)).await.expect("start");
    let api = Api::new(&s);
    let mut scene = quick();
    for set in [
        "coupling.method=\"ibm\"",
        "coupling.relaxation=\"plain_cg\"",
        "coupling.max_iterations=1",
        "coupling.tolerance=1e-12",
    ] {
        scenario::apply_override(&mut scene, set).expect("override");
    }
    let r = api.post("/v1/jobs", &scene).await;
    assert_eq!(r.status(), 201);
    let info: Value = r.json().await.expect("json");
    let id = info["jobID"].as_str().expect("id").to_string();
    assert!(info.get("warnings").is_none(), "no run-time warning before it runs: {info}");
    api.events_until(&id, None, |k, _| k == "done").await;
    let job: Value = api.get(&format!("/v1/jobs/{id}")).await.json().await.expect("json");
    assert_eq!(job["status"], "successful");
    let w = job["warnings"].as_array().expect("warnings");
    let ibm = w.iter().find(|w| w["kind"] == "ibm_unconverged").expect("ibm warning");
    assert_eq!(
        (ibm["origin"].as_str(), ibm["pointer"].as_str()),
        (Some("run"), Some("/coupling/tolerance"))
    );
    // The disk and the fluid start at rest, but the markers' target is the disk's velocity at
    // the end of the step (the implicit particle update), which its weight has already
    // changed: every step from the first has a slip left after its one sweep.
    assert_eq!(ibm["first_step"], 1, "{ibm}");
    assert_eq!(ibm["count"], 100, "steps 1 to 100: {ibm}");
    let res: Value = api.get(&format!("/v1/jobs/{id}/results")).await.json().await.expect("json");
    assert_eq!(res["summary"]["particles"]["ibm"]["unconverged_steps"], 100);
    let in_summary = res["summary"]["warnings"].as_array().expect("summary warnings");
    assert!(in_summary.iter().any(|x| x == ibm), "{in_summary:?}");
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

/// A child process killed (SIGKILL) when dropped, so a failing test leaves none behind.
pub struct Killed(pub std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `slurry serve` as a child process on `port` over `dir`, once it answers.
fn serve_child(dir: &std::path::Path, port: u16) -> Killed {
    let bin = env!("CARGO_BIN_EXE_slurry");
    let url = format!("http://127.0.0.1:{port}");
    let child = std::process::Command::new(bin)
        .args(["serve", "--addr", &format!("127.0.0.1:{port}"), "--workers", "1", "--threads", "2"])
        // The killed process's lease lapses 2 s after its last heartbeat.
        .args(["--no-auth", "--lease-s", "2"])
        .arg("--data-dir")
        .arg(dir)
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("serve");
    let answers = || {
        std::process::Command::new(bin)
            .args(["health", "--server", &url])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let up = (0..200).any(|_| {
        answers() || {
            std::thread::sleep(std::time::Duration::from_millis(50));
            false
        }
    });
    let child = Killed(child);
    assert!(up, "the service did not answer");
    child
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_service_resumes_its_running_job_to_the_recording_an_uninterrupted_job_makes() {
    let dir = data_dir("sigkill");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port();
    let base = format!("http://127.0.0.1:{port}");
    let http = reqwest::Client::new();
    // 5000 steps on 100 × 300 cells, a checkpoint every 500.
    let scene = settling(&[
        "domain.spacing=0.0002",
        "time.duration=4",
        "output.every=10",
        "checkpoint.every=500",
    ]);
    let server = serve_child(&dir, port);
    let submit = |body: Value| {
        let (http, base) = (http.clone(), base.clone());
        async move {
            let r = http.post(format!("{base}/v1/jobs")).json(&body).send().await.expect("post");
            assert_eq!(r.status().as_u16(), 201);
            r.json::<Value>().await.expect("json")["jobID"].as_str().expect("id").to_string()
        }
    };
    let killed = submit(scene.clone()).await;
    // A second job of the same scene waits behind it: the uninterrupted reference.
    let reference = submit(scene).await;
    let checkpoint = dir.join("jobs").join(&killed).join("run.checkpoint");
    let written = (0..1200).any(|_| {
        checkpoint.exists() || {
            std::thread::sleep(std::time::Duration::from_millis(10));
            false
        }
    });
    assert!(written, "no checkpoint appeared");
    // SIGKILL, and reaped.
    drop(server);
    let partial = dir.join("jobs").join(&killed).join("run.mcap.partial");
    assert!(partial.exists(), "the killed job's recording is a partial file");
    let server = serve_child(&dir, port);
    let status = |id: String| {
        let (http, base) = (http.clone(), base.clone());
        async move {
            let r = http.get(format!("{base}/v1/jobs/{id}")).send().await.expect("get");
            r.json::<Value>().await.expect("json")
        }
    };
    let mut resumed_message = String::new();
    let mut ended = false;
    for _ in 0..6000 {
        let (a, b) = (status(killed.clone()).await, status(reference.clone()).await);
        // The last message seen running (the first, at the claim, is a bare "running").
        if a["status"] == "running" {
            resumed_message = a["message"].as_str().unwrap_or_default().to_string();
        }
        if a["status"] != "running" && a["status"] != "accepted" && b["status"] == "successful" {
            assert_eq!(a["status"], "successful", "{a}");
            ended = true;
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert!(ended, "the jobs did not end");
    // Seen running after the restart (unless it ended between two looks), it said from where.
    // (Its lease, held by the killed process, lapsed 2 s after the kill.)
    if !resumed_message.is_empty() {
        assert!(resumed_message.starts_with("running, resumed from step"), "{resumed_message}");
    }
    let file = |id: String| {
        let (http, base) = (http.clone(), base.clone());
        async move {
            let r = http.get(format!("{base}/v1/jobs/{id}/artifacts/run.mcap")).send().await;
            r.expect("get").bytes().await.expect("bytes").to_vec()
        }
    };
    let (a, b) = (file(killed.clone()).await, file(reference.clone()).await);
    assert_eq!(mcap_status(&a), "completed");
    // It went on from its checkpoint (it did not start over): its log says so.
    let resumed_log = mcap::MessageStream::new(&a)
        .expect("stream")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.topic == "/log")
        .any(|m| m.data.windows(29).any(|w| w == b"resumed from a checkpoint aft"));
    assert!(resumed_log, "no /log message of the resume");
    let (pa, pb) = (physics_messages(&a), physics_messages(&b));
    assert!(pa.len() > 100, "{}", pa.len());
    assert_eq!(pa.len(), pb.len(), "every step once");
    assert!(pa == pb, "the resumed job recorded what the uninterrupted one did");
    assert!(!dir.join("jobs").join(&killed).join("run.checkpoint").exists());
    drop(server);
    std::fs::remove_dir_all(&dir).expect("clean");
}
