//! Issue 15, "for the tiers utility with a cap of at least 2, more drones meet early":
//! is the cap-2 exception the utility's or the default planner's?
//!
//! The geometry of `tests/paper_result.rs` (a target at 30 m/s east, three slow drones at
//! rest 15 m from `P_2` at bearings `β + 120° i`, every one able to be on `P_2` at step
//! 2). With three drones and `inner_cap = 2` the default planner's eq. 11 plan has as
//! many drones with the target (within [`MEET`] of `P_h`) as its eq. 10 plan in the four
//! cells β = 0° and 80°, seeds 1 and 2 (2 against 2; docs/model/planner.md). The question:
//! are the *best* plans like that, or does [`SeedAndClimb`] miss better, more eager cap-2
//! plans?
//!
//! The oracle is an exhaustive search over a command grid built here, independently of
//! the planner's seed and climb: every drone flies one of a set of candidate sequences
//! (coast; or the least-effort rendezvous with `P_j + δ` at step `j`, from
//! `swarm_dyn::DroneModel::rendezvous`, then the follow controller on `P_{j+1..T}` or
//! coasting), and *every* combination of the three drones' candidates is evaluated on the
//! planning scenarios (common random numbers) by a loop over scenarios and steps written
//! here (`Σ_h U(x_{s,h}, {p_{i,h} + ε^i_{s,h}})`, the planner's objective; checked against
//! [`scenario_values`] on the winners). For each utility the grid's best plan, and the
//! best grid plan with all three drones together (the "more eager" plans at cap 2), are
//! then compared with each other and with the default planner's plan on fresh scenarios
//! (independent stream, paired); beyond the grid, the cross-entropy method under cap 2
//! refines two three-together plans.
//!
//! Verdict, measured (docs/model/planner.md, "Is the cap-2 exception the utility's or the
//! planner's?"): the utility's. On the grid the best cap-2 plan has two drones together,
//! as the best eq. 10 plan; the best three-together grid plan is worse under cap 2 than
//! the grid's best by 39-106 paired SE; the default planner beats the grid's best plan
//! under every utility; the cross-entropy method from three together either stays three
//! together and worse, or improves only by letting the third drone go. Controls that can
//! fail: under cap 3 the same comparison goes the other way (the three-together plan
//! wins), and the all-rush planner ([`AllRush`], three together) is caught as worse than
//! the grid's best under cap 2 by many SE (the comparison detects a planner short of the
//! best plans).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use nalgebra::{Matrix4, Vector2, Vector4};
use planner::{
    AllRush, CrossEntropy, NoObserver, Plan, Planner, PlanningScenarios, Problem, SeedAndClimb,
    scenario_values,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, DroneParams, FollowSettings, PlanarDrone};
use track_core::{Forecast, Gaussian, KalmanFilter};
use utility::{ClosestDrone, Kernel, RadiusTiers, TierSettings, Utility};

const T: usize = 6;
const DRONES: usize = 3;
/// Planning scenarios (as `tests/paper_result.rs`).
const N_PLAN: usize = 500;
/// Fresh scenarios for the paired comparisons (stream 1 of the seed).
const N_FRESH: usize = 4000;
/// "With the target": within this distance of `P_h` (metres), as `tests/paper_result.rs`.
const MEET: f64 = 12.5;
/// The early window of `tests/paper.rs`: steps `1..=H_EARLY`.
const H_EARLY: usize = 3;
/// Paired standard errors for a difference to count.
const Z: f64 = 2.0;

fn fast_target() -> Forecast<f64, 4> {
    let now = Gaussian::new(Vector4::new(0.0, 0.0, 30.0, 0.0), Matrix4::identity() * 4.0).unwrap();
    KalmanFilter::new(&target_model())
        .forecast(&now, T)
        .unwrap()
}

fn slow_drone() -> PlanarDrone {
    PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: 1.0,
        vmax: 20.0,
        accel_psd: 0.2,
        fix_std: 2.0,
    })
    .unwrap()
}

/// Three drones at rest 15 m from `P_2` at bearings `β + 120° i`.
fn ring_at_p2(f: &Forecast<f64, 4>, beta: f64) -> Vec<Gaussian<f64, 4>> {
    let p = f.means().nth(1).unwrap();
    (0..DRONES)
        .map(|i| {
            let a = (beta + 120.0 * i as f64).to_radians();
            Gaussian::new(
                Vector4::new(p[0] + 15.0 * a.cos(), p[1] + 15.0 * a.sin(), 0.0, 0.0),
                Matrix4::identity(),
            )
            .unwrap()
        })
        .collect()
}

fn closest() -> ClosestDrone {
    ClosestDrone::new(Kernel::gaussian(20.0).unwrap())
}

/// Eq. 11 with the default settings but `inner_cap`.
fn tiers(inner_cap: usize) -> RadiusTiers {
    RadiusTiers::new(
        Kernel::gaussian(20.0).unwrap(),
        TierSettings {
            inner_cap,
            ..TierSettings::default()
        },
    )
    .unwrap()
}

/// How a grid is built: the rendezvous offsets `δ` (metres, added to `P_j`) and whether,
/// besides following the target after the rendezvous, coasting after it is a candidate.
#[derive(Clone, Copy)]
struct GridSpec<'a> {
    offsets: &'a [[f64; 2]],
    coast_after: bool,
}

/// The small grid of the default test: rendezvous exactly on `P_j`, then follow or coast.
const SMALL: GridSpec<'static> = GridSpec {
    offsets: &[[0.0, 0.0]],
    coast_after: true,
};

/// The larger grid of the ignored run: also rendezvous 8 m off `P_j` in the four axis
/// directions (then follow).
const LARGE: GridSpec<'static> = GridSpec {
    offsets: &[[0.0, 0.0], [8.0, 0.0], [-8.0, 0.0], [0.0, 8.0], [0.0, -8.0]],
    coast_after: true,
};

/// One drone's candidate command sequences (`T` commands each): coasting; and for every
/// step `j` and offset `δ`, the least-effort rendezvous with `P_j + δ` at step `j`, then
/// the follow controller on `P_{j+1..T}`, and (offset 0, when `coast_after`) coasting
/// instead of following.
fn candidates(
    model: &PlanarDrone,
    start: &Gaussian<f64, 4>,
    points: &[Vector2<f64>],
    spec: GridSpec<'_>,
) -> Vec<Vec<Command<2>>> {
    let mut out = vec![vec![Command::<2>::zero(); T]];
    for j in 1..=T {
        for (k, d) in spec.offsets.iter().enumerate() {
            let goal = points[j - 1] + Vector2::new(d[0], d[1]);
            let (head, _) = model.rendezvous(&start.mean, &goal, j).unwrap();
            let mut x = start.mean;
            for u in &head {
                x = model.step_mean(&x, u).unwrap();
            }
            let mut follow = head.clone();
            if j < T {
                let mut tail = vec![Command::<2>::zero(); T - j];
                model
                    .follow_into(
                        &x,
                        &points[j - 1],
                        &points[j..T],
                        &FollowSettings::default(),
                        &mut tail,
                    )
                    .unwrap();
                follow.extend(tail);
            }
            model.check_commands(&follow).unwrap();
            out.push(follow);
            if spec.coast_after && k == 0 && j < T {
                let mut coast = head;
                coast.resize(T, Command::<2>::zero());
                out.push(coast);
            }
        }
    }
    out
}

/// The grid on the planning scenarios: every drone's candidates, their mean paths, and
/// the noisy positions `p_{i,h} + ε^i_{s,h}` per scenario and step.
struct Grid {
    /// `[drone][candidate]`: `T` commands.
    commands: Vec<Vec<Vec<Command<2>>>>,
    /// `[drone][candidate]`: the mean positions at steps `1..T`.
    paths: Vec<Vec<Vec<Vector2<f64>>>>,
    /// `[drone][candidate]`: `s T + h` → the drone's position in scenario `s`, step `h`.
    noisy: Vec<Vec<Vec<Vector2<f64>>>>,
    /// `s T + h` → the target in scenario `s`, step `h`.
    targets: Vec<Vector2<f64>>,
    /// The target means `P_1 .. P_T`.
    points: Vec<Vector2<f64>>,
    scenarios: usize,
}

impl Grid {
    fn new<U: Utility<2> + ?Sized>(
        problem: &Problem<'_, U, 4, 2>,
        scn: &PlanningScenarios<2>,
        spec: GridSpec<'_>,
    ) -> Self {
        let points = problem.target_means();
        let n = scn.len();
        let mut commands = Vec::new();
        let mut paths = Vec::new();
        let mut noisy = Vec::new();
        for i in 0..DRONES {
            let model = problem.model(i);
            let c = candidates(model, &problem.starts()[i], &points, spec);
            let p: Vec<Vec<Vector2<f64>>> = c
                .iter()
                .map(|c| {
                    let mut path = vec![Vector2::zeros(); T];
                    model
                        .position_path_into(&problem.starts()[i].mean, c, &mut path)
                        .unwrap();
                    path
                })
                .collect();
            let q = p
                .iter()
                .map(|path| {
                    (0..n * T)
                        .map(|k| path[k % T] + scn.offset(k / T, k % T, i))
                        .collect()
                })
                .collect();
            commands.push(c);
            paths.push(p);
            noisy.push(q);
        }
        let targets = (0..n * T).map(|k| scn.target(k / T, k % T)).collect();
        Self {
            commands,
            paths,
            noisy,
            targets,
            points,
            scenarios: n,
        }
    }

    fn options(&self) -> usize {
        self.commands[0].len()
    }

    /// `J(a) = (1/N) Σ_s Σ_h U(x_{s,h}, {p_{i,h} + ε^i_{s,h}})` (no discount).
    fn value(&self, u: &dyn Utility<2>, a: [usize; DRONES]) -> f64 {
        let mut drones = [Vector2::zeros(); DRONES];
        let mut total = 0.0;
        for (k, x) in self.targets.iter().enumerate() {
            for i in 0..DRONES {
                drones[i] = self.noisy[i][a[i]][k];
            }
            total += u.instantaneous(x, &drones);
        }
        total / self.scenarios as f64
    }

    fn mean_paths(&self, a: [usize; DRONES]) -> Vec<&[Vector2<f64>]> {
        (0..DRONES)
            .map(|i| self.paths[i][a[i]].as_slice())
            .collect()
    }

    /// Drone-major commands of the assignment `a`.
    fn plan_commands(&self, a: [usize; DRONES]) -> Vec<Command<2>> {
        (0..DRONES)
            .flat_map(|i| self.commands[i][a[i]].iter().copied())
            .collect()
    }
}

/// The most drones within [`MEET`] of `P_h` at one step.
fn together(paths: &[&[Vector2<f64>]], points: &[Vector2<f64>]) -> usize {
    (0..T)
        .map(|h| {
            paths
                .iter()
                .filter(|p| (p[h] - points[h]).norm() <= MEET)
                .count()
        })
        .max()
        .unwrap()
}

/// The drones within [`MEET`] of `P_h` at some step `h <= H_EARLY` ("meet early").
fn early(paths: &[&[Vector2<f64>]], points: &[Vector2<f64>]) -> usize {
    paths
        .iter()
        .filter(|p| (0..H_EARLY).any(|h| (p[h] - points[h]).norm() <= MEET))
        .count()
}

fn plan_paths(plan: &Plan<2>) -> Vec<&[Vector2<f64>]> {
    (0..plan.drones()).map(|i| plan.mean_path(i)).collect()
}

/// The brute force's result for one utility.
#[derive(Debug, Clone, Copy)]
struct Best {
    /// The best assignment overall and its in-sample value.
    all: ([usize; DRONES], f64),
    /// The best assignment with all three drones together at some step.
    three: Option<([usize; DRONES], f64)>,
}

/// Every assignment of the grid's candidates under `u`: the best, and the best with all
/// three drones together. Ties go to the first in lexicographic order.
fn brute_force(grid: &Grid, u: &dyn Utility<2>) -> Best {
    let m = grid.options();
    let mut all = ([0; DRONES], f64::NEG_INFINITY);
    let mut three: Option<([usize; DRONES], f64)> = None;
    for a0 in 0..m {
        for a1 in 0..m {
            for a2 in 0..m {
                let a = [a0, a1, a2];
                let v = grid.value(u, a);
                if v > all.1 {
                    all = (a, v);
                }
                if three.is_none_or(|(_, w)| v > w)
                    && together(&grid.mean_paths(a), &grid.points) == DRONES
                {
                    three = Some((a, v));
                }
            }
        }
    }
    Best { all, three }
}

/// One cell: the problems, the planning and fresh scenarios (common to every utility).
struct Cell {
    beta: f64,
    seed: u64,
    forecast: Forecast<f64, 4>,
    models: [PlanarDrone; 1],
    starts: Vec<Gaussian<f64, 4>>,
}

impl Cell {
    fn new(beta: f64, seed: u64) -> Self {
        let forecast = fast_target();
        let starts = ring_at_p2(&forecast, beta);
        Self {
            beta,
            seed,
            forecast,
            models: [slow_drone()],
            starts,
        }
    }

    fn problem<'a>(
        &'a self,
        u: &'a (dyn Utility<2> + Sync),
        n: usize,
    ) -> Problem<'a, dyn Utility<2> + Sync + 'a, 4, 2> {
        Problem::new(&self.models, &self.starts, &self.forecast, T, u)
            .unwrap()
            .with_evaluation(evaluation(n))
            .unwrap()
    }

    /// The planning scenarios: the first draw of `ChaCha8Rng(seed)`, as
    /// `Planner::plan` draws them.
    fn planning(&self, u: &(dyn Utility<2> + Sync)) -> PlanningScenarios<2> {
        let mut r = ChaCha8Rng::seed_from_u64(self.seed);
        PlanningScenarios::draw(&self.problem(u, N_PLAN), &mut r).unwrap()
    }

    /// `planner`'s plan, as `planner.plan(problem, ChaCha8Rng(seed))`.
    fn plan<P: Planner<4, 2>>(&self, planner: &P, u: &(dyn Utility<2> + Sync)) -> Plan<2> {
        let problem = self.problem(u, N_PLAN);
        let plan = planner
            .plan(&problem, &mut ChaCha8Rng::seed_from_u64(self.seed))
            .unwrap();
        assert_admissible(&problem, &plan);
        plan
    }

    /// The fresh paired value `J(a) - J(b)` under `u` (stream 1 of the seed), mean and SE.
    fn paired(
        &self,
        u: &(dyn Utility<2> + Sync),
        a: &[Command<2>],
        b: &[Command<2>],
    ) -> (f64, f64) {
        let problem = self.problem(u, N_FRESH);
        let mut r = ChaCha8Rng::seed_from_u64(self.seed);
        r.set_stream(1);
        let fresh = PlanningScenarios::draw(&problem, &mut r).unwrap();
        let va = scenario_values(&problem, &fresh, a).unwrap();
        let vb = scenario_values(&problem, &fresh, b).unwrap();
        let d: Vec<f64> = va.iter().zip(&vb).map(|(x, y)| x - y).collect();
        let n = d.len() as f64;
        let m = d.iter().sum::<f64>() / n;
        let se = (d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
        (m, se)
    }
}

/// What one utility's search found in one cell.
struct Found {
    /// The default planner: (together, early, in-sample value).
    default: (usize, usize, f64),
    /// The grid's best plan: (together, early, in-sample value).
    grid: (usize, usize, f64),
    /// Fresh paired grid best − default plan, under the same utility (mean, SE).
    grid_minus_default: (f64, f64),
    /// The best three-together grid plan: its in-sample value, and the fresh paired
    /// value of it minus the grid's best plan (mean, SE; zero when it is the best).
    three: Option<(f64, (f64, f64))>,
    /// The better of the default and the grid plan by in-sample value: (together, early).
    best: (usize, usize),
    /// The default plan's commands.
    default_commands: Vec<Command<2>>,
    /// The grid's best plan's commands.
    grid_commands: Vec<Command<2>>,
    /// The best three-together grid plan's commands.
    three_commands: Option<Vec<Command<2>>>,
}

impl Found {
    fn line(&self) -> String {
        let (g, se) = self.grid_minus_default;
        let three = self.three.map_or("none".into(), |(v, (m, s))| {
            format!("J {v:.4}, fresh − grid best {m:+.4} ± {s:.4}")
        });
        format!(
            "default (together, early, J) {:?}; grid {:?}, fresh − default {g:+.4} ± {se:.4}; \
             best three-together {three}",
            self.default, self.grid
        )
    }
}

/// Runs the default planner and the brute force for `u` in `cell`.
fn search(cell: &Cell, u: &(dyn Utility<2> + Sync), spec: GridSpec<'_>) -> Found {
    let problem = cell.problem(u, N_PLAN);
    let scn = cell.planning(u);
    let default = cell.plan(&SeedAndClimb::default(), u);
    // The default planner drew the same scenarios (`plan` draws them first from the
    // same generator): its in-sample value is reproduced on `scn`.
    let again = scenario_values(&problem, &scn, default.all_commands()).unwrap();
    let dv = again.iter().sum::<f64>() / again.len() as f64;
    assert!((dv - default.expected().mean).abs() <= 1e-9 * dv.abs().max(1.0));
    let grid = Grid::new(&problem, &scn, spec);
    let best = brute_force(&grid, u);
    // The brute force's evaluation loop is the planner's objective: checked on the winner.
    let g = grid.plan_commands(best.all.0);
    let check = scenario_values(&problem, &scn, &g).unwrap();
    let cv = check.iter().sum::<f64>() / check.len() as f64;
    assert!(
        (cv - best.all.1).abs() <= 1e-9 * cv.abs().max(1.0),
        "grid loop {} vs scenario_values {cv}",
        best.all.1
    );
    let (points, dp) = (&grid.points, plan_paths(&default));
    let gp = grid.mean_paths(best.all.0);
    let d = (together(&dp, points), early(&dp, points), dv);
    let gr = (together(&gp, points), early(&gp, points), best.all.1);
    let three_commands = best.three.map(|(a, _)| grid.plan_commands(a));
    let three = best
        .three
        .zip(three_commands.as_ref())
        .map(|((_, v), c)| (v, cell.paired(u, c, &g)));
    Found {
        default: d,
        grid: gr,
        grid_minus_default: cell.paired(u, &g, default.all_commands()),
        three,
        best: if gr.2 > dv { (gr.0, gr.1) } else { (d.0, d.1) },
        default_commands: default.all_commands().to_vec(),
        grid_commands: g,
        three_commands,
    }
}

/// The cross-entropy method warm-started at `warm` (a three-together plan), `budget`
/// evaluations, under `u` on the planning scenarios: the long search of the more eager
/// plans beyond the grid. Returns (together, early, in-sample value, fresh paired value
/// minus `reference` under `u`).
fn refine(
    cell: &Cell,
    u: &(dyn Utility<2> + Sync),
    warm: &[Command<2>],
    budget: usize,
    reference: &[Command<2>],
) -> (usize, usize, f64, (f64, f64)) {
    let problem = cell.problem(u, N_PLAN).with_warm_start(warm).unwrap();
    let scn = cell.planning(u);
    let mut r = ChaCha8Rng::seed_from_u64(100 + cell.seed);
    let plan = CrossEntropy {
        population: 100,
        initial_std: 0.05,
        ..CrossEntropy::with_budget(budget)
    }
    .plan_on(&problem, &scn, &mut r, &mut NoObserver)
    .unwrap();
    assert_admissible(&problem, &plan);
    let points = problem.target_means();
    let p = plan_paths(&plan);
    (
        together(&p, &points),
        early(&p, &points),
        plan.expected().mean,
        cell.paired(u, plan.all_commands(), reference),
    )
}

/// The brute force on the small grid (12 candidates a drone, 1728 plans) in two of the
/// four failing cells, β = 0° (the cell `tests/paper_result.rs` pins) and β = 80°, seed 1,
/// where the default planner has two drones together under both eq. 10 and cap 2:
///
/// * under cap 2 the best plan (the grid's or the default planner's, whichever is better
///   in-sample) has no more drones together, and no more meeting early, than the best
///   eq. 10 plan; the grid's best cap-2 plan has at most two together;
/// * the best three-together grid plan is worse under cap 2 than the grid's best plan by
///   more than 2 paired SE on fresh scenarios (same grid, same coarseness);
/// * the default planner is not beaten by the grid (fresh, 2 SE) under any of the three
///   utilities: the grid reveals no better plan it misses;
/// * beyond the grid, at β = 0°: the cross-entropy method (30 000 evaluations) under cap 2
///   from the grid's best three-together plan stays three together and worse than the
///   default cap-2 plan by more than 2 paired SE (measured −0.856 ± 0.007); from the
///   default cap-3 plan (three together) it ends with two together (and better than the
///   default plan, +0.039 ± 0.004: the planner's known value gap, not an eagerness one).
///
/// Controls: under cap 3 the best three-together grid plan beats the grid's best cap-2
/// plan by more than 2 SE (the within-grid comparison does show eagerness where the
/// utility rewards it), and at β = 0° the cap-3 grid optimum itself has three together;
/// the all-rush planner is caught short of the grid (the next test).
///
/// Power: the decisive differences are 30-160 paired SE (docs), far from the 2-SE line.
/// About 25 s in the test profile (opt-level 2).
#[test]
fn cap_two_best_grid_plans_are_no_more_eager_than_eq_10() {
    let (eq10, cap2, cap3) = (closest(), tiers(2), tiers(3));
    for (beta, seed) in [(0.0, 1), (80.0, 1)] {
        let cell = Cell::new(beta, seed);
        let case = format!("β = {}°, seed {}", cell.beta, cell.seed);
        let f10 = search(&cell, &eq10, SMALL);
        let f2 = search(&cell, &cap2, SMALL);
        let f3 = search(&cell, &cap3, SMALL);
        for (what, f) in [("eq. 10", &f10), ("cap 2", &f2), ("cap 3", &f3)] {
            eprintln!("{case}: {what} {}", f.line());
        }
        // The failing cell, as the default planner has it: 2 together under both.
        assert_eq!((f10.default.0, f2.default.0), (2, 2), "{case}");
        // The best plans: cap 2 is not more eager, by either count.
        assert!(
            f2.best.0 <= f10.best.0,
            "{case}: together {:?} vs {:?}",
            f2.best,
            f10.best
        );
        assert!(
            f2.best.1 <= f10.best.1,
            "{case}: early {:?} vs {:?}",
            f2.best,
            f10.best
        );
        assert!(f2.grid.0 <= 2, "{case}: {}", f2.line());
        // The more eager cap-2 plans are worse than the best grid plan.
        let (_, (m, se)) = f2.three.expect("the grid has three-together plans");
        assert!(m < -Z * se, "{case}: three together under cap 2 {m} ± {se}");
        // The default planner is not short of the grid (fresh, paired).
        for (what, f) in [("eq. 10", &f10), ("cap 2", &f2), ("cap 3", &f3)] {
            let (m, se) = f.grid_minus_default;
            assert!(
                m < Z * se,
                "{case}: {what} grid beats default by {m} ± {se}"
            );
        }
        // Control: the same comparison goes the other way under cap 3 (the best
        // three-together grid plan of cap 3 against the grid's best cap-2 plan).
        let three = f3.three_commands.as_ref().unwrap();
        let (m3, se3) = cell.paired(&cap3, three, &f2.grid_commands);
        eprintln!(
            "{case}: under cap 3, three-together grid plan − cap-2 grid plan {m3:+.4} ± {se3:.4}"
        );
        assert!(m3 > Z * se3, "{case}: under cap 3 {m3} ± {se3}");
        if beta == 0.0 {
            assert_eq!(f3.grid.0, 3, "{case}: {}", f3.line());
            // Beyond the grid: the cross-entropy method under cap 2 from two
            // three-together starts. From the grid's three-together plan it stays three
            // together and stays worse than the default cap-2 plan; from the default
            // cap-3 plan it improves on the default cap-2 plan (the planner's known value
            // gap) only by letting the third drone go: not both more eager and better.
            let r = refine(&cell, &cap2, three_cap2(&f2), 30_000, &f2.default_commands);
            eprintln!("{case}: CEM from the grid's three-together cap-2 plan {r:?}");
            assert!(r.0 == 3 && r.3.0 < -Z * r.3.1, "{case}: {r:?}");
            let r = refine(
                &cell,
                &cap2,
                &f3.default_commands,
                30_000,
                &f2.default_commands,
            );
            eprintln!("{case}: CEM from the default cap-3 plan {r:?}");
            assert!(r.0 <= 2, "{case}: {r:?}");
        }
    }
}

fn three_cap2(f: &Found) -> &[Command<2>] {
    f.three_commands.as_deref().unwrap()
}

/// The all-rush planner (every drone on `P_2` at step 2: three together, "more eager" by
/// construction) fails the planner check of the test above: under cap 2 the grid's best
/// plan beats it by more than 2 paired SE on fresh scenarios.
#[test]
fn the_all_rush_planner_is_caught_short_of_the_cap_two_grid() {
    let cap2 = tiers(2);
    let cell = Cell::new(0.0, 1);
    let problem = cell.problem(&cap2, N_PLAN);
    let scn = cell.planning(&cap2);
    let grid = Grid::new(&problem, &scn, SMALL);
    let best = brute_force(&grid, &cap2);
    let rush = cell.plan(&AllRush::default(), &cap2);
    assert_eq!(together(&plan_paths(&rush), &grid.points), 3);
    let (m, se) = cell.paired(&cap2, &grid.plan_commands(best.all.0), rush.all_commands());
    eprintln!("cap 2, β = 0°, seed 1: grid best − all-rush {m:.4} ± {se:.4}");
    assert!(m > Z * se, "{m} ± {se}");
}

/// All six cells of `tests/paper_result.rs` on the larger grid (36 candidates a drone,
/// 46 656 plans; also rendezvous 8 m off `P_j`), eq. 10, cap 2 and cap 3, then the long
/// search of the more eager cap-2 plans beyond the grid: the cross-entropy method (30 000
/// evaluations) under cap 2 warm-started at the best three-together grid plan and at the
/// default planner's cap-3 plan (three together). Prints one line per cell and utility;
/// asserts, on every cell, that the grid's best cap-2 plan has at most two together and
/// its best three-together plan is worse by more than 2 paired SE, and that no refined
/// plan is both three-together and better than the default cap-2 plan by 2 paired SE
/// (the planner-defect condition). Heavy:
/// `cargo test -p planner --release --test cap_two_grid -- --ignored --nocapture`.
#[test]
#[ignore]
fn cap_two_large_grid_all_cells() {
    let (eq10, cap2, cap3) = (closest(), tiers(2), tiers(3));
    for beta in [0.0, 40.0, 80.0] {
        for seed in [1, 2] {
            let cell = Cell::new(beta, seed);
            let case = format!("β = {beta}°, seed {seed}");
            let f10 = search(&cell, &eq10, LARGE);
            let f2 = search(&cell, &cap2, LARGE);
            let f3 = search(&cell, &cap3, LARGE);
            for (what, f) in [("eq. 10", &f10), ("cap 2", &f2), ("cap 3", &f3)] {
                eprintln!("{case} {what}: {}", f.line());
            }
            assert!(f2.grid.0 <= 2, "{case}: {}", f2.line());
            let (_, (m, se)) = f2.three.unwrap();
            assert!(m < -Z * se, "{case}: {m} ± {se}");
            let warm = [
                ("grid three-together", f2.three_commands.clone().unwrap()),
                ("cap-3 default plan", f3.default_commands.clone()),
            ];
            for (what, w) in warm {
                let r = refine(&cell, &cap2, &w, 30_000, &f2.default_commands);
                let (m, se) = r.3;
                eprintln!(
                    "{case} cap 2, CEM from the {what}: together {}, early {}, J {:.4}, \
                     fresh − default {m:+.4} ± {se:.4}",
                    r.0, r.1, r.2
                );
                assert!(!(r.0 == 3 && m > Z * se), "{case}: planner defect");
            }
        }
    }
}
