//! Studies through HTTP: a small Monte Carlo end to end (counts, summary numbers recomputed from the runs endpoint,
//! pairing, CSV = JSON rows, bands, representatives), validation, cancel, delete, restart mid-study.

use serde_json::{Value, json};

use crate::helpers::{Options, TestApp, assert_problem, spawn_app, spawn_app_with};

/// A 0.3 s Scenario-2 Monte Carlo: 2 controllers × `n` seeds.
fn monte_carlo(n: u64, keep: &str) -> Value {
    json!({
        "name": "mc",
        "base": {"solver": {"duration": 0.3}, "metrics": {"transient_time": 0.1, "settling_tolerance": 0.05}, "noise": {}},
        "variants": [{"name": "foftntsm"}, {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}],
        "replicates": {"count": n, "base_seed": 100},
        "keep_trajectories": keep
    })
}

async fn post_study(app: &TestApp, body: &Value) -> reqwest::Response {
    app.client.post(app.url("/studies")).json(body).send().await.expect("request")
}

async fn submit_study(app: &TestApp, body: &Value) -> Value {
    let res = post_study(app, body).await;
    assert_eq!(res.status(), 202);
    let loc = res.headers().get("location").and_then(|v| v.to_str().ok()).map(str::to_owned);
    let study: Value = res.json().await.expect("json");
    assert_eq!(loc.as_deref(), study["links"]["self"].as_str());
    study
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_monte_carlo_runs_to_a_summary_that_the_runs_reproduce() {
    let app = spawn_app().await;
    let study = submit_study(&app, &monte_carlo(6, "representatives")).await;
    let id = study["id"].as_str().expect("id").to_owned();
    assert_eq!((study["total"].clone(), study["status"].clone()), (json!(12), json!("queued")));
    assert_eq!(study["counts"]["queued"], 12);
    assert_eq!(app.drain().await, 12);

    let (code, s) = app.get_json(&format!("/studies/{id}")).await;
    assert_eq!(code, 200);
    assert_eq!(s["status"], "succeeded", "{s}");
    assert_eq!(s["counts"], json!({"queued": 0, "running": 0, "succeeded": 12, "failed": 0, "cancelled": 0}));
    assert_eq!(s["progress"], 1.0);
    let summary = &s["summary"];
    assert_eq!(summary["complete"], true);

    // The runs, JSON and CSV: the same rows in the same order.
    let (_, runs) = app.get_json(&format!("/studies/{id}/runs?limit=1000")).await;
    let runs = runs["items"].as_array().expect("items").clone();
    assert_eq!(runs.len(), 12);
    let csv = app.get_text(&format!("/studies/{id}/runs?limit=1000&format=csv")).await;
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(&head[..6], &["experiment_id", "cell", "variant", "replicate", "seed", "status"]);
    let iae1 = head.iter().position(|h| *h == "iae1").expect("iae1 column");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), runs.len());
    for (row, run) in rows.iter().zip(&runs) {
        assert_eq!(row[0], run["experiment_id"].as_str().expect("id"));
        assert_eq!(row[2], run["variant"].as_str().expect("variant"));
        assert_eq!(row[4], run["seed"].to_string());
        assert_eq!(row[iae1].parse::<f64>().expect("number"), run["metrics"]["iae"][0].as_f64().expect("iae"));
    }
    // Paired: every replicate has both variants with the same seed, and the seed is base_seed + replicate.
    let of = |v: &str| -> Vec<&Value> { runs.iter().filter(|r| r["variant"] == v).collect() };
    let (a, b) = (of("foftntsm"), of("ftsmc"));
    assert_eq!((a.len(), b.len()), (6, 6));
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x["replicate"], y["replicate"]);
        assert_eq!(x["seed"], y["seed"]);
        assert_eq!(x["seed"], json!(100 + x["replicate"].as_u64().expect("replicate")));
    }
    // The child specs carry the seed and the variant's controller.
    let child = app.experiment(b[2]["experiment_id"].as_str().expect("id")).await;
    assert_eq!(child["spec"]["noise"]["seed"], 102);
    assert_eq!(child["spec"]["controller"]["type"], "ftsmc");

    // Summary numbers recomputed from the runs.
    let metric = |rs: &[&Value], m: &str, j: usize| -> Vec<f64> {
        rs.iter().map(|r| r["metrics"][m][j].as_f64().expect("value")).collect()
    };
    let entry = |variant: &str, m: &str, joint: u64| -> Value {
        summary["metrics"]
            .as_array()
            .expect("metrics")
            .iter()
            .find(|e| e["variant"] == variant && e["metric"] == m && e["joint"] == joint)
            .cloned()
            .expect("entry")
    };
    let ia = metric(&a, "iae", 0);
    let e = entry("foftntsm", "iae", 1);
    assert_eq!(e["summary"]["n"], 6);
    assert!((e["summary"]["mean"].as_f64().expect("mean") - mean(&ia)).abs() <= 1e-12 * mean(&ia));
    let mut sorted = ia.clone();
    sorted.sort_by(f64::total_cmp);
    assert_eq!(e["summary"]["min"].as_f64(), Some(sorted[0]));
    assert_eq!(e["summary"]["max"].as_f64(), Some(sorted[5]));
    assert!((e["summary"]["median"].as_f64().expect("median") - (sorted[2] + sorted[3]) / 2.0).abs() < 1e-15);
    // Paired comparison of IAE of joint 1: mean of a − b and the fraction of pairs where FoFtNTSM is lower.
    let ib = metric(&b, "iae", 0);
    let diffs: Vec<f64> = ia.iter().zip(&ib).map(|(x, y)| x - y).collect();
    let cmp = summary["comparisons"]
        .as_array()
        .expect("comparisons")
        .iter()
        .find(|c| c["metric"] == "iae" && c["joint"] == 1)
        .expect("comparison");
    assert_eq!(
        (cmp["a"].clone(), cmp["b"].clone(), cmp["n_pairs"].clone()),
        (json!("foftntsm"), json!("ftsmc"), json!(6))
    );
    assert!((cmp["mean_difference"].as_f64().expect("diff") - mean(&diffs)).abs() < 1e-12);
    let a_better = diffs.iter().filter(|d| **d < 0.0).count() as f64 / 6.0;
    assert_eq!(cmp["a_better"].as_f64(), Some(a_better));
    let ci = cmp["ci95"].as_array().expect("ci");
    assert!(ci[0].as_f64() < Some(mean(&diffs)) && Some(mean(&diffs)) < ci[1].as_f64());
    // Settled fraction of joint 1 = runs with a settling time.
    let settled = a.iter().filter(|r| !r["metrics"]["settling_time"][0].is_null()).count();
    let sf = summary["settled"]
        .as_array()
        .expect("settled")
        .iter()
        .find(|s| s["variant"] == "foftntsm" && s["joint"] == 1)
        .cloned()
        .expect("settled");
    assert_eq!(sf["settled"], json!(settled));
    // The summary endpoint is the stored summary.
    let (_, again) = app.get_json(&format!("/studies/{id}/summary")).await;
    assert_eq!(&again, summary);

    // Bands: 300 steps + 1 samples → 301 buckets; p5 ≤ p25 ≤ p50 ≤ p75 ≤ p95 everywhere.
    let (code, bands) = app.get_json(&format!("/studies/{id}/bands?variant=ftsmc&signal=tau")).await;
    assert_eq!(code, 200, "{bands}");
    assert_eq!((bands["n"].clone(), bands["t"].as_array().map(Vec::len)), (json!(6), Some(301)));
    for j in bands["joints"].as_array().expect("joints") {
        let p = |k: &str| j[k].as_array().expect(k).iter().map(|x| x.as_f64().expect("number")).collect::<Vec<_>>();
        let (p5, p25, p50, p75, p95) = (p("p5"), p("p25"), p("p50"), p("p75"), p("p95"));
        for k in 0..301 {
            assert!(p5[k] <= p25[k] && p25[k] <= p50[k] && p50[k] <= p75[k] && p75[k] <= p95[k], "bucket {k}");
        }
    }
    let (code, bad) = app.get_json(&format!("/studies/{id}/bands?variant=pid")).await;
    assert_eq!(code, 400, "{bad}");

    // Representatives keep a trajectory; the others answer 409 trajectory-not-kept.
    let with: Vec<&Value> = runs.iter().filter(|r| r["has_trajectory"] == true).collect();
    assert!(!with.is_empty() && with.len() <= 8, "{} representatives", with.len());
    for r in &runs {
        let roles = r["representative"].as_array().expect("roles");
        assert_eq!(roles.is_empty(), r["has_trajectory"] == false, "{r}");
        if r["replicate"] == 0 {
            assert!(roles.contains(&json!("nominal")));
        }
    }
    let kept = with[0]["experiment_id"].as_str().expect("id");
    let (code, _) = app.get_json(&format!("/experiments/{kept}/trajectory?max_points=100")).await;
    assert_eq!(code, 200);
    let not_kept = runs.iter().find(|r| r["has_trajectory"] == false).expect("one without")["experiment_id"]
        .as_str()
        .expect("id")
        .to_owned();
    let res = app.client.get(app.url(&format!("/experiments/{not_kept}/trajectory"))).send().await.expect("request");
    let p = assert_problem(res, 409).await;
    assert_eq!(p["type"], "urn:foftsim:problem:trajectory-not-kept");

    // Sorting and filters; the experiments list filtered by study.
    let (_, sorted_runs) = app.get_json(&format!("/studies/{id}/runs?variant=foftntsm&sort=-iae1")).await;
    let vals: Vec<f64> = sorted_runs["items"]
        .as_array()
        .expect("items")
        .iter()
        .map(|r| r["metrics"]["iae"][0].as_f64().expect("iae"))
        .collect();
    assert_eq!(vals.len(), 6);
    assert!(vals.windows(2).all(|w| w[0] >= w[1]), "{vals:?}");
    let (_, page) = app.get_json(&format!("/studies/{id}/runs?limit=5")).await;
    assert_eq!(page["next_cursor"], "5");
    let (_, exps) = app.get_json(&format!("/experiments?study={id}&limit=100")).await;
    assert_eq!(exps["items"].as_array().map(Vec::len), Some(12));
    let (_, list) = app.get_json("/studies?status=succeeded").await;
    assert_eq!(list["items"][0]["id"], json!(id));
    assert!(list["items"][0]["summary"].is_null());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invalid_studies_are_422_naming_the_field() {
    let app = spawn_app_with(Options::default()).await;
    let cases = [
        (json!({"axes": [{"pointer": "/controller/nope", "values": [1]}]}), "/axes/0/pointer"),
        (json!({"replicates": {"count": 200000}}), "/replicates/count"),
        (json!({"axes": [{"pointer": "/controller/beta", "values": [2.0]}]}), "/controller/beta"),
        (json!({"unknown": 1}), "/unknown"),
    ];
    for (body, pointer) in cases {
        let p = assert_problem(post_study(&app, &body).await, 422).await;
        assert_eq!(p["type"], "urn:foftsim:problem:invalid-study", "{p}");
        assert!(p["errors"].as_array().expect("errors").iter().any(|e| e["pointer"] == pointer), "{body}: {p}");
    }
    let res = app
        .client
        .post(app.url("/studies"))
        .header("content-type", "application/json")
        .body("{")
        .send()
        .await
        .expect("request");
    assert_problem(res, 400).await;
    let (_, list) = app.get_json("/studies").await;
    assert_eq!(list["items"], json!([]), "nothing stored");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_stops_the_rest_and_delete_removes_study_and_children() {
    let app = spawn_app().await;
    let id = submit_study(&app, &monte_carlo(3, "none")).await["id"].as_str().expect("id").to_owned();
    let res = app.client.delete(app.url(&format!("/studies/{id}"))).send().await.expect("request");
    assert_problem(res, 409).await;
    app.state.jobs.try_execute_job().await.expect("runs one child");
    let res = app.client.post(app.url(&format!("/studies/{id}/cancel"))).send().await.expect("request");
    assert_eq!(res.status(), 200);
    let s: Value = res.json().await.expect("json");
    assert_eq!(s["status"], "cancelled");
    assert_eq!((s["counts"]["succeeded"].clone(), s["counts"]["cancelled"].clone()), (json!(1), json!(5)));
    assert_eq!(s["summary"]["counts"]["cancelled"], 5, "the summary of what finished");
    assert_eq!(app.drain().await, 0, "nothing left to run");
    let res = app.client.post(app.url(&format!("/studies/{id}/cancel"))).send().await.expect("request");
    assert_problem(res, 409).await;
    let (_, runs) = app.get_json(&format!("/studies/{id}/runs")).await;
    let child = runs["items"][0]["experiment_id"].as_str().expect("id").to_owned();
    let res = app.client.delete(app.url(&format!("/studies/{id}"))).send().await.expect("request");
    assert_eq!(res.status(), 204);
    assert_eq!(app.get_json(&format!("/studies/{id}")).await.0, 404);
    assert_eq!(app.get_json(&format!("/experiments/{child}")).await.0, 404, "children deleted with the study");
    let n: i64 =
        sqlx::query_scalar("SELECT COUNT(*) FROM experiments").fetch_one(app.sqlite().pool()).await.expect("count");
    assert_eq!(n, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_mid_study_loses_nothing_and_resumes() {
    let app = spawn_app().await;
    let id = submit_study(&app, &monte_carlo(3, "none")).await["id"].as_str().expect("id").to_owned();
    app.state.jobs.try_execute_job().await.expect("runs");
    app.state.jobs.try_execute_job().await.expect("runs");
    // A crash with one child claimed and never finished.
    let claimed = app.sqlite().claim_next_child(foftsim::store::now()).await.expect("claims");
    assert!(claimed.is_some());
    let (_, before) = app.get_json(&format!("/studies/{id}/runs")).await;
    let dir = app.stop().await;

    let app = spawn_app_with(Options { dir: Some(dir), ..Options::default() }).await;
    let (_, s) = app.get_json(&format!("/studies/{id}")).await;
    assert_eq!(s["counts"], json!({"queued": 4, "running": 0, "succeeded": 2, "failed": 0, "cancelled": 0}), "{s}");
    assert_eq!(app.drain().await, 4);
    let (_, s) = app.get_json(&format!("/studies/{id}")).await;
    assert_eq!(s["status"], "succeeded");
    let (_, after) = app.get_json(&format!("/studies/{id}/runs")).await;
    // The two results from before the restart are unchanged.
    for (x, y) in before["items"].as_array().expect("items").iter().zip(after["items"].as_array().expect("items")) {
        if x["status"] == "succeeded" {
            assert_eq!(x, y);
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancelling_the_last_queued_child_on_its_own_finalises_the_study() {
    let app = spawn_app().await;
    let id = submit_study(&app, &monte_carlo(1, "none")).await["id"].as_str().expect("id").to_owned();
    app.state.jobs.try_execute_job().await.expect("runs one child");
    let (_, runs) = app.get_json(&format!("/studies/{id}/runs?status=queued")).await;
    let queued: Vec<String> = runs["items"]
        .as_array()
        .expect("items")
        .iter()
        .map(|r| r["experiment_id"].as_str().expect("id").to_owned())
        .collect();
    assert_eq!(queued.len(), 1, "{runs}");
    let res = app.client.post(app.url(&format!("/experiments/{}/cancel", queued[0]))).send().await.expect("request");
    assert_eq!(res.status(), 200);
    let (_, s) = app.get_json(&format!("/studies/{id}")).await;
    assert_eq!(s["status"], "succeeded", "the study ends with its last child: {s}");
    assert_eq!((s["counts"]["succeeded"].clone(), s["counts"]["cancelled"].clone()), (json!(1), json!(1)));
    assert_eq!(s["summary"]["counts"]["cancelled"], 1, "{s}");
}

/// Queued and running studies share one stored state, so `GET /studies` filters them by the derived status after
/// reading. Following `next_cursor` through either filter, at every page size, must still list each matching study
/// once, newest first (a page that filled before the end of its read once answered no cursor and lost the rest).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn paging_a_status_filter_lists_every_matching_study_once() {
    let app = spawn_app().await;
    // Oldest first: three running studies (one child cancelled, the other queued), then a queued one.
    let mut studies = Vec::new();
    for running in [true, true, true, false] {
        let id = submit_study(&app, &monte_carlo(1, "none")).await["id"].as_str().expect("id").to_owned();
        if running {
            let (_, runs) = app.get_json(&format!("/studies/{id}/runs?limit=1")).await;
            let child = runs["items"][0]["experiment_id"].as_str().expect("child").to_owned();
            let res = app.client.post(app.url(&format!("/experiments/{child}/cancel"))).send().await.expect("request");
            assert_eq!(res.status(), 200);
        }
        studies.push((id, running));
    }
    for (status, running) in [("running", true), ("queued", false)] {
        let want: Vec<&str> = studies.iter().rev().filter(|s| s.1 == running).map(|s| s.0.as_str()).collect();
        for limit in 1..=5 {
            let mut got = Vec::new();
            let mut cursor = String::new();
            for _ in 0..=want.len() {
                let (code, page) = app.get_json(&format!("/studies?status={status}&limit={limit}{cursor}")).await;
                assert_eq!(code, 200, "{page}");
                let items = page["items"].as_array().expect("items");
                assert!(items.len() <= limit, "{page}");
                for s in items {
                    assert_eq!(s["status"], status, "{s}");
                    got.push(s["id"].as_str().expect("id").to_owned());
                }
                match page["next_cursor"].as_str() {
                    Some(c) => cursor = format!("&cursor={c}"),
                    None => break,
                }
            }
            assert_eq!(got, want, "status={status}, limit={limit}");
        }
    }
}
