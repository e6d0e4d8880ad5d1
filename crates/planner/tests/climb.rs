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

/// The tiny problem: one drone, T = 2, 40 m from the target; the grid is every
/// admissible command on a 15 x 15 lattice over the disc (with the disc's boundary
/// points), all 2-step sequences evaluated exhaustively on the planner's scenarios.
/// The grid optimum is a lower bound of the true optimum, so `max(0, grid - planner)`
/// bounds the planner's optimality gap from above.
#[test]
fn exhaustive_grid_search_bounds_the_optimality_gap() {
    let u = ClosestDrone::new(Kernel::gaussian(15.0).unwrap());
    let t = 2;
    let f = forecast(t);
    let models = [drone()];
    let s = starts(&[25.0]);
    let problem = Problem::new(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    let planner = SeedAndClimb {
        climb: HillClimbSettings {
            max_evaluations: 100_000,
            min_step: 1e-3,
            ..HillClimbSettings::default()
        },
        ..SeedAndClimb::default()
    };
    let plan = planner
        .plan_on(&problem, &scenarios, &mut rng, &mut NoObserver)
        .unwrap();
    let model = problem.model(0);
    let bound = model.speed_limit().command_bound();
    let mut grid = Vec::new();
    let m = 7;
    for a in -m..=m {
        for b in -m..=m {
            let v = Vector2::new(a as f64, b as f64) * (bound / m as f64);
            if v.norm() <= bound {
                grid.push(model.command(v).unwrap());
            }
        }
    }
    for k in 0..32 {
        let th = k as f64 * std::f64::consts::TAU / 32.0;
        grid.push(
            model
                .clamped_command(Vector2::new(th.cos(), th.sin()) * bound)
                .unwrap(),
        );
    }
    let mut best = f64::NEG_INFINITY;
    for u0 in &grid {
        for u1 in &grid {
            best = best.max(oracle_value(&problem, &scenarios, &[*u0, *u1]));
        }
    }
    let value = plan.expected().mean;
    let gap = (best - value).max(0.0);
    eprintln!(
        "grid ({} commands per step, {} sequences) optimum {best:.6}, planner {value:.6}, gap bound {gap:.2e} ({:.3} %)",
        grid.len(),
        grid.len() * grid.len(),
        100.0 * gap / best
    );
    assert!(
        gap <= 1e-3 * best,
        "optimality gap {gap} above 0.1 % of {best}"
    );
}
