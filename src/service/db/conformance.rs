//! The tests every [`JobStore`] passes, whatever database is behind it: the embedded store
//! and PostgreSQL run exactly these.

use super::*;

pub(crate) fn job(id: &str) -> JobRow {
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

/// An end of `status` with `message`, all steps done, with `summary`.
fn end<'a>(status: JobStatus, message: &'a str, summary: Option<&'a str>) -> Ending<'a> {
    Ending { status, message, progress: 100, summary }
}

/// Queue, leases, reclaiming, listing, quotas' sums, retention, tokens, keys and events.
pub(crate) fn run(db: &dyn JobStore) {
    for id in ["a", "b", "c"] {
        db.insert(&job(id)).expect("insert");
    }
    // Claims take the oldest queued job, once; the lease holder alone may end it.
    let a = db.claim("w1", "t1", 1_000).expect("claim").expect("a queued");
    assert_eq!((a.id.as_str(), a.status, a.message.as_str()), ("a", JobStatus::Running, "running"));
    let b = db.claim("w2", "t1", 1_000).expect("claim").expect("b queued");
    assert_eq!(b.id, "b");
    assert!(!db.finish("b", "w1", &end(JobStatus::Successful, "x", None), "t2").expect("not w1's"));
    assert!(
        db.finish("b", "w2", &end(JobStatus::Successful, "completed", Some("{}")), "t2")
            .expect("end")
    );
    assert!(
        !db.finish("b", "w2", &end(JobStatus::Failed, "again", None), "t2").expect("ended once")
    );
    let b = db.get("b").expect("get").expect("b");
    assert_eq!(
        (b.status, b.summary.as_deref(), b.finished.as_deref()),
        (JobStatus::Successful, Some("{}"), Some("t2"))
    );
    // Heartbeats renew the holder's leases and carry cancellation requests.
    assert_eq!(
        db.heartbeat("w1", 2_000).expect("beat"),
        Held { jobs: vec!["a".into()], cancelled: vec![] }
    );
    assert!(db.request_cancel("a").expect("cancel"));
    assert!(!db.request_cancel("c").expect("c is queued, not running"));
    assert_eq!(db.heartbeat("w1", 2_000).expect("beat").cancelled, vec!["a".to_string()]);
    assert_eq!(db.heartbeat("w2", 2_000).expect("beat"), Held::default());
    // Before the lease runs out nothing is reclaimed; after, a cancelled job is dismissed.
    assert_eq!(db.reclaim(1_999, "t3", 3).expect("reclaim"), Reclaimed::default());
    let r = db.reclaim(2_001, "t3", 3).expect("reclaim");
    assert_eq!(r, Reclaimed { dismissed: vec!["a".into()], ..Reclaimed::default() });
    assert_eq!(db.get("a").expect("get").expect("a").status, JobStatus::Dismissed);
    // A job whose worker dies is queued again, ahead of older queued ones, at most 3 times.
    let none: Vec<String> = Vec::new();
    db.insert(&job("d")).expect("insert");
    let mut at = 10_000;
    for round in 1..=3 {
        let j = db.claim("w3", "t4", at + 100).expect("claim").expect("queued");
        assert_eq!(j.id, "c", "round {round}");
        if round == 1 {
            // An older id queued later: the interrupted job still goes first.
            db.insert(&job("b0")).expect("insert");
        }
        assert_eq!(db.reclaim(at + 99, "t4", 3).expect("early").queued, none);
        let r = db.reclaim(at + 101, "t4", 3).expect("reclaim");
        assert_eq!(r.queued, vec!["c".to_string()], "round {round}");
        let c = db.get("c").expect("get").expect("c");
        assert_eq!(c.status, JobStatus::Accepted);
        assert!(c.message.contains("resume"), "{}", c.message);
        at += 1_000;
    }
    // Claimed again (it was interrupted: first), lapsed a fourth time: failed.
    assert_eq!(db.claim("w3", "t5", at + 100).expect("claim").expect("c").id, "c");
    let r = db.reclaim(at + 101, "t5", 3).expect("reclaim");
    assert_eq!(r.failed, vec!["c".to_string()]);
    let c = db.get("c").expect("get").expect("c");
    assert_eq!(c.status, JobStatus::Failed);
    assert!(c.message.starts_with("interrupted") && c.message.contains("4 times"), "{}", c.message);
    assert!(!db.finish("c", "w3", &end(JobStatus::Successful, "late", None), "t6").expect("lost"));
    assert!(db.dismiss_queued("b0", "t5").expect("dismiss"));
    // A worker that lost its lease no longer holds the job.
    assert_eq!(db.heartbeat("w3", at + 5_000).expect("beat"), Held::default());
    // Messages and progress only of running jobs.
    let d = db.claim("w4", "t6", i64::MAX).expect("claim").expect("d");
    db.set_message(&d.id, "running, resumed from step 7", "t6").expect("message");
    db.progress(&d.id, 42, "t6").expect("progress");
    let d = db.get("d").expect("get").expect("d");
    assert_eq!((d.message.as_str(), d.progress), ("running, resumed from step 7", 42));
    assert_eq!(db.claim("w4", "t6", i64::MAX).expect("claim"), None);
    // Listing, newest first, filtered; quotas' sums.
    let (rows, total) = db.list(None, None, 2, 0).expect("list");
    assert_eq!((rows.len(), total), (2, 5));
    assert_eq!(
        (rows[0].id.as_str(), rows[0].scenario.as_str(), rows[0].summary.clone()),
        ("d", "", None)
    );
    let (rows, total) = db.list(Some(JobStatus::Successful), None, 10, 0).expect("list");
    assert_eq!((rows.len(), total), (1, 1));
    // What the measured speeds come from: the successful jobs' derived values and summaries.
    let b = db.get("b").expect("get").expect("b");
    assert_eq!(db.recent_successes(10).expect("recent"), vec![(b.derived, "{}".to_string())]);
    assert!(db.recent_successes(0).expect("none").is_empty());
    assert_eq!(db.list(None, Some("ann"), 10, 0).expect("list").1, 5);
    assert_eq!(db.list(None, Some("bob"), 10, 0).expect("list").1, 0);
    assert_eq!(db.list(None, None, 10, 3).expect("page").0.len(), 2);
    assert_eq!(db.list(None, None, 10, u64::MAX).expect("far page").0.len(), 0);
    assert_eq!(db.active_of("ann").expect("active"), (1, 10.0));
    assert_eq!(db.active_of("bob").expect("active"), (0, 0.0));
    let mut counts = db.status_counts().expect("counts");
    counts.sort();
    let want: Vec<(String, u64)> =
        [("dismissed", 2), ("failed", 1), ("running", 1), ("successful", 1)]
            .iter()
            .map(|(s, n)| (s.to_string(), *n))
            .collect();
    assert_eq!(counts, want);
    assert_eq!(db.queued_count().expect("queued"), 0);
    // Retention: only ended jobs, oldest end first, once.
    let ended: Vec<String> =
        db.ended_unexpired().expect("ended").into_iter().map(|(id, _)| id).collect();
    assert_eq!(ended, vec!["b".to_string(), "a".into(), "b0".into(), "c".into()]);
    assert!(db.expire("b", "t7").expect("expire"));
    assert!(!db.expire("b", "t7").expect("expire twice"));
    assert!(!db.expire("d", "t7").expect("a running job is never expired"));
    assert_eq!(db.get("b").expect("get").expect("b").expired.as_deref(), Some("t7"));
    // Queued jobs are dismissed once; sweeps and keys stored with their jobs, all or none.
    db.insert(&job("e")).expect("insert");
    assert!(db.dismiss_queued("e", "t8").expect("dismiss"));
    assert!(!db.dismiss_queued("e", "t8").expect("twice"));
    let sweep = SweepRow {
        id: "s".into(),
        created: "t8".into(),
        plan: "{}".into(),
        points: "[]".into(),
        owner: "ann".into(),
    };
    let key = IdempotencyRow {
        owner: "ann".into(),
        key: "k".into(),
        fingerprint: "f".into(),
        kind: "sweep".into(),
        target: "s".into(),
        created: "2026-06-01T00:00:00Z".into(),
    };
    db.insert_all(&[job("f"), job("g")], Some(&sweep), Some(&key)).expect("sweep");
    let again = db.insert_all(&[job("h")], None, Some(&key)).expect_err("key used");
    assert!(again.is_conflict(), "{again}");
    assert!(db.get("h").expect("get").is_none(), "nothing of a refused insert is kept");
    assert_eq!(db.get_sweep("s").expect("sweep"), Some(sweep));
    assert_eq!(db.idempotency("ann", "k", "2026-01-01T00:00:00Z").expect("key"), Some(key.clone()));
    assert_eq!(db.idempotency("bob", "k", "2026-01-01T00:00:00Z").expect("key"), None);
    // Tokens and the shared key: the first candidate stays.
    let t = TokenRow {
        id: "0123456789abcdef".into(),
        name: "ann".into(),
        scope: "submit".into(),
        mac: vec![1, 2, 255],
        created: "t9".into(),
        revoked: false,
    };
    db.insert_token(&t).expect("token");
    assert_eq!(db.token(&t.id).expect("token"), Some(t.clone()));
    assert!(db.revoke_token(&t.id).expect("revoke"));
    assert!(!db.revoke_token("none").expect("revoke none"));
    assert!(db.tokens().expect("tokens")[0].revoked);
    assert_eq!(db.shared_key(&[7; 32]).expect("key"), vec![7; 32]);
    assert_eq!(db.shared_key(&[9; 32]).expect("key"), vec![7; 32]);
    // Events: numbered from 1 per job; `done` always comes back; progress forgotten at the end.
    // (d has its first event, `accepted`, from its insert.)
    for (kind, data) in [("progress", "{\"p\":1}"), ("progress", "{}"), ("done", "{}")] {
        db.append_event("d", kind, data).expect("event");
    }
    assert_eq!(db.append_event("e", "status", "{}").expect("event"), 2);
    let ids = |evs: Vec<EventRow>| evs.into_iter().map(|e| (e.id, e.kind)).collect::<Vec<_>>();
    assert_eq!(
        ids(db.events("d", 1, 100).expect("events")),
        vec![(2, "progress".to_string()), (3, "progress".into()), (4, "done".into())]
    );
    assert_eq!(ids(db.events("d", 99, 100).expect("events")), vec![(4, "done".to_string())]);
    let first = db.events("d", 0, 1).expect("events").remove(0);
    assert_eq!((first.id, first.kind.as_str(), first.data.as_str()), (1, "status", sql::ACCEPTED));
    db.prune_progress("d").expect("prune");
    assert_eq!(
        ids(db.events("d", 0, 100).expect("events")),
        vec![(1, "status".to_string()), (4, "done".into())]
    );
    assert_eq!(db.append_event("d", "status", "{}").expect("event"), 5);
    // Deleting a job takes its events and the key that made it.
    db.delete("f").expect("delete");
    assert_eq!(db.idempotency("ann", "k", "2026-01-01T00:00:00Z").expect("key"), Some(key));
    db.delete("s").expect("delete the key's target");
    assert_eq!(db.idempotency("ann", "k", "2026-01-01T00:00:00Z").expect("key"), None);
    // A key older than the window is forgotten for good.
    let old = IdempotencyRow { key: "k2".into(), target: "g".into(), ..key_of_g() };
    db.insert_all(&[job("i")], None, Some(&old)).expect("insert");
    assert_eq!(db.idempotency("ann", "k2", "2027-01-01T00:00:00Z").expect("old key"), None);
    assert_eq!(db.idempotency("ann", "k2", "2026-01-01T00:00:00Z").expect("gone"), None);
    db.delete("d").expect("delete");
    assert!(db.get("d").expect("get").is_none());
    assert!(db.events("d", 0, 100).expect("events").is_empty());
}

fn key_of_g() -> IdempotencyRow {
    IdempotencyRow {
        owner: "ann".into(),
        key: "k".into(),
        fingerprint: "f".into(),
        kind: "job".into(),
        target: "g".into(),
        created: "2026-06-01T00:00:00Z".into(),
    }
}

/// After [`run`] and a reopening: what was stored is there.
pub(crate) fn reopened(db: &dyn JobStore) {
    assert_eq!(db.get("b").expect("get").expect("b").status, JobStatus::Successful);
    assert_eq!(db.tokens().expect("tokens").len(), 1);
    assert_eq!(db.shared_key(&[1; 32]).expect("key"), vec![7; 32]);
}

/// 40 jobs, 8 threads claiming at once: every job claimed exactly once.
pub(crate) fn concurrent_claims(db: &(dyn JobStore + Sync)) {
    // What earlier tests left queued is taken first.
    while db.claim("c", "t", i64::MAX).expect("claim").is_some() {}
    let ids: Vec<String> = (0..40).map(|k| format!("q{k:02}")).collect();
    let rows: Vec<JobRow> = ids.iter().map(|id| job(id)).collect();
    db.insert_all(&rows, None, None).expect("insert");
    let claimed: Vec<String> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..8)
            .map(|w| {
                s.spawn(move || {
                    let mut mine = Vec::new();
                    while let Some(j) = db.claim(&format!("c{w}"), "t", i64::MAX).expect("claim") {
                        mine.push(j.id);
                    }
                    mine
                })
            })
            .collect();
        hs.into_iter().flat_map(|h| h.join().expect("thread")).collect()
    });
    let mut sorted = claimed.clone();
    sorted.sort();
    assert_eq!(sorted, ids, "each job claimed once");
}
