//! The shared store: PostgreSQL (`postgres://…`), the queue and source of truth of a service
//! whose API and worker processes run on many machines. Workers claim jobs with
//! `SELECT … FOR UPDATE SKIP LOCKED` (PostgreSQL manual, "The Locking Clause"), so no two take
//! the same job and none waits for another's claim.
//!
//! Connections are pooled (at most [`POOL`] idle); each call borrows one for its statement or
//! transaction. The client blocks: call it off async threads.

use std::sync::Mutex;

use postgres::types::ToSql;
use postgres::{Client, NoTls};

use super::sql;
use super::{
    DbError, Ending, EventRow, Held, IdempotencyRow, JobRow, JobStatus, JobStore, Reclaimed,
    SweepRow, TokenRow,
};

/// Idle connections kept for reuse (8).
pub const POOL: usize = 8;

type Param<'a> = &'a (dyn ToSql + Sync);

/// Job state in a PostgreSQL database.
pub struct PgStore {
    config: postgres::Config,
    idle: Mutex<Vec<Client>>,
}

impl Drop for PgStore {
    fn drop(&mut self) {
        // A client owns a small runtime of its own, which may not be dropped on an async
        // thread: drop them on a thread of their own.
        let idle = std::mem::take(&mut *self.idle.lock().unwrap_or_else(|p| p.into_inner()));
        if !idle.is_empty() {
            let _ = std::thread::spawn(move || drop(idle)).join();
        }
    }
}

/// The migrations, in order; `slurry_schema.version` is the number applied.
const MIGRATIONS: [&str; 2] = [
    // 1: what the embedded store's version 1 holds. `COLLATE "C"` where rows are ordered or
    // compared as text (ids, RFC 3339 times): byte order, as SQLite's.
    r#"
    CREATE TABLE jobs (
        id TEXT COLLATE "C" PRIMARY KEY,
        status TEXT NOT NULL,
        message TEXT NOT NULL,
        progress INTEGER NOT NULL,
        created TEXT COLLATE "C" NOT NULL,
        started TEXT COLLATE "C",
        finished TEXT COLLATE "C",
        updated TEXT COLLATE "C" NOT NULL,
        name TEXT,
        scenario TEXT NOT NULL,
        derived TEXT NOT NULL,
        summary TEXT,
        restarts INTEGER NOT NULL DEFAULT 0,
        owner TEXT NOT NULL DEFAULT '',
        cost DOUBLE PRECISION NOT NULL DEFAULT 0,
        expired TEXT COLLATE "C"
    );
    CREATE INDEX jobs_status ON jobs(status, id);
    CREATE INDEX jobs_owner ON jobs(owner, status);
    CREATE TABLE sweeps (
        id TEXT COLLATE "C" PRIMARY KEY,
        created TEXT COLLATE "C" NOT NULL,
        plan TEXT NOT NULL,
        points TEXT NOT NULL,
        owner TEXT NOT NULL DEFAULT ''
    );
    CREATE TABLE tokens (
        id TEXT COLLATE "C" PRIMARY KEY,
        name TEXT NOT NULL,
        scope TEXT NOT NULL,
        mac BYTEA NOT NULL,
        created TEXT COLLATE "C" NOT NULL,
        revoked BOOLEAN NOT NULL DEFAULT FALSE
    );
    CREATE TABLE idempotency (
        owner TEXT NOT NULL,
        key TEXT NOT NULL,
        fingerprint TEXT NOT NULL,
        kind TEXT NOT NULL,
        target TEXT NOT NULL,
        created TEXT COLLATE "C" NOT NULL,
        PRIMARY KEY (owner, key)
    );
    "#,
    // 2: leases, cancellation requests, stored events, the shared key.
    r#"
    ALTER TABLE jobs ADD COLUMN lease_owner TEXT;
    ALTER TABLE jobs ADD COLUMN lease_until BIGINT;
    ALTER TABLE jobs ADD COLUMN cancel_requested BOOLEAN NOT NULL DEFAULT FALSE;
    CREATE TABLE settings (name TEXT PRIMARY KEY, value BYTEA NOT NULL);
    "#,
];

/// Key of the advisory lock that lets one process migrate at a time.
const MIGRATION_LOCK: i64 = 0x736c_7572_7279;

fn row(r: &postgres::Row) -> Result<JobRow, postgres::Error> {
    let status: &str = r.try_get(1)?;
    Ok(JobRow {
        id: r.try_get(0)?,
        status: JobStatus::parse(status).unwrap_or(JobStatus::Failed),
        message: r.try_get(2)?,
        progress: r.try_get::<_, i32>(3)?.clamp(0, 100) as u8,
        created: r.try_get(4)?,
        started: r.try_get(5)?,
        finished: r.try_get(6)?,
        updated: r.try_get(7)?,
        name: r.try_get(8)?,
        scenario: r.try_get(9)?,
        derived: r.try_get(10)?,
        summary: r.try_get(11)?,
        owner: r.try_get(12)?,
        cost: r.try_get(13)?,
        expired: r.try_get(14)?,
    })
}

fn token_row(r: &postgres::Row) -> Result<TokenRow, postgres::Error> {
    Ok(TokenRow {
        id: r.try_get(0)?,
        name: r.try_get(1)?,
        scope: r.try_get(2)?,
        mac: r.try_get(3)?,
        created: r.try_get(4)?,
        revoked: r.try_get(5)?,
    })
}

fn count(n: i64) -> u64 {
    n.max(0) as u64
}

impl PgStore {
    /// Connects to `url` and brings its schema up to date.
    pub fn open(url: &str) -> Result<Self, DbError> {
        let config: postgres::Config = url.parse()?;
        let store = PgStore { config, idle: Mutex::new(Vec::new()) };
        store.with(|c| {
            let mut tx = c.transaction()?;
            tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])?;
            tx.batch_execute("CREATE TABLE IF NOT EXISTS slurry_schema (version BIGINT NOT NULL)")?;
            let version: i64 = tx
                .query_opt("SELECT version FROM slurry_schema", &[])?
                .map(|r| r.get(0))
                .unwrap_or(0);
            let known = MIGRATIONS.len() as i64;
            if version > known {
                return Ok(Err(DbError::Newer { found: version, known }));
            }
            for m in &MIGRATIONS[version.max(0) as usize..] {
                tx.batch_execute(m)?;
            }
            if version < known {
                tx.batch_execute(sql::EVENTS_AND_SETTINGS)?;
            }
            tx.execute("DELETE FROM slurry_schema", &[])?;
            tx.execute("INSERT INTO slurry_schema (version) VALUES ($1)", &[&known])?;
            tx.commit()?;
            Ok(Ok(()))
        })??;
        Ok(store)
    }

    /// Runs `f` on a pooled connection (a new one if none is idle).
    fn with<T>(
        &self,
        f: impl FnOnce(&mut Client) -> Result<T, postgres::Error>,
    ) -> Result<T, DbError> {
        let idle = self.idle.lock().unwrap_or_else(|p| p.into_inner()).pop();
        let mut c = match idle {
            Some(c) if !c.is_closed() => c,
            _ => self.config.connect(NoTls)?,
        };
        let r = f(&mut c);
        if !c.is_closed() {
            let mut idle = self.idle.lock().unwrap_or_else(|p| p.into_inner());
            if idle.len() < POOL {
                idle.push(c);
            }
        }
        Ok(r?)
    }

    fn execute(&self, statement: &str, p: &[Param<'_>]) -> Result<u64, DbError> {
        self.with(|c| c.execute(statement, p))
    }

    fn rows<T>(
        &self,
        statement: &str,
        p: &[Param<'_>],
        f: impl Fn(&postgres::Row) -> Result<T, postgres::Error>,
    ) -> Result<Vec<T>, DbError> {
        self.with(|c| c.query(statement, p)?.iter().map(f).collect())
    }

    fn one<T>(
        &self,
        statement: &str,
        p: &[Param<'_>],
        f: impl Fn(&postgres::Row) -> Result<T, postgres::Error>,
    ) -> Result<Option<T>, DbError> {
        self.with(|c| c.query_opt(statement, p)?.as_ref().map(f).transpose())
    }
}

impl JobStore for PgStore {
    fn is_shared(&self) -> bool {
        true
    }

    fn insert_all(
        &self,
        jobs: &[JobRow],
        sweep: Option<&SweepRow>,
        key: Option<&IdempotencyRow>,
    ) -> Result<(), DbError> {
        self.with(|c| {
            let mut tx = c.transaction()?;
            if let Some(k) = key {
                tx.execute(
                    sql::INSERT_KEY,
                    &[&k.owner, &k.key, &k.fingerprint, &k.kind, &k.target, &k.created],
                )?;
            }
            for j in jobs {
                tx.execute(
                    sql::INSERT_JOB,
                    &[
                        &j.id,
                        &j.status.name(),
                        &j.message,
                        &i32::from(j.progress),
                        &j.created,
                        &j.started,
                        &j.finished,
                        &j.updated,
                        &j.name,
                        &j.scenario,
                        &j.derived,
                        &j.summary,
                        &j.owner,
                        &j.cost,
                        &j.expired,
                    ],
                )?;
                tx.execute(sql::FIRST_EVENT, &[&j.id, &sql::ACCEPTED])?;
            }
            if let Some(s) = sweep {
                tx.execute(sql::INSERT_SWEEP, &[&s.id, &s.created, &s.plan, &s.points, &s.owner])?;
            }
            tx.commit()
        })
    }

    fn get_sweep(&self, id: &str) -> Result<Option<SweepRow>, DbError> {
        self.one(sql::GET_SWEEP, &[&id], |r| {
            Ok(SweepRow {
                id: r.try_get(0)?,
                created: r.try_get(1)?,
                plan: r.try_get(2)?,
                points: r.try_get(3)?,
                owner: r.try_get(4)?,
            })
        })
    }

    fn get(&self, id: &str) -> Result<Option<JobRow>, DbError> {
        self.one(&sql::get_job(), &[&id], row)
    }

    fn list(
        &self,
        status: Option<JobStatus>,
        owner: Option<&str>,
        limit: u32,
        offset: u64,
    ) -> Result<(Vec<JobRow>, u64), DbError> {
        let s = status.map(JobStatus::name);
        let total: i64 =
            self.one(&sql::count_jobs(), &[&s, &owner], |r| r.try_get(0))?.unwrap_or(0);
        let (limit, offset) = (i64::from(limit), i64::try_from(offset).unwrap_or(i64::MAX));
        let rows = self.rows(&sql::list_jobs(), &[&s, &owner, &limit, &offset], row)?;
        Ok((rows, count(total)))
    }

    fn active_of(&self, owner: &str) -> Result<(u64, f64), DbError> {
        let r = self.one(sql::ACTIVE_OF, &[&owner], |r| {
            Ok((count(r.try_get(0)?), r.try_get::<_, f64>(1)?))
        })?;
        Ok(r.unwrap_or((0, 0.0)))
    }

    fn status_counts(&self) -> Result<Vec<(String, u64)>, DbError> {
        self.rows(sql::STATUS_COUNTS, &[], |r| Ok((r.try_get(0)?, count(r.try_get(1)?))))
    }

    fn queued_count(&self) -> Result<u64, DbError> {
        Ok(self.one(sql::QUEUED_COUNT, &[], |r| r.try_get(0).map(count))?.unwrap_or(0))
    }

    fn recent_successes(&self, limit: u32) -> Result<Vec<(String, String)>, DbError> {
        self.rows(sql::RECENT_SUCCESSES, &[&i64::from(limit)], |r| {
            Ok((r.try_get(0)?, r.try_get(1)?))
        })
    }

    fn ended_unexpired(&self) -> Result<Vec<(String, String)>, DbError> {
        self.rows(sql::ENDED_UNEXPIRED, &[], |r| Ok((r.try_get(0)?, r.try_get(1)?)))
    }

    fn expire(&self, id: &str, now: &str) -> Result<bool, DbError> {
        Ok(self.execute(sql::EXPIRE, &[&id, &now])? == 1)
    }

    fn insert_token(&self, t: &TokenRow) -> Result<(), DbError> {
        self.execute(sql::INSERT_TOKEN, &[&t.id, &t.name, &t.scope, &t.mac, &t.created, &t.revoked])
            .map(|_| ())
    }

    fn token(&self, id: &str) -> Result<Option<TokenRow>, DbError> {
        self.one(sql::GET_TOKEN, &[&id], token_row)
    }

    fn tokens(&self) -> Result<Vec<TokenRow>, DbError> {
        self.rows(sql::TOKENS, &[], token_row)
    }

    fn revoke_token(&self, id: &str) -> Result<bool, DbError> {
        Ok(self.execute(sql::REVOKE_TOKEN, &[&id])? == 1)
    }

    fn shared_key(&self, candidate: &[u8]) -> Result<Vec<u8>, DbError> {
        self.with(|c| {
            c.execute(sql::PUT_KEY, &[&candidate])?;
            c.query_one(sql::GET_KEY, &[])?.try_get(0)
        })
    }

    fn idempotency(
        &self,
        owner: &str,
        key: &str,
        since: &str,
    ) -> Result<Option<IdempotencyRow>, DbError> {
        self.execute(sql::FORGET_KEYS, &[&since])?;
        self.one(sql::GET_IDEMPOTENCY, &[&owner, &key], |r| {
            Ok(IdempotencyRow {
                owner: r.try_get(0)?,
                key: r.try_get(1)?,
                fingerprint: r.try_get(2)?,
                kind: r.try_get(3)?,
                target: r.try_get(4)?,
                created: r.try_get(5)?,
            })
        })
    }

    fn claim(
        &self,
        worker: &str,
        now: &str,
        lease_until_ms: i64,
    ) -> Result<Option<JobRow>, DbError> {
        self.one(&sql::claim("FOR UPDATE SKIP LOCKED"), &[&worker, &now, &lease_until_ms], row)
    }

    fn heartbeat(&self, worker: &str, lease_until_ms: i64) -> Result<Held, DbError> {
        self.with(|c| {
            let mut tx = c.transaction()?;
            tx.execute(sql::RENEW, &[&worker, &lease_until_ms])?;
            let rows = tx
                .query(sql::HELD, &[&worker])?
                .iter()
                .map(|r| Ok((r.try_get(0)?, r.try_get(1)?)))
                .collect::<Result<Vec<(String, bool)>, postgres::Error>>()?;
            tx.commit()?;
            Ok(Held::from_rows(rows))
        })
    }

    fn reclaim(&self, now_ms: i64, now: &str, max_restarts: u32) -> Result<Reclaimed, DbError> {
        self.with(|c| {
            let mut tx = c.transaction()?;
            // Rows another process is reclaiming at this moment are skipped, not waited for.
            let lapsed = tx
                .query(&format!("{} FOR UPDATE SKIP LOCKED", sql::lapsed()), &[&now_ms])?
                .iter()
                .map(|r| {
                    let restarts: i32 = r.try_get(1)?;
                    Ok((r.try_get(0)?, restarts.max(0) as u32, r.try_get(2)?))
                })
                .collect::<Result<Vec<(String, u32, bool)>, postgres::Error>>()?;
            let out = super::settle_lapsed(lapsed, max_restarts, |id, end| {
                let n = match end {
                    None => tx.execute(&sql::requeue(), &[&id, &now_ms, &now])?,
                    Some((status, message)) => tx.execute(
                        &sql::end_lapsed(),
                        &[&id, &now_ms, &status.name(), &message, &now],
                    )?,
                };
                Ok::<_, postgres::Error>(n == 1)
            })?;
            tx.commit()?;
            Ok(out)
        })
    }

    fn request_cancel(&self, id: &str) -> Result<bool, DbError> {
        Ok(self.execute(sql::REQUEST_CANCEL, &[&id])? == 1)
    }

    fn set_message(&self, id: &str, message: &str, now: &str) -> Result<(), DbError> {
        self.execute(sql::SET_MESSAGE, &[&id, &message, &now]).map(|_| ())
    }

    fn progress(&self, id: &str, progress: u8, now: &str) -> Result<(), DbError> {
        self.execute(sql::PROGRESS, &[&id, &i32::from(progress), &now]).map(|_| ())
    }

    fn finish(&self, id: &str, worker: &str, end: &Ending<'_>, now: &str) -> Result<bool, DbError> {
        let progress = i32::from(end.progress);
        let p: [Param<'_>; 7] =
            [&id, &worker, &end.status.name(), &end.message, &progress, &end.summary, &now];
        Ok(self.execute(sql::FINISH, &p)? == 1)
    }

    fn dismiss_queued(&self, id: &str, now: &str) -> Result<bool, DbError> {
        Ok(self.execute(sql::DISMISS_QUEUED, &[&id, &now])? == 1)
    }

    fn delete(&self, id: &str) -> Result<(), DbError> {
        self.with(|c| {
            let mut tx = c.transaction()?;
            for s in [sql::DELETE_KEYS_OF, sql::DELETE_EVENTS_OF, sql::DELETE_JOB] {
                tx.execute(s, &[&id])?;
            }
            tx.commit()
        })
    }

    fn append_event(&self, id: &str, kind: &str, data: &str) -> Result<u64, DbError> {
        // Two writers of one job's events (the API dismissing it as its worker reports)
        // may pick the same number; the loser takes the next.
        let mut tries = 0;
        loop {
            match self.one(sql::APPEND_EVENT, &[&id, &kind, &data], |r| r.try_get::<_, i64>(0)) {
                Ok(n) => return Ok(count(n.unwrap_or(0))),
                Err(e) if e.is_conflict() && tries < 8 => tries += 1,
                Err(e) => return Err(e),
            }
        }
    }

    fn events(&self, id: &str, after: u64, limit: u32) -> Result<Vec<EventRow>, DbError> {
        let after = i64::try_from(after).unwrap_or(i64::MAX);
        self.rows(sql::EVENTS, &[&id, &after, &i64::from(limit)], |r| {
            Ok(EventRow { id: count(r.try_get(0)?), kind: r.try_get(1)?, data: r.try_get(2)? })
        })
    }

    fn prune_progress(&self, id: &str) -> Result<(), DbError> {
        self.execute(sql::PRUNE_PROGRESS, &[&id]).map(|_| ())
    }
}

/// A database of its own for one test, on the server `SLURRY_TEST_POSTGRES` names (default
/// `postgres://postgres@127.0.0.1:5432/postgres`, the development machines' server); dropped
/// when the guard is.
#[cfg(test)]
pub(crate) struct Scratch {
    /// URL of the new database.
    pub url: String,
    admin: String,
    name: String,
}

#[cfg(test)]
impl Scratch {
    pub(crate) fn new(tag: &str) -> Scratch {
        let admin = std::env::var("SLURRY_TEST_POSTGRES")
            .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/postgres".into());
        let name = format!("slurry_{tag}_{}", std::process::id());
        let mut c = Client::connect(&admin, NoTls).unwrap_or_else(|e| {
            panic!("PostgreSQL at {admin} (set SLURRY_TEST_POSTGRES; .ci/run starts it): {e}")
        });
        // (Two statements: a multi-statement batch is one transaction, which these refuse.)
        c.batch_execute(&format!("DROP DATABASE IF EXISTS {name}")).expect("drop database");
        c.batch_execute(&format!("CREATE DATABASE {name}")).expect("create database");
        let base = admin.rsplit_once('/').map_or(admin.as_str(), |(b, _)| b);
        Scratch { url: format!("{base}/{name}"), admin, name }
    }
}

#[cfg(test)]
impl Drop for Scratch {
    fn drop(&mut self) {
        if let Ok(mut c) = Client::connect(&self.admin, NoTls) {
            let _ = c.batch_execute(&format!("DROP DATABASE IF EXISTS {} WITH (FORCE)", self.name));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn postgresql_passes_the_store_tests_and_migrates_once_under_concurrent_starts() {
        let scratch = Scratch::new("store");
        // Four processes starting at once migrate the schema once.
        let opened: Vec<PgStore> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..4).map(|_| s.spawn(|| PgStore::open(&scratch.url))).collect();
            hs.into_iter().map(|h| h.join().expect("thread").expect("open")).collect()
        });
        let db = &opened[0];
        let version = db
            .one("SELECT version FROM slurry_schema", &[], |r| r.try_get::<_, i64>(0))
            .expect("version");
        assert_eq!(version, Some(MIGRATIONS.len() as i64));
        super::super::conformance::run(db);
        drop(opened);
        let db = PgStore::open(&scratch.url).expect("reopen");
        super::super::conformance::reopened(&db);
        // Claims of many concurrent workers: every job taken once.
        super::super::conformance::concurrent_claims(&db);
    }
}
