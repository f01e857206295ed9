//! Job state: one [`JobStore`] trait, two stores behind it. [`SqliteStore`] is the embedded
//! default (`sqlite://./slurry-data/jobs.sqlite`, WAL journal with full sync, several
//! processes of one machine may share it); [`PgStore`] is PostgreSQL (`postgres://…`), the
//! queue and source of truth of a service spread over many machines. Both keep the same
//! tables, made and upgraded by versioned migrations at open, and answer the same tests.
//!
//! The queue is the `jobs` table itself: a worker *claims* the oldest queued job (on
//! PostgreSQL with `FOR UPDATE SKIP LOCKED`, so concurrent workers never take the same one)
//! and holds it by a *lease* it renews; a job whose lease has run out (its process died or
//! lost the database) is queued again by whichever process sees it first, to resume from its
//! checkpoint. Every change of state is one statement or one transaction, so a crash leaves
//! the old or the new row, never half of one.

mod postgres;
mod sql;
mod sqlite;

pub use postgres::PgStore;
pub use sqlite::SqliteStore;

use thiserror::Error;

/// A database failure.
#[derive(Debug, Error)]
pub enum DbError {
    /// SQLite failed.
    #[error("job database: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// PostgreSQL failed.
    #[error("job database: {0}")]
    Postgres(#[from] ::postgres::Error),
    /// The `--database` URL names no store this build has.
    #[error("--database {0:?}: sqlite://PATH or postgres://USER@HOST[:PORT]/DATABASE")]
    Url(String),
    /// The database was made by a newer version of this program.
    #[error("job database: schema version {found} is newer than this program's ({known})")]
    Newer {
        /// The database's version.
        found: i64,
        /// The newest this program knows.
        known: i64,
    },
}

impl DbError {
    /// Whether a uniqueness constraint refused the write (an idempotency key used by a
    /// concurrent request, an event id taken by a concurrent writer).
    pub fn is_conflict(&self) -> bool {
        match self {
            DbError::Sqlite(rusqlite::Error::SqliteFailure(e, _)) => {
                e.code == rusqlite::ErrorCode::ConstraintViolation
            }
            DbError::Postgres(e) => {
                e.code() == Some(&::postgres::error::SqlState::UNIQUE_VIOLATION)
            }
            _ => false,
        }
    }
}

/// Status of a job (OGC API – Processes `statusCode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobStatus {
    /// Queued, not started.
    Accepted,
    /// Running on a worker.
    Running,
    /// Completed.
    Successful,
    /// Diverged, failed or interrupted.
    Failed,
    /// Cancelled by a user.
    Dismissed,
}

impl JobStatus {
    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            JobStatus::Accepted => "accepted",
            JobStatus::Running => "running",
            JobStatus::Successful => "successful",
            JobStatus::Failed => "failed",
            JobStatus::Dismissed => "dismissed",
        }
    }

    /// Parses a wire name.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "accepted" => JobStatus::Accepted,
            "running" => JobStatus::Running,
            "successful" => JobStatus::Successful,
            "failed" => JobStatus::Failed,
            "dismissed" => JobStatus::Dismissed,
            _ => return None,
        })
    }

    /// Whether the job has ended.
    pub fn is_final(self) -> bool {
        matches!(self, JobStatus::Successful | JobStatus::Failed | JobStatus::Dismissed)
    }
}

/// One job as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct JobRow {
    /// UUIDv7.
    pub id: String,
    /// Status.
    pub status: JobStatus,
    /// Human-readable state or reason.
    pub message: String,
    /// Progress, percent.
    pub progress: u8,
    /// RFC 3339 times.
    pub created: String,
    /// When it started running.
    pub started: Option<String>,
    /// When it ended.
    pub finished: Option<String>,
    /// Last change.
    pub updated: String,
    /// Scenario name, if any.
    pub name: Option<String>,
    /// The accepted scenario JSON (defaults filled in).
    pub scenario: String,
    /// Derived lattice parameters and cost estimate (JSON).
    pub derived: String,
    /// Run summary (JSON), once finished.
    pub summary: Option<String>,
    /// The principal the job belongs to (the token's name; empty for jobs made before
    /// ownership was recorded, which only an admin sees).
    pub owner: String,
    /// Cell updates the job asks for (cells × steps), counted against its owner's quota.
    pub cost: f64,
    /// When retention removed its files (RFC 3339), if it has.
    pub expired: Option<String>,
}

/// One sweep as stored: its plan and its points (which job runs each), fixed at creation;
/// the points' states are their jobs'.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRow {
    /// UUIDv7.
    pub id: String,
    /// RFC 3339 creation time.
    pub created: String,
    /// The plan (base scenario, axes, reference, targets, series key), JSON.
    pub plan: String,
    /// The points, JSON.
    pub points: String,
    /// The principal it belongs to.
    pub owner: String,
}

/// One bearer token as stored: its MAC, never the token.
#[derive(Clone, Debug, PartialEq)]
pub struct TokenRow {
    /// Public part of the token (hex), its primary key.
    pub id: String,
    /// The principal it authenticates.
    pub name: String,
    /// `read`, `submit` or `admin`.
    pub scope: String,
    /// HMAC-SHA-256 of the secret part under the service key.
    pub mac: Vec<u8>,
    /// RFC 3339.
    pub created: String,
    /// Revoked tokens authenticate nobody.
    pub revoked: bool,
}

/// A submission's `Idempotency-Key`, what it made, and the fingerprint of its request.
#[derive(Clone, Debug, PartialEq)]
pub struct IdempotencyRow {
    /// The principal that sent it (keys are per principal).
    pub owner: String,
    /// The key.
    pub key: String,
    /// SHA-256 (hex) of the route and the canonical JSON body.
    pub fingerprint: String,
    /// `job` or `sweep`.
    pub kind: String,
    /// The id of what the first request made.
    pub target: String,
    /// RFC 3339.
    pub created: String,
}

/// One event of a job's stream as stored (`GET /v1/jobs/{id}/events` reads them, from any
/// process).
#[derive(Clone, Debug, PartialEq)]
pub struct EventRow {
    /// Sequence number within the job, from 1 (the SSE `id`).
    pub id: u64,
    /// `status`, `progress`, `warning` or `done`.
    pub kind: String,
    /// The JSON payload.
    pub data: String,
}

/// How a job ended, as the worker that ran it records it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ending<'a> {
    /// `successful`, `failed` or `dismissed`.
    pub status: JobStatus,
    /// Why, in a sentence.
    pub message: &'a str,
    /// Steps done, percent.
    pub progress: u8,
    /// The run summary (JSON), if the run got that far.
    pub summary: Option<&'a str>,
}

/// What a worker process holds, as its heartbeat found it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Held {
    /// The running jobs whose lease it renewed.
    pub jobs: Vec<String>,
    /// Those of them a user asked to cancel.
    pub cancelled: Vec<String>,
}

/// Jobs whose lease had run out, as [`JobStore::reclaim`] left them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Reclaimed {
    /// Queued again, to resume from their checkpoint (oldest first).
    pub queued: Vec<String>,
    /// Failed: interrupted more often than allowed.
    pub failed: Vec<String>,
    /// Dismissed: cancelled by a user before their worker stopped.
    pub dismissed: Vec<String>,
}

/// Where jobs, sweeps, tokens, idempotency keys and events are kept. Every method is one
/// statement or one transaction; all block (call them off async threads). Times are RFC 3339
/// text; leases are Unix milliseconds from the caller's clock (the machines' clocks are
/// assumed synchronised to well within a lease).
pub trait JobStore: Send + Sync {
    /// Whether several machines may share this store (PostgreSQL): the token key then lives
    /// in it rather than in a file of the data dir.
    fn is_shared(&self) -> bool;

    /// Inserts several jobs (each with its first event, `accepted`), the sweep that runs them
    /// if any, and the idempotency key that made them if any, in one transaction. A key already stored for the same owner fails
    /// the whole insert (a conflict: see [`DbError::is_conflict`]).
    fn insert_all(
        &self,
        jobs: &[JobRow],
        sweep: Option<&SweepRow>,
        key: Option<&IdempotencyRow>,
    ) -> Result<(), DbError>;

    /// Inserts one job.
    fn insert(&self, j: &JobRow) -> Result<(), DbError> {
        self.insert_all(std::slice::from_ref(j), None, None)
    }

    /// The sweep `id`.
    fn get_sweep(&self, id: &str) -> Result<Option<SweepRow>, DbError>;

    /// The job `id`.
    fn get(&self, id: &str) -> Result<Option<JobRow>, DbError>;

    /// Jobs, newest first, optionally of one status and one owner (`None`: every owner);
    /// `limit` rows after skipping `offset` (without their `scenario` and `summary`), and
    /// how many match.
    fn list(
        &self,
        status: Option<JobStatus>,
        owner: Option<&str>,
        limit: u32,
        offset: u64,
    ) -> Result<(Vec<JobRow>, u64), DbError>;

    /// How many jobs `owner` has queued or running, and the cell updates they ask for.
    fn active_of(&self, owner: &str) -> Result<(u64, f64), DbError>;

    /// Jobs by status, for the metrics.
    fn status_counts(&self) -> Result<Vec<(String, u64)>, DbError>;

    /// Number of queued jobs.
    fn queued_count(&self) -> Result<u64, DbError>;

    /// The `derived` and `summary` of the `limit` successful jobs that ended last, newest
    /// first: what the cost estimates' measured speeds come from.
    fn recent_successes(&self, limit: u32) -> Result<Vec<(String, String)>, DbError>;

    /// Ended jobs whose files are still there, oldest end first: (id, finished).
    fn ended_unexpired(&self) -> Result<Vec<(String, String)>, DbError>;

    /// Marks an ended job's files removed; false if it is not an ended job.
    fn expire(&self, id: &str, now: &str) -> Result<bool, DbError>;

    /// Stores a new token.
    fn insert_token(&self, t: &TokenRow) -> Result<(), DbError>;

    /// The token whose public part is `id`.
    fn token(&self, id: &str) -> Result<Option<TokenRow>, DbError>;

    /// Every token, oldest first.
    fn tokens(&self) -> Result<Vec<TokenRow>, DbError>;

    /// Revokes the token `id`; false if there is none.
    fn revoke_token(&self, id: &str) -> Result<bool, DbError>;

    /// The service's MAC key: the stored one, or `candidate`, stored, if there is none yet
    /// (the first process to ask decides).
    fn shared_key(&self, candidate: &[u8]) -> Result<Vec<u8>, DbError>;

    /// The stored use of `key` by `owner`, if it was used after `since` (RFC 3339); older
    /// uses are forgotten.
    fn idempotency(
        &self,
        owner: &str,
        key: &str,
        since: &str,
    ) -> Result<Option<IdempotencyRow>, DbError>;

    /// Claims the oldest queued job (jobs queued again after an interruption first) for
    /// `worker`, leased until `lease_until_ms`: it is `running` from `now`. `None` if none
    /// is queued; concurrent claims never take the same job.
    fn claim(
        &self,
        worker: &str,
        now: &str,
        lease_until_ms: i64,
    ) -> Result<Option<JobRow>, DbError>;

    /// Renews every lease `worker` holds until `lease_until_ms`, and says which jobs those
    /// are and which of them a user asked to cancel.
    fn heartbeat(&self, worker: &str, lease_until_ms: i64) -> Result<Held, DbError>;

    /// Running jobs whose lease ran out before `now_ms`: queued again (their restart
    /// counted), failed once interrupted more than `max_restarts` times, or dismissed if a
    /// user had asked to cancel them.
    fn reclaim(&self, now_ms: i64, now: &str, max_restarts: u32) -> Result<Reclaimed, DbError>;

    /// Asks the worker running job `id` to stop it; false if it is not running.
    fn request_cancel(&self, id: &str) -> Result<bool, DbError>;

    /// Sets a running job's message.
    fn set_message(&self, id: &str, message: &str, now: &str) -> Result<(), DbError>;

    /// Records progress of a running job.
    fn progress(&self, id: &str, progress: u8, now: &str) -> Result<(), DbError>;

    /// Ends a job `worker` runs as `end` says; false (and nothing written) if `worker` no
    /// longer holds it.
    fn finish(&self, id: &str, worker: &str, end: &Ending<'_>, now: &str) -> Result<bool, DbError>;

    /// Dismisses a queued job; false if it was no longer queued.
    fn dismiss_queued(&self, id: &str, now: &str) -> Result<bool, DbError>;

    /// Deletes a job's row, its events and the idempotency key that made it (the same
    /// request again makes a new job).
    fn delete(&self, id: &str) -> Result<(), DbError>;

    /// Appends an event to job `id`'s stream; returns its sequence number.
    fn append_event(&self, id: &str, kind: &str, data: &str) -> Result<u64, DbError>;

    /// Job `id`'s events after `after` (and its `done`, whatever `after` is), at most
    /// `limit`, in order.
    fn events(&self, id: &str, after: u64, limit: u32) -> Result<Vec<EventRow>, DbError>;

    /// Forgets an ended job's progress events (its status changes and warnings stay).
    fn prune_progress(&self, id: &str) -> Result<(), DbError>;
}

/// The URL of the embedded store of data dir `dir` (`sqlite://DIR/jobs.sqlite`), the
/// default of every process and command that takes `--database`.
pub fn default_url(dir: &std::path::Path) -> String {
    format!("sqlite://{}", dir.join("jobs.sqlite").display())
}

/// Opens the store `url` names: `sqlite://PATH` (a relative or, with a third slash, an
/// absolute path) or `postgres://…` / `postgresql://…` (libpq's URL form), running its
/// migrations.
pub fn open(url: &str) -> Result<Box<dyn JobStore>, DbError> {
    if let Some(path) = url.strip_prefix("sqlite://") {
        if path.is_empty() {
            return Err(DbError::Url(url.into()));
        }
        let path = std::path::Path::new(path);
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| {
                DbError::Sqlite(rusqlite::Error::SqliteFailure(
                    rusqlite::ffi::Error::new(rusqlite::ffi::SQLITE_CANTOPEN),
                    Some(format!("{}: {e}", parent.display())),
                ))
            })?;
        }
        Ok(Box::new(SqliteStore::open(path)?))
    } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
        Ok(Box::new(PgStore::open(url)?))
    } else {
        Err(DbError::Url(url.into()))
    }
}

/// The store tests both stores pass (`sqlite::tests`, `postgres::tests`).
#[cfg(test)]
pub(crate) mod conformance;

/// Settles the running jobs whose lease lapsed, `(id, restarts so far, cancel requested)`:
/// each is dismissed if a user had asked to cancel it, failed once this interruption is more
/// than `max_restarts`, else queued again. `apply(id, None)` queues a job again,
/// `apply(id, Some((status, message)))` ends it; each says whether its conditional update
/// still found the job lapsed (another process may have settled it first).
pub(crate) fn settle_lapsed<E>(
    lapsed: Vec<(String, u32, bool)>,
    max_restarts: u32,
    mut apply: impl FnMut(&str, Option<(JobStatus, &str)>) -> Result<bool, E>,
) -> Result<Reclaimed, E> {
    let mut out = Reclaimed::default();
    for (id, restarts, cancelled) in lapsed {
        let end = if cancelled {
            Some((
                JobStatus::Dismissed,
                "cancelled; the process running it stopped before it could end it".to_string(),
            ))
        } else if restarts + 1 > max_restarts {
            Some((
                JobStatus::Failed,
                format!("interrupted: the process running it stopped, {} times", restarts + 1),
            ))
        } else {
            None
        };
        let done = apply(&id, end.as_ref().map(|(s, m)| (*s, m.as_str())))?;
        match end {
            _ if !done => {}
            None => out.queued.push(id),
            Some((JobStatus::Dismissed, _)) => out.dismissed.push(id),
            Some(_) => out.failed.push(id),
        }
    }
    Ok(out)
}

impl Held {
    /// The renewed jobs from `(id, cancel requested)` rows.
    pub(crate) fn from_rows(rows: impl IntoIterator<Item = (String, bool)>) -> Self {
        let mut held = Held::default();
        for (id, cancelled) in rows {
            if cancelled {
                held.cancelled.push(id.clone());
            }
            held.jobs.push(id);
        }
        held
    }
}
