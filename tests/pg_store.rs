//! The store's conformance suite, written once and run against both backends (`sqlite::*` on a temporary SQLite
//! file, `postgres::*` on a database of the throwaway PostgreSQL cluster, `tests/pg_support`): the status machine,
//! batched claims, cancel races, restart and rescue, fenced completion, idempotency, listing and deletion. Then the
//! tests of PostgreSQL alone: the cluster harness, migrations under the advisory lock, leases and heartbeats. The
//! suite runs a third time on PostgreSQL with a `file://` blob store (`postgres_blob::*`), and `blob_store::*`
//! tests the blob store's own rules.

mod pg_support;

/// Trajectory blobs in a `file://` blob store (`--blob-store`) on PostgreSQL.
#[path = "pg_store/blob_store.rs"]
mod blob_store;

use std::collections::HashSet;
use std::time::Duration;

use foftsim::store::backend::{Backend, Claim};
use foftsim::store::codec;
use foftsim::store::experiments::{CancelOutcome, DeleteOutcome};
use foftsim::store::pg::PgStore;
use foftsim::store::studies::{CancelStudy, DeleteStudy, NewChild, StudyState};
use foftsim::store::{ListFilter, NewExperiment, Status, StoreError};
use uuid::Uuid;

#[derive(Debug, Clone, Copy)]
enum Kind {
    Sqlite,
    Postgres,
    /// PostgreSQL with trajectories in a `file://` blob store (a temporary directory).
    PostgresBlob,
}

/// A store under test and what reopens it.
struct Db {
    backend: Backend,
    url: String,
    /// The `--blob-store` URL, for [`Kind::PostgresBlob`].
    blob_url: Option<String>,
    _dir: Option<tempfile::TempDir>,
}

impl Db {
    /// A fresh, empty store; `None` when PostgreSQL is missing outside CI (the test is skipped).
    async fn open(kind: Kind) -> Option<Self> {
        let (url, dir) = match kind {
            Kind::Sqlite => {
                let dir = tempfile::tempdir().expect("temporary directory");
                (format!("sqlite://{}", dir.path().join("conformance.db").display()), Some(dir))
            }
            Kind::Postgres => (pg_support::shared()?.fresh_database().await, None),
            Kind::PostgresBlob => {
                (pg_support::shared()?.fresh_database().await, Some(tempfile::tempdir().expect("temporary directory")))
            }
        };
        let blob_url = match kind {
            Kind::PostgresBlob => dir.as_ref().map(|d| format!("file://{}/blobs", d.path().display())),
            _ => None,
        };
        let backend = Backend::open(&url, blob_url.as_deref()).await.expect("connect");
        Some(Self { backend, url, blob_url, _dir: dir })
    }

    /// What a crash of every process using the store leaves: the connections dropped without finishing anything,
    /// `LEASE` elapsed, and the store opened again by a new process, which rescues.
    async fn crash_and_reopen(&mut self) {
        if let Backend::Postgres(p) = &self.backend {
            p.close().await;
        }
        tokio::time::sleep(LEASE + Duration::from_millis(50)).await;
        self.backend = Backend::open(&self.url, self.blob_url.as_deref()).await.expect("reopen");
    }
}

const WORKER: &str = "worker-a";
const LEASE: Duration = Duration::from_millis(150);

fn new_experiment(controller: &str, key: Option<&str>) -> NewExperiment {
    let id = Uuid::now_v7();
    NewExperiment {
        id,
        name: Some(format!("exp-{id}")),
        controller: controller.to_owned(),
        spec: format!(r#"{{"controller":{{"type":"{controller}"}},"id":"{id}"}}"#),
        idempotency_key: key.map(str::to_owned),
        request_hash: key.map(|k| format!("hash-of-{k}")),
        created_at: foftsim::store::now(),
    }
}

/// Ten rows of three columns in blocks of four rows (three blocks per column, the last one short).
fn sample_columns(seed: f64) -> Vec<(String, Vec<f64>)> {
    let t: Vec<f64> = (0..10).map(|i| f64::from(i) * 1e-3).collect();
    let q: Vec<f64> = t.iter().map(|t| (t + seed).sin()).collect();
    let w: Vec<f64> = vec![seed, -0.0, f64::MAX, 1e-300, -7.5, f64::MIN_POSITIVE, 3.0, 4.0, 5.0, 6.0];
    vec![("t".into(), t), ("q1".into(), q), ("weird".into(), w)]
}

fn bits(cols: &[(String, Vec<f64>)]) -> Vec<(String, Vec<u64>)> {
    cols.iter().map(|(n, c)| (n.clone(), c.iter().map(|v| v.to_bits()).collect())).collect()
}

async fn insert(db: &Db, controller: &str) -> Uuid {
    db.backend.insert_experiment(&new_experiment(controller, None)).await.expect("insert").id
}

async fn claim_all(db: &Db, n: u32) -> Vec<Claim> {
    db.backend.claim_batch(WORKER, n, LEASE, foftsim::store::now()).await.expect("claim")
}

async fn status(db: &Db, id: Uuid) -> Option<Status> {
    db.backend.status(id).await.expect("status")
}

async fn succeed(db: &Db, claim: &Claim, metrics: &str, seed: f64) -> bool {
    let enc = codec::encode_chunks(&sample_columns(seed), 4).expect("encode");
    db.backend.finish_succeeded(claim, metrics, Some(&enc), None, foftsim::store::now()).await.expect("finish")
}

// ---------------------------------------------------------------------------------------------------------------
// The conformance suite.

async fn status_machine(kind: Kind) {
    let Some(db) = Db::open(kind).await else { return };
    let new = new_experiment("foftntsm", None);
    let row = db.backend.insert_experiment(&new).await.expect("insert");
    assert_eq!((row.id, row.status, row.attempts, row.progress), (new.id, Status::Queued, 0, 0.0));
    assert_eq!((row.spec.as_str(), row.created_at, row.started_at), (new.spec.as_str(), new.created_at, None));
    assert_eq!(db.backend.get_experiment(new.id).await.expect("get"), Some(row.clone()));

    let claims = claim_all(&db, 10).await;
    assert_eq!(claims, vec![Claim { id: new.id, spec: new.spec.clone(), attempt: 1 }]);
    let running = db.backend.get_experiment(new.id).await.expect("get").expect("row");
    assert_eq!((running.status, running.attempts), (Status::Running, 1));
    assert!(running.started_at.is_some());
    assert!(claim_all(&db, 10).await.is_empty(), "a running row is not claimed again");
    assert!(db.backend.set_progress(&claims[0], 0.5).await.expect("progress"));
    assert_eq!(db.backend.get_experiment(new.id).await.expect("get").expect("row").progress, 0.5);

    assert!(succeed(&db, &claims[0], r#"{"iae":1.5}"#, 0.1).await);
    let done = db.backend.get_experiment(new.id).await.expect("get").expect("row");
    assert_eq!((done.status, done.progress, done.metrics.as_deref()), (Status::Succeeded, 1.0, Some(r#"{"iae":1.5}"#)));
    assert!(done.finished_at.is_some());
    let stored = db.backend.trajectory_columns(new.id).await.expect("read").expect("stored");
    assert_eq!(bits(&stored), bits(&sample_columns(0.1)), "the trajectory reads back bit for bit");

    // A final row stays final.
    assert!(!succeed(&db, &claims[0], r#"{"iae":9}"#, 0.9).await, "a second completion is refused");
    let now = foftsim::store::now();
    assert!(!db.backend.finish_failed(&claims[0], "late", None, now).await.expect("fail"));
    assert_eq!(db.backend.cancel(new.id, now).await.expect("cancel"), CancelOutcome::AlreadyFinal(Status::Succeeded));
    assert_eq!(
        db.backend.get_experiment(new.id).await.expect("get").expect("row").metrics.as_deref(),
        Some(r#"{"iae":1.5}"#)
    );

    // queued → running → failed, with the reason and the simulated time.
    let b = insert(&db, "foftntsm").await;
    let claim_b = claim_all(&db, 1).await.pop().expect("claimed b");
    assert!(db.backend.finish_failed(&claim_b, "diverged", Some(0.25), now).await.expect("fail"));
    let failed = db.backend.get_experiment(b).await.expect("get").expect("row");
    assert_eq!(
        (failed.status, failed.error_message.as_deref(), failed.error_sim_time),
        (Status::Failed, Some("diverged"), Some(0.25))
    );
    assert!(!succeed(&db, &claim_b, "{}", 0.0).await);
    assert!(db.backend.trajectory_columns(b).await.expect("read").is_none());
    assert_eq!(db.backend.status(Uuid::now_v7()).await.expect("status"), None);
}

async fn batched_claims_are_disjoint(kind: Kind) {
    let Some(db) = Db::open(kind).await else { return };
    let mut ids = Vec::new();
    for _ in 0..30 {
        ids.push(insert(&db, "foftntsm").await);
    }
    // A batch is the oldest rows.
    let first = claim_all(&db, 3).await;
    assert_eq!(first.iter().map(|c| c.id).collect::<Vec<_>>(), ids[..3].to_vec());
    // Claimers at once get disjoint batches that together take every row once.
    let claimer = |name: &'static str| {
        let backend = db.backend.clone();
        tokio::spawn(async move {
            let mut got = Vec::new();
            loop {
                let batch = backend.claim_batch(name, 4, LEASE, foftsim::store::now()).await.expect("claim");
                if batch.is_empty() {
                    return got;
                }
                assert!(batch.len() <= 4);
                got.extend(batch);
            }
        })
    };
    let (a, b, c) = (claimer("w1"), claimer("w2"), claimer("w3"));
    let mut all: Vec<Claim> = first;
    for h in [a, b, c] {
        all.extend(h.await.expect("claimer"));
    }
    let unique: HashSet<Uuid> = all.iter().map(|c| c.id).collect();
    assert_eq!(all.len(), 30, "every row claimed once");
    assert_eq!(unique, ids.iter().copied().collect::<HashSet<_>>());
    assert!(all.iter().all(|c| c.attempt == 1));
    for id in ids {
        assert_eq!(status(&db, id).await, Some(Status::Running));
    }
}

async fn cancel_races(kind: Kind) {
    let Some(db) = Db::open(kind).await else { return };
    let now = foftsim::store::now();
    // Queued: cancelled, and never claimed.
    let q = insert(&db, "foftntsm").await;
    assert_eq!(db.backend.cancel(q, now).await.expect("cancel"), CancelOutcome::Cancelled { was: Status::Queued });
    assert!(claim_all(&db, 10).await.is_empty());
    // Running: cancelled; the worker's result, heartbeat and progress are refused.
    let r = insert(&db, "foftntsm").await;
    let claim = claim_all(&db, 1).await.pop().expect("claimed");
    assert_eq!(db.backend.cancel(r, now).await.expect("cancel"), CancelOutcome::Cancelled { was: Status::Running });
    assert!(!db.backend.heartbeat(&claim, WORKER, LEASE).await.expect("heartbeat"));
    assert!(!db.backend.set_progress(&claim, 0.7).await.expect("progress"));
    assert!(!succeed(&db, &claim, "{}", 0.0).await);
    db.backend.set_cancel_time(r, 0.125).await.expect("cancel time");
    let row = db.backend.get_experiment(r).await.expect("get").expect("row");
    assert_eq!(
        (row.status, row.metrics, row.error_message.as_deref(), row.error_sim_time),
        (Status::Cancelled, None, Some("cancelled by request"), Some(0.125))
    );
    assert!(db.backend.trajectory_columns(r).await.expect("read").is_none(), "no result of a cancelled run");
    assert_eq!(db.backend.cancel(Uuid::now_v7(), now).await.expect("cancel"), CancelOutcome::NotFound);
    assert_eq!(db.backend.cancel(r, now).await.expect("cancel"), CancelOutcome::AlreadyFinal(Status::Cancelled));

    // A cancel and a completion at once: exactly one wins, and the row says which.
    for _ in 0..12 {
        let id = insert(&db, "foftntsm").await;
        let claim = claim_all(&db, 1).await.pop().expect("claimed");
        let (b1, b2) = (db.backend.clone(), db.backend.clone());
        let finish = tokio::spawn(async move {
            let enc = codec::encode_chunks(&sample_columns(0.3), 4).expect("encode");
            b1.finish_succeeded(&claim, "{}", Some(&enc), None, foftsim::store::now()).await.expect("finish")
        });
        let cancel = tokio::spawn(async move { b2.cancel(id, foftsim::store::now()).await.expect("cancel") });
        let (finished, cancelled) = (finish.await.expect("task"), cancel.await.expect("task"));
        let row = db.backend.get_experiment(id).await.expect("get").expect("row");
        let stored = db.backend.trajectory_columns(id).await.expect("read");
        match cancelled {
            CancelOutcome::Cancelled { was: Status::Running } => {
                assert!(!finished, "both won");
                assert_eq!(row.status, Status::Cancelled);
                assert!(stored.is_none() && row.metrics.is_none());
            }
            CancelOutcome::AlreadyFinal(Status::Succeeded) => {
                assert!(finished);
                assert_eq!(row.status, Status::Succeeded);
                assert!(stored.is_some());
            }
            other => panic!("unexpected cancel outcome {other:?}"),
        }
    }
}

async fn restart_rescues_running_rows(kind: Kind) {
    let Some(mut db) = Db::open(kind).await else { return };
    let ids = [insert(&db, "foftntsm").await, insert(&db, "foftntsm").await, insert(&db, "foftntsm").await];
    let done = insert(&db, "foftntsm").await;
    let claims = claim_all(&db, 10).await;
    assert_eq!(claims.len(), 4);
    assert!(succeed(&db, &claims[3], r#"{"kept":true}"#, 0.4).await);
    db.crash_and_reopen().await;

    let rescued = db.backend.rescue(2, foftsim::store::now()).await.expect("rescue");
    assert_eq!((rescued.requeued, rescued.failed), (3, 0));
    for id in ids {
        let row = db.backend.get_experiment(id).await.expect("get").expect("row");
        assert_eq!((row.status, row.attempts, row.started_at), (Status::Queued, 1, None), "the attempt stays counted");
    }
    let kept = db.backend.get_experiment(done).await.expect("get").expect("row");
    assert_eq!(
        (kept.status, kept.metrics.as_deref()),
        (Status::Succeeded, Some(r#"{"kept":true}"#)),
        "a finished result survives"
    );
    assert_eq!(
        bits(&db.backend.trajectory_columns(done).await.expect("read").expect("kept")),
        bits(&sample_columns(0.4))
    );

    let again = claim_all(&db, 10).await;
    assert_eq!(
        again.iter().map(|c| (c.id, c.attempt)).collect::<Vec<_>>(),
        ids.iter().map(|&i| (i, 2)).collect::<Vec<_>>()
    );
    // The second crash uses up the two attempts: failed with the reason, nothing left running.
    db.crash_and_reopen().await;
    let rescued = db.backend.rescue(2, foftsim::store::now()).await.expect("rescue");
    assert_eq!((rescued.requeued, rescued.failed), (0, 3));
    for id in ids {
        let row = db.backend.get_experiment(id).await.expect("get").expect("row");
        assert_eq!(row.status, Status::Failed);
        let msg = row.error_message.expect("a reason");
        assert!(msg.starts_with("interrupted") && msg.contains("2 times"), "{msg}");
    }
    let running = ListFilter { status: Some(Status::Running), limit: 100, ..ListFilter::default() };
    assert!(db.backend.list_experiments(&running).await.expect("list").is_empty());
}

async fn fenced_completion(kind: Kind) {
    let Some(mut db) = Db::open(kind).await else { return };
    let id = insert(&db, "foftntsm").await;
    let first = claim_all(&db, 1).await.pop().expect("claimed");
    db.crash_and_reopen().await;
    assert_eq!(db.backend.rescue(5, foftsim::store::now()).await.expect("rescue").requeued, 1);
    let second = claim_all(&db, 1).await.pop().expect("claimed again");
    assert_eq!((first.attempt, second.attempt), (1, 2));

    // The first attempt lost its claim: it can write nothing, before or after the second commits.
    assert!(!db.backend.heartbeat(&first, WORKER, LEASE).await.expect("heartbeat"));
    assert!(!db.backend.set_progress(&first, 0.9).await.expect("progress"));
    assert!(!succeed(&db, &first, r#"{"attempt":1}"#, 1.0).await);
    assert!(!db.backend.finish_failed(&first, "stale", None, foftsim::store::now()).await.expect("fail"));
    assert_eq!(status(&db, id).await, Some(Status::Running));
    assert!(succeed(&db, &second, r#"{"attempt":2}"#, 2.0).await);
    assert!(!succeed(&db, &first, r#"{"attempt":1}"#, 1.0).await);
    let row = db.backend.get_experiment(id).await.expect("get").expect("row");
    assert_eq!((row.status, row.metrics.as_deref()), (Status::Succeeded, Some(r#"{"attempt":2}"#)));
    assert_eq!(
        bits(&db.backend.trajectory_columns(id).await.expect("read").expect("stored")),
        bits(&sample_columns(2.0))
    );
}

async fn idempotency_keys(kind: Kind) {
    let Some(db) = Db::open(kind).await else { return };
    let first = new_experiment("foftntsm", Some("key-1"));
    let row = db.backend.insert_experiment(&first).await.expect("insert");
    let again = new_experiment("nftsmc", Some("key-1"));
    assert!(matches!(db.backend.insert_experiment(&again).await, Err(StoreError::Duplicate)));
    assert_eq!(db.backend.get_experiment(again.id).await.expect("get"), None, "nothing stored by the duplicate");
    let (found, hash) = db.backend.find_by_idempotency_key("key-1").await.expect("find").expect("found");
    assert_eq!((found, hash.as_deref()), (row, Some("hash-of-key-1")));
    assert!(db.backend.find_by_idempotency_key("key-2").await.expect("find").is_none());
    // Without a key, any number of rows.
    insert(&db, "foftntsm").await;
    insert(&db, "foftntsm").await;
    let all = db.backend.list_experiments(&ListFilter { limit: 100, ..ListFilter::default() }).await.expect("list");
    assert_eq!(all.len(), 3);
}

async fn listing(kind: Kind) {
    let Some(db) = Db::open(kind).await else { return };
    let mut ids = Vec::new();
    for k in 0..7 {
        ids.push(insert(&db, if k % 2 == 0 { "foftntsm" } else { "nftsmc" }).await);
    }
    let now = foftsim::store::now();
    db.backend.cancel(ids[1], now).await.expect("cancel");
    db.backend.cancel(ids[4], now).await.expect("cancel");
    // Pages of three, newest first, the cursor the last id of a page.
    let mut pages = Vec::new();
    let mut before = None;
    loop {
        let page =
            db.backend.list_experiments(&ListFilter { before, limit: 3, ..ListFilter::default() }).await.expect("list");
        if page.is_empty() {
            break;
        }
        before = page.last().map(|r| r.id);
        pages.push(page.iter().map(|r| r.id).collect::<Vec<_>>());
    }
    let mut newest_first = ids.clone();
    newest_first.reverse();
    assert_eq!(pages.iter().map(Vec::len).collect::<Vec<_>>(), vec![3, 3, 1]);
    assert_eq!(pages.concat(), newest_first);
    let of = |filter: ListFilter| {
        let backend = db.backend.clone();
        async move { backend.list_experiments(&filter).await.expect("list").into_iter().map(|r| r.id).collect::<Vec<_>>() }
    };
    assert_eq!(
        of(ListFilter { status: Some(Status::Cancelled), limit: 10, ..ListFilter::default() }).await,
        vec![ids[4], ids[1]]
    );
    assert_eq!(
        of(ListFilter { controller: Some("nftsmc".into()), limit: 10, ..ListFilter::default() }).await,
        vec![ids[5], ids[3], ids[1]]
    );
    assert_eq!(
        of(ListFilter {
            status: Some(Status::Queued),
            controller: Some("foftntsm".into()),
            limit: 2,
            ..ListFilter::default()
        })
        .await,
        vec![ids[6], ids[2]]
    );
    assert!(of(ListFilter { study: Some(Uuid::now_v7()), limit: 10, ..ListFilter::default() }).await.is_empty());
}

async fn deletion(kind: Kind) {
    let Some(db) = Db::open(kind).await else { return };
    let queued = insert(&db, "foftntsm").await;
    assert_eq!(db.backend.delete_experiment(queued).await.expect("delete"), DeleteOutcome::NotFinal(Status::Queued));
    let claim = claim_all(&db, 1).await.pop().expect("claimed");
    assert_eq!(db.backend.delete_experiment(queued).await.expect("delete"), DeleteOutcome::NotFinal(Status::Running));
    assert!(succeed(&db, &claim, "{}", 0.5).await);
    let other = insert(&db, "foftntsm").await;
    assert_eq!(db.backend.delete_experiment(queued).await.expect("delete"), DeleteOutcome::Deleted);
    assert_eq!(db.backend.get_experiment(queued).await.expect("get"), None);
    assert!(db.backend.trajectory_columns(queued).await.expect("read").is_none(), "the trajectory went with it");
    assert_eq!(db.backend.delete_experiment(queued).await.expect("delete"), DeleteOutcome::NotFound);
    assert!(!succeed(&db, &claim, "{}", 0.5).await, "a deleted row takes no result");
    assert_eq!(status(&db, other).await, Some(Status::Queued), "other rows untouched");
}

async fn studies(kind: Kind) {
    let Some(db) = Db::open(kind).await else { return };
    let now = foftsim::store::now();
    let sid = Uuid::now_v7();
    db.backend.insert_study(sid, Some("sweep"), r#"{"base":{}}"#, 5, now).await.expect("insert study");
    let children: Vec<NewChild> = (0..5u64)
        .map(|k| NewChild {
            id: Uuid::now_v7(),
            name: Some(format!("child-{k}")),
            controller: "foftntsm".into(),
            spec: format!(r#"{{"k":{k}}}"#),
            cell: k / 2,
            variant: u32::try_from(k % 2).expect("small"),
            replicate: 7,
            keep_trajectory: k == 0,
        })
        .collect();
    let ids: Vec<Uuid> = children.iter().map(|c| c.id).collect();
    // Batches advance `expanded` exactly once each: a replayed or skipped batch is refused, nothing written.
    assert!(db.backend.insert_children(sid, 0, &children[..3], now).await.expect("batch"));
    assert!(!db.backend.insert_children(sid, 0, &children[..3], now).await.expect("replay"));
    assert!(!db.backend.insert_children(sid, 4, &children[4..], now).await.expect("gap"));
    assert!(db.backend.insert_children(sid, 3, &children[3..], now).await.expect("batch"));
    let study = db.backend.get_study(sid).await.expect("get").expect("study");
    assert_eq!(
        (study.status, study.total, study.expanded, study.name.as_deref()),
        (StudyState::Active, 5, 5, Some("sweep"))
    );
    let in_study = ListFilter { study: Some(sid), limit: 10, ..ListFilter::default() };
    let mut listed: Vec<Uuid> =
        db.backend.list_experiments(&in_study).await.expect("list").iter().map(|r| r.id).collect();
    listed.reverse();
    assert_eq!(listed, ids);

    // A single submission queued after the children is claimed before them; then the children, oldest first.
    let single = insert(&db, "foftntsm").await;
    assert_eq!(claim_all(&db, 1).await.iter().map(|c| c.id).collect::<Vec<_>>(), vec![single]);
    let running = claim_all(&db, 2).await;
    assert_eq!(running.iter().map(|c| c.id).collect::<Vec<_>>(), ids[..2].to_vec());
    assert_eq!(running[0].spec, r#"{"k":0}"#);
    assert_eq!(db.backend.study_of(ids[0]).await.expect("study of"), Some(sid));
    assert_eq!(db.backend.study_of(single).await.expect("study of"), None);
    let counts = db.backend.study_counts(sid).await.expect("counts");
    assert_eq!((counts.queued, counts.running, counts.finished()), (3, 2, 0));

    // An active study is not deleted; cancelling it cancels every open child and names the running ones.
    assert_eq!(db.backend.delete_study(sid).await.expect("delete"), DeleteStudy::NotFinal(StudyState::Active));
    assert_eq!(
        db.backend.cancel_study(sid, now).await.expect("cancel"),
        CancelStudy::Cancelled { running: ids[..2].to_vec() }
    );
    assert_eq!(db.backend.study_counts(sid).await.expect("counts").cancelled, 5);
    assert_eq!(db.backend.get_study(sid).await.expect("get").expect("study").status, StudyState::Cancelled);
    assert!(!succeed(&db, &running[0], "{}", 0.0).await, "a cancelled child takes no result");
    assert!(claim_all(&db, 10).await.is_empty());
    assert_eq!(
        db.backend.cancel_study(sid, now).await.expect("cancel"),
        CancelStudy::AlreadyFinal(StudyState::Cancelled)
    );

    assert_eq!(db.backend.delete_study(sid).await.expect("delete"), DeleteStudy::Deleted);
    assert_eq!(db.backend.get_study(sid).await.expect("get"), None);
    for id in ids {
        assert_eq!(db.backend.get_experiment(id).await.expect("get"), None, "children go with their study");
    }
    assert_eq!(status(&db, single).await, Some(Status::Running), "other rows untouched");
    assert_eq!(db.backend.delete_study(sid).await.expect("delete"), DeleteStudy::NotFound);
    assert_eq!(db.backend.cancel_study(sid, now).await.expect("cancel"), CancelStudy::NotFound);
}

macro_rules! conformance {
    ($($test:ident),* $(,)?) => {
        mod sqlite {
            $(#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn $test() {
                super::$test(super::Kind::Sqlite).await
            })*
        }
        mod postgres {
            $(#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn $test() {
                super::$test(super::Kind::Postgres).await
            })*
        }
        mod postgres_blob {
            $(#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn $test() {
                super::$test(super::Kind::PostgresBlob).await
            })*
        }
    };
}

conformance!(
    status_machine,
    batched_claims_are_disjoint,
    cancel_races,
    restart_rescues_running_rows,
    fenced_completion,
    idempotency_keys,
    listing,
    deletion,
    studies,
);

// ---------------------------------------------------------------------------------------------------------------
// PostgreSQL alone.

/// The cluster listens on its socket only, and is stopped and removed when dropped, also by a panicking test.
#[tokio::test]
async fn throwaway_cluster_is_socket_only_and_removed_after_a_panic() {
    let Some(cluster) = pg_support::own() else { return };
    let dir = cluster.socket_dir().to_path_buf();
    let pid = cluster.server_pid().expect("a running postmaster");
    let url = cluster.url("postgres");
    let pool = sqlx_postgres::PgPool::connect(&url).await.expect("connect through the socket");
    let listen: String = sqlx::query_scalar("SHOW listen_addresses").fetch_one(&pool).await.expect("show");
    let sockets: String = sqlx::query_scalar("SHOW unix_socket_directories").fetch_one(&pool).await.expect("show");
    assert_eq!((listen.as_str(), sockets.as_str()), ("", dir.to_str().expect("utf-8")));
    pool.close().await;
    assert!(dir.join(".s.PGSQL.5432").exists());

    let panicked = std::thread::spawn(move || {
        let _cluster = cluster;
        panic!("a test failing while it holds the cluster");
    })
    .join();
    assert!(panicked.is_err());
    assert!(!dir.exists(), "{} left behind", dir.display());
    // The postmaster may take a moment to exit after removing its pid file (which `pg_ctl stop -w` waits for).
    let alive = || {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .is_ok_and(|stat| stat.rsplit(')').next().and_then(|rest| rest.split_whitespace().next()) != Some("Z"))
    };
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while alive() && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!alive(), "postmaster {pid} still running");
}

/// Processes that start at once migrate the database once: the others wait for the advisory lock, then find the
/// migrations applied.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_first_starts_migrate_once() {
    let Some(cluster) = pg_support::shared() else { return };
    let url = cluster.fresh_database().await;
    let starts: Vec<_> = (0..6)
        .map(|_| {
            tokio::spawn({
                let url = url.clone();
                async move { PgStore::connect(&url).await }
            })
        })
        .collect();
    let mut stores = Vec::new();
    for s in starts {
        stores.push(s.await.expect("task").expect("every start succeeds"));
    }
    let applied: Vec<(i64, bool)> = sqlx::query_as("SELECT version, success FROM _sqlx_migrations ORDER BY version")
        .fetch_all(stores[0].pool())
        .await
        .expect("read migrations");
    let all: Vec<(i64, bool)> = foftsim::store::pg::MIGRATOR.iter().map(|m| (m.version, true)).collect();
    assert_eq!(applied, all);
    stores[0].readiness().await.expect("ready");
    // A second start of a migrated database is a no-op, and the checksums match.
    PgStore::connect(&url).await.expect("restart");
}

/// A lease held and renewed is not rescued; one that lapses is, and then the old holder's heartbeat fails.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn leases_heartbeats_and_rescue() {
    let Some(cluster) = pg_support::shared() else { return };
    let store = PgStore::connect(&cluster.fresh_database().await).await.expect("connect");
    let id = store.insert_experiment(&new_experiment("foftntsm", None)).await.expect("insert").id;
    let long = Duration::from_secs(30);
    let claim = store.claim_batch("w1", 5, long, foftsim::store::now()).await.expect("claim").pop().expect("claimed");
    let (holder, expires): (Option<String>, Option<chrono::DateTime<chrono::Utc>>) =
        sqlx::query_as("SELECT worker, lease_expires_at FROM experiments WHERE id = $1")
            .bind(id)
            .fetch_one(store.pool())
            .await
            .expect("lease");
    assert_eq!(holder.as_deref(), Some("w1"));
    let left = expires.expect("a lease") - chrono::Utc::now();
    assert!(left > chrono::TimeDelta::seconds(20) && left <= chrono::TimeDelta::seconds(31), "{left}");
    assert_eq!(store.rescue(3, foftsim::store::now()).await.expect("rescue").requeued, 0, "a live lease stays");
    assert!(!store.heartbeat(&claim, "w2", long).await.expect("heartbeat"), "another worker cannot renew it");
    assert!(store.heartbeat(&claim, "w1", Duration::ZERO).await.expect("heartbeat"));
    tokio::time::sleep(Duration::from_millis(20)).await;
    assert_eq!(store.rescue(3, foftsim::store::now()).await.expect("rescue").requeued, 1);
    assert!(!store.heartbeat(&claim, "w1", long).await.expect("heartbeat"), "the rescued claim is lost");
    let row = store.get_experiment(id).await.expect("get").expect("row");
    assert_eq!((row.status, row.attempts), (Status::Queued, 1));
    let (holder, expires): (Option<String>, Option<chrono::DateTime<chrono::Utc>>) =
        sqlx::query_as("SELECT worker, lease_expires_at FROM experiments WHERE id = $1")
            .bind(id)
            .fetch_one(store.pool())
            .await
            .expect("lease");
    assert_eq!((holder, expires), (None, None));
}
