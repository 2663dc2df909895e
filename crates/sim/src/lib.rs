//! Numerical core: the Euler–Lagrange plant (Eq. 6), Riemann–Liouville operators, the FoFtNTSM (Eqs. 10, 13) and
//! FTSMC controllers, signals, fixed-step time stepping and metrics. No I/O, no async, no JSON in here.

pub mod control;
pub mod fractional;
pub mod metrics;
pub mod ndof;
pub mod plant;
pub mod rigid;
pub mod run;
pub mod signals;
pub mod sigpow;

pub use run::{Flow, Observer, RunOutput, Scenario, SimError, Trajectory, run};
