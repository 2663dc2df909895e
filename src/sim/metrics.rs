//! Metrics (stub).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedTimeBounds { pub t1: f64, pub t2: f64, pub t3: f64 }
impl FixedTimeBounds { pub fn total(&self) -> f64 { self.t1 + self.t2 + self.t3 } }
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Metrics {
    pub iae: Vec<f64>, pub ise: Vec<f64>, pub itae: Vec<f64>, pub rms_error: Vec<f64>,
    pub rms_error_after_transient: Vec<f64>, pub max_abs_error_after_transient: Vec<f64>,
    pub settling_time: Vec<Option<f64>>, pub control_effort: Vec<f64>, pub control_tv_rate: Vec<f64>,
    pub control_hf_rms: Vec<f64>, pub max_abs_torque: Vec<f64>, pub fixed_time_bounds: Option<FixedTimeBounds>,
    pub steps: u64,
}
