//! Integration tests of the HTTP service, against the application bound to port 0 with a temporary database.
//!
//! One binary (so the service library is linked once), one module per feature; `helpers` starts the
//! application and reads its responses.

mod helpers;
#[path = "../pg_support/mod.rs"]
mod pg_support;

mod auth;
mod backends;
mod batches;
mod cancel;
mod contract;
mod defence;
mod edge;
mod errors;
mod events;
mod flags;
mod health;
mod idempotency;
mod list;
mod models;
mod ndof;
mod poses;
mod races;
mod restart;
mod storage;
mod streaming;
mod studies;
mod submit;
mod trajectory;
