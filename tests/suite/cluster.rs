//! A service spread over processes, on one machine: PostgreSQL as the job store, one API
//! process without workers (`serve --workers 0`) and three worker processes (`slurry worker
//! --threads 1`), sharing one directory of job files. A sweep of six points and four single
//! jobs go in; one worker is killed (SIGKILL) while it runs a job; every job must end
//! `successful` with a readable recording, none may have run to completion twice, and no
//! lease may be left behind.
//!
//! PostgreSQL is the server `SLURRY_TEST_POSTGRES` names (default
//! `postgres://postgres@127.0.0.1:5432/postgres`; `.ci/run` starts it); the test makes a
//! database of its own there and drops it.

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

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_api_process_and_three_workers_on_postgresql_lose_no_job_when_a_worker_is_killed() {
    let db = Database::new("cluster");
    let dir = data_dir("cluster");
    let files = dir.join("jobs");
    let bin = env!("CARGO_BIN_EXE_slurry");
    let common = |cmd: &mut std::process::Command| {
        cmd.arg("--database").arg(&db.url).arg("--artifacts").arg(&files);
        cmd.arg("--data-dir").arg(&dir).args(["--lease-s", "2"]);
        cmd.stderr(std::process::Stdio::null());
    };
    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let mut api_cmd = std::process::Command::new(bin);
    api_cmd.args(["serve", "--addr", &format!("127.0.0.1:{port}"), "--workers", "0", "--no-auth"]);
    common(&mut api_cmd);
    let _api_process = Killed(api_cmd.spawn().expect("serve"));
    let mut workers: Vec<Option<Killed>> = (0..3)
        .map(|_| {
            let mut w = std::process::Command::new(bin);
            w.args(["worker", "--workers", "1", "--threads", "1"]);
            common(&mut w);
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

    // Kill the worker that holds a single job once that job has written a checkpoint.
    let mut killed_job = None;
    for _ in 0..3000 {
        let rows =
            db.query("SELECT id, lease_owner FROM jobs WHERE status = 'running' ORDER BY id").await;
        let caught = rows.iter().find_map(|r| {
            let id = r[0].clone()?;
            let owner = r[1].clone()?;
            let ck = files.join(&id).join("run.checkpoint");
            (singles.contains(&id) && ck.exists()).then_some((id, owner))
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
    drop(workers);
    std::fs::remove_dir_all(&dir).expect("clean");
}
