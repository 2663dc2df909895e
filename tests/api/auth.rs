//! The bearer token guard of mutating routes.

use serde_json::Value;

use crate::helpers::{Options, assert_problem, id_of, short_spec, spawn_app_with};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_guards_mutating_routes_and_leaves_reads_open() {
    let app = spawn_app_with(Options { api_token: Some("s3cret".into()), ..Options::default() }).await;
    let spec = short_spec();
    // No token, wrong token, wrong scheme: 401 with a challenge.
    for auth in [None, Some("Bearer nope"), Some("Basic czNjcmV0"), Some("Bearer s3cret2")] {
        let mut req = app.client.post(app.url("/experiments")).json(&spec);
        if let Some(a) = auth {
            req = req.header("authorization", a);
        }
        let res = req.send().await.expect("req");
        assert_eq!(res.headers().get("www-authenticate").and_then(|v| v.to_str().ok()), Some("Bearer"));
        assert_problem(res, 401).await;
    }
    let res = app.client.post(app.url("/experiments")).bearer_auth("s3cret").json(&spec).send().await.expect("req");
    assert_eq!(res.status(), 202);
    let id = id_of(&res.json::<Value>().await.expect("json"));
    // Reads need no token.
    assert_eq!(app.experiment(&id).await["status"], "queued");
    assert_eq!(app.get_json("/experiments").await.0, 200);
    assert_eq!(app.get_json("/healthz").await.0, 200);
    // Cancel and delete need it.
    let cancel = app.url(&format!("/experiments/{id}/cancel"));
    assert_problem(app.client.post(&cancel).send().await.expect("req"), 401).await;
    let res = app.client.post(&cancel).bearer_auth("s3cret").send().await.expect("req");
    assert_eq!(res.status(), 200);
    let del = app.url(&format!("/experiments/{id}"));
    assert_problem(app.client.delete(&del).send().await.expect("req"), 401).await;
    assert_eq!(app.client.delete(&del).bearer_auth("s3cret").send().await.expect("req").status(), 204);
}
