//! The embedded store: one SQLite file (WAL journal, full sync). Several processes of one
//! machine may share it (SQLite locks the file; a writer waits up to 5 s for another).

use std::path::Path;
use std::sync::Mutex;

use rusqlite::types::ToSql;
use rusqlite::{Connection, OptionalExtension, params};

use super::sql;
use super::{
    DbError, Ending, EventRow, Held, IdempotencyRow, JobRow, JobStatus, JobStore, Reclaimed,
    SweepRow, TokenRow,
};

/// Job state in one SQLite file (the default, `./slurry-data/jobs.sqlite`).
pub struct SqliteStore {
    conn: Mutex<Connection>,
}

/// SQLite's form of a shared statement (`$N` → `?N`, its numbered parameter).
fn q(statement: &str) -> String {
    statement.replace('$', "?")
}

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

/// Adds `column` (with its SQL declaration) to `table` if the database lacks it.
fn add_column(c: &Connection, table: &str, column: &str, decl: &str) -> rusqlite::Result<()> {
    let has = c
        .prepare(&format!("SELECT 1 FROM pragma_table_info('{table}') WHERE name = ?1"))?
        .exists([column])?;
    if !has {
        c.execute_batch(&format!("ALTER TABLE {table} ADD COLUMN {column} {decl}"))?;
    }
    Ok(())
}

/// Schema version 1: the tables as they were before versions were numbered. Written to
/// upgrade a database of any earlier version in place (every step checks first).
fn v1(c: &Connection) -> rusqlite::Result<()> {
    c.execute_batch(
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
    add_column(c, "jobs", "restarts", "INTEGER NOT NULL DEFAULT 0")?;
    add_column(c, "jobs", "owner", "TEXT NOT NULL DEFAULT ''")?;
    add_column(c, "jobs", "cost", "REAL NOT NULL DEFAULT 0")?;
    add_column(c, "jobs", "expired", "TEXT")?;
    add_column(c, "sweeps", "owner", "TEXT NOT NULL DEFAULT ''")?;
    c.execute_batch("CREATE INDEX IF NOT EXISTS jobs_owner ON jobs(owner, status)")
}

/// Schema version 2: leases, cancellation requests, stored events, the shared key.
fn v2(c: &Connection) -> rusqlite::Result<()> {
    add_column(c, "jobs", "lease_owner", "TEXT")?;
    add_column(c, "jobs", "lease_until", "INTEGER")?;
    add_column(c, "jobs", "cancel_requested", "INTEGER NOT NULL DEFAULT 0")?;
    c.execute_batch(sql::EVENTS_AND_SETTINGS)?;
    c.execute_batch(
        "CREATE TABLE IF NOT EXISTS settings (name TEXT PRIMARY KEY, value BLOB NOT NULL)",
    )
}

/// The migrations, in order; `PRAGMA user_version` is the number applied.
const MIGRATIONS: [fn(&Connection) -> rusqlite::Result<()>; 2] = [v1, v2];

impl SqliteStore {
    /// Opens (or creates) the database at `path` and brings its schema up to date.
    pub fn open(path: &Path) -> Result<Self, DbError> {
        let mut conn = Connection::open(path)?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        // One process migrates at a time: the write lock is taken first.
        let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let version: i64 = tx.query_row("PRAGMA user_version", [], |r| r.get(0))?;
        let known = MIGRATIONS.len() as i64;
        if version > known {
            return Err(DbError::Newer { found: version, known });
        }
        for m in &MIGRATIONS[version.max(0) as usize..] {
            m(&tx)?;
        }
        tx.pragma_update(None, "user_version", known)?;
        tx.commit()?;
        Ok(SqliteStore { conn: Mutex::new(conn) })
    }

    fn with<T>(
        &self,
        f: impl FnOnce(&mut Connection) -> rusqlite::Result<T>,
    ) -> Result<T, DbError> {
        let mut c = self.conn.lock().unwrap_or_else(|p| p.into_inner());
        Ok(f(&mut c)?)
    }

    fn execute(&self, statement: &str, p: &[&dyn ToSql]) -> Result<usize, DbError> {
        self.with(|c| c.prepare_cached(&q(statement))?.execute(p))
    }
}

fn count(n: i64) -> u64 {
    n.max(0) as u64
}

impl JobStore for SqliteStore {
    fn is_shared(&self) -> bool {
        false
    }

    fn insert_all(
        &self,
        jobs: &[JobRow],
        sweep: Option<&SweepRow>,
        key: Option<&IdempotencyRow>,
    ) -> Result<(), DbError> {
        self.with(|c| {
            let tx = c.transaction()?;
            if let Some(k) = key {
                tx.execute(
                    &q(sql::INSERT_KEY),
                    params![k.owner, k.key, k.fingerprint, k.kind, k.target, k.created],
                )?;
            }
            for j in jobs {
                tx.execute(
                    &q(sql::INSERT_JOB),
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
                tx.execute(&q(sql::FIRST_EVENT), params![j.id, sql::ACCEPTED])?;
            }
            if let Some(s) = sweep {
                tx.execute(
                    &q(sql::INSERT_SWEEP),
                    params![s.id, s.created, s.plan, s.points, s.owner],
                )?;
            }
            tx.commit()
        })
    }

    fn get_sweep(&self, id: &str) -> Result<Option<SweepRow>, DbError> {
        self.with(|c| {
            c.query_row(&q(sql::GET_SWEEP), [id], |r| {
                Ok(SweepRow {
                    id: r.get(0)?,
                    created: r.get(1)?,
                    plan: r.get(2)?,
                    points: r.get(3)?,
                    owner: r.get(4)?,
                })
            })
            .optional()
        })
    }

    fn get(&self, id: &str) -> Result<Option<JobRow>, DbError> {
        self.with(|c| c.query_row(&q(&sql::get_job()), [id], row).optional())
    }

    fn list(
        &self,
        status: Option<JobStatus>,
        owner: Option<&str>,
        limit: u32,
        offset: u64,
    ) -> Result<(Vec<JobRow>, u64), DbError> {
        self.with(|c| {
            let s = status.map(JobStatus::name);
            let total: i64 =
                c.query_row(&q(&sql::count_jobs()), params![s, owner], |r| r.get(0))?;
            let offset = i64::try_from(offset).unwrap_or(i64::MAX);
            let mut st = c.prepare(&q(&sql::list_jobs()))?;
            let rows =
                st.query_map(params![s, owner, limit, offset], row)?.collect::<Result<_, _>>()?;
            Ok((rows, count(total)))
        })
    }

    fn active_of(&self, owner: &str) -> Result<(u64, f64), DbError> {
        self.with(|c| {
            c.query_row(&q(sql::ACTIVE_OF), [owner], |r| {
                Ok((count(r.get(0)?), r.get::<_, f64>(1)?))
            })
        })
    }

    fn status_counts(&self) -> Result<Vec<(String, u64)>, DbError> {
        self.with(|c| {
            let mut st = c.prepare(sql::STATUS_COUNTS)?;
            let rows = st
                .query_map([], |r| Ok((r.get(0)?, count(r.get(1)?))))?
                .collect::<Result<_, _>>()?;
            Ok(rows)
        })
    }

    fn queued_count(&self) -> Result<u64, DbError> {
        self.with(|c| c.query_row(sql::QUEUED_COUNT, [], |r| r.get(0).map(count)))
    }

    fn recent_successes(&self, limit: u32) -> Result<Vec<(String, String)>, DbError> {
        self.with(|c| {
            let mut st = c.prepare(&q(sql::RECENT_SUCCESSES))?;
            let rows =
                st.query_map([limit], |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<Result<_, _>>()?;
            Ok(rows)
        })
    }

    fn ended_unexpired(&self) -> Result<Vec<(String, String)>, DbError> {
        self.with(|c| {
            let mut st = c.prepare(sql::ENDED_UNEXPIRED)?;
            let rows =
                st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<Result<_, _>>()?;
            Ok(rows)
        })
    }

    fn expire(&self, id: &str, now: &str) -> Result<bool, DbError> {
        Ok(self.execute(sql::EXPIRE, params![id, now])? == 1)
    }

    fn insert_token(&self, t: &TokenRow) -> Result<(), DbError> {
        self.execute(sql::INSERT_TOKEN, params![t.id, t.name, t.scope, t.mac, t.created, t.revoked])
            .map(|_| ())
    }

    fn token(&self, id: &str) -> Result<Option<TokenRow>, DbError> {
        self.with(|c| c.query_row(&q(sql::GET_TOKEN), [id], token_row).optional())
    }

    fn tokens(&self) -> Result<Vec<TokenRow>, DbError> {
        self.with(|c| {
            let mut st = c.prepare(sql::TOKENS)?;
            let rows = st.query_map([], token_row)?.collect::<Result<_, _>>()?;
            Ok(rows)
        })
    }

    fn revoke_token(&self, id: &str) -> Result<bool, DbError> {
        Ok(self.execute(sql::REVOKE_TOKEN, params![id])? == 1)
    }

    fn shared_key(&self, candidate: &[u8]) -> Result<Vec<u8>, DbError> {
        self.with(|c| {
            c.execute(&q(sql::PUT_KEY), [candidate])?;
            c.query_row(sql::GET_KEY, [], |r| r.get(0))
        })
    }

    fn idempotency(
        &self,
        owner: &str,
        key: &str,
        since: &str,
    ) -> Result<Option<IdempotencyRow>, DbError> {
        self.with(|c| {
            c.execute(&q(sql::FORGET_KEYS), [since])?;
            c.query_row(&q(sql::GET_IDEMPOTENCY), [owner, key], |r| {
                Ok(IdempotencyRow {
                    owner: r.get(0)?,
                    key: r.get(1)?,
                    fingerprint: r.get(2)?,
                    kind: r.get(3)?,
                    target: r.get(4)?,
                    created: r.get(5)?,
                })
            })
            .optional()
        })
    }

    fn claim(
        &self,
        worker: &str,
        now: &str,
        lease_until_ms: i64,
    ) -> Result<Option<JobRow>, DbError> {
        self.with(|c| {
            c.query_row(&q(&sql::claim("")), params![worker, now, lease_until_ms], row).optional()
        })
    }

    fn heartbeat(&self, worker: &str, lease_until_ms: i64) -> Result<Held, DbError> {
        self.with(|c| {
            let tx = c.transaction()?;
            tx.execute(&q(sql::RENEW), params![worker, lease_until_ms])?;
            let rows: Vec<(String, bool)> = {
                let mut st = tx.prepare(&q(sql::HELD))?;
                st.query_map([worker], |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<Result<_, _>>()?
            };
            tx.commit()?;
            Ok(Held::from_rows(rows))
        })
    }

    fn reclaim(&self, now_ms: i64, now: &str, max_restarts: u32) -> Result<Reclaimed, DbError> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
            let lapsed: Vec<(String, u32, bool)> = {
                let mut st = tx.prepare(&q(&sql::lapsed()))?;
                st.query_map([now_ms], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?
                    .collect::<Result<_, _>>()?
            };
            let out = super::settle_lapsed(lapsed, max_restarts, |id, end| {
                let n = match end {
                    None => tx.execute(&q(&sql::requeue()), params![id, now_ms, now])?,
                    Some((status, message)) => tx.execute(
                        &q(&sql::end_lapsed()),
                        params![id, now_ms, status.name(), message, now],
                    )?,
                };
                Ok::<_, rusqlite::Error>(n == 1)
            })?;
            tx.commit()?;
            Ok(out)
        })
    }

    fn request_cancel(&self, id: &str) -> Result<bool, DbError> {
        Ok(self.execute(sql::REQUEST_CANCEL, params![id])? == 1)
    }

    fn set_message(&self, id: &str, message: &str, now: &str) -> Result<(), DbError> {
        self.execute(sql::SET_MESSAGE, params![id, message, now]).map(|_| ())
    }

    fn progress(&self, id: &str, progress: u8, now: &str) -> Result<(), DbError> {
        self.execute(sql::PROGRESS, params![id, progress, now]).map(|_| ())
    }

    fn finish(&self, id: &str, worker: &str, end: &Ending<'_>, now: &str) -> Result<bool, DbError> {
        let Ending { status, message, progress, summary } = *end;
        let p = params![id, worker, status.name(), message, progress, summary, now];
        Ok(self.execute(sql::FINISH, p)? == 1)
    }

    fn dismiss_queued(&self, id: &str, now: &str) -> Result<bool, DbError> {
        Ok(self.execute(sql::DISMISS_QUEUED, params![id, now])? == 1)
    }

    fn delete(&self, id: &str) -> Result<(), DbError> {
        self.with(|c| {
            let tx = c.transaction()?;
            for s in [sql::DELETE_KEYS_OF, sql::DELETE_EVENTS_OF, sql::DELETE_JOB] {
                tx.execute(&q(s), [id])?;
            }
            tx.commit()
        })
    }

    fn append_event(&self, id: &str, kind: &str, data: &str) -> Result<u64, DbError> {
        self.with(|c| {
            c.query_row(&q(sql::APPEND_EVENT), [id, kind, data], |r| r.get::<_, i64>(0)).map(count)
        })
    }

    fn events(&self, id: &str, after: u64, limit: u32) -> Result<Vec<EventRow>, DbError> {
        let after = i64::try_from(after).unwrap_or(i64::MAX);
        self.with(|c| {
            let mut st = c.prepare_cached(&q(sql::EVENTS))?;
            let rows = st
                .query_map(params![id, after, limit], |r| {
                    Ok(EventRow { id: count(r.get(0)?), kind: r.get(1)?, data: r.get(2)? })
                })?
                .collect::<Result<_, _>>()?;
            Ok(rows)
        })
    }

    fn prune_progress(&self, id: &str) -> Result<(), DbError> {
        self.execute(sql::PRUNE_PROGRESS, params![id]).map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_store_passes_the_store_tests_and_upgrades_an_unversioned_database() {
        let dir = std::env::temp_dir().join(format!("slurry-db-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("jobs.sqlite");
        let _ = std::fs::remove_file(&path);
        // A database as the first versions left it: no version, no owner, no lease.
        {
            let c = Connection::open(&path).expect("old");
            c.execute_batch(
                "CREATE TABLE jobs (id TEXT PRIMARY KEY, status TEXT NOT NULL, message TEXT NOT NULL,
                 progress INTEGER NOT NULL, created TEXT NOT NULL, started TEXT, finished TEXT,
                 updated TEXT NOT NULL, name TEXT, scenario TEXT NOT NULL, derived TEXT NOT NULL,
                 summary TEXT);
                 INSERT INTO jobs VALUES ('old', 'running', 'running', 40, 't0', 't0', NULL, 't0',
                 NULL, '{}', '{}', NULL);",
            )
            .expect("old schema");
        }
        let db = SqliteStore::open(&path).expect("upgrade");
        let old = db.get("old").expect("get").expect("kept");
        assert_eq!((old.status, old.owner.as_str(), old.progress), (JobStatus::Running, "", 40));
        // A running row without a lease (its process was of an earlier version) lapses at once.
        let r = db.reclaim(0, "t1", 3).expect("reclaim");
        assert_eq!(r.queued, vec!["old".to_string()]);
        db.delete("old").expect("delete");
        super::super::conformance::run(&db);
        drop(db);
        // Reopening finds the schema current and keeps what was stored.
        let db = SqliteStore::open(&path).expect("reopen");
        super::super::conformance::reopened(&db);
        super::super::conformance::concurrent_claims(&db);
        std::fs::remove_dir_all(&dir).expect("clean");
    }
}
