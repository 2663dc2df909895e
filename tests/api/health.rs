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

/// `/docs` is the vendored Swagger UI (web/vendor/swagger-ui/): the page loads every file it names, with its
/// content type, and its configuration reads this service's `/openapi.json`.
#[tokio::test]
async fn swagger_ui_loads_from_docs_and_reads_the_openapi_document() {
    let app = spawn_app().await;
    let res = app.client.get(app.url("/docs")).send().await.expect("request");
    assert_eq!(res.url().path(), "/docs/", "/docs redirects to the folder, so relative links resolve");
    assert_eq!(res.status(), 200);
    assert!(res.headers()["content-type"].to_str().unwrap_or_default().starts_with("text/html"));
    let page = res.text().await.expect("html");
    let linked: Vec<&str> = page
        .split(['"', '\''])
        .filter(|s| s.starts_with("./") || s.ends_with(".css") || s.ends_with(".js") || s.ends_with(".png"))
        .filter(|s| !s.contains(' '))
        .collect();
    for file in ["swagger-ui.css", "index.css", "swagger-ui-bundle.js", "swagger-ui-standalone-preset.js"] {
        assert!(linked.iter().any(|l| l.trim_start_matches("./") == file), "{file} in {linked:?}");
    }
    assert!(linked.iter().any(|l| l.trim_start_matches("./") == "swagger-initializer.js"), "{linked:?}");
    for file in &linked {
        let name = file.trim_start_matches("./");
        let res = app.client.get(app.url(&format!("/docs/{name}"))).send().await.expect("request");
        assert_eq!(res.status(), 200, "/docs/{name}");
        let ct = res.headers()["content-type"].to_str().unwrap_or_default().to_owned();
        let want = match name.rsplit('.').next() {
            Some("js") => "javascript",
            Some("css") => "text/css",
            _ => "image/png",
        };
        assert!(ct.contains(want), "/docs/{name}: {ct}");
        assert!(!res.bytes().await.expect("body").is_empty(), "/docs/{name}");
    }
    let init = app.get_text("/docs/swagger-initializer.js").await;
    assert!(init.contains(r#""url": "/openapi.json""#), "{init}");
    let bundle = app.get_text("/docs/swagger-ui-bundle.js").await;
    assert!(bundle.contains("SwaggerUIBundle"), "the bundle defines what the initializer calls");
    let res = app.client.get(app.url("/openapi.json")).send().await.expect("request");
    assert_eq!(res.headers()["content-type"], "application/json");
    let doc: serde_json::Value = res.json().await.expect("json");
    assert!(doc["openapi"].as_str().is_some_and(|v| v.starts_with("3.")), "{}", doc["openapi"]);
}
