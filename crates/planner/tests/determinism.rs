//! Reproducible from a seed; bit-identical at 1 and 2 threads; typed errors for bad
//! problems; no allocation that grows with the candidates evaluated.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use planner::{
    Error, EvaluationSettings, HillClimb, HillClimbSettings, NoObserver, Planner,
    PlanningScenarios, Problem, SeedAndClimb, SeedSearch, SeedSettings,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::ThreadPoolBuilder;
use track_core::Gaussian;
use utility::{ClosestDrone, Kernel, RadiusTiers, TierSettings};

fn large_plan(threads: usize) -> planner::Plan<2> {
    let u = RadiusTiers::new(Kernel::gaussian(25.0).unwrap(), TierSettings::default()).unwrap();
    let t = 8;
    let f = forecast(t);
    let models = [drone()];
    let d: Vec<f64> = (0..6).map(|i| 10.0 + 25.0 * i as f64).collect();
    let s = starts(&d);
    let problem = Problem::new(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let planner = SeedAndClimb {
        seed: SeedSettings {
            enumeration_limit: 100, // 8^6 > 100: coordinate ascent with random starts
            starts: 5,
            ..SeedSettings::default()
        },
        climb: HillClimbSettings {
            max_evaluations: 600,
            ..HillClimbSettings::default()
        },
        ..SeedAndClimb::default()
    };
    let pool = ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        planner
            .plan(&problem, &mut ChaCha8Rng::seed_from_u64(77))
            .unwrap()
    })
}

#[test]
fn one_and_two_threads_give_bit_identical_plans() {
    let one = large_plan(1);
    let two = large_plan(2);
    assert!(matches!(
        one.seed_search(),
        Some(SeedSearch::CoordinateAscent { starts: 5, .. })
    ));
    assert!(one.stats().accepted > 0);
    assert_eq!(one, two);
    assert_eq!(one.expected().mean.to_bits(), two.expected().mean.to_bits());
}

#[test]
fn same_seed_same_plan_other_seed_other_scenarios() {
    let a = large_plan(2);
    let b = large_plan(2);
    assert_eq!(a, b);
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let f = forecast(4);
    let models = [drone()];
    let s = starts(&[10.0, 50.0]);
    let problem = Problem::new(&models, &s, &f, 4, &u)
        .unwrap()
        .with_evaluation(evaluation(50))
        .unwrap();
    let p1 = SeedAndClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let p2 = SeedAndClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(2))
        .unwrap();
    assert_ne!(p1.expected().mean, p2.expected().mean);
}

#[test]
fn bad_problems_are_typed_errors() {
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let f = forecast(4);
    let models = [drone()];
    let s = starts(&[10.0, 50.0]);
    assert_eq!(
        Problem::new(&models, &[], &f, 4, &u).unwrap_err(),
        Error::NoDrones
    );
    assert_eq!(
        Problem::new(&models, &s, &f, 0, &u).unwrap_err(),
        Error::ZeroHorizon
    );
    assert_eq!(
        Problem::new(&models, &s, &f, 5, &u).unwrap_err(),
        Error::ForecastTooShort {
            forecast: 4,
            horizon: 5
        }
    );
    let mut bad = s.clone();
    bad[1] = Gaussian {
        mean: nalgebra::Vector4::new(0.0, f64::NAN, 0.0, 0.0),
        cov: s[1].cov,
    };
    assert!(matches!(
        Problem::new(&models, &bad, &f, 4, &u).unwrap_err(),
        Error::NonFinite { index: 1, .. }
    ));
    let three = [drone(), drone(), drone()];
    assert!(matches!(
        Problem::new(&three, &s, &f, 4, &u).unwrap_err(),
        Error::DimensionMismatch {
            expected: 2,
            found: 3,
            ..
        }
    ));
    let p = Problem::new(&models, &s, &f, 4, &u).unwrap();
    assert!(matches!(
        p.with_evaluation(EvaluationSettings {
            scenarios: 1,
            drone_noise: false
        })
        .unwrap_err(),
        Error::InvalidSetting {
            name: "scenarios",
            ..
        }
    ));
    assert!(matches!(
        p.with_warm_start(&[swarm_dyn::Command::zero(); 3])
            .unwrap_err(),
        Error::DimensionMismatch {
            expected: 8,
            found: 3,
            ..
        }
    ));
    // A command checked against a looser limit than the drone's.
    let loose = swarm_dyn::SpeedLimit::new(10.0, 30.0).unwrap();
    let fast = swarm_dyn::Command::new(&loose, nalgebra::Vector2::new(100.0, 0.0)).unwrap();
    assert!(matches!(
        p.with_warm_start(&[fast; 8]).unwrap_err(),
        Error::Dynamics(_)
    ));
    assert!(matches!(
        HillClimb::new(HillClimbSettings {
            shrink: 1.5,
            ..HillClimbSettings::default()
        })
        .unwrap_err(),
        Error::InvalidSetting { name: "shrink", .. }
    ));
    // Scenarios for another problem.
    let other = Problem::new(&models, &s[..1], &f, 4, &u)
        .unwrap()
        .with_evaluation(evaluation(10))
        .unwrap();
    let sc = PlanningScenarios::draw(&other, &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
    assert!(matches!(
        SeedAndClimb::default()
            .plan_on(&p, &sc, &mut ChaCha8Rng::seed_from_u64(0), &mut NoObserver)
            .unwrap_err(),
        Error::DimensionMismatch { .. }
    ));
}

#[test]
fn allocations_do_not_grow_with_the_candidates_evaluated() {
    let probe = allocation_counter::measure(|| {
        std::hint::black_box(vec![0u8; 64]);
    });
    assert!(probe.count_total >= 1);
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let f = forecast(6);
    let models = [drone()];
    let s = starts(&[20.0, 70.0, 130.0]);
    let problem = Problem::new(&models, &s, &f, 6, &u)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap();
    let scenarios = PlanningScenarios::draw(&problem, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
    let pool = ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let count = |budget: usize| {
        let planner = HillClimb::new(HillClimbSettings {
            max_evaluations: budget,
            initial_step: 0.01,
            min_step: 1e-9,
            ..HillClimbSettings::default()
        })
        .unwrap();
        pool.install(|| {
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            let mut plan = None;
            let info = allocation_counter::measure(|| {
                plan = Some(
                    planner
                        .plan_on(&problem, &scenarios, &mut rng, &mut NoObserver)
                        .unwrap(),
                );
            });
            let plan = plan.unwrap();
            (info.count_total, plan.stats().evaluations)
        })
    };
    let (small, e_small) = count(50);
    let (large, e_large) = count(2000);
    assert!(e_large >= 1500 && e_small <= 60, "{e_small} {e_large}");
    assert_eq!(
        small, large,
        "allocations {small} at {e_small} evaluations, {large} at {e_large}"
    );
}
