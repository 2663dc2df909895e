//! foftsim: simulations of fractional fixed-time sliding-mode controllers for Euler–Lagrange systems.
//!
//! Data flows one way: [`spec`] (JSON experiment spec) → [`sim`] (numerical core, no I/O) → [`result`] (wire types).

/// HTTP handlers, wire types, problem+json errors and the OpenAPI document.
pub mod api;
/// `foftsim simulate`.
pub mod cli;
/// Command line and environment configuration of the binary.
pub mod config;
/// `foftsim dynamics`: a URDF model's rigid-body dynamics at one state.
pub mod dynamics;
/// The job system: bounded queue, workers on blocking threads, progress, cancellation, recovery.
pub mod jobs;
/// Models a spec can name (built-in, registry, file): the resolver interface.
pub mod models;
/// The model registry: summaries of built-in and uploaded URDF models, and the cached resolver of uploaded ones.
pub mod registry;
/// Wire types of results (metrics, trajectory) and CSV output.
pub mod result;
/// One call from a spec to a result, used by the CLI and the service workers.
pub mod runner;
/// Numerical core: plant, fractional operators, controllers, time stepping, metrics. No I/O, no JSON.
pub use foftsim_sim as sim;
/// The JSON experiment spec: defaults, validation, conversion into core types.
pub mod spec;
/// Building, running and stopping the service.
pub mod startup;
/// The embedded SQLite database: experiments, trajectories, migrations.
pub mod store;
/// Studies: sweeps and Monte Carlo over a base spec, validation, expansion into child specs, bucket summaries.
pub mod study;
/// Logging setup through `tracing`.
pub mod telemetry;
/// The stateless worker on PostgreSQL (`foftsim worker`): claims, leases, heartbeats, rescue, fenced completion.
pub mod worker;
