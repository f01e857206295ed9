//! The job queue and its workers. The queue is the job store itself ([`JobStore`]): a
//! submission is a row, and any process's workers claim queued rows under a lease that a
//! heartbeat thread renews every [`HEARTBEAT`]; a job whose process died is queued again
//! when its lease lapses and resumes from its checkpoint. So one process (`slurry serve`),
//! API processes without workers (`--workers 0`) and worker processes (`slurry worker`) on
//! many machines all run the same code against one database.
//!
//! `workers` OS threads per process take jobs one at a time and run the solver inside one
//! shared rayon pool sized to the machine, so the kernels of concurrent jobs share the cores
//! instead of oversubscribing them. No solver work runs on a tokio thread. Workers report
//! through the store: status, progress (at most 4 events a second) and warnings are stored
//! events that any API process streams.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant, SystemTime};

use serde_json::{Value, json};

use crate::coupling::{Control, Frame, Observer, RunStatus};
use crate::lbm::Precision;
use crate::output::recorder::rfc3339;
use crate::output::{LogEntry, RecorderInfo};
use crate::run::{Pipeline, Progress, RunError, Watch};
use crate::scenario::{self, Validated, ValidationLimits};
use crate::service::db::{
    self, DbError, Ending, IdempotencyRow, JobRow, JobStatus, JobStore, Reclaimed,
};
use crate::service::dto::{derived_of, measured_estimate};
use crate::service::objects::{Objects, ObjectsError};

/// A job's checkpoint file, in its directory.
const CHECKPOINT: &str = "run.checkpoint";

/// Times a job may be interrupted (its process stopped or lost its lease) before it is
/// failed (3).
pub const MAX_RESTARTS: u32 = 3;

/// How often a process renews its leases and looks for cancellations and lapsed leases
/// (1 s): a `DELETE` reaches the worker running the job, on any machine, within about this.
pub const HEARTBEAT: Duration = Duration::from_secs(1);

/// How long an idle worker waits before it looks for queued jobs again when no submission
/// of its own process woke it (0.5 s).
pub const CLAIM_POLL: Duration = Duration::from_millis(500);

/// A job this process runs.
struct Live {
    cancel: Arc<AtomicBool>,
    /// When this process had claimed it (its claim committed before).
    claimed: Instant,
    progress: u8,
    /// The job's latest speed [MLUPS].
    mlups: f64,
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
/// (forced or not), f32 about 1.5 × that; a fixed IMB bed 80–95, f32 about 1.2 ×; one moving
/// disk 90–120, with f32 1.4 × faster for IMB and 1.15 × for IBM, whose marker iteration does
/// not shrink. Each further moving disk adds [`disk_step_seconds`] to a step.
pub fn estimate_mlups(v: &Validated) -> f64 {
    let f32_storage = v.precision == Precision::F32;
    let pick = |f64_rate: f64, f32_rate: f64| if f32_storage { f32_rate } else { f64_rate };
    let Some(p) = &v.particles else { return pick(180.0, 270.0) };
    let ibm = p.coupling.ibm().is_some();
    let one = match () {
        _ if ibm => pick(100.0, 115.0),
        _ if !v.has_moving_particles() => return pick(85.0, 105.0),
        _ => pick(100.0, 140.0),
    };
    let cells = (v.derived.nx * v.derived.ny) as f64;
    // The rates above hold for one moving disk; the others cost what they add.
    let extra: f64 = p
        .disks
        .iter()
        .filter(|d| !d.fixed)
        .skip(1)
        .map(|d| disk_step_seconds(ibm, 2.0 * d.radius / v.derived.h))
        .sum();
    if extra == 0.0 {
        return one;
    }
    cells / (cells / (one * 1e6) + extra) / 1e6
}

/// What one more moving disk of `d_over_h` cells across adds to a step [s] on the 2-core
/// development machine, measured with `python3 docs/many-particles.py` (1000 disks of D/h =
/// 10 on 800 × 800 cells, 2026-12-24, against the same box without disks) and `slurry run
/// sedimentation --summary` (250 disks of D/h 10–15): IMB about 3 µs (its cells' partially
/// saturated update, their mapping, the DEM), growing with the covered cells as (D/h)²; IBM
/// about 22 µs (the preconditioned forcing solve and its gathers), growing with the markers
/// as D/h.
pub fn disk_step_seconds(ibm: bool, d_over_h: f64) -> f64 {
    let size = d_over_h.max(1.0) / 10.0;
    if ibm { 22e-6 * size } else { 3e-6 * size * size }
}

/// The kind of scene a speed figure holds for: what it holds (a pure fluid, IBM-coupled
/// disks, a fixed IMB bed, moving IMB disks), for moving disks how many by their order of
/// magnitude (`-x10` for 10 to 99, `-x100` for 100 to 999, and so on; none below 10), and its
/// storage float, as `KIND-f64` or `KIND-f32`; the cost estimates measure speeds per kind.
pub fn speed_class(v: &Validated) -> String {
    let kind = match &v.particles {
        None => "fluid",
        Some(p) if p.coupling.ibm().is_some() => "ibm",
        Some(_) if !v.has_moving_particles() => "fixed-bed",
        Some(_) => "moving-imb",
    };
    let moving = v.particles.as_ref().map_or(0, |p| p.disks.iter().filter(|d| !d.fixed).count());
    let size = match moving {
        0..10 => String::new(),
        n => format!("-x{}", 10usize.pow(n.ilog10())),
    };
    let float = if v.precision == Precision::F32 { "f32" } else { "f64" };
    format!("{kind}{size}-{float}")
}

/// How many of the newest successful jobs of a kind a measured speed takes, at most (20).
pub const SPEED_SAMPLE: usize = 20;

/// How many of the newest successful jobs (of any kind) are looked through for them (200).
pub const SPEED_LOOKBACK: u32 = 200;

/// A speed measured on this service's jobs of one kind.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasuredSpeed {
    /// Median of the jobs' speeds [MLUPS].
    pub median: f64,
    /// The slowest job's [MLUPS].
    pub slowest: f64,
    /// The fastest job's [MLUPS].
    pub fastest: f64,
    /// How many jobs it rests on (1 to [`SPEED_SAMPLE`]).
    pub jobs: usize,
}

/// The speed of the newest (first) [`SPEED_SAMPLE`] jobs of `class` among `(derived, summary)`
/// rows (as the job store keeps them): their summaries' MLUPS, so whole runs as users saw
/// them, recording and the other jobs sharing the cores included; `None` if there is none.
pub fn measured_speed(rows: &[(String, String)], class: &str) -> Option<MeasuredSpeed> {
    let mut speeds: Vec<f64> = rows
        .iter()
        .filter_map(|(derived, summary)| {
            let d: Value = serde_json::from_str(derived).ok()?;
            (d["estimate"]["class"].as_str()? == class).then_some(())?;
            let s: Value = serde_json::from_str(summary).ok()?;
            s["mlups"].as_f64().filter(|m| m.is_finite() && *m > 0.0)
        })
        .take(SPEED_SAMPLE)
        .collect();
    speeds.sort_by(f64::total_cmp);
    let n = speeds.len();
    let (&slowest, &fastest) = (speeds.first()?, speeds.last()?);
    let median = if n % 2 == 1 { speeds[n / 2] } else { 0.5 * (speeds[n / 2 - 1] + speeds[n / 2]) };
    Some(MeasuredSpeed { median, slowest, fastest, jobs: n })
}

/// Where a process keeps job state and files, and how it holds jobs.
#[derive(Clone, Debug)]
pub struct Stores {
    /// The job store's URL (`sqlite://PATH`, `postgres://…`).
    pub database: String,
    /// The directory of the job files (one directory per job), shared by every process; with
    /// `objects`, this process's scratch directory of the jobs it runs.
    pub artifacts: PathBuf,
    /// The object store that holds the job files (`s3://BUCKET/PREFIX`; default none: they
    /// stay in `artifacts`).
    pub objects: Option<String>,
    /// How long a claimed job stays leased without a heartbeat [s] (default 10): a job whose
    /// process died is queued again this long after its last heartbeat.
    pub lease: Duration,
}

/// The queue, the workers' shared state and the per-job event streams.
pub struct Jobs {
    db: Box<dyn JobStore>,
    dir: PathBuf,
    objects: Option<Arc<Objects>>,
    limits: ValidationLimits,
    queue_limit: usize,
    lease: Duration,
    /// This process's name in leases: host, pid and a random part.
    worker: String,
    /// Bumped on each submission of this process, to wake its idle workers.
    wake: (Mutex<u64>, Condvar),
    /// Serialises this process's submissions, so its quota checks see each other's rows.
    submitting: Mutex<()>,
    live: Mutex<HashMap<String, Live>>,
    stopping: AtomicBool,
    stop_tx: tokio::sync::watch::Sender<bool>,
    /// Told whenever this process stores an event, so its streams need not wait for a poll.
    events: tokio::sync::Notify,
    pool: rayon::ThreadPool,
}

/// Now as RFC 3339.
pub fn now() -> String {
    rfc3339(SystemTime::now())
}

/// Now in Unix milliseconds (the lease clock).
fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

impl Jobs {
    /// Opens the job store and the job files' directory. Jobs whose lease has lapsed (their
    /// process died) are queued again at once to resume from their last checkpoint (or from
    /// the start, without one); a job interrupted more than [`MAX_RESTARTS`] times is failed,
    /// `interrupted`, and its partial recording repaired to `run.mcap`.
    pub fn open(
        stores: &Stores,
        limits: ValidationLimits,
        queue_limit: usize,
        threads: usize,
    ) -> Result<Arc<Self>, crate::service::ServiceError> {
        let dir = &stores.artifacts;
        std::fs::create_dir_all(dir)
            .map_err(|e| crate::service::ServiceError::Io(dir.to_path_buf(), e))?;
        let db = db::open(&stores.database)?;
        let objects = match &stores.objects {
            Some(url) => Some(Arc::new(Objects::open(url)?)),
            None => None,
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|i| format!("slurry-solver-{i}"))
            .build()
            .map_err(|e| crate::service::ServiceError::Pool(e.to_string()))?;
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|h| h.trim().to_string())
            .unwrap_or_else(|_| "host".into());
        let tag = uuid::Uuid::now_v7().simple().to_string();
        let worker = format!("{host}:{}:{}", std::process::id(), &tag[tag.len() - 8..]);
        let jobs = Arc::new(Jobs {
            db,
            dir: dir.to_path_buf(),
            objects,
            limits,
            queue_limit,
            lease: stores.lease,
            worker,
            wake: (Mutex::new(0), Condvar::new()),
            submitting: Mutex::new(()),
            live: Mutex::new(HashMap::new()),
            stopping: AtomicBool::new(false),
            stop_tx: tokio::sync::watch::channel(false).0,
            events: tokio::sync::Notify::new(),
            pool,
        });
        let r = jobs.db.reclaim(now_ms(), &now(), MAX_RESTARTS)?;
        jobs.reclaimed(r);
        Ok(jobs)
    }

    /// The derived parameters and cost estimate of `v` ([`derived_of`]), the estimate's speed
    /// measured on this service's newest successful jobs of its kind ([`measured_speed`]) when
    /// there are any. Reads the job store: call it off the async threads.
    pub fn derived(&self, v: &Validated) -> Value {
        let mut d = derived_of(v);
        let rows = self.db.recent_successes(SPEED_LOOKBACK).unwrap_or_else(|e| {
            tracing::warn!(error = %e, "reading recent jobs' speeds; the estimate assumes one");
            Vec::new()
        });
        if let Some(m) = measured_speed(&rows, &speed_class(v)) {
            measured_estimate(&mut d["estimate"], &m);
        }
        d
    }

    /// The database.
    pub fn db(&self) -> &dyn JobStore {
        self.db.as_ref()
    }

    /// This process's name in the leases it holds.
    pub fn worker_name(&self) -> &str {
        &self.worker
    }

    /// The validation limits every submission is held to.
    pub fn limits(&self) -> &ValidationLimits {
        &self.limits
    }

    /// The directory of job `id`'s files (with an object store, of the files of a job this
    /// process runs).
    pub fn job_dir(&self, id: &str) -> PathBuf {
        self.dir.join(id)
    }

    /// The object store of the job files, if they are kept in one.
    pub fn objects(&self) -> Option<&Objects> {
        self.objects.as_deref()
    }

    /// The size of every job's files [bytes].
    pub fn files_bytes(&self) -> Result<u64, ObjectsError> {
        match &self.objects {
            Some(o) => o.total_bytes(),
            None => Ok(crate::service::retention::disk_usage(&self.dir)),
        }
    }

    /// Removes job `id`'s files; returns their size [bytes].
    pub fn remove_files(&self, id: &str) -> Result<u64, ObjectsError> {
        let dir = self.job_dir(id);
        let local = crate::service::retention::disk_usage(&dir);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|e| ObjectsError::Io(dir.clone(), e))?;
        }
        match &self.objects {
            Some(o) => o.remove_job(id),
            None => Ok(local),
        }
    }

    fn lock_live(&self) -> std::sync::MutexGuard<'_, HashMap<String, Live>> {
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Wakes this process's idle workers.
    fn wake_workers(&self) {
        let (count, cv) = &self.wake;
        *count.lock().unwrap_or_else(|p| p.into_inner()) += 1;
        cv.notify_all();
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
    /// same transaction as the jobs: a crash or a failed write leaves neither.
    /// Quotas are checked under a lock of this process, so its concurrent submissions of one
    /// principal cannot pass them together (API processes on other machines are not
    /// serialised with it: there a burst may pass a quota by the jobs submitted at once).
    pub fn submit_batch(
        &self,
        batch: &[(&Validated, Value)],
        origin: &Origin,
        sweep: impl FnOnce(&[JobRow]) -> Option<crate::service::db::SweepRow>,
    ) -> Result<Vec<JobRow>, SubmitError> {
        if self.stopping.load(Ordering::SeqCst) {
            return Err(SubmitError::ShuttingDown);
        }
        let guard = self.submitting.lock().unwrap_or_else(|p| p.into_inner());
        let queued = self.db.queued_count()?;
        if queued.saturating_add(batch.len() as u64) > self.queue_limit as u64 {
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
        // Each job with its `accepted` event: a worker claiming it at once reports after it.
        self.db.insert_all(&rows, sweep_row.as_ref(), key.as_ref())?;
        drop(guard);
        self.events.notify_waiters();
        self.wake_workers();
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

    /// Stores an event of job `id` (an ended job's progress events are then forgotten) and
    /// tells this process's streams.
    fn emit(&self, id: &str, kind: &str, data: Value) {
        if let Err(e) = self.db.append_event(id, kind, &data.to_string()) {
            tracing::warn!(job = %id, error = %e, "storing an event");
        }
        if kind == "done"
            && let Err(e) = self.db.prune_progress(id)
        {
            tracing::warn!(job = %id, error = %e, "forgetting progress events");
        }
        self.events.notify_waiters();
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

    /// Told when this process stores an event (streams of other processes' jobs poll).
    pub fn events_stored(&self) -> &tokio::sync::Notify {
        &self.events
    }

    /// The summed speed of the jobs this process runs [cell updates per second].
    pub fn running_cell_updates_per_s(&self) -> f64 {
        self.lock_live().values().map(|l| l.mlups * 1e6).sum()
    }

    /// Resolves when the service starts shutting down (event streams end then).
    pub fn stopping(&self) -> tokio::sync::watch::Receiver<bool> {
        self.stop_tx.subscribe()
    }

    /// The live progress of a job this process runs, percent.
    pub fn progress(&self, id: &str) -> Option<u8> {
        self.lock_live().get(id).map(|l| l.progress)
    }

    /// Cancels job `id` (see [`Cancelled`]); `None` if there is no such job. A running job is
    /// stopped by the process that runs it, on whatever machine, at its next heartbeat.
    pub fn cancel(&self, id: &str) -> Result<Option<Cancelled>, DbError> {
        let Some(row) = self.db.get(id)? else { return Ok(None) };
        match row.status {
            JobStatus::Accepted => {
                if self.db.dismiss_queued(id, &now())? {
                    self.emit(id, "status", json!({"status": "dismissed"}));
                    self.emit(
                        id,
                        "done",
                        json!({"status": "dismissed", "message": "dismissed before it started"}),
                    );
                    return Ok(Some(Cancelled::Dismissed));
                }
                // It started meanwhile: cancel it running.
                self.cancel(id)
            }
            JobStatus::Running => {
                if !self.db.request_cancel(id)? {
                    // It ended meanwhile.
                    return self.cancel(id);
                }
                if let Some(l) = self.lock_live().get(id) {
                    l.cancel.store(true, Ordering::SeqCst);
                }
                Ok(Some(Cancelled::Requested))
            }
            _ => {
                self.db.delete(id)?;
                if let Err(e) = self.remove_files(id) {
                    tracing::error!(job = %id, error = %e, "removing the job's files");
                }
                Ok(Some(Cancelled::Removed))
            }
        }
    }

    /// Starts `n` worker threads (none for an API-only process) and the heartbeat thread
    /// that holds their jobs.
    pub fn start_workers(self: &Arc<Self>, n: usize) -> Vec<std::thread::JoinHandle<()>> {
        let mut threads: Vec<_> = (0..n)
            .map(|k| {
                let jobs = Arc::clone(self);
                std::thread::Builder::new()
                    .name(format!("slurry-worker-{k}"))
                    .spawn(move || jobs.work())
                    .unwrap_or_else(|e| panic!("cannot start a worker thread: {e}"))
            })
            .collect();
        let jobs = Arc::clone(self);
        threads.push(
            std::thread::Builder::new()
                .name("slurry-heartbeat".into())
                .spawn(move || jobs.keep())
                .unwrap_or_else(|e| panic!("cannot start the heartbeat thread: {e}")),
        );
        threads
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
        self.wake_workers();
    }

    /// The heartbeat: every [`HEARTBEAT`], renews this process's leases, passes on
    /// cancellations, stops runs whose lease another process took over, and queues again
    /// (or ends) jobs whose lease lapsed. Ends once the process stops and runs nothing.
    fn keep(&self) {
        loop {
            let beat = Instant::now();
            match self.db.heartbeat(&self.worker, self.lease_until()) {
                Ok(held) => {
                    for (id, l) in self.lock_live().iter() {
                        // A job claimed after the heartbeat began may be missing from what it
                        // read: only one claimed before can be known lost.
                        let lost = l.claimed < beat && !held.jobs.contains(id);
                        if held.cancelled.contains(id) || lost {
                            // Cancelled by a user, or no longer ours (a lapsed lease another
                            // process reclaimed): stop it.
                            l.cancel.store(true, Ordering::SeqCst);
                        }
                    }
                }
                Err(e) => tracing::warn!(error = %e, "renewing the leases"),
            }
            match self.db.reclaim(now_ms(), &now(), MAX_RESTARTS) {
                Ok(r) => self.reclaimed(r),
                Err(e) => tracing::warn!(error = %e, "reclaiming lapsed leases"),
            }
            if self.stopping.load(Ordering::SeqCst) && self.lock_live().is_empty() {
                return;
            }
            self.nap(HEARTBEAT, None);
        }
    }

    /// The end of a lease taken or renewed now [Unix ms].
    fn lease_until(&self) -> i64 {
        let lease_ms = i64::try_from(self.lease.as_millis()).unwrap_or(i64::MAX);
        now_ms().saturating_add(lease_ms)
    }

    /// Waits up to `timeout` for [`Jobs::wake_workers`]; with `seen`, a wake that came after
    /// the count `seen` was read (and before this wait) ends it at once.
    fn nap(&self, timeout: Duration, seen: Option<u64>) {
        let (count, cv) = &self.wake;
        let g = count.lock().unwrap_or_else(|p| p.into_inner());
        // (The guard is given back and dropped at once: nothing is read under it.)
        match seen {
            Some(s) => drop(cv.wait_timeout_while(g, timeout, |n| *n == s)),
            None => drop(cv.wait_timeout(g, timeout)),
        }
    }

    /// Reports what [`JobStore::reclaim`] did: queued jobs' streams say so and workers wake;
    /// ended jobs' partial recordings (where this process reaches them) are repaired.
    fn reclaimed(&self, r: Reclaimed) {
        for id in &r.queued {
            tracing::warn!(job = %id, "the process running the job stopped: queued to resume from its last checkpoint");
            self.emit(
                id,
                "status",
                json!({"status": "accepted", "message": "queued to resume: the process running it stopped"}),
            );
        }
        let ended = r.failed.iter().map(|id| (id, JobStatus::Failed));
        for (id, status) in ended.chain(r.dismissed.iter().map(|id| (id, JobStatus::Dismissed))) {
            tracing::warn!(job = %id, status = status.name(), "the process running the job stopped");
            // What it recorded stays downloadable: the partial file, repaired.
            if let Err(e) = self.repair_partial(id) {
                tracing::error!(job = %id, error = %e, "repairing the recording");
            }
            let message = match self.db.get(id) {
                Ok(Some(row)) => row.message,
                _ => String::new(),
            };
            let data = json!({"status": status.name(), "message": message});
            self.emit(id, "status", data.clone());
            self.emit(id, "done", data);
        }
        if !r.queued.is_empty() {
            self.wake_workers();
        }
    }

    /// Repairs the partial recording of job `id`, which ended without its process, into
    /// `run.mcap` (in the object store, from its newest attempt's parts), and drops its
    /// checkpoint.
    fn repair_partial(&self, id: &str) -> Result<(), crate::service::ServiceError> {
        let d = self.job_dir(id);
        let io = |e| crate::service::ServiceError::Io(d.clone(), e);
        if let Some(o) = &self.objects {
            if d.exists() {
                std::fs::remove_dir_all(&d).map_err(io)?;
            }
            std::fs::create_dir_all(&d).map_err(io)?;
            if o.restore(id, &d, true)?.is_some() {
                crate::output::recover(&d.join("run.mcap.partial"), &d.join("run.mcap"))?;
                o.upload(id, "run.mcap", &d.join("run.mcap"))?;
            }
            o.forget_attempts(id, None)?;
            std::fs::remove_dir_all(&d).map_err(io)?;
            return Ok(());
        }
        let partial = d.join("run.mcap.partial");
        if partial.exists() {
            crate::output::recover(&partial, &d.join("run.mcap"))?;
            let _ = std::fs::remove_file(&partial);
        }
        let _ = std::fs::remove_file(d.join(CHECKPOINT));
        Ok(())
    }

    fn work(&self) {
        loop {
            if self.stopping.load(Ordering::SeqCst) {
                return;
            }
            let seen = *self.wake.0.lock().unwrap_or_else(|p| p.into_inner());
            match self.db.claim(&self.worker, &now(), self.lease_until()) {
                Ok(Some(row)) => self.run_claimed(row),
                Ok(None) => self.nap(CLAIM_POLL, Some(seen)),
                Err(e) => {
                    tracing::error!(error = %e, "claiming a job");
                    self.nap(HEARTBEAT, None);
                }
            }
        }
    }

    /// Runs a job this process has claimed, and ends it.
    fn run_claimed(&self, row: JobRow) {
        let id = row.id.clone();
        let cancel = Arc::new(AtomicBool::new(false));
        self.lock_live().insert(
            id.clone(),
            Live {
                cancel: Arc::clone(&cancel),
                claimed: Instant::now(),
                progress: row.progress,
                mlups: 0.0,
            },
        );
        let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.run(&row, cancel)));
        let failure = match ran {
            Ok(Ok(())) => None,
            Ok(Err(e)) => Some(e.to_string()),
            Err(_) => Some("the solver panicked".to_string()),
        };
        let progress = self.progress(&id).unwrap_or(0);
        self.lock_live().remove(&id);
        if let Some(e) = failure {
            tracing::error!(job = %id, error = %e, "job failed in the service");
            let msg = "internal error (see the service log)";
            let end = Ending { status: JobStatus::Failed, message: msg, progress, summary: None };
            match self.db.finish(&id, &self.worker, &end, &now()) {
                Ok(true) => {
                    self.emit(&id, "status", json!({"status": "failed", "message": msg}));
                    self.emit(&id, "done", json!({"status": "failed", "message": msg}));
                }
                Ok(false) => {}
                Err(e) => tracing::error!(job = %id, error = %e, "recording the failure"),
            }
        }
    }

    fn run(
        &self,
        row: &JobRow,
        cancel: Arc<AtomicBool>,
    ) -> Result<(), crate::service::ServiceError> {
        let id = row.id.as_str();
        let dir = self.job_dir(id);
        let io = |e| crate::service::ServiceError::Io(dir.clone(), e);
        // With an object store, the job's newest stored checkpoint and recording come to a
        // clean scratch directory (from whichever machine ran it before).
        let attempt = match &self.objects {
            Some(o) => {
                if dir.exists() {
                    std::fs::remove_dir_all(&dir).map_err(io)?;
                }
                std::fs::create_dir_all(&dir).map_err(io)?;
                let restored = o.restore(id, &dir, false)?;
                Some(Arc::new(Mutex::new(o.attempt(id, restored))))
            }
            None => None,
        };
        // A job interrupted by a restart goes on from its last checkpoint, its measurements
        // with it; one without a checkpoint (or a damaged one) starts over.
        let ck_path = dir.join(CHECKPOINT);
        let resume = match ck_path.exists().then(|| crate::output::Checkpoint::read(&ck_path)) {
            Some(Ok(c)) => Some(c),
            Some(Err(e)) => {
                tracing::warn!(job = %id, error = %e, "the job's checkpoint cannot be read: it starts over");
                None
            }
            None => None,
        };
        let message = match &resume {
            Some(c) => {
                let m = format!("running, resumed from step {} after an interruption", c.step);
                self.db.set_message(id, &m, &now())?;
                m
            }
            None => "running".to_string(),
        };
        self.emit(id, "status", json!({"status": "running", "message": message}));
        let value: Value = serde_json::from_str(&row.scenario)
            .map_err(|e| crate::service::ServiceError::Stored(id.into(), e.to_string()))?;
        let v = scenario::from_value(value, &self.limits)
            .map_err(|e| crate::service::ServiceError::Stored(id.into(), e.to_string()))?;
        std::fs::create_dir_all(&dir).map_err(io)?;
        let info =
            RecorderInfo { extra: vec![("job_id".into(), id.into())], ..RecorderInfo::default() };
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
        if let Some(a) = &attempt {
            let (a, dir, job) = (Arc::clone(a), dir.clone(), id.to_string());
            pipeline = pipeline.after_checkpoint(Arc::new(move |step, recorded| {
                let mut a = a.lock().unwrap_or_else(|p| p.into_inner());
                if let Err(e) = a.checkpointed(&dir, recorded) {
                    tracing::warn!(job = %job, step, error = %e, "storing the checkpoint");
                }
            }));
        }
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
        // In the store before the database says the job ended, and only while this process
        // holds the job (a run that lost its lease leaves the files to the one that took it).
        if let (Some(o), Some(a)) = (&self.objects, &attempt) {
            if !self.db.heartbeat(&self.worker, self.lease_until())?.jobs.iter().any(|j| j == id) {
                tracing::warn!(job = %id, "the job's lease was taken over while it ran: its files are not stored from here");
                std::fs::remove_dir_all(&dir).map_err(io)?;
                return Ok(());
            }
            for name in ["run.mcap", "run.layout.json"] {
                let path = dir.join(name);
                if path.exists() {
                    o.upload(id, name, &path)?;
                }
            }
            o.upload(id, "summary.json", &dir.join("summary.json"))?;
            let name = a.lock().unwrap_or_else(|p| p.into_inner()).name().to_string();
            o.forget_attempts(id, Some(&name))?;
            std::fs::remove_dir_all(&dir).map_err(io)?;
        }
        let (status, message) = match &report.status {
            RunStatus::Completed => (JobStatus::Successful, "completed".to_string()),
            RunStatus::Stopped => {
                (JobStatus::Dismissed, "cancelled; the recording ends at the last step".to_string())
            }
            other => (JobStatus::Failed, other.reason().unwrap_or_default()),
        };
        let progress = (100 * report.steps / v.derived.steps.max(1)) as u8;
        if let Some(l) = self.lock_live().get_mut(id) {
            l.progress = progress;
        }
        let end = Ending { status, message: &message, progress, summary: Some(&summary) };
        if !self.db.finish(id, &self.worker, &end, &now())? {
            tracing::warn!(job = %id, "the job's lease was taken over while it ran: its end is not recorded here");
            return Ok(());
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
            // (Stored, so any API process streams it: 4 a second at most.)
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
        // Many moving disks: each one more adds its cost to a step. 250 disks of D/h 10 to 15
        // on 400 × 600 cells: 2.4 ms of lattice and about 1.2 ms of disks a step with IMB,
        // about 6.8 ms with IBM.
        let many = scene("sedimentation", &[]);
        let cells = (many.derived.nx * many.derived.ny) as f64;
        let step = cells / (estimate_mlups(&many) * 1e6);
        assert!((3.1e-3..4.1e-3).contains(&step), "{step}");
        let many_ibm = scene("sedimentation", &["coupling.method=\"ibm\""]);
        let step_ibm = cells / (estimate_mlups(&many_ibm) * 1e6);
        assert!((8.2e-3..10.2e-3).contains(&step_ibm), "{step_ibm}");
        assert_eq!(disk_step_seconds(false, 20.0), 4.0 * disk_step_seconds(false, 10.0));
        assert_eq!(disk_step_seconds(true, 20.0), 2.0 * disk_step_seconds(true, 10.0));
    }

    fn job(class: &str, mlups: f64) -> (String, String) {
        (json!({"estimate": {"class": class}}).to_string(), json!({"mlups": mlups}).to_string())
    }

    #[test]
    fn a_measured_speed_is_the_median_of_the_newest_jobs_of_the_kind() {
        assert_eq!(speed_class(&scene("packed-bed", &["particles=[]"])), "fluid-f64");
        assert_eq!(speed_class(&scene("packed-bed", &[])), "fixed-bed-f64");
        let ibm = scene("settling-disk", &["coupling.method=\"ibm\"", "fluid.precision=\"f32\""]);
        assert_eq!(speed_class(&ibm), "ibm-f32");
        assert_eq!(
            speed_class(&scene("settling-disk", &["coupling.method=\"imb\""])),
            "moving-imb-f64"
        );
        // 250 moving disks: their own kind, as they run at a fraction of one disk's speed.
        assert_eq!(speed_class(&scene("sedimentation", &[])), "moving-imb-x100-f64");
        // Other kinds, failed summaries (no speed, or none that is a speed) are passed over.
        let mut rows =
            vec![job("fluid-f64", 300.0), job("ibm-f64", 90.0), job("ibm-f64", f64::NAN)];
        rows.push((json!({"estimate": {"class": "ibm-f64"}}).to_string(), "{}".into()));
        rows.extend([job("ibm-f64", 110.0), job("ibm-f64", 70.0)]);
        let m = measured_speed(&rows, "ibm-f64").expect("three jobs");
        assert_eq!(m, MeasuredSpeed { median: 90.0, slowest: 70.0, fastest: 110.0, jobs: 3 });
        rows.push(job("ibm-f64", 130.0));
        assert_eq!(measured_speed(&rows, "ibm-f64").expect("four").median, 100.0);
        assert_eq!(measured_speed(&rows, "fixed-bed-f64"), None);
        // Only the newest SPEED_SAMPLE count: older, slower jobs drop out.
        let mut many: Vec<_> = (0..SPEED_SAMPLE).map(|_| job("fluid-f64", 200.0)).collect();
        many.extend((0..10).map(|_| job("fluid-f64", 1.0)));
        let m = measured_speed(&many, "fluid-f64").expect("many");
        assert_eq!((m.jobs, m.median, m.slowest), (SPEED_SAMPLE, 200.0, 200.0));
    }

    #[test]
    fn an_estimate_says_what_its_speed_rests_on_and_how_far_it_may_be_off() {
        let v = scene("settling-disk", &["coupling.method=\"imb\""]);
        let mut d = derived_of(&v);
        let e = &d["estimate"];
        let cu = e["cell_updates"].as_f64().expect("cell updates");
        let t = cu / (100.0 * 1e6);
        assert_eq!(
            (e["basis"].as_str(), e["class"].as_str()),
            (Some("assumed"), Some("moving-imb-f64"))
        );
        assert_eq!(e["expected_wall_time_s"].as_f64(), Some(t));
        assert_eq!(e["expected_wall_time_range_s"], json!([t / 2.0, t * 2.0]));
        let m = MeasuredSpeed { median: 50.0, slowest: 45.0, fastest: 200.0, jobs: 4 };
        measured_estimate(&mut d["estimate"], &m);
        let e = &d["estimate"];
        let t = cu / 50e6;
        assert_eq!((e["basis"].as_str(), e["measured_jobs"].as_u64()), (Some("measured"), Some(4)));
        assert_eq!(
            (e["expected_wall_time_s"].as_f64(), e["assumed_mlups"].as_f64()),
            (Some(t), Some(50.0))
        );
        // From the fastest job's time to the slowest's, but never narrower than ±25 %.
        assert_eq!(e["expected_wall_time_range_s"], json!([cu / 200e6, t * 1.25]));
    }
}
