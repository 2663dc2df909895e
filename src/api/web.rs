//! The dashboard (`web/`) built into the binary, so an installed binary serves it wherever it runs; `--web-dir`
//! serves a folder instead (while editing the dashboard). A changed file in `web/` is picked up by the next
//! build; a new file needs this module to be rebuilt (`touch src/api/web.rs`).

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
        Some(f) => {
            let mime = mime_guess::from_path(&file).first_or_octet_stream();
            let mut res = (StatusCode::OK, f.contents()).into_response();
            if let Ok(v) = HeaderValue::from_str(mime.as_ref()) {
                res.headers_mut().insert(header::CONTENT_TYPE, v);
            }
            res.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
            res
        }
        None if WEB.get_dir(path).is_some() => Redirect::permanent(&format!("/{path}/")).into_response(),
        None => ApiError::NotFound("no such route or file".into()).into_response(),
    }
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
}
