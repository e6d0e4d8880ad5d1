//! The hill-climb: it never lowers the seed, its value is the independent evaluator's,
//! every plan is admissible, and an exhaustive grid search bounds its optimality gap.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::{ROUNDING_REL, SAME_SCENARIOS_REL};
use common::*;
use nalgebra::Vector2;
use planner::{
    HillClimb, HillClimbSettings, NoObserver, Planner, PlanningScenarios, Problem, SeedAndClimb,
    StartPoint, Termination, Trace,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::Command;
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Kernel, RadiusTiers, TierSettings, Utility,
};

fn utilities() -> Vec<Box<dyn Utility<2> + Sync>> {
    let k = Kernel::gaussian(20.0).unwrap();
    vec![
        Box::new(ClosestDrone::new(k)),
        Box::new(RadiusTiers::new(k, TierSettings::default()).unwrap()),
        Box::new(AreaSurveillance::new(k, AreaSettings::default()).unwrap()),
    ]
}

#[test]
fn hill_climb_never_lowers_the_seed_and_reports_the_evaluators_value() {
    let f = forecast(6);
    let models = [drone()];
    let s = starts(&[20.0, 70.0, 130.0]);
    for (n, u) in utilities().iter().enumerate() {
        let problem = Problem::new(&models, &s, &f, 6, u.as_ref())
            .unwrap()
            .with_evaluation(evaluation(300))
            .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(100 + n as u64);
        let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
        let mut trace = Trace::default();
        let plan = SeedAndClimb::default()
            .plan_on(&problem, &scenarios, &mut rng, &mut trace)
            .unwrap();
        let seed = plan.start_value().unwrap().mean;
        let value = plan.expected().mean;
        assert_eq!(plan.start(), StartPoint::Seed);
        assert!(
            value >= seed * (1.0 - ROUNDING_REL),
            "{value} < seed {seed}"
        );
        assert!(
            plan.stats().accepted > 0,
            "the seed is not a local maximum here"
        );
        // The trace's bookkeeping: an accepted move raises the value by exactly its
        // reported paired gain (the incumbent is re-summed after the move, the gain was
        // computed from the per-scenario differences), a rejected one leaves it alone.
        let mut last = seed;
        for it in &trace.iterations {
            let expected = if it.accepted {
                last + it.best_gain
            } else {
                last
            };
            assert!(
                (it.value - expected).abs() <= SAME_SCENARIOS_REL * expected.abs(),
                "iteration {}: value {} vs {expected}",
                it.iteration,
                it.value
            );
            assert!(it.value >= last * (1.0 - ROUNDING_REL));
            last = it.value;
        }
        assert!(trace.finished);
        // The independent evaluation of the returned commands.
        let oracle = oracle_value(&problem, &scenarios, plan.all_commands());
        assert!(
            (value - oracle).abs() <= SAME_SCENARIOS_REL * oracle.abs(),
            "{value} vs {oracle}"
        );
        // Per-step utilities sum to the total (no discount).
        let sum: f64 = plan.step_utilities().iter().sum();
        assert!((sum - value).abs() <= SAME_SCENARIOS_REL * value.abs());
        assert_admissible(&problem, &plan);
        assert!(plan.std_error() > 0.0 && plan.std_error() < 0.1 * value.abs());
    }
}

#[test]
fn step_below_tolerance_or_budget_ends_the_search() {
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let f = forecast(4);
    let models = [drone()];
    let s = starts(&[10.0, 40.0]);
    let problem = Problem::new(&models, &s, &f, 4, &u)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let generous = SeedAndClimb {
        climb: HillClimbSettings {
            max_evaluations: 1_000_000,
            ..HillClimbSettings::default()
        },
        ..SeedAndClimb::default()
    };
    let plan = generous.plan(&problem, &mut rng).unwrap();
    match plan.termination() {
        Termination::StepBelowTolerance { step } => {
            assert!(step < HillClimbSettings::default().min_step)
        }
        other => panic!("expected convergence, got {other:?}"),
    }
    assert!(plan.termination().converged());
    let tight = SeedAndClimb {
        climb: HillClimbSettings {
            max_evaluations: 10,
            ..HillClimbSettings::default()
        },
        ..SeedAndClimb::default()
    };
    let plan = tight.plan(&problem, &mut rng).unwrap();
    assert!(matches!(
        plan.termination(),
        Termination::BudgetExhausted { .. }
    ));
    assert!(plan.stats().evaluations - plan.stats().seed_evaluations <= 10);
}

#[test]
fn hill_climb_from_coasting_improves_and_stays_admissible() {
    let u = ClosestDrone::new(Kernel::cauchy(30.0).unwrap());
    let f = forecast(5);
    let models = [drone()];
    let s = starts(&[40.0]);
    let problem = Problem::new(&models, &s, &f, 5, &u)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let plan = HillClimb::default().plan(&problem, &mut rng).unwrap();
    assert_eq!(plan.start(), StartPoint::Coast);
    assert_eq!(plan.rendezvous_step(0), None);
    let coast = oracle_value(
        &problem,
        &PlanningScenarios::draw(&problem, &mut ChaCha8Rng::seed_from_u64(8)).unwrap(),
        &[Command::zero(); 5],
    );
    assert!(plan.expected().mean > coast);
    assert_admissible(&problem, &plan);
}

/// A polar grid over the command disc `|u| <= U`: the origin, then ring `j` of radius
/// `rings[j].0 U` with `rings[j].1` equally spaced points. Returns the commands and the
/// covering radius `ρ` (every admissible command is within `ρ` of a grid point).
///
/// `ρ`: a command at radius `r` is assigned the ring of nearest radius (the origin for
/// `r` below half the first radius); within that ring some point is at most `π / K`
/// away in angle, at distance `sqrt(r² + r_j² - 2 r r_j cos(π / K))`, a convex function
/// of `r`, so its maximum over the ring's radial interval is at an end of it. Ring
/// points on `|u| = U` are projected by `clamped_command` (a change of rounding size,
/// covered by the `1e-9` added).
fn polar_grid(model: &swarm_dyn::PlanarDrone, rings: &[(f64, usize)]) -> (Vec<Command<2>>, f64) {
    let bound = model.speed_limit().command_bound();
    let mut grid = vec![Command::zero()];
    let mut radii = vec![0.0];
    for &(f, k) in rings {
        radii.push(f * bound);
        for a in 0..k {
            let th = a as f64 * std::f64::consts::TAU / k as f64;
            grid.push(
                model
                    .clamped_command(Vector2::new(th.cos(), th.sin()) * (f * bound))
                    .unwrap(),
            );
        }
    }
    let mut rho: f64 = radii[1] / 2.0; // the origin's interval [0, r_1 / 2]
    for j in 1..radii.len() {
        let lo = 0.5 * (radii[j - 1] + radii[j]);
        let hi = if j + 1 < radii.len() {
            0.5 * (radii[j] + radii[j + 1])
        } else {
            bound
        };
        let c = (std::f64::consts::PI / rings[j - 1].1 as f64).cos();
        for r in [lo, hi] {
            let d2: f64 = r * r + radii[j] * radii[j] - 2.0 * r * radii[j] * c;
            rho = rho.max(d2.max(0.0).sqrt());
        }
    }
    (grid, rho + 1e-9)
}

/// `sup |F'(ξ)|` over `ξ ∈ [a, b]` for the Gaussian kernel `F(d) = exp(-d² / (2 l²))`:
/// `|F'(ξ)| = ξ / l² exp(-ξ² / (2 l²))` rises to `1 / (l sqrt(e))` at `ξ = l` and falls
/// after, so the sup is that peak when `l ∈ [a, b]`, else the larger end value.
fn gaussian_slope_sup(l: f64, a: f64, b: f64) -> f64 {
    let f = |x: f64| x / (l * l) * (-x * x / (2.0 * l * l)).exp();
    if a <= l && l <= b {
        1.0 / (l * std::f64::consts::E.sqrt())
    } else {
        f(a.max(0.0)).max(f(b))
    }
}

/// The result of an exhaustive grid search for `ClosestDrone` with the Gaussian kernel.
struct GridSearch {
    /// The grid optimum `G = max_g J(g)` (a lower bound of `J*`).
    optimum: f64,
    /// Its command sequences (drone-major), for the oracle check.
    best: Vec<Command<2>>,
    /// `G + L ρ Σ_h A_h`: the global Lipschitz upper bound of `J*`.
    global_upper: f64,
    /// `max_g [J(g) + E(g)]`: the local Lipschitz upper bound of `J*`.
    local_upper: f64,
    sequences: usize,
}

/// Every sequence of grid commands for each drone (`M^(T Nd)` plans, `Nd <= 2`),
/// evaluated on the planner's scenarios: `J(g) = mean_s Σ_h max_i F(|x_{s,h} - p^i_h(g)
/// - ε^i_{s,h}|)`. A command within `ρ` of the grid moves drone `i`'s step-`h` position
/// by at most `δ_h = ρ A_h`, `A_h = Σ_{m<h} α_m` (swarm-dyn's position gains), and
/// `|max_i F(d_i) - max_i F(d'_i)| <= max_i |F(d_i) - F(d'_i)|`, so for the optimum `u*`
/// and its nearest grid plan `g*`:
///
/// ```text
/// J* = J(u*) <= J(g*) + mean_s Σ_h max_i sup_{|ξ - d^i_{s,h}(g*)| <= δ_h} |F'(ξ)| δ_h
///            =: J(g*) + E(g*) <= max_g [J(g) + E(g)]               (local bound)
///            <= G + Σ_h δ_h / (l sqrt(e))  =  G + L ρ Σ_h A_h        (global bound)
/// ```
fn grid_search<U: Utility<2> + ?Sized>(
    problem: &Problem<'_, U, 4, 2>,
    scenarios: &PlanningScenarios<2>,
    grid: &[Command<2>],
    rho: f64,
    l: f64,
) -> GridSearch {
    let (t, nd, n) = (problem.horizon(), problem.drones(), scenarios.len());
    assert!(nd <= 2);
    let model = problem.model(0);
    let mut gains = vec![0.0; t];
    model.position_gains_into(&mut gains);
    let delta: Vec<f64> = (0..t)
        .map(|h| rho * gains[..=h].iter().sum::<f64>())
        .collect();
    let kernel = |d: f64| (-d * d / (2.0 * l * l)).exp();
    let m = grid.len();
    let count = m.pow(t as u32);
    let sequence = |c: usize| -> Vec<Command<2>> {
        let mut c = c;
        (0..t)
            .map(|_| {
                let g = grid[c % m];
                c /= m;
                g
            })
            .collect()
    };
    // values[i][(c n + s) T + h] and the local slack e of the same index.
    let mut values = vec![Vec::with_capacity(count * n * t); nd];
    let mut slack = vec![Vec::with_capacity(count * n * t); nd];
    let mut path = vec![Vector2::zeros(); t];
    for i in 0..nd {
        for c in 0..count {
            model
                .position_path_into(&problem.starts()[i].mean, &sequence(c), &mut path)
                .unwrap();
            for s in 0..n {
                for h in 0..t {
                    let d = (scenarios.target(s, h) - path[h] - scenarios.offset(s, h, i)).norm();
                    values[i].push(kernel(d));
                    slack[i].push(gaussian_slope_sup(l, d - delta[h], d + delta[h]) * delta[h]);
                }
            }
        }
    }
    let block = n * t;
    let (mut optimum, mut arg, mut local_upper) = (f64::NEG_INFINITY, (0, 0), f64::NEG_INFINITY);
    let pairs = if nd == 1 { 1 } else { count };
    for a in 0..count {
        let (va, ea) = (
            &values[0][a * block..(a + 1) * block],
            &slack[0][a * block..(a + 1) * block],
        );
        for b in 0..pairs {
            let (mut j, mut e) = (0.0, 0.0);
            if nd == 1 {
                for k in 0..block {
                    j += va[k];
                    e += ea[k];
                }
            } else {
                let vb = &values[1][b * block..(b + 1) * block];
                let eb = &slack[1][b * block..(b + 1) * block];
                for k in 0..block {
                    j += va[k].max(vb[k]);
                    e += ea[k].max(eb[k]);
                }
            }
            let (j, e) = (j / n as f64, e / n as f64);
            if j > optimum {
                optimum = j;
                arg = (a, b);
            }
            local_upper = local_upper.max(j + e);
        }
    }
    let mut best = sequence(arg.0);
    if nd == 2 {
        best.extend(sequence(arg.1));
    }
    let global = delta.iter().sum::<f64>() / (l * std::f64::consts::E.sqrt());
    GridSearch {
        optimum,
        best,
        global_upper: optimum + global,
        local_upper,
        sequences: count * pairs,
    }
}

/// Plans with a generous hill-climb, searches the grid, checks the bounds and prints
/// them. Returns (planner, G, local upper, global upper).
fn check_grid_bounds(
    distances: &[f64],
    t: usize,
    n: usize,
    rings: &[(f64, usize)],
    l: f64,
) -> (f64, f64, f64, f64) {
    let u = ClosestDrone::new(Kernel::gaussian(l).unwrap());
    let f = forecast(t);
    let models = [drone()];
    let s = starts(distances);
    let problem = Problem::new(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(n))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    let planner = SeedAndClimb {
        // Converged on the sample-average objective the grid is searched on: every
        // positive gain accepted, a fine final step.
        climb: HillClimbSettings {
            max_evaluations: 100_000,
            min_step: 1e-3,
            acceptance_z: 0.0,
            ..HillClimbSettings::default()
        },
        ..SeedAndClimb::default()
    };
    let plan = planner
        .plan_on(&problem, &scenarios, &mut rng, &mut NoObserver)
        .unwrap();
    let (grid, rho) = polar_grid(&models[0], rings);
    let g = grid_search(&problem, &scenarios, &grid, rho, l);
    // The fast grid evaluation is the objective: the oracle agrees on its optimum.
    let oracle = oracle_value(&problem, &scenarios, &g.best);
    assert!(
        (g.optimum - oracle).abs() <= SAME_SCENARIOS_REL * oracle.abs() * 10.0,
        "grid {} vs oracle {oracle}",
        g.optimum
    );
    let value = plan.expected().mean;
    eprintln!(
        "{} drone(s), T = {t}, N = {n}: {} commands per step (rho = {rho:.3} m/s^2 of U = {:.0}), \
         {} plans; planner {value:.6}, grid optimum G {:.6}; gap in [{:.2e}, {:.2e}] (local \
         Lipschitz; {:.2} % of the planner's value), global Lipschitz upper {:.2e} ({:.1} %)",
        distances.len(),
        grid.len(),
        models[0].speed_limit().command_bound(),
        g.sequences,
        g.optimum,
        g.optimum - value,
        g.local_upper - value,
        100.0 * (g.local_upper - value) / value,
        g.global_upper - value,
        100.0 * (g.global_upper - value) / value,
    );
    // Valid bounds: J(plan) <= J* <= local <= global.
    assert!(
        value <= g.local_upper,
        "planner {value} above the upper bound {}",
        g.local_upper
    );
    assert!(g.local_upper <= g.global_upper * (1.0 + ROUNDING_REL));
    assert_admissible(&problem, &plan);
    (value, g.optimum, g.local_upper, g.global_upper)
}

/// One drone, T = 2, 25 m from the target, a fine polar grid of 469 commands (rings at
/// `j U / 12` with `6 j` points), all 469² sequences. The measured bounds are in
/// docs/model/planner.md.
#[test]
fn a_fine_command_grid_bounds_the_one_drone_optimality_gap_from_both_sides() {
    let rings: Vec<(f64, usize)> = (1..=12).map(|j| (j as f64 / 12.0, 6 * j)).collect();
    let (value, g, local, _) = check_grid_bounds(&[25.0], 2, 50, &rings, 15.0);
    // The planner is at least as good as the grid, to 0.1 % (lower gap bound).
    assert!(g - value <= 1e-3 * g, "grid {g} beats the planner {value}");
    // The certified gap (local Lipschitz) stays below 7 % of the value (measured 6.25 %,
    // docs/model/planner.md): a regression guard on the planner and on the bound.
    assert!(local - value <= 0.07 * value, "upper gap {}", local - value);
}

/// Two drones, T = 3, at 20 and 60 m, a coarse polar grid of 15 commands (the origin,
/// 6 at `U / 2`, 8 on the bound), all 15⁶ ≈ 11.4 million plans on 20 scenarios.
#[test]
fn a_coarse_command_grid_bounds_the_two_drone_optimality_gap() {
    let (value, g, local, _) = check_grid_bounds(&[20.0, 60.0], 3, 20, &[(0.5, 6), (1.0, 8)], 15.0);
    // The planner beats the coarse grid (measured by 3.6 %): the lower gap bound is < 0.
    assert!(g - value <= 1e-3 * g, "grid {g} beats the planner {value}");
    // The certified gap is loose at this grid (measured 65 % of the value): reported in
    // docs/model/planner.md; guarded against regressions at 70 %.
    assert!(local - value <= 0.70 * value, "upper gap {}", local - value);
}
