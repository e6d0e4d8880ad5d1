//! The evaluation engine: the incumbent plan with its per-step, per-scenario values, and
//! per-thread workers that evaluate candidates in parallel without allocating.
//!
//! Two evaluation paths give the same values (to rounding):
//!
//! * *lanes*, when the utility decomposes over drones ([`utility::Separable`], all
//!   built-in utilities): the incumbent keeps every drone's lanes per step and scenario,
//!   and a candidate that moves drone `i` combines drone `i`'s new lanes with the other
//!   drones' combined lanes (kept for the drone being changed): `O(1)` per scenario and
//!   step instead of `O(Nd)`, and no kernel evaluation for the drones that did not move;
//! * *looks*, when the utility has per-drone looks ([`utility::DroneLooks`], the
//!   information utility): the incumbent keeps every drone's look per step and scenario
//!   (its fix's information, detection probability) and, for the drone being changed, a
//!   summary of the other drones' looks; a candidate that moves drone `i` computes drone
//!   `i`'s looks only and combines them with that summary. The seed's assignments are
//!   scored from a table of every drone's looks on every rendezvous path;
//! * *generic*, for any other utility: the utility's own `accumulate` over all drones,
//!   through `utility::Evaluator::step_values_into`.

use nalgebra::SVector;
use rayon::prelude::*;
use swarm_dyn::Command;
use utility::{DroneLooks, Estimate, Evaluator, Position, Scenarios, Separable, Utility};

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
    /// `tails[k N + s] = Σ_{h >= k} γ^h step_values[h N + s]`, `k = 0..T`: what a move
    /// of a step-`k` command can change; `k = 0` is the mission utility per scenario.
    tails: Vec<f64>,
    /// `N`.
    scenarios: usize,
    /// Lanes path only: drone `i`'s lanes at step `h`, block `(i T + h)` of `L N` values.
    lanes: Vec<f64>,
    /// Lanes path only: the other drones' combined lanes per step (`T` blocks of `L N`)
    /// for the drone `rest_of`.
    rest: Vec<f64>,
    rest_of: Option<usize>,
    /// Looks path only: drone `j`'s look at step `h` in scenario `s`,
    /// `looks[((h N + s) Nd + j) W ..][..W]`.
    looks: Vec<f64>,
    /// Looks path only: the rest summary of every drone but `rest_of` at step `h` in
    /// scenario `s`, `look_rest[(h N + s) R ..][..R]` (empty when `R` is `None`).
    look_rest: Vec<f64>,
}

impl<const S: usize, const D: usize> Incumbent<S, D> {
    /// `total[s] = Σ_h γ^h step_values[h N + s]`, the mission utility per scenario.
    pub(crate) fn total(&self) -> &[f64] {
        &self.tails[..self.scenarios]
    }

    pub(crate) fn mean(&self) -> f64 {
        let total = self.total();
        total.iter().sum::<f64>() / total.len() as f64
    }

    pub(crate) fn estimate(&self) -> Result<Estimate> {
        Ok(Estimate::from_values(self.total())?)
    }
}

/// The lane layout of a separable utility: `N` scenarios, `K` sum lanes; a block of one
/// drone (or a combination of drones) at one step is `L N` values, `L = 1 + K`: the best
/// lane, then the sum lanes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Layout {
    pub(crate) n: usize,
    pub(crate) sums: usize,
}

impl Layout {
    /// Values per block.
    #[inline(always)]
    pub(crate) fn block(&self) -> usize {
        (1 + self.sums) * self.n
    }

    /// Sets `block` to the lanes of no drone.
    #[inline(always)]
    fn clear<const D: usize>(&self, sep: &dyn Separable<D>, block: &mut [f64]) {
        let (best, sums) = block[..self.block()].split_at_mut(self.n);
        best.fill(sep.empty_best());
        sums.fill(0.0);
    }

    /// `acc` ← `acc` combined with `x`: maximum of the best lanes, sum of the sum lanes.
    #[inline(always)]
    fn combine(&self, acc: &mut [f64], x: &[f64]) {
        let n = self.n;
        let (ab, asums) = acc[..self.block()].split_at_mut(n);
        let (xb, xsums) = x[..self.block()].split_at(n);
        for (a, &x) in ab.iter_mut().zip(xb) {
            *a = if x > *a { x } else { *a };
        }
        for (a, &x) in asums.iter_mut().zip(xsums) {
            *a += x;
        }
    }

    /// `out` ← `a` combined with `b`.
    #[inline(always)]
    pub(crate) fn combined(&self, out: &mut [f64], a: &[f64], b: &[f64]) {
        let n = self.n;
        let m = self.block();
        let (ob, osums) = out[..m].split_at_mut(n);
        let (abest, asums) = a[..m].split_at(n);
        let (bbest, bsums) = b[..m].split_at(n);
        for ((o, &x), &y) in ob.iter_mut().zip(abest).zip(bbest) {
            *o = if y > x { y } else { x };
        }
        for ((o, &x), &y) in osums.iter_mut().zip(asums).zip(bsums) {
            *o = x + y;
        }
    }

    /// `dst` ← the combined lanes at step `h` of every drone but `except` (`None`: all),
    /// in drone order, from per-drone blocks laid out `lanes[(i T + h) L N ..]`.
    #[inline(always)]
    pub(crate) fn combine_drones<const D: usize>(
        &self,
        sep: &dyn Separable<D>,
        lanes: &[f64],
        (t, h): (usize, usize),
        except: Option<usize>,
        dst: &mut [f64],
    ) {
        let m = self.block();
        self.clear(sep, dst);
        let drones = lanes.len() / (t * m);
        for i in (0..drones).filter(|&i| Some(i) != except) {
            self.combine(dst, &lanes[(i * t + h) * m..][..m]);
        }
    }

    /// `acc[s] += weight U_s` for the combined lanes `block`.
    #[inline(always)]
    pub(crate) fn finish<const D: usize>(
        &self,
        sep: &dyn Separable<D>,
        block: &[f64],
        weight: f64,
        acc: &mut [f64],
    ) {
        let (best, sums) = block[..self.block()].split_at(self.n);
        sep.finish_into(best, sums, weight, acc);
    }

    /// `acc[s] += weight U_s` for the combination of the blocks `a` and `b`.
    #[inline(always)]
    pub(crate) fn finish_combined<const D: usize>(
        &self,
        sep: &dyn Separable<D>,
        a: &[f64],
        b: &[f64],
        weight: f64,
        acc: &mut [f64],
    ) {
        sep.finish_combined_into(
            &a[..self.block()],
            &b[..self.block()],
            weight,
            &mut acc[..self.n],
        );
    }

    /// The lanes of drone `i` at the nominal position `p` at step `h` into `block`
    /// (`q`: a scratch of `N` values).
    #[inline(always)]
    pub(crate) fn drone<const D: usize>(
        &self,
        sep: &dyn Separable<D>,
        relative: &Relative,
        (h, i): (usize, usize),
        p: &Position<D>,
        q: &mut [f64],
        block: &mut [f64],
    ) -> Result<()> {
        relative.squared_distances_into((h, i), p, &mut q[..self.n])?;
        let (best, sums) = block[..self.block()].split_at_mut(self.n);
        sep.lanes_into(&q[..self.n], best, sums);
        Ok(())
    }
}

/// The looks path's sizes: `W` values per look, `R` per rest summary of `Nd - 1` drones
/// (`None`: too many drones, a candidate re-combines all the looks instead).
#[derive(Debug, Clone, Copy)]
pub(crate) struct LooksLayout {
    pub(crate) w: usize,
    pub(crate) rest: Option<usize>,
}

/// The slices [`for_each_look`] and [`looks_block`] read for drone `j` at step `h`: the
/// target's components over the scenarios, the drone's execution noise (empty slices
/// without it) and whether there is noise; an error for a non-finite nominal `p`.
#[inline(always)]
#[allow(clippy::type_complexity)]
fn step_components<'a, const D: usize>(
    sc: &'a Scenarios<D>,
    (h, j): (usize, usize),
    p: &Position<D>,
) -> Result<([&'a [f64]; D], [&'a [f64]; D], bool)> {
    if !p.iter().all(|x| x.is_finite()) {
        return Err(Error::NonFinite {
            what: "drone position",
            index: j,
        });
    }
    let mut targets: [&[f64]; D] = [&[]; D];
    let mut noise: [&[f64]; D] = [&[]; D];
    let noisy = sc.noise_component(h, j, 0).is_some();
    for c in 0..D {
        targets[c] = sc
            .target_component(h, c)
            .ok_or(Error::Internal("a target component out of range"))?;
        if noisy {
            noise[c] = sc
                .noise_component(h, j, c)
                .ok_or(Error::Internal("a noise component out of range"))?;
        }
    }
    Ok((targets, noise, noisy))
}

/// The looks of drone `j` at the nominal position `p` at step `h`, one scenario after
/// another: `f(s, look)`, the drone at `p + ε^j_{s,h}` (exactly as
/// `utility::StepBatch::drone` places it) and the target at `x_{s,h}`. `buf` holds
/// `W` values.
#[inline(always)]
fn for_each_look<const D: usize>(
    lk: &dyn DroneLooks<D>,
    sc: &Scenarios<D>,
    (h, j): (usize, usize),
    p: &Position<D>,
    buf: &mut [f64],
    mut f: impl FnMut(usize, &[f64]),
) -> Result<()> {
    let (targets, noise, noisy) = step_components(sc, (h, j), p)?;
    for s in 0..sc.len() {
        let target = Position::<D>::from_fn(|c, _| targets[c][s]);
        let drone = if noisy {
            Position::<D>::from_fn(|c, _| p[c] + noise[c][s])
        } else {
            *p
        };
        lk.look(j, &drone, &target, buf);
        f(s, buf);
    }
    Ok(())
}

/// The looks of drone `j` at the nominal position `p` at step `h` of every scenario
/// into `out[s W..(s + 1) W]` (`N W` values), placed as [`for_each_look`] places them,
/// in one call ([`DroneLooks::looks_into`]).
#[inline(always)]
fn looks_block<const D: usize>(
    lk: &dyn DroneLooks<D>,
    sc: &Scenarios<D>,
    (h, j): (usize, usize),
    p: &Position<D>,
    out: &mut [f64],
) -> Result<()> {
    let (targets, noise, noisy) = step_components(sc, (h, j), p)?;
    let out = out
        .get_mut(..sc.len() * lk.look_len())
        .ok_or(Error::Internal("a look block too short"))?;
    lk.looks_into(j, p, &targets, noisy.then_some(&noise), out);
    Ok(())
}

/// The utility's looks; `looks` is `Some` only when they exist.
#[inline]
pub(crate) fn looks_of<U: Utility<D> + ?Sized, const D: usize>(
    utility: &U,
) -> Result<&dyn DroneLooks<D>> {
    utility.looks().ok_or(Error::Internal(
        "the looks path ran for a utility without looks",
    ))
}

/// Lanes path: every drone's targets less its execution noise, `x_{s,h} - ε^i_{s,h}`
/// (`[((i T + h) D + c) N + s]`), so that a drone at the nominal `p` is at the squared
/// distance `|x_{s,h} - ε^i_{s,h} - p|²` in scenario `s`: two loads per component
/// instead of three.
pub(crate) struct Relative {
    data: Vec<f64>,
    t: usize,
    n: usize,
}

impl Relative {
    /// Empty (the generic path does not use it).
    fn empty() -> Self {
        Self {
            data: Vec::new(),
            t: 0,
            n: 0,
        }
    }

    fn new<const D: usize>(scenarios: &PlanningScenarios<D>) -> Result<Self> {
        let (n, t, nd) = (scenarios.len(), scenarios.horizon(), scenarios.drones());
        let sc = scenarios.scenarios();
        let mut data = vec![0.0; nd * t * D * n];
        for (k, out) in data.chunks_exact_mut(n).enumerate() {
            let (i, h, c) = (k / (t * D), (k / D) % t, k % D);
            let x = sc
                .target_component(h, c)
                .ok_or(Error::Internal("a target component out of range"))?;
            match sc.noise_component(h, i, c) {
                Some(o) => {
                    for ((d, &x), &o) in out.iter_mut().zip(x).zip(o) {
                        *d = x - o;
                    }
                }
                None => out.copy_from_slice(x),
            }
        }
        Ok(Self { data, t, n })
    }

    /// `out[s] = |x_{s,h} - ε^i_{s,h} - p|²`, the subtraction in the order of
    /// `utility::Scenarios::squared_distances_into` up to the association of the noise.
    #[inline(always)]
    fn squared_distances_into<const D: usize>(
        &self,
        (h, i): (usize, usize),
        p: &Position<D>,
        out: &mut [f64],
    ) -> Result<()> {
        if !p.iter().all(|x| x.is_finite()) {
            return Err(Error::NonFinite {
                what: "drone position",
                index: i,
            });
        }
        let n = self.n;
        let base = (i * self.t + h) * D * n;
        let rel = self
            .data
            .get(base..base + D * n)
            .ok_or(Error::Internal("relative targets out of range"))?;
        for c in 0..D {
            let x = &rel[c * n..(c + 1) * n];
            let pc = p[c];
            for (q, &x) in out[..n].iter_mut().zip(x) {
                let e = x - pc;
                *q = if c == 0 { e * e } else { *q + e * e };
            }
        }
        Ok(())
    }
}

/// Per-thread buffers.
pub(crate) struct Worker<'s, const D: usize> {
    evaluator: Evaluator<'s, D>,
    step_positions: Vec<Position<D>>,
    values: Vec<f64>,
    pub(crate) acc: Vec<f64>,
    commands: Vec<Command<D>>,
    path: Vec<Position<D>>,
    assignment: Vec<usize>,
    /// Lanes path: squared distances, a drone's block, a combined block.
    pub(crate) q: Vec<f64>,
    pub(crate) block: Vec<f64>,
    pub(crate) combined: Vec<f64>,
    /// Lanes path: one drone's blocks over the horizon (`T L N`), and the seed's prefix
    /// combinations (`Nd T L N`, grown on first use).
    pub(crate) row: Vec<f64>,
    pub(crate) prefix: Vec<f64>,
    /// Looks path: one look, one drone's looks of every scenario (`N W`), and one
    /// scenario's looks of every drone.
    look: Vec<f64>,
    look_block: Vec<f64>,
    all_looks: Vec<f64>,
    /// Looks path, the seed: the rest summary (`T N R`) of the first `Nd - 1` drones on
    /// the paths `seed_rest_of` (their choices), reused while only the last drone's
    /// choice changes (the enumeration's fastest digit).
    seed_rest: Vec<f64>,
    seed_rest_of: Option<Vec<usize>>,
}

impl<'s, const D: usize> Worker<'s, D> {
    fn new(
        scenarios: &'s PlanningScenarios<D>,
        layout: Option<Layout>,
        looks: Option<LooksLayout>,
    ) -> Self {
        let (n, t, nd) = (scenarios.len(), scenarios.horizon(), scenarios.drones());
        let m = layout.map_or(0, |l| l.block());
        Self {
            evaluator: Evaluator::new(scenarios.scenarios()),
            step_positions: vec![Position::<D>::zeros(); nd],
            values: vec![0.0; n],
            acc: vec![0.0; n],
            commands: vec![Command::zero(); t],
            path: vec![Position::<D>::zeros(); t],
            assignment: vec![0; nd],
            q: vec![0.0; if layout.is_some() { n } else { 0 }],
            block: vec![0.0; m],
            combined: vec![0.0; m],
            row: vec![0.0; m * t],
            prefix: Vec::new(),
            look: vec![0.0; looks.map_or(0, |l| l.w)],
            look_block: vec![0.0; looks.map_or(0, |l| l.w * n)],
            all_looks: vec![0.0; looks.map_or(0, |l| l.w * nd)],
            seed_rest: Vec::new(),
            seed_rest_of: None,
        }
    }

    /// Generic path: `values = U` of step `h` with the drones at `step_positions`.
    #[inline]
    fn step_values<U: Utility<D> + ?Sized>(&mut self, utility: &U, h: usize) -> Result<()> {
        self.evaluator
            .step_values_into(utility, h, &self.step_positions, &mut self.values)?;
        Ok(())
    }
}

/// The evaluation engine of one plan: the problem, its scenarios, the discount weights
/// and one worker per thread of the ambient rayon pool.
pub(crate) struct Engine<'p, 's, U: ?Sized, const S: usize, const D: usize> {
    pub(crate) problem: &'p Problem<'p, U, S, D>,
    pub(crate) scenarios: &'s PlanningScenarios<D>,
    pub(crate) weights: Vec<f64>,
    pub(crate) workers: Vec<Worker<'s, D>>,
    pub(crate) evaluations: usize,
    /// `Some` when the utility decomposes over drones.
    pub(crate) layout: Option<Layout>,
    /// Lanes path: the targets relative to each drone's noise.
    pub(crate) relative: Relative,
    /// `Some` when the utility has per-drone looks and no lanes (one target).
    pub(crate) looks: Option<LooksLayout>,
}

/// The utility's decomposition; `layout` is `Some` only when it exists.
#[inline]
pub(crate) fn separable<U: Utility<D> + ?Sized, const D: usize>(
    utility: &U,
) -> Result<&dyn Separable<D>> {
    utility.separable().ok_or(Error::Internal(
        "the lanes path ran for a utility without a decomposition",
    ))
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
        if problem.targets().len() > 1
            && (problem.wind().is_some()
                || problem.no_fly().is_some()
                || problem.separation().is_some())
        {
            return Err(Error::Unsupported(
                "several targets together with a wind, no-fly zones or a separation",
            ));
        }
        if scenarios.scenarios().targets() != problem.targets().len() {
            return Err(Error::DimensionMismatch {
                what: "scenario targets (the problem's forecasts)",
                expected: problem.targets().len(),
                found: scenarios.scenarios().targets(),
            });
        }
        if problem.wind().is_some() && problem.no_fly().is_some() {
            return Err(Error::Unsupported(
                "no-fly zones together with a wind (planned in the air frame)",
            ));
        }
        let layout = problem.utility().separable().and_then(|sep| {
            let sums = sep.sum_lanes();
            (sums <= utility::MAX_SUM_LANES).then_some(Layout {
                n: scenarios.len(),
                sums,
            })
        });
        let nd = problem.drones();
        let looks = match (layout, problem.utility().looks()) {
            (None, Some(lk)) if problem.targets().len() == 1 => Some(LooksLayout {
                w: lk.look_len(),
                rest: lk.rest_len(nd.saturating_sub(1)),
            }),
            _ => None,
        };
        let threads = rayon::current_num_threads().max(1);
        Ok(Self {
            problem,
            scenarios,
            weights: (0..problem.horizon())
                .map(|h| problem.discount().weight(h))
                .collect(),
            workers: (0..threads)
                .map(|_| Worker::new(scenarios, layout, looks))
                .collect(),
            evaluations: 0,
            layout,
            relative: if layout.is_some() {
                Relative::new(scenarios)?
            } else {
                Relative::empty()
            },
            looks,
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
        let m = self.layout.map_or(0, |l| l.block());
        let mut inc = Incumbent {
            commands,
            states: vec![SVector::<f64, S>::zeros(); nd * (t + 1)],
            positions: vec![Position::<D>::zeros(); t * nd],
            step_values: vec![0.0; t * n],
            tails: vec![0.0; t * n],
            scenarios: n,
            lanes: vec![0.0; nd * t * m],
            rest: vec![0.0; t * m],
            rest_of: None,
            looks: vec![0.0; self.looks.map_or(0, |l| t * n * nd * l.w)],
            look_rest: vec![0.0; self.looks.and_then(|l| l.rest).map_or(0, |r| t * n * r)],
        };
        for i in 0..nd {
            self.roll_drone(&mut inc, i, 0)?;
        }
        self.refresh_values(&mut inc, None, 0)?;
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

    /// Recomputes the step values from step `from` on and the totals; on the lanes path
    /// first the lanes of drone `moved` (every drone for `None`) from `from` on.
    fn refresh_values(
        &mut self,
        inc: &mut Incumbent<S, D>,
        moved: Option<usize>,
        from: usize,
    ) -> Result<()> {
        let (t, nd, n) = (self.horizon(), self.drones(), self.scenarios.len());
        let utility = self.problem.utility();
        let w = &mut self.workers[0];
        if let Some(ll) = self.looks {
            let lk = looks_of(utility)?;
            let sc = self.scenarios.scenarios();
            let drones = match moved {
                Some(i) => i..i + 1,
                None => 0..nd,
            };
            let (wl, looks) = (ll.w, &mut inc.looks);
            for i in drones {
                for h in from..t {
                    let p = inc.positions[h * nd + i];
                    for_each_look(lk, sc, (h, i), &p, &mut w.look, |s, look| {
                        looks[((h * n + s) * nd + i) * wl..][..wl].copy_from_slice(look);
                    })?;
                }
            }
            for h in from..t {
                for s in 0..n {
                    let all = &inc.looks[(h * n + s) * nd * wl..][..nd * wl];
                    inc.step_values[h * n + s] = lk.value(h, all);
                }
            }
            check_finite(&inc.step_values[from * n..])?;
            if moved.is_none() || inc.rest_of != moved {
                inc.rest_of = None;
            }
            tails_into(&inc.step_values, &self.weights, n, &mut inc.tails);
            return Ok(());
        }
        match self.layout {
            None => {
                for h in from..t {
                    w.step_positions
                        .copy_from_slice(&inc.positions[h * nd..(h + 1) * nd]);
                    w.step_values(utility, h)?;
                    inc.step_values[h * n..(h + 1) * n].copy_from_slice(&w.values);
                }
            }
            Some(l) => {
                let sep = separable(utility)?;
                let sc = &self.relative;
                let m = l.block();
                let drones = match moved {
                    Some(i) => i..i + 1,
                    None => 0..nd,
                };
                for i in drones {
                    for h in from..t {
                        let b = (i * t + h) * m;
                        let p = inc.positions[h * nd + i];
                        l.drone(sep, sc, (h, i), &p, &mut w.q, &mut inc.lanes[b..b + m])?;
                    }
                }
                for h in from..t {
                    l.combine_drones(sep, &inc.lanes, (t, h), None, &mut w.combined);
                    let out = &mut inc.step_values[h * n..(h + 1) * n];
                    out.fill(0.0);
                    l.finish(sep, &w.combined, 1.0, out);
                }
                check_finite(&inc.step_values[from * n..])?;
                // The rest of a drone other than the moved one has changed.
                if moved.is_none() || inc.rest_of != moved {
                    inc.rest_of = None;
                }
            }
        }
        tails_into(&inc.step_values, &self.weights, n, &mut inc.tails);
        Ok(())
    }

    /// Lanes path: makes `inc.rest` the combined lanes of every drone but `i`.
    fn ensure_rest(&mut self, inc: &mut Incumbent<S, D>, i: usize) -> Result<()> {
        if let Some(LooksLayout {
            w: wl,
            rest: Some(r),
        }) = self.looks
        {
            if inc.rest_of == Some(i) {
                return Ok(());
            }
            let lk = looks_of(self.problem.utility())?;
            let (nd, n) = (self.drones(), self.scenarios.len());
            let others = &mut self.workers[0].all_looks;
            for (hs, out) in inc.look_rest.chunks_exact_mut(r).enumerate() {
                let all = &inc.looks[hs * nd * wl..][..nd * wl];
                // The other drones' looks in drone order.
                others[..i * wl].copy_from_slice(&all[..i * wl]);
                others[i * wl..(nd - 1) * wl].copy_from_slice(&all[(i + 1) * wl..]);
                lk.rest(hs / n, &others[..(nd - 1) * wl], out);
            }
            inc.rest_of = Some(i);
            return Ok(());
        }
        let Some(l) = self.layout else {
            return Ok(());
        };
        if inc.rest_of == Some(i) {
            return Ok(());
        }
        let sep = separable(self.problem.utility())?;
        let (t, m) = (self.horizon(), l.block());
        for (h, rest) in inc.rest.chunks_exact_mut(m).enumerate() {
            l.combine_drones(sep, &inc.lanes, (t, h), Some(i), rest);
        }
        inc.rest_of = Some(i);
        Ok(())
    }

    /// Applies an accepted move to the incumbent.
    pub(crate) fn apply(&mut self, inc: &mut Incumbent<S, D>, mv: &Move<D>) -> Result<()> {
        let t = self.horizon();
        inc.commands[mv.drone * t + mv.step] = mv.command;
        self.roll_drone(inc, mv.drone, mv.step)?;
        self.refresh_values(inc, Some(mv.drone), mv.step)
    }

    /// The paired gains of single-command moves over the incumbent, in parallel. On the
    /// lanes path every move of one call must change the same drone.
    pub(crate) fn move_gains(
        &mut self,
        inc: &mut Incumbent<S, D>,
        moves: &[Move<D>],
        gains: &mut [Gain],
    ) -> Result<()> {
        let Some(first) = moves.first() else {
            return Ok(());
        };
        if self.layout.is_some() || self.looks.is_some_and(|l| l.rest.is_some()) {
            if moves.iter().any(|m| m.drone != first.drone) {
                return Err(Error::Internal("a batch of moves spans several drones"));
            }
            self.ensure_rest(inc, first.drone)?;
        }
        let inc: &Incumbent<S, D> = inc;
        let problem = self.problem;
        let weights = &self.weights;
        let layout = self.layout;
        let looks = self.looks;
        let sc = &self.relative;
        let scenarios = self.scenarios.scenarios();
        let (t, nd, n) = (self.horizon(), self.drones(), self.scenarios.len());
        evaluate_batch(
            &mut self.workers,
            &mut self.evaluations,
            moves,
            gains,
            #[inline(always)]
            |w, mv| {
                let (i, k) = (mv.drone, mv.step);
                let model = problem.model(i);
                w.commands[k..t].copy_from_slice(&inc.commands[i * t + k..(i + 1) * t]);
                w.commands[k] = mv.command;
                let start = &inc.states[i * (t + 1) + k];
                model.position_path_into(start, &w.commands[k..t], &mut w.path[k..t])?;
                match (layout, looks) {
                    (None, Some(ll)) => {
                        // Δ_s = Σ_{h >= k} γ^h (U_{s,h}(candidate) - U_{s,h}(incumbent)),
                        // drone i's looks new, the others' from the incumbent.
                        let lk = looks_of(problem.utility())?;
                        let wl = ll.w;
                        w.acc.fill(0.0);
                        for (h, &g) in weights.iter().enumerate().skip(k) {
                            let old = &inc.step_values[h * n..(h + 1) * n];
                            let acc = &mut w.acc;
                            let all = &mut w.all_looks;
                            let p = w.path[h];
                            match ll.rest {
                                Some(r) => {
                                    // One call per step for the block of scenarios.
                                    let rest = &inc.look_rest[h * n * r..(h + 1) * n * r];
                                    looks_block(lk, scenarios, (h, i), &p, &mut w.look_block)?;
                                    lk.values_with(h, rest, r, &w.look_block, &mut w.values);
                                    for ((a, &v), &o) in acc.iter_mut().zip(&w.values).zip(old) {
                                        *a += g * (v - o);
                                    }
                                }
                                None => {
                                    let mine = &inc.looks[h * n * nd * wl..(h + 1) * n * nd * wl];
                                    for_each_look(
                                        lk,
                                        scenarios,
                                        (h, i),
                                        &p,
                                        &mut w.look,
                                        |s, l| {
                                            all.copy_from_slice(
                                                &mine[s * nd * wl..(s + 1) * nd * wl],
                                            );
                                            all[i * wl..(i + 1) * wl].copy_from_slice(l);
                                            let v = lk.value(h, all);
                                            acc[s] += g * (v - old[s]);
                                        },
                                    )?;
                                }
                            }
                        }
                    }
                    (None, None) => {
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
                    }
                    (Some(l), _) => {
                        // Δ_s = Σ_{h >= k} γ^h U_{s,h}(candidate) - tails[k N + s].
                        let sep = separable(problem.utility())?;
                        let m = l.block();
                        for (a, &o) in w.acc.iter_mut().zip(&inc.tails[k * n..(k + 1) * n]) {
                            *a = -o;
                        }
                        for (h, &g) in weights.iter().enumerate().skip(k) {
                            l.drone(sep, sc, (h, i), &w.path[h], &mut w.q, &mut w.block)?;
                            let rest = &inc.rest[h * m..(h + 1) * m];
                            l.finish_combined(sep, rest, &w.block, g, &mut w.acc);
                        }
                    }
                }
                let gain = gain_of(&w.acc);
                if !(gain.mean.is_finite() && gain.std_error.is_finite()) {
                    // A non-finite value propagates into the mean or the spread.
                    check_finite(&w.acc)?;
                }
                Ok(gain)
            },
        )
    }

    /// Generic path: the mean expected utility of seed assignments (`assignment[i]` in
    /// `0..C` is drone `i`'s choice: the 0-based rendezvous step for one target, `C =
    /// T`; target `k` at step `j` as `k T + j` for several, `C = K T`), given by
    /// `decode(candidate, out)`, with the drones on the precomputed paths
    /// `paths[(i C + c) T + h]`.
    pub(crate) fn assignment_values<C, Dec>(
        &mut self,
        paths: &[Position<D>],
        choices: usize,
        candidates: &[C],
        decode: Dec,
        out: &mut [f64],
    ) -> Result<()>
    where
        C: Sync,
        Dec: Fn(&C, &mut [usize]) + Sync,
    {
        if let Some(ll) = self.looks {
            return self.assignment_values_by_looks(ll, paths, choices, candidates, decode, out);
        }
        let problem = self.problem;
        let weights = &self.weights;
        let (t, nd) = (self.horizon(), self.drones());
        evaluate_batch(
            &mut self.workers,
            &mut self.evaluations,
            candidates,
            out,
            #[inline(always)]
            |w, c| {
                decode(c, &mut w.assignment);
                w.acc.fill(0.0);
                for h in 0..t {
                    for i in 0..nd {
                        w.step_positions[i] = paths[(i * choices + w.assignment[i]) * t + h];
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

impl<'p, 's, U, const S: usize, const D: usize> Engine<'p, 's, U, S, D>
where
    U: Utility<D> + Sync + ?Sized,
{
    /// Looks path of [`Engine::assignment_values`]: every drone's looks on every path
    /// once (`table[(((i C + c) T + h) N + s) W ..]`), then each assignment's step
    /// values from the table, `U_h` of the looks exactly as on the incumbent.
    fn assignment_values_by_looks<C, Dec>(
        &mut self,
        ll: LooksLayout,
        paths: &[Position<D>],
        choices: usize,
        candidates: &[C],
        decode: Dec,
        out: &mut [f64],
    ) -> Result<()>
    where
        C: Sync,
        Dec: Fn(&C, &mut [usize]) + Sync,
    {
        let lk = looks_of(self.problem.utility())?;
        let weights = &self.weights;
        let (t, nd, n, wl) = (self.horizon(), self.drones(), self.scenarios.len(), ll.w);
        let sc = self.scenarios.scenarios();
        let size = nd
            .checked_mul(choices)
            .and_then(|x| x.checked_mul(t * n * wl))
            .ok_or(Error::Internal("the seed's look table overflows"))?;
        let mut table = crate::error::try_vec("the seed's look table (Nd C T N W)", size)?;
        table.resize(size, 0.0);
        for i in 0..nd {
            for c in 0..choices {
                for h in 0..t {
                    let path = (i * choices + c) * t;
                    let block = &mut table[(path + h) * n * wl..(path + h + 1) * n * wl];
                    looks_block(lk, sc, (h, i), &paths[path + h], block)?;
                }
            }
        }
        let table = &table;
        let problem = self.problem;
        // The summaries of an earlier call were of other paths.
        for w in &mut self.workers {
            w.seed_rest_of = None;
        }
        let look_at = move |j: usize, choice: usize, h: usize, s: usize| {
            (((j * choices + choice) * t + h) * n + s) * wl
        };
        evaluate_batch(
            &mut self.workers,
            &mut self.evaluations,
            candidates,
            out,
            #[inline(always)]
            |w, c| {
                let lk = looks_of(problem.utility())?;
                decode(c, &mut w.assignment);
                w.acc.fill(0.0);
                if let (Some(r), true) = (ll.rest, nd >= 2) {
                    // U_h = value_with(rest of drones 0..Nd-1, look of drone Nd-1).
                    let last = nd - 1;
                    if w.seed_rest_of.as_deref() != Some(&w.assignment[..last]) {
                        w.seed_rest.resize(t * n * r, 0.0);
                        for h in 0..t {
                            for s in 0..n {
                                for (j, &choice) in w.assignment[..last].iter().enumerate() {
                                    let at = look_at(j, choice, h, s);
                                    w.all_looks[j * wl..(j + 1) * wl]
                                        .copy_from_slice(&table[at..at + wl]);
                                }
                                let out = &mut w.seed_rest[(h * n + s) * r..(h * n + s + 1) * r];
                                lk.rest(h, &w.all_looks[..last * wl], out);
                            }
                        }
                        w.seed_rest_of = Some(w.assignment[..last].to_vec());
                    }
                    let choice = w.assignment[last];
                    for (h, &g) in weights.iter().enumerate() {
                        // One call per step for the block of scenarios.
                        let rest = &w.seed_rest[h * n * r..(h + 1) * n * r];
                        let at = look_at(last, choice, h, 0);
                        lk.values_with(h, rest, r, &table[at..at + n * wl], &mut w.values);
                        for (a, &v) in w.acc.iter_mut().zip(&w.values) {
                            *a += g * v;
                        }
                    }
                    check_finite(&w.acc)?;
                    return Ok(w.acc.iter().sum::<f64>() / w.acc.len() as f64);
                }
                for (h, &g) in weights.iter().enumerate() {
                    for (s, a) in w.acc.iter_mut().enumerate() {
                        for (j, &choice) in w.assignment.iter().enumerate() {
                            let at = (((j * choices + choice) * t + h) * n + s) * wl;
                            w.all_looks[j * wl..(j + 1) * wl].copy_from_slice(&table[at..at + wl]);
                        }
                        *a += g * lk.value(h, &w.all_looks);
                    }
                }
                check_finite(&w.acc)?;
                Ok(w.acc.iter().sum::<f64>() / w.acc.len() as f64)
            },
        )
    }
}

/// A typed error for a non-finite utility value (a user's utility returning NaN).
fn check_finite(values: &[f64]) -> Result<()> {
    if values.iter().sum::<f64>().is_finite() {
        return Ok(());
    }
    let index = values.iter().position(|v| !v.is_finite()).unwrap_or(0);
    Err(Error::Utility(utility::Error::NonFinite {
        what: "utility value",
        index,
    }))
}

/// Evaluates `candidates` in parallel into `results` (same length), each with `f` on
/// some worker. Each result depends only on its candidate and the shared read-only data,
/// never on the worker or the split, so the results are bit-identical at any thread
/// count.
pub(crate) fn evaluate_batch<'s, C, T, F, const D: usize>(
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
            *r = utility::simd::vectorized(
                #[inline(always)]
                || f(w, c),
            )?;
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
                *r = utility::simd::vectorized(
                    #[inline(always)]
                    || f(w, c),
                )?;
            }
            Ok(())
        })
}

/// `tails[k N + s] = Σ_{h >= k} γ^h step_values[h N + s]`, summed from the last step.
fn tails_into(step_values: &[f64], weights: &[f64], n: usize, tails: &mut [f64]) {
    let t = weights.len();
    for k in (0..t).rev() {
        let g = weights[k];
        let (here, later) = tails.split_at_mut((k + 1) * n);
        let here = &mut here[k * n..];
        let v = &step_values[k * n..(k + 1) * n];
        if k + 1 == t {
            for (a, &v) in here.iter_mut().zip(v) {
                *a = g * v;
            }
        } else {
            for ((a, &v), &b) in here.iter_mut().zip(v).zip(&later[..n]) {
                *a = g * v + b;
            }
        }
    }
}

/// Mean and standard error of per-scenario differences, in one pass over the values
/// shifted by the first (the shifted-data variance: exact in exact arithmetic, and
/// without the cancellation of the raw sum of squares when the values sit near a common
/// level), with four partial sums so that the loop vectorises.
#[inline(always)]
fn gain_of(diff: &[f64]) -> Gain {
    let n = diff.len() as f64;
    let c = diff.first().copied().unwrap_or(0.0);
    let (mut s, mut ss) = ([0.0; 4], [0.0; 4]);
    let mut chunks = diff.chunks_exact(4);
    for x in &mut chunks {
        for k in 0..4 {
            let d = x[k] - c;
            s[k] += d;
            ss[k] += d * d;
        }
    }
    let (mut s1, mut s2) = (
        (s[0] + s[1]) + (s[2] + s[3]),
        (ss[0] + ss[1]) + (ss[2] + ss[3]),
    );
    for &x in chunks.remainder() {
        let d = x - c;
        s1 += d;
        s2 += d * d;
    }
    let shifted_mean = s1 / n;
    let var = ((s2 - s1 * shifted_mean) / (n - 1.0)).max(0.0);
    Gain {
        mean: c + shifted_mean,
        std_error: (var / n).sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::gain_of;

    /// The textbook two-pass mean and standard error.
    fn two_pass(x: &[f64]) -> (f64, f64) {
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        let ss: f64 = x.iter().map(|d| (d - mean) * (d - mean)).sum();
        (mean, (ss / (n - 1.0) / n).sqrt())
    }

    #[test]
    fn one_pass_gain_matches_the_two_pass_formula_also_far_from_zero() {
        // A deterministic spread (a scrambled sequence), at levels 0 and 1e6, lengths
        // that do and do not fill the four partial sums.
        for &level in &[0.0, -0.3, 1e6] {
            for len in [2usize, 3, 7, 1000, 1001] {
                let x: Vec<f64> = (0..len)
                    .map(|k| level + ((k * 7919) % 101) as f64 / 101.0 - 0.5)
                    .collect();
                let g = gain_of(&x);
                let (m, se) = two_pass(&x);
                // Both sum at most 1001 values rounded to 1e-16 relative each (the mean:
                // ~1e-13 relative), and the deviations of spread 0.3 from a level up to
                // 1e6 keep ~1e-10 relative: 1e-12 and 1e-9 leave a factor 10 of margin.
                assert!(
                    (g.mean - m).abs() <= 1e-12 * (1.0 + m.abs()),
                    "{len} {level}"
                );
                assert!(
                    (g.std_error - se).abs() <= 1e-9 * se,
                    "{len} {level}: {} vs {se}",
                    g.std_error
                );
            }
        }
        // All equal: zero spread, exactly.
        assert_eq!(gain_of(&[0.25; 9]).std_error, 0.0);
    }
}

/// The looks path (the information utility's incremental evaluation) against the full
/// re-evaluation of the generic path, the oracle: the same utility behind a wrapper that
/// hides its looks, so the engine re-scores every drone for every candidate.
#[cfg(test)]
mod looks_tests {
    use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use swarm_dyn::{DroneParams, PlanarDrone};
    use track_core::{ContinuousModel, Forecast, Gaussian, KalmanFilter, PaperModel};
    use utility::{FixModel, InformationUtility, Scratch, StepBatch, radar_only_position_covs};

    use super::*;
    use crate::EvaluationSettings;

    /// The range-scaled sensor: std `σ0 (1 + (d / scale)²)` plus 1 m² of drone
    /// position variance, `p_detect` inside `max_range`, nothing beyond.
    #[derive(Debug, Clone, Copy)]
    struct RangeSensor {
        p: f64,
        max_range: f64,
    }

    impl FixModel<2> for RangeSensor {
        fn look(&self, drone: &Vector2<f64>, target: &Vector2<f64>) -> (f64, Matrix2<f64>) {
            let d = (target - drone).norm();
            let s = 2.0 * (1.0 + (d / 80.0) * (d / 80.0));
            let p = if d <= self.max_range { self.p } else { 0.0 };
            // An anisotropic fix (the cross term exercises b of [a b; b c]).
            (
                p,
                Matrix2::new(s * s + 1.0, 0.3 * s, 0.3 * s, 1.5 * s * s + 1.0),
            )
        }
    }

    /// A utility without looks: the generic path's full re-evaluation.
    struct Plain<U>(U);

    impl<U: Utility<2>> Utility<2> for Plain<U> {
        fn instantaneous(&self, target: &Position<2>, drones: &[Position<2>]) -> f64 {
            self.0.instantaneous(target, drones)
        }
        fn accumulate(
            &self,
            batch: &StepBatch<'_, 2>,
            weight: f64,
            acc: &mut [f64],
            scratch: &mut Scratch<2>,
        ) {
            self.0.accumulate(batch, weight, acc, scratch);
        }
    }

    struct Fixture {
        models: [PlanarDrone; 1],
        starts: Vec<Gaussian<f64, 4>>,
        forecast: Forecast<f64, 4>,
        utility: InformationUtility<RangeSensor, 2>,
    }

    const T: usize = 5;

    /// `nd` drones scattered 60-260 m around a target moving east, sensors with the
    /// detection probabilities `ps` (cycled) and a 150 m range: some drones out of range
    /// at some steps, detections missed with probability `1 - p`.
    fn fixture(nd: usize, ps: &[f64]) -> Fixture {
        let model =
            PaperModel::position_radar(&ContinuousModel::viscous(0.05, 0.5).unwrap(), 1.0, 15.0)
                .unwrap();
        let now = Gaussian::new(
            Vector4::new(0.0, 0.0, 4.0, 0.0),
            Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
        )
        .unwrap();
        let kf = KalmanFilter::new(&model);
        let forecast = kf.forecast(&now, T).unwrap();
        let covs = radar_only_position_covs(&kf, &now, T, true).unwrap();
        let sensors = (0..nd)
            .map(|j| RangeSensor {
                p: ps[j % ps.len()],
                max_range: 150.0,
            })
            .collect();
        let utility = InformationUtility::new(&covs, sensors).unwrap();
        let drone = PlanarDrone::new(DroneParams {
            viscosity: 0.5,
            vmax: 25.0,
            ..DroneParams::default()
        })
        .unwrap();
        let starts = (0..nd)
            .map(|j| {
                let a = j as f64 * 2.1;
                let r = 60.0 + 200.0 * ((j * 37) % 11) as f64 / 10.0;
                Gaussian::new(
                    Vector4::new(r * a.cos(), r * a.sin(), 0.0, 0.0),
                    Matrix4::identity(),
                )
                .unwrap()
            })
            .collect();
        Fixture {
            models: [drone],
            starts,
            forecast,
            utility,
        }
    }

    fn problem<'a, U: Utility<2> + ?Sized>(f: &'a Fixture, u: &'a U) -> Problem<'a, U, 4, 2> {
        Problem::new(&f.models, &f.starts, &f.forecast, T, u)
            .unwrap()
            .with_evaluation(EvaluationSettings {
                scenarios: 40,
                drone_noise: true,
            })
            .unwrap()
    }

    /// A command of drone model `m` from a point of the unit square (scaled to the
    /// speed limit's box, then clamped onto it).
    fn command(m: &PlanarDrone, (x, y): (f64, f64)) -> Command<2> {
        m.clamped_command(Vector2::new(x, y) * 30.0).unwrap()
    }

    /// Whether two paired gains agree to rounding: the incremental value is the full
    /// one summed in another order (the detection subsets split by the moved drone), so
    /// each `Δ_s` carries a few ulps of the `O(10)` nats summed: 1e-9 leaves a factor
    /// 1e4 over them, and a stale look (a drone tens of metres off) moves `Δ` by
    /// `O(0.01-1)`.
    fn agree(a: &Gain, b: &Gain) -> bool {
        (a.mean - b.mean).abs() <= 1e-9 * (1.0 + b.mean.abs())
            && (a.std_error - b.std_error).abs() <= 1e-9 * (1.0 + b.std_error.abs())
    }

    /// Runs the moves `script` (`(drone, step, command point)`, each batch four
    /// directions of one drone, the first applied) on the looks engine and on the
    /// generic one; `stale` applies on the looks engine without refreshing its looks
    /// (the negative control). Returns whether every gain and total agreed.
    fn run_script(
        nd: usize,
        ps: &[f64],
        start: &[(f64, f64)],
        script: &[(usize, usize, (f64, f64))],
        stale: bool,
    ) -> bool {
        let f = fixture(nd, ps);
        let plain = Plain(f.utility.clone());
        let (pa, pb) = (problem(&f, &f.utility), problem(&f, &plain));
        let scenarios = PlanningScenarios::draw(&pa, &mut ChaCha8Rng::seed_from_u64(7)).unwrap();
        let mut ea = Engine::new(&pa, &scenarios).unwrap();
        let mut eb = Engine::new(&pb, &scenarios).unwrap();
        assert!(ea.looks.is_some() && ea.layout.is_none());
        assert!(eb.looks.is_none() && eb.layout.is_none());
        let m = &f.models[0];
        let commands: Vec<Command<2>> = (0..nd * T)
            .map(|k| command(m, start[k % start.len()]))
            .collect();
        let mut ia = ea.incumbent(commands.clone()).unwrap();
        let mut ib = eb.incumbent(commands).unwrap();
        // The incumbent's values from the looks are gain_at's arithmetic: bit for bit.
        assert_eq!(ia.total(), ib.total());
        let mut ok = true;
        for &(i, k, point) in script {
            let (i, k) = (i % nd, k % T);
            let moves: Vec<Move<2>> = [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)]
                .iter()
                .map(|&(sx, sy)| Move {
                    drone: i,
                    step: k,
                    command: command(m, (point.0 * sx, point.1 * sy)),
                })
                .collect();
            let mut ga = vec![Gain::default(); moves.len()];
            let mut gb = ga.clone();
            ea.move_gains(&mut ia, &moves, &mut ga).unwrap();
            eb.move_gains(&mut ib, &moves, &mut gb).unwrap();
            ok &= ga.iter().zip(&gb).all(|(a, b)| agree(a, b));
            if stale {
                ia.commands[i * T + k] = moves[0].command;
                ea.roll_drone(&mut ia, i, k).unwrap();
            } else {
                ea.apply(&mut ia, &moves[0]).unwrap();
            }
            eb.apply(&mut ib, &moves[0]).unwrap();
            ok &= ia
                .total()
                .iter()
                .zip(ib.total())
                .all(|(a, b)| (a - b).abs() <= 1e-9 * (1.0 + b.abs()));
        }
        ok
    }

    fn unit() -> impl Strategy<Value = (f64, f64)> {
        (-1.0..1.0f64, -1.0..1.0f64)
    }

    proptest! {

        #![proptest_config(ProptestConfig {
        cases: 24,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x409fae51),
        ..ProptestConfig::default()
    })]

        /// Three drones (the rest summary: the other two drones' four detection
        /// subsets), detection probabilities below 1 and unequal, a 150 m range.
        #[test]
        fn incremental_information_gains_match_the_full_reevaluation(
            start in proptest::collection::vec(unit(), 1..6),
            script in proptest::collection::vec((0..3usize, 0..T, unit()), 1..8),
            p in 0.3..1.0f64,
        ) {
            prop_assert!(run_script(3, &[p, 0.9, 1.0], &start, &script, false));
        }

        /// Six drones: beyond MAX_REST_DRONES others, the candidate re-combines every
        /// drone's cached looks with the moved drone's new one.
        #[test]
        fn incremental_information_gains_match_with_six_drones(
            start in proptest::collection::vec(unit(), 1..6),
            script in proptest::collection::vec((0..6usize, 0..T, unit()), 1..6),
        ) {
            prop_assert!(run_script(6, &[0.7, 0.95], &start, &script, false));
        }
    }

    /// The negative control: applying accepted moves without refreshing the moved
    /// drone's looks (a stale cache) is caught by the same comparison, for the rest
    /// summary and for the six-drone re-combination.
    #[test]
    fn incremental_information_gains_reject_a_stale_cache() {
        let start = [(0.3, -0.2), (0.9, 0.1)];
        let script = [(0, 0, (1.0, 0.2)), (1, 1, (0.5, -0.8)), (2, 0, (-0.4, 0.6))];
        assert!(run_script(3, &[0.8], &start, &script, false));
        assert!(!run_script(3, &[0.8], &start, &script, true));
        assert!(run_script(6, &[0.8], &start, &script, false));
        assert!(!run_script(6, &[0.8], &start, &script, true));
    }
}
