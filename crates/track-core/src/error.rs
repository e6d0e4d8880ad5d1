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
}

fn step_suffix(step: Option<usize>) -> String {
    match step {
        Some(k) => format!(" at step {k}"),
        None => String::new(),
    }
}

/// Shorthand for `Result<T, track_core::Error>`.
pub type Result<T> = core::result::Result<T, Error>;
