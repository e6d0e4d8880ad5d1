//! The error type of `track-mcmc`.

use thiserror::Error;

/// Everything that can go wrong in `track-mcmc`.
///
/// Settings are validated once before any work starts, so a bad setting fails fast with
/// the name of the setting; numerical failures name the matrix and the time step.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// An error of the underlying model or filter (`track-core`).
    #[error(transparent)]
    Core(#[from] track_core::Error),
    /// A run setting is outside its domain (zero chains, zero draws, zero thinning, ...).
    #[error("invalid setting {name} = {value}: {reason}")]
    InvalidSetting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: usize,
        /// What the domain is.
        reason: &'static str,
    },
    /// The thinning interval is larger than the number of post-warm-up iterations, so no
    /// draw would be kept.
    #[error("thinning interval {thin} is larger than the {draws} post-warm-up iterations")]
    ThinningLargerThanDraws {
        /// The thinning interval.
        thin: usize,
        /// The post-warm-up iterations.
        draws: usize,
    },
    /// A requested trace `(k, component)` is outside the path `x_0 .. x_n`.
    #[error("trace ({k}, {component}) is outside the path (k <= {n}, component < {states})")]
    TraceOutOfRange {
        /// The requested time index.
        k: usize,
        /// The requested state component.
        component: usize,
        /// The last time index `n`.
        n: usize,
        /// The state size `S`.
        states: usize,
    },
    /// The single-site sampler needs `Q⁻¹` (and `P0⁻¹`); a singular process noise (a
    /// noise that drives only some components) has none. Use the blocked sampler.
    #[error(
        "{matrix} is singular{} (reciprocal condition {rcond:e}): the single-site Gibbs \
         sampler needs its inverse; use the blocked (FFBS) sampler, which handles it exactly",
        step_suffix(*.step)
    )]
    SingularCovariance {
        /// The matrix (`process covariance Q`, `prior covariance P0`).
        matrix: &'static str,
        /// The step of the model it belongs to (1-based), if any.
        step: Option<usize>,
        /// Smallest over largest eigenvalue.
        rcond: f64,
    },
    /// A matrix that must be positive definite is not, numerically.
    #[error("{matrix} is not positive definite{}", step_suffix(*.step))]
    NotPositiveDefinite {
        /// The matrix.
        matrix: &'static str,
        /// The time step where it happened, if any.
        step: Option<usize>,
    },
    /// A prior or model parameter of the noise-learning sampler is outside its domain
    /// (a non-positive inverse-gamma shape or scale, degrees of freedom `ν <= 0`, ...).
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter (`process-noise prior shape`, `degrees of freedom`, ...).
        name: &'static str,
        /// Its value.
        value: f64,
        /// What the domain is.
        reason: &'static str,
    },
    /// A probability (a quantile, a credible level) is outside its domain.
    #[error("invalid {name} probability {value}: must lie in [0, 1] (a level in (0, 1))")]
    InvalidProbability {
        /// What the probability is for.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The unit process covariance `Q1_k` of a learned intensity is zero (no process
    /// noise at all), so `q` would not be identified.
    #[error("unit process covariance Q1 is zero at step {step}: the intensity q cannot be learned")]
    ZeroProcessNoise {
        /// The step (1-based).
        step: usize,
    },
    /// A Metropolis-Hastings move could not be evaluated: the log-density of the current
    /// state, of the proposal, or the proposal's density ratio is not a number (or the
    /// current state has zero density). The sampler stops with this error instead of
    /// rejecting: a chain whose every proposal is rejected keeps one value without a word.
    #[error(
        "the {mv} move cannot be evaluated at its proposal {proposal}: {what} is {value} \
         (a move that cannot be evaluated is an error, never a silent rejection)"
    )]
    MoveNotEvaluable {
        /// The move (`collapsed (q, s²)`, `degrees of freedom`).
        mv: &'static str,
        /// Which term failed (`current log-density`, `proposal log-density`,
        /// `proposal density ratio`).
        what: &'static str,
        /// Its value.
        value: f64,
        /// The 1-based count of the move's proposals when it failed.
        proposal: usize,
    },
    /// Diagnostics were asked of chains of different lengths or with too few draws.
    #[error("diagnostics need {what}")]
    BadChains {
        /// What was expected.
        what: &'static str,
    },
    /// Two options that this sampler cannot combine (the factored backward sampler of
    /// [`crate::BlockedGibbs::with_covariance_update`] and other sensors' fixes).
    #[error("unsupported combination: {what}")]
    Unsupported {
        /// What was asked for, and why it cannot be done.
        what: &'static str,
    },
    /// Every particle of the particle Gibbs sampler has zero weight at a step (each one
    /// lands where the fix has zero density, numerically): the fix is incompatible with
    /// the model, or the model's noise is far too small for it.
    #[error(
        "every particle has zero weight at step {step}: fix {step} is incompatible with the          model (an outlier beyond what its noise allows, or a range of zero)"
    )]
    ParticlesDegenerate {
        /// The step (1-based).
        step: usize,
    },
}

fn step_suffix(step: Option<usize>) -> String {
    match step {
        Some(k) => format!(" at step {k}"),
        None => String::new(),
    }
}

/// Shorthand for `Result<T, track_mcmc::Error>`.
pub type Result<T> = core::result::Result<T, Error>;
