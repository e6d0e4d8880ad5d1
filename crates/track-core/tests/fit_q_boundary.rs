//! Issue 14 (session B): the fit at the boundary `q = 0` (a log of uniform motion without
//! acceleration noise, where the maximum-likelihood intensity is 0): reported as a
//! boundary estimate as the boundary `g = 0` is (`accel_psd_at_boundary`, estimate 0, the
//! one-sided standard error from the information in `q`, `log_std_error = inf`), and
//! checked against a brute-force grid of the log-likelihood over `q >= 0` (`q = 0`
//! included) and the other parameters about the estimate.
//!
//! Controls: a log with real acceleration noise is fitted in the interior as before
//! (`accel_psd_at_boundary` false, the same estimate bit for bit as the interior fit),
//! and its `q = 0` point with the same `g` and `σ` fails the same grid check by far.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    BOUNDARY_SCORE, ContinuousModel, FitReport, FitSettings, Fix, FixTimes, Gaussian,
    LinearGaussian, MaximumLikelihood, ViscousParameters, simulate,
};

const START: ViscousParameters = ViscousParameters {
    viscosity: 0.2,
    accel_psd: 0.7,
    meas_std: 3.0,
};

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::zeros(),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 10.0, 10.0)),
    )
    .unwrap()
}

/// `n` fixes every second of a target with viscosity `g` and intensity `q` (`σ = 1`).
fn log(g: f64, q: f64, n: usize, seed: u64) -> Vec<Fix<f64, 2>> {
    let m =
        LinearGaussian::position_radar(&ContinuousModel::viscous(g, q).unwrap(), 1.0, 1.0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    simulate(&&m, &prior(), n, &mut rng).unwrap().fixes
}

fn ll(ml: &MaximumLikelihood<4, 2>, g: f64, q: f64, s: f64) -> f64 {
    ml.log_likelihood_with_boundary(&ViscousParameters {
        viscosity: g,
        accel_psd: q,
        meas_std: s,
    })
    .unwrap()
}

/// The grid check of a fit at `q = 0` (`fit`'s `g`, `σ`, standard errors): every point
/// of `q ∈ {0, 0.25, .., 2} x se_q`, `g` within two steps of 0.25 `se` of `ĝ` (on
/// `{0, .., 2} x se_g` when `ĝ = 0`, on the log scale otherwise) and `ln σ` within two
/// steps of 0.25 `se(ln σ)`, is at most `best + slack`: `slack` is `BOUNDARY_SCORE²`
/// (an interior maximum each boundary rule may pass over, `z² / 2` each) plus rounding.
/// 9 x 5 x 5 (or 9 x 9 x 5) filter passes.
fn q_boundary_beats_grid(ml: &MaximumLikelihood<4, 2>, fit: &FitReport, q_se: f64) -> bool {
    let best = ll(ml, fit.viscosity.estimate, 0.0, fit.meas_std.estimate);
    let slack = BOUNDARY_SCORE * BOUNDARY_SCORE + 1e-9;
    let gs: Vec<f64> = if fit.viscosity.estimate == 0.0 {
        (0..=8)
            .map(|i| 0.25 * fit.viscosity.std_error * f64::from(i))
            .collect()
    } else {
        (-2i32..=2)
            .map(|i| {
                fit.viscosity.estimate * (0.25 * fit.viscosity.log_std_error * f64::from(i)).exp()
            })
            .collect()
    };
    for i in 0..=8 {
        let q = 0.25 * q_se * f64::from(i);
        for &g in &gs {
            for k in -2i32..=2 {
                let s = fit.meas_std.estimate
                    * (0.25 * fit.meas_std.log_std_error * f64::from(k)).exp();
                if ll(ml, g, q, s) > best + slack {
                    return false;
                }
            }
        }
    }
    true
}

#[test]
fn log_without_acceleration_noise_is_fitted_at_q_zero_and_beats_a_grid() {
    let fixes = log(0.0, 0.0, 200, 0);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    assert!(fit.accel_psd_at_boundary, "{fit:?}");
    assert_eq!(fit.accel_psd.estimate, 0.0);
    assert_eq!(fit.accel_psd.log_std_error, f64::INFINITY);
    assert!(fit.accel_psd.std_error.is_finite() && fit.accel_psd.std_error > 0.0);
    assert!(fit.accel_psd_boundary_score <= BOUNDARY_SCORE);
    let upper = fit.accel_psd.upper_bound(1.645);
    assert!(upper > 0.0 && upper.is_finite());
    // σ is the radar's, 1 m, within a few standard errors.
    let (lo, hi) = fit.meas_std.wald_interval(4.0);
    assert!(lo < 1.0 && 1.0 < hi, "{lo} {hi}");
    let at = ll(&ml, fit.viscosity.estimate, 0.0, fit.meas_std.estimate);
    assert!((at - fit.log_likelihood).abs() <= 1e-12 * at.abs());
    assert!(q_boundary_beats_grid(&ml, &fit, fit.accel_psd.std_error));
    // The one-sided 95% bound is the likelihood-ratio one: ln L falls by 1.645² / 2 at
    // the bound (brute force on the log-likelihood), less at 0.9 of it; and the fall
    // is not quadratic (a curvature scale would be wrong): at a tenth of the bound it
    // already exceeds a tenth of the target, where a quadratic would give a hundredth.
    let target = 0.5 * 1.645f64 * 1.645;
    let fall = |q: f64| at - ll(&ml, fit.viscosity.estimate, q, fit.meas_std.estimate);
    assert!((fall(upper) - target).abs() < 1e-6, "{}", fall(upper));
    assert!(fall(0.9 * upper) < target);
    assert!(fall(0.1 * upper) > 0.1 * target, "{}", fall(0.1 * upper));
}

/// Bad input: a log-likelihood at a negative intensity is a typed error.
#[test]
fn negative_intensity_is_a_typed_error() {
    let fixes = log(0.0, 0.0, 20, 1);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let bad = ViscousParameters {
        viscosity: 0.0,
        accel_psd: -1e-3,
        meas_std: 1.0,
    };
    assert!(matches!(
        ml.log_likelihood_with_boundary(&bad),
        Err(track_core::Error::InvalidParameter {
            name: "accel_psd",
            ..
        })
    ));
}

#[test]
fn log_with_acceleration_noise_stays_interior_and_its_q_zero_point_fails_the_grid() {
    let fixes = log(0.5, 2.0, 200, 0);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    assert!(!fit.accel_psd_at_boundary && !fit.viscosity_at_boundary);
    assert_eq!(fit.accel_psd_boundary_score, 0.0);
    assert!(fit.accel_psd.estimate > 0.5);
    // The q = 0 point with the interior g and σ: the grid (q up to 2 x 0.25 of the
    // interior q̂, which the interior maximum beats by far) rejects it.
    let mut at_zero = fit.clone();
    at_zero.accel_psd.estimate = 0.0;
    assert!(!q_boundary_beats_grid(
        &ml,
        &at_zero,
        fit.accel_psd.estimate
    ));
}
