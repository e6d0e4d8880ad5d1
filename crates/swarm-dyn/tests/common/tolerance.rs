//! Tolerances of the `swarm-dyn` tests, each with when it applies.

/// Relative agreement of two computations of the same discretised matrix entry (the
/// crate's `E`, `F`, `Q` against the closed forms): both are a few rounded operations
/// away from the exact value, the matrix exponential's Padé approximant adds ~1e-15.
pub const CLOSED_FORM_REL: f64 = 1e-11;

/// Absolute agreement (per unit of the entries' size) of the structured per-axis step
/// and the dense `E x + F u` rollout over up to 60 steps: rounding only.
pub const ROLLOUT_REL: f64 = 1e-10;

/// Relative slack on `Vmax` when checking speeds: the velocity is a convex combination
/// computed in floating point, so it can exceed the bound by a few ulps only.
pub const SPEED_REL: f64 = 1e-12;

/// The bound on the final miss of a reachable rendezvous, metres.
pub const REACHED_MISS: f64 = 1e-6;

/// How much a competing admissible command sequence may "improve" on the rendezvous
/// miss or effort before it counts as a real improvement: rounding of sums of up to 50
/// terms of size up to 1e4 (metres), relative 1e-12.
pub const OPTIMALITY_REL: f64 = 1e-10;

/// Residual of the KKT stationarity conditions, relative to the size of the gradient
/// terms: rounding only.
pub const KKT_REL: f64 = 1e-9;

/// Relative agreement of a quantity computed by a short chain of rounded operations (a
/// norm, a projection, a few dozen steps of a recurrence) with its exact value, for
/// values of size up to ~100: a few dozen ulps.
pub const FEW_FLOPS_REL: f64 = 1e-12;

/// Relative agreement of two different computations chained over a long horizon (up to
/// 10^4 steps or sums of that many terms), or of two algorithms for the same optimum:
/// rounding grows with the number of operations, ~1e4 · ε.
pub const LONG_CHAIN_REL: f64 = 1e-9;

/// How far beyond the reachable radius (relative) the "just unreachable" points are
/// placed: far enough that `dist > reach` survives the rounding of both (~1e-13), close
/// enough that the residual is tiny.
pub const UNREACHABLE_MARGIN: f64 = 1e-6;

/// Relative accuracy of the one partial (unsaturated) command of a long-horizon
/// rendezvous whose point is just inside the reach: its demand `|d| - U Σ_sat α` is a
/// difference of sums of ~10^4 terms, ~sqrt(j) ε (j/m)² relative for a tail of m
/// commands (~1e-5 at j = 3·10^4, m = 1).
pub const PARTIAL_COMMAND_REL: f64 = 1e-4;
