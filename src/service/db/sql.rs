//! The statements both stores run, in the SQL both speak. Parameters are written `$1`, `$2`,
//! … as PostgreSQL numbers them; the SQLite store turns each into `?N`, SQLite's own numbered
//! parameter, so both bind the same values to the same places.

/// A job row's columns, in [`super::JobRow`]'s order.
pub const COLUMNS: &str = "id, status, message, progress, created, started, finished, updated, name, scenario, derived, summary, owner, cost, expired";

/// The same, without the two long texts (a listing page stays small).
pub const LIST_COLUMNS: &str = "id, status, message, progress, created, started, finished, updated, name, '' AS scenario, derived, NULL AS summary, owner, cost, expired";

pub const INSERT_KEY: &str =
    "INSERT INTO idempotency (owner, key, fingerprint, kind, target, created)
     VALUES ($1, $2, $3, $4, $5, $6)";

pub const INSERT_JOB: &str = "INSERT INTO jobs (id, status, message, progress, created, started, finished, updated, name, scenario, derived, summary, owner, cost, expired)
     VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15)";

/// A new job's first event, stored with it (so a worker that claims it at once reports after
/// it): `$2` is [`ACCEPTED`].
pub const FIRST_EVENT: &str =
    "INSERT INTO events (job, id, kind, data) VALUES ($1, 1, 'status', $2)";

/// The payload of a new job's first event.
pub const ACCEPTED: &str = r#"{"message":"queued","status":"accepted"}"#;

pub const INSERT_SWEEP: &str =
    "INSERT INTO sweeps (id, created, plan, points, owner) VALUES ($1, $2, $3, $4, $5)";

pub const GET_SWEEP: &str = "SELECT id, created, plan, points, owner FROM sweeps WHERE id = $1";

/// `(status, owner)` filters of a listing; `NULL` matches all.
const FILTER: &str =
    "(CAST($1 AS TEXT) IS NULL OR status = $1) AND (CAST($2 AS TEXT) IS NULL OR owner = $2)";

pub fn count_jobs() -> String {
    format!("SELECT COUNT(*) FROM jobs WHERE {FILTER}")
}

pub fn list_jobs() -> String {
    format!("SELECT {LIST_COLUMNS} FROM jobs WHERE {FILTER} ORDER BY id DESC LIMIT $3 OFFSET $4")
}

pub fn get_job() -> String {
    format!("SELECT {COLUMNS} FROM jobs WHERE id = $1")
}

pub const ACTIVE_OF: &str = "SELECT COUNT(*), COALESCE(SUM(cost), 0) FROM jobs
     WHERE owner = $1 AND status IN ('accepted', 'running')";

pub const STATUS_COUNTS: &str = "SELECT status, COUNT(*) FROM jobs GROUP BY status";

pub const RECENT_SUCCESSES: &str = "SELECT derived, summary FROM jobs
     WHERE status = 'successful' AND summary IS NOT NULL ORDER BY finished DESC, id DESC LIMIT $1";

pub const QUEUED_COUNT: &str = "SELECT COUNT(*) FROM jobs WHERE status = 'accepted'";

pub const ENDED_UNEXPIRED: &str = "SELECT id, finished FROM jobs
     WHERE finished IS NOT NULL AND expired IS NULL
     AND status IN ('successful', 'failed', 'dismissed') ORDER BY finished, id";

pub const EXPIRE: &str = "UPDATE jobs SET expired = $2, updated = $2 WHERE id = $1
     AND expired IS NULL AND status IN ('successful', 'failed', 'dismissed')";

pub const INSERT_TOKEN: &str = "INSERT INTO tokens (id, name, scope, mac, created, revoked)
     VALUES ($1, $2, $3, $4, $5, $6)";

pub const GET_TOKEN: &str =
    "SELECT id, name, scope, mac, created, revoked FROM tokens WHERE id = $1";

pub const TOKENS: &str =
    "SELECT id, name, scope, mac, created, revoked FROM tokens ORDER BY created, id";

pub const REVOKE_TOKEN: &str = "UPDATE tokens SET revoked = TRUE WHERE id = $1";

pub const PUT_KEY: &str =
    "INSERT INTO settings (name, value) VALUES ('auth_key', $1) ON CONFLICT (name) DO NOTHING";

pub const GET_KEY: &str = "SELECT value FROM settings WHERE name = 'auth_key'";

pub const FORGET_KEYS: &str = "DELETE FROM idempotency WHERE created < $1";

pub const GET_IDEMPOTENCY: &str = "SELECT owner, key, fingerprint, kind, target, created
     FROM idempotency WHERE owner = $1 AND key = $2";

/// Claims the oldest queued job; PostgreSQL appends `FOR UPDATE SKIP LOCKED` to the
/// subquery (`lock`), SQLite serialises writers anyway.
pub fn claim(lock: &str) -> String {
    format!(
        "UPDATE jobs SET status = 'running', lease_owner = $1, message = 'running',
         started = $2, updated = $2, lease_until = $3
         WHERE status = 'accepted' AND id = (SELECT id FROM jobs WHERE status = 'accepted'
             ORDER BY restarts DESC, id LIMIT 1 {lock})
         RETURNING {COLUMNS}"
    )
}

pub const RENEW: &str =
    "UPDATE jobs SET lease_until = $2 WHERE lease_owner = $1 AND status = 'running'";

pub const HELD: &str = "SELECT id, cancel_requested FROM jobs
     WHERE lease_owner = $1 AND status = 'running' ORDER BY id";

/// A running job whose lease ran out (or that never had one: rows of earlier versions).
const LAPSED: &str = "status = 'running' AND (lease_until IS NULL OR lease_until < $2)";

pub fn lapsed() -> String {
    format!(
        "SELECT id, restarts, cancel_requested FROM jobs
         WHERE {} ORDER BY id",
        LAPSED.replace("$2", "$1")
    )
}

pub fn requeue() -> String {
    format!(
        "UPDATE jobs SET status = 'accepted', restarts = restarts + 1,
         message = 'queued to resume: the process running it stopped', updated = $3,
         lease_owner = NULL, lease_until = NULL WHERE id = $1 AND {LAPSED}"
    )
}

/// Ends a lapsed job: `$3` status, `$4` message, `$5` time.
pub fn end_lapsed() -> String {
    format!(
        "UPDATE jobs SET restarts = restarts + 1, status = $3, message = $4, finished = $5,
         updated = $5, lease_owner = NULL, lease_until = NULL WHERE id = $1 AND {LAPSED}"
    )
}

pub const REQUEST_CANCEL: &str =
    "UPDATE jobs SET cancel_requested = TRUE WHERE id = $1 AND status = 'running'";

pub const SET_MESSAGE: &str =
    "UPDATE jobs SET message = $2, updated = $3 WHERE id = $1 AND status = 'running'";

pub const PROGRESS: &str =
    "UPDATE jobs SET progress = $2, updated = $3 WHERE id = $1 AND status = 'running'";

pub const FINISH: &str = "UPDATE jobs SET status = $3, message = $4, progress = $5, summary = $6,
     finished = $7, updated = $7, lease_owner = NULL, lease_until = NULL
     WHERE id = $1 AND lease_owner = $2 AND status = 'running'";

pub const DISMISS_QUEUED: &str = "UPDATE jobs SET status = 'dismissed',
     message = 'dismissed before it started', finished = $2, updated = $2
     WHERE id = $1 AND status = 'accepted'";

pub const DELETE_KEYS_OF: &str = "DELETE FROM idempotency WHERE target = $1";
pub const DELETE_EVENTS_OF: &str = "DELETE FROM events WHERE job = $1";
pub const DELETE_JOB: &str = "DELETE FROM jobs WHERE id = $1";

/// The next event of a job: its number one more than the last (a concurrent writer's
/// insert of the same number fails on the primary key, and is retried).
pub const APPEND_EVENT: &str = "INSERT INTO events (job, id, kind, data)
     SELECT CAST($1 AS TEXT), COALESCE(MAX(id), 0) + 1, CAST($2 AS TEXT), CAST($3 AS TEXT)
     FROM events WHERE job = $1 RETURNING id";

pub const EVENTS: &str = "SELECT id, kind, data FROM events
     WHERE job = $1 AND (id > $2 OR kind = 'done') ORDER BY id LIMIT $3";

pub const PRUNE_PROGRESS: &str = "DELETE FROM events WHERE job = $1 AND kind = 'progress'";

/// Tables added by schema version 2 (leases, cancellation, events, the shared key); the
/// `jobs` columns are added by each store in its own dialect.
pub const EVENTS_AND_SETTINGS: &str = "
    CREATE TABLE IF NOT EXISTS events (
        job TEXT NOT NULL,
        id BIGINT NOT NULL,
        kind TEXT NOT NULL,
        data TEXT NOT NULL,
        PRIMARY KEY (job, id)
    );
    CREATE INDEX IF NOT EXISTS jobs_lease ON jobs(lease_owner);";
