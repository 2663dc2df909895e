//! Defence in depth on every response: the `Host` check (DNS rebinding: a page of another site, whose name was
//! pointed at 127.0.0.1, must not reach the token-less service), security headers, and every error outside the
//! API's own (an unknown path, a method a route does not have, a rejection of a layer) as problem+json.

use std::net::IpAddr;

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderName, HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::{PROBLEM_JSON, Problem};

/// The policy of every response: resources of this origin only (the dashboard and the vendored Swagger UI load
/// nothing from elsewhere), inline styles allowed because Swagger UI sets style attributes, `blob:` images because
/// the dashboard's PNG export draws its own SVG figure through one, no framing.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'; \
     object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// The host names a request may carry in `Host`.
#[derive(Debug, Clone, Default)]
pub struct AllowedHosts {
    /// `*`: any.
    pub any: bool,
    /// Any IP literal (the service is bound to 0.0.0.0 or [::]); a name still has to be listed.
    pub any_ip: bool,
    /// Lower-case names or IP literals without a port (IPv6 in brackets).
    pub names: Vec<String>,
}

impl AllowedHosts {
    /// `configured` (from `--allowed-hosts`; `*` for any) or, when empty, the loopback names and the bound
    /// address.
    pub fn new(configured: &[String], bound: IpAddr) -> Self {
        if configured.iter().any(|h| h.trim() == "*") {
            return Self { any: true, ..Self::default() };
        }
        let mut names: Vec<String> = configured.iter().map(|h| normalise(h)).filter(|h| !h.is_empty()).collect();
        let mut any_ip = false;
        if names.is_empty() {
            names.extend(["localhost", "127.0.0.1", "[::1]"].map(String::from));
            if bound.is_unspecified() {
                any_ip = true;
            } else {
                names.push(normalise(&bound.to_string()));
            }
        }
        Self { any: false, any_ip, names }
    }

    /// Whether a `Host` value (with or without a port) is allowed.
    pub fn allows(&self, host: &str) -> bool {
        if self.any {
            return true;
        }
        let host = normalise(host);
        self.names.contains(&host) || self.any_ip && host.trim_matches(['[', ']']).parse::<IpAddr>().is_ok()
    }
}

/// A host without its port, lower case, without a final dot; IPv6 in brackets.
fn normalise(host: &str) -> String {
    let host = host.trim().to_ascii_lowercase();
    let name = if let Some(rest) = host.strip_prefix('[') {
        rest.split_once(']').map_or(host.clone(), |(ip, _)| format!("[{ip}]"))
    } else if host.parse::<std::net::Ipv6Addr>().is_ok() {
        format!("[{host}]")
    } else {
        host.rsplit_once(':').map_or(host.as_str(), |(name, _)| name).to_owned()
    };
    name.trim_end_matches('.').to_owned()
}

/// Middleware, outermost: the host check, then the security headers and problem+json bodies on every response.
pub async fn defend(State(hosts): State<std::sync::Arc<AllowedHosts>>, req: Request, next: Next) -> Response {
    let host = req.headers().get(header::HOST).map(|h| h.to_str().unwrap_or("\u{fffd}").to_owned());
    let mut res = match host {
        // A request without `Host` (HTTP/1.0) comes from no browser, so not from a rebinding page.
        Some(host) if !hosts.allows(&host) => problem(
            StatusCode::BAD_REQUEST,
            "host-not-allowed",
            format!("the Host `{host}` is not served here; allow it with --allowed-hosts (FOFTSIM_ALLOWED_HOSTS)"),
        ),
        _ => next.run(req).await,
    };
    let status = res.status();
    let is_problem = res.headers().get(header::CONTENT_TYPE).is_some_and(|v| v.as_bytes() == PROBLEM_JSON.as_bytes());
    if (status.is_client_error() || status.is_server_error()) && !is_problem {
        let kind = match status {
            StatusCode::NOT_FOUND => "not-found",
            StatusCode::METHOD_NOT_ALLOWED => "method-not-allowed",
            _ => "http-error",
        };
        let detail = match status {
            StatusCode::NOT_FOUND => "no such route or file".to_owned(),
            StatusCode::METHOD_NOT_ALLOWED => "this path does not take this method".to_owned(),
            _ => status.canonical_reason().unwrap_or("error").to_lowercase(),
        };
        let mut replaced = problem(status, kind, detail);
        // Keep what the original said besides its body (`Allow`, `Retry-After`, …).
        for (name, value) in res.headers() {
            if name != header::CONTENT_TYPE && name != header::CONTENT_LENGTH {
                replaced.headers_mut().entry(name).or_insert_with(|| value.clone());
            }
        }
        res = replaced;
    }
    let h = res.headers_mut();
    let set = |h: &mut axum::http::HeaderMap, name: HeaderName, value: &'static str| {
        h.entry(name).or_insert(HeaderValue::from_static(value));
    };
    set(h, header::X_CONTENT_TYPE_OPTIONS, "nosniff");
    set(h, header::X_FRAME_OPTIONS, "DENY");
    set(h, header::CONTENT_SECURITY_POLICY, CONTENT_SECURITY_POLICY);
    set(h, header::REFERRER_POLICY, "no-referrer");
    set(h, HeaderName::from_static("cross-origin-opener-policy"), "same-origin");
    res
}

fn problem(status: StatusCode, kind: &str, detail: String) -> Response {
    let p = Problem {
        type_: format!("urn:foftsim:problem:{kind}"),
        title: status.canonical_reason().unwrap_or("Error").to_owned(),
        status: status.as_u16(),
        detail,
        errors: None,
    };
    let mut res = (status, Body::from(serde_json::to_vec(&p).unwrap_or_default())).into_response();
    res.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    res
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_allows_loopback_names_and_the_bound_address_only() {
        let h = AllowedHosts::new(&[], "127.0.0.1".parse().expect("ip"));
        for ok in ["127.0.0.1:8080", "localhost", "LOCALHOST:1", "[::1]:8080", "localhost."] {
            assert!(h.allows(ok), "{ok}");
        }
        for bad in ["evil.example", "evil.example:8080", "127.0.0.2", "10.0.0.1:8080", "localhost.evil.example"] {
            assert!(!h.allows(bad), "{bad}");
        }
        let h = AllowedHosts::new(&[], "192.168.1.5".parse().expect("ip"));
        assert!(h.allows("192.168.1.5:8080") && !h.allows("evil.example"));
        let h = AllowedHosts::new(&[], "0.0.0.0".parse().expect("ip"));
        assert!(h.allows("10.1.2.3:8080") && h.allows("[fe80::1]:80") && !h.allows("evil.example"));
        let h = AllowedHosts::new(&["sim.example.org".into()], "0.0.0.0".parse().expect("ip"));
        assert!(h.allows("sim.example.org:443") && !h.allows("localhost") && !h.allows("10.1.2.3"));
        assert!(AllowedHosts::new(&["*".into()], "127.0.0.1".parse().expect("ip")).allows("anything.example"));
    }
}
