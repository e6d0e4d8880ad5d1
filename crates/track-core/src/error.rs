//! The error type of `track-core`.

use thiserror::Error;

/// Everything that can go wrong in `track-core`.
///
/// Each variant names the input (`what`, `matrix`) and, where there is one, the time step
/// at which the problem appeared, so that a message points at the faulty datum.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// A value that must be finite is NaN or infinite.
    #[error("{what} is not finite (at index {index})")]
    NonFinite {
        /// The input that holds the value.
        what: &'static str,
        /// The position of the first non-finite value (a step, or a flat matrix index).
        index: usize,
    },
    /// A matrix that must be symmetric is not.
    #[error("{matrix} is not symmetric (|a_ij - a_ji| = {asymmetry:e} at ({row}, {col}))")]
    NotSymmetric {
        /// The matrix.
        matrix: &'static str,
        /// Row of the worst asymmetry.
        row: usize,
        /// Column of the worst asymmetry.
        col: usize,
        /// Size of the worst asymmetry.
        asymmetry: f64,
    },
    /// A covariance that must be positive semi-definite has a negative eigenvalue.
    #[error("{matrix} is not positive semi-definite (smallest eigenvalue {min_eigenvalue:e})")]
    NotPositiveSemiDefinite {
        /// The matrix.
        matrix: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// A matrix that must be positive definite (a measurement noise, an innovation or a
    /// predicted covariance to be factorised) is not, numerically.
    #[error("{matrix} is not positive definite{}", step_suffix(*.step))]
    NotPositiveDefinite {
        /// The matrix.
        matrix: &'static str,
        /// The time step (1-based, as the measurements) where it happened, if in a sequence.
        step: Option<usize>,
    },
    /// Sizes that must agree do not.
    #[error("{what}: expected length {expected}, found {found}")]
    DimensionMismatch {
        /// The input whose size is wrong.
        what: &'static str,
        /// The size that was expected.
        expected: usize,
        /// The size that was given.
        found: usize,
    },
    /// A sequence that must not be empty is empty.
    #[error("{what} is empty")]
    EmptySequence {
        /// The sequence.
        what: &'static str,
    },
    /// An input's entry at one time step is invalid (a hand-edited [`crate::FilterOutput`]
    /// given to the smoother, for instance): `source` says how.
    #[error("step {step}: {source}")]
    AtStep {
        /// The time step (0 for the prior's `x_0`, else 1-based as the measurements).
        step: usize,
        /// What is wrong with the entry.
        source: Box<Error>,
    },
    /// A scalar parameter is outside its domain.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What the domain is.
        reason: &'static str,
    },
    /// A model cannot be fitted: too few components were observed.
    #[error(
        "too few fixes to fit the model: {observed} observed components, at least {needed} needed"
    )]
    TooFewFixes {
        /// The observed components (each fix counts its observed coordinates).
        observed: usize,
        /// The fewest the fit accepts.
        needed: usize,
    },
    /// An optimiser did not converge; its last state is kept.
    #[error(
        "the fit did not converge after {iterations} iterations ({reason}); last state: \
         viscosity {:e}, accel_psd {:e}, meas_std {:e}, log-likelihood {log_likelihood}",
        last[0], last[1], last[2]
    )]
    NotConverged {
        /// Why it stopped.
        reason: String,
        /// The iterations done (0 when the optimiser stopped with an error, whose count of
        /// evaluations is then in `reason`).
        iterations: u64,
        /// The last parameters `[g, q, σ]` (1/s, m²/s³, metres): the optimiser's last
        /// state, or the best point evaluated when it stopped with an error.
        last: [f64; 3],
        /// The log-likelihood there (NaN if it could not be evaluated).
        log_likelihood: f64,
    },
    /// The observed information at a fit's estimate is not positive definite, or so flat in
    /// some direction that a parameter is not identified (a saddle or a ridge towards 0 or
    /// infinity): no standard errors.
    #[error(
        "the observed information at the estimate (viscosity {:e}, accel_psd {:e}, meas_std {:e}) \
         is not positive definite or is numerically flat (smallest eigenvalue {min_eigenvalue:e}): \
         a parameter is not identified by the log",
        estimate[0], estimate[1], estimate[2]
    )]
    InformationNotPositiveDefinite {
        /// The estimate `[g, q, σ]`.
        estimate: [f64; 3],
        /// The smallest eigenvalue of the information (log coordinates).
        min_eigenvalue: f64,
    },
    /// An observation model's measurement function or Jacobian is undefined at the state
    /// (a range-bearing radar at the target's position: range zero). The filters wrap it
    /// in [`Error::AtStep`] with the step.
    #[error("the observation is undefined: {what}")]
    ObservationUndefined {
        /// What is undefined, and why.
        what: &'static str,
    },
}

fn step_suffix(step: Option<usize>) -> String {
    match step {
        Some(k) => format!(" at step {k}"),
        None => String::new(),
    }
}

/// Shorthand for `Result<T, track_core::Error>`.
pub type Result<T> = core::result::Result<T, Error>;
