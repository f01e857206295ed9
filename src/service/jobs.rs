//! The job queue and its workers. Jobs wait in a FIFO queue (mirrored in the database);
//! `workers` OS threads take them one at a time and run the solver inside one shared rayon
//! pool sized to the machine, so the kernels of concurrent jobs share the cores instead of
//! oversubscribing them. No solver work runs on a tokio thread: workers report through the
//! database and a broadcast channel per job.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Instant, SystemTime};

use serde_json::{Value, json};
use tokio::sync::broadcast;

use crate::coupling::{Control, Frame, Observer, RunStatus};
use crate::lbm::Precision;
use crate::output::recorder::rfc3339;
use crate::output::{LogEntry, RecorderInfo};
use crate::run::{Pipeline, Progress, RunError, Watch};
use crate::scenario::{self, Validated, ValidationLimits};
use crate::service::db::{DbError, IdempotencyRow, JobRow, JobStatus, JobStore};

/// One event of a job's stream (`GET /v1/jobs/{id}/events`).
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Sequence number within the job, from 1 (the SSE `id`).
    pub id: u64,
    /// `status`, `progress`, `warning` or `done`.
    pub kind: &'static str,
    /// The event's JSON payload.
    pub data: Value,
}

/// Events kept per job for `Last-Event-ID` resumption.
const HISTORY: usize = 2000;

/// A job's checkpoint file, in its directory.
const CHECKPOINT: &str = "run.checkpoint";

/// Times a job may be interrupted by the service stopping before it is failed (3).
pub const MAX_RESTARTS: u32 = 3;

struct Live {
    cancel: Arc<AtomicBool>,
    tx: broadcast::Sender<Event>,
    history: VecDeque<Event>,
    next_id: u64,
    progress: u8,
    /// The running job's latest speed [MLUPS] (0 when not running).
    mlups: f64,
    done: bool,
}

impl Live {
    fn new(first_id: u64) -> Self {
        Live {
            cancel: Arc::new(AtomicBool::new(false)),
            tx: broadcast::channel(256).0,
            history: VecDeque::new(),
            next_id: first_id,
            progress: 0,
            mlups: 0.0,
            done: false,
        }
    }
}

/// Why a submission was refused.
#[derive(Debug, thiserror::Error)]
pub enum SubmitError {
    /// The queue holds `limit` jobs already.
    #[error("the queue is full ({limit} jobs waiting)")]
    QueueFull {
        /// The configured limit.
        limit: usize,
    },
    /// The service is shutting down.
    #[error("the service is shutting down")]
    ShuttingDown,
    /// The principal has `limit` jobs queued or running already.
    #[error("{active} of your jobs are queued or running, the most you may have ({limit})")]
    JobQuota {
        /// Active jobs.
        active: u64,
        /// The quota.
        limit: u64,
    },
    /// The principal's queued and running jobs, with these, would ask for more cell updates
    /// than its quota.
    #[error(
        "your queued and running jobs ask for {active:.3e} cell updates and these {asked:.3e}; the quota is {limit:.3e}"
    )]
    CostQuota {
        /// Cell updates of the active jobs.
        active: f64,
        /// Cell updates of the new ones.
        asked: f64,
        /// The quota.
        limit: f64,
    },
    /// A concurrent request with the same `Idempotency-Key` made its jobs first.
    #[error("a concurrent request with the same Idempotency-Key is being processed")]
    KeyInUse,
    /// The database failed.
    #[error(transparent)]
    Db(DbError),
}

impl From<DbError> for SubmitError {
    fn from(e: DbError) -> Self {
        if e.is_conflict() { SubmitError::KeyInUse } else { SubmitError::Db(e) }
    }
}

/// Per-principal limits on what may wait and run (`None` in [`Origin`] for admins and an
/// open service).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quota {
    /// Jobs a principal may have queued or running at once (default 16).
    pub max_active_jobs: u64,
    /// Cell updates (cells × steps) a principal's queued and running jobs may ask for
    /// together (default 1e13, about 15 h at 180 MLUPS).
    pub max_active_cell_updates: f64,
}

impl Default for Quota {
    fn default() -> Self {
        Quota { max_active_jobs: 16, max_active_cell_updates: 1e13 }
    }
}

/// Who submits: the owner of the new jobs, the quota that applies, and the request's
/// idempotency key (stored with the jobs, in their transaction).
#[derive(Clone, Debug, Default)]
pub struct Origin {
    /// The principal the jobs belong to.
    pub owner: String,
    /// Its quota, if one applies.
    pub quota: Option<Quota>,
    /// The request's key, its fingerprint and kind (`job`, `sweep`); its target is filled in
    /// with what the request makes.
    pub idempotency: Option<IdempotencyRow>,
}

/// What a cancellation did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cancelled {
    /// The job was queued and is now dismissed.
    Dismissed,
    /// The job is running; it stops at its next reported step.
    Requested,
    /// The job had ended; it and its files are removed.
    Removed,
}

/// Speed assumed for a job's wall-time estimate [MLUPS], by what the scene holds and its
/// storage float: what the 2-core development machine reaches running one job at a time
/// (`slurry bench --scenario`, `slurry run --summary`): a pure fluid about 165–210 in f64
/// (forced or not), f32 about 1.5 × that; a fixed IMB bed 80–95, f32 about 1.2 ×; moving disks
/// 90–120, with f32 1.4 × faster for IMB and 1.15 × for IBM, whose marker iteration does not
/// shrink.
pub fn estimate_mlups(v: &Validated) -> f64 {
    let f32_storage = v.precision == Precision::F32;
    let pick = |f64_rate: f64, f32_rate: f64| if f32_storage { f32_rate } else { f64_rate };
    match &v.particles {
        None => pick(180.0, 270.0),
        Some(p) if p.coupling.ibm().is_some() => pick(100.0, 115.0),
        Some(_) if !v.has_moving_particles() => pick(85.0, 105.0),
        Some(_) => pick(100.0, 140.0),
    }
}

/// The queue, the workers' shared state and the per-job event streams.
pub struct Jobs {
    db: JobStore,
    dir: PathBuf,
    limits: ValidationLimits,
    queue_limit: usize,
    queue: Mutex<VecDeque<String>>,
    wake: Condvar,
    live: Mutex<HashMap<String, Live>>,
    stopping: AtomicBool,
    stop_tx: tokio::sync::watch::Sender<bool>,
    first_event_id: u64,
    pool: rayon::ThreadPool,
}

/// The first event id of this process: its start time in ms, shifted left by 20 bits, so the
/// ids of a later process are all larger and a `Last-Event-ID` from before a restart replays
/// everything the new process has.
fn first_event_id() -> u64 {
    let ms = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_millis());
    ((ms as u64) << 20) + 1
}

/// Now as RFC 3339.
pub fn now() -> String {
    rfc3339(SystemTime::now())
}

impl Jobs {
    /// Opens the data dir (database and job files) and re-queues the jobs that were waiting.
    /// Jobs that were running when the process died are queued first to resume from their
    /// last checkpoint (or from the start, without one); a job interrupted [`MAX_RESTARTS`]
    /// times is failed, `interrupted`, and its partial recording repaired to `run.mcap`.
    pub fn open(
        dir: &Path,
        limits: ValidationLimits,
        queue_limit: usize,
        threads: usize,
    ) -> Result<Arc<Self>, crate::service::ServiceError> {
        std::fs::create_dir_all(dir.join("jobs"))
            .map_err(|e| crate::service::ServiceError::Io(dir.to_path_buf(), e))?;
        let db = JobStore::open(&dir.join("jobs.sqlite"))?;
        let (again, failed) = db.restart_running(&now(), MAX_RESTARTS)?;
        for id in &again {
            tracing::warn!(job = %id, "job was running when the service stopped: queued to resume from its last checkpoint");
        }
        for id in &failed {
            tracing::warn!(job = %id, "job was interrupted {MAX_RESTARTS} times: failed");
            // What it recorded stays downloadable: the partial file, repaired.
            let d = dir.join("jobs").join(id);
            let partial = d.join("run.mcap.partial");
            if partial.exists() {
                match crate::output::recover(&partial, &d.join("run.mcap")) {
                    Ok(_) => {
                        let _ = std::fs::remove_file(&partial);
                    }
                    Err(e) => tracing::error!(job = %id, error = %e, "repairing the recording"),
                }
            }
            let _ = std::fs::remove_file(d.join(CHECKPOINT));
        }
        // The interrupted jobs first, in the order they were submitted.
        let rest: Vec<String> = db.queued()?.into_iter().filter(|id| !again.contains(id)).collect();
        let mut queued = again;
        queued.extend(rest);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|i| format!("slurry-solver-{i}"))
            .build()
            .map_err(|e| crate::service::ServiceError::Pool(e.to_string()))?;
        let jobs = Arc::new(Jobs {
            db,
            dir: dir.to_path_buf(),
            limits,
            queue_limit,
            queue: Mutex::new(queued.clone().into()),
            wake: Condvar::new(),
            live: Mutex::new(HashMap::new()),
            stopping: AtomicBool::new(false),
            stop_tx: tokio::sync::watch::channel(false).0,
            first_event_id: first_event_id(),
            pool,
        });
        // Re-queued jobs get their event stream back.
        for id in &queued {
            jobs.emit(
                id,
                "status",
                json!({"status": "accepted", "message": "queued (again, after a restart)"}),
            );
        }
        Ok(jobs)
    }

    /// The database.
    pub fn db(&self) -> &JobStore {
        &self.db
    }

    /// The validation limits every submission is held to.
    pub fn limits(&self) -> &ValidationLimits {
        &self.limits
    }

    /// The directory of job `id`'s files.
    pub fn job_dir(&self, id: &str) -> PathBuf {
        self.dir.join("jobs").join(id)
    }

    fn lock_queue(&self) -> std::sync::MutexGuard<'_, VecDeque<String>> {
        self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn lock_live(&self) -> std::sync::MutexGuard<'_, HashMap<String, Live>> {
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Queues a validated scenario for `origin`; returns the stored row.
    pub fn submit(
        &self,
        v: &Validated,
        derived: Value,
        origin: &Origin,
    ) -> Result<JobRow, SubmitError> {
        let mut rows = self.submit_batch(&[(v, derived)], origin, |_| None)?;
        rows.pop().ok_or(SubmitError::QueueFull { limit: self.queue_limit })
    }

    /// Queues several scenarios at once, all or none: if the queue has no room for every one,
    /// none is queued.
    pub fn submit_all(&self, batch: &[(&Validated, Value)]) -> Result<Vec<JobRow>, SubmitError> {
        self.submit_batch(batch, &Origin::default(), |_| None)
    }

    /// Most jobs that may wait.
    pub fn queue_limit(&self) -> usize {
        self.queue_limit
    }

    /// As [`Jobs::submit_all`], storing the sweep row `sweep` makes from the new jobs in the
    /// same transaction as the jobs, before any of them is queued: a crash or a failed write
    /// leaves neither.
    /// Quotas are checked under the queue's lock, so concurrent submissions of one principal
    /// cannot pass them together.
    pub fn submit_batch(
        &self,
        batch: &[(&Validated, Value)],
        origin: &Origin,
        sweep: impl FnOnce(&[JobRow]) -> Option<crate::service::db::SweepRow>,
    ) -> Result<Vec<JobRow>, SubmitError> {
        if self.stopping.load(Ordering::SeqCst) {
            return Err(SubmitError::ShuttingDown);
        }
        let mut q = self.lock_queue();
        if q.len() + batch.len() > self.queue_limit {
            return Err(SubmitError::QueueFull { limit: self.queue_limit });
        }
        let mut rows = Vec::with_capacity(batch.len());
        for (v, derived) in batch {
            rows.push(self.new_row(v, derived, &origin.owner));
        }
        if let Some(quota) = origin.quota {
            let (active, cost) = self.db.active_of(&origin.owner)?;
            if active + rows.len() as u64 > quota.max_active_jobs {
                return Err(SubmitError::JobQuota { active, limit: quota.max_active_jobs });
            }
            let asked: f64 = rows.iter().map(|r| r.cost).sum();
            if cost + asked > quota.max_active_cell_updates {
                return Err(SubmitError::CostQuota {
                    active: cost,
                    asked,
                    limit: quota.max_active_cell_updates,
                });
            }
        }
        let sweep_row = sweep(&rows);
        let key = origin.idempotency.clone().map(|mut k| {
            k.target = match &sweep_row {
                Some(s) => s.id.clone(),
                None => rows.first().map(|r| r.id.clone()).unwrap_or_default(),
            };
            k
        });
        self.db.insert_all(&rows, sweep_row.as_ref(), key.as_ref())?;
        for row in &rows {
            q.push_back(row.id.clone());
        }
        drop(q);
        for row in &rows {
            self.emit(&row.id, "status", json!({"status": "accepted", "message": "queued"}));
            self.wake.notify_one();
        }
        Ok(rows)
    }

    fn new_row(&self, v: &Validated, derived: &Value, owner: &str) -> JobRow {
        let t = now();
        JobRow {
            id: uuid::Uuid::now_v7().to_string(),
            status: JobStatus::Accepted,
            message: "queued".into(),
            progress: 0,
            created: t.clone(),
            started: None,
            finished: None,
            updated: t,
            name: v.file.name.clone(),
            scenario: v.accepted_json().to_string(),
            derived: derived.to_string(),
            summary: None,
            owner: owner.into(),
            cost: v.derived.cell_updates() as f64,
            expired: None,
        }
    }

    /// Publishes an event of job `id` to its subscribers and its history.
    fn emit(&self, id: &str, kind: &'static str, data: Value) {
        let mut live = self.lock_live();
        let first = self.first_event_id;
        let l = live.entry(id.to_string()).or_insert_with(|| Live::new(first));
        let e = Event { id: l.next_id, kind, data };
        l.next_id += 1;
        if kind == "done" {
            l.done = true;
            // An ended job keeps only its status changes and warnings for late readers.
            l.history.retain(|e| e.kind != "progress");
        }
        if l.history.len() == HISTORY {
            // Keep the first (status) events; drop the oldest progress.
            if let Some(k) = l.history.iter().position(|e| e.kind == "progress") {
                l.history.remove(k);
            } else {
                l.history.pop_front();
            }
        }
        l.history.push_back(e.clone());
        let _ = l.tx.send(e);
    }

    /// Publishes the recording's `/log` entries as `warning` events.
    fn emit_logged(&self, id: &str, entries: Vec<LogEntry>) {
        for w in entries {
            let level = format!("{:?}", w.level).to_lowercase();
            self.emit(
                id,
                "warning",
                json!({"level": level, "subsystem": w.subsystem, "message": w.message, "sim_time_s": w.time_ns as f64 * 1e-9}),
            );
        }
    }

    /// The events of job `id` after `after`, a receiver for the ones to come, and whether the
    /// stream has ended; `None` if the job has no live stream (it ended before a restart).
    pub fn subscribe(
        &self,
        id: &str,
        after: u64,
    ) -> Option<(Vec<Event>, broadcast::Receiver<Event>, bool)> {
        let live = self.lock_live();
        let l = live.get(id)?;
        let mut past: Vec<Event> = l.history.iter().filter(|e| e.id > after).cloned().collect();
        // An ended job's stream always ends with its `done`, whatever id the reader had.
        if l.done
            && !past.iter().any(|e| e.kind == "done")
            && let Some(d) = l.history.iter().rev().find(|e| e.kind == "done")
        {
            past.push(d.clone());
        }
        Some((past, l.tx.subscribe(), l.done))
    }

    /// The summed speed of the running jobs [cell updates per second].
    pub fn running_cell_updates_per_s(&self) -> f64 {
        self.lock_live().values().filter(|l| !l.done).map(|l| l.mlups * 1e6).sum()
    }

    /// Resolves when the service starts shutting down (event streams end then).
    pub fn stopping(&self) -> tokio::sync::watch::Receiver<bool> {
        self.stop_tx.subscribe()
    }

    /// The id events of a job get when its stream is rebuilt from the database.
    pub fn first_event_id(&self) -> u64 {
        self.first_event_id
    }

    /// The live progress of a running job, percent.
    pub fn progress(&self, id: &str) -> Option<u8> {
        self.lock_live().get(id).map(|l| l.progress)
    }

    /// Cancels job `id` (see [`Cancelled`]); `None` if there is no such job.
    pub fn cancel(&self, id: &str) -> Result<Option<Cancelled>, DbError> {
        let Some(row) = self.db.get(id)? else { return Ok(None) };
        match row.status {
            JobStatus::Accepted => {
                let mut q = self.lock_queue();
                if self.db.dismiss_queued(id, &now())? {
                    q.retain(|j| j != id);
                    drop(q);
                    self.emit(id, "status", json!({"status": "dismissed"}));
                    self.emit(
                        id,
                        "done",
                        json!({"status": "dismissed", "message": "dismissed before it started"}),
                    );
                    return Ok(Some(Cancelled::Dismissed));
                }
                drop(q);
                // It started meanwhile: cancel it running.
                self.cancel(id)
            }
            JobStatus::Running => {
                if let Some(l) = self.lock_live().get(id) {
                    l.cancel.store(true, Ordering::SeqCst);
                }
                Ok(Some(Cancelled::Requested))
            }
            _ => {
                self.db.delete(id)?;
                self.lock_live().remove(id);
                let dir = self.job_dir(id);
                if dir.exists()
                    && let Err(e) = std::fs::remove_dir_all(&dir)
                {
                    tracing::error!(job = %id, error = %e, "removing the job's files");
                }
                Ok(Some(Cancelled::Removed))
            }
        }
    }

    /// Starts `n` worker threads.
    pub fn start_workers(self: &Arc<Self>, n: usize) -> Vec<std::thread::JoinHandle<()>> {
        (0..n.max(1))
            .map(|k| {
                let jobs = Arc::clone(self);
                std::thread::Builder::new()
                    .name(format!("slurry-worker-{k}"))
                    .spawn(move || jobs.work())
                    .unwrap_or_else(|e| panic!("cannot start a worker thread: {e}"))
            })
            .collect()
    }

    /// Stops taking jobs; with `cancel`, running jobs stop at their next reported step (their
    /// files are finished cleanly and they end `dismissed`). Queued jobs stay queued.
    pub fn shutdown(&self, cancel: bool) {
        self.stopping.store(true, Ordering::SeqCst);
        let _ = self.stop_tx.send(true);
        if cancel {
            for l in self.lock_live().values() {
                l.cancel.store(true, Ordering::SeqCst);
            }
        }
        self.wake.notify_all();
    }

    fn work(&self) {
        loop {
            let id = {
                let mut q = self.lock_queue();
                loop {
                    if self.stopping.load(Ordering::SeqCst) {
                        return;
                    }
                    if let Some(id) = q.pop_front() {
                        break id;
                    }
                    q = self.wake.wait(q).unwrap_or_else(|p| p.into_inner());
                }
            };
            let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.run(&id)));
            let failure = match ran {
                Ok(Ok(())) => None,
                Ok(Err(e)) => Some(e.to_string()),
                Err(_) => Some("the solver panicked".to_string()),
            };
            if let Some(e) = failure {
                tracing::error!(job = %id, error = %e, "job failed in the service");
                let msg = "internal error (see the service log)";
                let progress = self.progress(&id).unwrap_or(0);
                if let Err(e) = self.db.finish(&id, JobStatus::Failed, msg, progress, None, &now())
                {
                    tracing::error!(job = %id, error = %e, "recording the failure");
                }
                self.emit(&id, "status", json!({"status": "failed", "message": msg}));
                self.emit(&id, "done", json!({"status": "failed", "message": msg}));
            }
        }
    }

    fn run(&self, id: &str) -> Result<(), crate::service::ServiceError> {
        // A job interrupted by a restart goes on from its last checkpoint, its measurements
        // with it; one without a checkpoint (or a damaged one) starts over.
        let ck_path = self.job_dir(id).join(CHECKPOINT);
        let resume = match ck_path.exists().then(|| crate::output::Checkpoint::read(&ck_path)) {
            Some(Ok(c)) => Some(c),
            Some(Err(e)) => {
                tracing::warn!(job = %id, error = %e, "the job's checkpoint cannot be read: it starts over");
                None
            }
            None => None,
        };
        let message = match &resume {
            Some(c) => format!("running, resumed from step {} after a restart", c.step),
            None => "running".to_string(),
        };
        if !self.db.start_with(id, &message, &now())? {
            return Ok(()); // dismissed while queued
        }
        let cancel = {
            let mut live = self.lock_live();
            let first = self.first_event_id;
            let l = live.entry(id.to_string()).or_insert_with(|| Live::new(first));
            Arc::clone(&l.cancel)
        };
        self.emit(id, "status", json!({"status": "running", "message": message}));
        let row = self.db.get(id)?.ok_or(crate::service::ServiceError::Lost(id.into()))?;
        let value: Value = serde_json::from_str(&row.scenario)
            .map_err(|e| crate::service::ServiceError::Stored(id.into(), e.to_string()))?;
        let v = scenario::from_value(value, &self.limits)
            .map_err(|e| crate::service::ServiceError::Stored(id.into(), e.to_string()))?;
        let dir = self.job_dir(id);
        std::fs::create_dir_all(&dir)
            .map_err(|e| crate::service::ServiceError::Io(dir.clone(), e))?;
        let info = RecorderInfo { extra: vec![("job_id".into(), id.into())] };
        // What a sweep's reference needs, measured for every job (a sweep's points are jobs):
        // cheap, and the Poiseuille profile only where that reference fits. The probe sees every
        // step of a scene with moving disks, as on the command line; the recorder keeps to its
        // own `output.every`.
        let poiseuille = crate::sweep::fits(crate::sweep::Reference::Poiseuille, &v).is_ok();
        let mut watch = JobWatch {
            jobs: self,
            id,
            probe: crate::sweep::Probe::new(v.derived.steps, poiseuille),
            cancel,
            last_event: None,
            last_db: Instant::now(),
        };
        let mut pipeline = Pipeline::new(&v)
            .record(dir.join("run.mcap"), info)
            .watch_moving_every_step()
            .checkpoint(ck_path.clone(), v.checkpoint.or_default_interval());
        if let Some(c) = resume {
            if let Ok(p) = serde_json::from_str(&c.extra) {
                watch.probe = p;
            }
            pipeline = pipeline.resume(ck_path.clone(), c);
        }
        let outcome = self.pool.install(|| pipeline.run(&mut watch)).map_err(|e| match e {
            RunError::Record(e) => crate::service::ServiceError::Output(e),
            RunError::Build(e) => crate::service::ServiceError::Stored(id.into(), e.to_string()),
            e => crate::service::ServiceError::Stored(id.into(), e.to_string()),
        })?;
        if let Some(recorded) = outcome.recording {
            recorded?;
        }
        let report = outcome.report;
        let stored =
            |e: serde_json::Error| crate::service::ServiceError::Stored(id.into(), e.to_string());
        let mut summary = serde_json::to_value(&outcome.summary).map_err(stored)?;
        summary["probe"] = serde_json::to_value(&watch.probe).map_err(stored)?;
        let summary = serde_json::to_string_pretty(&summary).map_err(stored)?;
        let path = dir.join("summary.json");
        std::fs::write(&path, &summary).map_err(|e| crate::service::ServiceError::Io(path, e))?;
        // Ended: nothing to resume.
        let _ = std::fs::remove_file(&ck_path);
        let (status, message) = match &report.status {
            RunStatus::Completed => (JobStatus::Successful, "completed".to_string()),
            RunStatus::Stopped => {
                (JobStatus::Dismissed, "cancelled; the recording ends at the last step".to_string())
            }
            other => (JobStatus::Failed, other.reason().unwrap_or_default()),
        };
        let progress = (100 * report.steps / v.derived.steps.max(1)) as u8;
        self.db.finish(id, status, &message, progress, Some(&summary), &now())?;
        if let Some(l) = self.lock_live().get_mut(id) {
            l.progress = progress;
        }
        self.emit(id, "status", json!({"status": status.name(), "message": message}));
        self.emit(
            id,
            "done",
            json!({"status": status.name(), "message": message, "steps": report.steps}),
        );
        Ok(())
    }
}

/// Watches a running job: publishes progress (at most 4 events a second, the database at most
/// once a second) and the recording's warnings, measures what a sweep's reference needs, and
/// stops the job when cancelled.
struct JobWatch<'a> {
    jobs: &'a Jobs,
    id: &'a str,
    probe: crate::sweep::Probe,
    cancel: Arc<AtomicBool>,
    last_event: Option<Instant>,
    last_db: Instant,
}

impl Watch for JobWatch<'_> {
    fn frame(&mut self, f: &Frame<'_>, p: &Progress) -> Control {
        let Ok(_) = self.probe.observe(f);
        let now = Instant::now();
        let due = self.last_event.is_none_or(|t| now.duration_since(t).as_secs_f64() >= 0.25);
        if due || f.step == p.total {
            self.last_event = Some(now);
            let pct = p.percent();
            if let Some(l) = self.jobs.lock_live().get_mut(self.id) {
                l.progress = pct;
                l.mlups = p.mlups;
            }
            self.jobs.emit(
                self.id,
                "progress",
                json!({
                    "progress": pct, "step": f.step, "steps": p.total,
                    "sim_time_s": f.sim_time, "mlups": p.mlups, "eta_s": p.eta_s,
                }),
            );
            if now.duration_since(self.last_db).as_secs_f64() >= 1.0 {
                self.last_db = now;
                if let Err(e) = self.jobs.db.progress(self.id, pct, &crate::service::jobs::now()) {
                    tracing::warn!(job = %self.id, error = %e, "recording progress");
                }
            }
        }
        if self.cancel.load(Ordering::SeqCst) { Control::Stop } else { Control::Continue }
    }

    fn logged(&mut self, entries: Vec<LogEntry>) {
        self.jobs.emit_logged(self.id, entries);
    }

    /// The probe's measurements so far, so a resumed job's sweep figures cover the whole run.
    fn checkpoint_extra(&mut self) -> String {
        serde_json::to_string(&self.probe).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(name: &str, sets: &[&str]) -> Validated {
        let mut v = scenario::parse_value(scenario::bundled(name).expect("bundled")).expect("json");
        for s in sets {
            scenario::apply_override(&mut v, s).expect("override");
        }
        scenario::from_value(v, &ValidationLimits::default()).expect("valid")
    }

    #[test]
    fn the_estimate_follows_what_the_scene_holds_and_its_storage() {
        let fluid = estimate_mlups(&scene("packed-bed", &["particles=[]"]));
        let bed = estimate_mlups(&scene("packed-bed", &[]));
        let bed32 = estimate_mlups(&scene("packed-bed", &["fluid.precision=\"f32\""]));
        let disk = estimate_mlups(&scene("settling-disk", &["coupling.method=\"imb\""]));
        let disk32 = estimate_mlups(&scene(
            "settling-disk",
            &["coupling.method=\"imb\"", "fluid.precision=\"f32\""],
        ));
        let ibm = estimate_mlups(&scene("settling-disk", &["coupling.method=\"ibm\""]));
        // A pure fluid runs the bare kernel; the bed pays its partially saturated cells.
        assert_eq!((fluid, bed, bed32), (180.0, 85.0, 105.0));
        assert_eq!((disk, disk32, ibm), (100.0, 140.0, 100.0));
    }
}
