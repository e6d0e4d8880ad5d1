//! Tolerances of the planner's tests, each with when it applies.

/// Relative agreement of two evaluations of the same expected utility on the same
/// scenarios by different summation orders (per-step sets vs whole-horizon evaluator):
/// a sum of `N T` terms of `O(1)` in double precision.
pub const SAME_SCENARIOS_REL: f64 = 1e-12;

/// Rounding slack when comparing a search result to its start on the same scenarios:
/// the accepted gains are exactly positive, the means are recomputed by a sum of `N`
/// values.
pub const ROUNDING_REL: f64 = 1e-12;

/// Absolute agreement (metres) of a drone position computed two ways by linearity:
/// swarm-dyn's noisy rollout from the start belief vs the mean rollout plus the
/// zero-command deviation. The same operations in another order on positions of
/// `O(100)` m over `O(10)` steps: a few hundred ulps at most.
pub const LINEAR_SPLIT_ABS: f64 = 1e-9;

/// Two-sided bound, in estimated standard errors, for a mean of `R = 40` independent
/// paired differences to count as zero: `P(|t_39| > 4) ≈ 3e-4` (Student t, 39 degrees of
/// freedom), so an unbiased estimator fails it about once in 3500 seeds.
pub const UNBIASED_T: f64 = 4.0;
