//! The information utility (issue 16, point 3) against a brute-force oracle: per
//! scenario, the explicit full-state covariance recursion (textbook Kalman updates of the
//! 4-state target, one per detected drone fix, over every subset of detections weighted
//! by its probability) on small cases; its negative controls (a utility that ignores the
//! misses, that keeps the first step's covariance, or that forgets the drone's own
//! position uncertainty) must fail the same comparison. Also: the weighted sum with a
//! paper utility, and the typed errors.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::tolerance::INFORMATION_ORACLE;
use nalgebra::{Matrix2, Matrix4, SMatrix, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, KalmanFilter, PaperModel};
use utility::{
    ClosestDrone, Discount, Error, Evaluator, InformationUtility, Kernel, Scenarios, Strategy,
    Utility, WeightedSum, radar_only_position_covs,
};

const H: usize = 3;
const DRONE_VAR: f64 = 4.0;

fn model() -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, 15.0).unwrap()
}

fn present() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(0.0, 0.0, 5.0, 2.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
    )
    .unwrap()
}

/// The range-scaled sensor of the design (σ0 = 1 m, scale 100 m, p = 0.7 inside 150 m),
/// the drone's own position variance `DRONE_VAR` added: `(p, σ(d)² I + 4 I)`.
fn sensor(
    p_detect: f64,
    drone_var: f64,
) -> impl Fn(&Vector2<f64>, &Vector2<f64>) -> (f64, Matrix2<f64>) + Clone {
    move |drone, target| {
        let d = (target - drone).norm();
        let s = 1.0 * (1.0 + (d / 100.0) * (d / 100.0));
        let p = if d <= 150.0 { p_detect } else { 0.0 };
        (p, Matrix2::identity() * (s * s + drone_var))
    }
}

/// Three drones over three steps: one close and following, one at mid range, one out of
/// range at first and then coming in.
fn strategy_positions() -> Vec<Vector2<f64>> {
    let mut out = vec![];
    for h in 0..H {
        let t = (h + 1) as f64;
        out.push(Vector2::new(5.0 * t + 10.0, 2.0 * t - 5.0));
        out.push(Vector2::new(60.0, 80.0));
        out.push(Vector2::new(200.0 - 40.0 * t, 0.0));
    }
    out
}

fn scenarios() -> Scenarios<2> {
    let m = model();
    let kf = KalmanFilter::new(&m);
    let forecast = kf.forecast(&present(), H).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    Scenarios::from_forecast(&forecast, 12, &mut rng)
        .unwrap()
        .with_gaussian_drone_noise(3, 3.0, &mut rng)
        .unwrap()
}

/// The oracle's textbook update `P - P Cᵀ (C P Cᵀ + R)⁻¹ C P` (explicit inverse).
fn textbook_update(p: &Matrix4<f64>, r: &Matrix2<f64>) -> Matrix4<f64> {
    let c = SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let s = c * p * c.transpose() + r;
    let k = p * c.transpose() * s.try_inverse().unwrap();
    let out = (Matrix4::identity() - k * c) * p;
    (out + out.transpose()) * 0.5
}

fn ln_det_pos(p: &Matrix4<f64>) -> f64 {
    let pp = Matrix2::new(p[(0, 0)], p[(0, 1)], p[(1, 0)], p[(1, 1)]);
    pp.determinant().ln()
}

/// The brute-force expected mission gain of each scenario, with the oracle's own
/// radar-only recursion (`T P Tᵀ + Q`, then the textbook radar update) and the sensor
/// `truth`.
fn oracle<Fm: Fn(&Vector2<f64>, &Vector2<f64>) -> (f64, Matrix2<f64>)>(
    sc: &Scenarios<2>,
    positions: &[Vector2<f64>],
    truth: Fm,
    discount: f64,
) -> Vec<f64> {
    let m = model();
    let (t, q, r) = (m.transition(), m.process_cov(), m.obs_cov());
    let mut priors = vec![];
    let mut p = present().cov;
    for _ in 0..H {
        p = t * p * t.transpose() + q;
        p = textbook_update(&p, r);
        priors.push(p);
    }
    (0..sc.len())
        .map(|s| {
            let mut total = 0.0;
            for h in 0..H {
                let target = sc.target(s, h);
                let looks: Vec<(f64, Matrix2<f64>)> = (0..3)
                    .map(|j| truth(&(positions[h * 3 + j] + sc.drone_offset(s, h, j)), &target))
                    .collect();
                let mut expected = 0.0;
                for mask in 0..8usize {
                    let mut prob = 1.0;
                    let mut post = priors[h];
                    for (j, (pj, rj)) in looks.iter().enumerate() {
                        if mask & (1 << j) != 0 {
                            prob *= pj;
                            post = textbook_update(&post, rj);
                        } else {
                            prob *= 1.0 - pj;
                        }
                    }
                    if prob > 0.0 {
                        expected += prob * (ln_det_pos(&priors[h]) - ln_det_pos(&post));
                    }
                }
                total += discount.powi(h as i32) * expected;
            }
            total
        })
        .collect()
}

fn utility_values<U: Utility<2>>(
    u: &U,
    sc: &Scenarios<2>,
    positions: &[Vector2<f64>],
    discount: f64,
) -> Vec<f64> {
    let strategy = Strategy::new(positions, H).unwrap();
    let mut out = vec![0.0; sc.len()];
    Evaluator::new(sc)
        .values_into(u, &strategy, Discount::new(discount).unwrap(), &mut out)
        .unwrap();
    out
}

fn radar_covs() -> Vec<Matrix2<f64>> {
    radar_only_position_covs(&KalmanFilter::new(&model()), &present(), H, true).unwrap()
}

fn worst(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn information_utility_matches_brute_force_covariance_recursion() {
    let sc = scenarios();
    let pos = strategy_positions();
    let u = InformationUtility::new(&radar_covs(), vec![sensor(0.7, DRONE_VAR); 3]).unwrap();
    for discount in [1.0, 0.8] {
        let exact = oracle(&sc, &pos, sensor(0.7, DRONE_VAR), discount);
        let got = utility_values(&u, &sc, &pos, discount);
        assert!(
            exact.iter().all(|&v| v > 0.1),
            "the case has real gains: {exact:?}"
        );
        let w = worst(&got, &exact);
        assert!(w <= INFORMATION_ORACLE, "worst mismatch {w:e}");
    }
    // The per-path mission utility equals the evaluator on scenarios without noise.
    let m = model();
    let kf = KalmanFilter::new(&m);
    let forecast = kf.forecast(&present(), H).unwrap();
    let plain = Scenarios::from_forecast(&forecast, 4, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
    let strategy = Strategy::new(&pos, H).unwrap();
    let values = utility_values(&u, &plain, &pos, 0.9);
    for s in 0..plain.len() {
        let path: Vec<_> = (0..H).map(|h| plain.target(s, h)).collect();
        let m = u
            .mission(&path, &strategy, Discount::new(0.9).unwrap())
            .unwrap();
        assert!((m - values[s]).abs() <= INFORMATION_ORACLE);
    }
}

/// Negative control: a utility that ignores the misses (`p_detect = 1`) is off.
#[test]
fn information_utility_rejects_ignoring_misses() {
    let sc = scenarios();
    let pos = strategy_positions();
    let wrong = InformationUtility::new(&radar_covs(), vec![sensor(1.0, DRONE_VAR); 3]).unwrap();
    let exact = oracle(&sc, &pos, sensor(0.7, DRONE_VAR), 1.0);
    let w = worst(&utility_values(&wrong, &sc, &pos, 1.0), &exact);
    assert!(w > 1e6 * INFORMATION_ORACLE, "{w:e}");
}

/// Negative control: a utility that measures every step against the first step's
/// radar-only covariance (a stale prior) is off.
#[test]
fn information_utility_rejects_a_stale_prior() {
    let sc = scenarios();
    let pos = strategy_positions();
    let covs = radar_covs();
    let stale = vec![covs[0]; H];
    let wrong = InformationUtility::new(&stale, vec![sensor(0.7, DRONE_VAR); 3]).unwrap();
    let exact = oracle(&sc, &pos, sensor(0.7, DRONE_VAR), 1.0);
    let w = worst(&utility_values(&wrong, &sc, &pos, 1.0), &exact);
    assert!(w > 1e6 * INFORMATION_ORACLE, "{w:e}");
}

/// Negative control: a fix model that forgets the drone's own position variance is off.
#[test]
fn information_utility_rejects_forgetting_the_drone_position_cov() {
    let sc = scenarios();
    let pos = strategy_positions();
    let wrong = InformationUtility::new(&radar_covs(), vec![sensor(0.7, 0.0); 3]).unwrap();
    let exact = oracle(&sc, &pos, sensor(0.7, DRONE_VAR), 1.0);
    let w = worst(&utility_values(&wrong, &sc, &pos, 1.0), &exact);
    assert!(w > 1e6 * INFORMATION_ORACLE, "{w:e}");
}

#[test]
fn closer_drones_gain_more_and_out_of_range_drones_nothing() {
    let u = InformationUtility::new(&radar_covs(), vec![sensor(0.7, DRONE_VAR)]).unwrap();
    let target = Vector2::new(0.0, 0.0);
    let gains: Vec<f64> = [0.0, 20.0, 50.0, 100.0, 149.0]
        .iter()
        .map(|&d| u.gain_at(1, &target, &[Vector2::new(d, 0.0)]))
        .collect();
    assert!(gains.windows(2).all(|w| w[0] > w[1]), "{gains:?}");
    assert_eq!(u.gain_at(1, &target, &[Vector2::new(151.0, 0.0)]), 0.0);
    assert_eq!(u.gain_at(1, &target, &[]), 0.0);
}

#[test]
fn weighted_sum_is_the_weighted_sum_of_the_two_utilities() {
    let sc = scenarios();
    let pos = strategy_positions();
    let info = InformationUtility::new(&radar_covs(), vec![sensor(0.7, DRONE_VAR); 3]).unwrap();
    let closest = ClosestDrone::new(Kernel::gaussian(30.0).unwrap());
    let sum = WeightedSum::new(info.clone(), 2.0, closest, 0.5).unwrap();
    let a = utility_values(&info, &sc, &pos, 0.9);
    let b = utility_values(&closest, &sc, &pos, 0.9);
    let c = utility_values(&sum, &sc, &pos, 0.9);
    for s in 0..sc.len() {
        assert!((c[s] - (2.0 * a[s] + 0.5 * b[s])).abs() <= 1e-12 * (1.0 + c[s].abs()));
    }
    assert!(WeightedSum::new(info, f64::NAN, closest, 1.0).is_err());
}

#[test]
fn bad_information_inputs_are_typed_errors() {
    let s = sensor(0.7, DRONE_VAR);
    assert!(matches!(
        InformationUtility::new(&[], vec![s.clone()]),
        Err(Error::Empty { .. })
    ));
    assert!(matches!(
        InformationUtility::new(&radar_covs(), vec![s.clone(); 11]),
        Err(Error::InvalidParameter {
            name: "sensing drones",
            ..
        })
    ));
    let indefinite = Matrix2::new(1.0, 2.0, 2.0, 1.0);
    assert!(matches!(
        InformationUtility::new(&[indefinite], vec![s.clone()]),
        Err(Error::InvalidParameter {
            name: "position covariance",
            ..
        })
    ));
    let nan = Matrix2::new(f64::NAN, 0.0, 0.0, 1.0);
    assert!(matches!(
        InformationUtility::new(&[nan], vec![s.clone()]),
        Err(Error::NonFinite { .. })
    ));
    // A fix model that returns nonsense is reported by the evaluator, not summed.
    let sc = scenarios();
    let pos = strategy_positions();
    let strategy = Strategy::new(&pos, H).unwrap();
    let bad = |_: &Vector2<f64>, _: &Vector2<f64>| (1.5, Matrix2::identity());
    let u = InformationUtility::new(&radar_covs(), vec![bad; 3]).unwrap();
    assert!(matches!(
        Evaluator::new(&sc).expected(&u, &strategy, Discount::NONE),
        Err(Error::NonFinite { .. })
    ));
    // A horizon longer than the covariances given.
    let short = InformationUtility::new(&radar_covs()[..2], vec![s; 3]).unwrap();
    assert!(matches!(
        Evaluator::new(&sc).expected(&short, &strategy, Discount::NONE),
        Err(Error::NonFinite { .. })
    ));
}
