//! `slurry submit`: posts a scenario to a running service, follows the job's event stream
//! with a progress display, and downloads its recording.

use std::io::Write;
use std::path::{Path, PathBuf};

use futures_util::StreamExt;
use serde_json::Value;
use thiserror::Error;

use crate::service::db::JobStatus;

/// Why a submission failed.
#[derive(Debug, Error)]
pub enum ClientError {
    /// The HTTP exchange failed.
    #[error("{0}")]
    Http(#[from] reqwest::Error),
    /// The service answered with a problem.
    #[error("{status}: {title}: {detail}")]
    Problem {
        /// HTTP status.
        status: u16,
        /// Problem title.
        title: String,
        /// Problem detail, with the validation issues if any.
        detail: String,
    },
    /// Writing the download failed.
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// The event stream ended before the job did.
    #[error("the event stream ended before the job did")]
    StreamEnded,
    /// The service named a job status this client does not know.
    #[error("the service reported an unknown job status {0:?}")]
    UnknownStatus(String),
}

/// What [`submit`] should do.
#[derive(Clone, Debug)]
pub struct SubmitOptions {
    /// Base URL of the service (default `http://127.0.0.1:8080`).
    pub server: String,
    /// Follow the job to its end and download the recording.
    pub wait: bool,
    /// Where to save the recording (default `JOBID.mcap`).
    pub out: Option<PathBuf>,
    /// No progress display.
    pub quiet: bool,
    /// Bearer token (`--token` or `SLURRY_TOKEN`), if the service requires one.
    pub token: Option<String>,
}

/// A client that sends `token` as `Authorization: Bearer` on every request.
pub fn http_client(token: Option<&str>) -> Result<reqwest::Client, ClientError> {
    let mut headers = reqwest::header::HeaderMap::new();
    if let Some(t) = token {
        let mut v =
            reqwest::header::HeaderValue::from_str(&format!("Bearer {t}")).map_err(|_| {
                ClientError::Problem {
                    status: 0,
                    title: "bad token".into(),
                    detail: "the token holds characters a header cannot".into(),
                }
            })?;
        v.set_sensitive(true);
        headers.insert(reqwest::header::AUTHORIZATION, v);
    }
    Ok(reqwest::Client::builder().default_headers(headers).build()?)
}

/// The outcome of a submission.
#[derive(Clone, Debug)]
pub struct Submitted {
    /// The job id.
    pub job_id: String,
    /// Final status (`accepted` when not waiting).
    pub status: JobStatus,
    /// Where the recording was saved, when waited for and present.
    pub saved: Option<PathBuf>,
}

async fn problem(r: reqwest::Response) -> ClientError {
    let status = r.status().as_u16();
    let body: Value = r.json().await.unwrap_or(Value::Null);
    let mut detail = body["detail"].as_str().unwrap_or("").to_string();
    if let Some(errs) = body["errors"].as_array() {
        for e in errs {
            detail.push_str(&format!(
                "\n  {}: {}",
                e["pointer"].as_str().unwrap_or(""),
                e["detail"].as_str().unwrap_or("")
            ));
        }
    }
    ClientError::Problem {
        status,
        title: body["title"].as_str().unwrap_or("error").to_string(),
        detail,
    }
}

/// Posts `scenario` (JSON text) and, with `wait`, follows and downloads the job.
pub async fn submit(scenario: String, o: &SubmitOptions) -> Result<Submitted, ClientError> {
    let base = o.server.trim_end_matches('/').to_string();
    let http = http_client(o.token.as_deref())?;
    let r = http
        .post(format!("{base}/v1/jobs"))
        .header("content-type", "application/json")
        .body(scenario)
        .send()
        .await?;
    if !r.status().is_success() {
        return Err(problem(r).await);
    }
    let info: Value = r.json().await?;
    let id = info["jobID"].as_str().unwrap_or_default().to_string();
    if !o.quiet {
        eprintln!(
            "job {id}: {} ({} steps on {} cells; {})",
            info["status"].as_str().unwrap_or(""),
            info["estimate"]["steps"],
            info["estimate"]["cells"],
            estimate_line(&info["estimate"])
        );
    }
    if !o.wait {
        return Ok(Submitted { job_id: id, status: JobStatus::Accepted, saved: None });
    }
    let status = follow(&http, &base, &id, o.quiet).await?;
    let out = o.out.clone().unwrap_or_else(|| PathBuf::from(format!("{id}.mcap")));
    let saved = download(&http, &format!("{base}/v1/jobs/{id}/artifacts/run.mcap"), &out).await?;
    // The viewer layout beside it, where the service made one (a job of an older service has
    // none: then nothing is written).
    let layout = crate::output::recorder::layout_path(&out);
    let _ = download(&http, &format!("{base}/v1/jobs/{id}/artifacts/layout.json"), &layout).await;
    Ok(Submitted { job_id: id, status, saved })
}

/// Follows the job's events to `done`; returns the final status.
async fn follow(
    http: &reqwest::Client,
    base: &str,
    id: &str,
    quiet: bool,
) -> Result<JobStatus, ClientError> {
    let r = http.get(format!("{base}/v1/jobs/{id}/events")).send().await?;
    if !r.status().is_success() {
        return Err(problem(r).await);
    }
    let mut stream = r.bytes_stream();
    let mut buf = String::new();
    let (mut kind, mut data) = (String::new(), String::new());
    while let Some(chunk) = stream.next().await {
        buf.push_str(&String::from_utf8_lossy(&chunk?));
        while let Some(nl) = buf.find('\n') {
            let line = buf[..nl].trim_end_matches('\r').to_string();
            buf.drain(..=nl);
            if let Some(v) = line.strip_prefix("event:") {
                kind = v.trim().to_string();
            } else if let Some(v) = line.strip_prefix("data:") {
                data.push_str(v.trim_start());
            } else if line.is_empty() && !kind.is_empty() {
                let v: Value = serde_json::from_str(&data).unwrap_or(Value::Null);
                match kind.as_str() {
                    "progress" if !quiet => {
                        // No ETA until the service can estimate one (`eta_s` null).
                        let eta = v["eta_s"]
                            .as_f64()
                            .map(|s| format!("  ETA {s:.0} s"))
                            .unwrap_or_default();
                        eprint!(
                            "\r{:>3} %  step {}/{}  t = {:.4e} s  {:.0} MLUPS{eta}\x1b[K",
                            v["progress"],
                            v["step"],
                            v["steps"],
                            v["sim_time_s"].as_f64().unwrap_or(0.0),
                            v["mlups"].as_f64().unwrap_or(0.0),
                        );
                        let _ = std::io::stderr().flush();
                    }
                    "warning" if !quiet => {
                        eprintln!("\rwarning: {}\x1b[K", v["message"].as_str().unwrap_or(""));
                    }
                    "done" => {
                        if !quiet {
                            eprintln!(
                                "\r{}: {}\x1b[K",
                                v["status"].as_str().unwrap_or(""),
                                v["message"].as_str().unwrap_or("")
                            );
                        }
                        let name = v["status"].as_str().unwrap_or("");
                        return JobStatus::parse(name)
                            .ok_or_else(|| ClientError::UnknownStatus(name.to_string()));
                    }
                    _ => {}
                }
                kind.clear();
                data.clear();
            }
        }
    }
    Err(ClientError::StreamEnded)
}

async fn download(
    http: &reqwest::Client,
    url: &str,
    out: &Path,
) -> Result<Option<PathBuf>, ClientError> {
    let r = http.get(url).send().await?;
    if !r.status().is_success() {
        return Err(problem(r).await);
    }
    // Written aside and renamed when complete: a broken download leaves no truncated file.
    let mut partial = out.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e| ClientError::Io(p, e)
    };
    let mut f = std::fs::File::create(&partial).map_err(io(&partial))?;
    let mut stream = r.bytes_stream();
    while let Some(chunk) = stream.next().await {
        f.write_all(&chunk?).map_err(io(&partial))?;
    }
    f.sync_all().map_err(io(&partial))?;
    drop(f);
    std::fs::rename(&partial, out).map_err(io(out))?;
    Ok(Some(out.to_path_buf()))
}

/// Whether the service at `server` answers `GET /healthz` with 200 within 5 s, and, given a
/// `token`, accepts it (`GET /v1/scenarios`).
pub async fn healthy(server: &str, token: Option<&str>) -> bool {
    let base = server.trim_end_matches('/');
    let Ok(c) = http_client(token) else { return false };
    let within = std::time::Duration::from_secs(5);
    let ok =
        |r: Result<reqwest::Response, reqwest::Error>| r.is_ok_and(|r| r.status().is_success());
    if !ok(c.get(format!("{base}/healthz")).timeout(within).send().await) {
        return false;
    }
    token.is_none() || ok(c.get(format!("{base}/v1/scenarios")).timeout(within).send().await)
}

/// Runs `f` on a small runtime of its own (for the command line, which has none).
pub fn block_on<F: std::future::Future>(f: F) -> Result<F::Output, std::io::Error> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    Ok(rt.block_on(f))
}

/// Sets `flag` when the process gets SIGINT (Ctrl-C), so a command-line run can stop cleanly
/// and finish its recording.
pub fn stop_on_interrupt(flag: std::sync::Arc<std::sync::atomic::AtomicBool>) {
    let spawned = std::thread::Builder::new().name("slurry-signal".into()).spawn(move || {
        let Ok(rt) = tokio::runtime::Builder::new_current_thread().enable_all().build() else {
            return;
        };
        rt.block_on(async {
            if tokio::signal::ctrl_c().await.is_ok() {
                flag.store(true, std::sync::atomic::Ordering::SeqCst);
                eprintln!("\ninterrupted: finishing the recording (Ctrl-C again to abort)");
                if tokio::signal::ctrl_c().await.is_ok() {
                    std::process::exit(130);
                }
            }
        });
    });
    if let Err(e) = spawned {
        tracing::warn!(error = %e, "no interrupt handler");
    }
}

/// The cost estimate in words: the expected time, its range and what the speed rests on.
pub fn estimate_line(e: &Value) -> String {
    let t = e["expected_wall_time_s"].as_f64().unwrap_or(0.0);
    let range = e["expected_wall_time_range_s"]
        .as_array()
        .and_then(|r| Some((r.first()?.as_f64()?, r.get(1)?.as_f64()?)));
    let basis = match (e["basis"].as_str(), e["measured_jobs"].as_u64()) {
        (Some("measured"), Some(n)) => format!("speed measured on {n} recent job(s) of the kind"),
        _ => "an assumed speed: no job of the kind has run here yet".to_string(),
    };
    match range {
        Some((lo, hi)) => format!("about {} ({} to {}), {basis}", secs(t), secs(lo), secs(hi)),
        None => format!("about {}", secs(t)),
    }
}

/// Seconds in a sensible unit: `0.4 s`, `37 s`, `12 min`, `3.1 h`.
fn secs(t: f64) -> String {
    if t < 10.0 {
        format!("{t:.1} s")
    } else if t < 600.0 {
        format!("{t:.0} s")
    } else if t < 36_000.0 {
        format!("{:.0} min", t / 60.0)
    } else {
        format!("{:.1} h", t / 3600.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn an_estimate_reads_with_its_range_and_basis() {
        let measured = json!({"expected_wall_time_s": 37.2, "expected_wall_time_range_s": [30.0, 720.0],
            "basis": "measured", "measured_jobs": 3});
        assert_eq!(
            estimate_line(&measured),
            "about 37 s (30 s to 12 min), speed measured on 3 recent job(s) of the kind"
        );
        let assumed = json!({"expected_wall_time_s": 0.44, "expected_wall_time_range_s": [0.22, 0.88],
            "basis": "assumed"});
        assert!(estimate_line(&assumed).starts_with("about 0.4 s (0.2 s to 0.9 s), an assumed"));
        // A job of an older service has neither range nor basis.
        assert_eq!(estimate_line(&json!({"expected_wall_time_s": 40000.0})), "about 11.1 h");
    }
}
