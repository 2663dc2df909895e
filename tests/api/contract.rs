//! The HTTP contract of ARCHITECTURE.md and README.md, clause by clause where no other feature file asserts it:
//! 409 by state, `links.self` and `Location`, the health counters, CORS when configured, the pace of SSE
//! progress, and the pace of progress writes to the database.

use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::helpers::{Options, assert_problem, id_of, long_spec, short_spec, spawn_app, spawn_app_with};

/// A spec that diverges three steps in (FTSMC with a tiny b, h = 10 ms): the experiment ends `failed`.
fn failing_spec() -> Value {
    json!({"controller": {"type": "ftsmc", "b": 1e-6}, "solver": {"dt": 0.01, "duration": 1.0}, "metrics": {"transient_time": 0.5}})
}

/// ARCHITECTURE: "cancel → 409 if already finished" (cancelled and failed too, not only succeeded); "the trajectory
/// of an experiment that has not succeeded is 409" (failed and cancelled); "DELETE → 409 while queued or running",
/// and 204 once finished whatever the outcome.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn conflicts_follow_the_status() {
    let app = spawn_app().await;
    let failed = id_of(&app.submit_ok(&failing_spec()).await);
    let cancelled = id_of(&app.submit_ok(&short_spec()).await);
    let res = app.client.post(app.url(&format!("/experiments/{cancelled}/cancel"))).send().await.expect("req");
    assert_eq!(res.status(), 200);
    app.drain().await;
    let exp = app.experiment(&failed).await;
    assert_eq!(exp["status"], "failed", "{exp}");
    assert!((exp["error"]["sim_time"].as_f64().expect("sim_time") - 0.03).abs() < 1e-9, "{exp}");
    assert!(exp["error"]["message"].as_str().is_some_and(|m| m.contains("non-finite")), "{exp}");
    for id in [&failed, &cancelled] {
        let res = app.client.post(app.url(&format!("/experiments/{id}/cancel"))).send().await.expect("req");
        let p = assert_problem(res, 409).await;
        assert_eq!(p["type"], "urn:foftsim:problem:already-finished");
        let res = app.client.get(app.url(&format!("/experiments/{id}/trajectory"))).send().await.expect("req");
        assert_problem(res, 409).await;
    }
    for id in [&failed, &cancelled] {
        let res = app.client.delete(app.url(&format!("/experiments/{id}"))).send().await.expect("req");
        assert_eq!(res.status(), 204);
        let res = app.client.get(app.url(&format!("/experiments/{id}"))).send().await.expect("req");
        assert_problem(res, 404).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn delete_while_running_is_a_conflict() {
    let app = spawn_app_with(Options { workers: 1, ..Options::default() }).await;
    let id = id_of(&app.submit_ok(&long_spec()).await);
    let mut sse = app.events(&id).await;
    sse.wait_running().await;
    let res = app.client.delete(app.url(&format!("/experiments/{id}"))).send().await.expect("req");
    assert_problem(res, 409).await;
    assert_eq!(app.experiment(&id).await["status"], "running", "the conflict changed nothing");
    let res = app.client.post(app.url(&format!("/experiments/{id}/cancel"))).send().await.expect("req");
    assert_eq!(res.status(), 200);
    let res = app.client.delete(app.url(&format!("/experiments/{id}"))).send().await.expect("req");
    assert_eq!(res.status(), 204);
}

/// `links.self` is the experiment's own URL, the one `Location` names, and GET on it answers the same experiment.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn links_self_is_the_location() {
    let app = spawn_app().await;
    let res = app.submit(&short_spec()).await;
    assert_eq!(res.status(), 202);
    let location = res.headers()["location"].to_str().expect("ascii").to_owned();
    let exp: Value = res.json().await.expect("json");
    let id = id_of(&exp);
    assert_eq!(exp["links"]["self"], format!("/experiments/{id}"));
    assert_eq!(location, format!("/experiments/{id}"));
    let (status, again) = app.get_json(exp["links"]["self"].as_str().expect("link")).await;
    assert_eq!((status, &again["id"]), (200, &exp["id"]));
    // The list carries the same links.
    let (_, list) = app.get_json("/experiments").await;
    assert_eq!(list["items"][0]["links"], exp["links"]);
}

/// `GET /healthz` and `/readyz` → `{status: "ok", queued, queue_capacity}`: the number of waiting experiments and
/// the configured capacity.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_reports_the_queue() {
    let app = spawn_app_with(Options { queue_capacity: 7, ..Options::default() }).await;
    for path in ["/healthz", "/readyz"] {
        let (_, body) = app.get_json(path).await;
        assert_eq!(body, json!({"status": "ok", "queued": 0, "queue_capacity": 7}), "{path}");
    }
    for _ in 0..3 {
        app.submit_ok(&short_spec()).await;
    }
    for path in ["/healthz", "/readyz"] {
        let (_, body) = app.get_json(path).await;
        assert_eq!((body["queued"].as_u64(), body["queue_capacity"].as_u64()), (Some(3), Some(7)), "{path}: {body}");
    }
    app.drain().await;
    let (_, body) = app.get_json("/healthz").await;
    assert_eq!(body["queued"], 0);
}

/// README: `--cors-origin`: "none (CORS off); comma-separated origins or `*`".
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cors_only_when_configured() {
    let preflight = |app: &crate::helpers::TestApp, origin: &str| {
        app.client
            .request(reqwest::Method::OPTIONS, app.url("/experiments"))
            .header("origin", origin)
            .header("access-control-request-method", "POST")
            .header("access-control-request-headers", "content-type")
            .send()
    };
    let allow = |res: &reqwest::Response| {
        res.headers().get("access-control-allow-origin").map(|v| v.to_str().unwrap_or_default().to_owned())
    };
    let off = spawn_app().await;
    let res = off.client.get(off.url("/healthz")).header("origin", "http://a.example").send().await.expect("req");
    assert_eq!(allow(&res), None, "CORS is off by default");
    assert_eq!(allow(&preflight(&off, "http://a.example").await.expect("req")), None);

    let opts =
        Options { cors_origins: vec!["http://a.example".into(), "http://b.example".into()], ..Options::default() };
    let on = spawn_app_with(opts).await;
    for origin in ["http://a.example", "http://b.example"] {
        let res = preflight(&on, origin).await.expect("req");
        assert!(res.status().is_success(), "{}", res.status());
        assert_eq!(allow(&res).as_deref(), Some(origin));
        let methods = res.headers()["access-control-allow-methods"].to_str().unwrap_or_default().to_owned();
        assert!(methods.contains("POST") && methods.contains("DELETE"), "{methods}");
        let res = on.client.get(on.url("/healthz")).header("origin", origin).send().await.expect("req");
        assert_eq!(allow(&res).as_deref(), Some(origin));
    }
    let res = on.client.get(on.url("/healthz")).header("origin", "http://evil.example").send().await.expect("req");
    assert_eq!(allow(&res), None, "an origin not in the list is not allowed");

    let any = spawn_app_with(Options { cors_origins: vec!["*".into()], ..Options::default() }).await;
    let res = any.client.get(any.url("/healthz")).header("origin", "http://c.example").send().await.expect("req");
    assert_eq!(allow(&res).as_deref(), Some("*"));
}

/// ARCHITECTURE: SSE progress events come "first one at once, then on change, at most every 50 ms". At once: a
/// queued experiment (no workers) gets its event immediately, and no second one while nothing changes. Then, while
/// a worker runs it, every event differs from the one before, and over a second there are at most 1 s / 50 ms + 1
/// of them (counted rather than timed one by one, so that a busy machine delivering two at once cannot fail it).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sse_progress_at_once_then_on_change_at_most_every_50_ms() {
    let app = spawn_app().await;
    let id = id_of(&app.submit_ok(&long_spec()).await);
    let opened = Instant::now();
    let mut sse = app.events(&id).await;
    let (name, first) = sse.next_event().await.expect("a first event");
    let at_once = opened.elapsed();
    eprintln!("first SSE event after {:.1} ms", at_once.as_secs_f64() * 1e3);
    assert_eq!((name.as_str(), &first["status"], &first["progress"]), ("progress", &json!("queued"), &json!(0.0)));
    assert!(at_once < Duration::from_millis(500), "first event after {at_once:?}");
    let quiet = tokio::time::timeout(Duration::from_millis(300), sse.next_event()).await;
    assert!(quiet.is_err(), "an event without a change: {quiet:?}");
    drop(sse);

    let app = spawn_app_with(Options { workers: 1, ..Options::default() }).await;
    let id = id_of(&app.submit_ok(&long_spec()).await);
    let mut sse = app.events(&id).await;
    sse.wait_running().await;
    let window = Duration::from_secs(1);
    let start = Instant::now();
    let mut events: Vec<Value> = vec![];
    while let Ok(Some((name, data))) =
        tokio::time::timeout(window.saturating_sub(start.elapsed()), sse.next_event()).await
    {
        assert_eq!(name, "progress");
        events.push(data);
    }
    let most = (window.as_millis() / 50 + 1) as usize;
    eprintln!("{} progress events in {window:?} (at most {most})", events.len());
    assert!(events.len() >= 2, "progress while running: {events:?}");
    assert!(events.len() <= most, "{} events in {window:?}", events.len());
    for w in events.windows(2) {
        assert_ne!(w[0], w[1], "an event without a change");
        assert!(w[1]["progress"].as_f64() > w[0]["progress"].as_f64(), "{} then {}", w[0], w[1]);
    }
    let res = app.client.post(app.url(&format!("/experiments/{id}/cancel"))).send().await.expect("req");
    assert_eq!(res.status(), 200);
}

/// ARCHITECTURE: the worker "writes progress to the database at most every `--progress-interval-ms`". Sampling
/// the stored column every 5 ms for 1.5 s with an interval of 250 ms sees at most 1.5 s / 250 ms + 1 distinct
/// values while running, and at least two (it does write).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn progress_is_written_at_most_every_interval() {
    let app = spawn_app_with(Options { workers: 1, progress_interval_ms: 250, ..Options::default() }).await;
    let id = id_of(&app.submit_ok(&long_spec()).await);
    let mut sse = app.events(&id).await;
    sse.wait_running().await;
    let pool = app.sqlite().pool().clone();
    let start = Instant::now();
    let mut seen: Vec<f64> = vec![];
    while start.elapsed() < Duration::from_millis(1500) {
        let p: f64 = sqlx::query_scalar("SELECT progress FROM experiments WHERE id = ?")
            .bind(&id)
            .fetch_one(&pool)
            .await
            .expect("progress");
        if seen.last() != Some(&p) {
            seen.push(p);
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    eprintln!("stored progress values in 1.5 s: {seen:?}");
    assert!(seen.len() >= 3, "the database saw no progress: {seen:?}");
    assert!(seen.len() <= 1500 / 250 + 2, "{} writes in 1.5 s with a 250 ms interval: {seen:?}", seen.len());
    let res = app.client.post(app.url(&format!("/experiments/{id}/cancel"))).send().await.expect("req");
    assert_eq!(res.status(), 200);
}
