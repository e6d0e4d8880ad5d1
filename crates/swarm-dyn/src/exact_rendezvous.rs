//! The rendezvous `S_ij` under the exact speed limit: a small second-order-cone problem.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::SVector;

use crate::Result;
use crate::model::{Command, DroneModel};
use crate::rendezvous::RendezvousReport;

/// A velocity within this relative distance of `Vmax` counts as on the limit in the
/// report's `saturated` count (the solver's accuracy is ~1e-8).
const ON_LIMIT: f64 = 1e-7;

/// Above this fraction of the reach radius the feasible set of the equality
/// `Σ γ_m v_m = d` is within `1e-9` (relative) of the single point `v_m = d / Σ γ`, which
/// is then taken as the solution (an interior-point solver loses accuracy on a nearly
/// empty interior).
const NEAR_BOUNDARY: f64 = 1.0 - 1e-9;

impl<const S: usize, const D: usize> DroneModel<S, D> {
    /// The position coefficients `(c_1, c_2)` of one interval in terms of the velocities
    /// at its ends: `p_{k+1} = p_k + c_1 v_k + c_2 v_{k+1}`.
    ///
    /// # Math
    ///
    /// `u_k = (v_{k+1} - b v_k) / f_v` turns `p_{k+1} = p_k + a v_k + f_p u_k` into
    ///
    /// ```text
    /// c_1 = a - f_p b / f_v,   c_2 = f_p / f_v,    c_1 + c_2 = D
    /// ```
    ///
    /// Both are positive: along the interval `v(t) = v_k + s(t) (v_{k+1} - v_k)`, so
    /// `c_2 = ∫_0^D s(t) dt` in `(0, D)` (`D/2` at `g = 0`; `0.582 D` at `g D = 1`).
    pub fn velocity_position_coefficients(&self) -> (f64, f64) {
        let ax = &self.axis;
        let c2 = ax.fp / ax.fv;
        (ax.a - c2 * ax.b, c2)
    }

    /// The radius of the disc of positions reachable at step `j` under the exact speed
    /// limit, metres; it is centred at `p_0 + c_1 v_0` (the position of a drone that stops
    /// at once, `v_1 = .. = v_j = 0`).
    ///
    /// # Math
    ///
    /// With `c_1, c_2` of [`DroneModel::velocity_position_coefficients`]:
    ///
    /// ```text
    /// p_j = p_0 + c_1 v_0 + Σ_{m=1}^{j} γ_m v_m,   γ_m = c_1 + c_2 (m < j),  γ_j = c_2
    /// |v_m| <= Vmax   =>   reachable set = disc of radius Vmax ((j - 1) D + c_2)
    /// ```
    ///
    /// (a Minkowski sum of concentric discs, every `v_m` free in its disc under the exact
    /// limit).
    pub fn exact_reach_radius(&self, steps: usize) -> f64 {
        if steps == 0 {
            return 0.0;
        }
        let (c1, c2) = self.velocity_position_coefficients();
        self.params().vmax * ((steps - 1) as f64 * (c1 + c2) + c2)
    }

    /// [`DroneModel::rendezvous_into`] under [`crate::SpeedLimitKind::Exact`]; finite
    /// inputs, `out` not empty.
    ///
    /// # Math
    ///
    /// In the velocities `v_1 .. v_j` (the exact limit is `|v_m| <= Vmax`, one disc each),
    /// with `d = P - p_0 - c_1 v_0` (see [`DroneModel::exact_reach_radius`]):
    ///
    /// ```text
    /// (1) minimise |Σ γ_m v_m - d|                        s.t. |v_m| <= Vmax
    /// (2) then minimise Σ_k |u_k|² = Σ_k |v_{k+1} - b v_k|² / f_v²   at that miss
    /// ```
    ///
    /// (1) has the closed form of a Minkowski sum of discs: miss `max(0, |d| - R)`. If the
    /// point is out of reach the minimiser is unique, `v_m = Vmax d̂` (every `γ_m > 0`).
    /// Otherwise (2) is the second-order-cone problem
    ///
    /// ```text
    /// minimise Σ |y_{k+1} - b y_k|²   s.t.  Σ (γ_m / D) y_m = d / (Vmax D),  |y_m| <= 1
    /// ```
    ///
    /// in `y = v / Vmax`, solved by Clarabel's interior-point method (convex, so its KKT
    /// point is the global optimum). Its answer is then made exactly feasible: the
    /// equality residual is spread over the velocities (`v_m += r / Σ γ`), and if that
    /// leaves a velocity above `Vmax` (by the solver's `~1e-8`) the solution is blended
    /// with the constant-velocity point `v̄ = d / Σ γ` (`|v̄| < Vmax`), which keeps the
    /// equality: `v ← (1 - θ) v + θ v̄` with `θ = max_m (|v_m| - Vmax) / (|v_m| - |v̄|)`
    /// (by convexity of the norm). Should the solver fail, `v_m = v̄` (an exact hit,
    /// `least_effort = false`). The commands follow as `u_k = (v_{k+1} - b v_k) / f_v`
    /// along the rolled-out path, each projected onto its exact disc (rounding).
    ///
    /// # References
    ///
    /// P. J. Goulart and Y. Chen, "Clarabel: An interior-point solver for conic programs
    /// with quadratic objectives", arXiv:2405.12762, 2024.
    pub(crate) fn exact_rendezvous_into(
        &self,
        start: &SVector<f64, S>,
        point: &SVector<f64, D>,
        out: &mut [Command<D>],
    ) -> Result<RendezvousReport> {
        let j = out.len();
        let vmax = self.params().vmax;
        let (c1, c2) = self.velocity_position_coefficients();
        let v0 = Self::velocity(start);
        let center = Self::position(start) + v0 * c1;
        let d = point - center;
        let dist = d.norm();
        let reach = self.exact_reach_radius(j);
        let gamma = |m: usize| if m < j { c1 + c2 } else { c2 };
        let sum_gamma = reach / vmax;
        let reached = dist <= reach;

        let mut least_effort = true;
        let mut velocities = vec![SVector::<f64, D>::zeros(); j];
        if dist >= reach * NEAR_BOUNDARY {
            let speed = (dist / sum_gamma).min(vmax);
            let dir = d / dist;
            velocities.fill(dir * speed);
        } else {
            let mean = d / sum_gamma;
            match solve_socp::<D>(self.axis.b, &v0, &d, vmax, self.interval(), j, &gamma) {
                Some(y) => {
                    for (m, slot) in velocities.iter_mut().enumerate() {
                        *slot = SVector::<f64, D>::from_fn(|a, _| y[m * D + a] * vmax);
                    }
                    // The equality exactly (to rounding): spread the residual.
                    let mut hit = SVector::<f64, D>::zeros();
                    for (m, v) in velocities.iter().enumerate() {
                        hit += v * gamma(m + 1);
                    }
                    let shift = (d - hit) / sum_gamma;
                    for v in velocities.iter_mut() {
                        *v += shift;
                    }
                    // The cones exactly: blend with the interior point v̄.
                    let inner = mean.norm();
                    let mut theta: f64 = 0.0;
                    for v in &velocities {
                        let n = v.norm();
                        if n > vmax {
                            theta = theta.max((n - vmax) / (n - inner));
                        }
                    }
                    if theta > 0.0 {
                        let theta = theta.min(1.0);
                        for v in velocities.iter_mut() {
                            *v = *v * (1.0 - theta) + mean * theta;
                        }
                    }
                }
                None => {
                    least_effort = false;
                    velocities.fill(mean);
                }
            }
        }

        // Commands along the rolled-out path, each on its exact disc.
        let (b, fv) = self.velocity_coefficients();
        let mut x = *start;
        let mut effort = 0.0;
        for (c, target) in out.iter_mut().zip(velocities.iter()) {
            let v = Self::velocity(&x);
            let u = (target - v * b) / fv;
            *c = self.project_unchecked(&v, &u);
            x = self.step_unchecked(&x, c);
            effort += c.value().norm_squared();
        }
        let saturated = velocities
            .iter()
            .filter(|v| v.norm() >= vmax * (1.0 - ON_LIMIT))
            .count();
        Ok(RendezvousReport {
            reached,
            miss: (Self::position(&x) - point).norm(),
            free_miss: dist,
            reach_radius: reach,
            effort,
            saturated,
            least_effort,
        })
    }
}

/// Solves the normalised least-effort problem of [`DroneModel::exact_rendezvous_into`]
/// with Clarabel; `None` unless it reports `Solved` or `AlmostSolved`.
fn solve_socp<const D: usize>(
    b: f64,
    v0: &SVector<f64, D>,
    d: &SVector<f64, D>,
    vmax: f64,
    interval: f64,
    j: usize,
    gamma: &dyn Fn(usize) -> f64,
) -> Option<Vec<f64>> {
    let n = D * j;
    // P (upper triangle, by columns): ½ yᵀ P y = Σ_m (1 + b² [m < j]) |y_m|² - 2 b Σ y_m·y_{m+1}.
    let mut p_col = Vec::with_capacity(n + 1);
    let mut p_row = Vec::with_capacity(2 * n);
    let mut p_val = Vec::with_capacity(2 * n);
    p_col.push(0);
    for m in 1..=j {
        for a in 0..D {
            if m >= 2 {
                p_row.push((m - 2) * D + a);
                p_val.push(-2.0 * b);
            }
            p_row.push((m - 1) * D + a);
            p_val.push(2.0 * (1.0 + if m < j { b * b } else { 0.0 }));
            p_col.push(p_row.len());
        }
    }
    let p = CscMatrix::new(n, n, p_col, p_row, p_val);
    let mut q = vec![0.0; n];
    for a in 0..D {
        q[a] = -2.0 * b * v0[a] / vmax;
    }
    // A y + s = h: the equality (zero cone, D rows), then per velocity (1; y_m) in a
    // second-order cone of dimension D + 1.
    let rows = D + j * (D + 1);
    let mut a_col = Vec::with_capacity(n + 1);
    let mut a_row = Vec::with_capacity(2 * n);
    let mut a_val = Vec::with_capacity(2 * n);
    a_col.push(0);
    for m in 1..=j {
        for a in 0..D {
            a_row.push(a);
            a_val.push(gamma(m) / interval);
            a_row.push(D + (m - 1) * (D + 1) + 1 + a);
            a_val.push(-1.0);
            a_col.push(a_row.len());
        }
    }
    let a_mat = CscMatrix::new(rows, n, a_col, a_row, a_val);
    let mut h = vec![0.0; rows];
    for a in 0..D {
        h[a] = d[a] / (vmax * interval);
    }
    let mut cones = Vec::with_capacity(1 + j);
    cones.push(SupportedConeT::ZeroConeT(D));
    for m in 0..j {
        h[D + m * (D + 1)] = 1.0;
        cones.push(SupportedConeT::SecondOrderConeT(D + 1));
    }
    let settings = DefaultSettings::<f64> {
        verbose: false,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &q, &a_mat, &h, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = solver.solution.x.clone();
            x.iter().all(|v| v.is_finite()).then_some(x)
        }
        _ => None,
    }
}
