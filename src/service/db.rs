//! Job state in an embedded SQLite database (`jobs.sqlite` in the data dir): one row per job,
//! every change of state in one transaction, WAL journal with full sync, so a crash leaves
//! either the old or the new row, never half of one.

use std::path::Path;
use std::sync::Mutex;

use rusqlite::{Connection, OptionalExtension, params};
use thiserror::Error;

/// A database failure.
#[derive(Debug, Error)]
#[error("job database: {0}")]
pub struct DbError(#[from] rusqlite::Error);

impl DbError {
    /// Whether a uniqueness constraint refused the write (an idempotency key used by a
    /// concurrent request).
    pub fn is_conflict(&self) -> bool {
        matches!(&self.0, rusqlite::Error::SqliteFailure(e, _)
            if e.code == rusqlite::ErrorCode::ConstraintViolation)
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

/// The job table.
pub struct JobStore {
    conn: Mutex<Connection>,
}

const COLUMNS: &str = "id, status, message, progress, created, started, finished, updated, name, scenario, derived, summary, owner, cost, expired";

const LIST_COLUMNS: &str = "id, status, message, progress, created, started, finished, updated, name, '' AS scenario, derived, NULL AS summary, owner, cost, expired";

fn row(r: &rusqlite::Row<'_>) -> rusqlite::Result<JobRow> {
    let status: String = r.get(1)?;
    Ok(JobRow {
        id: r.get(0)?,
        status: JobStatus::parse(&status).unwrap_or(JobStatus::Failed),
        message: r.get(2)?,
        progress: r.get(3)?,
        created: r.get(4)?,
        started: r.get(5)?,
        finished: r.get(6)?,
        updated: r.get(7)?,
        name: r.get(8)?,
        scenario: r.get(9)?,
        derived: r.get(10)?,
        summary: r.get(11)?,
        owner: r.get(12)?,
        cost: r.get(13)?,
        expired: r.get(14)?,
    })
}

fn token_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<TokenRow> {
    Ok(TokenRow {
        id: r.get(0)?,
        name: r.get(1)?,
        scope: r.get(2)?,
        mac: r.get(3)?,
        created: r.get(4)?,
        revoked: r.get(5)?,
    })
}

/// Adds `column` (with its SQL declaration) to `table` if a database made by an earlier
/// version lacks it.
fn add_column(c: &Connection, table: &str, column: &str, decl: &str) -> rusqlite::Result<()> {
    let has = c
        .prepare(&format!("SELECT 1 FROM pragma_table_info('{table}') WHERE name = ?1"))?
        .exists([column])?;
    if !has {
        c.execute_batch(&format!("ALTER TABLE {table} ADD COLUMN {column} {decl}"))?;
    }
    Ok(())
}

impl JobStore {
    /// Opens (or creates) the database at `path`.
    pub fn open(path: &Path) -> Result<Self, DbError> {
        let conn = Connection::open(path)?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        conn.execute_batch(
            "CREATE TABLE IF NOT EXISTS jobs (
                id TEXT PRIMARY KEY,
                status TEXT NOT NULL,
                message TEXT NOT NULL,
                progress INTEGER NOT NULL,
                created TEXT NOT NULL,
                started TEXT,
                finished TEXT,
                updated TEXT NOT NULL,
                name TEXT,
                scenario TEXT NOT NULL,
                derived TEXT NOT NULL,
                summary TEXT
            );
            CREATE INDEX IF NOT EXISTS jobs_status ON jobs(status, id);
            CREATE TABLE IF NOT EXISTS sweeps (
                id TEXT PRIMARY KEY,
                created TEXT NOT NULL,
                plan TEXT NOT NULL,
                points TEXT NOT NULL
            );
            CREATE TABLE IF NOT EXISTS tokens (
                id TEXT PRIMARY KEY,
                name TEXT NOT NULL,
                scope TEXT NOT NULL,
                mac BLOB NOT NULL,
                created TEXT NOT NULL,
                revoked INTEGER NOT NULL DEFAULT 0
            );
            CREATE TABLE IF NOT EXISTS idempotency (
                owner TEXT NOT NULL,
                key TEXT NOT NULL,
                fingerprint TEXT NOT NULL,
                kind TEXT NOT NULL,
                target TEXT NOT NULL,
                created TEXT NOT NULL,
                PRIMARY KEY (owner, key)
            );",
        )?;
        // Columns that databases made by earlier versions lack.
        add_column(&conn, "jobs", "restarts", "INTEGER NOT NULL DEFAULT 0")?;
        add_column(&conn, "jobs", "owner", "TEXT NOT NULL DEFAULT ''")?;
        add_column(&conn, "jobs", "cost", "REAL NOT NULL DEFAULT 0")?;
        add_column(&conn, "jobs", "expired", "TEXT")?;
        add_column(&conn, "sweeps", "owner", "TEXT NOT NULL DEFAULT ''")?;
        conn.execute_batch("CREATE INDEX IF NOT EXISTS jobs_owner ON jobs(owner, status)")?;
        Ok(JobStore { conn: Mutex::new(conn) })
    }

    fn with<T>(
        &self,
        f: impl FnOnce(&mut Connection) -> rusqlite::Result<T>,
    ) -> Result<T, DbError> {
        let mut c = self.conn.lock().unwrap_or_else(|p| p.into_inner());
        Ok(f(&mut c)?)
    }

    /// Inserts a new job.
    pub fn insert(&self, j: &JobRow) -> Result<(), DbError> {
        self.insert_all(std::slice::from_ref(j), None, None)
    }

    /// Inserts several jobs, the sweep that runs them if any, and the idempotency key that
    /// made them if any, in one transaction. A key already stored for the same owner fails
    /// the whole insert (a constraint error: see [`DbError::is_conflict`]).
    pub fn insert_all(
        &self,
        jobs: &[JobRow],
        sweep: Option<&SweepRow>,
        key: Option<&IdempotencyRow>,
    ) -> Result<(), DbError> {
        self.with(|c| {
            let tx = c.transaction()?;
            if let Some(k) = key {
                tx.execute(
                    "INSERT INTO idempotency (owner, key, fingerprint, kind, target, created)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                    params![k.owner, k.key, k.fingerprint, k.kind, k.target, k.created],
                )?;
            }
            for j in jobs {
                tx.execute(
                    &format!("INSERT INTO jobs ({COLUMNS}) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15)"),
                    params![
                        j.id,
                        j.status.name(),
                        j.message,
                        j.progress,
                        j.created,
                        j.started,
                        j.finished,
                        j.updated,
                        j.name,
                        j.scenario,
                        j.derived,
                        j.summary,
                        j.owner,
                        j.cost,
                        j.expired
                    ],
                )?;
            }
            if let Some(s) = sweep {
                tx.execute(
                    "INSERT INTO sweeps (id, created, plan, points, owner) VALUES (?1, ?2, ?3, ?4, ?5)",
                    params![s.id, s.created, s.plan, s.points, s.owner],
                )?;
            }
            tx.commit()
        })
    }

    /// The sweep `id`.
    pub fn get_sweep(&self, id: &str) -> Result<Option<SweepRow>, DbError> {
        self.with(|c| {
            c.query_row(
                "SELECT id, created, plan, points, owner FROM sweeps WHERE id = ?1",
                [id],
                |r| {
                    Ok(SweepRow {
                        id: r.get(0)?,
                        created: r.get(1)?,
                        plan: r.get(2)?,
                        points: r.get(3)?,
                        owner: r.get(4)?,
                    })
                },
            )
            .optional()
        })
    }

    /// The job `id`.
    pub fn get(&self, id: &str) -> Result<Option<JobRow>, DbError> {
        self.with(|c| {
            c.query_row(&format!("SELECT {COLUMNS} FROM jobs WHERE id = ?1"), [id], row).optional()
        })
    }

    /// Jobs, newest first, optionally of one status and one owner (`None`: every owner);
    /// `limit` rows after skipping `offset` (without their `scenario` and `summary`).
    pub fn list(
        &self,
        status: Option<JobStatus>,
        owner: Option<&str>,
        limit: u32,
        offset: u64,
    ) -> Result<(Vec<JobRow>, u64), DbError> {
        self.with(|c| {
            let s = status.map(JobStatus::name);
            let filter = "(?1 IS NULL OR status = ?1) AND (?2 IS NULL OR owner = ?2)";
            let total: i64 = c.query_row(
                &format!("SELECT COUNT(*) FROM jobs WHERE {filter}"),
                params![s, owner],
                |r| r.get(0),
            )?;
            let offset = i64::try_from(offset).unwrap_or(i64::MAX);
            // Without the scenario and summary texts: a page stays small.
            let mut q = c.prepare(&format!(
                "SELECT {LIST_COLUMNS} FROM jobs WHERE {filter} ORDER BY id DESC LIMIT ?3 OFFSET ?4"
            ))?;
            let rows =
                q.query_map(params![s, owner, limit, offset], row)?.collect::<Result<_, _>>()?;
            Ok((rows, total.max(0) as u64))
        })
    }

    /// How many jobs `owner` has queued or running, and the cell updates they ask for.
    pub fn active_of(&self, owner: &str) -> Result<(u64, f64), DbError> {
        self.with(|c| {
            c.query_row(
                "SELECT COUNT(*), COALESCE(SUM(cost), 0) FROM jobs
                 WHERE owner = ?1 AND status IN ('accepted', 'running')",
                [owner],
                |r| Ok((r.get::<_, i64>(0)?.max(0) as u64, r.get::<_, f64>(1)?)),
            )
        })
    }

    /// Jobs by status, for the metrics.
    pub fn status_counts(&self) -> Result<Vec<(String, u64)>, DbError> {
        self.with(|c| {
            let mut q = c.prepare("SELECT status, COUNT(*) FROM jobs GROUP BY status")?;
            let rows = q
                .query_map([], |r| Ok((r.get(0)?, r.get::<_, i64>(1)?.max(0) as u64)))?
                .collect::<Result<_, _>>()?;
            Ok(rows)
        })
    }

    /// Ended jobs whose files are still there, oldest end first: (id, finished).
    pub fn ended_unexpired(&self) -> Result<Vec<(String, String)>, DbError> {
        self.with(|c| {
            let mut q = c.prepare(
                "SELECT id, finished FROM jobs WHERE finished IS NOT NULL AND expired IS NULL
                 AND status IN ('successful', 'failed', 'dismissed') ORDER BY finished, id",
            )?;
            let rows =
                q.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<Result<_, _>>()?;
            Ok(rows)
        })
    }

    /// Marks an ended job's files removed; false if it is not an ended job.
    pub fn expire(&self, id: &str, now: &str) -> Result<bool, DbError> {
        self.with(|c| {
            let n = c.execute(
                "UPDATE jobs SET expired = ?2, updated = ?2 WHERE id = ?1 AND expired IS NULL
                 AND status IN ('successful', 'failed', 'dismissed')",
                params![id, now],
            )?;
            Ok(n == 1)
        })
    }

    /// Stores a new token.
    pub fn insert_token(&self, t: &TokenRow) -> Result<(), DbError> {
        self.with(|c| {
            c.execute(
                "INSERT INTO tokens (id, name, scope, mac, created, revoked) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![t.id, t.name, t.scope, t.mac, t.created, t.revoked],
            )
            .map(|_| ())
        })
    }

    /// The token whose public part is `id`.
    pub fn token(&self, id: &str) -> Result<Option<TokenRow>, DbError> {
        self.with(|c| {
            c.query_row(
                "SELECT id, name, scope, mac, created, revoked FROM tokens WHERE id = ?1",
                [id],
                token_row,
            )
            .optional()
        })
    }

    /// Every token, oldest first.
    pub fn tokens(&self) -> Result<Vec<TokenRow>, DbError> {
        self.with(|c| {
            let mut q = c.prepare(
                "SELECT id, name, scope, mac, created, revoked FROM tokens ORDER BY created, id",
            )?;
            let rows = q.query_map([], token_row)?.collect::<Result<_, _>>()?;
            Ok(rows)
        })
    }

    /// Revokes the token `id`; false if there is none.
    pub fn revoke_token(&self, id: &str) -> Result<bool, DbError> {
        self.with(|c| {
            c.execute("UPDATE tokens SET revoked = 1 WHERE id = ?1", [id]).map(|n| n == 1)
        })
    }

    /// The stored use of `key` by `owner`, if it was used after `since` (RFC 3339); older
    /// uses are forgotten.
    pub fn idempotency(
        &self,
        owner: &str,
        key: &str,
        since: &str,
    ) -> Result<Option<IdempotencyRow>, DbError> {
        self.with(|c| {
            c.execute("DELETE FROM idempotency WHERE created < ?1", [since])?;
            c.query_row(
                "SELECT owner, key, fingerprint, kind, target, created FROM idempotency
                 WHERE owner = ?1 AND key = ?2",
                [owner, key],
                |r| {
                    Ok(IdempotencyRow {
                        owner: r.get(0)?,
                        key: r.get(1)?,
                        fingerprint: r.get(2)?,
                        kind: r.get(3)?,
                        target: r.get(4)?,
                        created: r.get(5)?,
                    })
                },
            )
            .optional()
        })
    }

    /// Ids of queued jobs, oldest first.
    pub fn queued(&self) -> Result<Vec<String>, DbError> {
        self.with(|c| {
            let mut q = c.prepare("SELECT id FROM jobs WHERE status = 'accepted' ORDER BY id")?;
            let ids = q.query_map([], |r| r.get(0))?.collect::<Result<_, _>>()?;
            Ok(ids)
        })
    }

    /// Moves a job to `running` if it is still queued; false if it was not.
    pub fn start(&self, id: &str, now: &str) -> Result<bool, DbError> {
        self.start_with(id, "running", now)
    }

    /// [`JobStore::start`] with its own message (a job resumed from a checkpoint says from
    /// which step).
    pub fn start_with(&self, id: &str, message: &str, now: &str) -> Result<bool, DbError> {
        self.with(|c| {
            let n = c.execute(
                "UPDATE jobs SET status = 'running', message = ?3, started = ?2, updated = ?2
                 WHERE id = ?1 AND status = 'accepted'",
                params![id, now, message],
            )?;
            Ok(n == 1)
        })
    }

    /// Records progress of a running job.
    pub fn progress(&self, id: &str, progress: u8, now: &str) -> Result<(), DbError> {
        self.with(|c| {
            c.execute(
                "UPDATE jobs SET progress = ?2, updated = ?3 WHERE id = ?1 AND status = 'running'",
                params![id, progress, now],
            )
            .map(|_| ())
        })
    }

    /// Ends a job with `status`, its message and summary.
    pub fn finish(
        &self,
        id: &str,
        status: JobStatus,
        message: &str,
        progress: u8,
        summary: Option<&str>,
        now: &str,
    ) -> Result<(), DbError> {
        self.with(|c| {
            c.execute(
                "UPDATE jobs SET status = ?2, message = ?3, progress = ?4, summary = ?5,
                 finished = ?6, updated = ?6 WHERE id = ?1",
                params![id, status.name(), message, progress, summary, now],
            )
            .map(|_| ())
        })
    }

    /// Dismisses a queued job; false if it was no longer queued.
    pub fn dismiss_queued(&self, id: &str, now: &str) -> Result<bool, DbError> {
        self.with(|c| {
            let n = c.execute(
                "UPDATE jobs SET status = 'dismissed', message = 'dismissed before it started',
                 finished = ?2, updated = ?2 WHERE id = ?1 AND status = 'accepted'",
                params![id, now],
            )?;
            Ok(n == 1)
        })
    }

    /// Deletes a job's row.
    pub fn delete(&self, id: &str) -> Result<(), DbError> {
        // A key that made it is forgotten with it: the same request again makes a new job.
        self.with(|c| {
            let tx = c.transaction()?;
            tx.execute("DELETE FROM idempotency WHERE target = ?1", [id])?;
            tx.execute("DELETE FROM jobs WHERE id = ?1", [id])?;
            tx.commit()
        })
    }

    /// After a restart: every job that was running is queued again to resume (its restart
    /// counted), or, once it has been interrupted `max_restarts` times, failed with reason
    /// `interrupted`. Returns the ids queued again (oldest first) and the ids failed.
    pub fn restart_running(
        &self,
        now: &str,
        max_restarts: u32,
    ) -> Result<(Vec<String>, Vec<String>), DbError> {
        self.with(|c| {
            let tx = c.transaction()?;
            let rows: Vec<(String, u32)> = {
                let mut q = tx.prepare(
                    "SELECT id, restarts FROM jobs WHERE status = 'running' ORDER BY id",
                )?;
                q.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<Result<_, _>>()?
            };
            let (mut again, mut failed) = (Vec::new(), Vec::new());
            for (id, restarts) in rows {
                if restarts + 1 > max_restarts {
                    let message = format!(
                        "interrupted: the service stopped while it ran, {} times",
                        restarts + 1
                    );
                    tx.execute(
                        "UPDATE jobs SET status = 'failed', message = ?2, restarts = restarts + 1,
                         finished = ?3, updated = ?3 WHERE id = ?1",
                        params![id, message, now],
                    )?;
                    failed.push(id);
                } else {
                    tx.execute(
                        "UPDATE jobs SET status = 'accepted', restarts = restarts + 1,
                         message = 'queued to resume after the service restarted', updated = ?2
                         WHERE id = ?1",
                        params![id, now],
                    )?;
                    again.push(id);
                }
            }
            tx.commit()?;
            Ok((again, failed))
        })
    }

    /// Number of queued jobs.
    pub fn queued_count(&self) -> Result<u64, DbError> {
        self.with(|c| {
            c.query_row("SELECT COUNT(*) FROM jobs WHERE status = 'accepted'", [], |r| {
                r.get::<_, i64>(0).map(|n| n.max(0) as u64)
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(id: &str) -> JobRow {
        JobRow {
            id: id.into(),
            status: JobStatus::Accepted,
            message: "queued".into(),
            progress: 0,
            created: "2026-01-01T00:00:00Z".into(),
            started: None,
            finished: None,
            updated: "2026-01-01T00:00:00Z".into(),
            name: Some("x".into()),
            scenario: "{}".into(),
            derived: "{}".into(),
            summary: None,
            owner: "ann".into(),
            cost: 10.0,
            expired: None,
        }
    }

    #[test]
    fn jobs_survive_reopening_and_running_ones_resume_a_bounded_number_of_times() {
        let dir = std::env::temp_dir().join(format!("slurry-db-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("jobs.sqlite");
        let _ = std::fs::remove_file(&path);
        {
            let db = JobStore::open(&path).expect("open");
            for id in ["a", "b", "c"] {
                db.insert(&job(id)).expect("insert");
            }
            assert!(db.start("a", "t1").expect("start"));
            assert!(!db.start("a", "t1").expect("start twice"));
            assert!(db.start("b", "t1").expect("start"));
            db.finish("b", JobStatus::Successful, "completed", 100, Some("{}"), "t2").expect("end");
        }
        let db = JobStore::open(&path).expect("reopen");
        // A running job is queued again to resume, at most three times.
        let none: Vec<String> = Vec::new();
        for round in 1..=3 {
            let (again, failed) = db.restart_running("t3", 3).expect("restart");
            assert_eq!((again, &failed), (vec!["a".to_string()], &none), "round {round}");
            let a = db.get("a").expect("get").expect("a");
            assert_eq!(a.status, JobStatus::Accepted);
            assert!(a.message.contains("resume"), "{}", a.message);
            assert!(db.start("a", "t3").expect("start"));
        }
        let (again, failed) = db.restart_running("t4", 3).expect("restart");
        assert_eq!((again, failed), (none, vec!["a".to_string()]));
        let a = db.get("a").expect("get").expect("a");
        assert_eq!(a.status, JobStatus::Failed);
        assert!(
            a.message.starts_with("interrupted") && a.message.contains("4 times"),
            "{}",
            a.message
        );
        assert_eq!(db.get("b").expect("get").expect("b").status, JobStatus::Successful);
        assert_eq!(db.queued().expect("queued"), vec!["c".to_string()]);
        let (rows, total) = db.list(None, None, 2, 0).expect("list");
        assert_eq!((rows.len(), total), (2, 3));
        assert_eq!(rows[0].id, "c");
        let (rows, total) = db.list(Some(JobStatus::Successful), None, 10, 0).expect("list");
        assert_eq!((rows.len(), total), (1, 1));
        assert_eq!(db.list(None, Some("ann"), 10, 0).expect("list").1, 3);
        assert_eq!(db.list(None, Some("bob"), 10, 0).expect("list").1, 0);
        // a failed and c queued: one active job of cost 10.
        assert_eq!(db.active_of("ann").expect("active"), (1, 10.0));
        assert_eq!(db.active_of("bob").expect("active"), (0, 0.0));
        // Retention: only ended jobs, oldest end first, once.
        let ended: Vec<String> =
            db.ended_unexpired().expect("ended").into_iter().map(|(id, _)| id).collect();
        assert_eq!(ended, vec!["b".to_string(), "a".to_string()]);
        assert!(db.expire("b", "t5").expect("expire"));
        assert!(!db.expire("b", "t5").expect("expire twice"));
        assert!(!db.expire("c", "t5").expect("a queued job is never expired"));
        assert_eq!(db.get("b").expect("get").expect("b").expired.as_deref(), Some("t5"));
        assert!(db.dismiss_queued("c", "t4").expect("dismiss"));
        db.delete("c").expect("delete");
        assert!(db.get("c").expect("get").is_none());
        std::fs::remove_dir_all(&dir).expect("clean");
    }
}
