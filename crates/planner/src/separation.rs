//! Separation between drones at every instant of their planned (noise-free) paths, and
//! the distinct stations the seed gives drones that meet the target together.
//!
//! The planner checks separation on the drones' *continuous* mean paths, not only at
//! the sample instants: between two samples a drone's noise-free position is known in
//! closed form from the exact discretisation of its dynamics ([`IntervalMotion`]), and
//! the minimum distance between two such arcs over an interval is bracketed rigorously
//! by a branch and bound on a curvature bound ([`min_distance`], [`clears`]).
//!
//! Every plan the seed, the hill-climb and the receding horizon return with a
//! separation switched on passes `plan_conflict`; a candidate path is checked by
//! `drone_conflict` (the one airspace check of a candidate path: other airspace
//! checks, such as no-fly zones, sit beside it at the same call sites).

use nalgebra::SVector;
use swarm_dyn::{Command, DroneModel};
use utility::Utility;

use crate::error::{Error, Result};
use crate::problem::Problem;

/// The relative width below which the branch and bound stops splitting an interval it
/// cannot decide, and reports a conflict (conservative): `1e-9` of the interval `D`.
/// Only a minimum distance within about `M (1e-9 D)² / 8` (`M` the relative
/// acceleration bound) of the requirement is undecidable this way.
const MIN_RELATIVE_WIDTH: f64 = 1e-9;

/// The most intervals the branch and bound examines for one pair and one step before it
/// reports a conflict (conservative); far beyond what any decidable case needs (a
/// certified answer typically takes 1 to 30).
const MAX_NODES: usize = 4096;

/// The rounding margin, relative to the distances involved: the endpoint positions come
/// from the matrix recursion `E x + F u` and the interior ones from the closed form, so
/// the two agree to rounding only; every lower bound is lowered by this much.
const ROUNDING_MARGIN: f64 = 1e-10;

/// The noise-free motion of one drone over one interval: its state at the start of the
/// interval and the command held over it.
///
/// # Math
///
/// Per axis, `dv/dt = -g v + u` with `u` held over `[0, D]` (paper eq. 8, the
/// zero-order hold of the exact discretisation), so for `0 <= τ <= D`
///
/// ```text
/// p(τ) = p_0 + α(τ) v_0 + β(τ) u,     α(τ) = (1 - e^{-g τ}) / g,   β(τ) = (τ - α(τ)) / g
/// v(τ) = e^{-g τ} v_0 + (1 - e^{-g τ}) u / g
/// a(τ) = dv/dτ = e^{-g τ} (u - g v_0),        so  |a(τ)| <= |u - g v_0|
/// ```
///
/// (`α = τ`, `β = τ²/2` at `g = 0`); at `τ = D` this is the position of `E x + F u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalMotion<const D: usize> {
    /// The position at the start of the interval, metres.
    pub position: SVector<f64, D>,
    /// The velocity at the start of the interval, m/s.
    pub velocity: SVector<f64, D>,
    /// The command held over the interval, m/s².
    pub command: SVector<f64, D>,
    /// The viscosity `g`, 1/s.
    pub viscosity: f64,
}

impl<const D: usize> IntervalMotion<D> {
    /// The motion of a drone of `model` from `state` (positions then velocities) under
    /// `command`.
    pub fn new<const S: usize>(
        model: &DroneModel<S, D>,
        state: &SVector<f64, S>,
        command: &Command<D>,
    ) -> Self {
        Self {
            position: DroneModel::<S, D>::position(state),
            velocity: DroneModel::<S, D>::velocity(state),
            command: *command.value(),
            viscosity: model.params().viscosity,
        }
    }

    /// The position at time `tau` (seconds) into the interval.
    pub fn position_at(&self, tau: f64) -> SVector<f64, D> {
        let (a, b) = coefficients(self.viscosity, tau);
        self.position + self.velocity * a + self.command * b
    }

    /// A bound on the acceleration over the interval, `|u - g v_0|`, m/s².
    pub fn acceleration_bound(&self) -> f64 {
        (self.command - self.velocity * self.viscosity).norm()
    }
}

/// `(α(τ), β(τ))` of [`IntervalMotion`], without cancellation for small `g τ`.
fn coefficients(g: f64, tau: f64) -> (f64, f64) {
    let x = g * tau;
    if x < 1e-4 {
        // Taylor series to the term below rounding: α = τ (1 - x/2 + x²/6 - x³/24),
        // β = τ² (1/2 - x/6 + x²/24 - x³/120); the next terms are below x⁴/120 < 1e-18.
        let a = tau * (1.0 - x / 2.0 + x * x / 6.0 - x * x * x / 24.0);
        let b = tau * tau * (0.5 - x / 6.0 + x * x / 24.0 - x * x * x / 120.0);
        (a, b)
    } else {
        let a = -(-x).exp_m1() / g;
        (a, (tau - a) / g)
    }
}

/// A rigorous bracket of the minimum distance between two drones over one interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceBracket {
    /// A certified lower bound on the minimum distance, metres.
    pub lower: f64,
    /// An attained distance (an upper bound on the minimum), metres.
    pub upper: f64,
    /// The time into the interval (seconds) where `upper` is attained.
    pub at: f64,
}

/// The distance from the origin to the segment `[p, q]`.
fn segment_distance<const D: usize>(p: &SVector<f64, D>, q: &SVector<f64, D>) -> f64 {
    let e = q - p;
    let ee = e.norm_squared();
    if ee == 0.0 || !ee.is_finite() {
        return p.norm().min(q.norm());
    }
    let t = (-p.dot(&e) / ee).clamp(0.0, 1.0);
    (p + e * t).norm()
}

/// The relative motion `d(τ) = p_a(τ) - p_b(τ)` and the bound `M >= |d''(τ)|`.
struct Relative<'m, const D: usize> {
    a: &'m IntervalMotion<D>,
    b: &'m IntervalMotion<D>,
    curvature: f64,
}

impl<'m, const D: usize> Relative<'m, D> {
    fn new(a: &'m IntervalMotion<D>, b: &'m IntervalMotion<D>) -> Self {
        // With one viscosity, d'' = e^{-g τ} (Δu - g Δv): one norm, tighter than the sum.
        let curvature = if a.viscosity == b.viscosity {
            ((a.command - b.command) - (a.velocity - b.velocity) * a.viscosity).norm()
        } else {
            a.acceleration_bound() + b.acceleration_bound()
        };
        Self { a, b, curvature }
    }

    fn at(&self, tau: f64) -> SVector<f64, D> {
        self.a.position_at(tau) - self.b.position_at(tau)
    }

    /// A lower bound on `min |d|` over `[lo, hi]` from the endpoint values: the chord's
    /// distance less the interpolation error `M (hi - lo)² / 8`.
    ///
    /// # Math
    ///
    /// `d(τ) - ℓ(τ) = -∫ G(τ, s) d''(s) ds` with `ℓ` the chord through `d(lo)`, `d(hi)`
    /// and the Green's function `G >= 0`, `∫ G(τ, s) ds = (τ - lo)(hi - τ)/2 <= w²/8`,
    /// so `|d(τ) - ℓ(τ)| <= M w² / 8` for vectors as well.
    fn lower(&self, (lo, dlo): (f64, &SVector<f64, D>), (hi, dhi): (f64, &SVector<f64, D>)) -> f64 {
        let w = hi - lo;
        let scale = dlo.norm().max(dhi.norm());
        segment_distance(dlo, dhi) - self.curvature * w * w / 8.0 - ROUNDING_MARGIN * (1.0 + scale)
    }
}

/// The minimum distance between two drones' noise-free positions over one interval of
/// `interval` seconds, bracketed to within `tolerance` metres.
///
/// `start` and `end` are the relative positions `p_a - p_b` at `τ = 0` and `τ =
/// interval` (from the drones' mean states, so that the bracket agrees with the sampled
/// path exactly there); [`IntervalMotion::position_at`] gives the interior.
///
/// # Math
///
/// A branch and bound: on `[lo, hi]` the minimum of `|d|` lies in
/// `[dist(0, chord) - M w²/8, min(|d(lo)|, |d(hi)|)]`
/// (see [`IntervalMotion`] for `M`); intervals whose lower bound is within
/// `tolerance` of the best distance found are closed, the others are halved.
/// The error bound falls as `w²`, so a few halvings suffice.
///
/// # References
///
/// R. Horst, H. Tuy, *Global Optimization: Deterministic Approaches*, Springer 1996,
/// ch. IV (branch and bound with Lipschitz-type bounds).
pub fn min_distance<const D: usize>(
    a: &IntervalMotion<D>,
    b: &IntervalMotion<D>,
    interval: f64,
    start: &SVector<f64, D>,
    end: &SVector<f64, D>,
    tolerance: f64,
) -> DistanceBracket {
    let rel = Relative::new(a, b);
    let tolerance = tolerance.max(0.0);
    let (mut upper, mut at) = if start.norm() <= end.norm() {
        (start.norm(), 0.0)
    } else {
        (end.norm(), interval)
    };
    let mut closed = f64::INFINITY;
    let mut stack = vec![(0.0, *start, interval, *end)];
    let mut nodes = 0;
    while let Some((lo, dlo, hi, dhi)) = stack.pop() {
        nodes += 1;
        let lower = rel.lower((lo, &dlo), (hi, &dhi));
        if lower >= upper - tolerance {
            closed = closed.min(lower);
            continue;
        }
        if hi - lo <= MIN_RELATIVE_WIDTH * interval || nodes > 64 * MAX_NODES {
            closed = closed.min(lower);
            continue;
        }
        let mid = 0.5 * (lo + hi);
        let dm = rel.at(mid);
        if dm.norm() < upper {
            upper = dm.norm();
            at = mid;
        }
        stack.push((mid, dm, hi, dhi));
        stack.push((lo, dlo, mid, dm));
    }
    DistanceBracket {
        lower: closed.min(upper).max(0.0),
        upper,
        at,
    }
}

/// Whether two drones stay at least `required` metres apart over the whole interval,
/// certified: `true` only when the branch and bound proves it. A distance below
/// `required` at any examined instant is a conflict, and so (conservatively) is a case
/// the bound cannot decide within a width of `1e-9 D` (a minimum within rounding of
/// `required`).
///
/// `start` and `end` as in [`min_distance`].
pub fn clears<const D: usize>(
    a: &IntervalMotion<D>,
    b: &IntervalMotion<D>,
    interval: f64,
    start: &SVector<f64, D>,
    end: &SVector<f64, D>,
    required: f64,
) -> bool {
    if start.norm() < required || end.norm() < required {
        return false;
    }
    let rel = Relative::new(a, b);
    // The common case (drones far apart) is decided by the first bound, with no stack.
    if rel.lower((0.0, start), (interval, end)) >= required {
        return true;
    }
    let mut stack = [(0.0, *start, interval, *end); 64];
    let mut top = 1;
    let mut nodes = 0;
    while top > 0 {
        top -= 1;
        let (lo, dlo, hi, dhi) = stack[top];
        nodes += 1;
        if rel.lower((lo, &dlo), (hi, &dhi)) >= required {
            continue;
        }
        if hi - lo <= MIN_RELATIVE_WIDTH * interval || nodes > MAX_NODES || top + 2 > 64 {
            return false;
        }
        let mid = 0.5 * (lo + hi);
        let dm = rel.at(mid);
        if dm.norm() < required {
            return false;
        }
        stack[top] = (mid, dm, hi, dhi);
        stack[top + 1] = (lo, dlo, mid, dm);
        top += 2;
    }
    true
}

/// Two drones of a plan closer than the separation: which, over which interval, and
/// the best bracket of how close.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conflict {
    /// The first drone (the lower index).
    pub first: usize,
    /// The second drone.
    pub second: usize,
    /// The interval `k` (0-based: from step `k` to step `k + 1`).
    pub step: usize,
}

/// How the receding horizon holds a pair of drones that execution noise has brought
/// closer than the separation `s` at a re-plan ([`crate::RecedingSettings::recovery`],
/// [`crate::Problem::with_separation_recovering`]); every other pair is held to `s`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum SeparationRecovery {
    /// Drive the pair apart (the default): over interval `k` of the plan the pair is held
    /// to `min(s, L_k)`, with `L_k` a lower bound, over that interval, of the distance a
    /// reference escape keeps (each drone pushed straight away from the other at half
    /// its command bound `g Vmax`). Over the first interval this is at least
    /// `min(s, d0 - m)`, `m` the closing the drones' present velocities can force;
    /// afterwards the bound rises as fast as the escape opens the pair, to `s` once that
    /// is reachable. The receding horizon applies the same bound to a pair at least `s`
    /// apart that is closing too fast to be held to `s`, when no plan holds it there
    /// ([`crate::Problem::with_converging_pairs_relaxed`]).
    ///
    /// # Math
    ///
    /// With `ê = (p_i - p_j) / d0`, `x_i = v_i·ê`, `x_j = v_j·ê` the drones' velocities
    /// along it, `a = g Vmax` and `α(t) = (1 - e^{-g t}) / g`, `β(t) = (t - α(t)) / g`
    /// (the zero-order hold of paper eq. 8; [`IntervalMotion`]), the escape
    /// `u_i = (a_i / 2) ê`, `u_j = -(a_j / 2) ê` keeps the distance above its component
    /// along `ê`,
    ///
    /// ```text
    /// ρ(t) = d0 + α_i(t) x_i - α_j(t) x_j + (β_i(t) a_i + β_j(t) a_j) / 2  <=  |p_i(t) - p_j(t)|,
    /// L_k  <=  min_{t in [kD,(k+1)D]} ρ(t)
    /// ```
    ///
    /// `L_k` is that minimum exactly when both drones have one viscosity (`ρ` is then
    /// convex while the pair closes, increasing otherwise), else a lower bound over 16
    /// pieces of the interval (`α`, `β` increase, so on a piece each term is least at an
    /// end). Since `β >= 0`, `L_0 >= d0 - m` with the margin
    ///
    /// ```text
    /// m = α(D) (max(0, -x_i) + max(0, x_j))  <=  α(D) (|v_i| + |v_j|)  <=  2 Vmax α(D)  <=  2 Vmax D,
    /// ```
    ///
    /// the largest closing the present velocities bring about in one interval when the
    /// drones' commands do not push them together (`|v| <= Vmax` under the speed limit,
    /// paper section II.B). The escape keeps `>= L_k` over every interval, so the bound
    /// is met by a plan the seed falls back to (the escape at the full bound, which keeps
    /// the larger `ρ` with `a_i`, `a_j` in place of their halves) whenever its rendezvous
    /// sets do not. For a pair not closing at the re-plan (`x_i >= x_j`) and one
    /// viscosity, `L_k >= d0 + a β(kD)`: executed without noise, the pair is at least `s`
    /// apart after `K` re-plans, `K` the least `k` with `d0 + a β(kD) >= s`
    /// (`tests/separation.rs`).
    #[default]
    DriveApart,
    /// The rule before 2026-12-17: the pair is held to half its present distance `d0 / 2`
    /// over the whole plan. A plan exists, but nothing drives the pair apart: under
    /// execution noise its distance shrank re-plan after re-plan (kept as the negative
    /// control of the tests).
    HalfDistance,
}

/// The slack of [`SeparationRecovery::DriveApart`]'s bound, relative to `1 + d0` metres.
const RECOVERY_SLACK: f64 = 1e-6;

/// The pieces of an interval [`Escape::lower`] bounds separately for two drones of
/// different viscosities.
const ESCAPE_PIECES: usize = 16;

/// The separation a pair of drones is held to, per interval of the plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum PairBound {
    /// The same bound over every interval, metres.
    Constant(f64),
    /// [`SeparationRecovery::DriveApart`]'s bound `min(s, L_k)` over interval `k`.
    Recovering(Escape),
}

impl PairBound {
    /// The bound over interval `k` (0-based), metres.
    pub(crate) fn at(&self, k: usize) -> f64 {
        match self {
            Self::Constant(r) => *r,
            Self::Recovering(e) => e.bound(k),
        }
    }
}

/// The reference escape of [`SeparationRecovery::DriveApart`] for one pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Escape {
    separation: f64,
    d0: f64,
    /// The velocities along `ê`, m/s (`x_i`, `x_j`).
    along: [f64; 2],
    /// The viscosities `g`, 1/s.
    viscosity: [f64; 2],
    /// The command bounds `g Vmax`, m/s².
    push: [f64; 2],
    interval: f64,
}

impl Escape {
    /// `min(s, L_k)`, never below 0.
    fn bound(&self, k: usize) -> f64 {
        let l = self.lower(k);
        // Less `1e-6 (1 + d0)` m: a bound the pair attains at the re-plan itself (not
        // closing: `L_0 = d0`) is then decidable by the certified check ([`clears`]).
        (l.min(self.separation) - RECOVERY_SLACK * (1.0 + self.d0)).max(0.0)
    }

    /// `L_k`: the distance the reference escape keeps at least over interval `k`, a lower
    /// bound of `min ρ(t)` over `[kD, (k+1)D]` (see [`SeparationRecovery::DriveApart`]).
    ///
    /// With one viscosity `g` for both drones `ρ` is convex whenever the pair closes
    /// (`ρ'' = e^{-g t} (A - g Δ) > 0`, `Δ = x_i - x_j < 0`, `A = (a_i + a_j) / 2`) and
    /// increasing otherwise, so the minimum is `ρ` at `t* = ln(1 - g Δ / A) / g` (where
    /// `ρ' = 0`) clamped to the interval: exact. With two viscosities the interval is cut
    /// into [`ESCAPE_PIECES`] pieces and each piece bounded below by the least of its
    /// `α` terms (at an end: `α` increases) plus its `β` terms at its start (`β`
    /// increases).
    ///
    /// (Before 2026-12-18 every interval was bounded as one piece, which at `k = 0`
    /// credits the escape with no push at all: for two drones 13 m apart closing at
    /// 16 m/s the bound of the first interval was 2.9 m where the escape keeps 9.8 m.)
    fn lower(&self, k: usize) -> f64 {
        let (t0, t1) = (k as f64 * self.interval, (k + 1) as f64 * self.interval);
        let [gi, gj] = self.viscosity;
        let [xi, xj] = self.along;
        let rho = |t: f64| {
            let (ai, bi) = coefficients(gi, t);
            let (aj, bj) = coefficients(gj, t);
            self.d0 + ai * xi - aj * xj + 0.5 * (bi * self.push[0] + bj * self.push[1])
        };
        if gi == gj {
            let (g, delta, a) = (gi, xi - xj, 0.5 * (self.push[0] + self.push[1]));
            let t_star = if delta >= 0.0 {
                t0
            } else if a <= 0.0 {
                t1
            } else if g * (-delta) / a < 1e-12 || g == 0.0 {
                -delta / a
            } else {
                (-g * delta / a).ln_1p() / g
            };
            return rho(t_star.clamp(t0, t1));
        }
        let h = (t1 - t0) / ESCAPE_PIECES as f64;
        (0..ESCAPE_PIECES)
            .map(|n| {
                let (s0, s1) = (t0 + n as f64 * h, t0 + (n + 1) as f64 * h);
                let mut l = self.d0;
                for (side, sign) in [(0, 1.0), (1, -1.0)] {
                    let g = self.viscosity[side];
                    let x = sign * self.along[side];
                    let (a0, b0) = coefficients(g, s0);
                    let (a1, _) = coefficients(g, s1);
                    l += (a0 * x).min(a1 * x);
                    l += 0.5 * b0 * self.push[side];
                }
                l
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether the reference escape keeps the pair `s` apart over every one of the
    /// `horizon` intervals (`L_k >= s`, `k < horizon`).
    fn keeps_separation(&self, horizon: usize) -> bool {
        (0..horizon).all(|k| self.lower(k) >= self.separation)
    }
}

/// The separation a pair of drones is held to.
pub(crate) fn required<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    i: usize,
    j: usize,
) -> PairBound {
    let Some(sep) = problem.separation else {
        return PairBound::Constant(0.0);
    };
    let Some(recovery) = problem.relaxed_separation else {
        return PairBound::Constant(sep);
    };
    // The receding horizon: execution noise may have brought a pair closer than the
    // separation. Every other pair is held to the separation (not `min(s, 0.5 d0)`,
    // which also halved the bound of pairs between `s` and `2 s` apart).
    let starts = problem.starts();
    let (xi, xj) = (&starts[i].mean, &starts[j].mean);
    let rel = DroneModel::<S, D>::position(xi) - DroneModel::<S, D>::position(xj);
    let d0 = rel.norm();
    if d0 >= sep && !(problem.relax_converging && recovery == SeparationRecovery::DriveApart) {
        return PairBound::Constant(sep);
    }
    match recovery {
        SeparationRecovery::HalfDistance => PairBound::Constant(0.5 * d0),
        SeparationRecovery::DriveApart => {
            // Coincident estimates: any direction is a direction to escape along.
            let e = if d0 > 0.0 {
                rel / d0
            } else {
                SVector::<f64, D>::from_fn(|r, _| if r == 0 { 1.0 } else { 0.0 })
            };
            let (mi, mj) = (problem.model(i), problem.model(j));
            let escape = Escape {
                separation: sep,
                d0,
                along: [
                    DroneModel::<S, D>::velocity(xi).dot(&e),
                    DroneModel::<S, D>::velocity(xj).dot(&e),
                ],
                viscosity: [mi.params().viscosity, mj.params().viscosity],
                push: [
                    mi.speed_limit().command_bound(),
                    mj.speed_limit().command_bound(),
                ],
                interval: mi.interval(),
            };
            // A pair at least `s` apart ([`Problem::with_converging_pairs_relaxed`]):
            // held to `s` unless even the reference escape cannot keep it `s` apart.
            if d0 >= sep && escape.keeps_separation(problem.horizon()) {
                PairBound::Constant(sep)
            } else {
                PairBound::Recovering(escape)
            }
        }
    }
}

/// Whether [`Problem::with_converging_pairs_relaxed`] changes the bound of any pair of
/// `relaxed` (a problem with it set): some pair at least the separation apart is held to
/// a recovering bound. The receding horizon re-plans a failed re-plan relaxed only then.
pub(crate) fn relaxes_any<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    relaxed: &Problem<'_, U, S, D>,
) -> bool {
    let Some(sep) = relaxed.separation else {
        return false;
    };
    let nd = relaxed.drones();
    let pos = |i: usize| DroneModel::<S, D>::position(&relaxed.starts()[i].mean);
    (0..nd).any(|i| {
        (i + 1..nd).any(|j| {
            (pos(i) - pos(j)).norm() >= sep
                && matches!(required(relaxed, i, j), PairBound::Recovering(_))
        })
    })
}

/// The seed's last resort for a receding-horizon re-plan with a pair closer than the
/// separation, or closing too fast to be held to it
/// ([`SeparationRecovery::DriveApart`]): every drone of such a pair pushed at
/// its full command bound `g Vmax`, over the whole horizon, straight away from the other
/// drones it is too close to (the sum of the unit vectors from them); every other drone
/// coasts (command zero). `None` when no pair is too close or the rule is another.
///
/// For a pair too close to each other only, the difference of the two commands is
/// `(a_i + a_j) ê`, twice the reference escape's, so the pair keeps
/// [`SeparationRecovery::DriveApart`]'s bound at every interval.
pub(crate) fn escape_commands<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
) -> Result<Option<Vec<Command<D>>>> {
    let (Some(_), Some(SeparationRecovery::DriveApart)) =
        (problem.separation, problem.relaxed_separation)
    else {
        return Ok(None);
    };
    let apart = recovering_pairs(problem);
    if !apart.contains(&true) {
        return Ok(None);
    }
    pushed_apart(problem, &apart).map(Some)
}

/// The pairs held to a recovering bound, `apart[i nd + j]` (symmetric): closer than `s`,
/// or (with [`Problem::with_converging_pairs_relaxed`]) closing too fast to be held to it.
fn recovering_pairs<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
) -> Vec<bool> {
    let nd = problem.drones();
    let mut apart = vec![false; nd * nd];
    for i in 0..nd {
        for j in i + 1..nd {
            if matches!(required(problem, i, j), PairBound::Recovering(_)) {
                (apart[i * nd + j], apart[j * nd + i]) = (true, true);
            }
        }
    }
    apart
}

/// The seed's very last resort, after [`escape_commands`] and coasting both failed
/// (a pair held to `s` that the drones' present velocities bring closer over the
/// horizon, next to the pairs [`escape_commands`] pushes apart): starting from the
/// pairs [`escape_commands`] pushes apart (none if it has none), every pair whose
/// bound the commands break is added to them and the commands recomputed, until they
/// keep every bound or no pair is left to add. `None` when no pair is ever added
/// (nothing to push: the plan's conflict is not between drones) or the rule is another.
///
/// A pair held to `s` whose reference escape keeps it `s` apart is kept apart by its
/// own escape when it is the only pair of either drone, as in [`escape_commands`].
pub(crate) fn escape_widened<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
) -> Result<Option<Vec<Command<D>>>> {
    let (Some(_), Some(SeparationRecovery::DriveApart)) =
        (problem.separation, problem.relaxed_separation)
    else {
        return Ok(None);
    };
    let nd = problem.drones();
    let mut apart = recovering_pairs(problem);
    let mut commands = pushed_apart(problem, &apart)?;
    let mut added_any = false;
    // At most one pass per pair.
    for _ in 0..nd * nd {
        let states = mean_states(problem, &commands)?;
        let mut added = false;
        for i in 0..nd {
            for j in i + 1..nd {
                if apart[i * nd + j] {
                    continue;
                }
                let (a, b) = (
                    drone_path(problem, &states, &commands, i),
                    drone_path(problem, &states, &commands, j),
                );
                if pair_clear(a, b, 0, required(problem, i, j)).is_some() {
                    (apart[i * nd + j], apart[j * nd + i], added) = (true, true, true);
                }
            }
        }
        if !added {
            break;
        }
        added_any = true;
        commands = pushed_apart(problem, &apart)?;
    }
    Ok(added_any.then_some(commands))
}

/// Every drone in a pair of `apart` (`apart[i nd + j]`, symmetric) pushed at its full
/// command bound `g Vmax`, over the whole horizon, straight away from the drones it is
/// paired with (the sum of the unit vectors from them); every other drone coasts.
fn pushed_apart<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    apart: &[bool],
) -> Result<Vec<Command<D>>> {
    let (t, nd) = (problem.horizon(), problem.drones());
    let pos: Vec<SVector<f64, D>> = problem
        .starts()
        .iter()
        .map(|g| DroneModel::<S, D>::position(&g.mean))
        .collect();
    let mut commands = vec![Command::<D>::zero(); nd * t];
    for i in 0..nd {
        let mut away = SVector::<f64, D>::zeros();
        for j in (0..nd).filter(|&j| j != i && apart[i * nd + j]) {
            let rel = pos[i] - pos[j];
            let d = rel.norm();
            away += if d > 0.0 {
                rel / d
            } else {
                // Coincident: the lower index escapes along +x, the other along -x.
                SVector::<f64, D>::from_fn(|r, _| match (r, i < j) {
                    (0, true) => 1.0,
                    (0, false) => -1.0,
                    _ => 0.0,
                })
            };
        }
        let norm = away.norm();
        if norm == 0.0 {
            continue;
        }
        let model = problem.model(i);
        let value = away * (model.speed_limit().command_bound() / norm);
        let row = &mut commands[i * t..(i + 1) * t];
        for c in row.iter_mut() {
            *c = model.clamped_command(value)?;
        }
        // Under the exact limit a drone estimated above Vmax may need a smaller command.
        model.make_admissible(&problem.starts()[i].mean, row)?;
    }
    Ok(commands)
}

/// Whether drone `a` on `(states_a, commands_a)` and drone `b` on theirs clear each
/// other by `required` over the intervals `from..T`. `states_*` hold the mean states of
/// steps `0..=T` (`T + 1`), `commands_*` the `T` commands.
#[allow(clippy::too_many_arguments)]
pub(crate) fn pair_clear<const S: usize, const D: usize>(
    (model_a, states_a, commands_a): (&DroneModel<S, D>, &[SVector<f64, S>], &[Command<D>]),
    (model_b, states_b, commands_b): (&DroneModel<S, D>, &[SVector<f64, S>], &[Command<D>]),
    from: usize,
    required: PairBound,
) -> Option<usize> {
    let t = commands_a.len();
    let interval = model_a.interval();
    let pos = |x: &SVector<f64, S>| DroneModel::<S, D>::position(x);
    for k in from..t {
        let start = pos(&states_a[k]) - pos(&states_b[k]);
        let end = pos(&states_a[k + 1]) - pos(&states_b[k + 1]);
        // Far apart: the speeds bound how much closer the drones can get over the
        // interval before any closed form is evaluated.
        let a = IntervalMotion::new(model_a, &states_a[k], &commands_a[k]);
        let b = IntervalMotion::new(model_b, &states_b[k], &commands_b[k]);
        if !clears(&a, &b, interval, &start, &end, required.at(k)) {
            return Some(k);
        }
    }
    None
}

/// The first conflict of drone `i` on the candidate `(states, commands)` (steps
/// `0..=T` and `0..T`) with the other drones of the incumbent (`all_states[j (T + 1) +
/// k]`, `all_commands[j T + k]`), over the intervals `from..T`; `None` without a
/// separation.
///
/// This is the airspace check of a candidate path: the hill-climb's moves, the seed's
/// assignments and the warm starts pass through it.
pub(crate) fn drone_conflict<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    (all_states, all_commands): (&[SVector<f64, S>], &[Command<D>]),
    i: usize,
    (states, commands): (&[SVector<f64, S>], &[Command<D>]),
    from: usize,
) -> Option<Conflict> {
    problem.separation?;
    let (t, nd) = (problem.horizon(), problem.drones());
    for j in (0..nd).filter(|&j| j != i) {
        let other = (
            problem.model(j),
            &all_states[j * (t + 1)..(j + 1) * (t + 1)],
            &all_commands[j * t..(j + 1) * t],
        );
        let req = required(problem, i, j);
        if let Some(step) = pair_clear((problem.model(i), states, commands), other, from, req) {
            return Some(Conflict {
                first: i.min(j),
                second: i.max(j),
                step,
            });
        }
    }
    None
}

/// Drone `i`'s model, mean states `0..=T` and `T` commands out of drone-major
/// `states` (`[i (T + 1) + k]`) and `commands` (`[i T + k]`).
#[allow(clippy::type_complexity)]
fn drone_path<'s, U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &'s Problem<'_, U, S, D>,
    states: &'s [SVector<f64, S>],
    commands: &'s [Command<D>],
    i: usize,
) -> (
    &'s DroneModel<S, D>,
    &'s [SVector<f64, S>],
    &'s [Command<D>],
) {
    let t = problem.horizon();
    (
        problem.model(i),
        &states[i * (t + 1)..(i + 1) * (t + 1)],
        &commands[i * t..(i + 1) * t],
    )
}

/// The first conflict of a whole plan (`states[i (T + 1) + k]`, `commands[i T + k]`);
/// `None` when every pair clears the separation at every instant, or without one.
pub(crate) fn plan_conflict<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    states: &[SVector<f64, S>],
    commands: &[Command<D>],
) -> Option<Conflict> {
    problem.separation?;
    let nd = problem.drones();
    for i in 0..nd {
        for j in i + 1..nd {
            let (a, b) = (
                drone_path(problem, states, commands, i),
                drone_path(problem, states, commands, j),
            );
            if let Some(step) = pair_clear(a, b, 0, required(problem, i, j)) {
                return Some(Conflict {
                    first: i,
                    second: j,
                    step,
                });
            }
        }
    }
    None
}

/// The typed error of a plan that cannot be separated.
pub(crate) fn conflict_error(c: Conflict) -> Error {
    Error::NoSeparatedPlan {
        first: c.first,
        second: c.second,
        step: c.step,
    }
}

/// The mean states `0..=T` of every drone under drone-major `commands` (`[i (T + 1) +
/// k]`).
pub(crate) fn mean_states<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    commands: &[Command<D>],
) -> Result<Vec<SVector<f64, S>>> {
    let (t, nd) = (problem.horizon(), problem.drones());
    let mut states = vec![SVector::<f64, S>::zeros(); nd * (t + 1)];
    for i in 0..nd {
        let row = &mut states[i * (t + 1)..(i + 1) * (t + 1)];
        row[0] = problem.starts()[i].mean;
        let (head, tail) = row.split_at_mut(1);
        problem
            .model(i)
            .mean_path_into(&head[0], &commands[i * t..(i + 1) * t], tail)?;
    }
    Ok(states)
}

/// The closest approach of two drone paths over every instant of their `T` intervals:
/// `(bracket, interval k)` of the smallest minimum distance, to within `tolerance`
/// metres.
///
/// `states_*` hold the mean states of steps `0..=T`, `commands_*` the `T` commands.
///
/// # Errors
///
/// [`Error::DimensionMismatch`] unless both paths have `T + 1` states and `T >= 1`
/// commands.
pub fn closest_approach<const S: usize, const D: usize>(
    (model_a, states_a, commands_a): (&DroneModel<S, D>, &[SVector<f64, S>], &[Command<D>]),
    (model_b, states_b, commands_b): (&DroneModel<S, D>, &[SVector<f64, S>], &[Command<D>]),
    tolerance: f64,
) -> Result<(DistanceBracket, usize)> {
    let t = commands_a.len();
    for (what, found, expected) in [
        ("second path's commands", commands_b.len(), t),
        ("first path's states (T + 1)", states_a.len(), t + 1),
        ("second path's states (T + 1)", states_b.len(), t + 1),
    ] {
        if found != expected || t == 0 {
            return Err(Error::DimensionMismatch {
                what,
                expected,
                found,
            });
        }
    }
    let pos = |x: &SVector<f64, S>| DroneModel::<S, D>::position(x);
    let mut best: Option<(DistanceBracket, usize)> = None;
    for k in 0..t {
        let a = IntervalMotion::new(model_a, &states_a[k], &commands_a[k]);
        let b = IntervalMotion::new(model_b, &states_b[k], &commands_b[k]);
        let start = pos(&states_a[k]) - pos(&states_b[k]);
        let end = pos(&states_a[k + 1]) - pos(&states_b[k + 1]);
        let r = min_distance(&a, &b, model_a.interval(), &start, &end, tolerance);
        match &mut best {
            Some((bb, bk)) => {
                if r.upper < bb.upper {
                    *bb = DistanceBracket {
                        lower: r.lower.min(bb.lower),
                        ..r
                    };
                    *bk = k;
                } else {
                    bb.lower = bb.lower.min(r.lower);
                }
            }
            None => best = Some((r, k)),
        }
    }
    best.ok_or(Error::ZeroHorizon)
}

/// The seed's stations: the offset (metres, from the target) at which each drone meets
/// and then follows the target, so that drones that meet it together stay apart.
///
/// # Math
///
/// `Nd >= 2` stations on a circle of radius `r = 1.05 s / (2 sin(π / Nd))` (adjacent
/// stations `1.05 s` apart, `s` the separation) in the plane of the first two axes,
/// in the angular order of the drones' bearings from the target's first forecast
/// position, rotated to the circular mean of `bearing_(k) - 2 π k / Nd` so that each
/// drone's station faces it. In one dimension: points `1.05 s` apart in the drones'
/// order along the axis. One drone, or no separation: no offset.
pub(crate) fn stations<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    target: &SVector<f64, D>,
) -> Vec<SVector<f64, D>> {
    let Some(sep) = problem.separation else {
        return vec![SVector::<f64, D>::zeros(); problem.drones()];
    };
    let rel: Vec<SVector<f64, D>> = problem
        .starts()
        .iter()
        .map(|g| DroneModel::<S, D>::position(&g.mean) - target)
        .collect();
    stations_around(&rel, sep)
}

/// [`stations`] for drones at `rel` (their positions relative to the target) and the
/// separation `sep`.
fn stations_around<const D: usize>(rel: &[SVector<f64, D>], sep: f64) -> Vec<SVector<f64, D>> {
    let nd = rel.len();
    let mut out = vec![SVector::<f64, D>::zeros(); nd];
    if nd < 2 || sep <= 0.0 || D == 0 {
        return out;
    }
    let spacing = 1.05 * sep;
    let mut order: Vec<usize> = (0..nd).collect();
    if D == 1 {
        order.sort_by(|&a, &b| rel[a][0].total_cmp(&rel[b][0]));
        for (k, &i) in order.iter().enumerate() {
            out[i][0] = (k as f64 - (nd - 1) as f64 / 2.0) * spacing;
        }
        return out;
    }
    let bearing: Vec<f64> = rel.iter().map(|r| r[1].atan2(r[0])).collect();
    order.sort_by(|&a, &b| bearing[a].total_cmp(&bearing[b]).then(a.cmp(&b)));
    let step = 2.0 * std::f64::consts::PI / nd as f64;
    let (mut c, mut s) = (0.0, 0.0);
    for (k, &i) in order.iter().enumerate() {
        let phi = bearing[i] - step * k as f64;
        c += phi.cos();
        s += phi.sin();
    }
    let rotation = s.atan2(c);
    let radius = spacing / (2.0 * (std::f64::consts::PI / nd as f64).sin());
    for (k, &i) in order.iter().enumerate() {
        let theta = rotation + step * k as f64;
        out[i][0] = radius * theta.cos();
        out[i][1] = radius * theta.sin();
    }
    out
}

/// Scratch of [`move_conflict`]: one drone's candidate states and commands.
#[derive(Debug, Clone, Default)]
pub(crate) struct MoveScratch<const S: usize, const D: usize> {
    states: Vec<SVector<f64, S>>,
    commands: Vec<Command<D>>,
}

/// The first conflict the move `mv` of the incumbent `inc` would create (the moved
/// drone against every other, from the moved step on); `None` without a separation.
///
/// # Errors
///
/// As `swarm_dyn::DroneModel::mean_path_into` (never for an admissible move).
pub(crate) fn move_conflict<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    inc: &crate::engine::Incumbent<S, D>,
    mv: &crate::engine::Move<D>,
    scratch: &mut MoveScratch<S, D>,
) -> Result<Option<Conflict>> {
    if problem.separation.is_none() {
        return Ok(None);
    }
    let (t, i, k) = (problem.horizon(), mv.drone, mv.step);
    scratch.states.clear();
    scratch
        .states
        .extend_from_slice(&inc.states[i * (t + 1)..(i + 1) * (t + 1)]);
    scratch.commands.clear();
    scratch
        .commands
        .extend_from_slice(&inc.commands[i * t..(i + 1) * t]);
    scratch.commands[k] = mv.command;
    let (head, tail) = scratch.states.split_at_mut(k + 1);
    problem
        .model(i)
        .mean_path_into(&head[k], &scratch.commands[k..], tail)?;
    Ok(drone_conflict(
        problem,
        (&inc.states, &inc.commands),
        i,
        (&scratch.states, &scratch.commands),
        k,
    ))
}

/// The closest approach of any two drones of a plan over every instant of its mean
/// paths ([`crate::Plan::closest_approach`]): where the separation binds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestApproach {
    /// The first drone (the lower index).
    pub first: usize,
    /// The second drone.
    pub second: usize,
    /// The interval `k` (0-based) of the closest approach.
    pub step: usize,
    /// The time into the interval, seconds.
    pub time: f64,
    /// The distance attained there, metres (within [`ClosestApproach::TOLERANCE`] of the
    /// true minimum, and never below [`ClosestApproach::lower`]).
    pub distance: f64,
    /// A certified lower bound on the distance of every pair at every instant, metres.
    pub lower: f64,
    /// The separation the plan was held to, metres.
    pub separation: f64,
}

impl ClosestApproach {
    /// The bracket's width: 1 mm.
    pub const TOLERANCE: f64 = 1e-3;

    /// Whether the separation binds: the closest approach within 1 % (or 1 cm) of it.
    pub fn binds(&self) -> bool {
        self.distance <= self.separation + (0.01 * self.separation).max(0.01)
    }
}

/// The closest approach of a plan with a separation (`None` without one, or with one
/// drone).
pub(crate) fn plan_closest<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    states: &[SVector<f64, S>],
    commands: &[Command<D>],
) -> Result<Option<ClosestApproach>> {
    let Some(separation) = problem.separation else {
        return Ok(None);
    };
    let nd = problem.drones();
    let mut best: Option<ClosestApproach> = None;
    for i in 0..nd {
        for j in i + 1..nd {
            let (a, b) = (
                drone_path(problem, states, commands, i),
                drone_path(problem, states, commands, j),
            );
            let (r, step) = closest_approach(a, b, ClosestApproach::TOLERANCE)?;
            let lower = best.map_or(r.lower, |c| c.lower.min(r.lower));
            if best.is_none_or(|c| r.upper < c.distance) {
                best = Some(ClosestApproach {
                    first: i,
                    second: j,
                    step,
                    time: r.at,
                    distance: r.upper,
                    lower,
                    separation,
                });
            } else if let Some(c) = &mut best {
                c.lower = lower;
            }
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    //! The seed's stations and the figure's "binds" label against their specifications,
    //! each check run on a deliberately wrong layout as its negative control.
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::{ClosestApproach, stations_around};
    use nalgebra::{SVector, Vector1, Vector2};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    /// Every pair of stations at least `1.05 s` apart (to rounding).
    fn spaced(out: &[Vector2<f64>], sep: f64) -> bool {
        (0..out.len()).all(|i| {
            (i + 1..out.len()).all(|j| (out[i] - out[j]).norm() >= 1.05 * sep * (1.0 - 1e-12))
        })
    }

    /// The stations lie in the drones' cyclic bearing order, on one circle, evenly
    /// spaced, and rotated so that `Σ cos(bearing_i - station_angle_i)` is largest: a
    /// dense scan of 36 000 rotations of the same layout finds nothing better.
    fn facing(rel: &[Vector2<f64>], out: &[Vector2<f64>]) -> bool {
        let n = rel.len();
        let bearing: Vec<f64> = rel.iter().map(|r| r[1].atan2(r[0])).collect();
        let angle: Vec<f64> = out.iter().map(|s| s[1].atan2(s[0])).collect();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| bearing[a].total_cmp(&bearing[b]));
        // Consecutive drones in bearing order have stations 2π/n apart counter-clockwise.
        let step = 2.0 * PI / n as f64;
        // (Compared as unit vectors: a half turn is +π or -π by rounding.)
        let even = (0..n).all(|k| {
            let (a, b) = (order[k], order[(k + 1) % n]);
            let d = angle[b] - angle[a];
            (d.cos() - step.cos()).abs() < 1e-9 && (d.sin() - step.sin()).abs() < 1e-9
        });
        let radius = out[0].norm();
        let circle = out
            .iter()
            .all(|s| (s.norm() - radius).abs() < 1e-9 * radius);
        let score = |rot: f64| -> f64 {
            order
                .iter()
                .enumerate()
                .map(|(k, &i)| (bearing[i] - rot - step * k as f64).cos())
                .sum()
        };
        let rot = angle[order[0]];
        let best = (0..36_000)
            .map(|m| score(2.0 * PI * m as f64 / 36_000.0))
            .fold(f64::NEG_INFINITY, f64::max);
        even && circle && score(rot) >= best - 1e-6
    }

    #[test]
    fn planar_stations_are_spaced_ordered_and_face_their_drones() {
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        for case in 0..200 {
            let n = 2 + case % 5;
            let sep = rng.random_range(1.0..50.0);
            let rel: Vec<Vector2<f64>> = (0..n)
                .map(|_| {
                    let (r, a) = (rng.random_range(10.0..3000.0), rng.random_range(-PI..PI));
                    Vector2::new(r * a.cos(), r * a.sin())
                })
                .collect();
            let out = stations_around(&rel, sep);
            assert!(spaced(&out, sep), "case {case}: {out:?}");
            assert!(facing(&rel, &out), "case {case}: {rel:?} -> {out:?}");
            // Adjacent stations exactly 1.05 s apart: the circle is no larger than needed.
            let min = (1..n)
                .map(|j| (out[0] - out[j]).norm())
                .fold(f64::INFINITY, f64::min);
            assert!((min - 1.05 * sep).abs() < 1e-9 * sep, "case {case}: {min}");

            // Negative controls: the same layout in index order (a station not in front
            // of its drone when the index and bearing orders differ), and the layout
            // rotated by half a step.
            let bearing: Vec<f64> = rel.iter().map(|r| r[1].atan2(r[0])).collect();
            let mut by_bearing: Vec<usize> = (0..n).collect();
            by_bearing.sort_by(|&a, &b| bearing[a].total_cmp(&bearing[b]));
            let mut shuffled = out.clone();
            for (k, &i) in by_bearing.iter().enumerate() {
                shuffled[k] = out[i];
            }
            if n > 2 && shuffled != out {
                let cyclic_shift = (0..n).any(|s| (0..n).all(|k| shuffled[k] == out[(k + s) % n]));
                if !cyclic_shift {
                    assert!(
                        !facing(&rel, &shuffled),
                        "case {case}: index order accepted"
                    );
                }
            }
            let half = PI / n as f64;
            let rotated: Vec<Vector2<f64>> = out
                .iter()
                .map(|s| {
                    let (c, si) = (half.cos(), half.sin());
                    Vector2::new(c * s[0] - si * s[1], si * s[0] + c * s[1])
                })
                .collect();
            assert!(
                !facing(&rel, &rotated),
                "case {case}: rotated layout accepted"
            );
            // A circle one tenth too small breaks the spacing.
            let small: Vec<Vector2<f64>> = out.iter().map(|s| s * 0.9).collect();
            assert!(!spaced(&small, sep), "case {case}: small circle accepted");
        }
    }

    #[test]
    fn stations_on_a_line_are_centred_and_in_the_drones_order() {
        let rel = [
            Vector1::new(40.0),
            Vector1::new(-300.0),
            Vector1::new(5.0),
            Vector1::new(900.0),
        ];
        let out = stations_around(&rel, 10.0);
        // Order along the axis: drones 1, 2, 0, 3, at -1.5, -0.5, 0.5, 1.5 spacings.
        let want = [0.5, -1.5, -0.5, 1.5];
        for (s, w) in out.iter().zip(want) {
            assert!((s[0] - w * 10.5).abs() < 1e-12, "{out:?}");
        }
    }

    #[test]
    fn one_drone_or_no_separation_gets_no_offset() {
        let rel = [Vector2::new(100.0, 0.0), Vector2::new(0.0, 100.0)];
        assert!(
            stations_around(&rel, 0.0)
                .iter()
                .all(|s| *s == Vector2::zeros())
        );
        assert!(stations_around(&rel[..1], 10.0)[0] == SVector::<f64, 2>::zeros());
    }

    #[test]
    fn binds_within_one_percent_or_one_centimetre() {
        let at = |distance: f64, separation: f64| ClosestApproach {
            first: 0,
            second: 1,
            step: 0,
            time: 0.0,
            distance,
            lower: distance,
            separation,
        };
        // 1 % of 20 m is 0.2 m.
        assert!(at(20.0, 20.0).binds());
        assert!(at(20.19, 20.0).binds());
        assert!(!at(20.21, 20.0).binds());
        // Below 1 m separation the 1 cm floor rules.
        assert!(at(0.509, 0.5).binds());
        assert!(!at(0.511, 0.5).binds());
        // Far apart: the label is off (the figure's control).
        assert!(!at(80.0, 20.0).binds());
    }
}

#[cfg(test)]
mod escape_tests {
    //! The reference escape's bound `L_k` against a dense minimum of its distance `ρ`,
    //! the widened escape and the relaxation test, each with a negative control.
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::{
        Escape, PairBound, escape_commands, escape_widened, mean_states, plan_conflict,
        relaxes_any, required,
    };
    use crate::Problem;
    use nalgebra::{Matrix4, Vector4};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use swarm_dyn::{Command, DroneParams, PlanarDrone};
    use track_core::{ContinuousModel, Gaussian, KalmanFilter, PaperModel};
    use utility::{ClosestDrone, Kernel};

    /// `(α(t), β(t))` of viscosity `g` written out independently of `coefficients`:
    /// the closed forms, or their series below `g t = 1e-3`.
    fn alpha_beta(g: f64, t: f64) -> (f64, f64) {
        if g * t < 1e-3 {
            (
                t - g * t * t / 2.0 + g * g * t * t * t / 6.0,
                t * t / 2.0 - g * t * t * t / 6.0 + g * g * t.powi(4) / 24.0,
            )
        } else {
            let a = (1.0 - (-g * t).exp()) / g;
            (a, (t - a) / g)
        }
    }

    /// The least of `ρ` over interval `k`, sampled at 20 001 instants.
    fn dense_min(e: &Escape, k: usize) -> f64 {
        let n = 20_000;
        (0..=n)
            .map(|m| {
                let t = (k as f64 + m as f64 / n as f64) * e.interval;
                let (ai, bi) = alpha_beta(e.viscosity[0], t);
                let (aj, bj) = alpha_beta(e.viscosity[1], t);
                e.d0 + ai * e.along[0] - aj * e.along[1] + 0.5 * (bi * e.push[0] + bj * e.push[1])
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The bound before 2026-12-18: the interval as one piece (the negative control).
    fn one_piece(e: &Escape, k: usize) -> f64 {
        let (t0, t1) = (k as f64 * e.interval, (k + 1) as f64 * e.interval);
        let mut l = e.d0;
        for (side, sign) in [(0, 1.0), (1, -1.0)] {
            let (a0, b0) = alpha_beta(e.viscosity[side], t0);
            let (a1, _) = alpha_beta(e.viscosity[side], t1);
            let x = sign * e.along[side];
            l += (a0 * x).min(a1 * x) + 0.5 * b0 * e.push[side];
        }
        l
    }

    /// `L_k` is a lower bound of `min ρ` over interval `k` (never above the dense
    /// minimum, which is itself above the exact one), and with one viscosity it is that
    /// minimum (within 1e-6 m of the dense one: the sampling's own error is below
    /// `max ρ'' h² / 8 < 1e-7` m); with two, within the 16 pieces' bound
    /// `h (|x_i| + |x_j| + t_1 (a_i + a_j) / 2)`, `h` a piece. 4 000 random pairs:
    /// viscosities 0, 1e-7, 0.05, 0.5, 1, 3 (equal and unequal), velocities along the
    /// pair's axis in (-30, 30) m/s, command bounds (0, 60), 0.5-40 m apart, intervals 1
    /// and 0.5 s, `k` 0-5. Negative control: the one-piece bound misses the minimum by
    /// more than 0.5 m in over a quarter of the closing one-viscosity cases, so the
    /// exactness check would catch it.
    #[test]
    fn the_escape_bound_is_the_dense_minimum_of_its_distance() {
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        let gs = [0.0, 1e-7, 0.05, 0.5, 1.0, 3.0];
        let (mut exact, mut closing, mut loose) = (0, 0, 0);
        for case in 0..4000 {
            let gi = gs[rng.random_range(0..gs.len())];
            let gj = if case % 2 == 0 {
                gi
            } else {
                gs[rng.random_range(0..gs.len())]
            };
            let e = Escape {
                separation: f64::INFINITY,
                d0: rng.random_range(0.5..40.0),
                along: [rng.random_range(-30.0..30.0), rng.random_range(-30.0..30.0)],
                viscosity: [gi, gj],
                push: [rng.random_range(0.0..60.0), rng.random_range(0.0..60.0)],
                interval: if case % 3 == 0 { 0.5 } else { 1.0 },
            };
            let k = rng.random_range(0..6);
            let (lower, dense) = (e.lower(k), dense_min(&e, k));
            assert!(
                lower <= dense + 1e-9,
                "case {case}: {lower} > {dense}, {e:?} k {k}"
            );
            if gi == gj {
                exact += 1;
                assert!(
                    lower >= dense - 1e-6,
                    "case {case}: {lower} < {dense}, {e:?} k {k}"
                );
                if e.along[0] < e.along[1] {
                    closing += 1;
                    if one_piece(&e, k) < dense - 0.5 {
                        loose += 1;
                    }
                }
            } else {
                let h = e.interval / super::ESCAPE_PIECES as f64;
                let t1 = (k + 1) as f64 * e.interval;
                let gap =
                    h * (e.along[0].abs() + e.along[1].abs() + t1 * 0.5 * (e.push[0] + e.push[1]));
                assert!(
                    lower >= dense - gap - 1e-9,
                    "case {case}: {lower} vs {dense} gap {gap}"
                );
            }
        }
        assert!(exact > 1500 && closing > 500, "{exact} {closing}");
        assert!(
            4 * loose > closing,
            "negative control: {loose} of {closing}"
        );
    }

    /// Two drones of the paper-like fast model (`g = 1`, `Vmax = 30`, `D = 1`) at
    /// `(x, -60)` with velocity `(v, 0)`, and a target at the origin.
    struct Pair {
        models: [PlanarDrone; 1],
        starts: Vec<Gaussian<f64, 4>>,
        forecast: track_core::Forecast<f64, 4>,
        utility: ClosestDrone,
    }

    fn pair(drones: &[(f64, f64)]) -> Pair {
        let model =
            PaperModel::position_radar(&ContinuousModel::viscous(0.05, 0.5).unwrap(), 1.0, 15.0)
                .unwrap();
        let now =
            Gaussian::new(Vector4::new(0.0, 0.0, 4.0, 0.0), Matrix4::identity() * 4.0).unwrap();
        let forecast = KalmanFilter::new(&model).forecast(&now, 5).unwrap();
        let drone = PlanarDrone::new(DroneParams {
            interval: 1.0,
            viscosity: 1.0,
            vmax: 30.0,
            accel_psd: 0.2,
            fix_std: 2.0,
        })
        .unwrap();
        let starts = drones
            .iter()
            .map(|&(x, v)| {
                Gaussian::new(Vector4::new(x, -60.0, v, 0.0), Matrix4::identity()).unwrap()
            })
            .collect();
        Pair {
            models: [drone],
            starts,
            forecast,
            utility: ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        }
    }

    fn problem(p: &Pair) -> Problem<'_, ClosestDrone, 4, 2> {
        Problem::new(&p.models, &p.starts, &p.forecast, 5, &p.utility)
            .unwrap()
            .with_separation_recovering(12.0)
            .unwrap()
    }

    /// Two drones 13 m apart closing at 8 m/s (separation 12 m): the reference escape
    /// keeps them 12.1 m apart, so they are held to `s` and the narrow escape (pairs on
    /// a recovering bound only) has nothing to push; coasting brings them within 6 m
    /// (the controls: both fallbacks before the widened escape fail); the widened escape
    /// keeps every bound by the certified whole-plan check.
    #[test]
    fn the_widened_escape_separates_a_pair_held_to_s_that_coasting_does_not() {
        let p = pair(&[(0.0, 4.0), (13.0, -4.0)]);
        let problem = problem(&p);
        assert!(matches!(required(&problem, 0, 1), PairBound::Constant(s) if s == 12.0));
        assert!(escape_commands(&problem).unwrap().is_none());
        let coast = vec![Command::<2>::zero(); 10];
        let states = mean_states(&problem, &coast).unwrap();
        assert!(plan_conflict(&problem, &states, &coast).is_some());
        let widened = escape_widened(&problem).unwrap().expect("a pair to push");
        let states = mean_states(&problem, &widened).unwrap();
        assert_eq!(plan_conflict(&problem, &states, &widened), None);
        // Pushed apart along the pair's axis, at the full bound.
        assert!(widened[0].value()[0] < -29.9 && widened[5].value()[0] > 29.9);
    }

    /// The relaxation changes a bound only for a pair at least `s` apart closing too
    /// fast for the reference escape: 13 m apart closing at 16 m/s yes; at rest, or
    /// closing at 8 m/s (the escape keeps 12.1 m), no; the strict problem never.
    #[test]
    fn the_relaxation_changes_a_bound_only_for_a_pair_closing_too_fast() {
        let fast = pair(&[(0.0, 8.0), (13.0, -8.0)]);
        assert!(relaxes_any(&problem(&fast).with_converging_pairs_relaxed()));
        assert!(!relaxes_any(&problem(&fast)));
        for slow in [[(0.0, 0.0), (13.0, 0.0)], [(0.0, 4.0), (13.0, -4.0)]] {
            let p = pair(&slow);
            assert!(
                !relaxes_any(&problem(&p).with_converging_pairs_relaxed()),
                "{slow:?}"
            );
        }
    }
}
