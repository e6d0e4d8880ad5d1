//! The factored backward sampler (FFBS in square-root form): its backward steps against
//! the dense smoother, its draws against the dense joint posterior (Monte Carlo bounds),
//! negative controls that sample the marginals independently or drop `G Q Gᵀ`, and a
//! long f32 run where the covariance-form sampler loses definiteness and the factored
//! one does not.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::DenseOracle;
use nalgebra::{DMatrix, DVector, Matrix2, Matrix4, SMatrix, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};
use track_core::{
    ContinuousModel, ControlInputs, CovarianceUpdate, Error, Fix, Gaussian, KalmanFilter,
    LinearGaussian, SmallCholesky, SqrtBackwardSampler, SquareRootFilter, SquareRootOutput,
    filter_sqrt_steps, position_observation, psd_sqrt,
};

/// The dense oracle's rounding (an `S(n+1) + M n`-dimensional conditioning).
const ORACLE_REL: f64 = 1e-8;

fn model() -> LinearGaussian<f64, 4, 2> {
    LinearGaussian::position_radar(&ContinuousModel::viscous(0.3, 0.8).unwrap(), 1.0, 2.0).unwrap()
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(1.0, -2.0, 0.5, 0.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
    )
    .unwrap()
}

/// Six fixes (one lost, one partial) and known inputs on every step.
fn case() -> (Vec<Fix<f64, 2>>, ControlInputs<f64, 4>) {
    let fixes = vec![
        Fix::full(Vector2::new(1.5, -1.0)),
        Fix::missing(),
        Fix::full(Vector2::new(3.0, 0.5)),
        Fix::partial([Some(4.2), None]),
        Fix::full(Vector2::new(5.5, 2.0)),
        Fix::full(Vector2::new(6.0, 3.5)),
    ];
    let effects = (0..6)
        .map(|k| Vector4::new(0.1, -0.05, 0.3 * f64::from(k % 3), -0.2))
        .collect();
    (fixes, ControlInputs::from_effects(effects).unwrap())
}

fn sampler_and_oracle() -> (SqrtBackwardSampler<f64, 4>, DenseOracle<4>) {
    let (fixes, inputs) = case();
    let (model, prior) = (model(), prior());
    let models = inputs.over(&model);
    let mut out = SquareRootOutput::default();
    filter_sqrt_steps(&models, None, &prior, &fixes, &mut out).unwrap();
    let sampler = SqrtBackwardSampler::new(&models, None, &out).unwrap();
    let oracle = DenseOracle::with_inputs(&model, &prior, &fixes, inputs.effects());
    (sampler, oracle)
}

#[test]
fn backward_steps_propagate_to_the_dense_smoother() {
    // m_{k|n} = o_k + G_k m_{k+1|n}, P_{k|n} = V_k + G_k P_{k+1|n} G_kᵀ from x_n.
    let (sampler, oracle) = sampler_and_oracle();
    let n = sampler.len();
    assert_eq!(n, 6);
    let (o, _, l) = sampler.backward_step(n).unwrap();
    let (mut m, mut p) = (o, l * l.transpose());
    for k in (0..=n).rev() {
        if k < n {
            let (o, g, l) = sampler.backward_step(k).unwrap();
            m = o + g * m;
            p = l * l.transpose() + g * p * g.transpose();
        }
        let want = &oracle.smoothed[k];
        common::assert_close_scaled(m.as_slice(), want.mean.as_slice(), ORACLE_REL, "mean");
        common::assert_close_scaled(p.as_slice(), want.cov.as_slice(), ORACLE_REL, "cov");
    }
    assert!(sampler.backward_step(n + 1).is_none());
}

/// The linear functionals of the path the moment test checks: every coordinate, the
/// displacement `x_n - x_0` of each position, and two fixed dense directions.
fn functionals(dim: usize) -> Vec<DVector<f64>> {
    let mut out: Vec<DVector<f64>> = (0..dim)
        .map(|i| DVector::from_fn(dim, |j, _| if i == j { 1.0 } else { 0.0 }))
        .collect();
    for axis in 0..2 {
        out.push(DVector::from_fn(dim, |j, _| {
            if j == dim - 4 + axis {
                1.0
            } else if j == axis {
                -1.0
            } else {
                0.0
            }
        }));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for _ in 0..2 {
        out.push(DVector::from_fn(dim, |_, _| rng.random_range(-1.0..1.0)));
    }
    out
}

/// Whether draws of the stacked path pass the mean and variance checks of every
/// functional `a`: `a·x̄` against `a·μ` with `z = (a·x̄ - a·μ) / sqrt(aᵀΣa / N)`, and
/// `(N - 1) s² / aᵀΣa` against the chi-square(N - 1) quantiles, each at level
/// `alpha / (2 x functionals)` (Bonferroni: the family errs with probability at most
/// `alpha` under a correct sampler).
fn moments_pass(
    draws: &[DVector<f64>],
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    alpha: f64,
) -> bool {
    let a_all = functionals(mean.len());
    let per = alpha / (2.0 * a_all.len() as f64);
    let z = Normal::standard().inverse_cdf(1.0 - per / 2.0);
    let n = draws.len() as f64;
    let chi = ChiSquared::new(n - 1.0).unwrap();
    let (lo, hi) = (chi.inverse_cdf(per / 2.0), chi.inverse_cdf(1.0 - per / 2.0));
    a_all.iter().all(|a| {
        let values: Vec<f64> = draws.iter().map(|x| a.dot(x)).collect();
        let mu = a.dot(mean);
        let var = (a.transpose() * cov * a)[(0, 0)];
        let avg = values.iter().sum::<f64>() / n;
        let s2 = values.iter().map(|v| (v - avg).powi(2)).sum::<f64>() / (n - 1.0);
        let zm = (avg - mu) / (var / n).sqrt();
        let stat = (n - 1.0) * s2 / var;
        zm.abs() <= z && (lo..=hi).contains(&stat)
    })
}

fn stack(path: &[nalgebra::SVector<f64, 4>]) -> DVector<f64> {
    DVector::from_iterator(path.len() * 4, path.iter().flat_map(|x| x.iter().copied()))
}

/// 4000 draws, family level 1e-3 over 32 functionals x 2 checks.
const DRAWS: usize = 4000;
const ALPHA: f64 = 1e-3;

#[test]
fn factored_draws_match_the_dense_joint_posterior() {
    // Power: with 4000 draws the variance check's relative half-width is about
    // 4.4 sqrt(2 / 4000) = 10%, the mean check's 4.4 / sqrt(4000) = 0.07 standard
    // deviations; the negative controls below miss by more (their statistics are
    // printed on failure).
    let (sampler, oracle) = sampler_and_oracle();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut path = Vec::new();
    let draws: Vec<DVector<f64>> = (0..DRAWS)
        .map(|_| {
            sampler.draw_into(&mut rng, &mut path);
            stack(&path)
        })
        .collect();
    assert!(moments_pass(
        &draws,
        &oracle.joint_mean,
        &oracle.joint_cov,
        ALPHA
    ));
    // Reproducible from the seed.
    let again = sampler.draw(&mut ChaCha8Rng::seed_from_u64(7));
    assert_eq!(stack(&again), draws[0]);
}

#[test]
fn moment_check_rejects_independent_marginals() {
    // Negative control: each x_k drawn from its exact smoothed marginal, independently
    // of the others (right marginals, wrong joint): the displacement and dense
    // functionals catch it.
    let (_, oracle) = sampler_and_oracle();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let roots: Vec<SMatrix<f64, 4, 4>> = oracle.smoothed.iter().map(|g| psd_sqrt(&g.cov)).collect();
    let draws: Vec<DVector<f64>> = (0..DRAWS)
        .map(|_| {
            let path: Vec<_> = oracle
                .smoothed
                .iter()
                .zip(&roots)
                .map(|(g, l)| g.mean + l * track_core::standard_normal::<f64, 4, _>(&mut rng))
                .collect();
            stack(&path)
        })
        .collect();
    assert!(!moments_pass(
        &draws,
        &oracle.joint_mean,
        &oracle.joint_cov,
        ALPHA
    ));
}

#[test]
fn moment_check_rejects_a_sampler_without_the_noise_term() {
    // Negative control: V_k = (I - G T) P_k (I - G T)ᵀ without G Q Gᵀ (the backward
    // conditional too narrow).
    let (fixes, inputs) = case();
    let (model, prior) = (model(), prior());
    let models = inputs.over(&model);
    let mut out = SquareRootOutput::default();
    filter_sqrt_steps(&models, None, &prior, &fixes, &mut out).unwrap();
    let sampler = SqrtBackwardSampler::new(&models, None, &out).unwrap();
    let oracle = DenseOracle::with_inputs(&model, &prior, &fixes, inputs.effects());
    let n = sampler.len();
    let narrow: Vec<SMatrix<f64, 4, 4>> = (0..n)
        .map(|k| {
            let (_, g, _) = sampler.backward_step(k).unwrap();
            let p = if k == 0 {
                prior.cov
            } else {
                out.output.filtered[k - 1].cov
            };
            let a = Matrix4::identity() - g * model.transition();
            psd_sqrt(&(a * p * a.transpose()))
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let draws: Vec<DVector<f64>> = (0..DRAWS)
        .map(|_| {
            let (o, _, l) = sampler.backward_step(n).unwrap();
            let mut next = o + l * track_core::standard_normal::<f64, 4, _>(&mut rng);
            let mut path = vec![next; n + 1];
            for k in (0..n).rev() {
                let (o, g, _) = sampler.backward_step(k).unwrap();
                next =
                    o + g * next + narrow[k] * track_core::standard_normal::<f64, 4, _>(&mut rng);
                path[k] = next;
            }
            stack(&path)
        })
        .collect();
    assert!(!moments_pass(
        &draws,
        &oracle.joint_mean,
        &oracle.joint_cov,
        ALPHA
    ));
}

// --- Where the covariance form loses definiteness -----------------------------------------

/// tests/square_root.rs's long f32 run: the paper's uniform-motion transition with
/// `Q = diag(0, 0, 1e-3, 1e-3)` (singular), a prior of 1e6 m², a radar variance of
/// 1e-6 m², 400 fixes of a straight track. Returns the f32 model, prior and fixes and
/// the f64 model, prior and fixes.
#[allow(clippy::type_complexity)]
fn long_run() -> (
    LinearGaussian<f32, 4, 2>,
    Gaussian<f32, 4>,
    Vec<Fix<f32, 2>>,
    LinearGaussian<f64, 4, 2>,
    Gaussian<f64, 4>,
    Vec<Fix<f64, 2>>,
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
    (m32, prior32, fixes32, m64, prior64, fixes)
}

fn min_eigenvalue(p: &Matrix4<f64>) -> f64 {
    p.symmetric_eigenvalues().min()
}

/// The covariance-form backward pass as `track-mcmc`'s `BlockedGibbs` computes it
/// (Joseph filter; `G = P Tᵀ P⁻⁻¹` by a Cholesky solve; `V = A P Aᵀ + G Q Gᵀ`), in f32:
/// the smallest eigenvalue of every filtered `P_k` and `V_k` (in f64 from the f32
/// matrices), or `Err(k)` when `P⁻_k` has no Cholesky factor.
fn covariance_form_f32(
    model: &LinearGaussian<f32, 4, 2>,
    prior: &Gaussian<f32, 4>,
    fixes: &[Fix<f32, 2>],
) -> Result<f64, usize> {
    let out = KalmanFilter::new(model)
        .with_covariance_update(CovarianceUpdate::Joseph)
        .filter(prior, fixes)
        .unwrap();
    let mut worst = f64::INFINITY;
    for k in 0..fixes.len() {
        let f = if k == 0 { *prior } else { out.filtered[k - 1] };
        let p = &out.predicted[k];
        let t = model.transition();
        let chol = SmallCholesky::new(&p.cov).ok_or(k + 1)?;
        let g = chol.solve(&(t * f.cov)).transpose();
        let a = Matrix4::<f32>::identity() - g * t;
        let v = a * f.cov * a.transpose() + g * model.process_cov() * g.transpose();
        let v = (v + v.transpose()) * 0.5;
        worst = worst
            .min(min_eigenvalue(&v.cast::<f64>()))
            .min(min_eigenvalue(&f.cov.cast::<f64>()));
    }
    Ok(worst)
}

/// The f32 factored sampler's smoothed means (propagated through its backward steps)
/// against the f64 smoother's at steps `k >= 2`, in metres and m/s: the f32 rounding of
/// positions of up to 1200 m (`u x 1200 = 7e-5`) along the 400-step chain. Measured
/// 1.2e-4; 1e-3.
const LONG_RUN_MEAN_ABS: f64 = 1e-3;
/// The same at `k = 0, 1`, whose velocities the fixes determine only through the
/// cancellation of the 1e6 m² prior against 1e-6 m² fixes (a filtered covariance of
/// condition number 1e12, its factor's 1e6): f32's `u = 6e-8` times the factor's
/// condition and the prior's standard deviation of 1e3 gives about 0.06. Measured
/// 0.051 (5e-5 of the prior's standard deviation); 0.1, 1e-4 of it.
const EARLY_MEAN_ABS: f64 = 0.1;

#[test]
fn factored_sampler_stays_definite_where_the_covariance_form_does_not() {
    let (m32, p32, f32s, m64, p64, f64s) = long_run();
    // The f32 factored sampler: every factor finite, every implied covariance a Gram
    // matrix, the smoothed means close to the f64 smoother's, and draws finite.
    let filter = SquareRootFilter::new(&m32).unwrap();
    let out = filter.filter(&p32, &f32s).unwrap();
    let sampler = SqrtBackwardSampler::new(&&m32, Some(filter.noise_factors()), &out).unwrap();
    let reference = KalmanFilter::new(&m64)
        .smooth(&KalmanFilter::new(&m64).filter(&p64, &f64s).unwrap())
        .unwrap();
    let n = sampler.len();
    let (mut m, _, _) = sampler.backward_step(n).unwrap();
    let mut worst = 0f64;
    for k in (0..=n).rev() {
        if k < n {
            let (o, g, l) = sampler.backward_step(k).unwrap();
            assert!(l.iter().chain(g.iter()).all(|x| x.is_finite()));
            m = o + g * m;
        }
        let want = reference.states[k].mean;
        let e = (m.cast::<f64>() - want).amax();
        if k >= 2 {
            worst = worst.max(e);
        } else {
            assert!(e <= EARLY_MEAN_ABS, "step {k}: smoothed mean off by {e}");
        }
    }
    assert!(worst <= LONG_RUN_MEAN_ABS, "smoothed means off by {worst}");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        let path = sampler.draw(&mut rng);
        assert!(path.iter().all(|x| x.iter().all(|v| v.is_finite())));
    }

    // The negative control: the covariance form on the same f32 run meets an
    // indefinite covariance (a filtered P_k or a backward V_k with a negative
    // eigenvalue) or a predicted covariance without a Cholesky factor.
    // (Measured: a smallest eigenvalue of -6.7e-7.)
    if let Ok(min) = covariance_form_f32(&m32, &p32, &f32s) {
        assert!(
            min < 0.0,
            "covariance form stayed definite (min eigenvalue {min})"
        );
    }
}

#[test]
fn factored_sampler_rejects_bad_outputs_with_typed_errors() {
    let model = model();
    let (fixes, _) = case();
    let filter = SquareRootFilter::new(&model).unwrap();
    let mut out = filter.filter(&prior(), &fixes).unwrap();
    assert!(matches!(
        SqrtBackwardSampler::new(&&model, None, &SquareRootOutput::default()),
        Err(Error::EmptySequence { .. })
    ));
    let models = vec![model.clone(); 3];
    assert!(matches!(
        SqrtBackwardSampler::new(&models.as_slice(), None, &out),
        Err(Error::DimensionMismatch {
            what: "per-step models",
            ..
        })
    ));
    out.filtered_sqrt[2][(0, 0)] = f64::NAN;
    assert!(matches!(
        SqrtBackwardSampler::new(&&model, None, &out),
        Err(Error::AtStep { step: 3, .. })
    ));
    out.filtered_sqrt.pop();
    assert!(matches!(
        SqrtBackwardSampler::new(&&model, None, &out),
        Err(Error::DimensionMismatch { .. })
    ));
}
