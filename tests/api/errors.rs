//! Every error status, each from a real bad request, as a problem document.

use serde_json::json;

use crate::helpers::{assert_problem, id_of, short_spec, spawn_app};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_status_from_a_real_bad_request() {
    let app = spawn_app().await;
    let post = |body: &'static str, ct: Option<&'static str>| {
        let mut req = app.client.post(app.url("/experiments")).body(body);
        if let Some(ct) = ct {
            req = req.header("content-type", ct);
        }
        req.send()
    };

    // 400: malformed JSON.
    let p = assert_problem(post("{\"solver\": ", Some("application/json")).await.expect("req"), 400).await;
    assert_eq!(p["type"], "urn:foftsim:problem:malformed-json");
    assert_problem(post("", Some("application/json")).await.expect("req"), 400).await;

    // 415: wrong or missing content type.
    assert_problem(post("{}", Some("text/plain")).await.expect("req"), 415).await;
    assert_problem(post("{}", Some("application/x-www-form-urlencoded")).await.expect("req"), 415).await;
    assert_problem(post("{}", None).await.expect("req"), 415).await;
    // … while a JSON media type with parameters is fine.
    let res = post("{}", Some("application/json; charset=utf-8")).await.expect("req");
    assert_eq!(res.status(), 202);

    // 413: over 1 MiB.
    let big = format!("{{\"name\": \"{}\"}}", "x".repeat(1024 * 1024));
    let res = app
        .client
        .post(app.url("/experiments"))
        .header("content-type", "application/json")
        .body(big)
        .send()
        .await
        .expect("req");
    assert_problem(res, 413).await;

    // 422: every invalid field, with its pointer.
    let bad = json!({
        "controller": {"type": "foftntsm", "beta": 1.5, "k1": -1.0},
        "solver": {"dt": 0.5},
    });
    let p = assert_problem(app.submit(&bad).await, 422).await;
    assert_eq!(p["type"], "urn:foftsim:problem:invalid-spec");
    let pointers: Vec<&str> =
        p["errors"].as_array().expect("errors").iter().filter_map(|e| e["pointer"].as_str()).collect();
    for want in ["/controller/beta", "/controller/k1", "/solver/dt"] {
        assert!(pointers.contains(&want), "{want} missing from {pointers:?}");
    }
    assert!(
        p["errors"].as_array().expect("errors").iter().all(|e| e["message"].as_str().is_some_and(|m| !m.is_empty()))
    );
    // 422: a field of the wrong type or an unknown field (structurally valid JSON).
    let p = assert_problem(app.submit(&json!({"solver": {"dt": "fast"}})).await, 422).await;
    assert_eq!(p["errors"][0]["pointer"], "/solver/dt");
    let p = assert_problem(app.submit(&json!({"solvr": {}})).await, 422).await;
    assert_eq!(p["errors"].as_array().map(Vec::len), Some(1));
    assert_problem(app.submit(&json!([1, 2])).await, 422).await;

    // 404: unknown id, on every route that takes one; 400: not a UUID.
    let unknown = "01234567-89ab-7def-8123-456789abcdef";
    for path in ["", "/trajectory", "/events"] {
        let res = app.client.get(app.url(&format!("/experiments/{unknown}{path}"))).send().await.expect("req");
        assert_problem(res, 404).await;
    }
    let res = app.client.post(app.url(&format!("/experiments/{unknown}/cancel"))).send().await.expect("req");
    assert_problem(res, 404).await;
    let res = app.client.delete(app.url(&format!("/experiments/{unknown}"))).send().await.expect("req");
    assert_problem(res, 404).await;
    let res = app.client.get(app.url("/experiments/not-a-uuid")).send().await.expect("req");
    assert_problem(res, 400).await;

    // 409: cancel a finished experiment; delete or read the trajectory of an unfinished one.
    let id = id_of(&app.submit_ok(&short_spec()).await);
    let res = app.client.get(app.url(&format!("/experiments/{id}/trajectory"))).send().await.expect("req");
    assert_problem(res, 409).await;
    let res = app.client.delete(app.url(&format!("/experiments/{id}"))).send().await.expect("req");
    assert_problem(res, 409).await;
    app.drain().await;
    let res = app.client.post(app.url(&format!("/experiments/{id}/cancel"))).send().await.expect("req");
    let p = assert_problem(res, 409).await;
    assert_eq!(p["type"], "urn:foftsim:problem:already-finished");

    // 400: bad query parameters.
    for q in ["/experiments?limit=0", "/experiments?limit=101", "/experiments?status=done", "/experiments?cursor=x"] {
        let res = app.client.get(app.url(q)).send().await.expect("req");
        assert_problem(res, 400).await;
    }
    for q in ["max_points=1", "max_points=-3", "format=xml"] {
        let res = app.client.get(app.url(&format!("/experiments/{id}/trajectory?{q}"))).send().await.expect("req");
        assert_problem(res, 400).await;
    }

    // Unknown route and wrong method are problems too.
    assert_problem(app.client.get(app.url("/nope")).send().await.expect("req"), 404).await;
    assert_problem(app.client.put(app.url("/experiments")).send().await.expect("req"), 405).await;
}
