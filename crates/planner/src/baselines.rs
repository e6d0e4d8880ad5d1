//! Baseline planners behind the same [`Planner`] trait, to measure the default planner
//! against: greedy (one drone at a time), random shooting and the cross-entropy method.
//! Each spends at most a given number of candidate evaluations on the same common
//! scenarios, and each is deterministic from the generator it is given.
//!
//! # Airspace
//!
//! Under no-fly zones ([`Problem::with_no_fly`]) or a separation
//! ([`Problem::with_separation`]) every baseline returns an admissible plan or a typed
//! error ([`Error::NoAdmissibleCandidate`], [`Error::NoSeparatedPlan`]): a candidate is
//! built one drone at a time, and drone `i`'s commands are kept only when its
//! continuous-time path keeps out of every zone and clears the drones `0..i` by the
//! separation at every instant (the exact checks of [`crate::no_fly`] and
//! [`crate::separation`]); otherwise they are redrawn (random shooting, the cross-entropy
//! method: at most 100 draws per drone, then the candidate is given up; at most 20 given
//! up candidates per evaluation in all) or left out (greedy's rendezvous sets, which are
//! the seed's: towards the drones' stations and repaired around the zones). A rejected
//! candidate is never evaluated, so the budget counts admissible evaluations only, as for
//! the default planner; [`crate::Stats::airspace_rejections`] counts the rejections.
//! Without zones or separation every draw is kept and the plans are exactly those of the
//! unconstrained baselines.

use nalgebra::SVector;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use swarm_dyn::{Command, FollowSettings, RendezvousTable};
use utility::Utility;

use crate::climb::{HillClimbSettings, climb_drones};
use crate::engine::{Engine, Incumbent};
use crate::error::{Error, Result, setting};
use crate::plan::{Outcome, Plan, StartPoint, Stats, Termination};
use crate::planner::{Observer, Planner};
use crate::problem::Problem;
use crate::scenarios::PlanningScenarios;
use crate::seed::Rendezvous;

/// Draws of one drone's commands (random shooting, the cross-entropy method) before a
/// candidate whose drone cannot be placed in the airspace is given up.
const DRONE_DRAWS: usize = 100;

/// Candidates given up per evaluation, at most, before a baseline stops drawing: the
/// search always ends, on a problem whose admissible set is tiny or empty too.
const CANDIDATE_DRAWS: usize = 20;

/// The airspace check of a baseline's candidate, built one drone at a time: drone `i`'s
/// path under `commands` (its `T` commands) keeps out of every no-fly zone and clears the
/// drones `0..i` already placed (`prior_states[j (T + 1) + k]`, `prior_commands[j T +
/// k]`) by the separation at every instant; `states` receives drone `i`'s mean states
/// `0..=T`. The exact checks of [`crate::no_fly`] and [`crate::separation`], the same the
/// plan is finally held to, so that a plan assembled from admissible drones is admissible.
fn drone_admissible<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    i: usize,
    commands: &[Command<D>],
    (prior_states, prior_commands): (&[SVector<f64, S>], &[Command<D>]),
    states: &mut Vec<SVector<f64, S>>,
) -> Result<bool> {
    let t = problem.horizon();
    let start = problem.starts()[i].mean;
    if problem.zone_violation(i, &start, commands)?.is_some() {
        return Ok(false);
    }
    if problem.separation().is_none() {
        return Ok(true);
    }
    states.clear();
    states.resize(t + 1, start);
    problem
        .model(i)
        .mean_path_into(&start, commands, &mut states[1..])?;
    for j in 0..i {
        let other = (
            problem.model(j),
            &prior_states[j * (t + 1)..(j + 1) * (t + 1)],
            &prior_commands[j * t..(j + 1) * t],
        );
        let req = crate::separation::required(problem, i, j);
        if crate::separation::pair_clear((problem.model(i), states, commands), other, 0, req)
            .is_some()
        {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Whether the problem has an airspace (zones or a separation) the baselines must keep.
fn has_airspace<U: Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
) -> bool {
    problem.no_fly().is_some() || problem.separation().is_some()
}

/// A candidate built one drone at a time under the airspace: the states and commands of
/// the drones placed so far, drone-major.
struct Placed<const S: usize, const D: usize> {
    states: Vec<SVector<f64, S>>,
    commands: Vec<Command<D>>,
    scratch: Vec<SVector<f64, S>>,
}

impl<const S: usize, const D: usize> Placed<S, D> {
    fn new() -> Self {
        Self {
            states: Vec::new(),
            commands: Vec::new(),
            scratch: Vec::new(),
        }
    }

    fn clear(&mut self) {
        self.states.clear();
        self.commands.clear();
    }

    /// Places drone `i = self.drones()` on `commands` when they are admissible against
    /// the drones placed before it; `Ok(false)` (nothing placed) otherwise.
    fn try_place<U: Utility<D> + ?Sized>(
        &mut self,
        problem: &Problem<'_, U, S, D>,
        commands: &[Command<D>],
    ) -> Result<bool> {
        let i = self.commands.len() / problem.horizon().max(1);
        if has_airspace(problem)
            && !drone_admissible(
                problem,
                i,
                commands,
                (&self.states, &self.commands),
                &mut self.scratch,
            )?
        {
            return Ok(false);
        }
        if problem.separation().is_some() {
            self.states.extend_from_slice(&self.scratch);
        }
        self.commands.extend_from_slice(commands);
        Ok(true)
    }
}

/// The greedy baseline: one drone at a time, in index order, each choosing its commands
/// with the drones before it fixed and the drones after it coasting (zero commands).
///
/// # Math
///
/// ```text
/// for i = 1..Nd:
///     u^i ← argmax_{j ∈ {coast, 1..T}} J(u^1 .. u^{i-1}, S_ij, 0 .. 0)     (T + 1 candidates)
///     u^i ← compass search over u^i alone from there (budget (B - Nd T) / Nd)
/// ```
///
/// It never revisits an earlier drone: what the joint search (the paper's seed over all
/// `T^Nd` assignments, then a climb over every command) gains over it is the value of
/// coordination. Under an airspace (module docs) `S_ij` is the seed's zone-repaired set
/// towards drone `i`'s station, only sets admissible against the zones and drones
/// `1..i-1` are evaluated, coasting is kept only when admissible, and the compass search
/// polls only moves that keep the zones and the separation from every other drone
/// (the later ones coasting), so the plan stays admissible.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Greedy {
    /// The follow controller of the rendezvous command sets `S_ij`.
    pub follow: FollowSettings,
    /// The per-drone compass search (its `max_evaluations` is replaced by the drone's
    /// share of [`Greedy::max_evaluations`]).
    pub climb: HillClimbSettings,
    /// The evaluation budget in all (at least 1).
    pub max_evaluations: usize,
}

impl Default for Greedy {
    /// The default follow controller and compass search, 1000 evaluations.
    fn default() -> Self {
        Self {
            follow: FollowSettings::default(),
            climb: HillClimbSettings::default(),
            max_evaluations: 1000,
        }
    }
}

impl Greedy {
    /// The greedy baseline with a budget of `max_evaluations` (and default settings
    /// otherwise).
    #[must_use]
    pub fn with_budget(max_evaluations: usize) -> Self {
        Self {
            max_evaluations,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<()> {
        self.climb.validate()?;
        setting(
            "max_evaluations",
            self.max_evaluations as f64,
            self.max_evaluations >= 1,
            "must be >= 1",
        )
    }
}

impl<const S: usize, const D: usize> Planner<S, D> for Greedy {
    fn plan_on<U, R>(
        &self,
        problem: &Problem<'_, U, S, D>,
        scenarios: &PlanningScenarios<D>,
        _rng: &mut R,
        observer: &mut dyn Observer<D>,
    ) -> Result<Plan<D>>
    where
        U: Utility<D> + Sync + ?Sized,
        R: Rng + ?Sized,
    {
        self.validate()?;
        let mut engine = Engine::new(problem, scenarios)?;
        let (t, nd) = (problem.horizon(), problem.drones());
        let means: Vec<SVector<f64, S>> = problem.starts().iter().map(|g| g.mean).collect();
        let points = problem.target_means();
        // The seed's command sets: `S_ij` towards each drone's station under a
        // separation, repaired around the no-fly zones (the plain table without either).
        let table = Rendezvous::compute(problem, &means, &points, &self.follow)?;
        let options = crate::no_fly::seed_options(problem, &table, &points, &self.follow, true)?;
        let option = |i: usize, j: usize| &options.commands[(i * t + j - 1) * t..][..t];
        let mut inc = engine.incumbent(vec![Command::zero(); nd * t])?;
        let mut stats = Stats::default();
        let mut assignment = Vec::with_capacity(nd);
        let mut termination = Termination::NoImprovement;
        let share = self.max_evaluations.saturating_sub(1 + nd * t) / nd;
        let airspace = has_airspace(problem);
        let mut scratch = Vec::new();
        for i in 0..nd {
            // Under an airspace drone i is held to the zones and to the drones before it
            // (final: greedy never revisits them); the drones after it are checked
            // against it in their turn. Coasting is kept only when it is admissible.
            let mut admissible = |engine_inc: &Incumbent<S, D>, commands: &[Command<D>]| {
                if !airspace {
                    return Ok::<bool, Error>(true);
                }
                drone_admissible(
                    problem,
                    i,
                    commands,
                    (&engine_inc.states, &engine_inc.commands),
                    &mut scratch,
                )
            };
            let mut placed = admissible(&inc, &inc.commands[i * t..(i + 1) * t])?;
            let mut chosen = None;
            for j in 1..=t {
                if engine.evaluations >= self.max_evaluations {
                    break;
                }
                let plan = option(i, j);
                if !admissible(&inc, plan)? {
                    stats.airspace_rejections += 1;
                    continue;
                }
                let mut commands = inc.commands.clone();
                commands[i * t..(i + 1) * t].copy_from_slice(plan);
                let cand = engine.incumbent(commands)?;
                if !placed || cand.mean() > inc.mean() {
                    inc = cand;
                    chosen = Some(j);
                    placed = true;
                }
            }
            if !placed {
                return Err(Error::NoAdmissibleCandidate {
                    planner: "greedy",
                    draws: t + 1,
                });
            }
            assignment.push(chosen);
            let budget = share.min(self.max_evaluations.saturating_sub(engine.evaluations));
            if budget > 0 {
                let settings = HillClimbSettings {
                    max_evaluations: budget,
                    ..self.climb
                };
                let (next, term) =
                    climb_drones(&mut engine, inc, &settings, &mut stats, observer, i..i + 1)?;
                inc = next;
                termination = term;
            }
        }
        if engine.evaluations >= self.max_evaluations {
            termination = Termination::BudgetExhausted {
                evaluations: engine.evaluations,
            };
        }
        let rendezvous = assignment.iter().copied().collect::<Option<Vec<usize>>>();
        finish(
            engine,
            inc,
            rendezvous,
            termination,
            stats,
            observer,
            StartPoint::Coast,
        )
    }
}

/// The random-shooting baseline: `max_evaluations` candidate plans, every command drawn
/// uniformly from its drone's admissible disc, the best on the common scenarios kept.
///
/// # Math
///
/// ```text
/// u^{i,(c)}_k ~ Uniform{ |u| <= g Vmax },  c = 1..B,   u* = argmax_c J(u^(c))
/// ```
///
/// Draws from `rng`: for each candidate, drone-major then step, one rejection-sampled
/// point of the cube `[-1, 1]^D` inside the unit ball, scaled by `g Vmax`. Under an
/// airspace a drone's `T` commands are redrawn until its path is admissible against the
/// zones and the drones before it (module docs): a uniform draw conditioned on that.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RandomShooting {
    /// The number of candidates `B` (at least 1).
    pub max_evaluations: usize,
}

impl Default for RandomShooting {
    /// 1000 candidates.
    fn default() -> Self {
        Self {
            max_evaluations: 1000,
        }
    }
}

impl<const S: usize, const D: usize> Planner<S, D> for RandomShooting {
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
        setting(
            "max_evaluations",
            self.max_evaluations as f64,
            self.max_evaluations >= 1,
            "must be >= 1",
        )?;
        let mut engine = Engine::new(problem, scenarios)?;
        let (t, nd) = (problem.horizon(), problem.drones());
        let mut best: Option<Incumbent<S, D>> = None;
        let mut stats = Stats::default();
        let mut placed = Placed::new();
        let mut drone = Vec::with_capacity(t);
        let max_draws = self.max_evaluations.saturating_mul(CANDIDATE_DRAWS);
        let mut draws = 0usize;
        while engine.evaluations < self.max_evaluations && draws < max_draws {
            draws += 1;
            placed.clear();
            'drones: for i in 0..nd {
                let model = problem.model(i);
                let bound = model.speed_limit().command_bound();
                for _ in 0..DRONE_DRAWS {
                    drone.clear();
                    for _ in 0..t {
                        let v = loop {
                            let v =
                                SVector::<f64, D>::from_fn(|_, _| 2.0 * rng.random::<f64>() - 1.0);
                            if v.norm_squared() <= 1.0 {
                                break v;
                            }
                        };
                        drone.push(model.clamped_command(v * bound)?);
                    }
                    if placed.try_place(problem, &drone)? {
                        continue 'drones;
                    }
                    stats.airspace_rejections += 1;
                }
                break;
            }
            if placed.commands.len() < nd * t {
                continue;
            }
            let cand = engine.incumbent(placed.commands.clone())?;
            if best.as_ref().is_none_or(|b| cand.mean() > b.mean()) {
                best = Some(cand);
            }
        }
        let inc = best.ok_or(Error::NoAdmissibleCandidate {
            planner: "random shooting",
            draws,
        })?;
        let termination = Termination::BudgetExhausted {
            evaluations: engine.evaluations,
        };
        finish(
            engine,
            inc,
            None,
            termination,
            stats,
            observer,
            StartPoint::Coast,
        )
    }
}

/// The cross-entropy method: a diagonal Gaussian over all `Nd T D` command components,
/// refitted to the elite of each generation.
///
/// # Math
///
/// ```text
/// generation g:  u^(c) = Π(μ + σ ⊙ z^(c)),  z ~ N(0, I),  c = 1..M   (Π: onto |u| <= g Vmax)
///                E = the ceil(ρ M) candidates of largest J
///                μ ← α mean_E(u) + (1 - α) μ,   σ ← α sd_E(u) + (1 - α) σ,  σ >= σ_min
/// ```
///
/// from `μ = 0` (coasting), or the problem's warm start when it has one, and `σ = σ_0 g
/// Vmax`, until the budget is spent; the best candidate ever evaluated is the plan. Under
/// an airspace (module docs) each generation holds admissible samples only (a drone's
/// sample redrawn until its path keeps the zones and the separation from the drones
/// before it), so the elite set, and the refit, are drawn from admissible plans; a
/// generation cut short by the draw limit is refitted from the `ceil(ρ M')` best of its
/// `M'` samples.
///
/// # References
///
/// R. Y. Rubinstein, D. P. Kroese, *The Cross-Entropy Method*, Springer 2004; P.-T. de
/// Boer, D. P. Kroese, S. Mannor, R. Y. Rubinstein, "A tutorial on the cross-entropy
/// method", Annals of Operations Research 134, 2005 (smoothed updates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossEntropy {
    /// Candidates per generation `M` (at least 2).
    pub population: usize,
    /// The elite fraction `ρ`, in `(0, 1]`.
    pub elite_fraction: f64,
    /// The smoothing `α`, in `(0, 1]`.
    pub smoothing: f64,
    /// The initial standard deviation `σ_0`, a fraction of `g Vmax` (`> 0`).
    pub initial_std: f64,
    /// The floor `σ_min` of the standard deviation, a fraction of `g Vmax` (`>= 0`).
    pub min_std: f64,
    /// The evaluation budget in all (at least 1).
    pub max_evaluations: usize,
}

impl Default for CrossEntropy {
    /// 50 candidates per generation, elite 10 %, smoothing 0.7, `σ_0 = 0.5 g Vmax`,
    /// `σ_min = 0.01 g Vmax`, 1000 evaluations.
    fn default() -> Self {
        Self {
            population: 50,
            elite_fraction: 0.1,
            smoothing: 0.7,
            initial_std: 0.5,
            min_std: 0.01,
            max_evaluations: 1000,
        }
    }
}

impl CrossEntropy {
    /// The default method with a budget of `max_evaluations`.
    #[must_use]
    pub fn with_budget(max_evaluations: usize) -> Self {
        Self {
            max_evaluations,
            ..Self::default()
        }
    }

    /// Checks the settings.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidSetting`] for a setting outside its domain.
    pub fn validate(&self) -> Result<()> {
        setting(
            "population",
            self.population as f64,
            self.population >= 2,
            "must be >= 2",
        )?;
        setting(
            "elite_fraction",
            self.elite_fraction,
            self.elite_fraction > 0.0 && self.elite_fraction <= 1.0,
            "must be in (0, 1]",
        )?;
        setting(
            "smoothing",
            self.smoothing,
            self.smoothing > 0.0 && self.smoothing <= 1.0,
            "must be in (0, 1]",
        )?;
        setting(
            "initial_std",
            self.initial_std,
            self.initial_std > 0.0,
            "must be finite and > 0 (fraction of g Vmax)",
        )?;
        setting(
            "min_std",
            self.min_std,
            self.min_std >= 0.0,
            "must be finite and >= 0 (fraction of g Vmax)",
        )?;
        setting(
            "max_evaluations",
            self.max_evaluations as f64,
            self.max_evaluations >= 1,
            "must be >= 1",
        )
    }
}

impl<const S: usize, const D: usize> Planner<S, D> for CrossEntropy {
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
        self.validate()?;
        let mut engine = Engine::new(problem, scenarios)?;
        let (t, nd) = (problem.horizon(), problem.drones());
        let dims = nd * t * D;
        let bound = |c: usize| problem.model(c / (t * D)).speed_limit().command_bound();
        let mut mu = match problem.warm_start() {
            Some(w) => w.iter().flat_map(|u| u.value().iter().copied()).collect(),
            None => vec![0.0; dims],
        };
        let mut sigma: Vec<f64> = (0..dims).map(|c| self.initial_std * bound(c)).collect();
        let elite = ((self.elite_fraction * self.population as f64).ceil() as usize)
            .clamp(1, self.population);
        let mut best: Option<Incumbent<S, D>> = None;
        let mut generation: Vec<(f64, Vec<f64>)> = Vec::with_capacity(self.population);
        let mut stats = Stats::default();
        let mut placed = Placed::new();
        let mut drone = Vec::with_capacity(t);
        let mut draws = 0usize;
        while engine.evaluations < self.max_evaluations {
            generation.clear();
            let m = self
                .population
                .min(self.max_evaluations - engine.evaluations);
            // Under an airspace the generation is drawn from the admissible samples only
            // (each drone redrawn until it keeps out of the zones and clears the drones
            // before it); inadmissible samples are never evaluated and never elite.
            let mut attempts = 0usize;
            while generation.len() < m && attempts < m.saturating_mul(CANDIDATE_DRAWS) {
                attempts += 1;
                draws += 1;
                placed.clear();
                'drones: for i in 0..nd {
                    for _ in 0..DRONE_DRAWS {
                        drone.clear();
                        for k in 0..t {
                            let base = (i * t + k) * D;
                            let v = SVector::<f64, D>::from_fn(|d, _| {
                                let z: f64 = StandardNormal.sample(rng);
                                mu[base + d] + sigma[base + d] * z
                            });
                            drone.push(problem.model(i).clamped_command(v)?);
                        }
                        if placed.try_place(problem, &drone)? {
                            continue 'drones;
                        }
                        stats.airspace_rejections += 1;
                    }
                    break;
                }
                if placed.commands.len() < nd * t {
                    continue;
                }
                let flat: Vec<f64> = placed
                    .commands
                    .iter()
                    .flat_map(|u| u.value().iter().copied())
                    .collect();
                let cand = engine.incumbent(placed.commands.clone())?;
                generation.push((cand.mean(), flat));
                if best.as_ref().is_none_or(|b| cand.mean() > b.mean()) {
                    best = Some(cand);
                }
            }
            stats.iterations += 1;
            // The last (partial) generation is not refitted; neither is an empty one.
            if m < self.population || generation.is_empty() {
                break;
            }
            // Descending by value; ties keep the draw order (a stable sort).
            generation.sort_by(|a, b| b.0.total_cmp(&a.0));
            let elite = elite.min(
                ((self.elite_fraction * generation.len() as f64).ceil() as usize)
                    .clamp(1, generation.len()),
            );
            let e = &generation[..elite];
            for c in 0..dims {
                let mean = e.iter().map(|x| x.1[c]).sum::<f64>() / elite as f64;
                let var = e.iter().map(|x| (x.1[c] - mean).powi(2)).sum::<f64>() / elite as f64;
                mu[c] = self.smoothing * mean + (1.0 - self.smoothing) * mu[c];
                sigma[c] = (self.smoothing * var.sqrt() + (1.0 - self.smoothing) * sigma[c])
                    .max(self.min_std * bound(c));
            }
        }
        let inc = best.ok_or(Error::NoAdmissibleCandidate {
            planner: "the cross-entropy method",
            draws,
        })?;
        let termination = Termination::BudgetExhausted {
            evaluations: engine.evaluations,
        };
        let start = if problem.warm_start().is_some() {
            StartPoint::WarmStart
        } else {
            StartPoint::Coast
        };
        finish(engine, inc, None, termination, stats, observer, start)
    }
}

/// The all-rush planner: every drone meets the target at the earliest step `j*` that
/// every drone can reach (the rendezvous command sets `S_{i j*}`, then follow), with no
/// search. The negative control of the paper's collaborative result (staggered
/// rendezvous): it is what physics alone would give when every drone can make the same
/// early step.
///
/// # Math
///
/// ```text
/// j* = min { j : S_ij reaches P_j for every drone i }   (T when no step is reachable by all)
/// u^i = S_{i j*},  i = 1..Nd                            (1 evaluation)
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AllRush {
    /// The follow controller of the rendezvous command sets.
    pub follow: FollowSettings,
}

impl<const S: usize, const D: usize> Planner<S, D> for AllRush {
    fn plan_on<U, R>(
        &self,
        problem: &Problem<'_, U, S, D>,
        scenarios: &PlanningScenarios<D>,
        _rng: &mut R,
        observer: &mut dyn Observer<D>,
    ) -> Result<Plan<D>>
    where
        U: Utility<D> + Sync + ?Sized,
        R: Rng + ?Sized,
    {
        self.follow.validate()?;
        let mut engine = Engine::new(problem, scenarios)?;
        let (t, nd) = (problem.horizon(), problem.drones());
        let means: Vec<SVector<f64, S>> = problem.starts().iter().map(|g| g.mean).collect();
        let mut table = RendezvousTable::new();
        table.compute_into(
            problem.models(),
            &means,
            &problem.target_means(),
            &self.follow,
        )?;
        let reached = |j: usize| (0..nd).all(|i| table.report(i, j).is_some_and(|r| r.reached));
        let j = (1..=t).find(|&j| reached(j)).unwrap_or(t);
        let mut commands = Vec::with_capacity(nd * t);
        for i in 0..nd {
            commands.extend_from_slice(table.plan(i, j).ok_or(Error::Internal(
                "the rendezvous table has no command set S_ij for a step 1..=T",
            ))?);
        }
        let inc = engine.incumbent(commands)?;
        finish(
            engine,
            inc,
            Some(vec![j; nd]),
            Termination::SeedOnly,
            Stats::default(),
            observer,
            StartPoint::Seed,
        )
    }
}

/// Assembles a baseline's plan (no seed).
fn finish<U, const S: usize, const D: usize>(
    engine: Engine<'_, '_, U, S, D>,
    inc: Incumbent<S, D>,
    rendezvous: Option<Vec<usize>>,
    termination: Termination,
    stats: Stats,
    observer: &mut dyn Observer<D>,
    start: StartPoint,
) -> Result<Plan<D>>
where
    U: Utility<D> + Sync + ?Sized,
{
    let plan = crate::plan::assemble(
        &engine,
        inc,
        Outcome {
            rendezvous,
            seed_value: None,
            seed_search: None,
            start,
            termination,
            stats,
        },
    )?;
    observer.finished(&plan);
    Ok(plan)
}
