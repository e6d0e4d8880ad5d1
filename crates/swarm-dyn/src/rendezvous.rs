//! Rendezvous command sequences `S_ij` (paper section V.B) and the follow controller.

use nalgebra::SVector;

use crate::model::{Command, DroneModel, check_finite_vector};
use crate::rollout::check_len;
use crate::speed_limit::SpeedLimitKind;
use crate::{Error, Result};

/// The outcome of one rendezvous solve.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub struct RendezvousReport {
    /// Whether the point is inside the reachable disc at step `j` (then the commands put
    /// the drone exactly onto it, to rounding).
    pub reached: bool,
    /// The distance `|p_j(u) - P|` of the noise-free position at step `j` from the point,
    /// metres, evaluated by rolling the commands out.
    pub miss: f64,
    /// The distance of the coasting position (all commands zero) from the point, metres.
    pub free_miss: f64,
    /// The radius of the reachable disc around the coasting position, metres:
    /// `g Vmax Σ_m α_m`.
    pub reach_radius: f64,
    /// The control effort `Σ_k |u_k|²`, m²/s⁴.
    pub effort: f64,
    /// How many commands are on the limit `|u_k| = g Vmax` (under the exact limit: how
    /// many velocities `v_1 .. v_j` are on `|v| = Vmax`).
    pub saturated: usize,
    /// Whether the effort is the certified least among the sequences with this miss: always
    /// for the disc limit (closed form); under the exact limit when the conic solver
    /// converged (otherwise the commands are the constant-velocity sequence, which still
    /// meets a reachable point exactly).
    pub least_effort: bool,
}

impl<const S: usize, const D: usize> DroneModel<S, D> {
    /// The position gains `α_m` of a command applied `m` steps before the end:
    /// `position block of E^m F = α_m I`, written into `out[m]` for `m = 0..out.len()`.
    ///
    /// # Math
    ///
    /// With the per-axis `E = [[1, a], [0, b]]` and `F = [f_p; f_v]` of
    /// [`DroneModel`]:
    ///
    /// ```text
    /// E^m F = [[α_m I], [β_m I]],   α_0 = f_p, β_0 = f_v,
    /// α_m = α_{m-1} + a β_{m-1},    β_m = b β_{m-1}
    /// ```
    ///
    /// All are `>= 0` and `α_m` is nondecreasing in `m` (`a, β >= 0`): an earlier command
    /// moves the drone further by step `j`.
    pub fn position_gains_into(&self, out: &mut [f64]) {
        let (mut alpha, mut beta) = (self.axis.fp, self.axis.fv);
        for slot in out.iter_mut() {
            *slot = alpha;
            alpha += self.axis.a * beta;
            beta *= self.axis.b;
        }
    }

    /// The coasting position at step `j` (all commands zero) from `start`, metres.
    ///
    /// # Math
    ///
    /// With the per-axis `E = [[1, a], [0, b]]` (`a = (1 - e^{-gD}) / g`, `b = e^{-gD}`):
    ///
    /// ```text
    /// p_j^free = position of E^j x_0 = p_0 + a (1 + b + .. + b^{j-1}) v_0
    /// ```
    pub fn coasting_position(&self, start: &SVector<f64, S>, steps: usize) -> SVector<f64, D> {
        let mut lever = 0.0;
        let mut bk = 1.0;
        for _ in 0..steps {
            lever += self.axis.a * bk;
            bk *= self.axis.b;
        }
        Self::position(start) + Self::velocity(start) * lever
    }

    /// The radius of the disc of positions reachable at step `j` around the coasting
    /// position, metres.
    ///
    /// # Math
    ///
    /// With the gains `α_m` of [`DroneModel::position_gains_into`] and `U = g Vmax`:
    ///
    /// ```text
    /// p_j(u) - p_j^free = Σ_{k<j} α_{j-1-k} u_k,   |u_k| <= U
    /// reachable set = disc of radius  r_j = U Σ_{m<j} α_m   (all u_k = U d̂)
    /// ```
    ///
    /// The disc is exact: the sum of discs of radii `U α_m` is the disc of radius
    /// `U Σ α_m` (Minkowski sum of concentric balls).
    ///
    /// Under [`SpeedLimitKind::Exact`] the disc is the one of
    /// [`DroneModel::exact_reach_radius`] instead (centred elsewhere).
    pub fn reach_radius(&self, steps: usize) -> f64 {
        if self.kind == SpeedLimitKind::Exact {
            return self.exact_reach_radius(steps);
        }
        let (mut alpha, mut beta, mut sum) = (self.axis.fp, self.axis.fv, 0.0);
        for _ in 0..steps {
            sum += alpha;
            alpha += self.axis.a * beta;
            beta *= self.axis.b;
        }
        self.speed_limit().command_bound() * sum
    }

    /// The rendezvous command sequence `S_ij`: the admissible commands `u_0 .. u_{j-1}`
    /// (`j = out.len()`) that bring the drone from `start` as close as possible to `point`
    /// at step `j`, exactly onto it when reachable, with the least effort `Σ |u_k|²` among
    /// the sequences that do; written into `out`, allocating nothing.
    ///
    /// # Math
    ///
    /// The position at step `j` is affine in the commands, and isotropic:
    ///
    /// ```text
    /// p_j(u) = p_j^free + Σ_{k<j} α_{j-1-k} u_k,          |u_k| <= U = g Vmax
    /// ```
    ///
    /// With `d = P - p_j^free` the two-phase problem
    ///
    /// ```text
    /// (1) minimise |Σ α_{j-1-k} u_k - d|     (2) then minimise Σ |u_k|²  at that miss
    /// ```
    ///
    /// is solved exactly, without iterations. Projecting every `u_k` onto the direction
    /// `d̂ = d / |d|` keeps `Σ α u` on the line of `d` and does not increase any `|u_k|`, so
    /// an optimum has `u_k = t_k d̂` with scalars `t_k ∈ [-U, U]`:
    ///
    /// * unreachable, `|d| >= U Σ α`: `t_k = U` for every `k`; the miss is
    ///   `|d| - U Σ α` (the reachable set is the disc of radius `U Σ α` around
    ///   `p_j^free`, and this is its nearest point);
    /// * reachable: `min Σ t_k²` subject to `Σ α t = |d|`, `|t_k| <= U` has the KKT
    ///   solution `t_k = min(μ α_{j-1-k}, U)` (water-filling); since `α` is nondecreasing
    ///   the saturated commands are the earliest `s` ones, and
    ///   `μ = (|d| - U Σ_{sat} α) / Σ_{unsat} α²` with the smallest `s` for which
    ///   `μ α_{max unsat} <= U`.
    ///
    /// `O(j)` flops. The problem is convex (a quadratic in the commands, a disc per
    /// step), so this KKT point is the global optimum; the tests check it against
    /// random admissible perturbations, the KKT conditions and a brute-force grid.
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for `j = 0`; [`Error::NonFinite`] for a non-finite start
    /// or point.
    ///
    /// # References
    ///
    /// Paper section V.B (the matrix `S_ij`); S. Boyd and L. Vandenberghe, *Convex
    /// Optimization*, 2004, §5.5.3 (KKT conditions) and §5.5 example "water-filling".
    pub fn rendezvous_into(
        &self,
        start: &SVector<f64, S>,
        point: &SVector<f64, D>,
        out: &mut [Command<D>],
    ) -> Result<RendezvousReport> {
        let j = out.len();
        if j == 0 {
            return Err(Error::EmptySequence {
                what: "rendezvous command buffer (steps j)",
            });
        }
        check_finite_vector(start, "start state")?;
        check_finite_vector(point, "rendezvous point")?;
        if self.kind == SpeedLimitKind::Exact {
            return self.exact_rendezvous_into(start, point, out);
        }
        let u_max = self.speed_limit().command_bound();
        let free = self.coasting_position(start, j);
        let d = point - free;
        let dist = d.norm();

        // The gains α_{j-1-k} of command k, kept in out[k] (first component) while solving:
        // the buffer is the only storage, so the solve allocates nothing.
        let (mut alpha, mut beta) = (self.axis.fp, self.axis.fv);
        let mut s1 = 0.0;
        for k in (0..j).rev() {
            out[k] = gain_slot(alpha);
            s1 += alpha;
            alpha += self.axis.a * beta;
            beta *= self.axis.b;
        }
        let reach = u_max * s1;
        let direction = if dist > 0.0 {
            d / dist
        } else {
            SVector::zeros()
        };

        let reached = dist <= reach;
        let mut saturated = 0usize;
        if dist == 0.0 || u_max == 0.0 {
            // Nothing to do (already on the point), or nothing admissible but coasting.
            out.fill(Command::zero());
        } else if !reached {
            for slot in out.iter_mut() {
                *slot = Command::project(direction * u_max, u_max);
            }
            saturated = j;
        } else {
            // Water-filling over the earliest (largest-gain) commands. The candidates
            // s (saturate out[..s]) that satisfy μ_s α_s <= U form an upper set
            // {s*, .., j} (μ_{s+1} <= μ_s there), so scan s from the end and stop at the
            // first failure. Σ_{k>=s} α_k² is a suffix sum accumulated from the smallest
            // term up: no cancellation, unlike subtracting from Σ α² (the tail of small
            // gains would drown in the rounding of the large total for long horizons).
            saturated = j;
            let (mut tail_s1, mut tail_s2) = (0.0, 0.0);
            for s in (0..j).rev() {
                let alpha = out[s].value()[0];
                let (t1, t2) = (tail_s1 + alpha, tail_s2 + alpha * alpha);
                // Demand left for the unsaturated tail: |d| - U Σ_{k<s} α_k.
                let demand = dist - u_max * (s1 - t1);
                if demand * alpha > u_max * t2 {
                    break;
                }
                (tail_s1, tail_s2) = (t1, t2);
                saturated = s;
            }
            // μ from sums accumulated directly: the saturated head forward, the tail's
            // squares from the end.
            let head: f64 = out[..saturated].iter().map(|c| c.value()[0]).sum();
            let mu = if saturated < j {
                (dist - u_max * head) / tail_s2
            } else {
                0.0
            };
            for (k, slot) in out.iter_mut().enumerate() {
                let t = if k < saturated {
                    u_max
                } else {
                    (mu * slot.value()[0]).min(u_max)
                };
                *slot = Command::project(direction * t, u_max);
            }
        }

        // The report, from the commands actually returned.
        let mut x = *start;
        let mut effort = 0.0;
        for c in out.iter() {
            x = self.step_unchecked(&x, c);
            effort += c.value().norm_squared();
        }
        Ok(RendezvousReport {
            reached,
            miss: (Self::position(&x) - point).norm(),
            free_miss: dist,
            reach_radius: reach,
            effort,
            saturated,
            least_effort: true,
        })
    }

    /// [`DroneModel::rendezvous_into`] into a new vector of `steps` commands.
    ///
    /// # Errors
    ///
    /// As [`DroneModel::rendezvous_into`].
    pub fn rendezvous(
        &self,
        start: &SVector<f64, S>,
        point: &SVector<f64, D>,
        steps: usize,
    ) -> Result<(Vec<Command<D>>, RendezvousReport)> {
        let mut out = vec![Command::zero(); steps];
        let report = self.rendezvous_into(start, point, &mut out)?;
        Ok((out, report))
    }

    /// The follow command for one step: the admissible `u` that minimises
    /// `|p_1(u) - P|² + w D² |v_1(u) - V|²`, bringing the drone onto the next path point
    /// `P` with the path's velocity `V` (a velocity-weighted, projected deadbeat command).
    ///
    /// # Math
    ///
    /// ```text
    /// p_1 = p + a v + f_p u,   v_1 = b v + f_v u
    /// r_p = P - p - a v,       r_v = V - b v,      ρ = w D²
    /// J(u) = |r_p - f_p u|² + ρ |r_v - f_v u|²   (isotropic in u)
    /// u* = (f_p r_p + ρ f_v r_v) / (f_p² + ρ f_v²),   u = u* projected onto |u| <= g Vmax
    /// ```
    ///
    /// `J` is `(f_p² + ρ f_v²) |u - u*|²` plus a constant, so the radial projection of `u*`
    /// is the exact constrained minimiser. On a straight path at constant speed
    /// `|V| < Vmax` the steady command `u = g V` makes both residuals zero: no steady-state
    /// error. Without the velocity term (`w = 0`) the pure position deadbeat makes the
    /// velocity ring at the sampling rate (a closed-loop pole near `-1` for small `g D`).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a negative or non-finite velocity weight (see
    /// [`FollowSettings::validate`]); [`Error::NonFinite`] for a non-finite state, point
    /// or path velocity, or for finite inputs so large that `u*` overflows.
    pub fn follow_command(
        &self,
        state: &SVector<f64, S>,
        point: &SVector<f64, D>,
        velocity: Option<&SVector<f64, D>>,
        settings: &FollowSettings,
    ) -> Result<Command<D>> {
        settings.validate()?;
        check_finite_vector(state, "follow state")?;
        check_finite_vector(point, "follow path point")?;
        if let Some(v) = velocity {
            check_finite_vector(v, "follow path velocity")?;
        }
        self.follow_command_unchecked(state, point, velocity, settings)
    }

    /// [`DroneModel::follow_command`] for validated settings and finite inputs.
    fn follow_command_unchecked(
        &self,
        state: &SVector<f64, S>,
        point: &SVector<f64, D>,
        velocity: Option<&SVector<f64, D>>,
        settings: &FollowSettings,
    ) -> Result<Command<D>> {
        let a = &self.axis;
        let p = Self::position(state);
        let v = Self::velocity(state);
        let r_p = point - p - v * a.a;
        let (num, den) = match velocity {
            Some(vref) if settings.velocity_weight > 0.0 => {
                let rho = settings.velocity_weight * self.interval() * self.interval();
                let r_v = vref - v * a.b;
                (
                    r_p * a.fp + r_v * (rho * a.fv),
                    a.fp * a.fp + rho * a.fv * a.fv,
                )
            }
            _ => (r_p * a.fp, a.fp * a.fp),
        };
        let u = num / den;
        check_finite_vector(&u, "follow command (overflow of huge finite inputs)")?;
        // J is isotropic around u*, so the radial projection onto the admissible disc
        // (fixed, or moving with v under the exact limit) is the constrained minimiser.
        Ok(self.project_unchecked(&v, &u))
    }

    /// The follow controller over a path: the commands `u_0 .. u_{n-1}` (`n =
    /// path.len()`) that keep the drone from `start` on the points `q_1 .. q_n` at steps
    /// `1 .. n` within the limit, into `out`, allocating nothing. `anchor` is the path
    /// point `q_0` of the present step (the rendezvous point after a rendezvous), used for
    /// the path velocity.
    ///
    /// # Math
    ///
    /// Each step applies [`DroneModel::follow_command`] to the predicted mean state with
    /// the path velocity by central differences:
    ///
    /// ```text
    /// V_m = (q_{m+1} - q_{m-1}) / (2 D)  for m < n,     V_n = (q_n - q_{n-1}) / D
    /// ```
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when `out.len() != path.len()`;
    /// [`Error::InvalidParameter`] for bad settings ([`FollowSettings::validate`]);
    /// [`Error::NonFinite`] for a non-finite start, anchor or path point, or for finite
    /// inputs so large that the path velocity or a command overflows. On error `out` may
    /// be partly written.
    pub fn follow_into(
        &self,
        start: &SVector<f64, S>,
        anchor: &SVector<f64, D>,
        path: &[SVector<f64, D>],
        settings: &FollowSettings,
        out: &mut [Command<D>],
    ) -> Result<()> {
        check_len("follow command buffer", path.len(), out.len())?;
        settings.validate()?;
        check_finite_vector(start, "start state")?;
        check_finite_vector(anchor, "follow anchor point")?;
        for (m, q) in path.iter().enumerate() {
            if q.iter().any(|x| !x.is_finite()) {
                return Err(Error::NonFinite {
                    what: "follow path point",
                    index: m,
                });
            }
        }
        let n = path.len();
        let dt = self.interval();
        let mut x = *start;
        for m in 0..n {
            let prev = if m == 0 { anchor } else { &path[m - 1] };
            let vref = if m + 1 < n {
                (path[m + 1] - prev) / (2.0 * dt)
            } else {
                (path[m] - prev) / dt
            };
            check_finite_vector(&vref, "follow path velocity (overflow of huge points)")?;
            let c = self.follow_command_unchecked(&x, &path[m], Some(&vref), settings)?;
            x = self.step_unchecked(&x, &c);
            out[m] = c;
        }
        Ok(())
    }
}

/// A placeholder command carrying a gain in its first component (solver scratch only;
/// always overwritten before the solve returns).
fn gain_slot<const D: usize>(alpha: f64) -> Command<D> {
    let mut v = SVector::<f64, D>::zeros();
    v[0] = alpha;
    Command::unchecked_scratch(v)
}

/// The settings of the follow controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowSettings {
    /// The weight `w` of the velocity residual relative to the position residual, in
    /// units of the interval squared (`ρ = w D²`); `0` gives the pure position deadbeat.
    /// Must be finite and `>= 0`.
    pub velocity_weight: f64,
}

impl Default for FollowSettings {
    /// `w = 1`: a velocity error of 1 m/s weighs as a position error of `D` metres.
    fn default() -> Self {
        Self {
            velocity_weight: 1.0,
        }
    }
}

impl FollowSettings {
    /// Checks the settings.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a negative or non-finite weight.
    pub fn validate(&self) -> Result<()> {
        if self.velocity_weight.is_finite() && self.velocity_weight >= 0.0 {
            Ok(())
        } else {
            Err(Error::InvalidParameter {
                name: "velocity_weight",
                value: self.velocity_weight,
                reason: "must be finite and >= 0",
            })
        }
    }
}

/// The matrix `S_ij` of the paper's heuristic (section V.B) for `Nd` drones and the `T`
/// points `P_1 .. P_T`: entry `(i, j)` is a whole-horizon plan of `T` commands for drone
/// `i`, a rendezvous with `P_j` at step `j` followed by the follow controller on
/// `P_{j+1} .. P_T`.
///
/// Reusable: [`RendezvousTable::compute_into`] refills it without allocating once its
/// buffers have the size.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RendezvousTable<const D: usize> {
    drones: usize,
    horizon: usize,
    commands: Vec<Command<D>>,
    reports: Vec<RendezvousReport>,
}

impl<const D: usize> RendezvousTable<D> {
    /// An empty table.
    pub fn new() -> Self {
        Self::default()
    }

    /// Computes the table for drones in states `starts` towards `points` (`P_1 .. P_T`).
    /// `models` holds one model shared by all drones, or one per drone.
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for no drones or no points; [`Error::DimensionMismatch`]
    /// when `models` has neither 1 nor `starts.len()` entries; [`Error::InvalidParameter`]
    /// for bad follow settings; [`Error::NonFinite`] for a non-finite start or point;
    /// [`Error::TableTooLarge`] when `Nd T²` commands overflow `usize` or cannot be
    /// allocated.
    ///
    /// All inputs are validated before the table is touched, so these errors leave it
    /// unchanged. The only error possible after that, [`Error::NonFinite`] from finite
    /// inputs so huge that a rollout overflows (|values| near 1e308), leaves the table
    /// empty (`drones() == 0`), never half old and half new.
    pub fn compute_into<const S: usize>(
        &mut self,
        models: &[DroneModel<S, D>],
        starts: &[SVector<f64, S>],
        points: &[SVector<f64, D>],
        follow: &FollowSettings,
    ) -> Result<()> {
        if starts.is_empty() {
            return Err(Error::EmptySequence {
                what: "drone starts",
            });
        }
        if points.is_empty() {
            return Err(Error::EmptySequence {
                what: "rendezvous points",
            });
        }
        if models.len() != 1 && models.len() != starts.len() {
            return Err(Error::DimensionMismatch {
                what: "drone models (one shared, or one per drone)",
                expected: starts.len(),
                found: models.len(),
            });
        }
        follow.validate()?;
        for start in starts {
            check_finite_vector(start, "drone start state")?;
        }
        for point in points {
            check_finite_vector(point, "rendezvous point")?;
        }
        let (nd, t) = (starts.len(), points.len());
        let too_large = Error::TableTooLarge {
            drones: nd,
            horizon: t,
        };
        let total = nd
            .checked_mul(t)
            .and_then(|x| x.checked_mul(t))
            .ok_or_else(|| too_large.clone())?;
        // Reserve before touching the contents (a capacity error leaves them as they were).
        self.commands
            .try_reserve_exact(total.saturating_sub(self.commands.len()))
            .map_err(|_| too_large.clone())?;
        self.reports
            .try_reserve_exact((nd * t).saturating_sub(self.reports.len()))
            .map_err(|_| too_large)?;
        let result = self.fill(models, starts, points, follow);
        if result.is_err() {
            self.drones = 0;
            self.horizon = 0;
            self.commands.clear();
            self.reports.clear();
        }
        result
    }

    /// [`RendezvousTable::compute_into`] after validation, with the capacity reserved.
    fn fill<const S: usize>(
        &mut self,
        models: &[DroneModel<S, D>],
        starts: &[SVector<f64, S>],
        points: &[SVector<f64, D>],
        follow: &FollowSettings,
    ) -> Result<()> {
        let (nd, t) = (starts.len(), points.len());
        self.drones = nd;
        self.horizon = t;
        self.commands.clear();
        self.commands.resize(nd * t * t, Command::zero());
        self.reports.clear();
        self.reports.resize(nd * t, RendezvousReport::default());
        for (i, start) in starts.iter().enumerate() {
            let model = &models[if models.len() == 1 { 0 } else { i }];
            for j in 1..=t {
                let base = (i * t + (j - 1)) * t;
                let plan = &mut self.commands[base..base + t];
                let (head, tail) = plan.split_at_mut(j);
                let report = model.rendezvous_into(start, &points[j - 1], head)?;
                if !tail.is_empty() {
                    let mut x = *start;
                    for c in head.iter() {
                        x = model.step_unchecked(&x, c);
                    }
                    model.follow_into(&x, &points[j - 1], &points[j..], follow, tail)?;
                }
                self.reports[i * t + (j - 1)] = report;
            }
        }
        Ok(())
    }

    /// The number of drones `Nd`.
    pub fn drones(&self) -> usize {
        self.drones
    }

    /// The horizon `T`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The whole-horizon plan `S_ij` (`T` commands) of drone `i` (0-based) for the
    /// rendezvous at step `j` (`1 ..= T`).
    pub fn plan(&self, i: usize, j: usize) -> Option<&[Command<D>]> {
        if i >= self.drones || j == 0 || j > self.horizon {
            return None;
        }
        let t = self.horizon;
        let base = (i * t + (j - 1)) * t;
        self.commands.get(base..base + t)
    }

    /// The report of the rendezvous part of `S_ij`.
    pub fn report(&self, i: usize, j: usize) -> Option<&RendezvousReport> {
        if i >= self.drones || j == 0 || j > self.horizon {
            return None;
        }
        self.reports.get(i * self.horizon + (j - 1))
    }
}

impl<const S: usize, const D: usize> DroneModel<S, D> {
    /// The matrix `S_ij` for drones in states `starts` sharing this model, towards the
    /// points `P_1 .. P_T` (see [`RendezvousTable`]).
    ///
    /// # Errors
    ///
    /// As [`RendezvousTable::compute_into`].
    pub fn rendezvous_table(
        &self,
        starts: &[SVector<f64, S>],
        points: &[SVector<f64, D>],
        follow: &FollowSettings,
    ) -> Result<RendezvousTable<D>> {
        let mut table = RendezvousTable::new();
        table.compute_into(std::slice::from_ref(self), starts, points, follow)?;
        Ok(table)
    }
}
