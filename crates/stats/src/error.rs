//! The one error type: an argument outside its allowed range, named with that range.

/// An argument that the functions of this crate refuse (data values are never an error: missing ones are counted).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatsError {
    /// A requested percentile is NaN or outside [0, 100].
    #[error("percentile {p} must be in [0, 100]")]
    PercentOutOfRange { p: f64 },
    /// Percentiles of a slice with no finite value.
    #[error("values must contain at least one finite value")]
    NoValidValues,
    /// More successes than trials.
    #[error("successes ({successes}) must be in [0, n = {n}]")]
    SuccessesExceedTrials { successes: u64, n: u64 },
    /// Two slices that must have the same length do not.
    #[error("lengths must be equal: {what} has {got}, expected {expected}")]
    LengthMismatch { what: &'static str, got: usize, expected: usize },
}
