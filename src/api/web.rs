//! The dashboard (`web/`) built into the binary, so an installed binary serves it wherever it runs; `--web-dir`
//! serves a folder instead (while editing the dashboard). A changed file in `web/` is picked up by the next
//! build; a new file needs this module to be rebuilt (`touch src/api/web.rs`). Swagger UI (`web/vendor/swagger-ui/`,
//! swagger-ui-dist with our `swagger-initializer.js`) is served from the same built-in copy at `/docs/`.

use axum::extract::Path;
use axum::http::{HeaderValue, Method, StatusCode, Uri, header};
use axum::response::{IntoResponse, Redirect, Response};
use include_dir::{Dir, include_dir};

use super::error::ApiError;

static WEB: Dir<'static> = include_dir!("$CARGO_MANIFEST_DIR/web");

/// Fallback handler: the embedded file at the request's path (`index.html` for a folder), else a 404 problem.
pub async fn embedded(method: Method, uri: Uri) -> Response {
    if method != Method::GET && method != Method::HEAD {
        let mut res = ApiError::MethodNotAllowed.into_response();
        res.headers_mut().insert(header::ALLOW, HeaderValue::from_static("GET, HEAD"));
        return res;
    }
    let path = uri.path().trim_start_matches('/');
    if path.split('/').any(|seg| seg == ".." || seg.starts_with('.')) {
        return ApiError::NotFound("no such route or file".into()).into_response();
    }
    let file = if path.is_empty() || path.ends_with('/') { format!("{path}index.html") } else { path.to_owned() };
    match WEB.get_file(&file) {
        Some(f) => file_response(&file, f.contents()),
        None if WEB.get_dir(path).is_some() => Redirect::permanent(&format!("/{path}/")).into_response(),
        None => ApiError::NotFound("no such route or file".into()).into_response(),
    }
}

/// Where Swagger UI's files are in the built-in `web/`.
const SWAGGER_UI: &str = "vendor/swagger-ui";

/// `GET /docs`: to the folder, so that Swagger UI's relative links resolve (303, as utoipa-swagger-ui answered).
pub async fn docs_redirect() -> Redirect {
    Redirect::to("/docs/")
}

/// `GET /docs/`: Swagger UI's page.
pub async fn docs_index() -> Response {
    docs_file(Path(String::from("index.html"))).await
}

/// `GET /docs/{file}`: one of Swagger UI's files (one level, no folders), else a 404 problem.
pub async fn docs_file(Path(file): Path<String>) -> Response {
    if file.contains('/') || file.starts_with('.') {
        return ApiError::NotFound("no such file of the docs".into()).into_response();
    }
    let path = format!("{SWAGGER_UI}/{file}");
    match WEB.get_file(&path) {
        Some(f) => file_response(&path, f.contents()),
        None => ApiError::NotFound("no such file of the docs".into()).into_response(),
    }
}

fn file_response(path: &str, contents: &'static [u8]) -> Response {
    let mime = mime_guess::from_path(path).first_or_octet_stream();
    let mut res = (StatusCode::OK, contents).into_response();
    if let Ok(v) = HeaderValue::from_str(mime.as_ref()) {
        res.headers_mut().insert(header::CONTENT_TYPE, v);
    }
    res.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    res
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_file_of_the_web_folder_is_built_in() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/web");
        fn walk(dir: &std::path::Path, root: &std::path::Path, out: &mut Vec<String>) {
            for e in std::fs::read_dir(dir).expect("web/").flatten() {
                let p = e.path();
                if p.is_dir() {
                    walk(&p, root, out);
                } else {
                    out.push(p.strip_prefix(root).expect("under web/").to_string_lossy().into_owned());
                }
            }
        }
        let mut on_disk = Vec::new();
        walk(std::path::Path::new(dir), std::path::Path::new(dir), &mut on_disk);
        for f in &on_disk {
            let built_in = super::WEB.get_file(f).map(|x| x.contents().to_vec());
            let now = std::fs::read(std::path::Path::new(dir).join(f)).ok();
            assert_eq!(built_in, now, "{f} differs from the built-in copy: rebuild (touch src/api/web.rs)");
        }
        assert!(super::WEB.get_file("index.html").is_some());
    }

    #[test]
    fn swagger_ui_is_built_in_with_its_licence_and_our_configuration() {
        let file = |name: &str| {
            let path = format!("{}/{name}", super::SWAGGER_UI);
            let f = super::WEB.get_file(&path).unwrap_or_else(|| panic!("{path} is built in"));
            String::from_utf8_lossy(f.contents()).into_owned()
        };
        assert!(file("index.html").contains("./swagger-initializer.js"));
        assert!(file("swagger-ui-bundle.js").contains("SwaggerUIBundle"));
        assert!(file("LICENSE").contains("Apache License"));
        let init = file("swagger-initializer.js");
        assert!(init.contains(r#""url": "/openapi.json""#) && init.contains(r#""validatorUrl": "none""#), "{init}");
        assert!(!init.contains("petstore"), "{init}");
    }
}
