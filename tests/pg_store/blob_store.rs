//! Trajectory blobs in a `file://` blob store on a database of the throwaway cluster: where a result goes, what a
//! fenced-out writer and a delete leave behind, the orphan sweep, and a damaged blob.

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use foftsim::store::backend::{Backend, Claim};
use foftsim::store::blob::{self, BlobStore};
use foftsim::store::codec;
use foftsim::store::pg::{DEFAULT_ORPHAN_GRACE, Swept, WHOLE_BLOB_MAX};
use foftsim::store::studies::{CancelStudy, DeleteStudy, NewChild};
use foftsim::store::trajectories::ResultRead;
use foftsim::store::{StoreError, experiments::DeleteOutcome};
use uuid::Uuid;

use super::{LEASE, WORKER, bits, new_experiment, sample_columns};

struct BlobDb {
    backend: Backend,
    url: String,
    blob_url: String,
    root: PathBuf,
    _dir: tempfile::TempDir,
}

/// A fresh database with a fresh blob directory; `None` when PostgreSQL is missing outside CI.
async fn open() -> Option<BlobDb> {
    let url = super::pg_support::shared()?.fresh_database().await;
    let dir = tempfile::tempdir().expect("temporary directory");
    let root = dir.path().join("blobs");
    let blob_url = format!("file://{}", root.display());
    let backend = Backend::open(&url, Some(&blob_url)).await.expect("open with a blob store");
    Some(BlobDb { backend, url, blob_url, root, _dir: dir })
}

/// Every file under `root`, as paths relative to it, sorted.
fn files(root: &Path) -> Vec<String> {
    fn walk(dir: &Path, root: &Path, out: &mut Vec<String>) {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, root, out);
            } else {
                out.push(path.strip_prefix(root).expect("under root").to_string_lossy().into_owned());
            }
        }
    }
    let mut out = vec![];
    walk(root, root, &mut out);
    out.sort();
    out
}

async fn claim(db: &BlobDb) -> Claim {
    db.backend.claim_batch(WORKER, 1, LEASE, foftsim::store::now()).await.expect("claim").pop().expect("claimed")
}

async fn succeed(db: &BlobDb, claim: &Claim, columns: &[(String, Vec<f64>)], chunk_rows: usize) -> bool {
    let enc = codec::encode_chunks(columns, chunk_rows).expect("encode");
    db.backend.finish_succeeded(claim, "{}", Some(&enc), None, foftsim::store::now()).await.expect("finish")
}

/// What the `trajectories` row of `id` records: blob key, size, SHA-256, bytes of `data`, blocks in the database.
async fn row_of(db: &BlobDb, id: Uuid) -> (Option<String>, Option<i64>, Option<Vec<u8>>, i32, i64) {
    let Backend::Postgres(p) = &db.backend else { panic!("PostgreSQL") };
    sqlx::query_as(
        "SELECT blob_key, blob_size, blob_sha256, octet_length(data), \
         (SELECT count(*) FROM trajectory_chunks c WHERE c.experiment_id = t.experiment_id) \
         FROM trajectories t WHERE experiment_id = $1",
    )
    .bind(id)
    .fetch_one(p.pool())
    .await
    .expect("the trajectory row")
}

fn set_age(path: &Path, age: Duration) {
    let file = std::fs::File::options().write(true).open(path).expect("open the blob file");
    file.set_modified(SystemTime::now() - age).expect("set its mtime");
}

/// Columns of incompressible values: `rows` of each, so that the blob is larger than `WHOLE_BLOB_MAX`.
fn noisy_columns(rows: usize) -> Vec<(String, Vec<f64>)> {
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        f64::from_bits(x & !(0x7ff << 52) | (0x3ff << 52))
    };
    (0..3).map(|k| (format!("c{k}"), (0..rows).map(|_| next()).collect())).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_result_goes_to_the_blob_store_and_reads_back_bit_for_bit() {
    let Some(db) = open().await else { return };
    let id = db.backend.insert_experiment(&new_experiment("foftntsm", None)).await.expect("insert").id;
    let c = claim(&db).await;
    assert!(succeed(&db, &c, &sample_columns(0.25), 4).await);

    // One object, under the key the row records, of the size and SHA-256 it records; no blocks in the database.
    let (key, size, sha, data_bytes, db_blocks) = row_of(&db, id).await;
    let key = key.expect("a blob key");
    assert_eq!(files(&db.root), vec![key.clone()]);
    assert!(key.starts_with(&format!("trajectories/{id}/1.")), "{key}");
    let bytes = std::fs::read(db.root.join(&key)).expect("the blob file");
    assert_eq!((size, sha.as_deref()), (Some(bytes.len() as i64), Some(&blob::sha256(&bytes)[..])));
    assert_eq!((data_bytes, db_blocks), (0, 0));
    let enc = codec::encode_chunks(&sample_columns(0.25), 4).expect("encode");
    assert_eq!(bytes, enc.chunks.concat(), "the blob is the blocks end to end");

    assert_eq!(
        bits(&db.backend.trajectory_columns(id).await.expect("read").expect("stored")),
        bits(&sample_columns(0.25))
    );
    // The streaming reader (what `GET …/trajectory` uses) gives the same blocks.
    let ResultRead::Found(stored, mut reader) = db.backend.get_result(id).await.expect("result") else {
        panic!("found")
    };
    assert_eq!((stored.row_count, stored.block_rows()), (10, Some(4)));
    for (k, (_, col)) in sample_columns(0.25).iter().enumerate() {
        let mut back = vec![];
        for b in 0..3 {
            back.extend(reader.block(k, b, (10 - b * 4).min(4)).await.expect("block").expect("stored"));
        }
        assert_eq!(
            back.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            col.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }

    // A result larger than WHOLE_BLOB_MAX is checked as a stream and read block by block by byte ranges.
    let big = db.backend.insert_experiment(&new_experiment("foftntsm", None)).await.expect("insert").id;
    let c = claim(&db).await;
    let noisy = noisy_columns(1_000_000);
    assert!(succeed(&db, &c, &noisy, codec::CHUNK_ROWS).await);
    let (_, size, ..) = row_of(&db, big).await;
    assert!(size.expect("size") as u64 > WHOLE_BLOB_MAX, "{size:?}");
    assert_eq!(bits(&db.backend.trajectory_columns(big).await.expect("read").expect("stored")), bits(&noisy));

    // A process without the blob store cannot read it, and says so.
    let plain = Backend::connect(&db.url).await.expect("connect");
    let err = plain.trajectory_columns(id).await.expect_err("no blob store");
    assert!(matches!(err, StoreError::DamagedResult { experiment, .. } if experiment == id), "{err}");
    assert!(err.to_string().contains("without --blob-store"), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fenced_out_writer_leaves_no_blob() {
    let Some(db) = open().await else { return };
    let id = db.backend.insert_experiment(&new_experiment("foftntsm", None)).await.expect("insert").id;
    let first = claim(&db).await;
    tokio::time::sleep(LEASE + Duration::from_millis(50)).await;
    assert_eq!(db.backend.rescue(5, foftsim::store::now()).await.expect("rescue").requeued, 1);
    let second = claim(&db).await;
    assert_eq!((first.attempt, second.attempt), (1, 2));

    // The first attempt's blob is written, its commit refused, and its blob deleted at once.
    assert!(!succeed(&db, &first, &sample_columns(1.0), 4).await);
    assert_eq!(files(&db.root), Vec::<String>::new(), "the lost lease left a blob");
    assert!(succeed(&db, &second, &sample_columns(2.0), 4).await);
    let key = row_of(&db, id).await.0.expect("a blob key");
    assert!(key.starts_with(&format!("trajectories/{id}/2.")), "{key}");
    assert_eq!(files(&db.root), vec![key.clone()]);
    // Late again, after the second committed: still nothing of its own left, and the second's blob untouched.
    assert!(!succeed(&db, &first, &sample_columns(1.0), 4).await);
    assert_eq!(files(&db.root), vec![key.clone()]);
    // A retried commit whose first try did commit (its answer lost) writes the same key, is refused by the fence,
    // and must not delete the blob its first try committed.
    assert!(!succeed(&db, &second, &sample_columns(2.0), 4).await);
    assert_eq!(files(&db.root), vec![key]);
    assert_eq!(
        bits(&db.backend.trajectory_columns(id).await.expect("read").expect("stored")),
        bits(&sample_columns(2.0))
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn deleting_an_experiment_or_a_study_deletes_its_blobs() {
    let Some(db) = open().await else { return };
    let id = db.backend.insert_experiment(&new_experiment("foftntsm", None)).await.expect("insert").id;
    let keep = db.backend.insert_experiment(&new_experiment("foftntsm", None)).await.expect("insert").id;
    for _ in 0..2 {
        let c = claim(&db).await;
        assert!(succeed(&db, &c, &sample_columns(0.5), 4).await);
    }
    assert_eq!(files(&db.root).len(), 2);
    assert_eq!(db.backend.delete_experiment(id).await.expect("delete"), DeleteOutcome::Deleted);
    let left = files(&db.root);
    assert_eq!(left.len(), 1);
    assert!(left[0].starts_with(&format!("trajectories/{keep}/")), "{left:?}");

    let now = foftsim::store::now();
    let sid = Uuid::now_v7();
    db.backend.insert_study(sid, None, r#"{"base":{}}"#, 3, now).await.expect("insert study");
    let children: Vec<NewChild> = (0..3u64)
        .map(|k| NewChild {
            id: Uuid::now_v7(),
            name: None,
            controller: "foftntsm".into(),
            spec: format!(r#"{{"k":{k}}}"#),
            cell: k,
            variant: 0,
            replicate: 0,
            keep_trajectory: true,
        })
        .collect();
    assert!(db.backend.insert_children(sid, 0, &children, now).await.expect("children"));
    for _ in 0..2 {
        let c = claim(&db).await;
        assert!(succeed(&db, &c, &sample_columns(0.75), 4).await);
    }
    assert_eq!(files(&db.root).len(), 3);
    assert!(matches!(db.backend.cancel_study(sid, now).await.expect("cancel"), CancelStudy::Cancelled { .. }));
    assert_eq!(db.backend.delete_study(sid).await.expect("delete"), DeleteStudy::Deleted);
    assert_eq!(files(&db.root), left, "the children's blobs went with the study");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_sweep_deletes_old_orphans_and_nothing_else() {
    let Some(db) = open().await else { return };
    let id = db.backend.insert_experiment(&new_experiment("foftntsm", None)).await.expect("insert").id;
    let c = claim(&db).await;
    assert!(succeed(&db, &c, &sample_columns(0.5), 4).await);
    let referenced = row_of(&db, id).await.0.expect("a blob key");

    // A writer that died between its put and its commit leaves an orphan; another is still in flight (fresh).
    let store = BlobStore::from_url(&db.blob_url).expect("blob store");
    let old_orphan = BlobStore::trajectory_key(Uuid::now_v7(), 1, &blob::sha256(b"old"));
    let fresh_orphan = BlobStore::trajectory_key(Uuid::now_v7(), 1, &blob::sha256(b"fresh"));
    store.put(&old_orphan, "old".into()).await.expect("put");
    store.put(&fresh_orphan, "fresh".into()).await.expect("put");
    store.put("elsewhere/not-ours", "x".into()).await.expect("put");
    let two_hours = Duration::from_secs(7200);
    for key in [&referenced, &old_orphan, &"elsewhere/not-ours".to_owned()] {
        set_age(&db.root.join(key), two_hours);
    }

    assert_eq!(db.backend.sweep_orphan_blobs(DEFAULT_ORPHAN_GRACE).await.expect("sweep"), Swept { old: 2, deleted: 1 });
    let mut want = vec!["elsewhere/not-ours".to_owned(), fresh_orphan.clone(), referenced.clone()];
    want.sort();
    assert_eq!(files(&db.root), want, "only the old orphan is swept");
    assert_eq!(
        bits(&db.backend.trajectory_columns(id).await.expect("read").expect("stored")),
        bits(&sample_columns(0.5))
    );
    // Once past the grace, the other orphan goes too; a referenced blob never does.
    assert_eq!(db.backend.sweep_orphan_blobs(Duration::ZERO).await.expect("sweep"), Swept { old: 2, deleted: 1 });
    assert_eq!(files(&db.root), vec!["elsewhere/not-ours".to_owned(), referenced]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_damaged_blob_is_an_error_that_names_the_experiment() {
    let Some(db) = open().await else { return };
    let id = db.backend.insert_experiment(&new_experiment("foftntsm", None)).await.expect("insert").id;
    let c = claim(&db).await;
    assert!(succeed(&db, &c, &sample_columns(0.5), 4).await);
    let path = db.root.join(row_of(&db, id).await.0.expect("a blob key"));
    let good = std::fs::read(&path).expect("the blob");

    let damaged = |err: StoreError, says: &str| {
        assert!(matches!(&err, StoreError::DamagedResult { experiment, .. } if *experiment == id), "{err}");
        let text = err.to_string();
        assert!(text.contains(&id.to_string()) && text.contains(says), "{text}");
        // On HTTP: a 500 problem that names the experiment.
        let problem = foftsim::api::error::ApiError::from(err).problem();
        assert_eq!(problem.status, 500);
        assert!(problem.detail.contains(&id.to_string()), "{}", problem.detail);
    };
    let mut flipped = good.clone();
    flipped[good.len() / 2] ^= 0x01;
    std::fs::write(&path, &flipped).expect("damage");
    damaged(db.backend.trajectory_columns(id).await.expect_err("a flipped bit"), "SHA-256");
    assert!(matches!(db.backend.get_result(id).await, Err(StoreError::DamagedResult { .. })));

    std::fs::write(&path, &good[..good.len() - 1]).expect("truncate");
    damaged(db.backend.trajectory_columns(id).await.expect_err("a short blob"), "the database recorded");

    std::fs::remove_file(&path).expect("remove");
    damaged(db.backend.trajectory_columns(id).await.expect_err("no blob"), "missing");

    std::fs::write(&path, &good).expect("restore");
    assert_eq!(
        bits(&db.backend.trajectory_columns(id).await.expect("read").expect("stored")),
        bits(&sample_columns(0.5))
    );
}

/// A bad `--blob-store` URL is refused before any connection, naming the flag and the accepted forms; a blob
/// store with SQLite is refused at start (`foftsim serve` too).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn blob_store_urls_and_sqlite_are_refused_clearly() {
    let nowhere = "postgres://nobody@localhost/none?host=/nonexistent";
    for (url, says) in [
        ("ftp://host/x", "unknown scheme ftp://"),
        ("blobs/here", "not a URL"),
        #[cfg(not(feature = "s3"))]
        ("s3://bucket/prefix", "cargo build --release --features s3"),
    ] {
        let err = Backend::open(nowhere, Some(url)).await.expect_err(url).to_string();
        assert!(err.starts_with(&format!("--blob-store {url:?}: ")) && err.contains(says), "{err}");
        assert!(err.contains("file:///absolute/directory"), "{err}");
    }
    let dir = tempfile::tempdir().expect("temporary directory");
    let sqlite = format!("sqlite://{}", dir.path().join("x.db").display());
    let blobs = format!("file://{}/blobs", dir.path().display());
    let err = Backend::open(&sqlite, Some(&blobs)).await.expect_err("sqlite").to_string();
    assert!(err.starts_with("--blob-store needs a PostgreSQL database"), "{err}");
    let cfg = foftsim::config::Config {
        database: sqlite,
        blob_store: Some(blobs),
        bind: "127.0.0.1:0".parse().expect("address"),
        ..foftsim::config::Config::default()
    };
    let err = format!("{:#}", foftsim::startup::Application::build(cfg).await.err().expect("refused"));
    assert!(err.contains("--blob-store needs a PostgreSQL database"), "{err}");
    assert!(!dir.path().join("x.db").exists(), "refused before the database is created");
}
