//! What the hill-climb's acceptance threshold and budget buy: on the paper-like 3 x 6
//! problem (radius tiers, 1000 scenarios), plans with `acceptance_z` = 0, 1, 2 and with a
//! budget of 200 evaluations, each judged on 20 000 fresh scenarios (out of sample)
//! against the seed, with the paired standard error.
//!
//! Run with `cargo run -p planner --release --example climb_tradeoff [seed]`. The figures
//! quoted in docs/model/planner.md and docs/benchmarks/planner.md come from seed 1.

use std::time::Instant;

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use planner::{
    EvaluationSettings, HeuristicSeed, HillClimbSettings, Plan, Planner, PlanningScenarios,
    Problem, SeedAndClimb,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{ContinuousModel, Gaussian, KalmanFilter, LinearGaussian};
use utility::{Discount, Evaluator, Kernel, RadiusTiers, Strategy, TierSettings};

/// The plan's mean positions, step-major (as `utility::Strategy` wants them).
fn positions(plan: &Plan<2>) -> Vec<Vector2<f64>> {
    let (t, nd) = (plan.horizon(), plan.drones());
    (0..t)
        .flat_map(|h| (0..nd).map(move |i| (h, i)))
        .map(|(h, i)| plan.mean_path(i)[h])
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let t = 6;
    let target = ContinuousModel::viscous(0.05, 0.5)?;
    let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let model = LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 25.0)?;
    let now = Gaussian::new(Vector4::new(0.0, 0.0, 6.0, 0.0), Matrix4::identity() * 4.0)?;
    let forecast = KalmanFilter::new(&model).forecast(&now, t)?;
    let drone = PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: 1.0,
        vmax: 30.0,
        accel_psd: 0.2,
        fix_std: 2.0,
    })?;
    let starts = [20.0, 70.0, 130.0]
        .map(|y| Gaussian::new(Vector4::new(0.0, -y, 0.0, 0.0), Matrix4::identity()));
    let starts = starts.into_iter().collect::<Result<Vec<_>, _>>()?;
    let u = RadiusTiers::new(Kernel::gaussian(25.0)?, TierSettings::default())?;
    let models = [drone];
    let problem = |n| {
        Problem::new(&models, &starts, &forecast, t, &u)?.with_evaluation(EvaluationSettings {
            scenarios: n,
            drone_noise: true,
        })
    };
    let planning = problem(1000)?;
    let judge = problem(20_000)?;
    let fresh = PlanningScenarios::draw(&judge, &mut ChaCha8Rng::seed_from_u64(999))?;
    let mut eval = Evaluator::new(fresh.scenarios());

    let seed_plan =
        HeuristicSeed::default().plan(&planning, &mut ChaCha8Rng::seed_from_u64(seed))?;
    let seed_positions = positions(&seed_plan);
    let seed_strategy = Strategy::new(&seed_positions, t)?;
    println!("seed: in-sample {:.5}", seed_plan.expected().mean);
    println!(
        "climb                      evaluations  time      in-sample   out-of-sample gain over the seed"
    );
    let default = HillClimbSettings::default();
    let variants = [
        (
            "acceptance_z = 0",
            HillClimbSettings {
                acceptance_z: 0.0,
                ..default
            },
        ),
        ("acceptance_z = 1 (default)", default),
        (
            "acceptance_z = 2",
            HillClimbSettings {
                acceptance_z: 2.0,
                ..default
            },
        ),
        (
            "default, budget 200",
            HillClimbSettings {
                max_evaluations: 200,
                ..default
            },
        ),
    ];
    for (name, climb) in variants {
        let planner = SeedAndClimb {
            climb,
            ..SeedAndClimb::default()
        };
        let clock = Instant::now();
        let plan = planner.plan(&planning, &mut ChaCha8Rng::seed_from_u64(seed))?;
        let elapsed = clock.elapsed();
        let p = positions(&plan);
        let gain =
            eval.paired_difference(&u, &Strategy::new(&p, t)?, &seed_strategy, Discount::NONE)?;
        println!(
            "{name:<26} {:>11}  {:>6.1} ms  {:.5}     {:.4} ± {:.4}",
            plan.stats().evaluations,
            elapsed.as_secs_f64() * 1e3,
            plan.expected().mean,
            gain.difference.mean,
            gain.difference.std_error,
        );
    }
    Ok(())
}
