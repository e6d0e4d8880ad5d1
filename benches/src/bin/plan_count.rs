//! Issue 15: a driver for counting the instructions of the paper-like 3 x 6 whole plan
//! (`benches/benches/planner.rs`, groups `planner/no_fly` and `planner/separation`)
//! under `valgrind --tool=callgrind`, which a loaded machine does not disturb:
//!
//! ```text
//! cargo build -p benches --bin plan_count --profile bench
//! RAYON_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file=/dev/null \
//!     target/release/plan_count <case> <plans>
//! ```
//!
//! Instructions per plan of a case = (count at `2 n` plans - count at `n`) / `n`, so
//! the setup cancels. Cases: `unconstrained`, `separated` (10 m), `two_zones` (the
//! bench's wall and L), `both` (separation 10 m and the two zones: the issue's target
//! case). The problem is the bench's: drones at rest 20, 70, 130 m south of a target
//! at 6 m/s, tiers utility, N = 1000 scenarios, default `SeedAndClimb`. Each run prints
//! the plan's evaluations and accepted moves, so that a change of the work done (not
//! of its cost) shows.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use planner::{EvaluationSettings, NoFlyZone, NoFlyZones, Planner, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{ContinuousModel, Gaussian, KalmanFilter, LinearGaussian};
use utility::{Kernel, RadiusTiers, TierSettings};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let case = args.get(1).map(String::as_str).unwrap_or("both");
    let plans: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10);
    let m = ContinuousModel::viscous(0.05, 0.5).unwrap();
    let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let target = LinearGaussian::from_continuous(&m, 1.0, c, Matrix2::identity() * 25.0).unwrap();
    let now = Gaussian::new(Vector4::new(0.0, 0.0, 6.0, 0.0), Matrix4::identity() * 4.0).unwrap();
    let t = 6;
    let f = KalmanFilter::new(&target).forecast(&now, t).unwrap();
    let models = [PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: 1.0,
        vmax: 30.0,
        accel_psd: 0.2,
        fix_std: 2.0,
    })
    .unwrap()];
    let starts: Vec<Gaussian<f64, 4>> = [20.0, 70.0, 130.0]
        .iter()
        .map(|&y| {
            let p = Vector2::new(0.0, -y);
            Gaussian::new(Vector4::new(p.x, p.y, 0.0, 0.0), Matrix4::identity()).unwrap()
        })
        .collect();
    let u = RadiusTiers::new(Kernel::gaussian(25.0).unwrap(), TierSettings::default()).unwrap();
    let zones = NoFlyZones::from_zones(vec![
        NoFlyZone::new(
            "wall",
            &[[-40.0, -50.0], [40.0, -50.0], [40.0, -40.0], [-40.0, -40.0]],
        )
        .unwrap(),
        NoFlyZone::new(
            "L",
            &[
                [-30.0, -110.0],
                [-30.0, -90.0],
                [30.0, -90.0],
                [30.0, -100.0],
                [-20.0, -100.0],
                [-20.0, -110.0],
            ],
        )
        .unwrap(),
    ])
    .unwrap();
    let base = Problem::new(&models, &starts, &f, t, &u)
        .and_then(|p| {
            p.with_evaluation(EvaluationSettings {
                scenarios: 1000,
                drone_noise: true,
            })
        })
        .unwrap();
    let problem = match case {
        "unconstrained" => base,
        "separated" => base.with_separation(10.0).unwrap(),
        "two_zones" => base.with_no_fly(&zones).unwrap(),
        "both" => base
            .with_no_fly(&zones)
            .and_then(|p| p.with_separation(10.0))
            .unwrap(),
        other => panic!("unknown case {other}: unconstrained, separated, two_zones, both"),
    };
    let planner = SeedAndClimb::default();
    for r in 0..plans {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let plan = black_box(planner.plan(&problem, &mut rng).unwrap());
        if r == 0 {
            let s = plan.stats();
            println!(
                "{case}: evaluations {} (seed {}), iterations {}, accepted {}, zone rejections {}, value {:.6}",
                s.evaluations,
                s.seed_evaluations,
                s.iterations,
                s.accepted,
                s.zone_rejections,
                plan.expected().mean
            );
        }
    }
}
