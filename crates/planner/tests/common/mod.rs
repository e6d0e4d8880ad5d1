//! Shared test helpers: the paper-like scenario and independent oracles.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // test helpers

pub mod tolerance;

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use planner::{EvaluationSettings, Plan, PlanningScenarios, Problem};
use swarm_dyn::{Command, DroneParams, PlanarDrone};
use track_core::{ContinuousModel, Forecast, Gaussian, KalmanFilter, LinearGaussian, PaperModel};
use utility::{Discount, Evaluator, Position, Strategy, Utility};

/// The target of the paper-like scenario: viscous motion, 6 m/s east, radar every 1 s
/// with 5 m noise.
pub fn target_model() -> PaperModel {
    let target = ContinuousModel::viscous(0.05, 0.5).unwrap();
    let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 25.0).unwrap()
}

pub fn target_now() -> Gaussian<f64, 4> {
    Gaussian::new(Vector4::new(0.0, 0.0, 6.0, 0.0), Matrix4::identity() * 4.0).unwrap()
}

pub fn forecast(horizon: usize) -> Forecast<f64, 4> {
    KalmanFilter::new(&target_model())
        .forecast(&target_now(), horizon)
        .unwrap()
}

/// A fast drone: g = 1 1/s, Vmax = 30 m/s (command bound 30 m/s²).
pub fn drone() -> PlanarDrone {
    PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: 1.0,
        vmax: 30.0,
        accel_psd: 0.2,
        fix_std: 2.0,
    })
    .unwrap()
}

/// Drones at rest `distances` metres south of the target.
pub fn starts(distances: &[f64]) -> Vec<Gaussian<f64, 4>> {
    distances
        .iter()
        .map(|&d| Gaussian::new(Vector4::new(0.0, -d, 0.0, 0.0), Matrix4::identity()).unwrap())
        .collect()
}

pub fn evaluation(scenarios: usize) -> EvaluationSettings {
    EvaluationSettings {
        scenarios,
        drone_noise: true,
    }
}

/// The expected utility of drone-major commands by an independent path: swarm-dyn's
/// rollout and utility's whole-horizon `Evaluator` on the same scenarios.
pub fn oracle_value<U: Utility<2> + ?Sized>(
    problem: &Problem<'_, U, 4, 2>,
    scenarios: &PlanningScenarios<2>,
    commands: &[Command<2>],
) -> f64 {
    let (t, nd) = (problem.horizon(), problem.drones());
    let mut positions = vec![Position::<2>::zeros(); t * nd];
    for i in 0..nd {
        let mut path = vec![Vector2::zeros(); t];
        problem
            .model(i)
            .position_path_into(
                &problem.starts()[i].mean,
                &commands[i * t..(i + 1) * t],
                &mut path,
            )
            .unwrap();
        for h in 0..t {
            positions[h * nd + i] = path[h];
        }
    }
    let full = scenarios.full_horizon().unwrap();
    let strategy = Strategy::new(&positions, t).unwrap();
    Evaluator::new(&full)
        .mean(problem.utility(), &strategy, problem.discount())
        .unwrap()
}

/// Every command admissible for its drone and the mean speed never above Vmax at any
/// instant of any interval (the exact per-interval maximum).
pub fn assert_admissible<U: Utility<2> + ?Sized>(problem: &Problem<'_, U, 4, 2>, plan: &Plan<2>) {
    for i in 0..plan.drones() {
        let model = problem.model(i);
        model.check_commands(plan.commands(i)).unwrap();
        let bound = model.speed_limit().command_bound();
        let mut x = problem.starts()[i].mean;
        for u in plan.commands(i) {
            assert!(u.norm() <= bound, "|u| = {} > g Vmax = {bound}", u.norm());
            let v = PlanarDrone::velocity(&x);
            let vmax = model.speed_limit().vmax();
            assert!(
                model.max_speed_over_interval(&v, u.value()) <= vmax * (1.0 + 1e-12),
                "speed above Vmax"
            );
            x = model.step_mean(&x, u).unwrap();
        }
    }
}

pub fn no_discount() -> Discount {
    Discount::NONE
}

/// A utility that hides the decomposition of the one it wraps (no `separable`): the
/// planner must take its generic path.
pub struct Opaque<U>(pub U);

impl<U: Utility<2>> Utility<2> for Opaque<U> {
    fn instantaneous(&self, target: &Position<2>, drones: &[Position<2>]) -> f64 {
        self.0.instantaneous(target, drones)
    }
    fn accumulate(
        &self,
        batch: &utility::StepBatch<'_, 2>,
        weight: f64,
        acc: &mut [f64],
        scratch: &mut utility::Scratch<2>,
    ) {
        self.0.accumulate(batch, weight, acc, scratch);
    }
}

/// The radius tiers (Gaussian kernel, 25 m, default tiers) and the area utility with
/// logistic edges of 3 m (Cauchy kernel, 40 m) that the path-agreement tests plan with.
pub fn tiers_and_logistic_area() -> (
    utility::RadiusTiers<utility::Kernel>,
    utility::AreaSurveillance<utility::Kernel>,
) {
    use utility::{AreaSettings, AreaSurveillance, Edge, Kernel, RadiusTiers, TierSettings};
    let tiers = RadiusTiers::new(Kernel::gaussian(25.0).unwrap(), TierSettings::default()).unwrap();
    let area = AreaSurveillance::new(
        Kernel::cauchy(40.0).unwrap(),
        AreaSettings {
            edge: Edge::logistic(3.0).unwrap(),
            ..AreaSettings::default()
        },
    )
    .unwrap();
    (tiers, area)
}

/// The default planner with the seed forced to coordinate ascent (enumeration limit 1).
pub fn coordinate_ascent_planner() -> planner::SeedAndClimb {
    planner::SeedAndClimb {
        seed: planner::SeedSettings {
            enumeration_limit: 1,
            ..planner::SeedSettings::default()
        },
        ..planner::SeedAndClimb::default()
    }
}
