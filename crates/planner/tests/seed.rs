//! The heuristic seed against brute force over the same assignments.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::SAME_SCENARIOS_REL;
use common::*;
use planner::{HeuristicSeed, Planner, PlanningScenarios, Problem, SeedSearch, SeedSettings};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, FollowSettings, RendezvousTable};
use utility::{ClosestDrone, Kernel, RadiusTiers, TierSettings, Utility};

/// All assignments by an independent path: swarm-dyn's table, utility's whole-horizon
/// evaluator. Returns (value, assignment 1-based) of each, lexicographic order.
fn brute_force<U: Utility<2> + ?Sized>(
    problem: &Problem<'_, U, 4, 2>,
    scenarios: &PlanningScenarios<2>,
) -> Vec<(f64, Vec<usize>)> {
    let (t, nd) = (problem.horizon(), problem.drones());
    let means: Vec<_> = problem.starts().iter().map(|g| g.mean).collect();
    let mut table = RendezvousTable::new();
    table
        .compute_into(
            problem.models(),
            &means,
            &problem.target_means(),
            &FollowSettings::default(),
        )
        .unwrap();
    let mut out = Vec::new();
    for c in 0..t.pow(nd as u32) {
        let mut a = vec![0; nd];
        let mut r = c;
        for slot in a.iter_mut().rev() {
            *slot = r % t + 1;
            r /= t;
        }
        let mut commands = vec![Command::zero(); nd * t];
        for (i, &j) in a.iter().enumerate() {
            commands[i * t..(i + 1) * t].copy_from_slice(table.plan(i, j).unwrap());
        }
        out.push((oracle_value(problem, scenarios, &commands), a));
    }
    out
}

fn check_seed_is_brute_force_optimum<U: Utility<2> + Sync>(
    utility: &U,
    distances: &[f64],
    t: usize,
) {
    let f = forecast(t);
    let models = [drone()];
    let s = starts(distances);
    let problem = Problem::new(&models, &s, &f, t, utility)
        .unwrap()
        .with_evaluation(evaluation(300))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    let plan = HeuristicSeed::default()
        .plan_on(&problem, &scenarios, &mut rng, &mut planner::NoObserver)
        .unwrap();
    let all = brute_force(&problem, &scenarios);
    let (best_value, best) = all.iter().fold((f64::NEG_INFINITY, vec![]), |acc, (v, a)| {
        if *v > acc.0 { (*v, a.clone()) } else { acc }
    });
    assert_eq!(
        plan.seed_search(),
        Some(SeedSearch::Enumeration {
            assignments: t.pow(distances.len() as u32)
        })
    );
    let chosen: Vec<usize> = (0..distances.len())
        .map(|i| plan.rendezvous_step(i).unwrap())
        .collect();
    // The same assignment, unless two are equal to rounding (then either is optimal).
    let chosen_value = all.iter().find(|(_, a)| *a == chosen).unwrap().0;
    assert!(
        chosen == best
            || (chosen_value - best_value).abs() <= SAME_SCENARIOS_REL * best_value.abs(),
        "seed {chosen:?} ({chosen_value}) vs brute force {best:?} ({best_value})"
    );
    assert!((plan.expected().mean - best_value).abs() <= SAME_SCENARIOS_REL * best_value.abs());
    assert_admissible(&problem, &plan);
}

#[test]
fn seed_equals_brute_force_enumeration_for_closest_drone() {
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    check_seed_is_brute_force_optimum(&u, &[20.0, 70.0, 130.0], 6);
}

#[test]
fn seed_equals_brute_force_enumeration_for_radius_tiers_two_drones() {
    let u = RadiusTiers::new(
        Kernel::cauchy(30.0).unwrap(),
        TierSettings {
            inner_cap: 3,
            ..TierSettings::default()
        },
    )
    .unwrap();
    check_seed_is_brute_force_optimum(&u, &[10.0, 90.0], 5);
}

#[test]
fn coordinate_ascent_ends_where_no_single_drone_can_improve_at_the_enumeration_optimum() {
    let u = RadiusTiers::new(Kernel::gaussian(25.0).unwrap(), TierSettings::default()).unwrap();
    let t = 5;
    let f = forecast(t);
    let models = [drone()];
    let s = starts(&[15.0, 50.0, 90.0]);
    let problem = Problem::new(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    let seed = HeuristicSeed::new(SeedSettings {
        enumeration_limit: 10, // 5^3 = 125 > 10: coordinate ascent
        ..SeedSettings::default()
    })
    .unwrap();
    let plan = seed
        .plan_on(&problem, &scenarios, &mut rng, &mut planner::NoObserver)
        .unwrap();
    assert!(matches!(
        plan.seed_search(),
        Some(SeedSearch::CoordinateAscent { starts: 4, .. })
    ));
    let all = brute_force(&problem, &scenarios);
    let a: Vec<usize> = (0..3).map(|i| plan.rendezvous_step(i).unwrap()).collect();
    let value = all.iter().find(|(_, b)| *b == a).unwrap().0;
    let optimum = all
        .iter()
        .map(|(v, _)| *v)
        .fold(f64::NEG_INFINITY, f64::max);
    // On this instance the best response dynamics from the four starts reach the
    // enumeration optimum itself (a gap of 0 to rounding; measured, see the eprintln).
    assert!(
        (value - optimum).abs() <= SAME_SCENARIOS_REL * optimum.abs(),
        "coordinate ascent {value} vs enumeration optimum {optimum}"
    );
    assert!((plan.expected().mean - value).abs() <= SAME_SCENARIOS_REL * value.abs());
    // A best response for every drone (Nash point of the assignment game).
    for (v, b) in &all {
        let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
        if differing == 1 {
            assert!(
                *v <= value + SAME_SCENARIOS_REL * value.abs(),
                "{b:?} beats {a:?}"
            );
        }
    }
    eprintln!("coordinate ascent: {value:.6} vs enumeration optimum {optimum:.6}");
}
