//! Sizes from user data: overflowing or unallocatable buffers are typed errors, never a
//! panic or an abort; settings outside their domain are rejected.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use nalgebra::Vector2;
use planner::{
    Error, EvaluationSettings, HeuristicSeed, HillClimb, HillClimbSettings, NoObserver, Planner,
    PlanningScenarios, Problem, SeedSettings,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use utility::{ClosestDrone, Kernel};

#[test]
fn scenario_offsets_whose_count_overflows_are_too_large() {
    let targets = vec![Vector2::zeros(); 4];
    let err = PlanningScenarios::<2>::from_parts(2, usize::MAX / 2, targets, Some(Vec::new()))
        .unwrap_err();
    assert!(
        matches!(err, Error::TooLarge { count: None, .. }),
        "{err:?}"
    );
}

#[test]
fn more_scenarios_than_the_limit_are_an_invalid_setting() {
    let too_many = EvaluationSettings {
        scenarios: EvaluationSettings::MAX_SCENARIOS + 1,
        drone_noise: true,
    };
    assert!(matches!(
        too_many.validate().unwrap_err(),
        Error::InvalidSetting {
            name: "scenarios",
            ..
        }
    ));
    let limit = EvaluationSettings {
        scenarios: EvaluationSettings::MAX_SCENARIOS,
        drone_noise: true,
    };
    assert!(limit.validate().is_ok());
}

/// 50 drones, T = 2: the seed would enumerate 2^50 assignments (8 PiB of candidate
/// indices) under an unbounded enumeration limit; the reservation fails and is reported.
#[test]
fn an_enumeration_that_cannot_be_allocated_is_too_large() {
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let f = forecast(2);
    let models = [drone()];
    let distances: Vec<f64> = (0..50).map(|i| 10.0 + i as f64).collect();
    let s = starts(&distances);
    let problem = Problem::new(&models, &s, &f, 2, &u)
        .unwrap()
        .with_evaluation(evaluation(2))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    let seed = HeuristicSeed::new(SeedSettings {
        enumeration_limit: usize::MAX,
        ..SeedSettings::default()
    })
    .unwrap();
    let err = seed
        .plan_on(&problem, &scenarios, &mut rng, &mut NoObserver)
        .unwrap_err();
    assert!(
        matches!(
            err,
            Error::TooLarge {
                count: Some(c),
                ..
            } if c == 1usize << 50
        ),
        "{err:?}"
    );
}

#[test]
fn zero_max_iterations_is_an_invalid_setting() {
    let err = HillClimb::new(HillClimbSettings {
        max_iterations: 0,
        ..HillClimbSettings::default()
    })
    .unwrap_err();
    assert!(matches!(
        err,
        Error::InvalidSetting {
            name: "max_iterations",
            ..
        }
    ));
}
