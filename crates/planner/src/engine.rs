//! The evaluation engine: the incumbent plan with its per-step, per-scenario values, and
//! per-thread workers that evaluate candidates in parallel without allocating.

use nalgebra::SVector;
use rayon::prelude::*;
use swarm_dyn::Command;
use utility::{Discount, Estimate, Evaluator, Position, Strategy, Utility};

use crate::error::{Error, Result};
use crate::problem::Problem;
use crate::scenarios::PlanningScenarios;

/// The paired gain of a candidate over the incumbent: mean and standard error of the
/// per-scenario differences `Δ_s = J_s(candidate) - J_s(incumbent)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Gain {
    pub(crate) mean: f64,
    pub(crate) std_error: f64,
}

/// A change of one command: drone `drone`'s command over step `step` becomes `command`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Move<const D: usize> {
    pub(crate) drone: usize,
    pub(crate) step: usize,
    pub(crate) command: Command<D>,
}

/// A plan being improved, with everything a candidate's evaluation reuses.
#[derive(Debug, Clone)]
pub(crate) struct Incumbent<const S: usize, const D: usize> {
    /// `commands[i T + k]`.
    pub(crate) commands: Vec<Command<D>>,
    /// `states[i (T + 1) + k]`: the mean state `m^i_k`, `k = 0..=T`.
    pub(crate) states: Vec<SVector<f64, S>>,
    /// `positions[h Nd + i]`: drone `i`'s mean position at step `h + 1` (step-major, as
    /// `utility::Strategy` wants it).
    pub(crate) positions: Vec<Position<D>>,
    /// `step_values[h N + s]`: the undiscounted utility of step `h` in scenario `s`.
    pub(crate) step_values: Vec<f64>,
    /// `total[s] = Σ_h γ^h step_values[h N + s]`.
    pub(crate) total: Vec<f64>,
}

impl<const S: usize, const D: usize> Incumbent<S, D> {
    pub(crate) fn mean(&self) -> f64 {
        self.total.iter().sum::<f64>() / self.total.len() as f64
    }

    pub(crate) fn estimate(&self) -> Result<Estimate> {
        Ok(Estimate::from_values(&self.total)?)
    }
}

/// Per-thread buffers: one evaluator per step and the candidate's positions.
pub(crate) struct Worker<'s, const D: usize> {
    evaluators: Vec<Evaluator<'s, D>>,
    step_positions: Vec<Position<D>>,
    values: Vec<f64>,
    acc: Vec<f64>,
    commands: Vec<Command<D>>,
    path: Vec<Position<D>>,
    assignment: Vec<usize>,
}

impl<'s, const D: usize> Worker<'s, D> {
    fn new(scenarios: &'s PlanningScenarios<D>) -> Self {
        let (n, t, nd) = (scenarios.len(), scenarios.horizon(), scenarios.drones());
        Self {
            evaluators: (0..t).map(|h| Evaluator::new(scenarios.step(h))).collect(),
            step_positions: vec![Position::<D>::zeros(); nd],
            values: vec![0.0; n],
            acc: vec![0.0; n],
            commands: vec![Command::zero(); t],
            path: vec![Position::<D>::zeros(); t],
            assignment: vec![0; nd],
        }
    }

    /// `values = U` of step `h` with the drones at `step_positions`.
    #[inline]
    fn step_values<U: Utility<D> + ?Sized>(&mut self, utility: &U, h: usize) -> Result<()> {
        let strategy = Strategy::new(&self.step_positions, 1)?;
        self.evaluators[h].values_into(utility, &strategy, Discount::NONE, &mut self.values)?;
        Ok(())
    }
}

/// The evaluation engine of one plan: the problem, its scenarios, the discount weights
/// and one worker per thread of the ambient rayon pool.
pub(crate) struct Engine<'p, 's, U: ?Sized, const S: usize, const D: usize> {
    pub(crate) problem: &'p Problem<'p, U, S, D>,
    pub(crate) scenarios: &'s PlanningScenarios<D>,
    weights: Vec<f64>,
    workers: Vec<Worker<'s, D>>,
    pub(crate) evaluations: usize,
}

impl<'p, 's, U, const S: usize, const D: usize> Engine<'p, 's, U, S, D>
where
    U: Utility<D> + Sync + ?Sized,
{
    pub(crate) fn new(
        problem: &'p Problem<'p, U, S, D>,
        scenarios: &'s PlanningScenarios<D>,
    ) -> Result<Self> {
        if scenarios.horizon() != problem.horizon() {
            return Err(Error::DimensionMismatch {
                what: "scenario horizon (the problem's)",
                expected: problem.horizon(),
                found: scenarios.horizon(),
            });
        }
        if scenarios.drones() != problem.drones() {
            return Err(Error::DimensionMismatch {
                what: "scenario drones (the problem's)",
                expected: problem.drones(),
                found: scenarios.drones(),
            });
        }
        let threads = rayon::current_num_threads().max(1);
        Ok(Self {
            problem,
            scenarios,
            weights: (0..problem.horizon())
                .map(|h| problem.discount().weight(h))
                .collect(),
            workers: (0..threads).map(|_| Worker::new(scenarios)).collect(),
            evaluations: 0,
        })
    }

    pub(crate) fn horizon(&self) -> usize {
        self.problem.horizon()
    }

    pub(crate) fn drones(&self) -> usize {
        self.problem.drones()
    }

    /// The incumbent for the given commands (drone-major, `Nd T`), evaluated on every
    /// step; counts as one evaluation.
    pub(crate) fn incumbent(&mut self, commands: Vec<Command<D>>) -> Result<Incumbent<S, D>> {
        let (t, nd, n) = (self.horizon(), self.drones(), self.scenarios.len());
        let mut inc = Incumbent {
            commands,
            states: vec![SVector::<f64, S>::zeros(); nd * (t + 1)],
            positions: vec![Position::<D>::zeros(); t * nd],
            step_values: vec![0.0; t * n],
            total: vec![0.0; n],
        };
        for i in 0..nd {
            self.roll_drone(&mut inc, i, 0)?;
        }
        self.refresh_values(&mut inc, 0)?;
        self.evaluations += 1;
        Ok(inc)
    }

    /// Re-rolls drone `i` from step `from` with the incumbent's commands.
    fn roll_drone(&self, inc: &mut Incumbent<S, D>, i: usize, from: usize) -> Result<()> {
        let (t, nd) = (self.horizon(), self.drones());
        let model = self.problem.model(i);
        let base = i * (t + 1);
        inc.states[base] = self.problem.starts()[i].mean;
        let (head, tail) = inc.states[base..base + t + 1].split_at_mut(from + 1);
        model.mean_path_into(
            &head[from],
            &inc.commands[i * t + from..(i + 1) * t],
            &mut tail[..t - from],
        )?;
        for h in from..t {
            let x = &inc.states[base + h + 1];
            inc.positions[h * nd + i] = Position::<D>::from_fn(|c, _| x[c]);
        }
        Ok(())
    }

    /// Recomputes the step values from step `from` on and the totals.
    fn refresh_values(&mut self, inc: &mut Incumbent<S, D>, from: usize) -> Result<()> {
        let (t, nd, n) = (self.horizon(), self.drones(), self.scenarios.len());
        let utility = self.problem.utility();
        let w = &mut self.workers[0];
        for h in from..t {
            w.step_positions
                .copy_from_slice(&inc.positions[h * nd..(h + 1) * nd]);
            w.step_values(utility, h)?;
            inc.step_values[h * n..(h + 1) * n].copy_from_slice(&w.values);
        }
        totals_into(&inc.step_values, &self.weights, n, &mut inc.total);
        Ok(())
    }

    /// Applies an accepted move to the incumbent.
    pub(crate) fn apply(&mut self, inc: &mut Incumbent<S, D>, mv: &Move<D>) -> Result<()> {
        let t = self.horizon();
        inc.commands[mv.drone * t + mv.step] = mv.command;
        self.roll_drone(inc, mv.drone, mv.step)?;
        self.refresh_values(inc, mv.step)
    }

    /// The paired gains of single-command moves over the incumbent, in parallel.
    pub(crate) fn move_gains(
        &mut self,
        inc: &Incumbent<S, D>,
        moves: &[Move<D>],
        gains: &mut [Gain],
    ) -> Result<()> {
        let problem = self.problem;
        let weights = &self.weights;
        let (t, nd, n) = (self.horizon(), self.drones(), self.scenarios.len());
        evaluate_batch(
            &mut self.workers,
            &mut self.evaluations,
            moves,
            gains,
            |w, mv| {
                let (i, k) = (mv.drone, mv.step);
                let model = problem.model(i);
                w.commands[k..t].copy_from_slice(&inc.commands[i * t + k..(i + 1) * t]);
                w.commands[k] = mv.command;
                let start = &inc.states[i * (t + 1) + k];
                model.position_path_into(start, &w.commands[k..t], &mut w.path[k..t])?;
                w.acc.fill(0.0);
                for (h, &g) in weights.iter().enumerate().skip(k) {
                    w.step_positions
                        .copy_from_slice(&inc.positions[h * nd..(h + 1) * nd]);
                    w.step_positions[i] = w.path[h];
                    w.step_values(problem.utility(), h)?;
                    let old = &inc.step_values[h * n..(h + 1) * n];
                    for ((a, &v), &o) in w.acc.iter_mut().zip(&w.values).zip(old) {
                        *a += g * (v - o);
                    }
                }
                Ok(gain_of(&w.acc))
            },
        )
    }

    /// The mean expected utility of seed assignments (`assignment[i]` in `0..T` is the
    /// 0-based rendezvous step of drone `i`), given by `decode(candidate, out)`, with the
    /// drones on the precomputed paths `paths[(i T + j) T + h]`.
    pub(crate) fn assignment_values<C, Dec>(
        &mut self,
        paths: &[Position<D>],
        candidates: &[C],
        decode: Dec,
        out: &mut [f64],
    ) -> Result<()>
    where
        C: Sync,
        Dec: Fn(&C, &mut [usize]) + Sync,
    {
        let problem = self.problem;
        let weights = &self.weights;
        let (t, nd) = (self.horizon(), self.drones());
        evaluate_batch(
            &mut self.workers,
            &mut self.evaluations,
            candidates,
            out,
            |w, c| {
                decode(c, &mut w.assignment);
                w.acc.fill(0.0);
                for h in 0..t {
                    for i in 0..nd {
                        w.step_positions[i] = paths[(i * t + w.assignment[i]) * t + h];
                    }
                    w.step_values(problem.utility(), h)?;
                    let g = weights[h];
                    for (a, &v) in w.acc.iter_mut().zip(&w.values) {
                        *a += g * v;
                    }
                }
                Ok(w.acc.iter().sum::<f64>() / w.acc.len() as f64)
            },
        )
    }
}

/// Evaluates `candidates` in parallel into `results` (same length), each with `f` on
/// some worker. Each result depends only on its candidate and the shared read-only data,
/// never on the worker or the split, so the results are bit-identical at any thread
/// count.
fn evaluate_batch<'s, C, T, F, const D: usize>(
    workers: &mut [Worker<'s, D>],
    evaluations: &mut usize,
    candidates: &[C],
    results: &mut [T],
    f: F,
) -> Result<()>
where
    C: Sync,
    T: Send,
    F: Fn(&mut Worker<'s, D>, &C) -> Result<T> + Sync,
{
    let n = candidates.len();
    if n == 0 {
        return Ok(());
    }
    debug_assert_eq!(n, results.len());
    *evaluations += n;
    if workers.len() == 1 || n == 1 {
        let w = &mut workers[0];
        for (c, r) in candidates.iter().zip(results.iter_mut()) {
            *r = f(w, c)?;
        }
        return Ok(());
    }
    let chunk = n.div_ceil(workers.len());
    workers
        .par_iter_mut()
        .zip(candidates.par_chunks(chunk))
        .zip(results.par_chunks_mut(chunk))
        .try_for_each(|((w, cs), rs)| {
            for (c, r) in cs.iter().zip(rs.iter_mut()) {
                *r = f(w, c)?;
            }
            Ok(())
        })
}

/// `total[s] = Σ_h γ^h step_values[h N + s]`, summed in step order from 0 (the order the
/// candidate evaluations use, so a candidate's value and the incumbent built from it
/// agree to the bit).
fn totals_into(step_values: &[f64], weights: &[f64], n: usize, total: &mut [f64]) {
    total.fill(0.0);
    for (h, &g) in weights.iter().enumerate() {
        for (a, &v) in total.iter_mut().zip(&step_values[h * n..(h + 1) * n]) {
            *a += g * v;
        }
    }
}

/// Mean and standard error of per-scenario differences (two passes).
fn gain_of(diff: &[f64]) -> Gain {
    let n = diff.len() as f64;
    let mean = diff.iter().sum::<f64>() / n;
    let ss: f64 = diff.iter().map(|d| (d - mean) * (d - mean)).sum();
    Gain {
        mean,
        std_error: (ss / (n - 1.0) / n).sqrt(),
    }
}
