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
