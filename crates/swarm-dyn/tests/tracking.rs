//! Drone tracking with the command as input: against a hand-written dense Kalman filter,
//! with lost fixes, and consistent by NEES over seeded flights.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a failure is a test failure

mod common;

use common::paper_drone;
use common::tolerance::{FEW_FLOPS_ABS, FILTER_REL};
use nalgebra::{Matrix2, Matrix4, Matrix4x2, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, DroneTracker, Error};
use track_core::{Fix, Gaussian, chi_square_interval, nees};

/// The textbook Kalman step with input (explicit inverse: fine for an oracle).
fn dense_step(
    e: &Matrix4<f64>,
    f: &Matrix4x2<f64>,
    q: &Matrix4<f64>,
    r: &Matrix2<f64>,
    state: &Gaussian<f64, 4>,
    u: &Vector2<f64>,
    y: Option<Vector2<f64>>,
) -> Gaussian<f64, 4> {
    let m = e * state.mean + f * u;
    let p = e * state.cov * e.transpose() + q;
    let Some(y) = y else {
        return Gaussian { mean: m, cov: p };
    };
    let g = nalgebra::Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let s = g * p * g.transpose() + r;
    let k = p * g.transpose() * s.try_inverse().unwrap();
    Gaussian {
        mean: m + k * (y - g * m),
        cov: (Matrix4::identity() - k * g) * p,
    }
}

fn commands(drone: &swarm_dyn::PlanarDrone, n: usize) -> Vec<Command<2>> {
    (0..n)
        .map(|k| {
            drone
                .clamped_command(Vector2::new((k as f64 * 0.4).cos(), (k as f64 * 0.3).sin()) * 5.0)
                .unwrap()
        })
        .collect()
}

#[test]
fn tracker_equals_a_dense_kalman_filter_with_input_and_lost_fixes() {
    let drone = paper_drone();
    let tracker = DroneTracker::new(&drone);
    let prior =
        Gaussian::new(Vector4::new(0.0, 0.0, 1.0, 0.0), Matrix4::identity() * 25.0).unwrap();
    let cmds = commands(&drone, 30);
    let flight = drone
        .simulate(&prior, &cmds, &mut ChaCha8Rng::seed_from_u64(8))
        .unwrap();
    let fixes: Vec<Fix<f64, 2>> = flight
        .fixes
        .iter()
        .enumerate()
        .map(|(k, y)| if k % 4 == 3 { Fix::missing() } else { *y })
        .collect();
    let filtered = tracker.filter(&prior, &cmds, &fixes).unwrap();
    let r = Matrix2::identity() * drone.params().fix_std.powi(2);
    let mut oracle = prior;
    for k in 0..30 {
        let y = (k % 4 != 3).then(|| *flight.fixes[k].value());
        oracle = dense_step(
            drone.transition(),
            drone.input_matrix(),
            drone.process_cov(),
            &r,
            &oracle,
            cmds[k].value(),
            y,
        );
        // In this seeded run |mean| <= 76 m, so the mean bound is at most 7.7e-10 m: tighter
        // than the 1e-9 m absolute bound it replaced.
        let mean_tol = FILTER_REL * (1.0 + oracle.mean.amax());
        assert!(
            mean_tol < 1e-9,
            "step {k}: the bound would be looser than before"
        );
        let cov_tol = FILTER_REL * (1.0 + oracle.cov.amax());
        assert!(
            (filtered[k].mean - oracle.mean).amax() < mean_tol,
            "step {k}"
        );
        assert!((filtered[k].cov - oracle.cov).amax() < cov_tol, "step {k}");
    }
}

#[test]
fn lost_fix_returns_the_prediction_and_a_partial_fix_updates_one_axis() {
    let drone = paper_drone();
    let tracker = DroneTracker::new(&drone);
    let state = Gaussian::new(Vector4::new(1.0, 2.0, 3.0, 4.0), Matrix4::identity() * 4.0).unwrap();
    let u = drone.command(Vector2::new(2.0, -1.0)).unwrap();
    let predicted = tracker.predict(&state, &u).unwrap();
    let lost = tracker.update(&predicted, &Fix::missing()).unwrap();
    assert_eq!(lost.posterior, predicted);
    assert_eq!(lost.observed, 0);
    let half = tracker
        .step(&state, &u, &Fix::partial([Some(10.0), None]))
        .unwrap();
    assert_eq!(half.observed, 1);
    assert!(half.posterior.cov[(0, 0)] < predicted.cov[(0, 0)]);
    assert!((half.posterior.cov[(1, 1)] - predicted.cov[(1, 1)]).abs() < FEW_FLOPS_ABS);
}

#[test]
fn tracker_refuses_a_command_of_a_looser_limit_and_mismatched_lengths() {
    let drone = paper_drone();
    let tracker = DroneTracker::new(&drone);
    let state = Gaussian::new(Vector4::zeros(), Matrix4::identity()).unwrap();
    let loose = swarm_dyn::SpeedLimit::new(10.0, 100.0).unwrap();
    let u = Command::new(&loose, Vector2::new(50.0, 0.0)).unwrap();
    assert!(matches!(
        tracker.predict(&state, &u),
        Err(Error::InadmissibleCommand { .. })
    ));
    let cmds = commands(&drone, 3);
    assert!(matches!(
        tracker.filter(&state, &cmds, &[Fix::missing(); 2]),
        Err(Error::DimensionMismatch { .. })
    ));
    let bad = Fix::full(Vector2::new(f64::NAN, 0.0));
    assert!(matches!(tracker.update(&state, &bad), Err(Error::Track(_))));
}

/// The tracker is consistent: the NEES of the final state over `runs` seeded flights
/// averages to the state dimension. For a consistent filter each run's NEES is χ²(4)
/// (Bar-Shalom, Li & Kirubarajan 2001, §5.4.2) and the runs are independent (disjoint
/// draws of one seeded stream), so `runs · mean NEES ~ χ²(4 runs) = χ²(1200)`; the
/// two-sided 99.9% interval of [`chi_square_interval`], `[χ²_{5e-4}(1200), χ²_{1-5e-4}(1200)]
/// / 300 = [3.48, 4.56]`, fails a correct filter with probability 1e-3.
#[test]
fn tracker_nees_is_chi_square_over_seeded_flights() {
    let drone = paper_drone();
    let tracker = DroneTracker::new(&drone);
    let prior =
        Gaussian::new(Vector4::new(0.0, 0.0, 2.0, -1.0), Matrix4::identity() * 9.0).unwrap();
    let cmds = commands(&drone, 25);
    let runs = 300;
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut total = 0.0;
    for _ in 0..runs {
        let flight = drone.simulate(&prior, &cmds, &mut rng).unwrap();
        let fixes: Vec<Fix<f64, 2>> = flight
            .fixes
            .iter()
            .enumerate()
            .map(|(k, y)| if k % 5 == 2 { Fix::missing() } else { *y })
            .collect();
        let est = tracker.filter(&prior, &cmds, &fixes).unwrap();
        total += nees(&est[24], &flight.states[24]).unwrap();
    }
    let (lo, hi) = chi_square_interval(4.0, runs, 0.999).unwrap();
    let mean = total / runs as f64;
    assert!(
        mean >= lo && mean <= hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
}
