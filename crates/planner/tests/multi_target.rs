//! The seed over (target, step) assignments with several targets (issue 19), against
//! brute force over every assignment evaluated by an independent path; one target is
//! today's plan exactly.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::SAME_SCENARIOS_REL;
use common::*;
use nalgebra::{Matrix4, Vector2, Vector4};
use planner::{
    Error, HeuristicSeed, Planner, PlanningScenarios, Problem, SeedAndClimb, SeedSearch,
    SeedSettings,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, FollowSettings, RendezvousTable};
use track_core::{Forecast, Gaussian, KalmanFilter};
use utility::{ClosestDrone, Combine, Kernel, MultiTarget};

type U = MultiTarget<ClosestDrone>;

/// Target 0: the paper-like one (origin, 6 m/s east); target 1: at (150, -150) m
/// moving 3 m/s north.
fn two_forecasts(t: usize) -> Vec<Forecast<f64, 4>> {
    let b = Gaussian::new(
        Vector4::new(150.0, -150.0, 0.0, 3.0),
        Matrix4::identity() * 4.0,
    )
    .unwrap();
    vec![
        forecast(t),
        KalmanFilter::new(&target_model()).forecast(&b, t).unwrap(),
    ]
}

/// Drones at rest at the given positions (metres).
fn drones_at(points: &[(f64, f64)]) -> Vec<Gaussian<f64, 4>> {
    points
        .iter()
        .map(|&(x, y)| Gaussian::new(Vector4::new(x, y, 0.0, 0.0), Matrix4::identity()).unwrap())
        .collect()
}

/// The expected multi-target utility of drone-major commands by a direct loop: swarm-dyn's
/// mean rollout, the scenario's targets and deviations, `instantaneous_over` per scenario
/// and step (no batch, no engine).
// The step index addresses every drone's path and the scenario's targets at once.
#[allow(clippy::needless_range_loop)]
fn direct_value(
    problem: &Problem<'_, U, 4, 2>,
    scenarios: &PlanningScenarios<2>,
    commands: &[Command<2>],
) -> f64 {
    let (t, nd) = (problem.horizon(), problem.drones());
    let mut paths = vec![vec![Vector2::zeros(); t]; nd];
    for (i, path) in paths.iter_mut().enumerate() {
        problem
            .model(i)
            .position_path_into(
                &problem.starts()[i].mean,
                &commands[i * t..(i + 1) * t],
                path,
            )
            .unwrap();
    }
    let sc = scenarios.scenarios();
    let g = problem.discount();
    let mut total = 0.0;
    for s in 0..sc.len() {
        for h in 0..t {
            let targets: Vec<Vector2<f64>> =
                (0..sc.targets()).map(|k| sc.target_of(k, s, h)).collect();
            let drones: Vec<Vector2<f64>> = (0..nd)
                .map(|i| paths[i][h] + scenarios.offset(s, h, i))
                .collect();
            total += g.weight(h) * problem.utility().instantaneous_over(&targets, &drones);
        }
    }
    total / sc.len() as f64
}

/// Every (target, step) assignment: `(value, [(target, step 1-based)])`, lexicographic
/// over choices `k T + j - 1`, from swarm-dyn's tables computed here per target.
fn brute_force(
    problem: &Problem<'_, U, 4, 2>,
    scenarios: &PlanningScenarios<2>,
) -> Vec<(f64, Vec<(usize, usize)>)> {
    let (t, nd, k) = (problem.horizon(), problem.drones(), problem.targets().len());
    let means: Vec<_> = problem.starts().iter().map(|g| g.mean).collect();
    let tables: Vec<RendezvousTable<2>> = (0..k)
        .map(|target| {
            let points: Vec<Vector2<f64>> = problem.targets()[target]
                .means()
                .take(t)
                .map(|m| Vector2::new(m[0], m[1]))
                .collect();
            let mut table = RendezvousTable::new();
            table
                .compute_into(
                    problem.models(),
                    &means,
                    &points,
                    &FollowSettings::default(),
                )
                .unwrap();
            table
        })
        .collect();
    let c = k * t;
    let mut out = Vec::new();
    for n in 0..c.pow(nd as u32) {
        let mut a = vec![(0, 0); nd];
        let mut r = n;
        for slot in a.iter_mut().rev() {
            *slot = ((r % c) / t, r % t + 1);
            r /= c;
        }
        let mut commands = vec![Command::zero(); nd * t];
        for (i, &(target, j)) in a.iter().enumerate() {
            commands[i * t..(i + 1) * t].copy_from_slice(tables[target].plan(i, j).unwrap());
        }
        out.push((direct_value(problem, scenarios, &commands), a));
    }
    out
}

fn best(all: &[(f64, Vec<(usize, usize)>)]) -> (f64, Vec<(usize, usize)>) {
    all.iter().fold((f64::NEG_INFINITY, vec![]), |acc, (v, a)| {
        if *v > acc.0 { (*v, a.clone()) } else { acc }
    })
}

/// Whether `value` is the optimum `best` to rounding (the test's criterion).
fn is_optimum(value: f64, best: f64) -> bool {
    (value - best).abs() <= SAME_SCENARIOS_REL * best.abs()
}

fn check_seed_is_the_brute_force_optimum(combine: Combine) -> Vec<usize> {
    let t = 3;
    let f = two_forecasts(t);
    let models = [drone()];
    let s = drones_at(&[(0.0, -20.0), (150.0, -110.0), (70.0, -80.0)]);
    let u = MultiTarget::new(ClosestDrone::new(Kernel::gaussian(20.0).unwrap()), combine);
    let problem = Problem::new_multi(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(150))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    assert_eq!(scenarios.targets(), 2);
    let plan = HeuristicSeed::default()
        .plan_on(&problem, &scenarios, &mut rng, &mut planner::NoObserver)
        .unwrap();
    assert_eq!(
        plan.seed_search(),
        Some(SeedSearch::Enumeration { assignments: 216 })
    );
    let all = brute_force(&problem, &scenarios);
    let (best_value, best_assignment) = best(&all);
    let chosen: Vec<(usize, usize)> = (0..3)
        .map(|i| {
            (
                plan.rendezvous_target(i).unwrap(),
                plan.rendezvous_step(i).unwrap(),
            )
        })
        .collect();
    let chosen_value = all.iter().find(|(_, a)| *a == chosen).unwrap().0;
    assert!(
        chosen == best_assignment || is_optimum(chosen_value, best_value),
        "{combine:?}: seed {chosen:?} ({chosen_value}) vs brute force {best_assignment:?} ({best_value})"
    );
    assert!(is_optimum(plan.expected().mean, best_value));
    assert_admissible(&problem, &plan);

    // Negative control: a seed that sends every drone to the first target (today's seed
    // given several targets) is caught by the same criterion on this instance.
    let (first_only, _) = best(
        &all.iter()
            .filter(|(_, a)| a.iter().all(|&(k, _)| k == 0))
            .cloned()
            .collect::<Vec<_>>(),
    );
    assert!(
        !is_optimum(first_only, best_value) && best_value - first_only > 1e-3,
        "{combine:?}: the first-target-only seed ({first_only}) is not told apart from {best_value}"
    );
    chosen.iter().map(|&(k, _)| k).collect()
}

#[test]
fn seed_is_the_brute_force_optimum_over_target_step_assignments_sum() {
    let targets = check_seed_is_the_brute_force_optimum(Combine::Sum);
    assert!(targets.contains(&0) && targets.contains(&1), "{targets:?}");
}

#[test]
fn seed_is_the_brute_force_optimum_over_target_step_assignments_worst() {
    let targets = check_seed_is_the_brute_force_optimum(Combine::Worst);
    assert!(targets.contains(&0) && targets.contains(&1), "{targets:?}");
}

#[test]
fn one_target_gives_todays_plan_exactly() {
    let t = 5;
    let f = forecast(t);
    let models = [drone()];
    let s = starts(&[20.0, 70.0, 130.0]);
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let today = Problem::new(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let multi = Problem::new_multi(&models, &s, std::slice::from_ref(&f), t, &u)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let a = SeedAndClimb::default()
        .plan(&today, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    let b = SeedAndClimb::default()
        .plan(&multi, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    assert_eq!(a.all_commands(), b.all_commands());
    assert_eq!(a.expected().mean.to_bits(), b.expected().mean.to_bits());
    assert_eq!(a.rendezvous_step(2), b.rendezvous_step(2));
    assert_eq!(b.rendezvous_target(0), None);
}

#[test]
fn coordinate_ascent_over_targets_ends_at_a_best_response_for_every_drone() {
    let t = 3;
    let f = two_forecasts(t);
    let models = [drone()];
    let s = drones_at(&[(0.0, -20.0), (150.0, -110.0), (70.0, -80.0)]);
    let u = MultiTarget::new(
        ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        Combine::Sum,
    );
    let problem = Problem::new_multi(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(120))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    let seed = HeuristicSeed::new(SeedSettings {
        enumeration_limit: 10, // 6^3 = 216 > 10
        ..SeedSettings::default()
    })
    .unwrap();
    let plan = seed
        .plan_on(&problem, &scenarios, &mut rng, &mut planner::NoObserver)
        .unwrap();
    assert!(matches!(
        plan.seed_search(),
        Some(SeedSearch::CoordinateAscent { .. })
    ));
    let all = brute_force(&problem, &scenarios);
    let a: Vec<(usize, usize)> = (0..3)
        .map(|i| {
            (
                plan.rendezvous_target(i).unwrap(),
                plan.rendezvous_step(i).unwrap(),
            )
        })
        .collect();
    let value = all.iter().find(|(_, b)| *b == a).unwrap().0;
    assert!(is_optimum(plan.expected().mean, value));
    for (v, b) in &all {
        if a.iter().zip(b).filter(|(x, y)| x != y).count() == 1 {
            assert!(
                *v <= value + SAME_SCENARIOS_REL * value.abs(),
                "{b:?} beats {a:?}"
            );
        }
    }
}

#[test]
fn climb_from_the_multi_target_seed_never_lowers_it() {
    let t = 3;
    let f = two_forecasts(t);
    let models = [drone()];
    let s = drones_at(&[(0.0, -20.0), (150.0, -110.0), (70.0, -80.0)]);
    let u = MultiTarget::new(
        ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        Combine::Worst,
    );
    let problem = Problem::new_multi(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap();
    let plan = SeedAndClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    assert!(plan.expected().mean >= plan.start_value().unwrap().mean);
    assert!(plan.rendezvous_target(0).is_some());
    assert_admissible(&problem, &plan);
}

#[test]
fn several_targets_with_separation_or_no_target_are_typed_errors() {
    let t = 3;
    let f = two_forecasts(t);
    let models = [drone()];
    let s = drones_at(&[(0.0, -20.0), (150.0, -110.0)]);
    let u = MultiTarget::new(
        ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        Combine::Sum,
    );
    assert!(matches!(
        Problem::new_multi(&models, &s, &[], t, &u),
        Err(Error::NoTargets)
    ));
    let short = vec![forecast(t), forecast(2)];
    assert!(matches!(
        Problem::new_multi(&models, &s, &short, t, &u),
        Err(Error::ForecastTooShort {
            forecast: 2,
            horizon: 3
        })
    ));
    let problem = Problem::new_multi(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(20))
        .unwrap()
        .with_separation(5.0)
        .unwrap();
    let err = SeedAndClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap_err();
    assert!(matches!(err, Error::Unsupported(_)), "{err:?}");
}
