//! The planner trait (argmin-shaped: one required method, observers with no-op hooks)
//! and the whole planner, seed then hill-climb.

use rand::Rng;
use utility::{Estimate, Utility};

use crate::climb::{HillClimbSettings, climb};
use crate::engine::Engine;
use crate::error::Result;
use crate::plan::{Outcome, Plan, SeedSearch, StartPoint, Stats};
use crate::problem::Problem;
use crate::scenarios::PlanningScenarios;
use crate::seed::{SeedSettings, seed};

/// The state of the local search after one iteration (a polled batch of moves), for
/// [`Observer::iteration`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationState {
    /// The iteration, from 1.
    pub iteration: usize,
    /// Candidate evaluations so far (seed included).
    pub evaluations: usize,
    /// The current step size, as a fraction of `g Vmax`.
    pub step: f64,
    /// The incumbent's expected utility after the iteration.
    pub value: f64,
    /// The best paired gain of the batch (the accepted one when `accepted`).
    pub best_gain: f64,
    /// Its Monte Carlo standard error.
    pub best_gain_std_error: f64,
    /// Whether a move was accepted.
    pub accepted: bool,
}

/// Hooks a planner calls while it works, each with a no-op default (argmin's observers):
/// progress bars, traces, figures of the search.
pub trait Observer<const D: usize> {
    /// The seed is done: how it searched and the expected utility of the best assignment.
    fn seed(&mut self, _search: SeedSearch, _value: &Estimate) {}

    /// One iteration of the local search is done.
    fn iteration(&mut self, _state: &IterationState) {}

    /// The plan is complete.
    fn finished(&mut self, _plan: &Plan<D>) {}
}

/// The observer that does nothing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoObserver;

impl<const D: usize> Observer<D> for NoObserver {}

/// An observer that records the seed's value and every iteration (for tests, traces and
/// convergence figures).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// The seed's search and value, if a seed ran.
    pub seed: Option<(SeedSearch, Estimate)>,
    /// Every iteration of the local search, in order.
    pub iterations: Vec<IterationState>,
    /// Whether the plan was completed.
    pub finished: bool,
}

impl<const D: usize> Observer<D> for Trace {
    fn seed(&mut self, search: SeedSearch, value: &Estimate) {
        self.seed = Some((search, *value));
    }
    fn iteration(&mut self, state: &IterationState) {
        self.iterations.push(*state);
    }
    fn finished(&mut self, _plan: &Plan<D>) {
        self.finished = true;
    }
}

/// A planner: from a [`Problem`] and a fixed scenario set to a [`Plan`].
///
/// One required method, [`Planner::plan_on`]; [`Planner::plan`] draws the scenarios
/// first ([`PlanningScenarios::draw`], with the same generator) and
/// [`Planner::plan_observed`] passes an observer. `&P` and `Box<P>` are planners when
/// `P` is.
///
/// Candidates are evaluated in parallel on the ambient rayon pool (run inside
/// `ThreadPool::install` to choose the threads); every result is bit-identical at any
/// thread count, since each candidate's value depends only on the candidate and the
/// shared scenarios and the choices are made in candidate order.
pub trait Planner<const S: usize, const D: usize> {
    /// Plans on the given scenarios (common random numbers for every candidate).
    ///
    /// # Errors
    ///
    /// [`crate::Error::DimensionMismatch`] when the scenarios are not for this
    /// problem's horizon and drones; [`crate::Error::InvalidSetting`] for bad settings;
    /// errors of the lower crates (never for a valid problem in practice).
    fn plan_on<U, R>(
        &self,
        problem: &Problem<'_, U, S, D>,
        scenarios: &PlanningScenarios<D>,
        rng: &mut R,
        observer: &mut dyn Observer<D>,
    ) -> Result<Plan<D>>
    where
        U: Utility<D> + Sync + ?Sized,
        R: Rng + ?Sized;

    /// Draws the scenarios of `problem` with `rng`, then plans on them.
    ///
    /// # Errors
    ///
    /// As [`PlanningScenarios::draw`] and [`Planner::plan_on`].
    fn plan<U, R>(&self, problem: &Problem<'_, U, S, D>, rng: &mut R) -> Result<Plan<D>>
    where
        U: Utility<D> + Sync + ?Sized,
        R: Rng + ?Sized,
    {
        self.plan_observed(problem, rng, &mut NoObserver)
    }

    /// [`Planner::plan`] with an observer.
    ///
    /// # Errors
    ///
    /// As [`Planner::plan`].
    fn plan_observed<U, R>(
        &self,
        problem: &Problem<'_, U, S, D>,
        rng: &mut R,
        observer: &mut dyn Observer<D>,
    ) -> Result<Plan<D>>
    where
        U: Utility<D> + Sync + ?Sized,
        R: Rng + ?Sized,
    {
        let scenarios = PlanningScenarios::draw(problem, rng)?;
        self.plan_on(problem, &scenarios, rng, observer)
    }
}

impl<const S: usize, const D: usize, P: Planner<S, D> + ?Sized> Planner<S, D> for &P {
    fn plan_on<U, R>(
        &self,
        problem: &Problem<'_, U, S, D>,
        scenarios: &PlanningScenarios<D>,
        rng: &mut R,
        observer: &mut dyn Observer<D>,
    ) -> Result<Plan<D>>
    where
        U: Utility<D> + Sync + ?Sized,
        R: Rng + ?Sized,
    {
        (**self).plan_on(problem, scenarios, rng, observer)
    }
}

impl<const S: usize, const D: usize, P: Planner<S, D> + ?Sized> Planner<S, D> for Box<P> {
    fn plan_on<U, R>(
        &self,
        problem: &Problem<'_, U, S, D>,
        scenarios: &PlanningScenarios<D>,
        rng: &mut R,
        observer: &mut dyn Observer<D>,
    ) -> Result<Plan<D>>
    where
        U: Utility<D> + Sync + ?Sized,
        R: Rng + ?Sized,
    {
        (**self).plan_on(problem, scenarios, rng, observer)
    }
}

/// What the whole planner does with a problem's warm start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum WarmStartPolicy {
    /// Compute the seed as well and climb from the better of the two (paired on the same
    /// scenarios): the warm start wins only when strictly better.
    #[default]
    CompareWithSeed,
    /// Skip the seed and climb from the warm start (cheaper receding-horizon steps).
    SkipSeed,
}

/// The paper's planner: the heuristic seed ([`crate::HeuristicSeed`]), then the
/// hill-climb ([`crate::HillClimb`]) from it, or from the warm start when that is better.
///
/// # Math
///
/// ```text
/// seed:   a* = argmax_a J(S_{1 a_1}, .., S_{Nd a_Nd})      a ∈ {1..T}^Nd   (section V.B)
/// climb:  u ← u + δ g Vmax e (projected onto |u| <= g Vmax) while the paired gain > 0
/// ```
///
/// # References
///
/// Paper sections IV and V.B.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SeedAndClimb {
    /// The seed's settings.
    pub seed: SeedSettings,
    /// The hill-climb's settings.
    pub climb: HillClimbSettings,
    /// What to do with a warm start.
    pub warm_start: WarmStartPolicy,
}

impl SeedAndClimb {
    /// The planner with the given settings.
    ///
    /// # Errors
    ///
    /// As [`SeedSettings::validate`] and [`HillClimbSettings::validate`].
    pub fn new(seed: SeedSettings, climb: HillClimbSettings) -> Result<Self> {
        seed.validate()?;
        climb.validate()?;
        Ok(Self {
            seed,
            climb,
            warm_start: WarmStartPolicy::default(),
        })
    }

    /// The same planner with another warm-start policy.
    #[must_use]
    pub fn with_warm_start_policy(mut self, policy: WarmStartPolicy) -> Self {
        self.warm_start = policy;
        self
    }
}

impl<const S: usize, const D: usize> Planner<S, D> for SeedAndClimb {
    fn plan_on<U, R>(
        &self,
        problem: &Problem<'_, U, S, D>,
        scenarios: &PlanningScenarios<D>,
        rng: &mut R,
        observer: &mut dyn Observer<D>,
    ) -> Result<Plan<D>>
    where
        U: Utility<D> + Sync + ?Sized,
        R: Rng + ?Sized,
    {
        self.seed.validate()?;
        self.climb.validate()?;
        let mut engine = Engine::new(problem, scenarios)?;
        let mut stats = Stats::default();
        let warm = problem.warm_start();
        // A warm start that breaks the airspace (the drones' estimates moved since it
        // was planned) is not a start: the seed runs instead.
        let warm = match warm {
            Some(w) => {
                let wi = engine.incumbent(w.to_vec())?;
                let clear =
                    crate::separation::plan_conflict(problem, &wi.states, &wi.commands).is_none();
                clear.then_some(wi)
            }
            None => None,
        };
        let mut targets = None;
        let (start, inc, rendezvous, seed_search, status) = match (warm, self.warm_start) {
            (Some(wi), WarmStartPolicy::SkipSeed) => (StartPoint::WarmStart, wi, None, None, None),
            (warm, _) => {
                let s = seed(&mut engine, &self.seed, rng)?;
                observer.seed(s.search, &s.incumbent.estimate()?);
                let seed_targets = s.targets;
                match warm {
                    Some(wi) => {
                        let gain = paired_mean(wi.total(), s.incumbent.total());
                        // With no-fly zones the warm start (the previous plan shifted) may
                        // now cross one: it wins only when it keeps out as well as the seed.
                        let keeps_out = crate::no_fly::violations(problem, &wi.commands)?
                            <= crate::no_fly::violations(problem, &s.incumbent.commands)?;
                        if gain > 0.0 && keeps_out {
                            (StartPoint::WarmStart, wi, None, Some(s.search), None)
                        } else {
                            targets = seed_targets;
                            (
                                StartPoint::Seed,
                                s.incumbent,
                                s.assignment,
                                Some(s.search),
                                Some(s.status),
                            )
                        }
                    }
                    None => {
                        targets = seed_targets;
                        (
                            StartPoint::Seed,
                            s.incumbent,
                            s.assignment,
                            Some(s.search),
                            Some(s.status),
                        )
                    }
                }
            }
        };
        stats.seed_evaluations = engine.evaluations;
        let seed_value = Some(inc.estimate()?);
        let (inc, termination) = climb(&mut engine, inc, &self.climb, &mut stats, observer)?;
        let mut plan = crate::plan::assemble(
            &engine,
            inc,
            Outcome {
                rendezvous,
                seed_value,
                seed_search,
                start,
                termination,
                stats,
            },
        )?;
        plan.rendezvous_status = status;
        plan.rendezvous_targets = targets;
        observer.finished(&plan);
        Ok(plan)
    }
}

/// `mean_s (a_s - b_s)`.
pub(crate) fn paired_mean(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x - y).sum::<f64>() / a.len() as f64
}
