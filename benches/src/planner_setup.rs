//! The planner benches' set-up, shared by `benches/planner.rs` (criterion) and the
//! instruction-count driver `src/bin/plan_count.rs` (callgrind), so that both time the
//! same problems.
//!
//! A viscous target (`g = 0.05` 1/s, `q = 0.5` m²/s³, 5 m radar) seen at the origin
//! moving at 6 m/s along p1; drones with `g D = 1`, `Vmax = 30` m/s at rest, the paper's
//! three at 20, 70 and 130 m (or `nd` scattered within 300 m); the tiers utility with a
//! 25 m Gaussian kernel. Constructors panic on a broken set-up: a bench must not run on
//! one.

#![allow(clippy::missing_panics_doc)]

use nalgebra::{DMatrix, DVector, Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use planner::{HillClimbSettings, NoFlyZone, NoFlyZones, SeedAndClimb};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{DroneParams, PlanarDrone, Wind, WindDrift, WindyDrone};
use track_core::{ContinuousModel, Forecast, Gaussian, KalmanFilter, LinearGaussian};
use utility::{Kernel, RadiusTiers, TierSettings};

/// The target's model: viscous motion, a 5 m position radar every second.
pub fn target() -> LinearGaussian<f64, 4, 2> {
    let m = ContinuousModel::viscous(0.05, 0.5).unwrap_or_else(|e| panic!("{e}"));
    let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    LinearGaussian::from_continuous(&m, 1.0, c, Matrix2::identity() * 25.0)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// The target's belief now: at the origin moving at 6 m/s along p1.
pub fn now() -> Gaussian<f64, 4> {
    Gaussian::new(Vector4::new(0.0, 0.0, 6.0, 0.0), Matrix4::identity() * 4.0)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// The target's forecast over `t` steps.
pub fn forecast(t: usize) -> Forecast<f64, 4> {
    KalmanFilter::new(&target())
        .forecast(&now(), t)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// The drones' model: `D = 1` s, `g = 1` 1/s, `Vmax = 30` m/s.
pub fn drone() -> PlanarDrone {
    PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: 1.0,
        vmax: 30.0,
        accel_psd: 0.2,
        fix_std: 2.0,
    })
    .unwrap_or_else(|e| panic!("{e}"))
}

/// `nd` drones at rest: the paper's three at 20, 70, 130 m, or scattered within 300 m.
pub fn starts(nd: usize) -> Vec<Gaussian<f64, 4>> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    (0..nd)
        .map(|i| {
            let p = if nd == 3 {
                Vector2::new(0.0, -[20.0, 70.0, 130.0][i])
            } else {
                Vector2::new(
                    rng.random_range(-300.0..300.0),
                    rng.random_range(-300.0..300.0),
                )
            };
            Gaussian::new(Vector4::new(p.x, p.y, 0.0, 0.0), Matrix4::identity())
                .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect()
}

/// `nd` drones at rest on a spiral around the target's start, drone `i` at bearing
/// `18° i` and `60 + 12 i` m out (neighbours at least 18 m apart): starts a binding
/// separation of 10 m admits (the scattered [`starts`] put two of 20 drones 3.06 m apart).
pub fn ring_starts(nd: usize) -> Vec<Gaussian<f64, 4>> {
    (0..nd)
        .map(|i| {
            let (b, r) = ((18.0 * i as f64).to_radians(), 60.0 + 12.0 * i as f64);
            Gaussian::new(
                Vector4::new(r * b.cos(), r * b.sin(), 0.0, 0.0),
                Matrix4::identity(),
            )
            .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect()
}

/// The numbers of pairs of drones whose closest approach over every instant of the plan's
/// mean paths is within 1 % (or 1 cm) of `separation` (where it binds,
/// `ClosestApproach::binds`) and within 5 % (the seed's stations are `1.05 s` apart),
/// and the smallest closest approach, metres.
pub fn binding_pairs(
    problem: &planner::Problem<'_, RadiusTiers, 4, 2>,
    plan: &planner::Plan<2>,
    separation: f64,
) -> (usize, usize, f64) {
    let t = problem.horizon();
    let states: Vec<Vec<Vector4<f64>>> = (0..problem.drones())
        .map(|i| {
            let start = problem.starts()[i].mean;
            let mut row = vec![start; t + 1];
            problem
                .model(i)
                .mean_path_into(&start, plan.commands(i), &mut row[1..])
                .unwrap_or_else(|e| panic!("{e}"));
            row
        })
        .collect();
    let (mut count, mut near, mut least) = (0, 0, f64::INFINITY);
    for i in 0..states.len() {
        for j in i + 1..states.len() {
            let (r, _) = planner::separation::closest_approach(
                (problem.model(i), &states[i], plan.commands(i)),
                (problem.model(j), &states[j], plan.commands(j)),
                1e-3,
            )
            .unwrap_or_else(|e| panic!("{e}"));
            least = least.min(r.upper);
            if r.upper <= separation + (0.01 * separation).max(0.01) {
                count += 1;
            }
            if r.upper <= 1.05 * separation {
                near += 1;
            }
        }
    }
    (count, near, least)
}

/// The tiers utility with a 25 m Gaussian kernel and default tiers.
pub fn tiers() -> RadiusTiers {
    RadiusTiers::new(
        Kernel::gaussian(25.0).unwrap_or_else(|e| panic!("{e}")),
        TierSettings::default(),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// The whole plan of the large problems: coordinate ascent from 2 starts, then a climb
/// with a budget of 2 evaluations per command.
pub fn large_planner(nd: usize, t: usize) -> SeedAndClimb {
    let mut p = SeedAndClimb::default();
    p.seed.starts = 2;
    p.seed.max_sweeps = 3;
    p.climb = HillClimbSettings {
        max_evaluations: 2 * nd * t,
        batch: 32,
        ..HillClimbSettings::default()
    };
    p
}

/// Issue 18's wind: a 9 m/s mean wind (velocity (-5.4, 7.2) m/s) with 2 m/s gusts of
/// 10 s, the planner's belief of it uncertain (2 m/s on the mean wind, 1 m/s on the gust
/// states: the closed loop's case).
pub fn wind_drift() -> WindDrift<2> {
    let wind = Wind {
        mean: Vector2::new(-5.4, 7.2),
        gust_std: 2.0,
        gust_time: 10.0,
    };
    let windy = WindyDrone::new(drone(), wind).unwrap_or_else(|e| panic!("{e}"));
    let mean = DVector::from_vec(vec![-5.4, 7.2, 0.5, -0.5]);
    let cov = DMatrix::from_diagonal(&DVector::from_vec(vec![4.0, 4.0, 1.0, 1.0]));
    WindDrift::new(&windy, &mean, &cov).unwrap_or_else(|e| panic!("{e}"))
}

/// Issue 15's two zones for the paper's three drones: a wall between the near drone and
/// the others, an L between the middle and the far drone, both crossed by the
/// unconstrained plan's paths.
pub fn two_zones() -> NoFlyZones {
    NoFlyZones::from_zones(vec![
        NoFlyZone::new(
            "wall",
            &[[-40.0, -50.0], [40.0, -50.0], [40.0, -40.0], [-40.0, -40.0]],
        )
        .unwrap_or_else(|e| panic!("{e}")),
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
        .unwrap_or_else(|e| panic!("{e}")),
    ])
    .unwrap_or_else(|e| panic!("{e}"))
}
