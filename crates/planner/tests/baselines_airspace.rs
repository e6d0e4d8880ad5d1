//! The baselines under an airspace (issue 15): greedy, random shooting and the
//! cross-entropy method return only plans that keep out of the no-fly zones and keep the
//! separation at every instant, within their evaluation budget.
//!
//! Oracle: dense sampling of the noise-free paths (400 points per interval, stepped by
//! the same dynamics discretised at `dt / 400` — swarm-dyn's Van Loan discretisation, not
//! the closed forms of `planner::no_fly` / `planner::separation`), tested against the zone
//! as a closed rectangle and the pairwise distances. Sampled points lie on the true path,
//! so the dense minimum distance can only over-estimate the true one: a plan the oracle
//! flags is certainly inadmissible.
//!
//! Negative control: the same baselines planned without the airspace (what they did
//! before, when they ignored it) fail the oracle on the same problem.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{drone, evaluation, forecast};
use nalgebra::{Matrix4, Vector2, Vector4};
use planner::{
    CrossEntropy, Greedy, NoFlyZone, NoFlyZones, NoObserver, Plan, Planner, PlanningScenarios,
    Problem, RandomShooting,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, PlanarDrone};
use track_core::Gaussian;
use utility::{ClosestDrone, Kernel};

/// Sub-steps per interval of the dense oracle.
const DENSE: usize = 400;
/// The horizon.
const T: usize = 6;
/// The separation, metres.
const SEP: f64 = 12.0;
/// The evaluation budget of every baseline.
const BUDGET: usize = 300;
/// The wall between the drones (south) and the target's path (east from the origin), as
/// a closed rectangle `[x0, x1] x [y0, y1]` (the oracle's view) and as a polygon.
const WALL: [f64; 4] = [-40.0, 40.0, -50.0, -40.0];

fn wall() -> NoFlyZones {
    let [x0, x1, y0, y1] = WALL;
    NoFlyZones::from_zones(vec![
        NoFlyZone::new("wall", &[[x0, y0], [x1, y0], [x1, y1], [x0, y1]]).unwrap(),
    ])
    .unwrap()
}

/// Three drones at rest south of the wall, 25 m apart.
fn starts() -> Vec<Gaussian<f64, 4>> {
    [(0.0, -60.0), (20.0, -75.0), (-20.0, -75.0)]
        .iter()
        .map(|&(x, y)| Gaussian::new(Vector4::new(x, y, 0.0, 0.0), Matrix4::identity()).unwrap())
        .collect()
}

fn dense_path(
    model: &PlanarDrone,
    start: &Vector4<f64>,
    commands: &[Command<2>],
) -> Vec<Vector2<f64>> {
    let mut p = *model.params();
    p.interval /= DENSE as f64;
    let fine = PlanarDrone::new(p).unwrap();
    let mut x = *start;
    let mut out = vec![PlanarDrone::position(&x)];
    for c in commands {
        for _ in 0..DENSE {
            x = fine.step_mean(&x, c).unwrap();
            out.push(PlanarDrone::position(&x));
        }
    }
    out
}

/// The oracle's verdict on a plan: (does any drone's dense path enter the wall, the
/// smallest dense distance of any two drones).
fn dense_check(plan: &Plan<2>) -> (bool, f64) {
    let model = drone();
    let s = starts();
    let paths: Vec<_> = (0..plan.drones())
        .map(|i| dense_path(&model, &s[i].mean, plan.commands(i)))
        .collect();
    let [x0, x1, y0, y1] = WALL;
    let enters = paths
        .iter()
        .flatten()
        .any(|p| p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1);
    let mut closest = f64::INFINITY;
    for i in 0..paths.len() {
        for j in i + 1..paths.len() {
            for (p, q) in paths[i].iter().zip(&paths[j]) {
                closest = closest.min((p - q).norm());
            }
        }
    }
    (enters, closest)
}

fn admissible(plan: &Plan<2>) -> bool {
    let (enters, closest) = dense_check(plan);
    !enters && closest >= SEP
}

/// The three baselines at the budget, each from the same seed on the same scenarios,
/// with or without the airspace (wall + separation).
fn plans(airspace: bool, seed: u64) -> Vec<(&'static str, Plan<2>)> {
    let models = [drone()];
    let s = starts();
    let f = forecast(T);
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let zones = wall();
    let mut problem = Problem::new(&models, &s, &f, T, &u)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap();
    if airspace {
        problem = problem
            .with_no_fly(&zones)
            .unwrap()
            .with_separation(SEP)
            .unwrap();
    }
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let sc = PlanningScenarios::draw(&problem, &mut r).unwrap();
    let run =
        |p: &dyn Fn(&mut ChaCha8Rng) -> Plan<2>| p(&mut ChaCha8Rng::seed_from_u64(seed + 100));
    vec![
        (
            "greedy",
            run(&|r| {
                Greedy::with_budget(BUDGET)
                    .plan_on(&problem, &sc, r, &mut NoObserver)
                    .unwrap()
            }),
        ),
        (
            "random shooting",
            run(&|r| {
                RandomShooting {
                    max_evaluations: BUDGET,
                }
                .plan_on(&problem, &sc, r, &mut NoObserver)
                .unwrap()
            }),
        ),
        (
            "cross-entropy",
            run(&|r| {
                CrossEntropy::with_budget(BUDGET)
                    .plan_on(&problem, &sc, r, &mut NoObserver)
                    .unwrap()
            }),
        ),
    ]
}

#[test]
fn every_baseline_plan_keeps_out_of_the_zone_and_keeps_the_separation() {
    for seed in [1, 2] {
        for (name, plan) in plans(true, seed) {
            let (enters, closest) = dense_check(&plan);
            assert!(!enters, "{name} {seed}: a path enters the wall");
            assert!(
                closest >= SEP,
                "{name} {seed}: two drones {closest} m apart < {SEP}"
            );
            assert!(plan.zone_violations().is_empty(), "{name} {seed}");
            assert!(
                plan.stats().evaluations <= BUDGET,
                "{name} {seed}: {} evaluations",
                plan.stats().evaluations
            );
            // The airspace binds: candidates were left out unevaluated.
            assert!(plan.stats().airspace_rejections > 0, "{name} {seed}");
            // And the plan still surveils: some drone within 30 m of the target's mean.
            let near = (0..plan.drones())
                .flat_map(|i| {
                    plan.mean_path(i)
                        .iter()
                        .zip(plan.target_means())
                        .map(|(a, b)| (a - b).norm())
                        .collect::<Vec<_>>()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(near < 30.0, "{name} {seed}: nearest approach {near} m");
        }
    }
}

#[test]
fn negative_control_the_unconstrained_baselines_fail_the_oracle() {
    // What the baselines did before (they ignored the airspace): the same search planned
    // without it breaks the wall or the separation on this problem, so the oracle above
    // can fail.
    for seed in [1, 2] {
        for (name, plan) in plans(false, seed) {
            assert!(
                !admissible(&plan),
                "{name} {seed}: {:?}",
                dense_check(&plan)
            );
        }
    }
}

#[test]
fn a_zone_no_path_touches_leaves_every_baseline_exactly_as_without_it() {
    // A far zone and a separation no plan comes near: every candidate is admissible, so
    // the searches draw and evaluate exactly what they do in open airspace.
    let models = [drone()];
    let s = starts();
    let f = forecast(T);
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let far = NoFlyZones::from_zones(vec![
        NoFlyZone::new(
            "far",
            &[
                [5000.0, 5000.0],
                [5100.0, 5000.0],
                [5100.0, 5100.0],
                [5000.0, 5100.0],
            ],
        )
        .unwrap(),
    ])
    .unwrap();
    let open = Problem::new(&models, &s, &f, T, &u)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap();
    let zoned = open.with_no_fly(&far).unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(4);
    let sc = PlanningScenarios::draw(&open, &mut r).unwrap();
    let both = |p: &dyn Fn(&Problem<'_, ClosestDrone, 4, 2>, &mut ChaCha8Rng) -> Plan<2>| {
        let a = p(&open, &mut ChaCha8Rng::seed_from_u64(8));
        let b = p(&zoned, &mut ChaCha8Rng::seed_from_u64(8));
        assert_eq!(a.all_commands(), b.all_commands());
        assert_eq!(a.expected(), b.expected());
        assert_eq!(b.stats().airspace_rejections, 0);
    };
    both(&|p, r| {
        RandomShooting {
            max_evaluations: 100,
        }
        .plan_on(p, &sc, r, &mut NoObserver)
        .unwrap()
    });
    both(&|p, r| {
        CrossEntropy::with_budget(100)
            .plan_on(p, &sc, r, &mut NoObserver)
            .unwrap()
    });
    both(&|p, r| {
        Greedy::with_budget(100)
            .plan_on(p, &sc, r, &mut NoObserver)
            .unwrap()
    });
}
