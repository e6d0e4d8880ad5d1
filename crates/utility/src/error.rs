//! The error type of `utility`.

use thiserror::Error;

/// Everything that can go wrong in `utility`.
///
/// Each variant names the input (`name`, `what`) and, where there is one, the offending
/// value or index, so that a message points at the faulty datum.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// A scalar parameter (a radius, a weight, a length scale, a width, a discount) is
    /// outside its domain or not finite.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What the domain is.
        reason: &'static str,
    },
    /// Two parameters are each valid but not together (for example `r2 < r1`).
    #[error("{what}: {first} = {first_value} and {second} = {second_value} ({reason})")]
    InconsistentParameters {
        /// The utility or object whose parameters disagree.
        what: &'static str,
        /// The first parameter.
        first: &'static str,
        /// Its value.
        first_value: f64,
        /// The second parameter.
        second: &'static str,
        /// Its value.
        second_value: f64,
        /// The rule that is broken.
        reason: &'static str,
    },
    /// A position, a path or a noise offset is NaN or infinite.
    #[error("{what} is not finite (at index {index})")]
    NonFinite {
        /// The input that holds the value.
        what: &'static str,
        /// The index of the first non-finite value (a flat index into the input).
        index: usize,
    },
    /// Sizes that must agree do not (a strategy's horizon or drone count against a
    /// scenario set's, a path's length, an output buffer).
    #[error("{what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// The input whose size is wrong.
        what: &'static str,
        /// The size that was expected.
        expected: usize,
        /// The size that was given.
        found: usize,
    },
    /// A sequence that must not be empty is empty (no scenarios, a zero horizon).
    #[error("{what} is empty")]
    Empty {
        /// The sequence.
        what: &'static str,
    },
    /// A forecast's state has fewer components than the spatial dimension, so its first
    /// `D` components cannot be the target's position.
    #[error("a forecast state of {state} components cannot hold a {dimension}-D position")]
    StateTooSmall {
        /// The state size `S`.
        state: usize,
        /// The spatial dimension `D`.
        dimension: usize,
    },
    /// A sampler of target paths failed.
    #[error("target path sampler failed for scenario {scenario}: {message}")]
    Sampler {
        /// The scenario being drawn.
        scenario: usize,
        /// The sampler's message.
        message: String,
    },
    /// A covariance that must be positive definite (to be factorised) is not.
    #[error("{what} is not positive definite")]
    NotPositiveDefinite {
        /// The matrix.
        what: &'static str,
    },
    /// A numerical method did not reach its tolerance.
    #[error("{what} did not converge (last change {change:e} after {iterations} refinements)")]
    NotConverged {
        /// The method.
        what: &'static str,
        /// The size of the last refinement's change.
        change: f64,
        /// The number of refinements made.
        iterations: usize,
    },
    /// An error of `track-core` (drawing from a forecast, checking a covariance).
    #[error(transparent)]
    Track(#[from] track_core::Error),
}

/// Shorthand for `Result<T, utility::Error>`.
pub type Result<T> = core::result::Result<T, Error>;

/// Checks that `value` is finite and `>= 0`.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    if !value.is_finite() {
        return Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be finite",
        });
    }
    if value < 0.0 {
        return Err(Error::InvalidParameter {
            name,
            value,
            reason: "must not be negative",
        });
    }
    Ok(value)
}

/// Checks that `value` is finite and `> 0`.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    if !value.is_finite() {
        return Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be finite",
        });
    }
    if value <= 0.0 {
        return Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be positive",
        });
    }
    Ok(value)
}
