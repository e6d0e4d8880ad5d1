//! The paper's Fig. 3-4 scenario: three drones at different distances from a moving
//! target, horizon T = 6, planned for each of the three utilities; prints each drone's
//! rendezvous step, its closest approach and the expected utility, then runs a short
//! closed loop with lost fixes.
//!
//! Run with `cargo run -p planner --release --example paper_strategies [seed]`.

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use planner::{
    Beliefs, EvaluationSettings, Models, Planner, Problem, RecedingHorizon, RecedingSettings,
    SeedAndClimb,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{ContinuousModel, Fix, Gaussian, KalmanFilter, LinearGaussian};
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Kernel, RadiusTiers, TierSettings, Utility,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2016);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);

    // The target: viscous motion at 6 m/s east, radar every second with 5 m noise.
    let target = ContinuousModel::viscous(0.05, 0.5)?;
    let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let model = LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 25.0)?;
    let now = Gaussian::new(Vector4::new(0.0, 0.0, 6.0, 0.0), Matrix4::identity() * 4.0)?;
    let forecast = KalmanFilter::new(&model).forecast(&now, 6)?;

    let drone = PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: 1.0,
        vmax: 30.0,
        accel_psd: 0.2,
        fix_std: 2.0,
    })?;
    let distances: Vec<f64> = std::env::args()
        .nth(2)
        .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or_else(|| vec![20.0, 70.0, 130.0]);
    let starts: Vec<Gaussian<f64, 4>> = distances
        .iter()
        .map(|&d| Gaussian::new(Vector4::new(0.0, -d, 0.0, 0.0), Matrix4::identity()))
        .collect::<Result<_, _>>()?;
    let kernel = Kernel::gaussian(20.0)?;
    let utilities: [(&str, Box<dyn Utility<2> + Sync>); 3] = [
        (
            "closest drone (eq. 10)",
            Box::new(ClosestDrone::new(kernel)),
        ),
        (
            "radius tiers (eq. 11)",
            Box::new(RadiusTiers::new(
                kernel,
                TierSettings {
                    inner_cap: 3,
                    ..TierSettings::default()
                },
            )?),
        ),
        (
            "area surveillance",
            Box::new(AreaSurveillance::new(kernel, AreaSettings::default())?),
        ),
    ];
    let planner = SeedAndClimb::default();
    let models = [drone.clone()];
    for (name, u) in &utilities {
        let problem = Problem::new(&models, &starts, &forecast, 6, u.as_ref())?
            .with_evaluation(EvaluationSettings::default())?;
        let plan = planner.plan(&problem, &mut rng)?;
        println!(
            "{name}: E[J] = {:.4} ± {:.4} (seed {:.4}), {:?}, {:?}, {} iterations, {} evaluations",
            plan.expected().mean,
            plan.std_error(),
            plan.start_value().map_or(f64::NAN, |e| e.mean),
            plan.seed_search(),
            plan.termination(),
            plan.iterations(),
            plan.stats().evaluations,
        );
        for (i, d) in distances.iter().enumerate() {
            let meet = plan
                .mean_path(i)
                .iter()
                .zip(plan.target_means())
                .position(|(p, q)| (p - q).norm() <= 15.0)
                .map(|h| h + 1);
            let end = plan.mean_path(i)[5];
            println!(
                "  drone {i} at {d:>5.0} m: rendezvous step {:?}, closest approach at step {}, meets at {:?}, end ({:.1}, {:.1}), sigma {:.2} m",
                plan.rendezvous_step(i),
                plan.closest_approach_step(i),
                meet,
                end.x,
                end.y,
                plan.sigma_radii(i)[5],
            );
        }
        let mean_distance: f64 = (0..3)
            .flat_map(|i| plan.mean_path(i).iter().zip(plan.target_means()))
            .map(|(p, q)| (p - q).norm())
            .sum::<f64>()
            / 18.0;
        let within = |r: f64| {
            (0..3)
                .flat_map(|i| plan.mean_path(i).iter().zip(plan.target_means()))
                .filter(|(p, q)| (*p - *q).norm() <= r)
                .count()
        };
        println!(
            "  mean drone-target distance {mean_distance:.1} m; drone-steps within 25 m: {}, within 60 m: {}",
            within(25.0),
            within(60.0)
        );
        println!(
            "  per-step expected utility: {:?}",
            plan.step_utilities()
                .iter()
                .map(|v| (v * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>()
        );
    }

    // A closed loop of 8 intervals with 30 % of the fixes lost.
    let settings = RecedingSettings {
        target_fix_loss: 0.3,
        drone_fix_loss: 0.3,
        evaluation: EvaluationSettings {
            scenarios: 300,
            drone_noise: true,
        },
        ..RecedingSettings::default()
    };
    let u = ClosestDrone::new(kernel);
    let mut loop_ = RecedingHorizon::start(
        SeedAndClimb::default(),
        u,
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
    )?;
    let (mut truth, mut drones): (Vector4<f64>, Vec<Vector4<f64>>) =
        (now.mean, starts.iter().map(|g| g.mean).collect());
    let tq = nalgebra::Cholesky::new(*model.process_cov())
        .map(|c| c.l())
        .unwrap_or_else(Matrix4::zeros);
    for k in 1..=8 {
        let commands = loop_.decision().commands.clone();
        let z = Vector4::from_fn(|_, _| StandardNormal.sample(&mut rng));
        truth = model.transition() * truth + tq * z;
        for (x, u) in drones.iter_mut().zip(&commands) {
            *x = drone.step_mean(x, u)?;
        }
        let noise = |rng: &mut ChaCha8Rng, s: f64| {
            let a: f64 = StandardNormal.sample(&mut *rng);
            let b: f64 = StandardNormal.sample(&mut *rng);
            Vector2::new(s * a, s * b)
        };
        let target_fix = Fix::full(truth.fixed_rows::<2>(0).into_owned() + noise(&mut rng, 5.0));
        let drone_fixes: Vec<Fix<f64, 2>> = drones
            .iter()
            .map(|x| Fix::full(x.fixed_rows::<2>(0).into_owned() + noise(&mut rng, 2.0)))
            .collect();
        let d = loop_.step(&target_fix, &drone_fixes, &mut rng)?;
        let dist: Vec<String> = drones
            .iter()
            .map(|x| {
                format!(
                    "{:.1}",
                    (x.fixed_rows::<2>(0) - truth.fixed_rows::<2>(0)).norm()
                )
            })
            .collect();
        println!(
            "interval {k}: target fix lost {}, drone fixes lost {:?}, distances [{}] m, E[J] {:.3}",
            d.target_fix_lost,
            d.drone_fixes_lost,
            dist.join(", "),
            d.plan.as_ref().map_or(f64::NAN, |p| p.expected().mean)
        );
    }
    Ok(())
}
