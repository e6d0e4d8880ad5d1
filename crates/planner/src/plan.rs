//! The result of a planner: commands per drone and step, the predicted mean paths and
//! one-sigma radii, and the expected utility with its Monte Carlo standard error.

use nalgebra::SMatrix;
use swarm_dyn::{Command, one_sigma_radius};
use utility::{Estimate, Position, Utility};

use crate::engine::{Engine, Incumbent};
use crate::error::Result;

/// How the heuristic seed searched the rendezvous assignments.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeedSearch {
    /// All `T^Nd` assignments were evaluated on the same scenarios (the paper's way).
    Enumeration {
        /// The number of assignments, `T^Nd`.
        assignments: usize,
    },
    /// `T^Nd` exceeded the enumeration limit: coordinate ascent over the assignments
    /// (each drone's best response in turn) from several starts.
    CoordinateAscent {
        /// The number of starts.
        starts: usize,
        /// The sweeps over all drones, summed over the starts.
        sweeps: usize,
    },
}

/// Where the local search started from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartPoint {
    /// The heuristic seed.
    Seed,
    /// The problem's warm start (it was better than the seed, or no seed was computed).
    WarmStart,
    /// All commands zero (coasting): a hill-climb without seed or warm start.
    Coast,
}

/// Why a planner stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Termination {
    /// The planner is the seed alone ([`crate::HeuristicSeed`]): it stops after it.
    SeedOnly,
    /// No single-command change of the current step size improved the plan, and the step
    /// shrank below the tolerance: a local maximum to that resolution.
    StepBelowTolerance {
        /// The last step size tried, as a fraction of `g Vmax`.
        step: f64,
    },
    /// No admissible change differs from the plan (every move is projected back onto the
    /// current commands, e.g. `g Vmax = 0`).
    NoImprovement,
    /// The iteration limit (polled batches) was reached.
    MaxIterations,
    /// The evaluation budget was spent.
    BudgetExhausted {
        /// The evaluations made.
        evaluations: usize,
    },
}

impl Termination {
    /// Whether the planner stopped at a local maximum (rather than on a limit).
    pub fn converged(&self) -> bool {
        matches!(
            self,
            Self::StepBelowTolerance { .. } | Self::NoImprovement | Self::SeedOnly
        )
    }
}

/// Counters of a planner run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stats {
    /// Candidate evaluations in all (seed and local search; a partial re-evaluation of
    /// the steps a change affects counts as one).
    pub evaluations: usize,
    /// Evaluations spent by the seed.
    pub seed_evaluations: usize,
    /// Iterations of the local search: polled batches of candidate moves.
    pub iterations: usize,
    /// Accepted moves.
    pub accepted: usize,
    /// The last step size of the local search, as a fraction of `g Vmax` (0 without one).
    pub final_step: f64,
    /// Candidate moves of the local search left out because the drone's path would touch
    /// a no-fly zone (0 without zones).
    pub zone_rejections: usize,
    /// Baselines only: draws of one drone's commands (random shooting, the cross-entropy
    /// method) or rendezvous sets (greedy) left out unevaluated because a drone's path would touch a
    /// no-fly zone or come closer to another than the separation (0 without either).
    pub airspace_rejections: usize,
}

/// A plan: admissible commands for every drone and step, the predicted mean drone paths
/// and their one-sigma radii, the expected utility (total and per step) with its Monte
/// Carlo standard error, and how the planner got there.
///
/// Indices: drone `i = 0..Nd`, step `h = 1..T` (the forecast time `n + h`); command `k =
/// 0..T` is held over the interval from step `k` to `k + 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan<const D: usize> {
    pub(crate) drones: usize,
    pub(crate) horizon: usize,
    pub(crate) commands: Vec<Command<D>>,
    pub(crate) mean_positions: Vec<Position<D>>,
    pub(crate) sigma_radii: Vec<f64>,
    pub(crate) target_means: Vec<Position<D>>,
    pub(crate) rendezvous: Option<Vec<usize>>,
    pub(crate) expected: Estimate,
    pub(crate) seed_value: Option<Estimate>,
    pub(crate) step_utility: Vec<f64>,
    pub(crate) seed_search: Option<SeedSearch>,
    pub(crate) start: StartPoint,
    pub(crate) termination: Termination,
    pub(crate) stats: Stats,
    pub(crate) fresh: Option<Estimate>,
    pub(crate) rendezvous_status: Option<Vec<crate::no_fly::RendezvousStatus>>,
    /// Several targets: the seed's target (0-based) per drone.
    pub(crate) rendezvous_targets: Option<Vec<usize>>,
    pub(crate) zone_violations: Vec<(usize, crate::no_fly::Violation)>,
    pub(crate) closest: Option<crate::separation::ClosestApproach>,
}

impl<const D: usize> Plan<D> {
    /// The number of drones `Nd`.
    pub fn drones(&self) -> usize {
        self.drones
    }

    /// The horizon `T`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Drone `i`'s commands `u_0 .. u_{T-1}` (m/s²).
    ///
    /// # Panics
    ///
    /// If `i >= Nd`.
    pub fn commands(&self, i: usize) -> &[Command<D>] {
        &self.commands[i * self.horizon..(i + 1) * self.horizon]
    }

    /// All commands, drone-major (`[i T + k]`).
    pub fn all_commands(&self) -> &[Command<D>] {
        &self.commands
    }

    /// How each drone's seed rendezvous keeps out of the no-fly zones (`None` when the
    /// plan did not start from the seed): [`crate::RendezvousStatus::Unreachable`] and
    /// [`crate::RendezvousStatus::NearestApproach`] mark a rendezvous no admissible path
    /// found reaches ([`crate::RendezvousStatus::is_reachable`] is `false`).
    pub fn rendezvous_status(&self) -> Option<&[crate::no_fly::RendezvousStatus]> {
        self.rendezvous_status.as_deref()
    }

    /// The drones whose planned path touches a no-fly zone, with the first interval that
    /// does (checked exactly between the samples on the final commands). Empty without
    /// zones, and whenever every drone has an admissible path (the seed's repair or its
    /// fallbacks found one, and the climb keeps it).
    pub fn zone_violations(&self) -> &[(usize, crate::no_fly::Violation)] {
        &self.zone_violations
    }

    /// The commands to apply now, one per drone (`u_0` of each).
    pub fn first_commands(&self) -> impl ExactSizeIterator<Item = Command<D>> + '_ {
        (0..self.drones).map(|i| self.commands[i * self.horizon])
    }

    /// The previous plan shifted by one step, as a warm start for the next interval:
    /// `u_1 .. u_{T-1}` then `u_{T-1}` again (the steady follow command), drone-major,
    /// truncated or padded the same way to `horizon` steps.
    pub fn shifted_commands(&self, horizon: usize) -> Vec<Command<D>> {
        let t = self.horizon;
        let mut out = Vec::with_capacity(self.drones * horizon);
        for i in 0..self.drones {
            let c = self.commands(i);
            for k in 0..horizon {
                out.push(c[(k + 1).min(t - 1)]);
            }
        }
        out
    }

    /// Drone `i`'s predicted mean positions at steps `1 .. T` (metres).
    ///
    /// # Panics
    ///
    /// If `i >= Nd`.
    pub fn mean_path(&self, i: usize) -> &[Position<D>] {
        &self.mean_positions[i * self.horizon..(i + 1) * self.horizon]
    }

    /// Drone `i`'s one-sigma radii at steps `1 .. T` (metres):
    /// `sqrt(λ_max(P_h[pos, pos]))`, the paper's green circles.
    ///
    /// # Panics
    ///
    /// If `i >= Nd`.
    pub fn sigma_radii(&self, i: usize) -> &[f64] {
        &self.sigma_radii[i * self.horizon..(i + 1) * self.horizon]
    }

    /// The paper's `P`: the forecast's mean target positions at steps `1 .. T`.
    pub fn target_means(&self) -> &[Position<D>] {
        &self.target_means
    }

    /// The rendezvous step `j` (`1 ..= T`) of drone `i` in the seed this plan started
    /// from: the drone was sent to meet `P_j` at step `j` (the entry `S_ij`). `None`
    /// when the plan did not start from the seed, or `i >= Nd`.
    pub fn rendezvous_step(&self, i: usize) -> Option<usize> {
        self.rendezvous.as_ref().and_then(|r| r.get(i).copied())
    }

    /// Several targets ([`crate::Problem::new_multi`]): the target `k` (0-based, the
    /// index into the problem's forecasts) drone `i` was sent to in the seed this plan
    /// started from, at step [`Plan::rendezvous_step`]. `None` for a problem of one
    /// target, when the plan did not start from the seed, or `i >= Nd`.
    pub fn rendezvous_target(&self, i: usize) -> Option<usize> {
        self.rendezvous_targets
            .as_ref()
            .and_then(|r| r.get(i).copied())
    }

    /// The step `h` (`1 ..= T`) at which drone `i`'s mean path comes closest to `P_h`
    /// (the first on ties): where the final plan actually meets the target.
    ///
    /// # Panics
    ///
    /// If `i >= Nd`.
    pub fn closest_approach_step(&self, i: usize) -> usize {
        let path = self.mean_path(i);
        let mut best = (f64::INFINITY, 1);
        for (h, (p, q)) in path.iter().zip(&self.target_means).enumerate() {
            let d = (p - q).norm_squared();
            if d < best.0 {
                best = (d, h + 1);
            }
        }
        best.1
    }

    /// With a separation ([`crate::Problem::with_separation`]), the closest approach of
    /// any two drones over every instant of the plan's mean paths (where the separation
    /// binds); `None` without one.
    pub fn closest_approach(&self) -> Option<&crate::separation::ClosestApproach> {
        self.closest.as_ref()
    }

    /// The expected mission utility of the plan on the planning scenarios, with its
    /// Monte Carlo standard error.
    pub fn expected(&self) -> &Estimate {
        &self.expected
    }

    /// The Monte Carlo standard error of [`Plan::expected`].
    pub fn std_error(&self) -> f64 {
        self.expected.std_error
    }

    /// The expected utility of the seed (or warm start) the search started from, on the
    /// same scenarios (`None` for a plan that started from coasting).
    pub fn start_value(&self) -> Option<&Estimate> {
        self.seed_value.as_ref()
    }

    /// The expected (undiscounted) utility at each step `1 .. T`: `Σ_h γ^{h-1} e_h` is
    /// [`Plan::expected`]'s mean to rounding.
    pub fn step_utilities(&self) -> &[f64] {
        &self.step_utility
    }

    /// How the seed searched the assignments (`None` when no seed was computed).
    pub fn seed_search(&self) -> Option<SeedSearch> {
        self.seed_search
    }

    /// Where the local search started.
    pub fn start(&self) -> StartPoint {
        self.start
    }

    /// Why the planner stopped.
    pub fn termination(&self) -> Termination {
        self.termination
    }

    /// The number of local-search iterations (polled batches).
    pub fn iterations(&self) -> usize {
        self.stats.iterations
    }

    /// The counters of the run.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// The plan's expected utility re-estimated on independent scenarios, with its
    /// standard error, once [`Plan::with_fresh_estimate`] has computed it (`None`
    /// before). Unlike [`Plan::expected`], which is measured on the scenarios the plan was
    /// chosen on and so biased upward, it is an unbiased value of the plan.
    pub fn fresh(&self) -> Option<&Estimate> {
        self.fresh.as_ref()
    }

    /// The plan with its fresh value ([`Plan::fresh`]): its commands evaluated on
    /// `scenarios` scenarios of `problem` drawn with `rng`, which must be a stream
    /// independent of the one the plan was made with (e.g. the same seed on another
    /// ChaCha stream), see [`crate::fresh_estimate`].
    ///
    /// # Errors
    ///
    /// As [`crate::fresh_estimate`]; [`crate::Error::DimensionMismatch`] when the plan is
    /// not for this problem's drones and horizon.
    pub fn with_fresh_estimate<U, R, const S: usize>(
        mut self,
        problem: &crate::Problem<'_, U, S, D>,
        scenarios: usize,
        rng: &mut R,
    ) -> Result<Self>
    where
        U: Utility<D> + Sync + ?Sized,
        R: rand::Rng + ?Sized,
    {
        self.fresh = Some(crate::assess::fresh_estimate(
            problem,
            &self.commands,
            scenarios,
            rng,
        )?);
        Ok(self)
    }
}

/// What a planner knows about how it got to the final incumbent.
pub(crate) struct Outcome {
    pub(crate) rendezvous: Option<Vec<usize>>,
    pub(crate) seed_value: Option<Estimate>,
    pub(crate) seed_search: Option<SeedSearch>,
    pub(crate) start: StartPoint,
    pub(crate) termination: Termination,
    pub(crate) stats: Stats,
}

pub(crate) fn assemble<U, const S: usize, const D: usize>(
    engine: &Engine<'_, '_, U, S, D>,
    inc: Incumbent<S, D>,
    outcome: Outcome,
) -> Result<Plan<D>>
where
    U: Utility<D> + Sync + ?Sized,
{
    let problem = engine.problem;
    // Every planner's plan passes the airspace check (the seed, the climb and the warm
    // starts keep it by construction; a baseline that breaks it fails here).
    if let Some(c) = crate::separation::plan_conflict(problem, &inc.states, &inc.commands) {
        return Err(crate::separation::conflict_error(c));
    }
    let closest = crate::separation::plan_closest(problem, &inc.states, &inc.commands)?;
    let (t, nd, n) = (problem.horizon(), problem.drones(), engine.scenarios.len());
    let mut mean_positions = Vec::with_capacity(nd * t);
    let mut sigma_radii = Vec::with_capacity(nd * t);
    let mut covs = vec![SMatrix::<f64, D, D>::zeros(); t];
    for i in 0..nd {
        mean_positions.extend((0..t).map(|h| inc.positions[h * nd + i]));
        problem
            .model(i)
            .position_covariances_into(&problem.starts()[i].cov, &mut covs)?;
        for c in &covs {
            sigma_radii.push(one_sigma_radius(c)?);
        }
    }
    let step_utility = (0..t)
        .map(|h| inc.step_values[h * n..(h + 1) * n].iter().sum::<f64>() / n as f64)
        .collect();
    // Back to the ground frame (a no-op without wind: the drift is then zero and the
    // target means are the forecast's).
    let mut target_means = problem.target_means();
    if problem.wind().is_some() {
        let drift = problem.mean_drift();
        for i in 0..nd {
            for (h, d) in drift.iter().enumerate() {
                mean_positions[i * t + h] += d;
            }
        }
        // The forecast's own means (not `(P - Δ) + Δ`, which rounds).
        target_means = problem
            .forecast()
            .means()
            .take(t)
            .map(|m| Position::<D>::from_fn(|c, _| m[c]))
            .collect();
    }
    let mut stats = outcome.stats;
    stats.evaluations = engine.evaluations;
    // The final plan checked against the no-fly zones, independently of how the planner
    // kept to them (empty without zones).
    let mut zone_violations = Vec::new();
    for i in 0..nd {
        let start = &problem.starts()[i].mean;
        if let Some(v) = problem.zone_violation(i, start, &inc.commands[i * t..(i + 1) * t])? {
            zone_violations.push((i, v));
        }
    }
    Ok(Plan {
        drones: nd,
        horizon: t,
        expected: inc.estimate()?,
        commands: inc.commands,
        mean_positions,
        sigma_radii,
        target_means,
        rendezvous: outcome.rendezvous,
        seed_value: outcome.seed_value,
        step_utility,
        seed_search: outcome.seed_search,
        start: outcome.start,
        termination: outcome.termination,
        stats,
        fresh: None,
        rendezvous_status: None,
        rendezvous_targets: None,
        zone_violations,
        closest,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use nalgebra::Vector2;
    use swarm_dyn::SpeedLimit;

    /// A plan of 2 drones and `T = 3` whose command `u^i_k` is `(10 i + k, 0)`.
    fn plan() -> Plan<2> {
        let limit = SpeedLimit::new(1.0, 100.0).unwrap();
        let commands = (0..2)
            .flat_map(|i| (0..3).map(move |k| (i, k)))
            .map(|(i, k)| Command::new(&limit, Vector2::new((10 * i + k) as f64, 0.0)).unwrap())
            .collect();
        Plan {
            drones: 2,
            horizon: 3,
            commands,
            mean_positions: vec![Position::<2>::zeros(); 6],
            sigma_radii: vec![0.0; 6],
            target_means: vec![Position::<2>::zeros(); 3],
            rendezvous: None,
            expected: Estimate::from_values(&[0.0, 1.0]).unwrap(),
            seed_value: None,
            step_utility: vec![0.0; 3],
            seed_search: None,
            start: StartPoint::Coast,
            termination: Termination::NoImprovement,
            stats: Stats::default(),
            fresh: None,
            rendezvous_status: None,
            rendezvous_targets: None,
            zone_violations: Vec::new(),
            closest: None,
        }
    }

    fn labels(commands: &[Command<2>]) -> Vec<f64> {
        commands.iter().map(|c| c.value()[0]).collect()
    }

    #[test]
    fn shifting_drops_the_first_command_and_repeats_the_last_per_drone() {
        let p = plan();
        assert_eq!(
            labels(&p.shifted_commands(3)),
            [1.0, 2.0, 2.0, 11.0, 12.0, 12.0]
        );
    }

    #[test]
    fn shifting_to_a_shorter_horizon_truncates_and_to_a_longer_one_pads() {
        let p = plan();
        assert_eq!(labels(&p.shifted_commands(2)), [1.0, 2.0, 11.0, 12.0]);
        assert_eq!(labels(&p.shifted_commands(1)), [1.0, 11.0]);
        assert_eq!(
            labels(&p.shifted_commands(5)),
            [1.0, 2.0, 2.0, 2.0, 2.0, 11.0, 12.0, 12.0, 12.0, 12.0]
        );
        assert!(p.shifted_commands(0).is_empty());
    }
}
