//! Hostile clients: a body near the limit that is all problems, slow and silent connections, idle keep-alives, more
//! connections than the cap.

use std::time::{Duration, Instant};

use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::helpers::{TestApp, spawn_app};
use foftsim::config::Config;
use foftsim::startup::Application;

/// `{"initial_state": {"q": ["x", "x", …]}}` of about 800 KB: one type problem per item.
fn hostile_body() -> Vec<u8> {
    let q = vec!["\"x\""; 200_000].join(",");
    format!(r#"{{"initial_state": {{"q": [{q}]}}}}"#).into_bytes()
}

async fn post_raw(app: &TestApp, body: Vec<u8>) -> reqwest::Response {
    app.client
        .post(app.url("/experiments"))
        .header("content-type", "application/json")
        .body(body)
        .send()
        .await
        .expect("request")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_800_kb_hostile_body_is_answered_within_100_ms_with_a_short_list() {
    let app = spawn_app().await;
    let body = hostile_body();
    assert!(body.len() > 790_000 && body.len() < 1024 * 1024, "{}", body.len());
    let mut times = Vec::new();
    for _ in 0..4 {
        let start = Instant::now();
        let res = post_raw(&app, body.clone()).await;
        assert_eq!(res.status(), 422);
        let text = res.bytes().await.expect("body");
        times.push(start.elapsed());
        assert!(text.len() < 16 * 1024, "the answer is {} bytes", text.len());
        let p: Value = serde_json::from_slice(&text).expect("json");
        let errors = p["errors"].as_array().expect("errors");
        assert_eq!(errors.len(), foftsim::spec::MAX_REPORTED + 1);
        assert_eq!(errors[100]["message"], "199901 more problems are not listed", "{}", errors[100]);
    }
    // The first request also warms the schema and the connection; the best of the others is the cost.
    let best = times[1..].iter().min().copied().unwrap_or_default();
    println!("800 KB hostile body ({} bytes): answered in {times:?}; best {best:?}", body.len());
    assert!(best <= Duration::from_millis(100), "{times:?}");
}

/// CPU time of the calling thread so far (Linux: the first field of `/proc/thread-self/schedstat`, nanoseconds on
/// a CPU). Unlike wall time it does not grow while the thread waits for a core, so it does not depend on the load.
fn thread_cpu() -> Duration {
    let stat = std::fs::read_to_string("/proc/thread-self/schedstat").expect("/proc/thread-self/schedstat");
    Duration::from_nanos(stat.split_whitespace().next().and_then(|ns| ns.parse().ok()).expect("nanoseconds"))
}

/// The test's runtime has one thread, which also serves the application (and runs the client): a check on it would
/// hold every other request for its whole duration (two 800 KB checks back to back ≈ 120 ms or more on the old
/// code). What proves that the checks run elsewhere is that thread's own CPU time while six hostile bodies are
/// checked: on the old code it includes the six checks, on the blocking pool it is only the I/O of the bodies (both
/// ends) and the probes. CPU time rather than /healthz's wall time (once bounded by 60 ms, which failed on a loaded
/// machine): a thread waiting for a core spends none. The probes' worst wall time is printed.
#[tokio::test]
async fn healthz_answers_promptly_while_hostile_bodies_are_checked() {
    let app = std::sync::Arc::new(spawn_app().await);
    let body = hostile_body();
    // One check's CPU time, on this thread: the same parse and check as POST /experiments (best of 3, the first
    // also warms the schema).
    let limits = foftsim::spec::Limits::default();
    let check = (0..3)
        .map(|_| {
            let cpu = thread_cpu();
            assert!(foftsim::api::schema::parse_spec(&body, &limits).is_err(), "the hostile body is refused");
            thread_cpu() - cpu
        })
        .min()
        .unwrap_or_default();
    let cpu_start = thread_cpu();
    let hostile: Vec<_> = (0..2)
        .map(|_| {
            let (app, body) = (app.clone(), body.clone());
            tokio::spawn(async move {
                for _ in 0..3 {
                    assert_eq!(post_raw(&app, body.clone()).await.status(), 422);
                }
            })
        })
        .collect();
    let mut worst = Duration::ZERO;
    let mut probes = 0;
    while !hostile.iter().all(|h| h.is_finished()) {
        let start = Instant::now();
        let (status, _) = app.get_json("/healthz").await;
        assert_eq!(status, 200);
        worst = worst.max(start.elapsed());
        probes += 1;
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    for h in hostile {
        h.await.expect("hostile requests");
    }
    let runtime_cpu = thread_cpu() - cpu_start;
    println!(
        "GET /healthz during 2 concurrent 800 KB hostile bodies (x3): worst {worst:?} over {probes} probes; the \
         runtime thread's CPU time meanwhile {runtime_cpu:?}, one check's {check:?} (6 checks: {:?})",
        check * 6
    );
    assert!(probes >= 3, "{probes} probes");
    assert!(check >= Duration::from_millis(1), "one check costs {check:?}: the body no longer measures anything");
    // On the runtime thread the six checks alone would be 6 × `check`: it must have spent less than 4 × (about 1.6 ×
    // here, the bodies' I/O at both ends).
    assert!(runtime_cpu < check * 4, "the runtime thread spent {runtime_cpu:?} (one check: {check:?})");
}

/// An application with short timeouts and a small connection cap.
async fn spawn_strict(header: f64, idle: f64, body: f64, max_connections: usize) -> String {
    foftsim::telemetry::init_subscriber("warn");
    let dir = tempfile::tempdir().expect("temp dir");
    let cfg = Config {
        bind: "127.0.0.1:0".parse().expect("address"),
        database: format!("sqlite://{}", dir.path().join("t.db").display()),
        workers: 0,
        header_timeout: Duration::from_secs_f64(header),
        idle_timeout: Duration::from_secs_f64(idle),
        body_timeout: Duration::from_secs_f64(body),
        max_connections,
        ..Config::default()
    };
    let app = Application::build(cfg).await.expect("builds");
    let addr = format!("127.0.0.1:{}", app.port());
    tokio::spawn(async move {
        let _dir = dir;
        app.run_until_stopped().await
    });
    addr
}

/// Reads until the peer closes; returns what came and when it closed (`None`: still open after `within`).
async fn read_until_closed(stream: &mut TcpStream, within: Duration) -> (String, Option<Duration>) {
    let start = Instant::now();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let left = within.saturating_sub(start.elapsed());
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return (String::from_utf8_lossy(&got).into_owned(), Some(start.elapsed())),
            Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
            Err(_) => return (String::from_utf8_lossy(&got).into_owned(), None),
        }
    }
}

/// Reads one response with a `Content-Length` body.
async fn read_response(stream: &mut TcpStream) -> String {
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let text = String::from_utf8_lossy(&got).into_owned();
        if let Some(end) = text.find("\r\n\r\n") {
            let len = text[..end]
                .lines()
                .find_map(|l| l.to_ascii_lowercase().strip_prefix("content-length:").map(|v| v.trim().to_owned()))
                .and_then(|v| v.parse::<usize>().ok())
                .unwrap_or(0);
            if got.len() >= end + 4 + len {
                return text;
            }
        }
        let n = tokio::time::timeout(Duration::from_secs(5), stream.read(&mut buf))
            .await
            .expect("a response within 5 s")
            .expect("read");
        assert!(n > 0, "closed before a whole response: {text}");
        got.extend_from_slice(&buf[..n]);
    }
}

const HEALTHZ: &[u8] = b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";

#[tokio::test]
async fn a_silent_connection_is_closed_after_the_header_timeout() {
    let addr = spawn_strict(1.0, 30.0, 30.0, 16).await;
    let mut s = TcpStream::connect(&addr).await.expect("connect");
    let (got, closed) = read_until_closed(&mut s, Duration::from_secs(5)).await;
    let closed = closed.expect("closed within 5 s");
    assert!(closed >= Duration::from_millis(900), "closed after {closed:?}");
    assert!(got.is_empty(), "{got}");
}

#[tokio::test]
async fn slowloris_is_closed_by_the_header_timeout() {
    let addr = spawn_strict(2.0, 30.0, 30.0, 16).await;
    let mut s = TcpStream::connect(&addr).await.expect("connect");
    let start = Instant::now();
    // One byte a second: the head would take 40 s.
    let mut closed = None;
    for b in HEALTHZ {
        if s.write_all(&[*b]).await.is_err() {
            closed = Some(start.elapsed());
            break;
        }
        let (got, c) = read_until_closed(&mut s, Duration::from_secs(1)).await;
        assert!(got.is_empty(), "a response to an incomplete head: {got}");
        if let Some(c) = c {
            closed = Some(start.elapsed().min(c + start.elapsed()));
            break;
        }
    }
    let closed = closed.expect("the slow client is closed before its head is complete");
    assert!(closed >= Duration::from_millis(1900) && closed < Duration::from_secs(5), "closed after {closed:?}");
}

#[tokio::test]
async fn an_idle_keep_alive_connection_is_closed_after_the_idle_timeout() {
    let addr = spawn_strict(30.0, 1.0, 30.0, 16).await;
    let mut s = TcpStream::connect(&addr).await.expect("connect");
    s.write_all(HEALTHZ).await.expect("write");
    assert!(read_response(&mut s).await.starts_with("HTTP/1.1 200"));
    // Kept alive: a second request on it works.
    s.write_all(HEALTHZ).await.expect("write");
    assert!(read_response(&mut s).await.starts_with("HTTP/1.1 200"));
    let (got, closed) = read_until_closed(&mut s, Duration::from_secs(5)).await;
    let closed = closed.expect("closed within 5 s");
    assert!(closed >= Duration::from_millis(900), "closed after {closed:?}");
    assert!(got.is_empty(), "{got}");
}

#[tokio::test]
async fn a_slow_body_gets_408() {
    let addr = spawn_strict(30.0, 30.0, 1.0, 16).await;
    let mut s = TcpStream::connect(&addr).await.expect("connect");
    s.write_all(b"POST /experiments HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"na")
        .await
        .expect("write");
    let start = Instant::now();
    let (got, closed) = read_until_closed(&mut s, Duration::from_secs(5)).await;
    assert!(got.starts_with("HTTP/1.1 408"), "{got}");
    assert!(got.contains("application/problem+json") && got.contains("request-timeout"), "{got}");
    assert!(closed.is_some(), "the connection is closed after a 408");
    assert!(start.elapsed() >= Duration::from_millis(900));
}

#[tokio::test]
async fn connections_beyond_the_cap_wait_while_the_others_are_served() {
    let addr = spawn_strict(30.0, 30.0, 30.0, 2).await;
    let mut a = TcpStream::connect(&addr).await.expect("connect");
    let mut b = TcpStream::connect(&addr).await.expect("connect");
    // Both slots are taken; the server has accepted `a` and `b` once they answer.
    for s in [&mut a, &mut b] {
        s.write_all(HEALTHZ).await.expect("write");
        assert!(read_response(s).await.starts_with("HTTP/1.1 200"));
    }
    let url = format!("http://{addr}/healthz");
    let third = tokio::spawn(async move {
        let start = Instant::now();
        let res = reqwest::Client::new().get(url).send().await.expect("answered in the end");
        (res.status().as_u16(), start.elapsed())
    });
    tokio::time::sleep(Duration::from_millis(800)).await;
    assert!(!third.is_finished(), "a third connection was served beyond the cap of 2");
    // The connections within the cap still work.
    a.write_all(HEALTHZ).await.expect("write");
    assert!(read_response(&mut a).await.starts_with("HTTP/1.1 200"));
    drop(b);
    let (status, waited) = tokio::time::timeout(Duration::from_secs(5), third).await.expect("served").expect("joins");
    assert_eq!(status, 200);
    assert!(waited >= Duration::from_millis(800), "{waited:?}");
}
