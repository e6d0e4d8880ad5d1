//! Maximum-likelihood fit of `g`, `q` and `σ`: the log-likelihood against the dense joint
//! Gaussian, the optimum against a brute-force grid, the standard errors against the
//! grid's curvature and, in a seeded simulation study, the coverage of the 95% Wald
//! intervals and the spread of the estimates; typed errors for bad input.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::DenseOracle;
use common::tolerance::{FIT_LOGLIK_ABS, ORACLE_REL, SE_CURVATURE_REL};
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{Binomial, ChiSquared, ContinuousCDF, DiscreteCDF, Normal};
use track_core::{
    ContinuousModel, Error, FitReport, FitSettings, Fix, FixTimes, Gaussian, IrregularModel,
    LinearGaussian, MaximumLikelihood, ViscousParameters, filter_steps, simulate,
};

const TRUTH: ViscousParameters = ViscousParameters {
    viscosity: 0.5,
    accel_psd: 2.0,
    meas_std: 1.0,
};

/// A start away from the truth in every coordinate.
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

fn model(p: &ViscousParameters, dt: f64) -> LinearGaussian<f64, 4, 2> {
    LinearGaussian::position_radar(
        &ContinuousModel::viscous(p.viscosity, p.accel_psd).unwrap(),
        dt,
        p.meas_std,
    )
    .unwrap()
}

/// `n` regular fixes of the truth, every 7th lost and every 5th missing its `y2`.
fn regular_log(n: usize, seed: u64) -> Vec<Fix<f64, 2>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut fixes = simulate(&&model(&TRUTH, 1.0), &prior(), n, &mut rng)
        .unwrap()
        .fixes;
    for (k, f) in fixes.iter_mut().enumerate() {
        if k % 7 == 3 {
            *f = Fix::missing();
        } else if k % 5 == 1 {
            *f = Fix::partial([f.get(0), None]);
        }
    }
    fixes
}

/// `n` fixes at irregular times (intervals 0.5 to 2 s), the prior at `t = 0`.
fn irregular_log(n: usize, seed: u64) -> (Vec<f64>, Vec<Fix<f64, 2>>) {
    let times: Vec<f64> = (1..=n)
        .scan(0.0, |t, k| {
            *t += 0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0);
            Some(*t)
        })
        .collect();
    let c = track_core::position_observation::<f64, 4, 2>().unwrap();
    let irregular = IrregularModel::new(
        ContinuousModel::viscous(TRUTH.viscosity, TRUTH.accel_psd).unwrap(),
        1.0,
        c,
        nalgebra::Matrix2::identity() * TRUTH.meas_std.powi(2),
    )
    .unwrap();
    let models = irregular.models_for_times(0.0, &times).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let fixes = simulate(&models.as_slice(), &prior(), n, &mut rng)
        .unwrap()
        .fixes;
    (times, fixes)
}

#[test]
fn log_likelihood_matches_dense_oracle() {
    let fixes = regular_log(25, 11);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    for p in [TRUTH, START] {
        let oracle = DenseOracle::new(&model(&p, 1.0), &prior, &fixes);
        let ll = ml.log_likelihood(&p).unwrap();
        assert!(
            (ll - oracle.log_likelihood).abs() <= ORACLE_REL * oracle.log_likelihood.abs(),
            "{ll} vs dense {}",
            oracle.log_likelihood
        );
    }
}

#[test]
fn log_likelihood_check_rejects_a_wrong_radar_std() {
    // The negative control: the oracle of a model with σ 5% off differs by far more than
    // the tolerance.
    let fixes = regular_log(25, 11);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let wrong = ViscousParameters {
        meas_std: TRUTH.meas_std * 1.05,
        ..TRUTH
    };
    let oracle = DenseOracle::new(&model(&wrong, 1.0), &prior, &fixes);
    let ll = ml.log_likelihood(&TRUTH).unwrap();
    assert!((ll - oracle.log_likelihood).abs() > ORACLE_REL * oracle.log_likelihood.abs());
}

#[test]
fn timestamped_log_likelihood_matches_per_interval_filter() {
    // The timestamped path against the filter over per-interval models built here, and
    // equal intervals against the regular path.
    let (times, fixes) = irregular_log(40, 5);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &prior,
        FixTimes::Timestamped {
            t0: 0.0,
            times: &times,
        },
    )
    .unwrap();
    let mut out = track_core::FilterOutput::default();
    let models: Vec<_> = times
        .iter()
        .scan(0.0, |prev, &t| {
            let dt = t - *prev;
            *prev = t;
            Some(model(&START, dt))
        })
        .collect();
    filter_steps(
        &models.as_slice(),
        track_core::CovarianceUpdate::Joseph,
        &prior,
        &fixes,
        &mut out,
    )
    .unwrap();
    let ll = ml.log_likelihood(&START).unwrap();
    assert!((ll - out.log_likelihood).abs() <= 1e-9 * ll.abs());

    let even: Vec<f64> = (1..=40).map(f64::from).collect();
    let timed = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &prior,
        FixTimes::Timestamped {
            t0: 0.0,
            times: &even,
        },
    )
    .unwrap();
    let regular =
        MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let (a, b) = (
        timed.log_likelihood(&START).unwrap(),
        regular.log_likelihood(&START).unwrap(),
    );
    assert!((a - b).abs() <= 1e-12 * a.abs(), "{a} vs {b}");
}

/// The best point of a 3-D grid of `ln L` in log coordinates: centre, step per axis and
/// `half` points each side.
fn grid_argmax(
    ml: &MaximumLikelihood<4, 2>,
    centre: [f64; 3],
    step: [f64; 3],
    half: i32,
) -> ([f64; 3], f64) {
    let mut best = ([f64::NAN; 3], f64::NEG_INFINITY);
    for i in -half..=half {
        for j in -half..=half {
            for k in -half..=half {
                let u = [
                    centre[0] + f64::from(i) * step[0],
                    centre[1] + f64::from(j) * step[1],
                    centre[2] + f64::from(k) * step[2],
                ];
                let l = ml.log_likelihood_at_log(&u).unwrap();
                if l > best.1 {
                    best = (u, l);
                }
            }
        }
    }
    best
}

/// The brute-force check of a claimed maximum `u` with log-likelihood `ll`: a coarse
/// grid centred at the truth (step half a standard error, ±4 standard errors), then a
/// fine grid (step 0.05 standard errors) around its best point. The claim passes when
/// `ll >= ` the fine grid's best `- FIT_LOGLIK_ABS` and each coordinate of the fine
/// grid's best point is within one fine step of `u`.
fn grid_confirms(ml: &MaximumLikelihood<4, 2>, se: [f64; 3], u: [f64; 3], ll: f64) -> bool {
    let coarse = se.map(|s| 0.5 * s);
    let (c, _) = grid_argmax(ml, TRUTH.to_log(), coarse, 8);
    let fine = se.map(|s| 0.05 * s);
    let (best, best_ll) = grid_argmax(ml, c, fine, 10);
    let within = (0..3).all(|i| (best[i] - u[i]).abs() <= fine[i] * 1.000_001);
    ll >= best_ll - FIT_LOGLIK_ABS && within
}

fn fit_regular(n: usize, seed: u64) -> (Vec<Fix<f64, 2>>, FitReport) {
    let fixes = regular_log(n, seed);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    (fixes, fit)
}

fn log_se(fit: &FitReport) -> [f64; 3] {
    fit.estimates().map(|e| e.log_std_error)
}

#[test]
fn fit_matches_brute_force_grid() {
    let (fixes, fit) = fit_regular(150, 21);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let u = fit.parameters().to_log();
    assert!(grid_confirms(&ml, log_se(&fit), u, fit.log_likelihood));
}

#[test]
fn fit_on_irregular_times_matches_brute_force_grid() {
    let (times, fixes) = irregular_log(150, 8);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &prior,
        FixTimes::Timestamped {
            t0: 0.0,
            times: &times,
        },
    )
    .unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    let u = fit.parameters().to_log();
    assert!(grid_confirms(&ml, log_se(&fit), u, fit.log_likelihood));
}

#[test]
fn grid_check_rejects_an_estimate_two_fine_steps_off() {
    // The negative control: the same check on the estimate moved by two fine grid steps
    // in ln q (0.1 standard errors) fails.
    let (fixes, fit) = fit_regular(150, 21);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let se = log_se(&fit);
    let mut u = fit.parameters().to_log();
    u[1] += 0.1 * se[1];
    let ll = ml.log_likelihood_at_log(&u).unwrap();
    assert!(!grid_confirms(&ml, se, u, ll));
}

#[test]
fn grid_check_rejects_a_stopped_optimiser() {
    // The negative control: an optimiser stopped after 2 iterations is an error carrying
    // its last state, and that state fails the grid check.
    let (fixes, fit) = fit_regular(150, 21);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let settings = FitSettings {
        max_iterations: 2,
        ..FitSettings::default()
    };
    match ml.fit(&START, &settings) {
        Err(Error::NotConverged {
            iterations,
            last,
            log_likelihood,
            ..
        }) => {
            assert_eq!(iterations, 2);
            let u = ViscousParameters::from_array(last).to_log();
            assert!(!grid_confirms(&ml, log_se(&fit), u, log_likelihood));
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
}

/// The standard errors of `ln θ` from the curvature of the grid at the estimate (second
/// differences of step 0.25 standard errors, full 3x3 information inverted).
fn grid_log_se(ml: &MaximumLikelihood<4, 2>, u: [f64; 3], se: [f64; 3]) -> [f64; 3] {
    let h = se.map(|s| 0.25 * s);
    let f = |d: [f64; 3]| {
        ml.log_likelihood_at_log(&[u[0] + d[0], u[1] + d[1], u[2] + d[2]])
            .unwrap()
    };
    let e = |i: usize, s: f64| {
        let mut d = [0.0; 3];
        d[i] = s * h[i];
        d
    };
    let add = |a: [f64; 3], b: [f64; 3]| [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
    let f0 = f([0.0; 3]);
    let mut info = nalgebra::Matrix3::zeros();
    for i in 0..3 {
        info[(i, i)] = -(f(e(i, 1.0)) - 2.0 * f0 + f(e(i, -1.0))) / (h[i] * h[i]);
        for j in 0..i {
            let v = (f(add(e(i, 1.0), e(j, 1.0)))
                - f(add(e(i, 1.0), e(j, -1.0)))
                - f(add(e(i, -1.0), e(j, 1.0)))
                + f(add(e(i, -1.0), e(j, -1.0))))
                / (4.0 * h[i] * h[j]);
            info[(i, j)] = -v;
            info[(j, i)] = -v;
        }
    }
    let cov = info.try_inverse().unwrap();
    [0, 1, 2].map(|i| cov[(i, i)].sqrt())
}

#[test]
fn std_errors_match_grid_curvature() {
    let (fixes, fit) = fit_regular(150, 21);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let se = log_se(&fit);
    let grid = grid_log_se(&ml, fit.parameters().to_log(), se);
    for i in 0..3 {
        assert!(
            (se[i] / grid[i] - 1.0).abs() <= SE_CURVATURE_REL,
            "parameter {i}: {} vs grid {}",
            se[i],
            grid[i]
        );
        // Natural scale: the delta method.
        let e = fit.estimates()[i];
        assert!((e.std_error - e.estimate * e.log_std_error).abs() <= 1e-12 * e.std_error);
    }
}

#[test]
fn std_error_check_rejects_errors_twenty_percent_off() {
    let (fixes, fit) = fit_regular(150, 21);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let se = log_se(&fit);
    let grid = grid_log_se(&ml, fit.parameters().to_log(), se);
    for scale in [0.8, 1.2] {
        for i in 0..3 {
            assert!((scale * se[i] / grid[i] - 1.0).abs() > SE_CURVATURE_REL);
        }
    }
}

/// The simulation study: `r` logs of `n` regular fixes (with lost fixes) from the truth,
/// each fitted from [`START`]; per parameter, the z-scores `(ln θ̂ - ln θ) / se(ln θ̂)`.
fn study(n: usize, r: usize, seed: u64) -> Vec<[f64; 3]> {
    study_on(n, r, seed, false)
}

/// As [`study`], with the natural-scale z-scores `(θ̂ - θ) / se(θ̂)` when `natural`.
fn study_on(n: usize, r: usize, seed: u64, natural: bool) -> Vec<[f64; 3]> {
    let prior = prior();
    let truth = TRUTH.to_log();
    (0..r)
        .map(|i| {
            let fixes = regular_log(n, seed + i as u64);
            let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 })
                .unwrap();
            let fit = ml.fit(&START, &FitSettings::default()).unwrap();
            let u = fit.parameters().to_log();
            let se = log_se(&fit);
            let est = fit.estimates();
            [0, 1, 2].map(|j| {
                if natural {
                    (est[j].estimate - truth[j].exp()) / est[j].std_error
                } else {
                    (u[j] - truth[j]) / se[j]
                }
            })
        })
        .collect()
}

/// The default study (300 logs of 300 fixes), run once and shared by the test and its
/// negative control.
fn default_study() -> &'static [[f64; 3]] {
    static STUDY: std::sync::OnceLock<Vec<[f64; 3]>> = std::sync::OnceLock::new();
    STUDY.get_or_init(|| study(300, 300, 1000))
}

/// The acceptance region `[lo, hi]` of a count `X ~ Binomial(r, p)` with at most `α/2`
/// in each tail, exactly.
fn binomial_band(r: u64, p: f64, alpha: f64) -> (u64, u64) {
    let b = Binomial::new(p, r).unwrap();
    let lo = (0..=r).find(|&k| b.cdf(k) > alpha / 2.0).unwrap();
    let hi = (0..=r).find(|&k| b.sf(k) <= alpha / 2.0).unwrap();
    (lo, hi)
}

/// `[lo, hi]` with at most `α/2` of `χ²_r` in each tail.
fn chi_square_band(r: usize, alpha: f64) -> (f64, f64) {
    let c = ChiSquared::new(r as f64).unwrap();
    (c.inverse_cdf(alpha / 2.0), c.inverse_cdf(1.0 - alpha / 2.0))
}

/// Whether the study passes with the standard errors scaled by `se_scale`: for each
/// parameter, the number of 95% log-Wald intervals `ln θ̂ ± 1.96 c se` covering the truth
/// is inside the exact binomial band, and `Σ z² / c²` inside the `χ²_r` band.
fn study_passes(z: &[[f64; 3]], se_scale: f64, alpha: f64) -> bool {
    let r = z.len();
    let (lo, hi) = binomial_band(r as u64, 0.95, alpha);
    let (clo, chi) = chi_square_band(r, alpha);
    (0..3).all(|j| {
        let covered = z.iter().filter(|v| (v[j] / se_scale).abs() < 1.96).count() as u64;
        let ss: f64 = z.iter().map(|v| (v[j] / se_scale).powi(2)).sum();
        eprintln!(
            "parameter {j}: coverage {covered}/{r} in [{lo}, {hi}]; sum z^2 {ss:.1} in [{clo:.1}, {chi:.1}]"
        );
        (lo..=hi).contains(&covered) && (clo..=chi).contains(&ss)
    })
}

/// The power of one parameter's test against standard errors scaled by `c`: the
/// coverage of a scaled interval is `2 Φ(1.96 / c) - 1` and `Σ z² / c² ~ χ²_r / c²`.
fn power(r: usize, c: f64, alpha: f64) -> f64 {
    let (lo, hi) = binomial_band(r as u64, 0.95, alpha);
    let normal = Normal::standard();
    let p = 2.0 * normal.cdf(1.96 / c) - 1.0;
    let b = Binomial::new(p, r as u64).unwrap();
    let accept_cov = b.cdf(hi) - if lo > 0 { b.cdf(lo - 1) } else { 0.0 };
    let (clo, chi) = chi_square_band(r, alpha);
    let x = ChiSquared::new(r as f64).unwrap();
    let accept_chi = x.cdf(chi * c * c) - x.cdf(clo * c * c);
    // Upper bound on acceptance: both must accept, P(A and B) <= min(P(A), P(B)).
    1.0 - accept_cov.min(accept_chi)
}

/// Per-parameter test level: 0.01 over the three parameters and two statistics
/// (Bonferroni), so a correct fit fails with probability at most 0.01.
const STUDY_ALPHA: f64 = 0.01 / 6.0;

/// The coverage of the 95% (log-)Wald intervals in a seeded simulation study: 300 logs
/// of 300 fixes; per parameter the coverage count must be in the exact binomial band of
/// `Binomial(300, 0.95)` and `Σ z²` in the `χ²_300` band, each at level 0.01/6.
///
/// Power (computed by `power`, asserted in `wald_coverage_power_is_as_stated`): per
/// parameter at least 0.99 against standard errors 20% too small and 0.88 against 20%
/// too large; the negative controls below use the same fits.
#[test]
fn wald_intervals_cover_at_95_percent() {
    let z = default_study();
    assert!(study_passes(z, 1.0, STUDY_ALPHA));
}

#[test]
fn wald_coverage_rejects_std_errors_twenty_percent_off() {
    let z = default_study();
    assert!(!study_passes(z, 0.8, STUDY_ALPHA), "too narrow accepted");
    assert!(!study_passes(z, 1.2, STUDY_ALPHA), "too wide accepted");
}

#[test]
fn wald_coverage_power_is_as_stated() {
    let narrow = power(300, 0.8, STUDY_ALPHA);
    let wide = power(300, 1.2, STUDY_ALPHA);
    eprintln!("power: narrow {narrow:.4}, wide {wide:.4}");
    assert!(narrow >= 0.99 && wide >= 0.88, "{narrow} {wide}");
}

/// The thorough study: 2000 logs of 1000 fixes, with negative controls at 0.9x and 1.1x
/// the standard errors (power 0.9998 and 0.998 per parameter, computed by `power`). On
/// 2026-12-17 it covered 1900, 1899 and 1903 of 2000 (g, q, σ) in 168 s on the loaded
/// 2-core VM. Run with
/// `cargo test -p track-core --test fit -- --ignored`.
#[test]
#[ignore]
fn wald_intervals_cover_at_95_percent_thorough() {
    let (narrow, wide) = (power(2000, 0.9, STUDY_ALPHA), power(2000, 1.1, STUDY_ALPHA));
    eprintln!("power against 0.9x / 1.1x standard errors: {narrow:.4} / {wide:.4}");
    let z = study(1000, 2000, 50_000);
    assert!(study_passes(&z, 1.0, STUDY_ALPHA));
    assert!(!study_passes(&z, 0.9, STUDY_ALPHA));
    assert!(!study_passes(&z, 1.1, STUDY_ALPHA));
}

/// The natural-scale Wald intervals `θ̂ ± 1.96 se(θ̂)` (the standard errors `fit.json`
/// reports) on 2000 logs of 1000 fixes, same bands. On 2026-12-17 they covered 1886,
/// 1890 and 1902 of 2000 (g, q, σ) in 52 s. On short logs they undercover (g and q: about
/// 0.90 at 300 fixes in a 100-log probe), which is why the default study checks the
/// log-scale intervals. Run with
/// `cargo test -p track-core --test fit -- --ignored`.
#[test]
#[ignore]
fn natural_scale_wald_intervals_cover_at_95_percent_thorough() {
    let z = study_on(1000, 2000, 50_000, true);
    assert!(study_passes(&z, 1.0, STUDY_ALPHA));
}

#[test]
fn too_few_fixes_is_a_typed_error() {
    let prior = prior();
    let fixes = regular_log(5, 1); // 5 fixes, one lost and one partial: 7 components
    let observed: usize = fixes.iter().map(Fix::observed_count).sum();
    assert_eq!(
        MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap_err(),
        Error::TooFewFixes {
            observed,
            needed: 9
        }
    );
    // Five full fixes (10 components) are enough to build the problem.
    let full: Vec<_> = (0..5)
        .map(|k| Fix::full(nalgebra::Vector2::new(f64::from(k), 0.0)))
        .collect();
    assert!(MaximumLikelihood::<4, 2>::new(&full, &prior, FixTimes::Regular { dt: 1.0 }).is_ok());
}

#[test]
fn non_finite_fix_and_bad_times_are_typed_errors() {
    let prior = prior();
    let mut fixes = regular_log(20, 1);
    fixes[4] = Fix::full(nalgebra::Vector2::new(1.0, f64::NAN));
    assert_eq!(
        MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap_err(),
        Error::NonFinite {
            what: "fix",
            index: 4
        }
    );
    let fixes = regular_log(20, 1);
    let times: Vec<f64> = (1..=19).map(f64::from).collect();
    assert!(matches!(
        MaximumLikelihood::<4, 2>::new(
            &fixes,
            &prior,
            FixTimes::Timestamped {
                t0: 0.0,
                times: &times
            }
        ),
        Err(Error::DimensionMismatch {
            what: "fix times",
            expected: 20,
            found: 19
        })
    ));
    let mut times: Vec<f64> = (1..=20).map(f64::from).collect();
    times[7] = times[6];
    assert!(matches!(
        MaximumLikelihood::<4, 2>::new(
            &fixes,
            &prior,
            FixTimes::Timestamped {
                t0: 0.0,
                times: &times
            }
        ),
        Err(Error::InvalidParameter {
            name: "fix time",
            ..
        })
    ));
    assert!(matches!(
        MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 0.0 }),
        Err(Error::InvalidParameter {
            name: "interval dt",
            ..
        })
    ));
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let bad_start = ViscousParameters {
        viscosity: 0.0,
        ..START
    };
    assert!(matches!(
        ml.fit(&bad_start, &FitSettings::default()),
        Err(Error::InvalidParameter {
            name: "viscosity",
            ..
        })
    ));
}

#[test]
fn uniform_motion_is_reported_at_the_boundary() {
    // Uniform motion (g = 0): the likelihood grows as ln g -> -inf, so there is no
    // interior maximum in log coordinates. Before issue 14 this was a typed failure; the
    // fit now reports the boundary estimate g = 0 with its one-sided treatment
    // (tests/fit_boundary.rs checks it against a grid), never a converged log-scale fit
    // of a vanishing g.
    let prior = prior();
    let m =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(0.01).unwrap(), 1.0, 3.0)
            .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let fixes = simulate(&&m, &prior, 60, &mut rng).unwrap().fixes;
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    assert!(
        fit.viscosity_at_boundary && fit.viscosity_natural_scale,
        "{fit:?}"
    );
    assert_eq!(fit.viscosity.estimate, 0.0);
    assert!(fit.viscosity.std_error.is_finite());
}
