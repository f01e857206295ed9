//! A service spread over processes, on one machine as it would be on four: PostgreSQL as the
//! job store, an S3-compatible object store for the job files, one API process without
//! workers (`serve --workers 0`) and three worker processes (`slurry worker --threads 1`),
//! each with a data directory of its own (no file is shared but through the store). A sweep
//! of six points and four single jobs go in; one worker is killed (SIGKILL) while it runs a
//! job; every job must end `successful` with a readable recording served from the store, none
//! may have run to completion twice, and no lease and no checkpoint may be left behind.
//!
//! PostgreSQL is the server `SLURRY_TEST_POSTGRES` names (default
//! `postgres://postgres@127.0.0.1:5432/postgres`; `.ci/run` starts it); the test makes a
//! database of its own there and drops it. The object store is moto's S3 server (PyPI
//! `moto[server]`, `tests/interop/requirements-s3.txt`): it speaks the S3 REST protocol with
//! multipart uploads, ranged reads and listing, runs from one pip install without a
//! container, and keeps everything in memory, so each test starts from an empty store. The
//! test runs the `moto_server` that `SLURRY_TEST_MOTO` names (`.ci/run` sets it), else
//! installs one into `target/s3-venv`.

use std::collections::BTreeMap;
use std::time::Duration;

use serde_json::{Value, json};

use crate::service::{Api, Killed, data_dir, mcap_status, settling};

/// A database of this test's own on the development PostgreSQL server.
struct Database {
    url: String,
    admin: String,
    name: String,
}

impl Database {
    /// (On a thread of its own: the client blocks, and may not on the test's async threads.)
    fn new(tag: &str) -> Self {
        let tag = tag.to_string();
        std::thread::spawn(move || Self::make(&tag)).join().expect("database")
    }

    fn make(tag: &str) -> Self {
        let admin = std::env::var("SLURRY_TEST_POSTGRES")
            .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/postgres".into());
        let name = format!("slurry_{tag}_{}", std::process::id());
        let mut c = postgres::Client::connect(&admin, postgres::NoTls).unwrap_or_else(|e| {
            panic!("PostgreSQL at {admin} (set SLURRY_TEST_POSTGRES; .ci/run starts it): {e}")
        });
        // (Two statements: a multi-statement batch is one transaction, which these refuse.)
        c.batch_execute(&format!("DROP DATABASE IF EXISTS {name}")).expect("drop database");
        c.batch_execute(&format!("CREATE DATABASE {name}")).expect("create database");
        let base = admin.rsplit_once('/').map_or(admin.as_str(), |(b, _)| b).to_string();
        Database { url: format!("{base}/{name}"), admin, name }
    }

    /// Runs `sql` off the async threads (the client blocks) and returns its rows as text.
    async fn query(&self, sql: &str) -> Vec<Vec<Option<String>>> {
        let (url, sql) = (self.url.clone(), sql.to_string());
        tokio::task::spawn_blocking(move || {
            let mut c = postgres::Client::connect(&url, postgres::NoTls).expect("connect");
            let rows = c.simple_query(&sql).expect("query");
            rows.into_iter()
                .filter_map(|m| match m {
                    postgres::SimpleQueryMessage::Row(r) => {
                        Some((0..r.len()).map(|i| r.get(i).map(str::to_string)).collect())
                    }
                    _ => None,
                })
                .collect()
        })
        .await
        .expect("query task")
    }
}

impl Drop for Database {
    fn drop(&mut self) {
        let (admin, name) = (self.admin.clone(), self.name.clone());
        let _ = std::thread::spawn(move || {
            if let Ok(mut c) = postgres::Client::connect(&admin, postgres::NoTls) {
                let _ = c.batch_execute(&format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)"));
            }
        })
        .join();
    }
}

/// The `moto_server` to run: `SLURRY_TEST_MOTO`, or one installed into `target/s3-venv`.
fn moto_binary() -> std::path::PathBuf {
    if let Ok(p) = std::env::var("SLURRY_TEST_MOTO") {
        return p.into();
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let venv = root.join("target/s3-venv");
    let bin = venv.join("bin/moto_server");
    if !bin.exists() {
        let ok = std::process::Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "python3 -m venv {} failed", venv.display());
        let ok = std::process::Command::new(venv.join("bin/pip"))
            .args(["install", "--quiet", "--disable-pip-version-check", "-r"])
            .arg(root.join("tests/interop/requirements-s3.txt"))
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "installing moto[server] into {} failed", venv.display());
    }
    bin
}

/// An S3 server of this test's own, with one empty bucket.
struct S3 {
    _server: Killed,
    endpoint: String,
    bucket: String,
}

impl S3 {
    async fn start(bucket: &str) -> Self {
        let port = free_port();
        let mut cmd = std::process::Command::new(moto_binary());
        cmd.args(["-H", "127.0.0.1", "-p", &port.to_string()]);
        cmd.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null());
        let server = Killed(cmd.spawn().expect("moto_server"));
        let endpoint = format!("http://127.0.0.1:{port}");
        let http = reqwest::Client::new();
        let mut made = false;
        for _ in 0..300 {
            // (moto does not check signatures: a plain PUT makes the bucket.)
            if let Ok(r) = http.put(format!("{endpoint}/{bucket}")).send().await {
                assert!(r.status().is_success(), "creating the bucket: {}", r.status());
                made = true;
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        assert!(made, "the S3 server at {endpoint} did not answer");
        S3 { _server: server, endpoint, bucket: bucket.into() }
    }

    /// The keys under `prefix`.
    async fn keys(&self, prefix: &str) -> Vec<String> {
        let url = format!("{}/{}?list-type=2&prefix={prefix}", self.endpoint, self.bucket);
        let xml = reqwest::get(url).await.expect("list").text().await.expect("text");
        xml.split("<Key>")
            .skip(1)
            .filter_map(|k| k.split("</Key>").next())
            .map(String::from)
            .collect()
    }

    fn env(&self, cmd: &mut std::process::Command) {
        cmd.env("AWS_ENDPOINT_URL", &self.endpoint)
            .env("AWS_REGION", "us-east-1")
            .env("AWS_ACCESS_KEY_ID", "slurry-test")
            .env("AWS_SECRET_ACCESS_KEY", "slurry-test");
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_api_process_and_three_workers_on_postgresql_lose_no_job_when_a_worker_is_killed() {
    let db = Database::new("cluster");
    let s3 = S3::start("slurry-cluster").await;
    let store = format!("s3://{}/lab/jobs", s3.bucket);
    let dir = data_dir("cluster");
    let bin = env!("CARGO_BIN_EXE_slurry");
    // Each process has a data directory of its own, as on a machine of its own.
    let common = |cmd: &mut std::process::Command, name: &str| {
        cmd.arg("--database").arg(&db.url).arg("--artifacts").arg(&store);
        cmd.arg("--data-dir").arg(dir.join(name)).args(["--lease-s", "2"]);
        cmd.stderr(std::process::Stdio::null());
        s3.env(cmd);
    };
    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let mut api_cmd = std::process::Command::new(bin);
    api_cmd.args(["serve", "--addr", &format!("127.0.0.1:{port}"), "--workers", "0", "--no-auth"]);
    common(&mut api_cmd, "api");
    let _api_process = Killed(api_cmd.spawn().expect("serve"));
    let mut workers: Vec<Option<Killed>> = (0..3)
        .map(|k| {
            let mut w = std::process::Command::new(bin);
            w.args(["worker", "--workers", "1", "--threads", "1"]);
            common(&mut w, &format!("worker-{k}"));
            Some(Killed(w.spawn().expect("worker")))
        })
        .collect();
    let api = Api::at(&base);
    let mut up = false;
    for _ in 0..200 {
        if let Ok(r) = api.http.get(format!("{base}/healthz")).send().await
            && r.status() == 200
        {
            up = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(up, "the API process did not answer");

    // Four single jobs of 2500 steps on 100 × 300 cells, a checkpoint every 250; a sweep of
    // six short points.
    let single = settling(&[
        "domain.spacing=0.0002",
        "time.duration=2",
        "output.every=25",
        "checkpoint.every=250",
    ]);
    let mut singles = Vec::new();
    for _ in 0..4 {
        singles.push(api.submit(&single).await);
    }
    let quick = settling(&["domain.spacing=0.0004", "output.fields_every=10"]);
    let sweep_body = json!({"scenario": quick, "vary": [
        {"key": "time.duration", "values": [0.06, 0.08, 0.1, 0.12, 0.14, 0.16]}
    ]});
    let r = api.post("/v1/sweeps", &sweep_body).await;
    assert_eq!(r.status(), 201);
    let sweep: Value = r.json().await.expect("sweep");
    let sweep_id = sweep["sweepID"].as_str().expect("sweep id").to_string();

    // Kill the worker that holds a single job once that job has a checkpoint in the store.
    let mut killed_job = None;
    for _ in 0..3000 {
        let rows =
            db.query("SELECT id, lease_owner FROM jobs WHERE status = 'running' ORDER BY id").await;
        let stored = s3.keys("lab/jobs/").await;
        let caught = rows.iter().find_map(|r| {
            let id = r[0].clone()?;
            let owner = r[1].clone()?;
            let ck = stored.iter().any(|k| {
                k.starts_with(&format!("lab/jobs/{id}/attempts/")) && k.ends_with("/run.checkpoint")
            });
            (singles.contains(&id) && ck).then_some((id, owner))
        });
        if let Some((id, owner)) = caught {
            let pid: u32 = owner.split(':').nth(1).and_then(|p| p.parse().ok()).expect("pid");
            let slot = workers
                .iter_mut()
                .find(|w| w.as_ref().is_some_and(|k| k.0.id() == pid))
                .expect("a worker of this test holds it");
            drop(slot.take()); // SIGKILL, and reaped
            killed_job = Some(id);
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let killed_job = killed_job.expect("no single job was caught running after a checkpoint");

    // Every job ends, streamed by the API process from the database, whoever ran it.
    let sweep_status: Value =
        api.get(&format!("/v1/sweeps/{sweep_id}")).await.json().await.expect("sweep status");
    let points: Vec<String> = sweep_status["points"]
        .as_array()
        .expect("points")
        .iter()
        .map(|p| p["jobID"].as_str().expect("point job").to_string())
        .collect();
    assert_eq!(points.len(), 6, "{sweep_status}");
    let all: Vec<String> = singles.iter().chain(&points).cloned().collect();
    for id in &all {
        let done = tokio::time::timeout(Duration::from_secs(300), api.wait_done(id))
            .await
            .unwrap_or_else(|_| panic!("job {id} did not end"));
        assert_eq!(done["status"], "successful", "{id}: {done}");
        let bytes = api
            .get(&format!("/v1/jobs/{id}/artifacts/run.mcap"))
            .await
            .bytes()
            .await
            .expect("recording");
        assert_eq!(mcap_status(&bytes), "completed", "{id}");
    }
    // The killed job was interrupted once and resumed from its checkpoint by another worker.
    let st: Value = api.get(&format!("/v1/jobs/{killed_job}")).await.json().await.expect("json");
    assert_eq!(st["status"], "successful");
    let restarts = db.query(&format!("SELECT restarts FROM jobs WHERE id = '{killed_job}'")).await;
    assert_eq!(restarts[0][0].as_deref(), Some("1"));
    let evs = api.events_until(&killed_job, None, |k, _| k == "done").await;
    assert!(
        evs.iter().any(|(_, k, v)| k == "status"
            && v["message"].as_str().is_some_and(|m| m.starts_with("running, resumed from step"))),
        "{evs:?}"
    );
    // No job ran to completion twice: one `done` each, one end each; no lease left.
    let dones: BTreeMap<String, String> = db
        .query("SELECT job, COUNT(*) FROM events WHERE kind = 'done' GROUP BY job")
        .await
        .into_iter()
        .map(|r| (r[0].clone().expect("job"), r[1].clone().expect("count")))
        .collect();
    for id in &all {
        assert_eq!(dones.get(id).map(String::as_str), Some("1"), "{id}: {dones:?}");
    }
    let leased = db
        .query("SELECT COUNT(*) FROM jobs WHERE lease_owner IS NOT NULL OR lease_until IS NOT NULL")
        .await;
    assert_eq!(leased[0][0].as_deref(), Some("0"), "no lease left");
    // The sweep's report is assembled by the API process once its last point ended.
    let sweep_status: Value =
        api.get(&format!("/v1/sweeps/{sweep_id}")).await.json().await.expect("sweep status");
    assert_eq!(sweep_status["status"], "successful", "{sweep_status}");
    let csv = api.get(&format!("/v1/sweeps/{sweep_id}/artifacts/sweep.csv")).await;
    assert_eq!(csv.status(), 200);
    assert_eq!(csv.text().await.expect("csv").lines().count(), 7, "a header and six points");
    // Every job's files are in the store, and nothing of their runs: no checkpoint, no part.
    let stored = s3.keys("lab/jobs/").await;
    for id in &all {
        for name in ["run.mcap", "summary.json"] {
            assert!(stored.contains(&format!("lab/jobs/{id}/{name}")), "{id}/{name}: {stored:?}");
        }
    }
    assert!(!stored.iter().any(|k| k.contains("/attempts/")), "{stored:?}");
    // Served from the store as a file on disk is: ranges, validators, HEAD.
    let url = format!("{base}/v1/jobs/{killed_job}/artifacts/run.mcap");
    let whole = api.http.get(&url).send().await.expect("get");
    let etag = whole.headers()["etag"].to_str().expect("etag").to_string();
    let len = whole.bytes().await.expect("bytes").len();
    let head = api.http.head(&url).send().await.expect("head");
    assert_eq!(head.status(), 200);
    assert_eq!(head.headers()["content-length"].to_str().expect("len"), len.to_string());
    assert_eq!(head.headers()["accept-ranges"], "bytes");
    let ranged = api.http.get(&url).header("range", "bytes=0-7").send().await.expect("range");
    assert_eq!(ranged.status(), 206);
    assert_eq!(ranged.headers()["content-range"].to_str().expect("cr"), format!("bytes 0-7/{len}"));
    assert_eq!(&ranged.bytes().await.expect("bytes")[..], b"\x89MCAP0\r\n", "the MCAP magic");
    let tail = api.http.get(&url).header("range", "bytes=-8").send().await.expect("tail");
    assert_eq!(&tail.bytes().await.expect("bytes")[..], b"\x89MCAP0\r\n", "the closing magic");
    let fresh = api.http.get(&url).header("range", "bytes=0-7").header("if-range", &etag);
    assert_eq!(fresh.send().await.expect("if-range").status(), 206);
    let stale = api.http.get(&url).header("range", "bytes=0-7").header("if-range", "\"stale\"");
    assert_eq!(stale.send().await.expect("if-range").status(), 200);
    let past = api.http.get(&url).header("range", format!("bytes={len}-")).send().await;
    let past = past.expect("past the end");
    assert_eq!(past.status(), 416);
    assert_eq!(past.headers()["content-range"].to_str().expect("cr"), format!("bytes */{len}"));
    let same = api.http.get(&url).header("if-none-match", &etag).send().await.expect("304");
    assert_eq!(same.status(), 304);
    // Deleting an ended job deletes its files in the store.
    let gone =
        api.http.delete(format!("{base}/v1/jobs/{killed_job}")).send().await.expect("delete");
    assert!(gone.status().is_success(), "{}", gone.status());
    assert!(s3.keys(&format!("lab/jobs/{killed_job}/")).await.is_empty());
    drop(workers);
    std::fs::remove_dir_all(&dir).expect("clean");
}
