//! Tolerances of the `swarm-dyn` tests, each with when it applies and where its size
//! comes from.
//!
//! `ε = f64::EPSILON = 2.2e-16`; `ulp(x)` is the spacing of doubles at `x` (`ulp(6) =
//! 8.9e-16`, `ulp(100) = 1.4e-14`). A `_REL` constant multiplies a size (usually `1 +`
//! the larger magnitude); the others are absolute, in the unit of the compared value.
//! Statistical bounds (z-bounds, chi-square intervals) are not here: each is derived from
//! its test's level and number of comparisons in a comment beside the test.

// --- Exact up to rounding --------------------------------------------------------------

/// A value the code gets from exact inputs by one or two correctly rounded operations
/// (the command bound `g Vmax = 0.4 · 15 = 6`, the radius `sqrt 9 = 3`): within one ulp
/// of a value below 8 (`ulp(6) = 8.9e-16`), absolute.
pub const ONE_ULP: f64 = 1e-15;

/// A value of size up to ~10 (a clamped command's norm, a unit direction, a minimum-norm
/// command) from a handful of rounded operations (a norm, a division, a scaling),
/// absolute: ~100 ulps of 6; measured within 3 ulps.
pub const FEW_ULPS: f64 = 1e-13;

/// A value of size up to ~100 (metres, m/s, m², a one-sigma radius) computed by a short
/// chain of rounded operations (one structured step, a miss on the coasting path, a
/// 2x2 or 3x3 eigenvalue, an unobserved axis of an update), absolute: `ulp(100) =
/// 1.4e-14`, so ~70 ulps.
pub const FEW_FLOPS_ABS: f64 = 1e-12;

/// Relative agreement of a quantity computed by a short chain of rounded operations (a
/// norm, a projection, a few dozen steps of a recurrence, a sum of up to 50 gains) with
/// its exact or dense-algebra value, for values of size up to ~100: rounding grows as
/// `n ε` over `n <= 50` operations, ~1e-14; a few dozen ulps above that.
pub const FEW_FLOPS_REL: f64 = 1e-12;

// --- Two computations of the same model --------------------------------------------------

/// Relative agreement of two computations of the same discretised quantity (the crate's
/// `E`, `F`, `Q` against the closed forms; a velocity sample of the discrete model
/// against the exact `e^{-g t}` solution): both are a few rounded operations away from
/// the exact value, the matrix exponential's Padé approximant adds ~1e-15.
pub const CLOSED_FORM_REL: f64 = 1e-11;

/// Absolute agreement (per unit of the entries' size) of the structured per-axis step
/// and the dense `E x + F u` rollout over up to 60 steps, or of a reported miss with the
/// miss recomputed by dense algebra (positions up to ~40 reach radii against a miss of
/// at least 0.05 of one: a relative cancellation of <= 800 · 60 · ε ≈ 1e-11): rounding
/// only.
pub const ROLLOUT_REL: f64 = 1e-10;

/// The drone tracker (Joseph form, Cholesky solve) against the textbook dense Kalman
/// filter (explicit inverse, `(I - K G) P`) over 30 steps, relative to `1 +` the largest
/// entry: each step rounds both at ~10 ε, amplified by the innovation covariance's
/// condition number (`<= 1 + P/R`, a few for these covariances); the filter's error
/// dynamics contract, so the differences do not accumulate (~1e-15 expected, below
/// 1e-15 measured).
pub const FILTER_REL: f64 = 1e-11;

/// Relative slack on `Vmax` when checking speeds: the velocity is a convex combination
/// computed in floating point, so it can exceed the bound by a few ulps only.
pub const SPEED_REL: f64 = 1e-12;

// --- Optimality ---------------------------------------------------------------------------

/// The bound on the final miss of a reachable rendezvous, metres.
pub const REACHED_MISS: f64 = 1e-6;

/// How much a competing admissible command sequence (a random or perturbed one, or the
/// independent FISTA solver's) may "improve" on the rendezvous miss or effort before it
/// counts as a real improvement: the rounding of sums of up to 50 terms of size up to 1e4
/// (metres) is about 1e-12 relative; the constant leaves a 100x margin over it.
pub const OPTIMALITY_REL: f64 = 1e-10;

/// How much a brute-force grid minimum (which can never beat the true optimum) may
/// undercut our optimum, absolute: the objectives are misses (metres, <= 100), efforts
/// (`<= 2 U² = 72 (m/s²)²`) and follow costs (<= ~3e3 m²), each a few dozen rounded
/// operations from its exact value, so rounding is below `3e3 · 50 ε ≈ 3e-11`. The
/// slack matters only where the grid holds the optimum itself (a saturated `t_0 = ±U`),
/// as it does in the two-step effort test.
pub const BRUTE_FORCE_SLACK: f64 = 1e-9;

/// Residual of the KKT stationarity conditions, relative to the size of the gradient
/// terms: rounding only.
pub const KKT_REL: f64 = 1e-9;

// --- Placement margins --------------------------------------------------------------------

/// How far inside the reachable radius (relative) the "boundary" reachable points are
/// placed: the solver's own reach `U Σ α` and the placed distance are each within ~50 ε
/// relative of exact, so `1 - 1e-9` keeps the point strictly inside whatever the rounding.
pub const INSIDE_MARGIN: f64 = 1e-9;

/// How far beyond the reachable radius (relative) the "just unreachable" points are
/// placed: far enough that `dist > reach` survives the rounding of both (~1e-13), close
/// enough that the residual is tiny.
pub const UNREACHABLE_MARGIN: f64 = 1e-6;

// --- Long horizons and convergence --------------------------------------------------------

/// Relative accuracy of the one partial (unsaturated) command of a long-horizon
/// rendezvous whose point is just inside the reach: its demand `|d| - U Σ_sat α` is a
/// difference of sums of ~10^4 terms, ~sqrt(j) ε (j/m)² relative for a tail of m
/// commands (~1e-5 at j = 3·10^4, m = 1).
pub const PARTIAL_COMMAND_REL: f64 = 1e-4;

/// The follow controller has settled on a straight path (metres): once no command
/// saturates, the tracking error evolves by a linear map whose eigenvalues are 0 and
/// `0.585` for the paper drone (`g = 0.4 /s`, `D = 1 s`) and the default weight `w = 1`,
/// so from ~6.6 m at step 8 the error is ~3e-5 m by step 31; a centimetre (300 times
/// that) is the physical "on the path" bound.
pub const FOLLOW_SETTLED: f64 = 1e-2;

/// The follow controller's error at the 60th step (metres): the contraction of
/// [`FOLLOW_SETTLED`] predicts `6.6 · 0.585^52 ≈ 5e-12` (measured 5.0e-12), far above the
/// rounding floor of positions of ~500 m (`ulp(512) = 1.1e-13`); 1e-9 leaves a factor
/// 200 for a slower decay.
pub const FOLLOW_CONVERGED: f64 = 1e-9;

// --- The exact speed limit (conic solver) -------------------------------------------------

/// The final miss of a reachable exact rendezvous, relative to `1 + |P|` (metres): the
/// solver's answer is made exactly feasible (the equality residual spread, the cones
/// enforced by blending), so only the rounding of the rollout (~1e-14 relative) and of
/// the command-from-velocity algebra remain; 1e-9 leaves a wide margin.
pub const EXACT_HIT: f64 = 1e-9;

/// How far a competing feasible sequence (a grid point, a random perturbation) may
/// undercut the conic solver's effort, relative: Clarabel's default duality-gap tolerance
/// is 1e-8 (relative to the objective), and the feasibility repair moves the answer by
/// ~1e-8 of `Vmax`; 1e-6 leaves a 100x margin over their sum.
pub const EXACT_EFFORT_REL: f64 = 1e-6;

/// How far above the optimum the best of a 401 x 401 grid over `v_1` (spacing
/// `2 Vmax / 400 = 0.075 m/s`) may stay, relative: the effort is quadratic in `v_1`
/// around an interior optimum, so the nearest grid point is within `(0.075 / sqrt 2)²`
/// times the curvature (`~3 / f_v² ≈ 4.4`): ~1e-2 absolute on efforts of ~1-100; 5 %
/// relative covers the smallest efforts of the test's cases.
pub const GRID_EFFORT_REL: f64 = 5e-2;
