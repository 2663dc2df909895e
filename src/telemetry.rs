//! Logging through `tracing`: one subscriber for the binary, configured by `RUST_LOG`.
//!
//! The HTTP layer (see [`crate::api::router`]) opens one span per request carrying its `x-request-id`, and logs
//! one INFO line when the response is sent.

use std::io::IsTerminal;

use tracing_subscriber::EnvFilter;

/// The filter used when `RUST_LOG` is unset: our INFO lines and request lines; SQL only when slow or failing.
pub const DEFAULT_FILTER: &str = "info,sqlx=warn";

/// Installs a global subscriber writing to standard error. Calling it twice is harmless (the second call is
/// ignored), so tests may call it from every test.
pub fn init_subscriber(default_filter: &str) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default_filter));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .compact()
        .try_init();
}
