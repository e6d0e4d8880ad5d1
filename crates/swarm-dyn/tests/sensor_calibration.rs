//! The calibration of a drone's reported fix covariance (issue 16, the rare-fix
//! campaign's NEES of 4.46 in `docs/drone-sensors.md`): `DroneSensor::simulate`
//! reports `R_rel` at the *measured* geometry (what the drone can compute), so with a
//! noise that grows steeply with distance the reported covariance shrinks exactly when
//! the error points towards the drone, and the fix is overconfident far out.
//!
//! One fix at a time, by Monte Carlo (20 000 fixes per distance, seeded): the mean of
//! `q = (y - p_t)ᵀ R_rep⁻¹ (y - p_t)` is 2 for a calibrated 2-D fix (chi-square with 2
//! degrees of freedom: standard error `2 / √n` = 0.014). With the rare-fix campaign's
//! sensor (`range_std0` 1 m, `range_scale` 20 m, no range limit) and navigation error
//! (`fix_std` 1.5 m): at 20 m the reported fix is calibrated (the ratio `mean q / 2`
//! within 5 standard errors of 1), at 60 m and 100 m it is overconfident (ratio above
//! 1.2 and 2.5; 1.38 and 3.44 measured). Control: the same draws with the covariance
//! evaluated at the true geometry (`DroneSensor::fix_cov` at the true positions, an
//! oracle no drone has) are calibrated at every distance, so the check tells the two
//! apart.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use swarm_dyn::{DroneSensor, RangeSensor};

/// `(mean q / 2, its standard error)` over `n` fixes of a target `d` metres from the
/// drone: with the reported covariance (`true_geometry = false`) or the one at the true
/// positions.
fn calibration(d: f64, true_geometry: bool, n: usize) -> (f64, f64) {
    let sensor = RangeSensor::new(1.0, 20.0, 1.0, 1e9).unwrap();
    let drone = Vector2::new(0.0, 0.0);
    let target = Vector2::new(d, 0.0);
    let drone_cov = Matrix2::identity() * 1.5_f64.powi(2);
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut qs = Vec::with_capacity(n);
    for _ in 0..n {
        let eta = Vector2::new(
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        ) * 1.5;
        let estimate = drone + eta;
        let fix = sensor
            .simulate(&drone, &estimate, &drone_cov, &target, &mut rng)
            .unwrap()
            .expect("p_detect = 1");
        let err = fix.fix().value() - target;
        let info = if true_geometry {
            sensor
                .fix_cov(&drone, &drone_cov, &target)
                .try_inverse()
                .unwrap()
        } else {
            *fix.information()
        };
        qs.push(err.dot(&(info * err)) / 2.0);
    }
    let m = qs.iter().sum::<f64>() / n as f64;
    let var = qs.iter().map(|q| (q - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    (m, (var / n as f64).sqrt())
}

#[test]
fn the_reported_fix_is_overconfident_far_out_and_the_true_geometry_is_not() {
    let n = 20_000;
    for (d, low) in [(20.0, None), (60.0, Some(1.2)), (100.0, Some(2.5))] {
        let (reported, se) = calibration(d, false, n);
        let (oracle, se_o) = calibration(d, true, n);
        eprintln!(
            "{d} m: reported {reported:.3} (SE {se:.3}), true geometry {oracle:.3} (SE {se_o:.3})"
        );
        assert!(
            (oracle - 1.0).abs() < 5.0 * se_o,
            "{d} m: true geometry {oracle}"
        );
        match low {
            None => assert!((reported - 1.0).abs() < 5.0 * se, "{d} m: {reported}"),
            Some(l) => assert!(reported > l, "{d} m: {reported}"),
        }
    }
}
