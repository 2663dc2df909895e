//! A broken disk: a full file system (a small tmpfs, when the test runs as root) and a database file deleted or
//! replaced under the running service. Accepted work is never lost or stranded, and readiness says what is wrong.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::helpers::{Options, assert_problem, id_of, short_spec, spawn_app, spawn_app_with};

/// A tmpfs mounted for the life of the value, unmounted (lazily, so open files do not stop it) when dropped, also
/// when the test panics.
struct Tmpfs {
    dir: PathBuf,
}

impl Tmpfs {
    /// `None` (with a message) unless running as root and allowed to mount.
    fn mount(size: &str) -> Option<Self> {
        let root = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| s.lines().find(|l| l.starts_with("Uid:")).map(|l| l.split_whitespace().nth(1) == Some("0")))
            .unwrap_or(false);
        if !root {
            println!("SKIPPED: the full-disk test mounts a tmpfs and needs root");
            return None;
        }
        let dir = tempfile::tempdir().expect("temp dir").keep();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            println!("SKIPPED: the full-disk test could not mount a tmpfs at {}", dir.display());
            let _ = std::fs::remove_dir(&dir);
            return None;
        }
        Some(Self { dir })
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.dir).status();
        let _ = std::fs::remove_dir(&self.dir);
    }
}

/// Fills the file system of `dir` with a filler file until the disk is full (dd stops at ENOSPC).
fn fill(dir: &Path) -> PathBuf {
    let filler = dir.join("filler");
    let _ = Command::new("dd")
        .arg("if=/dev/zero")
        .arg(format!("of={}", filler.display()))
        .args(["bs=1M", "count=64"])
        .stderr(std::process::Stdio::null())
        .status();
    filler
}

/// A run of about a second of simulated time: long enough to be running when the disk fills.
fn medium_spec(k: usize) -> Value {
    json!({"name": format!("medium {k}"), "solver": {"duration": 2.0}, "metrics": {"transient_time": 1.0}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_loses_no_accepted_work_and_strands_nothing() {
    let Some(fs) = Tmpfs::mount("5m") else { return };
    let dir = Arc::new(tempfile::tempdir_in(&fs.dir).expect("temp dir on the tmpfs"));
    let app = spawn_app_with(Options { workers: 2, dir: Some(Arc::clone(&dir)), ..Options::default() }).await;

    // Some work in flight, then the disk fills while it runs and while more is submitted.
    let mut accepted: Vec<String> = vec![];
    for k in 0..4 {
        accepted.push(id_of(&app.submit_ok(&medium_spec(k)).await));
    }
    let filler = fill(&fs.dir);
    let (mut refused, mut late) = (0, 0);
    for k in 0..30 {
        let res = app.submit(&medium_spec(100 + k)).await;
        match res.status().as_u16() {
            202 => {
                late += 1;
                accepted.push(id_of(&res.json().await.expect("json")));
            }
            503 | 507 => {
                let body = assert_problem(res, 503).await;
                assert!(body["detail"].as_str().is_some_and(|d| d.contains("full")), "{body}");
                refused += 1;
            }
            other => panic!("a submission on a full disk answered {other}: {}", res.text().await.unwrap_or_default()),
        }
    }
    println!("full disk: {} accepted before, {late} accepted while filling, {refused} refused", 4);
    assert!(refused > 0, "a full disk refuses submissions");
    let res = app.client.get(app.url("/readyz")).send().await.expect("request");
    let body = assert_problem(res, 503).await;
    println!("readyz while full: {}", body["detail"]);
    // Every 202 is stored: its GET answers even now, while the disk is still full.
    for id in &accepted {
        let (status, exp) = app.get_json(&format!("/experiments/{id}")).await;
        assert_eq!(status, 200, "accepted experiment {id} is readable: {exp}");
    }

    tokio::time::sleep(Duration::from_millis(1500)).await;
    std::fs::remove_file(&filler).expect("remove the filler");

    // Space is back: everything accepted ends, succeeded or failed with a reason; nothing stays queued or running.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut outcomes = std::collections::BTreeMap::<String, usize>::new();
    for id in &accepted {
        let exp = loop {
            let (status, exp) = app.get_json(&format!("/experiments/{id}")).await;
            assert_eq!(status, 200, "{id}: {exp}");
            if exp["status"] != "queued" && exp["status"] != "running" {
                break exp;
            }
            assert!(Instant::now() < deadline, "experiment {id} is stranded: {exp}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        let status = exp["status"].as_str().unwrap_or_default().to_owned();
        assert!(status == "succeeded" || status == "failed", "{exp}");
        if status == "failed" {
            assert!(exp["error"]["message"].as_str().is_some_and(|m| !m.is_empty()), "{exp}");
        }
        *outcomes.entry(status).or_default() += 1;
    }
    println!("after space returned: {outcomes:?}");
    let (status, health) = app.get_json("/healthz").await;
    assert_eq!((status, health["queued"].as_u64()), (200, Some(0)));
    let res = app.client.get(app.url("/readyz")).send().await.expect("request");
    assert_eq!(res.status(), 200, "ready again once space is back");
    app.stop().await;
    drop(dir);
    drop(fs);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_deleted_or_replaced_database_file_is_reported_not_recreated() {
    let app = spawn_app().await;
    let done = id_of(&app.submit_ok(&short_spec()).await);
    app.drain().await;
    let db = app.dir.path().join("test.db");
    let res = app.client.get(app.url("/readyz")).send().await.expect("request");
    assert_eq!(res.status(), 200);

    std::fs::remove_file(&db).expect("delete the database file");
    let res = app.client.get(app.url("/readyz")).send().await.expect("request");
    let body = assert_problem(res, 503).await;
    assert!(body["detail"].as_str().is_some_and(|d| d.contains("gone")), "{body}");
    // A submission is refused rather than written into the deleted file (where it would vanish at the restart).
    let body = assert_problem(app.submit(&short_spec()).await, 503).await;
    assert!(body["detail"].as_str().is_some_and(|d| d.contains("gone")), "{body}");
    // Reads answer from the file still open, or say the database is gone; never an empty new database.
    for _ in 0..20 {
        let res = app.client.get(app.url(&format!("/experiments/{done}"))).send().await.expect("request");
        let status = res.status().as_u16();
        assert!(status == 200 || status == 503, "GET answered {status}: {}", res.text().await.unwrap_or_default());
        let res = app.client.get(app.url("/experiments")).send().await.expect("request");
        let status = res.status().as_u16();
        assert!(status == 200 || status == 503, "list answered {status}: {}", res.text().await.unwrap_or_default());
    }
    assert!(!db.exists(), "no connection recreated the database file");

    // Another file at the path (an empty one, or a restore from elsewhere) is not the database opened at start-up.
    std::fs::write(&db, b"").expect("an empty file");
    let res = app.client.get(app.url("/readyz")).send().await.expect("request");
    let body = assert_problem(res, 503).await;
    assert!(body["detail"].as_str().is_some_and(|d| d.contains("replaced")), "{body}");
    let body = assert_problem(app.submit(&short_spec()).await, 503).await;
    assert!(body["detail"].as_str().is_some_and(|d| d.contains("replaced")), "{body}");
    let len = std::fs::metadata(&db).expect("file").len();
    assert_eq!(len, 0, "nothing was written into the replacement");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readiness_checks_the_schema_version() {
    let app = spawn_app().await;
    sqlx::query("DELETE FROM _sqlx_migrations WHERE version = (SELECT MAX(version) FROM _sqlx_migrations)")
        .execute(app.sqlite().pool())
        .await
        .expect("unrecord the last migration");
    let res = app.client.get(app.url("/readyz")).send().await.expect("request");
    let body = assert_problem(res, 503).await;
    assert!(body["detail"].as_str().is_some_and(|d| d.contains("schema")), "{body}");
}
