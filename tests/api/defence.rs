//! Defence in depth: security headers on every response, the `Host` check against DNS rebinding, problem+json for
//! every error outside the API routes, Swagger UI without an outside validator, the dashboard built into the binary.

use std::io::{BufRead, BufReader};

use crate::helpers::{assert_problem, spawn_app};

#[tokio::test]
async fn every_response_carries_the_security_headers() {
    let app = spawn_app().await;
    let bad_spec = app.client.post(app.url("/experiments")).json(&serde_json::json!({"bogus": 1}));
    let requests = [
        app.client.get(app.url("/")),
        app.client.get(app.url("/healthz")),
        app.client.get(app.url("/openapi.json")),
        app.client.get(app.url("/docs/")),
        app.client.get(app.url("/no/such/path")),
        app.client.put(app.url("/healthz")),
        bad_spec,
    ];
    for req in requests {
        let res = req.send().await.expect("request");
        let h = res.headers();
        let get = |n: &str| h.get(n).and_then(|v| v.to_str().ok()).unwrap_or("").to_owned();
        let what = format!("{} {}", res.status(), res.url());
        assert_eq!(get("x-content-type-options"), "nosniff", "{what}");
        assert_eq!(get("x-frame-options"), "DENY", "{what}");
        assert_eq!(get("referrer-policy"), "no-referrer", "{what}");
        let csp = get("content-security-policy");
        assert!(csp.starts_with("default-src 'self';") && csp.contains("frame-ancestors 'none'"), "{what}: {csp}");
        assert!(!csp.contains("http"), "only this origin: {csp}");
    }
}

#[tokio::test]
async fn a_host_that_is_not_allowed_is_refused() {
    let app = spawn_app().await;
    let port = app.address.rsplit(':').next().expect("port").to_owned();
    for host in ["evil.example", &format!("evil.example:{port}"), "127.0.0.2", "localhost.evil.example"] {
        let res = app.client.get(app.url("/healthz")).header("host", host).send().await.expect("request");
        let p = assert_problem(res, 400).await;
        assert_eq!(p["type"], "urn:foftsim:problem:host-not-allowed", "{host}: {p}");
        assert!(p["detail"].as_str().is_some_and(|d| d.contains("--allowed-hosts")), "{p}");
    }
    for host in [format!("127.0.0.1:{port}"), format!("localhost:{port}"), "[::1]".to_owned()] {
        let res = app.client.get(app.url("/healthz")).header("host", &host).send().await.expect("request");
        assert_eq!(res.status(), 200, "{host}");
    }
}

#[tokio::test]
async fn errors_outside_the_api_are_problems() {
    let app = spawn_app().await;
    let p = assert_problem(app.client.put(app.url("/healthz")).send().await.expect("request"), 405).await;
    assert_eq!(p["type"], "urn:foftsim:problem:method-not-allowed");
    let res = app.client.delete(app.url("/")).send().await.expect("request");
    assert!(res.headers().get("allow").is_some(), "405 says what is allowed");
    assert_problem(res, 405).await;
    assert_problem(app.client.post(app.url("/openapi.json")).send().await.expect("request"), 405).await;
    let p = assert_problem(app.client.get(app.url("/no/such/path")).send().await.expect("request"), 404).await;
    assert_eq!(p["type"], "urn:foftsim:problem:not-found");
    assert_problem(app.client.get(app.url("/docs/no-such-file.js")).send().await.expect("request"), 404).await;
    assert_problem(app.client.get(app.url("/js/../../etc/passwd")).send().await.expect("request"), 404).await;
}

#[tokio::test]
async fn swagger_ui_has_no_outside_validator() {
    let app = spawn_app().await;
    let init = app.get_text("/docs/swagger-initializer.js").await;
    assert!(init.contains(r#""validatorUrl": "none""#), "{init}");
}

/// An installed binary: copied elsewhere and run from yet another folder, with no `web/` beside either, it still
/// serves the dashboard (built in), not a 404.
#[tokio::test]
async fn an_installed_binary_serves_the_dashboard() {
    let bin_dir = tempfile::tempdir().expect("temp dir");
    let cwd = tempfile::tempdir().expect("temp dir");
    let bin = bin_dir.path().join("foftsim");
    std::fs::copy(env!("CARGO_BIN_EXE_foftsim"), &bin).expect("copy the binary");
    let mut child = std::process::Command::new(&bin)
        .args(["--bind", "127.0.0.1:0", "--database", "sqlite://served.db", "--workers", "1"])
        .current_dir(cwd.path())
        .env_remove("FOFTSIM_WEB_DIR")
        .env("RUST_LOG", "info")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    // Killed however the test ends.
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let stderr = child.stderr.take().expect("stderr");
    let child = Kill(child);
    let mut lines = BufReader::new(stderr).lines().map_while(Result::ok);
    let addr = lines
        .find_map(|l| l.split("addr=").nth(1).map(|a| a.split_whitespace().next().unwrap_or("").to_owned()))
        .expect("the service logs its address");
    std::thread::spawn(move || lines.for_each(drop));
    let client = reqwest::Client::new();
    let res = client.get(format!("http://{addr}/")).send().await.expect("GET /");
    let status = res.status();
    let ct = res.headers().get("content-type").and_then(|v| v.to_str().ok()).unwrap_or("").to_owned();
    let html = res.text().await.expect("text");
    let js = client.get(format!("http://{addr}/js/main.js")).send().await.expect("GET a module");
    let js_status = js.status();
    let js_ct = js.headers().get("content-type").and_then(|v| v.to_str().ok()).unwrap_or("").to_owned();
    drop(child);
    assert_eq!(status, 200);
    assert!(ct.starts_with("text/html"), "{ct}");
    assert!(html.contains("<title>foftsim dashboard</title>"), "{html}");
    assert_eq!(js_status, 200);
    assert!(js_ct.contains("javascript"), "{js_ct}");
}
