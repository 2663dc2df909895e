//! Health and readiness, the OpenAPI document and the docs UI, the dashboard at the root.

use crate::helpers::{assert_problem, spawn_app};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_readiness_docs_and_openapi() {
    let app = spawn_app().await;
    let (status, body) = app.get_json("/healthz").await;
    assert_eq!((status, body["status"].as_str()), (200, Some("ok")));
    let (status, body) = app.get_json("/readyz").await;
    assert_eq!((status, body["status"].as_str()), (200, Some("ok")));
    let (status, doc) = app.get_json("/openapi.json").await;
    assert_eq!(status, 200);
    assert_eq!(doc, serde_json::to_value(foftsim::api::openapi()).expect("doc"));
    let res = app.client.get(app.url("/docs/")).send().await.expect("req");
    assert_eq!(res.status(), 200);
    assert!(res.text().await.expect("html").contains("swagger"), "the vendored Swagger UI is served");
    // Every response carries a request id.
    let res = app.client.get(app.url("/healthz")).send().await.expect("req");
    assert!(res.headers().contains_key("x-request-id"));

    app.state.store.close().await;
    let res = app.client.get(app.url("/readyz")).send().await.expect("req");
    assert_problem(res, 503).await;
}

#[test]
fn committed_openapi_document_is_current() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json");
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    let current = foftsim::api::openapi_json();
    assert!(
        committed == current,
        "openapi/openapi.json is stale: regenerate it with `cargo run --bin gen-openapi` and commit it"
    );
}

#[tokio::test]
async fn the_dashboard_is_served_at_the_root() {
    let app = spawn_app().await;
    let res = app.client.get(app.url("/")).send().await.expect("request");
    assert_eq!(res.status().as_u16(), 200);
    assert!(res.headers()["content-type"].to_str().unwrap_or_default().starts_with("text/html"));
    let body = res.text().await.expect("body");
    assert!(body.contains("<html") && body.contains("foftsim"), "{}", &body[..body.len().min(200)]);
    let js = app.client.get(app.url("/js/main.js")).send().await.expect("request");
    assert_eq!(js.status().as_u16(), 200);
    assert!(js.headers()["content-type"].to_str().unwrap_or_default().contains("javascript"));
    // Past the files, an unknown path is still a problem document.
    let missing = app.client.get(app.url("/no/such/file")).send().await.expect("request");
    assert_eq!(missing.status().as_u16(), 404);
    assert_eq!(missing.headers()["content-type"], "application/problem+json");
}
