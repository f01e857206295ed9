//! The service as it is put on a network, started for real and driven by a real HTTP client
//! (and raw TCP sockets): bearer tokens and scopes, ownership (404 for another principal's
//! job), quotas (429), idempotent submission, signed artifact links, idle and slow
//! connections closed while `/healthz` answers, event streams that always end with `done`,
//! `If-Range` and odd ranges, CORS preflights, request ids, metrics and retention.

use std::time::Duration;

use futures_util::StreamExt;
use serde_json::{Value, json};
use slurry::service::auth::{Keyring, Scope};
use slurry::service::db::SqliteStore;
use slurry::service::{RunningService, ServiceConfig, spawn};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::service::{config, data_dir, long, quick};

/// A guarded service's configuration: tokens required, quotas small.
fn guarded(dir: &std::path::Path) -> ServiceConfig {
    let mut c = config(dir);
    c.auth = true;
    c.cors_origins = vec!["https://dash.example".into()];
    c
}

/// A token for `name` with `scope`, made in `dir` as `slurry token create` makes it.
fn token(dir: &std::path::Path, name: &str, scope: Scope) -> String {
    std::fs::create_dir_all(dir).expect("dir");
    let db = SqliteStore::open(&dir.join("jobs.sqlite")).expect("db");
    let keys = Keyring::open(dir).expect("key");
    keys.create_token(&db, name, scope, "2026-12-21T00:00:00Z").expect("token").0
}

struct Client {
    base: String,
    http: reqwest::Client,
}

impl Client {
    fn new(s: &RunningService, token: Option<&str>) -> Self {
        Client {
            base: format!("http://{}", s.addr),
            http: slurry::service::client::http_client(token).expect("client"),
        }
    }

    async fn get(&self, path: &str) -> reqwest::Response {
        self.http.get(format!("{}{path}", self.base)).send().await.expect("get")
    }

    async fn post(&self, path: &str, body: &Value, key: Option<&str>) -> reqwest::Response {
        let mut r = self.http.post(format!("{}{path}", self.base)).json(body);
        if let Some(k) = key {
            r = r.header("idempotency-key", k);
        }
        r.send().await.expect("post")
    }

    async fn submit(&self, body: &Value) -> String {
        let r = self.post("/v1/jobs", body, None).await;
        assert_eq!(r.status(), 201);
        r.json::<Value>().await.expect("json")["jobID"].as_str().expect("id").to_string()
    }

    /// The events of job `id` from `last` on, to the end of the stream (bounded by 60 s).
    async fn events(&self, id: &str, last: Option<&str>) -> (u16, Vec<(String, Value)>) {
        let mut r = self.http.get(format!("{}/v1/jobs/{id}/events", self.base));
        if let Some(l) = last {
            r = r.header("last-event-id", l);
        }
        let r = r.send().await.expect("events");
        let status = r.status().as_u16();
        if status != 200 {
            return (status, Vec::new());
        }
        let mut out = Vec::new();
        let read = async {
            let mut stream = r.bytes_stream();
            let (mut buf, mut kind, mut data) = (String::new(), String::new(), String::new());
            while let Some(chunk) = stream.next().await {
                buf.push_str(&String::from_utf8_lossy(&chunk.expect("chunk")));
                while let Some(nl) = buf.find('\n') {
                    let line = buf[..nl].to_string();
                    buf.drain(..=nl);
                    if let Some(v) = line.strip_prefix("event:") {
                        kind = v.trim().into();
                    } else if let Some(v) = line.strip_prefix("data:") {
                        data.push_str(v.trim_start());
                    } else if line.is_empty() && !kind.is_empty() {
                        let v: Value = serde_json::from_str(&data).expect("data");
                        out.push((std::mem::take(&mut kind), v));
                        data.clear();
                    }
                }
            }
        };
        tokio::time::timeout(Duration::from_secs(60), read).await.expect("the stream ended");
        (status, out)
    }

    async fn wait_done(&self, id: &str) {
        let (_, evs) = self.events(id, None).await;
        assert_eq!(evs.last().map(|e| e.0.as_str()), Some("done"), "{evs:?}");
    }
}

async fn problem(r: reqwest::Response, status: u16) -> Value {
    assert_eq!(r.status().as_u16(), status);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    let rid = r.headers()["x-request-id"].to_str().expect("id").to_string();
    let p: Value = r.json().await.expect("problem");
    assert_eq!(p["status"], status);
    assert_eq!(p["requestId"], rid.as_str(), "the body names the request");
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_scopes_and_owners_decide_who_sees_what() {
    let dir = data_dir("access");
    let ann = token(&dir, "ann", Scope::Submit);
    let bob = token(&dir, "bob", Scope::Submit);
    let reader = token(&dir, "ann", Scope::Read);
    let root = token(&dir, "ops", Scope::Admin);
    // The command line makes tokens the same way.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_slurry"))
        .args(["token", "create", "cli", "--scope", "read", "--data-dir"])
        .arg(&dir)
        .output()
        .expect("token create");
    assert!(out.status.success());
    let cli = String::from_utf8(out.stdout).expect("utf8").trim().to_string();
    assert!(cli.starts_with("slurry_"), "{cli}");

    let s = spawn("127.0.0.1:0", guarded(&dir)).await.expect("start");
    let none = Client::new(&s, None);
    let (a, b, r, admin) = (
        Client::new(&s, Some(&ann)),
        Client::new(&s, Some(&bob)),
        Client::new(&s, Some(&reader)),
        Client::new(&s, Some(&root)),
    );
    // Health stays open; every /v1 route needs a token.
    assert_eq!(none.get("/healthz").await.status(), 200);
    // The dashboard's page and files hold no data: open, under a policy that lets them load
    // nothing from elsewhere; what they show comes from the /v1 routes, with the token.
    for (path, media) in
        [("/", "text/html"), ("/dashboard.js", "text/javascript"), ("/dashboard.css", "text/css")]
    {
        let resp = none.get(path).await;
        assert_eq!(resp.status(), 200, "{path}");
        let h = resp.headers();
        assert!(h["content-type"].to_str().expect("h").starts_with(media), "{path}");
        let csp = h["content-security-policy"].to_str().expect("h");
        assert!(csp.contains("default-src 'none'") && csp.contains("connect-src 'self'"), "{csp}");
    }
    for path in ["/v1/jobs", "/v1/scenarios", "/v1/openapi.json"] {
        let resp = none.get(path).await;
        assert!(resp.headers()["www-authenticate"].to_str().expect("h").starts_with("Bearer"));
        problem(resp, 401).await;
    }
    let last = if ann.ends_with('0') { '1' } else { '0' };
    let forged = Client::new(&s, Some(&format!("{}{last}", &ann[..ann.len() - 1])));
    let p = problem(forged.get("/v1/jobs").await, 401).await;
    assert!(p["detail"].as_str().expect("detail").contains("unknown"), "{p}");
    assert_eq!(Client::new(&s, Some(&cli)).get("/v1/jobs").await.status(), 200);
    // A read token reads and validates, never submits.
    assert_eq!(r.post("/v1/scenarios/validate", &quick(), None).await.status(), 200);
    let p = problem(r.post("/v1/jobs", &quick(), None).await, 403).await;
    assert!(p["detail"].as_str().expect("detail").contains("submit"), "{p}");

    // Ann's job: Bob gets 404 everywhere (as for a job that does not exist), Ann's read
    // token and the admin see it, whatever case its id is written in.
    let job = a.submit(&quick()).await;
    a.wait_done(&job).await;
    for path in [
        format!("/v1/jobs/{job}"),
        format!("/v1/jobs/{job}/results"),
        format!("/v1/jobs/{job}/artifacts/run.mcap"),
        format!("/v1/jobs/{job}/events"),
    ] {
        problem(b.get(&path).await, 404).await;
        assert_eq!(r.get(&path).await.status(), 200, "{path}");
        assert_eq!(admin.get(&path).await.status(), 200, "{path}");
    }
    assert_eq!(a.get(&format!("/v1/jobs/{}", job.to_uppercase())).await.status(), 200);
    let del = b.http.delete(format!("{}/v1/jobs/{job}", b.base)).send().await.expect("delete");
    problem(del, 404).await;
    let list = |c: &Client| {
        let c = c.http.get(format!("{}/v1/jobs", c.base));
        async move { c.send().await.expect("list").json::<Value>().await.expect("json") }
    };
    assert_eq!(list(&a).await["total"], 1);
    assert_eq!(list(&b).await["total"], 0);
    assert_eq!(list(&admin).await["jobs"][0]["owner"], "ann");

    // The viewer link in /results reads the recording without a token, that job only.
    let res: Value = a.get(&format!("/v1/jobs/{job}/results")).await.json().await.expect("json");
    let url = res["viewer"]["url"].as_str().expect("url").to_string();
    assert!(url.contains("?access="), "{url}");
    let got = reqwest::get(&url).await.expect("link");
    assert_eq!(got.status(), 200);
    assert!(got.bytes().await.expect("bytes").starts_with(b"\x89MCAP"));
    let tampered = url.replace("access=", "access=1");
    assert_eq!(reqwest::get(&tampered).await.expect("link").status(), 401);
    let other =
        url.replace(&format!("/jobs/{job}/"), "/jobs/01890000-0000-7000-8000-000000000000/");
    assert_eq!(reqwest::get(&other).await.expect("link").status(), 401);
    s.shutdown().await.expect("shutdown");

    // No authentication is refused on an address others can reach.
    let mut open = guarded(&dir);
    open.auth = false;
    assert!(spawn("0.0.0.0:0", open).await.is_err());
    let mut star = guarded(&dir);
    star.cors_origins = vec!["*".into()];
    assert!(spawn("127.0.0.1:0", star).await.is_err(), "any origin with tokens");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn quotas_answer_429_and_a_repeated_key_returns_the_first_job() {
    let dir = data_dir("quota");
    let ann = token(&dir, "ann", Scope::Submit);
    let bob = token(&dir, "bob", Scope::Submit);
    let mut cfg = guarded(&dir);
    cfg.workers = 1;
    cfg.quota.max_active_jobs = 1;
    // Room for one long job, not for one twice as long.
    let cost = |v: Value| {
        let v = slurry::scenario::from_value(v, &slurry::scenario::ValidationLimits::default())
            .expect("valid");
        slurry::service::dto::derived_of(&v)["estimate"]["cell_updates"].as_f64().expect("cost")
    };
    cfg.quota.max_active_cell_updates = 1.5 * cost(long());
    let s = spawn("127.0.0.1:0", cfg).await.expect("start");
    let (a, b) = (Client::new(&s, Some(&ann)), Client::new(&s, Some(&bob)));
    let first = a.submit(&long()).await;
    let r = a.post("/v1/jobs", &quick(), None).await;
    let retry: u64 = r.headers()["retry-after"].to_str().expect("h").parse().expect("secs");
    assert!(retry > 0);
    let p = problem(r, 429).await;
    assert!(p["detail"].as_str().expect("d").contains("(1)"), "{p}");
    // Bob's quota is his own; his too-large job can never fit, so it is 422, not 429.
    let twice =
        crate::service::settling(&["domain.spacing=0.0002", "time.duration=40", "output.every=5"]);
    assert!(cost(twice.clone()) > 1.9 * cost(long()));
    problem(b.post("/v1/jobs", &twice, None).await, 422).await;
    let bobs = b.submit(&quick()).await;
    // Idempotency: the same key and body give the first job; another body is 422.
    let d = a.http.delete(format!("{}/v1/jobs/{first}", a.base)).send().await.expect("cancel");
    assert!(d.status().is_success());
    a.wait_done(&first).await;
    let one = a.post("/v1/jobs", &quick(), Some("k-1")).await;
    assert_eq!(one.status(), 201);
    let one: Value = one.json().await.expect("json");
    let again = a.post("/v1/jobs", &quick(), Some("k-1")).await;
    assert_eq!(again.status(), 201, "the first answer again");
    let again: Value = again.json().await.expect("json");
    assert_eq!(one["jobID"], again["jobID"]);
    let mut other = quick();
    other["name"] = json!("another");
    let p = problem(a.post("/v1/jobs", &other, Some("k-1")).await, 422).await;
    assert!(p["type"].as_str().expect("t").ends_with("idempotency-key-reused"), "{p}");
    // Keys are per principal: Bob's k-1 is his own (his quick job has ended by then).
    b.wait_done(&bobs).await;
    let bk = b.post("/v1/jobs", &quick(), Some("k-1")).await;
    assert_eq!(bk.status(), 201);
    assert_ne!(bk.json::<Value>().await.expect("json")["jobID"], one["jobID"]);
    problem(a.post("/v1/jobs", &quick(), Some("")).await, 400).await;
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

/// Reads from `sock` until it is closed (EOF or reset), at most `within`; whether it was.
async fn closed_within(sock: &mut tokio::net::TcpStream, within: Duration) -> bool {
    let mut buf = [0u8; 4096];
    let wait = async {
        loop {
            match sock.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(_) => {}
            }
        }
    };
    tokio::time::timeout(within, wait).await.is_ok()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_and_slow_connections_are_closed_while_health_answers() {
    let dir = data_dir("conns");
    let mut cfg = config(&dir);
    cfg.connections.header_timeout = Duration::from_millis(800);
    cfg.connections.idle_timeout = Duration::from_millis(1500);
    let s = spawn("127.0.0.1:0", cfg).await.expect("start");
    let addr = s.addr;
    let mut socks = Vec::new();
    // 200 that never send a byte, 200 that send half a request head, 50 kept alive idle
    // after one request (each socket is two descriptors in this process).
    for k in 0..450 {
        let mut c = tokio::net::TcpStream::connect(addr).await.expect("connect");
        if (200..400).contains(&k) {
            c.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n").await.expect("write");
        } else if k >= 400 {
            c.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").await.expect("write");
            let mut buf = [0u8; 512];
            let n = c.read(&mut buf).await.expect("answer");
            assert!(buf[..n].starts_with(b"HTTP/1.1 200"), "{:?}", &buf[..n]);
        }
        socks.push(c);
    }
    // The service answers meanwhile.
    let health = reqwest::get(format!("http://{addr}/healthz")).await.expect("health");
    assert_eq!(health.status(), 200);
    // Every one is closed within the timeouts (with slack for a loaded machine).
    for (k, c) in socks.iter_mut().enumerate() {
        assert!(closed_within(c, Duration::from_secs(10)).await, "connection {k} stayed open");
    }
    let health = reqwest::get(format!("http://{addr}/healthz")).await.expect("health");
    assert_eq!(health.status(), 200);
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streams_end_with_done_ranges_follow_rfc_9110_and_browsers_may_post() {
    let dir = data_dir("http");
    let tok = token(&dir, "ann", Scope::Submit);
    let s = spawn("127.0.0.1:0", guarded(&dir)).await.expect("start");
    let a = Client::new(&s, Some(&tok));
    // A running job's stream with a Last-Event-ID beyond every event still ends with done.
    let job = a.submit(&quick()).await;
    let (st, evs) = a.events(&job, Some(&u64::MAX.to_string())).await;
    assert_eq!(st, 200);
    assert_eq!(evs.iter().map(|e| e.0.as_str()).collect::<Vec<_>>(), vec!["done"], "{evs:?}");
    // Once ended, a reader with any id gets done (an EventSource then stops).
    let (_, evs) = a.events(&job, Some("5")).await;
    assert_eq!(evs.last().map(|e| e.0.as_str()), Some("done"));
    let (_, evs) = a.events(&job, Some(&u64::MAX.to_string())).await;
    assert_eq!(evs.len(), 1);
    assert_eq!(a.events(&job, Some("abc")).await.0, 400);

    // Ranges: a fresh If-Range gives the part, a stale one the whole file, odd units and
    // several ranges the whole file.
    let url = format!("{}/v1/jobs/{job}/artifacts/run.mcap", a.base);
    let full = a.http.get(&url).send().await.expect("full");
    let etag = full.headers()["etag"].to_str().expect("etag").to_string();
    let modified = full.headers()["last-modified"].to_str().expect("lm").to_string();
    let len = full.bytes().await.expect("bytes").len();
    let ranged = |h: Vec<(&'static str, String)>| {
        let mut r = a.http.get(&url);
        for (k, v) in h {
            r = r.header(k, v);
        }
        async move {
            let r = r.send().await.expect("ranged");
            let st = r.status().as_u16();
            (st, r.bytes().await.expect("bytes").len())
        }
    };
    let range = ("range", "bytes=0-99".to_string());
    assert_eq!(ranged(vec![range.clone(), ("if-range", etag.clone())]).await, (206, 100));
    assert_eq!(ranged(vec![range.clone(), ("if-range", modified)]).await, (206, 100));
    assert_eq!(ranged(vec![range.clone(), ("if-range", "\"stale\"".into())]).await, (200, len));
    assert_eq!(
        ranged(vec![range, ("if-range", "Thu, 01 Jan 2026 00:00:00 GMT".into())]).await,
        (200, len)
    );
    assert_eq!(ranged(vec![("range", "items=0-1".into())]).await, (200, len));
    assert_eq!(ranged(vec![("range", "bytes=0-1,5-6".into())]).await, (200, len));

    // A dashboard on an allowed origin may POST JSON with a token and a key; others may not.
    let pre = |origin: &'static str| {
        a.http
            .request(reqwest::Method::OPTIONS, format!("{}/v1/jobs", a.base))
            .header("origin", origin)
            .header("access-control-request-method", "POST")
            .header(
                "access-control-request-headers",
                "authorization,content-type,idempotency-key,last-event-id,range",
            )
            .send()
    };
    let ok = pre("https://dash.example").await.expect("preflight");
    assert!(ok.status().is_success());
    assert_eq!(ok.headers()["access-control-allow-origin"], "https://dash.example");
    let methods = ok.headers()["access-control-allow-methods"].to_str().expect("m").to_string();
    assert!(methods.contains("POST") && methods.contains("DELETE"), "{methods}");
    let heads = ok.headers()["access-control-allow-headers"].to_str().expect("h").to_lowercase();
    for h in ["authorization", "content-type", "idempotency-key", "last-event-id", "range"] {
        assert!(heads.contains(h), "{h}: {heads}");
    }
    let no = pre("https://evil.example").await.expect("preflight");
    assert!(no.headers().get("access-control-allow-origin").is_none());

    // Every response names its request; the metrics count them.
    let r = a.http.get(format!("{}/v1/jobs", a.base)).header("x-request-id", "abc-123");
    assert_eq!(r.send().await.expect("get").headers()["x-request-id"], "abc-123");
    let m = reqwest::get(format!("{}/metrics", a.base)).await.expect("metrics");
    assert!(m.headers()["content-type"].to_str().expect("ct").contains("openmetrics"));
    let text = m.text().await.expect("text");
    for needle in [
        r#"slurry_http_requests_total{route="/v1/jobs",method="POST",status="201"} 1"#,
        r#"route="/v1/jobs/{id}/artifacts/{name}",method="GET",status="206""#,
        r#"slurry_jobs{status="successful"} 1"#,
        "slurry_queue_depth 0",
        "slurry_http_request_duration_seconds_bucket",
        "slurry_http_response_bytes_total",
    ] {
        assert!(text.contains(needle), "{needle} not in\n{text}");
    }
    s.shutdown().await.expect("shutdown");

    // Retention: over a disk budget of 0 bytes the ended job's files go, its status stays.
    let jobs = slurry::service::jobs::Jobs::open(
        &guarded(&dir).stores(),
        slurry::scenario::ValidationLimits::default(),
        4,
        1,
    )
    .expect("open");
    let keep = slurry::service::retention::Retention { max_age: None, max_disk_bytes: Some(0) };
    let gone = slurry::service::retention::apply(&jobs, &keep, std::time::SystemTime::now())
        .expect("retention");
    assert_eq!(gone, vec![job.clone()]);
    assert!(!jobs.job_dir(&job).exists());
    drop(jobs);
    let s = spawn("127.0.0.1:0", guarded(&dir)).await.expect("restart");
    let a = Client::new(&s, Some(&tok));
    let st: Value = a.get(&format!("/v1/jobs/{job}")).await.json().await.expect("json");
    assert_eq!(st["status"], "successful");
    assert!(st["expired"].is_string(), "{st}");
    problem(a.get(&format!("/v1/jobs/{job}/artifacts/run.mcap")).await, 410).await;
    s.shutdown().await.expect("shutdown");
    std::fs::remove_dir_all(&dir).expect("clean");
}
