//! Unit tests of the fused step's internals (issue 16, review of task M).
//!
//! - The closed-form `2 x 2` constructor of [`SensorFix`] against an exact oracle (the
//!   determinant in double-double arithmetic, so `adj / det` and `ln det` to an ulp) and
//!   against the Cholesky path it replaces, over random covariances across condition
//!   numbers `1..1e8` and scales `1e-6..1e6`; the same verdicts and errors as the
//!   Cholesky path on bad and borderline inputs. Negative controls: a closed form with
//!   the wrong sign of the inverse's off-diagonal entry misses the oracle, and one that
//!   omits the `a > 0`, `d > 0` tests accepts a negative definite matrix, which the
//!   verdict test reports.
//! - The dispatch: which path ([`FusedPath`]) a step takes, the paper's radar with full
//!   drone fixes taking the information form. Negative control: the merged path's
//!   result on the same step differs from the fast path's in its bits, so the bitwise
//!   equality of the step with the fast path's output tells the two apart.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{
    Closed, FusedPath, FusedStep, FusedUpdate, SensorFix, combined_update, fused_path,
    fused_update, fused_update_traced, positions_fused, spd_inverse_2x2,
};
use crate::filter::update;
use crate::linalg::{check_symmetric, symmetrise};
use crate::{ContinuousModel, CovarianceUpdate, Error, Fix, Gaussian, LinearGaussian, Result};

const EPS: f64 = f64::EPSILON;

/// `(p, e)` with `p + e = a b` exactly (Dekker's product by a fused multiply-add).
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

/// `(s, t)` with `s + t = a + b` exactly (Knuth's two-sum).
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// `a d - b²` to about one ulp of the result, whatever the cancellation (the products
/// exact as pairs, their difference in double-double).
fn exact_det(a: f64, b: f64, d: f64) -> f64 {
    let (p1, e1) = two_prod(a, d);
    let (p2, e2) = two_prod(b, b);
    let (s, t) = two_sum(p1, -p2);
    s + (t + (e1 - e2))
}

/// The oracle: `R⁻¹ = [d -b; -b a] / det` (the adjugate exact, one rounding of the
/// division) and `ln det`.
fn oracle(cov: &Matrix2<f64>) -> (Matrix2<f64>, f64) {
    let (a, b, d) = (cov[(0, 0)], cov[(1, 0)], cov[(1, 1)]);
    let det = exact_det(a, b, d);
    (Matrix2::new(d, -b, -b, a) / det, det.ln())
}

/// `R = U diag(λ1, λ2) Uᵀ` with `λ1 = scale`, `λ2 = scale / kappa`, `U` a rotation by
/// `theta`: `a`, `b`, `d` formed directly (exactly symmetric).
fn rotated(scale: f64, kappa: f64, theta: f64) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    let (l1, l2) = (scale, scale / kappa);
    let a = l1 * c * c + l2 * s * s;
    let d = l1 * s * s + l2 * c * c;
    let b = (l1 - l2) * c * s;
    Matrix2::new(a, b, b, d)
}

/// The constructor before the closed form: the checks, then the Cholesky path (what
/// `SensorFix::new` was for every `M` until this change).
fn by_cholesky(fix: Fix<f64, 2>, cov: Matrix2<f64>) -> Result<SensorFix<f64, 2>> {
    if let Some(index) = fix.first_non_finite() {
        return Err(Error::NonFinite {
            what: "sensor fix",
            index,
        });
    }
    check_symmetric(&cov, "sensor fix covariance")?;
    SensorFix::by_cholesky(fix, symmetrise(&cov))
}

/// `max |x - y| / max |y|`.
fn rel(x: &Matrix2<f64>, y: &Matrix2<f64>) -> f64 {
    (x - y).amax() / y.amax()
}

/// The cancellation factor `(a d + b²) / det` of `det = a d - b²` (1 for a diagonal
/// matrix, about `κ / 2` for a rotated ill-conditioned one).
fn cancellation(cov: &Matrix2<f64>) -> f64 {
    let (a, b, d) = (cov[(0, 0)], cov[(1, 0)], cov[(1, 1)]);
    (a * d + b * b) / exact_det(a, b, d)
}

/// The closed form's bound against the oracle, from the rounding analysis of
/// `spd_inverse_2x2` (`det` to `1.5 eps` times the cancellation, the division and the
/// logarithm to an ulp): relative `4 eps q + 4 eps` on the information,
/// `2 eps q + 2 eps |ln det|` absolute on `ln det`.
fn within_bound(
    info: &Matrix2<f64>,
    ln_det: f64,
    cov: &Matrix2<f64>,
) -> std::result::Result<(), String> {
    let (oi, ol) = oracle(cov);
    let q = cancellation(cov);
    let ei = rel(info, &oi);
    let el = (ln_det - ol).abs();
    if ei > 4.0 * EPS * q + 4.0 * EPS {
        return Err(format!(
            "information off by {ei:.3e} (q = {q:.3e}) for {cov}"
        ));
    }
    if el > 2.0 * EPS * q + 2.0 * EPS * (1.0 + ol.abs()) {
        return Err(format!("ln det off by {el:.3e} (q = {q:.3e}) for {cov}"));
    }
    Ok(())
}

/// Random covariances: `log10 κ` uniform on `[0, 8]`, `log10 scale` on `[-6, 6]`, the
/// rotation uniform; every tenth one diagonal or with a zero angle's rounding.
fn random_covs(seed: u64, n: usize) -> Vec<(f64, Matrix2<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let kappa = 10f64.powf(rng.random_range(0.0..8.0));
            let scale = 10f64.powf(rng.random_range(-6.0..6.0));
            let theta = if i % 10 == 0 {
                0.0
            } else {
                rng.random_range(0.0..std::f64::consts::PI)
            };
            (kappa, rotated(scale, kappa, theta))
        })
        .collect()
}

/// The closed form (which these matrices take: checked) is within its rounding bound of
/// the exact oracle, as close to it as the Cholesky path is (the paths differ by at most
/// `16 eps q`, and by at most 1e-12 relative for `κ <= 1e3`; at `κ = 1e8` no
/// double-precision method gets within 1e-12 of the exact inverse, the oracle shows:
/// the Cholesky path's own error there is of the same `eps κ` order).
#[test]
fn the_closed_form_matches_the_exact_oracle_and_the_cholesky_path() {
    let mut worst_by_decade = [0.0f64; 8];
    let mut worst_chol_by_decade = [0.0f64; 8];
    let mut worst_closed_by_decade = [0.0f64; 8];
    for (kappa, cov) in random_covs(16, 20_000) {
        assert!(
            matches!(spd_inverse_2x2(&cov), Closed::Inverse(..)),
            "the closed form must decide {cov}"
        );
        let fix = Fix::full(Vector2::new(1.0, -2.0));
        let closed = SensorFix::new(fix, cov).unwrap();
        let chol = by_cholesky(fix, cov).unwrap();
        within_bound(closed.information(), closed.ln_det_cov(), &cov).unwrap();
        let q = cancellation(&cov);
        let diff = rel(closed.information(), chol.information());
        let diff_ln = (closed.ln_det_cov() - chol.ln_det_cov()).abs();
        assert!(
            diff <= 16.0 * EPS * q + 16.0 * EPS,
            "paths differ by {diff:.3e}, q {q:.3e}"
        );
        assert!(diff_ln <= 16.0 * EPS * q + 4.0 * EPS * (1.0 + chol.ln_det_cov().abs()));
        if kappa <= 1e3 {
            assert!(diff <= 1e-12, "{diff:.3e} at κ = {kappa:.3e}");
            assert!(diff_ln <= 1e-12 * (1.0 + chol.ln_det_cov().abs()));
        }
        let decade = (kappa.log10().floor() as usize).min(7);
        worst_by_decade[decade] = worst_by_decade[decade].max(diff);
        let (oi, _) = oracle(&cov);
        worst_chol_by_decade[decade] =
            worst_chol_by_decade[decade].max(rel(chol.information(), &oi));
        worst_closed_by_decade[decade] =
            worst_closed_by_decade[decade].max(rel(closed.information(), &oi));
        assert_eq!(closed.cov(), chol.cov());
        assert_eq!(closed.fix(), chol.fix());
    }
    // For the record (`cargo test -- --nocapture`): the largest relative difference of
    // the two paths' information, and each one's error against the exact oracle, per
    // decade of κ.
    for d in 0..8 {
        println!(
            "κ in [1e{d}, 1e{}): closed vs Cholesky {:.2e}, closed vs exact {:.2e}, Cholesky vs exact {:.2e}",
            d + 1,
            worst_by_decade[d],
            worst_closed_by_decade[d],
            worst_chol_by_decade[d]
        );
    }
}

/// Negative control of the oracle test: the closed form with the off-diagonal entry's
/// sign wrong (`[d b; b a] / det`, the classic slip) misses the bound on nearly every
/// matrix with `b != 0`, and one that forgets the `b²` in `ln det` misses it too.
#[test]
fn a_wrong_closed_form_misses_the_oracle() {
    let covs = random_covs(17, 200);
    let mut caught_sign = 0;
    let mut caught_ln = 0;
    for (_, cov) in &covs {
        let (a, b, d) = (cov[(0, 0)], cov[(1, 0)], cov[(1, 1)]);
        let det = a * d - b * b;
        let wrong_sign = Matrix2::new(d, b, b, a) / det;
        let right = Matrix2::new(d, -b, -b, a) / det;
        if within_bound(&wrong_sign, det.ln(), cov).is_err() {
            caught_sign += 1;
        }
        if within_bound(&right, (a * d).ln(), cov).is_err() {
            caught_ln += 1;
        }
        within_bound(&right, det.ln(), cov).unwrap();
    }
    // The diagonal ones (every tenth) have b = 0: nothing to catch there.
    assert!(caught_sign >= 170, "{caught_sign}");
    assert!(caught_ln >= 170, "{caught_ln}");
}

/// Bad and borderline covariances: asymmetric, indefinite, negative definite, singular,
/// non-finite, zero, entries whose `a d` overflows or underflows, within the closed
/// form's undecided band (`|det| <= 16 eps a d`, Cholesky decides), subnormal.
fn hard_inputs() -> Vec<Matrix2<f64>> {
    let mut v = vec![
        Matrix2::new(2.0, 0.5, 0.4, 1.0),
        Matrix2::new(1.0, 2.0, 2.0, 1.0),
        Matrix2::new(1.0, 0.0, 0.0, -1.0),
        Matrix2::new(-1.0, 0.0, 0.0, 1.0),
        Matrix2::new(-2.0, 0.5, 0.5, -3.0),
        Matrix2::new(-2.0, 0.0, 0.0, -3.0),
        Matrix2::new(0.0, 0.0, 0.0, 0.0),
        Matrix2::new(0.0, 0.0, 0.0, 1.0),
        Matrix2::new(1.0, 0.0, 0.0, 0.0),
        Matrix2::new(1.0, 1.0, 1.0, 1.0),
        Matrix2::new(4.0, 2.0, 2.0, 1.0),
        Matrix2::new(1e200, 1e200, 1e200, 1e200),
        Matrix2::new(f64::NAN, 0.0, 0.0, 1.0),
        Matrix2::new(1.0, f64::NAN, f64::NAN, 1.0),
        Matrix2::new(1.0, 0.0, 0.0, f64::NAN),
        Matrix2::new(f64::INFINITY, 0.0, 0.0, 1.0),
        Matrix2::new(1.0, 0.0, 0.0, f64::NEG_INFINITY),
        Matrix2::new(1e308, 0.0, 0.0, 1e308),
        Matrix2::new(1e200, 0.0, 0.0, 1e200),
        Matrix2::new(1e300, 3e299, 3e299, 1e300),
        Matrix2::new(1e-200, 0.0, 0.0, 1e-200),
        Matrix2::new(1e-300, 0.0, 0.0, 1e-300),
        Matrix2::new(1e-310, 0.0, 0.0, 1.0),
        Matrix2::new(1e-320, 0.0, 0.0, 1e-320),
        Matrix2::new(1e-300, 0.0, 0.0, 1e100),
        Matrix2::new(1.0, 1.0, 1.0, 1.0 + 4.0 * EPS),
        Matrix2::new(1.0, 1.0, 1.0, 1.0 - 4.0 * EPS),
        Matrix2::new(1.0, 1.0 - EPS, 1.0 - EPS, 1.0),
        Matrix2::new(3.0, 1e-9, 1e-9, 1e-18),
        // Asymmetric by just under and just over the tolerance `sqrt(eps) max(amax, 1)`.
        Matrix2::new(1.0, 0.5, 0.5 + 1.4e-8, 1.0),
        Matrix2::new(1.0, 0.5, 0.5 + 1.6e-8, 1.0),
        Matrix2::new(1e6, 0.5, 0.5 + 1.4e-2, 1e6),
        Matrix2::new(1e6, 0.5, 0.5 + 1.6e-2, 1e6),
    ];
    // Around the undecided band: det / (a d) from -1e-12 to 1e-12, rotated.
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    for _ in 0..2000 {
        let a: f64 = 10f64.powf(rng.random_range(-3.0..3.0));
        let d: f64 = 10f64.powf(rng.random_range(-3.0..3.0));
        let g: f64 = rng.random_range(-1e-12..1e-12)
            * if rng.random_range(0..2) == 0 {
                1.0
            } else {
                1e-3
            };
        let b = (a * d * (1.0 - g)).sqrt()
            * if rng.random_range(0..2) == 0 {
                1.0
            } else {
                -1.0
            };
        v.push(Matrix2::new(a, b, b, d));
    }
    v
}

/// The mismatches of `new` against the Cholesky path on [`hard_inputs`]: a different
/// verdict or error, or (both accepting) values beyond the bound; where the closed form
/// does not decide, `SensorFix::new` must give the Cholesky path's result bit for bit.
fn verdict_mismatches(
    new: impl Fn(Fix<f64, 2>, Matrix2<f64>) -> Result<SensorFix<f64, 2>>,
) -> Vec<String> {
    let mut out = Vec::new();
    let fix = Fix::full(Vector2::new(0.5, 0.25));
    for cov in hard_inputs() {
        let got = new(fix, cov);
        let want = by_cholesky(fix, cov);
        match (&got, &want) {
            (Err(g), Err(w)) if g == w => {}
            (Ok(g), Ok(w)) => {
                let undecided = matches!(spd_inverse_2x2(&symmetrise(&cov)), Closed::Undecided);
                if undecided && g != w {
                    out.push(format!("undecided {cov}: not the Cholesky result"));
                } else if !undecided
                    && within_bound(g.information(), g.ln_det_cov(), &symmetrise(&cov)).is_err()
                {
                    out.push(format!("{cov}: accepted with wrong values"));
                }
            }
            _ => out.push(format!("{cov}: {got:?} against {want:?}")),
        }
    }
    // A non-finite fix value, whatever the covariance.
    let bad_fix = Fix::full(Vector2::new(f64::NAN, 0.0));
    let cov = Matrix2::new(2.0, 0.5, 0.5, 1.0);
    if new(bad_fix, cov) != by_cholesky(bad_fix, cov) {
        out.push("a NaN fix value".into());
    }
    out
}

/// `SensorFix::new` (the closed form for these 2 x 2 covariances, or the Cholesky path
/// where it does not decide) gives the Cholesky path's verdicts and errors on every hard
/// input.
#[test]
fn the_closed_form_gives_the_cholesky_paths_verdicts() {
    let mismatches = verdict_mismatches(SensorFix::new);
    assert!(mismatches.is_empty(), "{mismatches:#?}");
    // The inputs do exercise every verdict of the closed form.
    let verdicts: Vec<_> = hard_inputs()
        .iter()
        .filter(|m| m.iter().all(|x| x.is_finite()) && m[(0, 1)] == m[(1, 0)])
        .map(spd_inverse_2x2)
        .collect();
    assert!(verdicts.iter().any(|v| matches!(v, Closed::Inverse(..))));
    assert!(
        verdicts
            .iter()
            .any(|v| matches!(v, Closed::NotPositiveDefinite))
    );
    assert!(
        verdicts
            .iter()
            .filter(|v| matches!(v, Closed::Undecided))
            .count()
            > 100
    );
}

/// The inline symmetry test of `SensorFix::new` accepts exactly what `check_symmetric`
/// accepts (which then builds the error), on asymmetries around the tolerance at scales
/// 1e-6..1e6, non-finite entries included.
#[test]
fn the_inline_symmetry_test_is_check_symmetrics() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let tol = EPS.sqrt();
    for i in 0..20_000 {
        let scale = 10f64.powf(rng.random_range(-6.0..6.0));
        let mut m = Matrix2::new(scale, 0.3 * scale, 0.3 * scale, 2.0 * scale);
        m[(1, 0)] += tol * scale.max(2.0 * scale).max(1.0) * rng.random_range(0.9..1.1);
        if i % 1000 == 0 {
            m[(i / 1000 % 4 / 2, i / 1000 % 2)] = [f64::NAN, f64::INFINITY][i / 1000 % 2];
        }
        let ok = check_symmetric(&m, "m").is_ok();
        assert_eq!(super::accepts_as_symmetric(&m), ok, "{m}");
    }
}

/// Negative control of the verdict test: a closed form that decides positive
/// definiteness by `det > guard` alone (no `a > 0`, `d > 0`) accepts the negative
/// definite `[-2 0.5; 0.5 -3]` (its `det` is 5.75), and the verdict test reports it.
#[test]
fn a_closed_form_without_the_pivot_test_is_caught() {
    let wrong = |fix: Fix<f64, 2>, cov: Matrix2<f64>| -> Result<SensorFix<f64, 2>> {
        check_symmetric(&cov, "sensor fix covariance")?;
        let cov = symmetrise(&cov);
        let (a, b, d) = (cov[(0, 0)], cov[(1, 0)], cov[(1, 1)]);
        let det = a * d - b * b;
        if det > 16.0 * EPS * (a * d).abs() && det.is_finite() && det < 1e280 {
            let info = Matrix2::new(d, -b, -b, a) / det;
            return Ok(SensorFix {
                fix,
                cov,
                info,
                det: super::ScaledDet::from_det(det),
            });
        }
        by_cholesky(fix, cov)
    };
    let mismatches = verdict_mismatches(wrong);
    assert!(
        mismatches.iter().any(|m| m.contains("-2")),
        "{mismatches:#?}"
    );
}

/// The paper's viscous target with a 15 m radar (diagonal `R`: the per-axis radar
/// information), or a correlated `R`.
fn paper_model(coupled: bool) -> LinearGaussian<f64, 4, 2> {
    let r = if coupled {
        Matrix2::new(225.0, 60.0, 60.0, 150.0)
    } else {
        Matrix2::identity() * 225.0
    };
    LinearGaussian::from_continuous(
        &ContinuousModel::viscous(0.05, 0.5).unwrap(),
        1.0,
        crate::position_observation().unwrap(),
        r,
    )
    .unwrap()
}

fn prior() -> Gaussian<f64, 4> {
    let a = Matrix4::new(
        3.0, 0.5, 0.2, 0.0, 0.5, 2.0, 0.0, 0.3, 0.2, 0.0, 1.0, 0.1, 0.0, 0.3, 0.1, 1.5,
    );
    Gaussian::new(Vector4::new(1.0, -2.0, 4.0, 0.5), a * a.transpose() * 10.0).unwrap()
}

/// `n` full drone fixes with correlated covariances of 1.5 to a few tens of m².
fn drone_fixes(n: usize) -> Vec<SensorFix<f64, 2>> {
    (0..n)
        .map(|j| {
            let v = 1.5 + 3.0 * j as f64;
            SensorFix::new(
                Fix::full(Vector2::new(1.0 + j as f64, 2.0 - j as f64)),
                Matrix2::new(v, 0.3, 0.3, v + 1.0),
            )
            .unwrap()
        })
        .collect()
}

fn taken(
    model: &LinearGaussian<f64, 4, 2>,
    form: CovarianceUpdate,
    step: &FusedStep<f64, 2>,
) -> (FusedUpdate<f64, 4>, FusedPath) {
    fused_update_traced(model, &mut None, form, &prior(), step, Some(1)).unwrap()
}

/// The case, the paper's radar fix with three full drone fixes, takes the
/// information form in both Joseph forms (diagonal or correlated radar `R`): the path
/// the dispatch names is the one it took, and the public step's result is the fast
/// path's, bit for bit.
#[test]
fn the_papers_radar_with_full_drone_fixes_takes_the_information_form() {
    for coupled in [false, true] {
        let model = paper_model(coupled);
        for form in [CovarianceUpdate::Joseph, CovarianceUpdate::JosephUpper] {
            let step = FusedStep::new(Fix::full(Vector2::new(3.0, -1.0)), drone_fixes(3));
            assert_eq!(fused_path(&model, form, &step), FusedPath::InformationForm);
            let (u, path) = taken(&model, form, &step);
            assert_eq!(path, FusedPath::InformationForm);
            let fast = positions_fused(&model, form, &prior(), &step, Some(1))
                .unwrap()
                .unwrap();
            assert_eq!(u, fast);
            let public = fused_update(&model, &mut None, form, &prior(), &step, Some(1)).unwrap();
            assert_eq!(public, fast);
            // Through the filter too.
            let out = crate::KalmanFilter::new(&model)
                .with_covariance_update(form)
                .update_fused(&prior(), &step)
                .unwrap();
            assert_eq!(out, fast);
        }
    }
}

/// Negative control of the test above: the merged path (radar update, then the three
/// drone fixes merged) on the same step gives the same posterior to rounding but not
/// bit for bit, so the bitwise equality with the fast path's output does tell the
/// paths apart.
#[test]
fn the_merged_path_differs_in_its_bits() {
    let model = paper_model(false);
    let form = CovarianceUpdate::Joseph;
    let step = FusedStep::new(Fix::full(Vector2::new(3.0, -1.0)), drone_fixes(3));
    let (fast, _) = taken(&model, form, &step);
    let radar = update(&model, form, &prior(), &step.radar, Some(1)).unwrap();
    let radar = FusedUpdate {
        posterior: radar.posterior,
        log_likelihood: radar.log_likelihood,
        nis: radar.nis,
        observed: radar.observed,
    };
    let merged = combined_update(&model, &mut None, form, &radar, &step.sensors, Some(1))
        .unwrap()
        .unwrap();
    assert_ne!(merged, fast);
    let scale = fast.posterior.cov.amax();
    assert!((merged.posterior.cov - fast.posterior.cov).amax() <= 1e-12 * scale);
    assert!(
        (merged.log_likelihood - fast.log_likelihood).abs() <= 1e-12 * fast.log_likelihood.abs()
    );
}

/// A step's name, model, covariance form, the step and the path it must take.
type PathCase<'a> = (
    &'static str,
    &'a LinearGaussian<f64, 4, 2>,
    CovarianceUpdate,
    FusedStep<f64, 2>,
    FusedPath,
);

/// Every other kind of step takes its own path, as named by `fused_path` and as taken.
#[test]
fn the_other_steps_take_their_paths() {
    let paper = paper_model(false);
    let dense = LinearGaussian::from_matrices(
        *paper.transition(),
        *paper.process_cov(),
        nalgebra::Matrix2x4::new(1.0, 0.2, 0.0, 0.0, 0.0, 1.0, 0.1, 0.0),
        Matrix2::identity() * 225.0,
    )
    .unwrap();
    let full = Fix::full(Vector2::new(3.0, -1.0));
    let partial = Fix::partial([None, Some(-1.0)]);
    let lost = Fix::partial([None, None]);
    let mut one_partial = drone_fixes(3);
    one_partial[1] =
        SensorFix::new(Fix::partial([Some(2.0), None]), *one_partial[1].cov()).unwrap();
    let joseph = CovarianceUpdate::Joseph;
    let cases: Vec<PathCase<'_>> = vec![
        (
            "radar only",
            &paper,
            joseph,
            FusedStep::radar_only(full),
            FusedPath::RadarOnly,
        ),
        (
            "radar lost, no drones",
            &paper,
            joseph,
            FusedStep::radar_only(lost),
            FusedPath::RadarOnly,
        ),
        (
            "radar partly lost",
            &paper,
            joseph,
            FusedStep::new(partial, drone_fixes(3)),
            FusedPath::PartialRadarFirst,
        ),
        (
            "radar lost",
            &paper,
            joseph,
            FusedStep::new(lost, drone_fixes(3)),
            FusedPath::PartialRadarFirst,
        ),
        (
            "one drone fix",
            &paper,
            joseph,
            FusedStep::new(full, drone_fixes(1)),
            FusedPath::InformationForm,
        ),
        (
            "ten drone fixes",
            &paper,
            joseph,
            FusedStep::new(full, drone_fixes(10)),
            FusedPath::InformationForm,
        ),
        (
            "a drone fix partly lost",
            &paper,
            joseph,
            FusedStep::new(full, one_partial),
            FusedPath::Sequential,
        ),
        (
            "standard form",
            &paper,
            CovarianceUpdate::Standard,
            FusedStep::new(full, drone_fixes(3)),
            FusedPath::Merged,
        ),
        (
            "square-root form",
            &paper,
            CovarianceUpdate::SquareRoot,
            FusedStep::new(full, drone_fixes(3)),
            FusedPath::Merged,
        ),
        (
            "standard form, one drone",
            &paper,
            CovarianceUpdate::Standard,
            FusedStep::new(full, drone_fixes(1)),
            FusedPath::Sequential,
        ),
        (
            "standard form, nine drones",
            &paper,
            CovarianceUpdate::Standard,
            FusedStep::new(full, drone_fixes(9)),
            FusedPath::Sequential,
        ),
        (
            "dense C",
            &dense,
            joseph,
            FusedStep::new(full, drone_fixes(3)),
            FusedPath::Merged,
        ),
        (
            "dense C, radar partly lost",
            &dense,
            joseph,
            FusedStep::new(partial, drone_fixes(3)),
            FusedPath::Merged,
        ),
    ];
    for (name, model, form, step, want) in &cases {
        assert_eq!(fused_path(model, *form, step), *want, "{name}: named");
        let (_, path) = taken(model, *form, step);
        assert_eq!(path, *want, "{name}: taken");
    }
}
