//! On a linear observation (the paper's radar, `h(x) = C x`) the EKF, IEKF and UKF are
//! the Kalman filter and their smoothers (extended and unscented RTS) the RTS smoother,
//! to rounding: the oracle of the nonlinear filters' algebra, lost components included.
//!
//! Negative control beside it: the same comparison against a Kalman filter that treats
//! partially lost fixes as wholly lost must fail, so the cases exercise partial losses.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::tolerance::LINEAR_REDUCTION_REL;
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, FilterOutput, Fix, Gaussian, Iterations, KalmanFilter, LinearGaussian,
    Linearisation, NonlinearFilter, SigmaPoints, Smoothed, simulate,
};

struct Case {
    model: LinearGaussian<f64, 4, 2>,
    general: LinearGaussian<f64, 4, 2>,
    prior: Gaussian<f64, 4>,
    fixes: Vec<Fix<f64, 2>>,
}

/// 60 steps of the viscous target with a radar that loses y1 at k = 10..12, y2 at 20,
/// the whole fix at 30 and 31. `general` has a non-selection `C` (a rotated radar), so
/// that the KF takes its general path.
fn case() -> Case {
    let target = ContinuousModel::<f64, 4>::viscous(0.2, 0.8).unwrap();
    let model = LinearGaussian::position_radar(&target, 1.0, 4.0).unwrap();
    let (s, co) = (0.3f64.sin(), 0.3f64.cos());
    let c = Matrix2x4::new(co, -s, 0.0, 0.0, s, co, 0.0, 0.5);
    let general =
        LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::new(9.0, 2.0, 2.0, 16.0))
            .unwrap();
    let prior = Gaussian::new(
        Vector4::new(10.0, -5.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let sim = simulate(&&model, &prior, 60, &mut rng).unwrap();
    let fixes = sim
        .fixes
        .iter()
        .enumerate()
        .map(|(i, fx)| {
            let k = i + 1;
            let (a, b) = (fx.value()[0], fx.value()[1]);
            match k {
                10..=12 => Fix::partial([None, Some(b)]),
                20 => Fix::partial([Some(a), None]),
                30 | 31 => Fix::missing(),
                _ => *fx,
            }
        })
        .collect();
    Case {
        model,
        general,
        prior,
        fixes,
    }
}

fn rel(a: f64, b: f64, scale: f64) -> f64 {
    (a - b).abs() / scale.max(1.0)
}

/// The worst relative mismatch of two filter runs and their smoothers.
fn worst(
    a: &FilterOutput<f64, 4>,
    sa: &Smoothed<f64, 4>,
    b: &FilterOutput<f64, 4>,
    sb: &Smoothed<f64, 4>,
) -> f64 {
    let mut w = 0.0f64;
    let mut g = |x: &Gaussian<f64, 4>, y: &Gaussian<f64, 4>| {
        for i in 0..4 {
            w = w.max(rel(
                x.mean[i],
                y.mean[i],
                x.mean[i].abs().max(y.mean[i].abs()),
            ));
        }
        let scale = x.cov.amax().max(y.cov.amax());
        for (p, q) in x.cov.iter().zip(y.cov.iter()) {
            w = w.max(rel(*p, *q, scale));
        }
    };
    for k in 0..a.len() {
        g(&a.predicted[k], &b.predicted[k]);
        g(&a.filtered[k], &b.filtered[k]);
    }
    for k in 0..sa.states.len() {
        g(&sa.states[k], &sb.states[k]);
    }
    for k in 0..a.len() {
        let (x, y) = (a.log_likelihood_terms[k], b.log_likelihood_terms[k]);
        w = w.max(rel(x, y, x.abs().max(y.abs())));
        let (x, y) = (a.nis[k], b.nis[k]);
        w = w.max(rel(x, y, x.abs().max(y.abs())));
        if a.observed[k] != b.observed[k] {
            w = f64::INFINITY;
        }
    }
    w.max(rel(
        a.log_likelihood,
        b.log_likelihood,
        a.log_likelihood.abs(),
    ))
}

fn linearisations() -> Vec<Linearisation<f64>> {
    vec![
        Linearisation::Extended,
        Linearisation::Iterated(Iterations::default()),
        Linearisation::Unscented(SigmaPoints::default()),
        Linearisation::Unscented(SigmaPoints {
            alpha: 0.5,
            beta: 2.0,
            kappa: 1.0,
        }),
        Linearisation::Unscented(SigmaPoints {
            alpha: 0.1,
            beta: 0.0,
            kappa: -1.0,
        }),
    ]
}

fn against_kf(model: &LinearGaussian<f64, 4, 2>, c: &Case, kf_fixes: &[Fix<f64, 2>]) -> Vec<f64> {
    let kf = KalmanFilter::new(model);
    let kout = kf.filter(&c.prior, kf_fixes).unwrap();
    let ks = kf.smooth(&kout).unwrap();
    linearisations()
        .into_iter()
        .map(|lin| {
            let nf = NonlinearFilter::new(model, model, lin).unwrap();
            let out = nf.filter(&c.prior, &c.fixes).unwrap();
            let s = nf.smooth(&out).unwrap();
            worst(&out, &s, &kout, &ks)
        })
        .collect()
}

#[test]
fn nonlinear_filters_on_a_linear_radar_match_the_kalman_filter() {
    let c = case();
    for model in [&c.model, &c.general] {
        for (lin, e) in linearisations().iter().zip(against_kf(model, &c, &c.fixes)) {
            eprintln!("{lin:?}: {e:e}");
            assert!(e <= LINEAR_REDUCTION_REL, "{lin:?}: {e:e}");
        }
    }
}

#[test]
fn nonlinear_filters_on_a_linear_radar_match_the_kalman_filter_rejects_dropped_partial_fixes() {
    let c = case();
    let dropped: Vec<Fix<f64, 2>> = c
        .fixes
        .iter()
        .map(|f| if f.is_full() { *f } else { Fix::missing() })
        .collect();
    for (lin, e) in linearisations()
        .iter()
        .zip(against_kf(&c.model, &c, &dropped))
    {
        assert!(e > 1e6 * LINEAR_REDUCTION_REL, "{lin:?}: {e:e}");
    }
}

/// The IEKF limited to one Gauss-Newton step is the EKF, bit for bit (the same
/// operations). On a linear observation the iteration is exact after one step, so the
/// default IEKF matches the Kalman filter above to rounding.
#[test]
fn iekf_with_one_iteration_is_the_ekf_bit_for_bit() {
    let c = case();
    let ekf = NonlinearFilter::new(&c.model, &c.model, Linearisation::Extended).unwrap();
    let one = NonlinearFilter::new(
        &c.model,
        &c.model,
        Linearisation::Iterated(Iterations {
            max_iterations: 1,
            tolerance: 0.0,
        }),
    )
    .unwrap();
    assert_eq!(
        ekf.filter(&c.prior, &c.fixes).unwrap(),
        one.filter(&c.prior, &c.fixes).unwrap()
    );
}

#[test]
fn bad_sigma_point_and_iteration_parameters_are_rejected() {
    let c = case();
    for lin in [
        Linearisation::Unscented(SigmaPoints {
            alpha: 0.0,
            beta: 2.0,
            kappa: 0.0,
        }),
        Linearisation::Unscented(SigmaPoints {
            alpha: 1.0,
            beta: f64::NAN,
            kappa: 0.0,
        }),
        Linearisation::Unscented(SigmaPoints {
            alpha: 1.0,
            beta: 2.0,
            kappa: -4.0,
        }),
        Linearisation::Iterated(Iterations {
            max_iterations: 0,
            tolerance: 1e-9,
        }),
        Linearisation::Iterated(Iterations {
            max_iterations: 3,
            tolerance: -1.0,
        }),
    ] {
        let err = NonlinearFilter::new(&c.model, &c.model, lin).unwrap_err();
        assert!(
            matches!(err, track_core::Error::InvalidParameter { .. }),
            "{lin:?}: {err:?}"
        );
    }
}

/// The forecast after a nonlinear run is the Kalman forecast of its last belief (linear
/// dynamics).
#[test]
fn forecast_after_a_nonlinear_run_is_the_kalman_forecast() {
    let c = case();
    let nf = NonlinearFilter::new(&c.model, &c.model, Linearisation::default()).unwrap();
    let out = nf.filter(&c.prior, &c.fixes).unwrap();
    let f = nf.forecast_after(&out, 5).unwrap();
    let g = KalmanFilter::new(&c.model).forecast_after(&out, 5).unwrap();
    assert_eq!(f.marginals(), g.marginals());
    assert_eq!(f.present(), 60);
}
