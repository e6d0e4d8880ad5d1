//! The information utility (issue 16, point 3) through the planner unchanged: the
//! planner optimises it like any other `utility::Utility`, and its plan beats drones
//! that hover where they start, on the same scenarios (paired).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use planner::{EvaluationSettings, NoObserver, Planner, PlanningScenarios, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{ContinuousModel, Gaussian, KalmanFilter, PaperModel};
use utility::{Discount, Evaluator, InformationUtility, Strategy, radar_only_position_covs};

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
