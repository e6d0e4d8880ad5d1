//! The information utility (issue 16, point 3) through the planner unchanged: the
//! planner optimises it like any other `utility::Utility`, and its plan beats drones
//! that hover where they start, on the same scenarios (paired).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use planner::{
    Beliefs, EvaluationSettings, Models, NoObserver, Planner, PlanningScenarios, Problem,
    RecedingHorizon, RecedingSettings, SeedAndClimb,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{ContinuousModel, Fix, Gaussian, KalmanFilter, PaperModel, SensorFix};
use utility::{
    Discount, Evaluator, InformationUtility, Scratch, StepBatch, Strategy, Utility,
    radar_only_position_covs,
};

/// The range-scaled sensor (σ0 = 1 m, scale 100 m, p = 0.9 inside 200 m) plus the
/// drone's own 1 m² position variance.
fn sensor(drone: &Vector2<f64>, target: &Vector2<f64>) -> (f64, Matrix2<f64>) {
    let d = (target - drone).norm();
    let s = 1.0 + (d / 100.0) * (d / 100.0);
    (
        if d <= 200.0 { 0.9 } else { 0.0 },
        Matrix2::identity() * (s * s + 1.0),
    )
}

#[test]
fn the_planner_optimises_the_information_utility_unchanged() {
    let model =
        PaperModel::position_radar(&ContinuousModel::viscous(0.05, 0.5).unwrap(), 1.0, 15.0)
            .unwrap();
    let now = Gaussian::new(
        Vector4::new(0.0, 0.0, 4.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
    )
    .unwrap();
    let kf = KalmanFilter::new(&model);
    let forecast = kf.forecast(&now, 6).unwrap();
    let covs = radar_only_position_covs(&kf, &now, 6, true).unwrap();
    let utility = InformationUtility::new(&covs, vec![sensor; 3]).unwrap();
    let drone = PlanarDrone::new(DroneParams {
        viscosity: 0.5,
        vmax: 25.0,
        ..DroneParams::default()
    })
    .unwrap();
    let starts = [(0.0, -180.0), (40.0, 230.0), (-150.0, 0.0)]
        .map(|(x, y)| Gaussian::new(Vector4::new(x, y, 0.0, 0.0), Matrix4::identity()).unwrap());
    let problem = Problem::new(
        std::slice::from_ref(&drone),
        &starts,
        &forecast,
        6,
        &utility,
    )
    .unwrap()
    .with_evaluation(EvaluationSettings {
        scenarios: 200,
        drone_noise: true,
    })
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    let plan = SeedAndClimb::default()
        .plan_on(&problem, &scenarios, &mut rng, &mut NoObserver)
        .unwrap();
    // Drones that hover at their starts, on the same scenarios.
    let hover: Vec<Vector2<f64>> = (0..6)
        .flat_map(|_| starts.iter().map(|g| Vector2::new(g.mean[0], g.mean[1])))
        .collect();
    let mut eval = Evaluator::new(scenarios.scenarios());
    let stay = eval
        .expected(&utility, &Strategy::new(&hover, 6).unwrap(), Discount::NONE)
        .unwrap();
    let e = plan.expected();
    assert!(e.mean > 0.0 && e.mean.is_finite());
    assert!(
        e.mean > stay.mean + 4.0 * (e.std_error + stay.std_error),
        "plan {e:?} vs hover {stay:?}"
    );
    // Every drone comes within the sensor's range at the end of the horizon.
    for i in 0..3 {
        let last = *plan.mean_path(i).last().unwrap();
        let target = Vector2::new(
            forecast.marginal(6).unwrap().mean[0],
            forecast.marginal(6).unwrap().mean[1],
        );
        assert!(
            (last - target).norm() < 200.0,
            "drone {i} ends {last} vs {target}"
        );
    }
}

/// The information utility without its looks (`Utility::looks` left at `None`): the
/// planner's generic path, which re-scores every drone for every candidate.
struct Plain<U>(U);

impl<U: Utility<2>> Utility<2> for Plain<U> {
    fn instantaneous(&self, target: &Vector2<f64>, drones: &[Vector2<f64>]) -> f64 {
        self.0.instantaneous(target, drones)
    }
    fn accumulate(
        &self,
        batch: &StepBatch<'_, 2>,
        weight: f64,
        acc: &mut [f64],
        s: &mut Scratch<2>,
    ) {
        self.0.accumulate(batch, weight, acc, s);
    }
}

/// The whole plan (seed and hill-climb) on the incremental looks path equals the plan
/// of the full re-evaluation: the seed's values (the rest summary of the first drones'
/// looks plus the last drone's) and the climb's gains equal the full ones to rounding,
/// so the same assignment is chosen and the same moves are accepted. The obvious wrong implementation (a stale cache) is
/// the negative control of `engine::looks_tests`; here a different plan would show.
#[test]
fn the_information_plan_on_the_looks_path_equals_the_full_reevaluation() {
    let model =
        PaperModel::position_radar(&ContinuousModel::viscous(0.05, 0.5).unwrap(), 1.0, 15.0)
            .unwrap();
    let now = Gaussian::new(
        Vector4::new(0.0, 0.0, 4.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
    )
    .unwrap();
    let kf = KalmanFilter::new(&model);
    let forecast = kf.forecast(&now, 6).unwrap();
    let utility = information_from(&model, &now, 6);
    let plain = Plain(utility.clone());
    let drone = PlanarDrone::new(DroneParams {
        viscosity: 0.5,
        vmax: 25.0,
        ..DroneParams::default()
    })
    .unwrap();
    let starts = [(0.0, -180.0), (40.0, 230.0), (-150.0, 0.0)]
        .map(|(x, y)| Gaussian::new(Vector4::new(x, y, 0.0, 0.0), Matrix4::identity()).unwrap());
    let evaluation = EvaluationSettings {
        scenarios: 100,
        drone_noise: true,
    };
    let models = std::slice::from_ref(&drone);
    let fast = Problem::new(models, &starts, &forecast, 6, &utility)
        .unwrap()
        .with_evaluation(evaluation)
        .unwrap();
    let full = Problem::new(models, &starts, &forecast, 6, &plain)
        .unwrap()
        .with_evaluation(evaluation)
        .unwrap();
    let a = SeedAndClimb::default()
        .plan(&fast, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    let b = SeedAndClimb::default()
        .plan(&full, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    assert_eq!(a.stats().evaluations, b.stats().evaluations);
    for i in 0..3 {
        for (x, y) in a.commands(i).iter().zip(b.commands(i)) {
            assert!(
                (x.value() - y.value()).norm() <= 1e-9,
                "drone {i}: {x:?} vs {y:?}"
            );
        }
    }
    let (ea, eb) = (a.expected(), b.expected());
    assert!(
        (ea.mean - eb.mean).abs() <= 1e-9 * (1.0 + eb.mean.abs()),
        "{ea:?} vs {eb:?}"
    );
}

/// Issue 16's block kernel: the whole plan with the fast logarithm (the default) is
/// the plan with `f64::ln` (`with_libm_ln`, the utility's numbers before the kernel), bit
/// for bit in its commands and with the same evaluations, on four seeds of the
/// scenarios, 200 scenarios each; and the plan of the full re-evaluation (the generic
/// path, libm logarithm) agrees with both to rounding. No negative control here, and
/// the test is weak: this problem's plan is the same on all four seeds and its expected
/// utility comes out equal bit for bit with both logarithms (a one-ulp change of a
/// logarithm is below the ulp of the sum), so only a gross error would show. The
/// kernel's own bit-level oracle and its controls are `utility/tests/info_block.rs`.
#[test]
fn the_information_plan_with_the_fast_logarithm_is_the_libm_plan_on_several_seeds() {
    let model =
        PaperModel::position_radar(&ContinuousModel::viscous(0.05, 0.5).unwrap(), 1.0, 15.0)
            .unwrap();
    let now = Gaussian::new(
        Vector4::new(0.0, 0.0, 4.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
    )
    .unwrap();
    let forecast = KalmanFilter::new(&model).forecast(&now, 6).unwrap();
    let fast_u = information_from(&model, &now, 6);
    let libm_u = fast_u.clone().with_libm_ln();
    let plain_u = Plain(libm_u.clone());
    let drone = PlanarDrone::new(DroneParams {
        viscosity: 0.5,
        vmax: 25.0,
        ..DroneParams::default()
    })
    .unwrap();
    let starts = [(0.0, -180.0), (40.0, 230.0), (-150.0, 0.0)]
        .map(|(x, y)| Gaussian::new(Vector4::new(x, y, 0.0, 0.0), Matrix4::identity()).unwrap());
    let evaluation = EvaluationSettings {
        scenarios: 200,
        drone_noise: true,
    };
    let models = std::slice::from_ref(&drone);
    let fast = Problem::new(models, &starts, &forecast, 6, &fast_u)
        .unwrap()
        .with_evaluation(evaluation)
        .unwrap();
    let libm = Problem::new(models, &starts, &forecast, 6, &libm_u)
        .unwrap()
        .with_evaluation(evaluation)
        .unwrap();
    let plain = Problem::new(models, &starts, &forecast, 6, &plain_u)
        .unwrap()
        .with_evaluation(evaluation)
        .unwrap();
    let bits = |p: &planner::Plan<2>| -> Vec<u64> {
        (0..3)
            .flat_map(|i| p.commands(i).to_vec())
            .flat_map(|c| [c.value()[0].to_bits(), c.value()[1].to_bits()])
            .collect()
    };
    for seed in [3, 5, 11, 12] {
        let plan = |p| {
            SeedAndClimb::default()
                .plan(p, &mut ChaCha8Rng::seed_from_u64(seed))
                .unwrap()
        };
        let (a, b) = (plan(&fast), plan(&libm));
        assert_eq!(bits(&a), bits(&b), "seed {seed}");
        assert_eq!(a.stats().evaluations, b.stats().evaluations, "seed {seed}");
        let (ea, eb) = (a.expected().mean, b.expected().mean);
        assert!(
            (ea - eb).abs() <= 1e-13 * eb.abs(),
            "seed {seed}: {ea} vs {eb}"
        );
        let c = SeedAndClimb::default()
            .plan(&plain, &mut ChaCha8Rng::seed_from_u64(seed))
            .unwrap();
        for (x, y) in bits(&b).iter().zip(&bits(&c)) {
            let (x, y) = (f64::from_bits(*x), f64::from_bits(*y));
            assert!((x - y).abs() <= 1e-9, "seed {seed}: {x} vs {y}");
        }
    }
}

type Look = fn(&Vector2<f64>, &Vector2<f64>) -> (f64, Matrix2<f64>);

/// The information utility from a target belief: the radar-only covariances after it.
fn information_from(
    model: &PaperModel,
    belief: &Gaussian<f64, 4>,
    horizon: usize,
) -> InformationUtility<Look, 2> {
    let kf = KalmanFilter::new(model);
    let covs = radar_only_position_covs(&kf, belief, horizon, true).unwrap();
    InformationUtility::new(&covs, vec![sensor as Look; 3]).unwrap()
}

#[test]
fn a_replan_after_a_fused_step_uses_the_current_covariance() {
    // The radar is poor (15 m) and the prior wide; three precise drone fixes at the
    // first interval shrink the position covariance a lot, so the radar-only covariances
    // from the new belief are far smaller than those from the start: a re-plan that kept
    // the start's (the stale utility) would overrate every drone's gain.
    let model =
        PaperModel::position_radar(&ContinuousModel::viscous(0.05, 0.5).unwrap(), 1.0, 15.0)
            .unwrap();
    let now = Gaussian::new(
        Vector4::new(0.0, 0.0, 4.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(400.0, 400.0, 4.0, 4.0)),
    )
    .unwrap();
    let drone = PlanarDrone::new(DroneParams {
        viscosity: 0.5,
        vmax: 25.0,
        ..DroneParams::default()
    })
    .unwrap();
    let starts: Vec<_> = [(0.0, -80.0), (40.0, 90.0), (-70.0, 0.0)]
        .iter()
        .map(|&(x, y)| Gaussian::new(Vector4::new(x, y, 0.0, 0.0), Matrix4::identity()).unwrap())
        .collect();
    let settings = RecedingSettings {
        horizon: 4,
        evaluation: EvaluationSettings {
            scenarios: 40,
            drone_noise: false,
        },
        ..RecedingSettings::default()
    };
    let start = |refresh: bool| {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let lp = RecedingHorizon::start(
            SeedAndClimb::default(),
            information_from(&model, &now, 4),
            Models {
                target: model.clone(),
                drones: vec![drone.clone()],
            },
            Beliefs {
                target: now,
                drones: starts.clone(),
            },
            settings,
            &mut rng,
        )
        .unwrap();
        let lp = if refresh {
            let model = model.clone();
            lp.with_utility_refresh(move |belief, h| Ok(information_from(&model, belief, h)))
        } else {
            lp
        };
        (lp, rng)
    };
    let radar = Fix::full(Vector2::new(4.0, 1.0));
    let fixes: Vec<SensorFix<f64, 2>> = [(3.0, 0.5), (4.5, -0.5), (3.5, 1.0)]
        .iter()
        .map(|&(x, y)| {
            SensorFix::new(Fix::full(Vector2::new(x, y)), Matrix2::identity() * 2.0).unwrap()
        })
        .collect();
    let own: Vec<Fix<f64, 2>> = starts
        .iter()
        .map(|g| Fix::full(Vector2::new(g.mean[0], g.mean[1])))
        .collect();

    let (mut fresh, mut rng_a) = start(true);
    let (mut stale, mut rng_b) = start(false);
    fresh.step_fused(&radar, &fixes, &own, &mut rng_a).unwrap();
    stale.step_fused(&radar, &fixes, &own, &mut rng_b).unwrap();
    // Both loops hold the same fused belief, far tighter than the start's.
    assert_eq!(fresh.beliefs().target, stale.beliefs().target);
    let belief = fresh.beliefs().target;
    assert!(belief.cov[(0, 0)] < 0.1 * now.cov[(0, 0)]);

    // The oracle: the utility built from the current belief, by hand.
    let want = information_from(&model, &belief, 4);
    let start_utility = information_from(&model, &now, 4);
    let target = Vector2::new(8.0, 0.0);
    let drones = [
        Vector2::new(20.0, 10.0),
        Vector2::new(-30.0, 40.0),
        Vector2::new(60.0, -20.0),
    ];
    for h in 0..4 {
        let oracle = want.gain_at(h, &target, &drones);
        assert_eq!(
            fresh.utility().gain_at(h, &target, &drones),
            oracle,
            "step {h}"
        );
        // Negative control: the stale loop still plans with the start's covariances,
        // and the same equality check rejects them (by far more than rounding).
        let old = stale.utility().gain_at(h, &target, &drones);
        assert_eq!(old, start_utility.gain_at(h, &target, &drones));
        assert!(
            old > oracle + 0.5,
            "step {h}: stale {old}, current {oracle}"
        );
    }
    // And the plans differ: the re-plan optimised the refreshed utility.
    let (a, b) = (fresh.plan().unwrap(), stale.plan().unwrap());
    assert!(a.expected().mean < b.expected().mean);
}
