//! foftsim: simulations of fractional fixed-time sliding-mode controllers for Euler–Lagrange systems.
//!
//! Data flows one way: [`spec`] (JSON experiment spec) → [`sim`] (numerical core, no I/O) → [`result`] (wire types).

/// `foftsim simulate`.
pub mod cli;
/// Wire types of results (metrics, trajectory) and CSV output.
pub mod result;
/// One call from a spec to a result, used by the CLI and the service workers.
pub mod runner;
/// Numerical core: plant, fractional operators, controllers, time stepping, metrics. No I/O, no JSON.
pub mod sim;
/// The JSON experiment spec: defaults, validation, conversion into core types.
pub mod spec;
