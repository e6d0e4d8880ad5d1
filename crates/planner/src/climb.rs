//! The local hill-climb: a compass (pattern) search over single commands, accepting a
//! change only when its paired expected-utility gain on the common scenarios is positive.

use rand::Rng;
use swarm_dyn::{Command, SpeedLimitKind};
use utility::Utility;

use crate::engine::{Engine, Gain, Incumbent, Move};
use crate::error::{Result, setting};
use crate::plan::{Outcome, Plan, StartPoint, Stats, Termination};
use crate::planner::{IterationState, Observer, Planner};
use crate::problem::Problem;
use crate::scenarios::PlanningScenarios;

/// The smallest gain, relative to `1 + |J|`, that counts as an improvement: a change
/// whose paired gain is within rounding of 0 (a drone far beyond every radius and the
/// kernel's reach) is not accepted.
const ROUNDING_FLOOR: f64 = 1e-12;

/// The settings of the hill-climb.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HillClimbSettings {
    /// The first step size `δ_0`, as a fraction of the command bound `g Vmax`; in
    /// `(0, 2]`.
    pub initial_step: f64,
    /// The factor the step shrinks by after a pass over all commands without an
    /// accepted move; in `(0, 1)`.
    pub shrink: f64,
    /// The tolerance: stop when the step falls below it (fraction of `g Vmax`, `> 0`).
    pub min_step: f64,
    /// Candidate moves per parallel batch (at least 1); the best improving move of a
    /// batch is accepted. A setting, never the thread count, so that results do not
    /// depend on the threads.
    pub batch: usize,
    /// Accept a move only when its paired gain is positive and exceeds `z` of its own
    /// standard errors (`z >= 0`). The default 1 skips gains within Monte Carlo noise of
    /// zero: on the paper-like 3 x 6 problem (1000 scenarios) it reaches 95 % of the
    /// out-of-sample improvement of `z = 0` (checked on 20 000 fresh scenarios) with a
    /// third of the evaluations. `z = 0` accepts every positive gain. Either never lowers
    /// the sample-average objective.
    pub acceptance_z: f64,
    /// The evaluation budget of the local search (the seed's evaluations not counted;
    /// 0 skips the search).
    pub max_evaluations: usize,
    /// The iteration limit (polled batches); at least 1 (`max_evaluations = 0` skips the
    /// search).
    pub max_iterations: usize,
}

impl Default for HillClimbSettings {
    /// `δ_0 = 0.25 g Vmax`, halved on failure down to `g Vmax / 16`; batches of 8; gains
    /// above one standard error; at most 2000 evaluations and 10 000 iterations.
    fn default() -> Self {
        Self {
            initial_step: 0.25,
            shrink: 0.5,
            min_step: 1.0 / 16.0,
            batch: 8,
            acceptance_z: 1.0,
            max_evaluations: 2000,
            max_iterations: 10_000,
        }
    }
}

impl HillClimbSettings {
    /// Checks the settings.
    ///
    /// # Errors
    ///
    /// [`crate::Error::InvalidSetting`] for a setting outside its domain.
    pub fn validate(&self) -> Result<()> {
        setting(
            "initial_step",
            self.initial_step,
            self.initial_step > 0.0 && self.initial_step <= 2.0,
            "must be in (0, 2] (fraction of g Vmax)",
        )?;
        setting(
            "shrink",
            self.shrink,
            self.shrink > 0.0 && self.shrink < 1.0,
            "must be in (0, 1)",
        )?;
        setting(
            "min_step",
            self.min_step,
            self.min_step > 0.0,
            "must be finite and > 0",
        )?;
        setting("batch", self.batch as f64, self.batch >= 1, "must be >= 1")?;
        setting(
            "max_iterations",
            self.max_iterations as f64,
            self.max_iterations >= 1,
            "must be >= 1",
        )?;
        setting(
            "acceptance_z",
            self.acceptance_z,
            self.acceptance_z >= 0.0,
            "must be finite and >= 0",
        )
    }
}

/// The hill-climb alone, as a planner: from the problem's warm start, or from coasting
/// (all commands zero) without one.
///
/// # Math
///
/// A compass search (generalised pattern search) on the sample-average objective `J` of
/// [`crate::Problem`]. The poll set of command `u^i_k` is `{Π(u^i_k ± δ U e_c) : c =
/// 1..D}` with `U = g Vmax` and `Π` the radial projection onto the disc `|u| <= U` (so
/// every candidate is admissible). Under the exact speed limit
/// (`swarm_dyn::SpeedLimitKind::Exact`) `Π` projects onto the disc of `u^i_k` at the
/// incumbent's velocity `v^i_k` and then pulls the candidate back along the move until
/// every later velocity of the drone stays within `Vmax`
/// (`swarm_dyn::DroneModel::retract_command`). Candidates are polled in the fixed order (drone,
/// step, direction) in batches of one drone's commands; the move of largest paired gain
///
/// ```text
/// Δ_s = Σ_{h > k} γ^{h-1} (U_{s,h}(candidate) - U_{s,h}(incumbent)),   gain = mean_s Δ_s
/// ```
///
/// is accepted when `gain > 1e-12 (1 + |J|)` (above rounding) and `gain > z SE(Δ)`.
/// After a pass over every command without an accepted move the step shrinks, `δ ←
/// shrink δ`; the search stops when `δ < min_step`, or on the budget. A change of `u_k`
/// moves the drone only from step `k + 1` on, so only those steps are re-evaluated, and
/// with a decomposable utility (`utility::Separable`) only the moved drone's terms: the
/// other drones' combined lanes are kept per step.
///
/// # References
///
/// T. G. Kolda, R. M. Lewis, V. Torczon, "Optimization by direct search: new
/// perspectives on some classical and modern methods", SIAM Review 45(3), 2003
/// (compass search); paper section IV ("small variations ... until a local maximum").
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HillClimb {
    /// The settings.
    pub settings: HillClimbSettings,
}

impl HillClimb {
    /// The hill-climb with the given settings.
    ///
    /// # Errors
    ///
    /// As [`HillClimbSettings::validate`].
    pub fn new(settings: HillClimbSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self { settings })
    }
}

impl<const S: usize, const D: usize> Planner<S, D> for HillClimb {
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
        self.settings.validate()?;
        let mut engine = Engine::new(problem, scenarios)?;
        let (start, commands) = match problem.warm_start() {
            Some(w) => (StartPoint::WarmStart, w.to_vec()),
            None => (
                StartPoint::Coast,
                vec![Command::zero(); problem.drones() * problem.horizon()],
            ),
        };
        let inc = engine.incumbent(commands)?;
        // The climb keeps the airspace from a start that keeps it.
        if let Some(c) = crate::separation::plan_conflict(problem, &inc.states, &inc.commands) {
            return Err(crate::separation::conflict_error(c));
        }
        let start_value = inc.estimate()?;
        let mut stats = Stats::default();
        let (inc, termination) = climb(&mut engine, inc, &self.settings, &mut stats, observer)?;
        let plan = crate::plan::assemble(
            &engine,
            inc,
            Outcome {
                rendezvous: None,
                seed_value: (start == StartPoint::WarmStart).then_some(start_value),
                seed_search: None,
                start,
                termination,
                stats,
            },
        )?;
        observer.finished(&plan);
        Ok(plan)
    }
}

/// Runs the compass search from `inc`.
pub(crate) fn climb<U, const S: usize, const D: usize>(
    engine: &mut Engine<'_, '_, U, S, D>,
    inc: Incumbent<S, D>,
    settings: &HillClimbSettings,
    stats: &mut Stats,
    observer: &mut dyn Observer<D>,
) -> Result<(Incumbent<S, D>, Termination)>
where
    U: Utility<D> + Sync + ?Sized,
{
    let nd = engine.drones();
    climb_drones(engine, inc, settings, stats, observer, 0..nd)
}

/// Runs the compass search from `inc` over the commands of the drones in `drones` only
/// (the others keep theirs).
pub(crate) fn climb_drones<U, const S: usize, const D: usize>(
    engine: &mut Engine<'_, '_, U, S, D>,
    mut inc: Incumbent<S, D>,
    settings: &HillClimbSettings,
    stats: &mut Stats,
    observer: &mut dyn Observer<D>,
    drones: core::ops::Range<usize>,
) -> Result<(Incumbent<S, D>, Termination)>
where
    U: Utility<D> + Sync + ?Sized,
{
    let (t, nd) = (engine.horizon(), engine.drones());
    let dirs = 2 * D;
    let first = drones.start.min(nd) * t * dirs;
    let coordinates = drones.end.min(nd) * t * dirs;
    let bounds: Vec<f64> = (0..nd)
        .map(|i| engine.problem.model(i).speed_limit().command_bound())
        .collect();
    // No-fly zones: whether each drone's incumbent path keeps out (moves of a drone that
    // does must keep it out; a drone already in violation is not held to it).
    let zones = engine.problem.no_fly().is_some();
    let mut keeps_out: Vec<bool> = (0..nd)
        .map(|i| {
            engine
                .problem
                .zone_violation(
                    i,
                    &inc.states[i * (t + 1)],
                    &inc.commands[i * t..(i + 1) * t],
                )
                .map(|v| v.is_none())
        })
        .collect::<Result<_>>()?;
    let mut tail: Vec<Command<D>> = Vec::with_capacity(t);
    let mut moves: Vec<Move<D>> = Vec::with_capacity(settings.batch);
    let mut gains = vec![Gain::default(); settings.batch];
    let mut step = settings.initial_step;
    let mut spent = 0usize;
    let mut scratch = crate::separation::MoveScratch::default();
    let termination = 'search: loop {
        let mut improved = false;
        let mut any = false;
        let mut idx = first;
        while idx < coordinates {
            if spent >= settings.max_evaluations {
                break 'search Termination::BudgetExhausted {
                    evaluations: engine.evaluations,
                };
            }
            let cap = settings.batch.min(settings.max_evaluations - spent);
            moves.clear();
            // A batch changes one drone (the other drones' lanes are then shared).
            let batch_drone = idx / (t * dirs);
            while idx < coordinates && moves.len() < cap {
                let (i, k, d) = (idx / (t * dirs), (idx / dirs) % t, idx % dirs);
                if i != batch_drone {
                    break;
                }
                idx += 1;
                let current = inc.commands[i * t + k];
                let mut v = *current.value();
                let sign = if d % 2 == 0 { 1.0 } else { -1.0 };
                v[d / 2] += sign * step * bounds[i];
                let model = engine.problem.model(i);
                let command = match model.speed_limit_kind() {
                    SpeedLimitKind::Disc => model.clamped_command(v)?,
                    // The exact disc moves with the velocity, and a change of u_k moves
                    // every later velocity: project onto its own disc, then pull back
                    // until the later (unchanged) commands stay admissible.
                    _ => model.retract_command(
                        &inc.states[i * (t + 1)..(i + 1) * (t + 1)],
                        k,
                        &current,
                        &v,
                    )?,
                };
                if zones && keeps_out[i] && command.value() != current.value() {
                    tail.clear();
                    tail.extend_from_slice(&inc.commands[i * t + k..(i + 1) * t]);
                    tail[0] = command;
                    let from = &inc.states[i * (t + 1) + k];
                    if engine.problem.zone_violation(i, from, &tail)?.is_some() {
                        stats.zone_rejections += 1;
                        continue;
                    }
                }
                let mv = Move {
                    drone: i,
                    step: k,
                    command,
                };
                // The airspace: a move that would bring the drone closer to another
                // than the separation, at any instant, is not polled.
                if command.value() != current.value()
                    && crate::separation::move_conflict(engine.problem, &inc, &mv, &mut scratch)?
                        .is_none()
                {
                    moves.push(mv);
                }
            }
            if moves.is_empty() {
                continue;
            }
            any = true;
            let batch = &mut gains[..moves.len()];
            engine.move_gains(&mut inc, &moves, batch)?;
            spent += moves.len();
            stats.iterations += 1;
            let mut best = 0;
            for (m, g) in batch.iter().enumerate() {
                if g.mean > batch[best].mean {
                    best = m;
                }
            }
            let g = batch[best];
            // A gain within rounding of the incumbent's value is no gain (the lanes path
            // forms Δ as a sum minus a precomputed tail, not term by term).
            let floor = ROUNDING_FLOOR * (1.0 + inc.mean().abs());
            let accepted = g.mean > floor && g.mean > settings.acceptance_z * g.std_error;
            if accepted {
                let mv = moves[best];
                engine.apply(&mut inc, &mv)?;
                if zones && !keeps_out[mv.drone] {
                    let i = mv.drone;
                    keeps_out[i] = engine
                        .problem
                        .zone_violation(
                            i,
                            &inc.states[i * (t + 1)],
                            &inc.commands[i * t..(i + 1) * t],
                        )?
                        .is_none();
                }
                stats.accepted += 1;
                improved = true;
            }
            observer.iteration(&IterationState {
                iteration: stats.iterations,
                evaluations: engine.evaluations,
                step,
                value: inc.mean(),
                best_gain: g.mean,
                best_gain_std_error: g.std_error,
                accepted,
            });
            if stats.iterations >= settings.max_iterations {
                break 'search Termination::MaxIterations;
            }
        }
        if !any {
            break Termination::NoImprovement;
        }
        if !improved {
            step *= settings.shrink;
            if step < settings.min_step {
                break Termination::StepBelowTolerance { step };
            }
        }
    };
    stats.final_step = step;
    Ok((inc, termination))
}
