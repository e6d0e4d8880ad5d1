//! The baseline planners: greedy (one drone at a time), random shooting, the
//! cross-entropy method. Oracles: the seed's enumeration (greedy with one drone), a
//! brute-force grid (the cross-entropy method on a one-command problem).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::SAME_SCENARIOS_REL;
use common::*;
use nalgebra::Vector2;
use planner::{
    CrossEntropy, Greedy, HeuristicSeed, NoObserver, Planner, PlanningScenarios, Problem,
    RandomShooting, evaluate_commands,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use utility::{ClosestDrone, Kernel};

/// A grid optimum is within this fraction of the value of the continuous optimum: the
/// grid spacing `h = 2 U / 240 = 0.25 m/s²` moves the step-1 position by at most `F h / 2
/// ≈ 0.05 m` (F < 0.5 s² for `g = 1`, `D = 1`), a relative change of the Gaussian-kernel
/// utility of order `(0.05 / 20)² ≈ 6e-6`; 1e-4 leaves a margin for the noise lanes.
const GRID_REL: f64 = 1e-4;

fn closest() -> ClosestDrone<Kernel> {
    ClosestDrone::new(Kernel::gaussian(20.0).unwrap())
}

#[test]
fn greedy_with_one_drone_picks_the_seed_assignment() {
    let f = forecast(6);
    let models = [drone()];
    let s = starts(&[70.0]);
    let u = closest();
    let problem = Problem::new(&models, &s, &f, 6, &u)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(5);
    let scenarios = PlanningScenarios::draw(&problem, &mut r).unwrap();
    let seed = HeuristicSeed::default()
        .plan_on(&problem, &scenarios, &mut r, &mut NoObserver)
        .unwrap();
    // Budget 1 + T: coasting and the T rendezvous sets, no climb.
    let greedy = Greedy::with_budget(7)
        .plan_on(&problem, &scenarios, &mut r, &mut NoObserver)
        .unwrap();
    assert_eq!(greedy.rendezvous_step(0), seed.rendezvous_step(0));
    assert_eq!(greedy.all_commands(), seed.all_commands());
    let (a, b) = (greedy.expected().mean, seed.expected().mean);
    assert!((a - b).abs() <= SAME_SCENARIOS_REL * b.abs(), "{a} vs {b}");
    assert_eq!(greedy.stats().evaluations, 7);
}

#[test]
fn cross_entropy_reaches_the_grid_optimum_of_a_one_command_problem() {
    let (best, cem, _) = one_command_values();
    assert!(cem >= best * (1.0 - GRID_REL), "CEM {cem} vs grid {best}");
}

#[test]
fn one_command_grid_check_rejects_random_shooting_with_twenty_candidates() {
    let (best, _, rs) = one_command_values();
    assert!(rs < best * (1.0 - GRID_REL), "RS {rs} vs grid {best}");
}

/// One drone 40 m south of the target, horizon 1: the plan is one command `u_0`. On the
/// same 200 scenarios: (the best of a 241 x 241 grid over the admissible disc, the
/// cross-entropy method with 1000 evaluations, random shooting with 20).
fn one_command_values() -> (f64, f64, f64) {
    let f = forecast(1);
    let models = [drone()];
    let s = starts(&[40.0]);
    let u = closest();
    let problem = Problem::new(&models, &s, &f, 1, &u)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(11);
    let scenarios = PlanningScenarios::draw(&problem, &mut r).unwrap();
    let model = problem.model(0);
    let bound = model.speed_limit().command_bound();
    let n = 240;
    let mut best = f64::NEG_INFINITY;
    for a in 0..=n {
        for b in 0..=n {
            let v = Vector2::new(
                bound * (2.0 * a as f64 / n as f64 - 1.0),
                bound * (2.0 * b as f64 / n as f64 - 1.0),
            );
            if v.norm() > bound {
                continue;
            }
            let c = [model.clamped_command(v).unwrap()];
            best = best.max(evaluate_commands(&problem, &scenarios, &c).unwrap().mean);
        }
    }
    let cem = CrossEntropy::with_budget(1000)
        .plan_on(&problem, &scenarios, &mut r, &mut NoObserver)
        .unwrap();
    assert!(cem.stats().evaluations <= 1000);
    let rs = RandomShooting {
        max_evaluations: 20,
    }
    .plan_on(&problem, &scenarios, &mut r, &mut NoObserver)
    .unwrap();
    eprintln!(
        "grid {best}, CEM {}, RS {}",
        cem.expected().mean,
        rs.expected().mean
    );
    (best, cem.expected().mean, rs.expected().mean)
}

#[test]
fn baselines_are_reproducible_admissible_and_within_their_budget() {
    let f = forecast(6);
    let models = [drone()];
    let s = starts(&[20.0, 70.0, 130.0]);
    let u = closest();
    let problem = Problem::new(&models, &s, &f, 6, &u)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap();
    let budget = 300;
    let run = |p: &dyn Fn(&mut ChaCha8Rng) -> planner::Plan<2>| {
        let a = p(&mut ChaCha8Rng::seed_from_u64(9));
        let b = p(&mut ChaCha8Rng::seed_from_u64(9));
        assert_eq!(a, b);
        assert!(a.stats().evaluations <= budget, "{}", a.stats().evaluations);
        assert_admissible(&problem, &a);
        a
    };
    run(&|r| Greedy::with_budget(budget).plan(&problem, r).unwrap());
    run(&|r| {
        RandomShooting {
            max_evaluations: budget,
        }
        .plan(&problem, r)
        .unwrap()
    });
    let cem = run(&|r| CrossEntropy::with_budget(budget).plan(&problem, r).unwrap());
    assert_eq!(cem.stats().evaluations, budget);
}

#[test]
fn baselines_reject_bad_settings() {
    let f = forecast(2);
    let models = [drone()];
    let s = starts(&[20.0]);
    let u = closest();
    let problem = Problem::new(&models, &s, &f, 2, &u).unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(1);
    let bad = |e: planner::Result<planner::Plan<2>>| {
        assert!(
            matches!(e, Err(planner::Error::InvalidSetting { .. })),
            "{e:?}"
        );
    };
    bad(Greedy::with_budget(0).plan(&problem, &mut r));
    bad(RandomShooting { max_evaluations: 0 }.plan(&problem, &mut r));
    bad(CrossEntropy {
        population: 1,
        ..CrossEntropy::default()
    }
    .plan(&problem, &mut r));
    bad(CrossEntropy {
        elite_fraction: 0.0,
        ..CrossEntropy::default()
    }
    .plan(&problem, &mut r));
    bad(CrossEntropy {
        initial_std: f64::NAN,
        ..CrossEntropy::default()
    }
    .plan(&problem, &mut r));
}
