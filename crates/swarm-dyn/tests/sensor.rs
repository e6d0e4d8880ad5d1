//! The drone-borne sensor (issue 16, point 1): the range-scaled model against its closed
//! form, the reported fix's covariance `R_rel + P_d` against a Monte Carlo of the
//! physical process (relative measurement plus the drone's own navigation error), the
//! detection rate, the trait's pluggability and the typed errors of bad parameters.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::{FEW_FLOPS_ABS, ONE_ULP};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};
use swarm_dyn::{DroneSensor, Error, RangeSensor, SensorResponse};

fn sensor() -> RangeSensor {
    RangeSensor::new(1.0, 100.0, 0.8, 300.0).unwrap()
}

#[test]
fn range_sensor_std_matches_closed_form() {
    let s = RangeSensor::new(1.5, 80.0, 0.7, 250.0).unwrap();
    let drone = Vector2::new(10.0, -20.0);
    for d in [0.0, 1.0, 40.0, 80.0, 160.0, 249.0, 250.0] {
        let target = drone + Vector2::new(0.6 * d, 0.8 * d);
        let r: SensorResponse<2> = s.response(&drone, &target);
        let sigma = 1.5 * (1.0 + (d / 80.0) * (d / 80.0));
        let expect = Matrix2::identity() * sigma * sigma;
        assert!(
            (r.relative_cov - expect).abs().max() <= FEW_FLOPS_ABS * (1.0 + sigma * sigma),
            "d = {d}: {} vs {expect}",
            r.relative_cov
        );
        assert_eq!(r.p_detect, 0.7, "inside max_range (d = {d})");
        assert!((s.std_at(d) - sigma).abs() <= ONE_ULP * (1.0 + sigma));
    }
    // Just beyond the maximum range: nothing.
    let far = drone + Vector2::new(250.0 + 1e-9, 0.0);
    assert_eq!(s.response(&drone, &far).p_detect, 0.0);
}

#[test]
fn fix_cov_adds_the_drone_position_covariance() {
    let s = sensor();
    let pd = Matrix2::new(4.0, 1.0, 1.0, 2.0);
    let drone = Vector2::new(0.0, 0.0);
    let target = Vector2::new(30.0, 40.0); // d = 50, σ = 1.25
    let cov = s.fix_cov(&drone, &pd, &target);
    let expect = Matrix2::identity() * 1.5625 + pd;
    assert!((cov - expect).abs().max() <= FEW_FLOPS_ABS);
}

/// The reported fix `y = p̂_d + z` of the physical process (a drone whose navigation
/// estimate is off by `η ~ N(0, P_d)`, a relative measurement with noise
/// `N(0, R_rel)`): its error `y - p_t` over `N = 4000` independent looks has the
/// covariance the trait states, `R_rel + P_d`.
///
/// Two checks, each at family level 1e-3: the summed NEES `Σ εᵀ Σ⁻¹ ε` inside the
/// two-sided chi-square(2N) interval, and each of the 3 distinct entries of the sample
/// covariance within `z` standard errors of `Σ_ij`, with `SE² = (Σ_ii Σ_jj + Σ_ij²) / N`
/// (the variance of a sample covariance of Gaussian data) and `z` the normal quantile
/// at `1e-3 / 6` (Bonferroni over 3 two-sided tests).
///
/// Power against the control below (the fix's covariance without `P_d`): the expected
/// NEES per look is then `tr(R_rel⁻¹ Σ) = 2 + tr(P_d)/σ² = 5.84` against 2, a
/// shift of `(5.84 - 2) · 4000 / sqrt(2 · 8000) ≈ 121` standard deviations of the
/// chi-square: power 1 to any printed precision.
fn fix_error_nees(use_drone_cov: bool, seed: u64) -> (f64, f64, f64, [f64; 3], Matrix2<f64>) {
    let s = sensor();
    let pd = Matrix2::new(4.0, 1.0, 1.0, 2.0);
    let pd_sqrt = pd.cholesky().unwrap().l();
    let drone = Vector2::new(100.0, 200.0);
    let target = Vector2::new(130.0, 240.0); // d = 50 m
    let truth = s.fix_cov(&drone, &pd, &target);
    let stated = if use_drone_cov {
        truth
    } else {
        s.response(&drone, &target).relative_cov
    };
    let stated_inv = stated.try_inverse().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = 4000usize;
    let mut nees = 0.0;
    let mut sum = SMatrix::<f64, 2, 2>::zeros();
    let mut looks = 0usize;
    while looks < n {
        let eta = pd_sqrt * Vector2::new(normal(&mut rng), normal(&mut rng));
        let estimate = drone + eta;
        let Some(fix) = s
            .simulate(&drone, &estimate, &pd, &target, &mut rng)
            .unwrap()
        else {
            continue;
        };
        let e: SVector<f64, 2> = fix.fix().value() - target;
        nees += (e.transpose() * stated_inv * e)[(0, 0)];
        sum += e * e.transpose();
        looks += 1;
    }
    let chi = ChiSquared::new(2.0 * n as f64).unwrap();
    let (lo, hi) = (chi.inverse_cdf(0.5e-3), chi.inverse_cdf(1.0 - 0.5e-3));
    let sample = sum / n as f64;
    let z = Normal::standard().inverse_cdf(1.0 - 1e-3 / 6.0);
    let entries = [(0, 0), (0, 1), (1, 1)].map(|(i, j)| {
        let se = ((truth[(i, i)] * truth[(j, j)] + truth[(i, j)].powi(2)) / n as f64).sqrt();
        (sample[(i, j)] - truth[(i, j)]).abs() / (z * se)
    });
    (nees, lo, hi, entries, sample)
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    use rand::distr::Distribution;
    rand_distr::StandardNormal.sample(rng)
}

#[test]
fn fix_error_covariance_matches_relative_plus_drone_cov() {
    let (nees, lo, hi, entries, sample) = fix_error_nees(true, 11);
    assert!(lo <= nees && nees <= hi, "NEES {nees} outside [{lo}, {hi}]");
    assert!(
        entries.iter().all(|&r| r <= 1.0),
        "sample covariance {sample}: entries at {entries:?} of their bounds"
    );
}

/// The negative control of the test above: a fix covariance that forgets the drone's own
/// position uncertainty (`R_rel` only) is rejected by the same NEES bound.
#[test]
fn fix_error_covariance_rejects_relative_cov_only() {
    let (nees, lo, hi, _, _) = fix_error_nees(false, 11);
    assert!(
        !(lo <= nees && nees <= hi),
        "NEES {nees} inside [{lo}, {hi}]"
    );
}

/// The detection rate inside the range is `p_detect`: over 20 000 looks the detected
/// fraction is within `z = 3.29` (two-sided 1e-3) binomial standard errors
/// `sqrt(p (1 - p) / N) = 0.0028`; beyond the range nothing is ever detected. Power
/// against a rate off by 0.02 (7 standard errors): above 0.99.
#[test]
fn detection_rate_matches_p_detect_inside_range_and_is_zero_beyond() {
    let s = sensor();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let drone = Vector2::zeros();
    let pd = Matrix2::identity();
    let n = 20_000;
    let near = Vector2::new(200.0, 0.0);
    let hits = (0..n)
        .filter(|_| {
            s.simulate(&drone, &drone, &pd, &near, &mut rng)
                .unwrap()
                .is_some()
        })
        .count();
    let rate = hits as f64 / n as f64;
    let se = (0.8f64 * 0.2 / n as f64).sqrt();
    assert!((rate - 0.8).abs() <= 3.29 * se, "rate {rate}");
    let far = Vector2::new(300.5, 0.0);
    assert!((0..1000).all(|_| {
        s.simulate(&drone, &drone, &pd, &far, &mut rng)
            .unwrap()
            .is_none()
    }));
}

#[test]
fn simulated_fix_reports_the_covariance_at_its_estimate_and_measurement() {
    let s = RangeSensor::new(1.0, 100.0, 1.0, 300.0).unwrap();
    let pd = Matrix2::new(3.0, 0.5, 0.5, 1.0);
    let drone = Vector2::new(0.0, 0.0);
    let estimate = Vector2::new(1.0, -1.0);
    let target = Vector2::new(80.0, 60.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let fix = s
        .simulate(&drone, &estimate, &pd, &target, &mut rng)
        .unwrap()
        .unwrap();
    let expect = s.fix_cov(&estimate, &pd, fix.fix().value());
    assert_eq!(*fix.cov(), expect);
    // Reproducible: the same seed gives the same fix, bit for bit.
    let mut again = ChaCha8Rng::seed_from_u64(3);
    let fix2 = s
        .simulate(&drone, &estimate, &pd, &target, &mut again)
        .unwrap()
        .unwrap();
    assert_eq!(fix, fix2);
}

/// A camera with a 90° field of view looking along +p1: the trait's provided methods
/// work for a sensor of the user's own.
struct Camera;

impl DroneSensor<2> for Camera {
    fn response(&self, drone: &Vector2<f64>, target: &Vector2<f64>) -> SensorResponse<2> {
        let rel = target - drone;
        let in_view = rel.x > 0.0 && rel.y.abs() <= rel.x;
        SensorResponse {
            p_detect: if in_view { 1.0 } else { 0.0 },
            relative_cov: Matrix2::identity() * 0.25,
        }
    }
}

#[test]
fn a_user_sensor_plugs_into_the_trait() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let drone = Vector2::zeros();
    let pd = Matrix2::identity();
    let ahead = Vector2::new(10.0, 2.0);
    let behind = Vector2::new(-10.0, 0.0);
    let boxed: Box<dyn DroneSensor<2>> = Box::new(Camera);
    assert_eq!(boxed.response(&drone, &ahead).p_detect, 1.0);
    let fix = Camera
        .simulate(&drone, &drone, &pd, &ahead, &mut rng)
        .unwrap()
        .unwrap();
    assert_eq!(*fix.cov(), Matrix2::identity() * 1.25);
    assert!(
        <&Camera as DroneSensor<2>>::simulate(&&Camera, &drone, &drone, &pd, &behind, &mut rng)
            .unwrap()
            .is_none()
    );
}

#[test]
fn bad_sensor_parameters_are_typed_errors() {
    let ok = [1.0, 100.0, 0.5, 300.0];
    let names = ["range_std0", "range_scale", "p_detect", "max_range"];
    let bad: [&[f64]; 4] = [
        &[0.0, -1.0, f64::NAN, f64::INFINITY],
        &[0.0, -1.0, f64::NAN, f64::INFINITY],
        &[-0.1, 1.1, f64::NAN, f64::INFINITY, -f64::INFINITY],
        &[0.0, -1.0, f64::NAN, f64::INFINITY],
    ];
    for (i, values) in bad.iter().enumerate() {
        for &v in *values {
            let mut p = ok;
            p[i] = v;
            match RangeSensor::new(p[0], p[1], p[2], p[3]) {
                Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, names[i]),
                other => panic!("{} = {v}: {other:?}", names[i]),
            }
        }
    }
    // The edges of p_detect's domain are accepted.
    assert!(RangeSensor::new(1.0, 100.0, 0.0, 300.0).is_ok());
    assert!(RangeSensor::new(1.0, 100.0, 1.0, 300.0).is_ok());
}

#[test]
fn non_finite_simulation_inputs_are_typed_errors() {
    let s = sensor();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let ok = Vector2::new(1.0, 2.0);
    let nan = Vector2::new(f64::NAN, 0.0);
    let pd = Matrix2::identity();
    for (d, e, t) in [(nan, ok, ok), (ok, nan, ok), (ok, ok, nan)] {
        assert!(matches!(
            s.simulate(&d, &e, &pd, &t, &mut rng),
            Err(Error::NonFinite { .. })
        ));
    }
    let bad_cov = Matrix2::new(f64::INFINITY, 0.0, 0.0, 1.0);
    assert!(matches!(
        s.simulate(&ok, &ok, &bad_cov, &ok, &mut rng),
        Err(Error::NonFinite { .. })
    ));
    // An indefinite drone covariance makes the reported covariance indefinite.
    let indefinite = Matrix2::new(-10.0, 0.0, 0.0, 1.0);
    let near = ok + Vector2::new(1.0, 0.0);
    let s1 = RangeSensor::new(1.0, 100.0, 1.0, 300.0).unwrap();
    assert!(matches!(
        s1.simulate(&ok, &ok, &indefinite, &near, &mut rng),
        Err(Error::Track(_))
    ));
}
