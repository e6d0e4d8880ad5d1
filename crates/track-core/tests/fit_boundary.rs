//! The fit at the boundary `g = 0` (uniform motion, paper eq. 2): reported as a
//! boundary estimate (not as a failure nor as a tiny interior `g` with a meaningless log
//! standard error), checked against a brute-force grid over `g >= 0`, its standard error
//! against a least-squares quadratic of the log-likelihood, and, in a seeded simulation
//! study, the boundary's frequency under a true `g = 0` (one half, Self and Liang 1987).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{Binomial, DiscreteCDF};
use track_core::{
    BOUNDARY_SCORE, ContinuousModel, FitReport, FitSettings, Fix, FixTimes, Gaussian,
    LinearGaussian, MaximumLikelihood, ViscousParameters, simulate,
};

/// Standard errors against the least-squares curvature of a grid of step 0.25 standard
/// errors: two estimates of the curvature of a near-quadratic surface (as
/// `SE_CURVATURE_REL` of tests/common), 2%.
const SE_REL: f64 = 0.02;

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

/// `n` fixes every second of a target with viscosity `g` (`q = 2`, `σ = 1`).
fn log(g: f64, n: usize, seed: u64) -> Vec<Fix<f64, 2>> {
    let m = LinearGaussian::position_radar(&ContinuousModel::viscous(g, 2.0).unwrap(), 1.0, 1.0)
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    simulate(&&m, &prior(), n, &mut rng).unwrap().fixes
}

/// `ln L` at `(g, ln q, ln σ)`, `g >= 0`.
fn ll(ml: &MaximumLikelihood<4, 2>, g: f64, v: [f64; 2]) -> f64 {
    if g == 0.0 {
        ml.log_likelihood_at_boundary(&v).unwrap()
    } else {
        ml.log_likelihood(&ViscousParameters {
            viscosity: g,
            accel_psd: v[0].exp(),
            meas_std: v[1].exp(),
        })
        .unwrap()
    }
}

/// The grid check of a boundary estimate `(0, v)` with log-likelihood `best`: every
/// point of `g ∈ {0, 0.25, .., 2} x se_g`, `(ln q, ln σ)` within two steps of 0.25
/// `se` of `v`, is at most `best + slack`; `slack` is `BOUNDARY_SCORE² / 2` (an
/// interior maximum the boundary rule may pass over) plus rounding.
fn boundary_beats_grid(ml: &MaximumLikelihood<4, 2>, v: [f64; 2], se: [f64; 3], best: f64) -> bool {
    let slack = 0.5 * BOUNDARY_SCORE * BOUNDARY_SCORE + 1e-9;
    for i in 0..=8 {
        let g = 0.25 * se[0] * f64::from(i);
        for j in -2i32..=2 {
            for k in -2i32..=2 {
                let w = [
                    v[0] + 0.25 * se[1] * f64::from(j),
                    v[1] + 0.25 * se[2] * f64::from(k),
                ];
                if ll(ml, g, w) > best + slack {
                    return false;
                }
            }
        }
    }
    true
}

/// `[se(g), se(ln q), se(ln σ)]` of a fit at the boundary.
fn boundary_se(fit: &FitReport) -> [f64; 3] {
    [
        fit.viscosity.std_error,
        fit.accel_psd.log_std_error,
        fit.meas_std.log_std_error,
    ]
}

fn boundary_fit(seed: u64) -> (Vec<Fix<f64, 2>>, FitReport) {
    let fixes = log(0.0, 200, seed);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    (fixes, fit)
}

#[test]
fn uniform_motion_fit_is_at_the_boundary_and_beats_a_grid() {
    // Seed 0: before the boundary treatment this log gave InformationNotPositiveDefinite
    // at g = 1.4e-9 ("not identified"); it is a boundary estimate.
    let (fixes, fit) = boundary_fit(0);
    assert!(fit.viscosity_at_boundary, "{fit:?}");
    assert_eq!(fit.viscosity.estimate, 0.0);
    assert_eq!(fit.viscosity.log_std_error, f64::INFINITY);
    assert!(fit.viscosity.std_error.is_finite() && fit.viscosity.std_error > 0.0);
    assert!(fit.boundary_score <= BOUNDARY_SCORE);
    let upper = fit.viscosity.upper_bound(1.645);
    assert!(upper > 0.0 && upper.is_finite());
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let v = [fit.accel_psd.estimate.ln(), fit.meas_std.estimate.ln()];
    assert!((ll(&ml, 0.0, v) - fit.log_likelihood).abs() <= 1e-12 * fit.log_likelihood.abs());
    assert!(boundary_beats_grid(
        &ml,
        v,
        boundary_se(&fit),
        fit.log_likelihood
    ));
}

#[test]
fn grid_check_rejects_a_boundary_claim_on_viscous_data() {
    // The negative control: on a log of g = 0.5 the fit is interior, and the boundary
    // point with its q and σ fails the grid check by far (the interior is higher).
    let fixes = log(0.5, 200, 0);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    assert!(!fit.viscosity_at_boundary);
    assert_eq!(fit.boundary_score, 0.0);
    let v = [fit.accel_psd.estimate.ln(), fit.meas_std.estimate.ln()];
    let se = [
        fit.viscosity.std_error,
        fit.accel_psd.log_std_error,
        fit.meas_std.log_std_error,
    ];
    assert!(!boundary_beats_grid(&ml, v, se, ll(&ml, 0.0, v)));
}

/// The standard errors from a least-squares quadratic
/// `f ≈ c + bᵀw + ½ wᵀ H w` in `w = (g, ln q - ln q̂, ln σ - ln σ̂)` over the grid
/// `g ∈ {0..4} x 0.25 se_g`, the others `{-2..2} x 0.25 se` (125 points, 10
/// coefficients): `sqrt(diag((-H)⁻¹))`.
fn quadratic_se(ml: &MaximumLikelihood<4, 2>, v: [f64; 2], se: [f64; 3]) -> [f64; 3] {
    let h = se.map(|s| 0.25 * s);
    let mut rows = vec![];
    let mut values = vec![];
    for i in 0..=4 {
        for j in -2i32..=2 {
            for k in -2i32..=2 {
                let w = [
                    h[0] * f64::from(i),
                    h[1] * f64::from(j),
                    h[2] * f64::from(k),
                ];
                values.push(ll(ml, w[0], [v[0] + w[1], v[1] + w[2]]));
                rows.push(vec![
                    1.0,
                    w[0],
                    w[1],
                    w[2],
                    0.5 * w[0] * w[0],
                    0.5 * w[1] * w[1],
                    0.5 * w[2] * w[2],
                    w[0] * w[1],
                    w[0] * w[2],
                    w[1] * w[2],
                ]);
            }
        }
    }
    let a = DMatrix::from_fn(rows.len(), 10, |r, c| rows[r][c]);
    let y = DVector::from_vec(values);
    let coef = a.svd(true, true).solve(&y, 1e-14).unwrap();
    let hess = Matrix3::new(
        coef[4], coef[7], coef[8], coef[7], coef[5], coef[9], coef[8], coef[9], coef[6],
    );
    let cov = (-hess).try_inverse().unwrap();
    [0, 1, 2].map(|i| cov[(i, i)].sqrt())
}

fn se_close(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter()
        .zip(&b)
        .all(|(x, y)| (x - y).abs() <= SE_REL * y.abs())
}

#[test]
fn boundary_std_errors_match_a_least_squares_quadratic() {
    let (fixes, fit) = boundary_fit(0);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let v = [fit.accel_psd.estimate.ln(), fit.meas_std.estimate.ln()];
    let se = boundary_se(&fit);
    let grid = quadratic_se(&ml, v, se);
    assert!(se_close(se, grid), "fit {se:?} vs grid {grid:?}");
    // The negative control: standard errors 20% off fail the same comparison.
    assert!(!se_close(se.map(|s| 1.2 * s), grid));
}

#[test]
fn boundary_is_hit_half_the_time_under_uniform_motion() {
    // Self and Liang (1987): with a true g = 0 the MLE over g >= 0 is 0 with probability
    // one half (asymptotically). 40 logs of 200 fixes; every fit succeeds (boundary or
    // interior), and the number at the boundary lies in the central 99.9% band of
    // Binomial(40, 1/2), [9, 31]. A fit that never reports the boundary (the behaviour
    // before, where these were errors or tiny interior g) or always does falls outside.
    let r = 40u64;
    let mut at = 0u64;
    let mut near = 0u64;
    for seed in 0..r {
        let (_, fit) = boundary_fit(1000 + seed);
        if fit.viscosity_at_boundary {
            at += 1;
            assert!(fit.viscosity_natural_scale);
        } else {
            assert!(fit.viscosity.estimate > 0.0);
            if fit.viscosity_natural_scale {
                // Next to the boundary: ln g not identified, g is.
                near += 1;
                let se = fit.viscosity.std_error;
                assert!(se.is_finite() && se > 0.0);
                assert!(fit.viscosity.log_std_error > track_core::MAX_LOG_STD_ERROR);
            }
        }
    }
    let b = Binomial::new(0.5, r).unwrap();
    let lo = (0..=r).find(|&k| b.cdf(k) > 5e-4).unwrap();
    let hi = (0..=r).find(|&k| b.cdf(k) >= 1.0 - 5e-4).unwrap();
    assert!(
        (lo..=hi).contains(&at),
        "{at} of {r} at the boundary ({near} next to it), band [{lo}, {hi}]"
    );
    eprintln!("{at} of {r} at the boundary, {near} next to it");
}
