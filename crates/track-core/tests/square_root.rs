//! The square-root (array) filter and smoother: equal to the Joseph filter and the RTS
//! smoother to rounding on well-conditioned random models (whole and partial lost
//! fixes, per-step models), positive definite where Joseph's form is not, and typed
//! errors for bad inputs. The dense joint-Gaussian oracle also covers
//! `CovarianceUpdate::SquareRoot` (`tests/oracle.rs`).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::tolerance::{LONG_RUN_F32_LOGLIK_ABS, REFERENCE_REL, SQRT_VS_EXACT_F32};
use nalgebra::{Matrix2, Matrix4, SMatrix, SVector, SymmetricEigen, Vector2, Vector4};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    CovarianceUpdate, Error, Fix, Gaussian, KalmanFilter, LinearGaussian, SqrtGaussian,
    SquareRootFilter, filter_sqrt_steps, filter_steps, position_observation, smooth_sqrt_steps,
    smooth_steps,
};

fn close(a: &[f64], b: &[f64], what: &str) -> Result<(), TestCaseError> {
    let scale = a.iter().chain(b).fold(1f64, |m, x| m.max(x.abs()));
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        prop_assert!(
            (x - y).abs() <= REFERENCE_REL * scale,
            "{}[{}]: {} vs {} (scale {})",
            what,
            i,
            x,
            y,
            scale
        );
    }
    Ok(())
}

fn cov<const S: usize>(entries: &[f64], floor: f64) -> SMatrix<f64, S, S> {
    let a = SMatrix::<f64, S, S>::from_iterator(entries.iter().copied());
    a * a.transpose() + SMatrix::identity() * floor
}

#[derive(Debug, Clone)]
struct Problem<const S: usize, const M: usize> {
    /// One model per step (all equal when `regular`).
    models: Vec<LinearGaussian<f64, S, M>>,
    prior: Gaussian<f64, S>,
    fixes: Vec<Fix<f64, M>>,
}

fn model<const S: usize, const M: usize>(
    t: &[f64],
    q: &[f64],
    c: &[f64],
    r: &[f64],
    selection: bool,
) -> LinearGaussian<f64, S, M> {
    let observation = if selection {
        let mut c = SMatrix::<f64, M, S>::zeros();
        for i in 0..M {
            c[(i, i)] = 1.0;
        }
        c
    } else {
        SMatrix::<f64, M, S>::from_iterator(c.iter().copied())
    };
    LinearGaussian::from_matrices(
        SMatrix::from_iterator(t.iter().copied()),
        cov::<S>(q, 0.05),
        observation,
        cov::<M>(r, 0.1),
    )
    .unwrap()
}

/// Random models (per step when `!regular`), priors and fixes; a component is lost
/// with probability 1/4, so whole lost fixes and partial ones both occur.
fn problem<const S: usize, const M: usize>(
    selection: bool,
    regular: bool,
) -> impl Strategy<Value = Problem<S, M>> {
    (1usize..8).prop_flat_map(move |n| {
        let per = if regular { 1 } else { n };
        (
            proptest::collection::vec(-1.1f64..1.1, S * S * per),
            proptest::collection::vec(-1.0f64..1.0, S * S * per),
            proptest::collection::vec(-1.5f64..1.5, M * S * per),
            proptest::collection::vec(-1.0f64..1.0, M * M * per),
            proptest::collection::vec(-2.0f64..2.0, S * S),
            proptest::collection::vec(-5.0f64..5.0, S),
            proptest::collection::vec(-10.0f64..10.0, n * M),
            proptest::collection::vec(0u8..4, n * M),
        )
            .prop_map(move |(t, q, c, r, p0, m0, ys, masks)| {
                let models = (0..per)
                    .map(|k| {
                        model::<S, M>(
                            &t[k * S * S..(k + 1) * S * S],
                            &q[k * S * S..(k + 1) * S * S],
                            &c[k * M * S..(k + 1) * M * S],
                            &r[k * M * M..(k + 1) * M * M],
                            selection,
                        )
                    })
                    .collect();
                let prior = Gaussian::new(SVector::from_iterator(m0), cov::<S>(&p0, 0.1)).unwrap();
                let fixes = (0..n)
                    .map(|k| {
                        let vals: [Option<f64>; M] = std::array::from_fn(|a| {
                            (masks[k * M + a] != 0).then_some(ys[k * M + a])
                        });
                        Fix::partial(vals)
                    })
                    .collect();
                Problem {
                    models,
                    prior,
                    fixes,
                }
            })
    })
}

/// The square-root filter and smoother (with the factors, and through
/// `CovarianceUpdate::SquareRoot`) against the Joseph filter and RTS smoother.
fn check<const S: usize, const M: usize>(p: &Problem<S, M>) -> Result<(), TestCaseError> {
    let models = p.models.as_slice();
    let regular = models.len() == 1;
    let mut joseph = track_core::FilterOutput::default();
    let mut sqrt = track_core::SquareRootOutput::default();
    let mut via_enum = track_core::FilterOutput::default();
    if regular {
        let m = &models[0];
        filter_steps(
            &m,
            CovarianceUpdate::Joseph,
            &p.prior,
            &p.fixes,
            &mut joseph,
        )
        .unwrap();
        filter_sqrt_steps(&m, None, &p.prior, &p.fixes, &mut sqrt).unwrap();
        filter_steps(
            &m,
            CovarianceUpdate::SquareRoot,
            &p.prior,
            &p.fixes,
            &mut via_enum,
        )
        .unwrap();
    } else {
        filter_steps(
            &models,
            CovarianceUpdate::Joseph,
            &p.prior,
            &p.fixes,
            &mut joseph,
        )
        .unwrap();
        filter_sqrt_steps(&models, None, &p.prior, &p.fixes, &mut sqrt).unwrap();
        filter_steps(
            &models,
            CovarianceUpdate::SquareRoot,
            &p.prior,
            &p.fixes,
            &mut via_enum,
        )
        .unwrap();
    }
    prop_assert_eq!(&sqrt.output, &via_enum);
    let o = &sqrt.output;
    prop_assert_eq!(&o.observed, &joseph.observed);
    close(&o.nis, &joseph.nis, "NIS")?;
    close(
        &o.log_likelihood_terms,
        &joseph.log_likelihood_terms,
        "ln L terms",
    )?;
    close(&[o.log_likelihood], &[joseph.log_likelihood], "ln L")?;
    for k in 0..p.fixes.len() {
        for (a, b, what) in [
            (&o.predicted[k], &joseph.predicted[k], "predicted"),
            (&o.filtered[k], &joseph.filtered[k], "filtered"),
        ] {
            close(
                a.mean.as_slice(),
                b.mean.as_slice(),
                &format!("{what} mean {k}"),
            )?;
            close(
                a.cov.as_slice(),
                b.cov.as_slice(),
                &format!("{what} cov {k}"),
            )?;
        }
        // The factors are square roots of the reported covariances.
        let l = sqrt.filtered_sqrt[k];
        close(
            (l * l.transpose()).as_slice(),
            o.filtered[k].cov.as_slice(),
            &format!("filtered factor {k}"),
        )?;
    }
    let mut rts = track_core::Smoothed::default();
    let mut sq = track_core::SquareRootSmoothed {
        smoothed: track_core::Smoothed::default(),
        sqrt_covs: Vec::new(),
    };
    if regular {
        smooth_steps(&&models[0], &joseph, &mut rts).unwrap();
        smooth_sqrt_steps(&&models[0], None, &sqrt, &mut sq).unwrap();
    } else {
        smooth_steps(&models, &joseph, &mut rts).unwrap();
        smooth_sqrt_steps(&models, None, &sqrt, &mut sq).unwrap();
    }
    prop_assert_eq!(sq.smoothed.states.len(), rts.states.len());
    for (k, (a, b)) in sq.smoothed.states.iter().zip(&rts.states).enumerate() {
        close(
            a.mean.as_slice(),
            b.mean.as_slice(),
            &format!("smoothed mean {k}"),
        )?;
        close(
            a.cov.as_slice(),
            b.cov.as_slice(),
            &format!("smoothed cov {k}"),
        )?;
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 64,
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/square_root.txt"))),
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xd4b3e390),
        ..ProptestConfig::default()
    })]

    #[test]
    fn square_root_filter_and_smoother_match_joseph_and_rts_4x2(p in problem::<4, 2>(false, true)) {
        check(&p)?;
    }

    #[test]
    fn square_root_selection_path_matches_joseph_and_rts_4x2(p in problem::<4, 2>(true, true)) {
        check(&p)?;
    }

    #[test]
    fn square_root_per_step_models_match_joseph_and_rts_4x2(p in problem::<4, 2>(false, false)) {
        check(&p)?;
    }

    #[test]
    fn square_root_filter_and_smoother_match_joseph_and_rts_6x3(p in problem::<6, 3>(true, false)) {
        check(&p)?;
    }

    #[test]
    fn square_root_filter_and_smoother_match_joseph_and_rts_3x1(p in problem::<3, 1>(false, true)) {
        check(&p)?;
    }
}

#[test]
fn square_root_comparison_rejects_a_filter_that_drops_partial_fixes() {
    // Negative control of `check`: the Joseph filter fed only the whole fixes (partial
    // ones dropped as lost) differs from the square-root filter on the full data.
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = problem::<4, 2>(false, true);
    let mut rejected = 0;
    for _ in 0..20 {
        let p = strategy.new_tree(&mut runner).unwrap().current();
        if !p.fixes.iter().any(|f| f.observed_count() == 1) {
            continue;
        }
        let dropped: Vec<_> = p
            .fixes
            .iter()
            .map(|f| if f.is_full() { *f } else { Fix::missing() })
            .collect();
        let wrong = Problem {
            fixes: dropped,
            ..p.clone()
        };
        let sqrt = SquareRootFilter::new(&p.models[0])
            .unwrap()
            .filter(&p.prior, &p.fixes)
            .unwrap();
        let joseph = KalmanFilter::new(&wrong.models[0])
            .filter(&wrong.prior, &wrong.fixes)
            .unwrap();
        if close(
            &[sqrt.output.log_likelihood],
            &[joseph.log_likelihood],
            "ln L",
        )
        .is_err()
        {
            rejected += 1;
        }
    }
    assert!(rejected >= 5, "{rejected}");
}

// --- Where Joseph's form loses definiteness ---------------------------------------------

/// f32's unit roundoff.
const U32: f64 = f32::EPSILON as f64 / 2.0;

/// `tests/joseph.rs`'s random update cases: priors with condition numbers up to 1e8,
/// radar variances `10^U(-9, 0) ‖P⁻‖_max`, rounded to f32 so both precisions see them.
fn random_case(rng: &mut ChaCha8Rng) -> (Matrix4<f64>, Matrix2<f64>, Vector2<f64>) {
    let v = Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0))
        .qr()
        .q();
    let lam = Vector4::from_fn(|_, _| 10f64.powf(rng.random_range(-4.0..4.0)));
    let p = v * Matrix4::from_diagonal(&lam) * v.transpose();
    let p = ((p + p.transpose()) * 0.5).cast::<f32>().cast::<f64>();
    let w = Matrix2::from_fn(|_, _| rng.random_range(-1.0..1.0))
        .qr()
        .q();
    let scale = p.amax();
    let rho = Vector2::from_fn(|_, _| scale * 10f64.powf(rng.random_range(-9.0..0.0)));
    let r = w * Matrix2::from_diagonal(&rho) * w.transpose();
    let r = ((r + r.transpose()) * 0.5).cast::<f32>().cast::<f64>();
    let y = Vector2::from_fn(|_, _| rng.random_range(-1.0..1.0) * scale.sqrt());
    (p, r, y.cast::<f32>().cast::<f64>())
}

fn radar<T: track_core::Real>(r: Matrix2<T>) -> Option<LinearGaussian<T, 4, 2>> {
    LinearGaussian::from_matrices(
        Matrix4::identity(),
        Matrix4::zeros(),
        position_observation().unwrap(),
        r,
    )
    .ok()
}

fn min_eigenvalue(p: &Matrix4<f64>) -> f64 {
    SymmetricEigen::new(*p).eigenvalues.min()
}

/// One update in f32 by `form` (`None`: the square-root filter's factor, its Gram
/// formed in f64) and the exact posterior (Joseph in f64 on the same inputs).
fn posterior_f32(
    p: &Matrix4<f64>,
    r: &Matrix2<f64>,
    y: &Vector2<f64>,
    form: Option<CovarianceUpdate>,
) -> Option<(Matrix4<f64>, Matrix4<f64>)> {
    let m64 = radar(*r)?;
    let m32 = radar(r.cast::<f32>())?;
    let exact = KalmanFilter::new(&m64)
        .update(
            &Gaussian {
                mean: Vector4::zeros(),
                cov: *p,
            },
            &Fix::full(*y),
        )
        .ok()?
        .posterior
        .cov;
    let g32 = Gaussian {
        mean: Vector4::<f32>::zeros(),
        cov: p.cast::<f32>(),
    };
    let fix32 = Fix::full(y.cast::<f32>());
    let computed = match form {
        Some(form) => KalmanFilter::new(&m32)
            .with_covariance_update(form)
            .update(&g32, &fix32)
            .ok()?
            .posterior
            .cov
            .cast::<f64>(),
        None => {
            let f = SquareRootFilter::new(&m32).ok()?;
            let prior = SqrtGaussian {
                mean: g32.mean,
                sqrt_cov: track_core::psd_sqrt(&g32.cov),
            };
            let (post, _) = f.update(&prior, &fix32).ok()?;
            let l = post.sqrt_cov.cast::<f64>();
            l * l.transpose()
        }
    };
    Some((computed, exact))
}

/// The cases among 20000 where the f32 Joseph posterior is indefinite.
fn joseph_failures() -> Vec<(Matrix4<f64>, Matrix2<f64>, Vector2<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    (0..20_000)
        .map(|_| random_case(&mut rng))
        .filter(|(p, r, y)| {
            posterior_f32(p, r, y, Some(CovarianceUpdate::Joseph))
                .is_some_and(|(c, _)| min_eigenvalue(&c) < 0.0)
        })
        .collect()
}

/// The largest `‖P_computed - P_exact‖_max / (u ‖P⁻‖_max)` over `cases`, and whether
/// every computed posterior is positive semi-definite.
fn worst_error(
    cases: &[(Matrix4<f64>, Matrix2<f64>, Vector2<f64>)],
    form: Option<CovarianceUpdate>,
) -> (f64, bool) {
    let mut worst = 0f64;
    let mut psd = true;
    for (p, r, y) in cases {
        let (c, e) = posterior_f32(p, r, y, form).unwrap();
        worst = worst.max((c - e).amax() / (U32 * p.amax()));
        psd &= min_eigenvalue(&c) >= 0.0;
    }
    (worst, psd)
}

#[test]
fn square_root_stays_positive_semi_definite_where_joseph_is_indefinite() {
    // tests/joseph.rs's failing cases (R down to 1e-9 ‖P⁻‖ in f32): the square-root
    // factor's Gram matrix is PSD (it is a Gram matrix; its f64 eigenvalues are >= 0 to
    // f64 rounding, which is 1e-9 of f32's), and its entries are as close to the exact
    // posterior as Joseph's are (not closer: see SQRT_VS_EXACT_F32).
    let cases = joseph_failures();
    assert!(!cases.is_empty(), "no indefinite Joseph case");
    let (err, psd) = worst_error(&cases, None);
    assert!(psd, "a square-root posterior is indefinite");
    assert!(err <= SQRT_VS_EXACT_F32, "{err}");
}

#[test]
fn definiteness_test_rejects_the_joseph_form() {
    // Negative control: the same check on the Joseph and the short forms fails (they are
    // indefinite on these cases, by their selection for the Joseph form).
    let cases = joseph_failures();
    for form in [CovarianceUpdate::Joseph, CovarianceUpdate::Standard] {
        let (_, psd) = worst_error(&cases, Some(form));
        assert!(!psd, "{form:?} passed the definiteness check");
    }
}

/// A long f32 run of the paper's model with Q = 0 on the positions (white acceleration
/// of the velocities only, a singular Q), a prior of 1e6 m² and a radar variance of
/// 1e-6 m², and its f64 reference (the square-root filter in f64, checked against the
/// f64 Joseph filter). Returns the f32 fixes, the f32 model and prior, and the reference
/// log-likelihood.
#[allow(clippy::type_complexity)]
fn long_run() -> (
    Vec<Fix<f32, 2>>,
    LinearGaussian<f32, 4, 2>,
    Gaussian<f32, 4>,
    f64,
) {
    let (n, dt) = (400, 1.0f64);
    let q = Matrix4::from_diagonal(&Vector4::new(0.0, 0.0, 1e-3, 1e-3));
    let t = Matrix4::new(
        1.0, 0.0, dt, 0.0, 0.0, 1.0, 0.0, dt, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    );
    let r = Matrix2::identity() * 1e-6;
    let m64 = LinearGaussian::from_matrices(t, q, position_observation().unwrap(), r).unwrap();
    let m32 = LinearGaussian::from_matrices(
        t.cast::<f32>(),
        q.cast::<f32>(),
        position_observation().unwrap(),
        r.cast::<f32>(),
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let fixes: Vec<Fix<f64, 2>> = (0..n)
        .map(|k| {
            let x = k as f64 * 3.0 + rng.random_range(-1e-3..1e-3);
            Fix::full(Vector2::new(x as f32 as f64, (2.0 * x) as f32 as f64))
        })
        .collect();
    let fixes32: Vec<Fix<f32, 2>> = fixes.iter().map(|f| Fix::full(f.value().cast())).collect();
    let prior64 = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 1e6).unwrap();
    let prior32 = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 1e6f32).unwrap();
    let reference = SquareRootFilter::new(&m64)
        .unwrap()
        .filter(&prior64, &fixes)
        .unwrap();
    let joseph = KalmanFilter::new(&m64).filter(&prior64, &fixes).unwrap();
    let rel = (reference.output.log_likelihood - joseph.log_likelihood).abs()
        / joseph.log_likelihood.abs();
    assert!(rel <= REFERENCE_REL, "f64 reference: {rel}");
    (fixes32, m32, prior32, reference.output.log_likelihood)
}

#[test]
fn square_root_long_run_with_singular_noise_stays_positive_definite() {
    // The f32 square-root filter runs to the end, every predicted factor (lower
    // triangular) has a positive diagonal, so every P⁻ is positive definite, and its
    // log-likelihood is within LONG_RUN_F32_LOGLIK_ABS of the f64 reference (measured
    // 0.008 of 1982).
    let (fixes, model, prior, reference) = long_run();
    let out = SquareRootFilter::new(&model)
        .unwrap()
        .filter(&prior, &fixes)
        .unwrap();
    for (k, l) in out.predicted_sqrt.iter().enumerate() {
        for i in 0..4 {
            assert!(l[(i, i)] > 0.0, "step {}: L⁻ diagonal {}", k + 1, l[(i, i)]);
        }
    }
    let err = (f64::from(out.output.log_likelihood) - reference).abs();
    assert!(err <= LONG_RUN_F32_LOGLIK_ABS, "{err}");
    // The same through the enum.
    let via = KalmanFilter::new(&model)
        .with_covariance_update(CovarianceUpdate::SquareRoot)
        .filter(&prior, &fixes)
        .unwrap();
    assert_eq!(via.log_likelihood, out.output.log_likelihood);
}

#[test]
fn square_root_step_loop_on_the_long_run_stays_positive_definite() {
    // The same f32 run through `SquareRootFilter::step`, which on this separable model
    // (kinematic T, diagonal Q and R) runs the fused per-axis step (the posterior factor
    // from the prediction array's Gram entries, not the batch filter's reflections):
    // every posterior factor has a positive diagonal and the summed log-likelihood is
    // within the batch filter's bound of the f64 reference. Negative control:
    // `long_run_check_rejects_the_joseph_form` (the f32 Joseph form fails both).
    let (fixes, model, prior, reference) = long_run();
    assert!(model.axes_separable(), "the fused per-axis step applies");
    let f = SquareRootFilter::new(&model).unwrap();
    let mut state = SqrtGaussian::from_gaussian(&prior).unwrap();
    let mut ll = 0.0f64;
    for (k, fix) in fixes.iter().enumerate() {
        let (next, u) = f.step(&state, fix).unwrap();
        for i in 0..4 {
            let d = next.sqrt_cov[(i, i)];
            assert!(d > 0.0, "step {}: L diagonal {d}", k + 1);
        }
        ll += f64::from(u.log_likelihood);
        state = next;
    }
    let err = (ll - reference).abs();
    assert!(err <= LONG_RUN_F32_LOGLIK_ABS, "{err}");
}

/// The fused per-axis step's arithmetic written out in the test with the obvious shortcut
/// for the last factor entry, `√((σ_p |r₁|² - δ²) / σ_p)` (the Gram determinant as a
/// difference of squares instead of the library's sum of squared minors; with
/// `lagrange` the library's form): one step of the 4x2 model from `state`, its
/// log-likelihood term. The negative control of
/// [`square_root_step_loop_on_the_long_run_stays_positive_definite`].
fn naive_fused_step(
    model: &LinearGaussian<f32, 4, 2>,
    state: &SqrtGaussian<f32, 4>,
    y: &Vector2<f32>,
    lagrange: bool,
) -> (SqrtGaussian<f32, 4>, f32) {
    let t = model.transition();
    let (a, b) = (t[(0, 2)], t[(2, 2)]);
    let q = model.process_cov();
    let r = model.obs_cov();
    let (l0, m0) = (&state.sqrt_cov, &state.mean);
    let mut l = Matrix4::<f32>::zeros();
    let mut mean = *m0;
    let mut ll = 0.0f32;
    for x in 0..2 {
        let v = 2 + x;
        // Q's per-axis Cholesky factor.
        let qp = q[(x, x)].sqrt();
        let qb = if qp > 0.0 { q[(v, x)] / qp } else { 0.0 };
        let qv = (q[(v, v)] - qb * qb).max(0.0).sqrt();
        let (lp, lb, lv) = (l0[(x, x)], l0[(v, x)], l0[(v, v)]);
        let (x0, x1, y0, y1) = (lp + a * lb, a * lv, b * lb, b * lv);
        let sigma_p = x0 * x0 + x1 * x1 + qp * qp;
        let delta = y0 * x0 + y1 * x1 + qb * qp;
        let rho = y0 * y0 + y1 * y1 + qb * qb + qv * qv;
        let gram = if lagrange {
            // The library's form (the positive control of this function).
            let (m01, m02, m12) = (x0 * y1 - x1 * y0, x0 * qb - qp * y0, x1 * qb - qp * y1);
            m01 * m01 + m02 * m02 + m12 * m12 + sigma_p * qv * qv
        } else {
            (sigma_p * rho - delta * delta).max(0.0)
        };
        let sigma = r[(x, x)].sqrt();
        let s2 = sigma_p + sigma * sigma;
        let g = (sigma_p * s2).sqrt();
        l[(v, v)] = (gram / sigma_p).sqrt();
        l[(x, x)] = sigma * sigma_p / g;
        l[(v, x)] = sigma * delta / g;
        let (pm_x, pm_v) = (m0[x] + a * m0[v], b * m0[v]);
        let nu = y[x] - pm_x;
        mean[x] = pm_x + sigma_p * nu / s2;
        mean[v] = pm_v + delta * nu / s2;
        ll -= 0.5 * (1.837_877_f32 + s2.ln() + nu * nu / s2);
    }
    (SqrtGaussian { mean, sqrt_cov: l }, ll)
}

#[test]
fn long_run_step_check_rejects_the_difference_of_squares() {
    // Negative control of the fused step's test: the same arithmetic with the last
    // factor entry from the difference of squares loses that entry (it rounds to zero
    // or the log-likelihood leaves the bound) on the f32 singular-noise run.
    // The test's own step with the library's form passes (so the shortcut alone fails).
    let (fixes, model, prior, reference) = long_run();
    let run = |lagrange: bool| {
        let mut state = SqrtGaussian::from_gaussian(&prior).unwrap();
        let (mut ll, mut zero_diagonal) = (0.0f64, false);
        for fix in &fixes {
            let (next, term) = naive_fused_step(&model, &state, fix.value(), lagrange);
            zero_diagonal |= (0..4).any(|i| {
                let d = next.sqrt_cov[(i, i)];
                d.is_nan() || d <= 0.0
            });
            ll += f64::from(term);
            state = next;
        }
        (zero_diagonal, (ll - reference).abs())
    };
    let (zero, err) = run(true);
    assert!(
        !zero && err <= LONG_RUN_F32_LOGLIK_ABS,
        "the test's step with the sum of squared minors: err {err}"
    );
    let (zero, err) = run(false);
    assert!(
        zero || err.is_nan() || err > LONG_RUN_F32_LOGLIK_ABS,
        "the difference of squares passed: err {err}"
    );
}

#[test]
fn long_run_check_rejects_the_joseph_form() {
    // Negative control: the f32 Joseph filter on the same run loses definiteness (a
    // filtered covariance with a negative eigenvalue; measured -6e-7) and its
    // log-likelihood is off by more than the tolerance (measured 5.1).
    let (fixes, model, prior, reference) = long_run();
    let out = KalmanFilter::new(&model).filter(&prior, &fixes).unwrap();
    let indefinite = out
        .filtered
        .iter()
        .any(|g| min_eigenvalue(&g.cov.cast::<f64>()) < 0.0);
    assert!(indefinite, "no indefinite Joseph covariance");
    let err = (f64::from(out.log_likelihood) - reference).abs();
    assert!(err > LONG_RUN_F32_LOGLIK_ABS, "{err}");
}

// --- Typed errors ------------------------------------------------------------------------

fn paper() -> LinearGaussian<f64, 4, 2> {
    LinearGaussian::from_matrices(
        Matrix4::new(
            1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ),
        Matrix4::identity() * 0.1,
        position_observation().unwrap(),
        Matrix2::identity() * 4.0,
    )
    .unwrap()
}

#[test]
fn square_root_filter_rejects_bad_inputs_with_typed_errors() {
    let model = paper();
    let f = SquareRootFilter::new(&model).unwrap();
    let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity()).unwrap();
    assert!(matches!(
        f.filter(&prior, &[]),
        Err(Error::EmptySequence { .. })
    ));
    let bad_prior = Gaussian {
        mean: Vector4::new(f64::NAN, 0.0, 0.0, 0.0),
        cov: Matrix4::identity(),
    };
    assert!(matches!(
        f.filter(&bad_prior, &[Fix::missing()]),
        Err(Error::NonFinite { .. })
    ));
    let indefinite = Gaussian {
        mean: Vector4::zeros(),
        cov: -Matrix4::identity(),
    };
    assert!(matches!(
        f.filter(&indefinite, &[Fix::missing()]),
        Err(Error::NotPositiveSemiDefinite { .. })
    ));
    assert!(matches!(
        SqrtGaussian::from_gaussian(&indefinite),
        Err(Error::NotPositiveSemiDefinite { .. })
    ));
    let fixes = [
        Fix::full(Vector2::new(1.0, 2.0)),
        Fix::full(Vector2::new(f64::INFINITY, 2.0)),
    ];
    assert!(matches!(
        f.filter(&prior, &fixes),
        Err(Error::NonFinite { index: 2, .. })
    ));
    let huge = [Fix::full(Vector2::new(1e300, 1e300))];
    assert!(matches!(
        f.filter(&prior, &huge),
        Err(Error::NonFinite { .. })
    ));
    let nan_factor = SqrtGaussian {
        mean: Vector4::zeros(),
        sqrt_cov: Matrix4::from_element(f64::NAN),
    };
    assert!(matches!(
        nan_factor.validate(),
        Err(Error::NonFinite { .. })
    ));
    // The smoother: a factor vector edited to the wrong length, and a singular predicted
    // factor.
    let mut out = f.filter(&prior, &[Fix::missing(), Fix::missing()]).unwrap();
    let mut short = out.clone();
    short.predicted_sqrt.pop();
    assert!(matches!(
        f.smooth(&short),
        Err(Error::DimensionMismatch { .. })
    ));
    out.predicted_sqrt[1] = Matrix4::zeros();
    assert!(matches!(
        f.smooth(&out),
        Err(Error::NotPositiveDefinite { step: Some(2), .. })
    ));
    let models = vec![model.clone()];
    let mut o = track_core::SquareRootOutput::default();
    assert!(matches!(
        filter_sqrt_steps(&&models, None, &prior, &fixes, &mut o),
        Err(Error::DimensionMismatch { .. })
    ));
}
