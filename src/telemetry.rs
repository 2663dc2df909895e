//! Logging through `tracing`: one subscriber for the binary, configured by `RUST_LOG`.
//!
//! `RUST_LOG` takes comma-separated `target=level` directives and a bare default level (`info,sqlx=warn`), read by
//! tracing-subscriber's [`Targets`] filter: the span and field filters of `EnvFilter` (`[span]`, `{field}`) are not
//! supported, and for that `EnvFilter`'s regex engines (≈ 22 s of a cold build's CPU) are not compiled. A value that
//! does not parse is reported on standard error and the default is used.
//!
//! The HTTP layer (see [`crate::api::router`]) opens one span per request carrying its `x-request-id`, and logs
//! one INFO line when the response is sent.

use std::io::IsTerminal;

use tracing_subscriber::filter::Targets;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;

/// The filter used when `RUST_LOG` is unset: our INFO lines and request lines; SQL only when slow or failing.
pub const DEFAULT_FILTER: &str = "info,sqlx=warn";

/// Installs a global subscriber writing to standard error. Calling it twice is harmless (the second call is
/// ignored), so tests may call it from every test.
pub fn init_subscriber(default_filter: &str) {
    let _ = tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                .with_ansi(std::io::stderr().is_terminal())
                .with_target(false)
                .compact(),
        )
        .with(filter(std::env::var("RUST_LOG").ok().as_deref(), default_filter))
        .try_init();
}

/// The filter from `RUST_LOG` (when set and valid), else from `default_filter`.
fn filter(rust_log: Option<&str>, default_filter: &str) -> Targets {
    if let Some(directives) = rust_log.filter(|s| !s.trim().is_empty()) {
        match directives.parse::<Targets>() {
            Ok(targets) => return targets,
            Err(e) => eprintln!(
                "RUST_LOG={directives:?} is not a list of target=level directives ({e}); using {default_filter:?}"
            ),
        }
    }
    default_filter.parse().unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use tracing::Level;

    use super::*;

    #[test]
    fn rust_log_directives_set_levels_per_target() {
        let f = filter(Some("warn,foftsim=debug"), DEFAULT_FILTER);
        assert!(f.would_enable("foftsim::jobs", &Level::DEBUG));
        assert!(!f.would_enable("foftsim::jobs", &Level::TRACE));
        assert!(!f.would_enable("tower_http", &Level::INFO));
        assert!(f.would_enable("tower_http", &Level::WARN));
    }

    #[test]
    fn the_default_applies_when_rust_log_is_unset_empty_or_invalid() {
        for rust_log in [None, Some(""), Some("foftsim=loud")] {
            let f = filter(rust_log, DEFAULT_FILTER);
            assert!(f.would_enable("foftsim::api", &Level::INFO), "{rust_log:?}");
            assert!(!f.would_enable("sqlx::query", &Level::INFO), "{rust_log:?}");
            assert!(f.would_enable("sqlx::query", &Level::WARN), "{rust_log:?}");
        }
    }
}
