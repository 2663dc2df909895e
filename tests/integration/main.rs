//! The integration tests that need neither the HTTP service nor a database, as one test binary (each binary links
//! the whole crate, so one instead of six saves five links and five copies of the generic code they share; see
//! README, "Build and test times"). One module per former file: `cargo test --release --test integration flags::`
//! runs one of them.

mod defaults;
mod dynamics_cli;
mod flags;
mod options;
mod ranges;
mod spec_cli;
mod study;
