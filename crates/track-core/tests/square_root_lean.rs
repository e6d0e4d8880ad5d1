//! Issue 14: the square-root filter's array update and prediction against independent
//! references, and its lean step:
//!
//! - the update of a lower-triangular prior factor against the update of the same
//!   factor times an orthogonal matrix (same covariance, not triangular) and against the
//!   dense model (`without_structure`), to 1e-12;
//! - the prediction with the model's process factor against the batch filter's with a
//!   rotated one: both return the unique Cholesky factor of `P⁻`, compared entry by
//!   entry to 1e-12;
//! - a run against the covariance form (`KalmanFilter`, Joseph) to 1e-9;
//! - `step_lean` / `update_lean` equal to `step` / `update` bit for bit, with the same
//!   errors.
//!
//! (A specialisation of the update for `C = [I 0]` with a triangular prior, and of the
//! prediction for a triangular `Q` factor, skipping the products with zeros, was first
//! tried with runtime loop bounds and dropped: it executed more instructions. With the
//! row index a compile-time constant it is in, and checked in
//! `tests/square_root_paper.rs`; these tests run through it too.)
//!
//! Negative controls: each comparison run against a reference whose radar variance (or
//! process noise) is one part per million off must fail.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Matrix4, SMatrix, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Error, Fix, Gaussian, KalmanFilter, LinearGaussian, NoiseFactors,
    SqrtGaussian, SquareRootFilter, position_observation,
};

/// The paper's structure (viscous target, position radar) with random parameters.
fn model(rng: &mut ChaCha8Rng, r_scale: f64) -> LinearGaussian<f64, 4, 2> {
    let b = Matrix2::from_fn(|_, _| rng.random_range(-2.0..2.0));
    let r = (b * b.transpose() + Matrix2::identity() * rng.random_range(0.01..10.0)) * r_scale;
    let g = rng.random_range(0.0..1.0);
    let q = rng.random_range(0.01..5.0);
    let dt = rng.random_range(0.1..3.0);
    let m = LinearGaussian::from_continuous(
        &ContinuousModel::viscous(g, q).unwrap(),
        dt,
        position_observation().unwrap(),
        r,
    )
    .unwrap();
    assert!(m.observation_is_selection() && m.transition_is_kinematic());
    m
}

fn state(rng: &mut ChaCha8Rng) -> Gaussian<f64, 4> {
    let a = Matrix4::from_fn(|_, _| rng.random_range(-3.0..3.0));
    let cov = a * a.transpose() + Matrix4::identity() * 0.1;
    let mean = Vector4::from_fn(|_, _| rng.random_range(-50.0..50.0));
    Gaussian::new(mean, (cov + cov.transpose()) * 0.5).unwrap()
}

/// A random orthogonal 4x4 matrix (QR of a random matrix), never the identity.
fn rotation(rng: &mut ChaCha8Rng) -> Matrix4<f64> {
    let a = Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0));
    a.qr().q()
}

fn lower_factor(p: &Matrix4<f64>) -> Matrix4<f64> {
    p.cholesky().unwrap().l()
}

fn rel<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    (a - b).amax() / b.amax().max(1e-300)
}

/// `Err` names the first comparison above `tol`.
fn within<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
    what: &str,
) -> Result<(), String> {
    let e = rel(a, b);
    if e <= tol {
        Ok(())
    } else {
        Err(format!("{what}: relative error {e:e} > {tol:e}"))
    }
}

/// The fast update (triangular prior) against the general one (the same prior rotated),
/// on random paper models; `r_off` scales the reference model's `R` (negative control).
fn compare_update(seed: u64, r_off: f64) -> Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..50 {
        let fast_model = model(&mut rng.clone(), 1.0);
        let ref_model = model(&mut rng, r_off);
        let x = state(&mut rng);
        let l = lower_factor(&x.cov);
        let q = rotation(&mut rng);
        let tri = SqrtGaussian {
            mean: x.mean,
            sqrt_cov: l,
        };
        let rotated = SqrtGaussian {
            mean: x.mean,
            sqrt_cov: l * q,
        };
        let y = Vector2::new(x.mean[0], x.mean[1])
            + Vector2::from_fn(|_, _| rng.random_range(-20.0..20.0));
        let fix = Fix::full(y);
        let fast = SquareRootFilter::new(&fast_model).unwrap();
        let general = SquareRootFilter::new(&ref_model).unwrap();
        let (pf, uf) = fast.update(&tri, &fix).unwrap();
        let (pg, ug) = general.update(&rotated, &fix).unwrap();
        within(&pf.mean, &pg.mean, 1e-12, "update mean")?;
        within(
            &uf.posterior.cov,
            &ug.posterior.cov,
            1e-12,
            "update covariance",
        )?;
        within(
            &uf.innovation_cov,
            &ug.innovation_cov,
            1e-12,
            "innovation covariance",
        )?;
        let ll = (uf.log_likelihood - ug.log_likelihood).abs() / ug.log_likelihood.abs();
        if ll > 1e-12 {
            return Err(format!("log-likelihood: relative error {ll:e}"));
        }
        // The dense model's update (no selection structure) of the triangular prior.
        let dense_model = ref_model.clone().without_structure();
        let dense = SquareRootFilter::new(&dense_model).unwrap();
        let (pd, _) = dense.update(&tri, &fix).unwrap();
        within(&pf.mean, &pd.mean, 1e-12, "dense update mean")?;
        within(
            &(pf.sqrt_cov * pf.sqrt_cov.transpose()),
            &(pd.sqrt_cov * pd.sqrt_cov.transpose()),
            1e-12,
            "dense update covariance",
        )?;
    }
    Ok(())
}

#[test]
fn triangular_positions_update_matches_the_general_array_update() {
    compare_update(14, 1.0).unwrap();
}

#[test]
fn update_comparison_rejects_a_reference_with_r_one_ppm_off() {
    assert!(compare_update(14, 1.0 + 1e-6).is_err());
}

/// The fast prediction (triangular `Q^{1/2}`) against the general one (a rotated
/// `Q^{1/2}` through `filter_sqrt_steps`' factors); `q_off` scales the reference's `Q`
/// factor (negative control).
fn compare_predict(seed: u64, q_off: f64) -> Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..50 {
        let m = model(&mut rng, 1.0);
        let x = state(&mut rng);
        let q = rotation(&mut rng);
        let fast = SquareRootFilter::new(&m).unwrap();
        let nf = *fast.noise_factors();
        // Lower triangular: the fast path is taken.
        assert_eq!(nf.process, nf.process.lower_triangle());
        let rotated = NoiseFactors {
            process: nf.process * q * q_off.sqrt(),
            obs: nf.obs,
        };
        let prior = SqrtGaussian {
            mean: x.mean,
            sqrt_cov: lower_factor(&x.cov) * rotation(&mut rng),
        };
        let a = fast.predict(&prior);
        // The general prediction through the batch filter with the rotated factor: one
        // step, whose predicted factor is the reference.
        let mut out = track_core::SquareRootOutput::with_capacity(1);
        let g = prior.to_gaussian();
        let g = Gaussian::new(g.mean, (g.cov + g.cov.transpose()) * 0.5).unwrap();
        track_core::filter_sqrt_steps(&&m, Some(&rotated), &g, &[Fix::missing()], &mut out)
            .unwrap();
        let b = out.predicted_sqrt[0];
        // The prior passed through `to_gaussian` and a fresh factor: the reference's
        // input is the same covariance to rounding, so compare to 1e-12 entrywise (both
        // are the Cholesky factor of P⁻, unique with a positive diagonal).
        within(&a.sqrt_cov, &b, 1e-12, "predicted factor")?;
        within(
            &a.mean,
            &out.output.predicted[0].mean,
            1e-12,
            "predicted mean",
        )?;
        if a.sqrt_cov != a.sqrt_cov.lower_triangle() {
            return Err("the predicted factor is not lower triangular".into());
        }
    }
    Ok(())
}

#[test]
fn triangular_noise_prediction_matches_the_general_array_prediction() {
    compare_predict(15, 1.0).unwrap();
}

#[test]
fn prediction_comparison_rejects_a_reference_with_q_one_ppm_off() {
    assert!(compare_predict(15, 1.0 + 1e-6).is_err());
}

/// A run of the square-root filter (both fast paths) against the Joseph covariance
/// filter; `r_off` scales the reference's `R`.
fn compare_run(seed: u64, r_off: f64) -> Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = model(&mut rng.clone(), 1.0);
    let ref_model = model(&mut rng, r_off);
    let sqrt = SquareRootFilter::new(&m).unwrap();
    let kf = KalmanFilter::new(&ref_model);
    let x = state(&mut rng);
    let mut a = SqrtGaussian::from_gaussian(&x).unwrap();
    let mut b = x;
    for k in 0..200 {
        let y = Vector2::from_fn(|_, _| rng.random_range(-100.0..100.0));
        // Every fifth fix partial, every seventh lost: the general path in between.
        let fix = if k % 7 == 3 {
            Fix::missing()
        } else if k % 5 == 1 {
            Fix::partial([Some(y[0]), None])
        } else {
            Fix::full(y)
        };
        let (pa, ua) = sqrt.step(&a, &fix).unwrap();
        let ub = kf.step(&b, &fix).unwrap();
        within(&ua.posterior.mean, &ub.posterior.mean, 1e-9, "run mean")?;
        within(&ua.posterior.cov, &ub.posterior.cov, 1e-9, "run covariance")?;
        let ll = (ua.log_likelihood - ub.log_likelihood).abs();
        if ll > 1e-9 * ub.log_likelihood.abs().max(1.0) {
            return Err(format!("run log-likelihood at {k}: {ll:e}"));
        }
        a = pa;
        b = ub.posterior;
    }
    Ok(())
}

#[test]
fn square_root_run_matches_the_joseph_filter() {
    compare_run(16, 1.0).unwrap();
}

#[test]
fn run_comparison_rejects_a_reference_with_r_one_ppm_off() {
    assert!(compare_run(16, 1.0 + 1e-6).is_err());
}

#[test]
fn lean_step_is_the_full_step_bit_for_bit_with_the_same_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for structured in [true, false] {
        let m = model(&mut rng, 1.0);
        let m = if structured { m } else { m.without_structure() };
        let f = SquareRootFilter::new(&m).unwrap();
        let mut full = SqrtGaussian::from_gaussian(&state(&mut rng)).unwrap();
        let mut lean = full;
        for k in 0..100 {
            let y = Vector2::from_fn(|_, _| rng.random_range(-100.0..100.0));
            let fix = match k % 4 {
                0 => Fix::missing(),
                1 => Fix::partial([None, Some(y[1])]),
                _ => Fix::full(y),
            };
            let (a, _) = f.step(&full, &fix).unwrap();
            let b = f.step_lean(&lean, &fix).unwrap();
            assert_eq!(a, b, "step {k}, structured {structured}");
            let predicted = f.predict(&full);
            assert_eq!(
                f.update(&predicted, &fix).unwrap().0,
                f.update_lean(&predicted, &fix).unwrap()
            );
            full = a;
            lean = b;
        }
        // The same errors: a non-finite fix, and one too large to condition on.
        for bad in [
            Fix::full(Vector2::new(f64::NAN, 0.0)),
            Fix::full(Vector2::new(1e300, -1e300)),
        ] {
            let a = f.step(&full, &bad).map(|(p, _)| p);
            let b = f.step_lean(&lean, &bad);
            assert!(matches!(a, Err(Error::NonFinite { .. })), "{a:?}");
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
    }
}

#[test]
fn lean_comparison_rejects_a_step_with_another_fix() {
    // The bit-for-bit comparison above must see a different fix: one step apart.
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    let m = model(&mut rng, 1.0);
    let f = SquareRootFilter::new(&m).unwrap();
    let x = SqrtGaussian::from_gaussian(&state(&mut rng)).unwrap();
    let y = Vector2::new(1.0, 2.0);
    let (a, _) = f.step(&x, &Fix::full(y)).unwrap();
    let b = f.step_lean(&x, &Fix::full(y * (1.0 + 1e-12))).unwrap();
    assert_ne!(a, b);
}
