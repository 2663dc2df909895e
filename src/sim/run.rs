//! Fixed-step simulation loop (stub; being written).

/// What an observer tells the loop after a progress report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// Receives progress at least every 10 ms of wall time and may stop the run.
pub trait Observer {
    /// `fraction` in [0, 1] of the steps done, `sim_time` the simulated time in s.
    fn progress(&mut self, fraction: f64, sim_time: f64) -> Flow;
}

/// An observer that never stops the run.
pub struct NoObserver;
impl Observer for NoObserver {
    fn progress(&mut self, _fraction: f64, _sim_time: f64) -> Flow {
        Flow::Continue
    }
}

/// Why a run ended without a result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("{quantity} became non-finite at t = {time} s")]
    NonFinite { time: f64, quantity: &'static str },
    #[error("cancelled at t = {time} s")]
    Cancelled { time: f64 },
}

impl SimError {
    /// The simulated time at which the run ended.
    pub fn time(&self) -> f64 {
        match self {
            Self::NonFinite { time, .. } | Self::Cancelled { time } => *time,
        }
    }
}

pub struct Scenario;
pub struct Trajectory;
impl Trajectory {
    pub fn into_columns(self) -> Vec<(String, Vec<f64>)> {
        todo!()
    }
}
pub struct RunOutput {
    pub trajectory: Trajectory,
    pub metrics: super::metrics::Metrics,
}
pub fn run(_s: &Scenario, _o: &mut dyn Observer) -> Result<RunOutput, SimError> {
    todo!()
}
