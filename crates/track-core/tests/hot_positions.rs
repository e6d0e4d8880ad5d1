//! Issue 14, session K: the structured hot path of `CovarianceUpdate::JosephUpper`
//! (`src/hot.rs`, `update_positions_upper`: Joseph's form on the entries it reads, for the
//! paper's radar `C = [I 0]` and kinematic `T`) against the oracle the brief names: the
//! general dense filter on the same model with its structure removed
//! (`LinearGaussian::without_structure`, dense `T P Tᵀ` and `C P Cᵀ` products, the
//! default `Joseph` form), step by step along random tracks with full, partial and lost
//! fixes. Predicted and filtered beliefs, NIS and log-likelihood terms agree to rounding
//! (relative to the belief's largest entry); the lean step is the full step bit for bit.
//!
//! Negative controls: the same comparison fails against a general filter whose `R` is one
//! part per million off (the size of error an algebra slip or a dropped term makes is far
//! larger), and against the short form `P - K C P` evaluated on the same structured
//! model where the short form cancels (tiny `R` against a broad prior), which the hot
//! path, being Joseph's form, does not.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Fix, Gaussian, KalmanFilter, LinearGaussian,
    position_observation,
};

/// 1e4 unit roundoffs, as `UPPER_VS_JOSEPH_F64` (`tests/common`): the same algebra with
/// products grouped otherwise; measured worst over the proptest cases below about 1e-13.
const TOL: f64 = 1e4 * f64::EPSILON / 2.0;

/// The paper's structure (viscous target, position radar) with random `g`, `q`, `dt` and
/// a random full `R`, scaled by `r_scale` (the negative control's wrong reference).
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

/// `max |a - b| / max(1, max |b|)` over mean and covariance.
fn rel_diff(a: &Gaussian<f64, 4>, b: &Gaussian<f64, 4>) -> f64 {
    let dm = (a.mean - b.mean).amax() / b.mean.amax().max(1.0);
    let dc = (a.cov - b.cov).amax() / b.cov.amax().max(1.0);
    dm.max(dc)
}

/// The worst relative difference between the hot path (`JosephUpper` on `hot`) and the
/// general filter on `reference` (structure removed) along a 20-step track, both sides
/// stepped from the reference's state. Asserts the lean step is the full step bit for
/// bit and that the hot path was the one taken (full fixes, structured model).
fn worst_difference(
    hot: &LinearGaussian<f64, 4, 2>,
    reference: &LinearGaussian<f64, 4, 2>,
    form: CovarianceUpdate,
    prior: &Gaussian<f64, 4>,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let general = reference.clone().without_structure();
    assert!(!general.observation_is_selection() && !general.transition_is_kinematic());
    let fast = KalmanFilter::new(hot).with_covariance_update(form);
    let oracle = KalmanFilter::new(&general);
    let mut x = *prior;
    let mut worst = 0f64;
    for _ in 0..20 {
        let y = Vector2::from_fn(|_, _| rng.random_range(-100.0..100.0));
        // Mostly full fixes (the hot path), some partial and lost ones.
        let f = match rng.random_range(0..8) {
            0 => Fix::missing(),
            1 => Fix::partial([Some(y[0]), None]),
            2 => Fix::partial([None, Some(y[1])]),
            _ => Fix::full(y),
        };
        let (pf, po) = (fast.predict(&x), oracle.predict(&x));
        worst = worst.max(rel_diff(&pf, &po));
        let uf = fast.update(&po, &f).unwrap();
        let uo = oracle.update(&po, &f).unwrap();
        worst = worst.max(rel_diff(&uf.posterior, &uo.posterior));
        let scalar = |a: f64, b: f64| (a - b).abs() / b.abs().max(1.0);
        worst = worst.max(scalar(uf.nis, uo.nis));
        worst = worst.max(scalar(uf.log_likelihood, uo.log_likelihood));
        assert_eq!(uf.observed, uo.observed);
        let ds = (uf.innovation_cov - uo.innovation_cov).amax();
        worst = worst.max(ds / uo.innovation_cov.amax().max(1.0));
        let full = fast.step(&x, &f).unwrap().posterior;
        assert_eq!(fast.step_lean(&x, &f).unwrap(), full);
        assert_eq!(fast.update_lean(&po, &f).unwrap(), uf.posterior);
        // Exactly symmetric, as the default's outputs.
        assert_eq!(uf.posterior.cov, uf.posterior.cov.transpose());
        x = uo.posterior;
    }
    worst
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x72b8c7af),
        ..ProptestConfig::default()
    })]

    /// The hot path equals the general dense filter to rounding.
    #[test]
    fn hot_positions_path_matches_the_general_filter(seed in any::<u64>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = model(&mut rng, 1.0);
        let x = state(&mut rng);
        let d = worst_difference(&m, &m, CovarianceUpdate::JosephUpper, &x, &mut rng);
        prop_assert!(d <= TOL, "worst relative difference {:e}", d);
    }
}

/// Negative control 1: against a general filter with `R` one part per million too large
/// the comparison fails for every seed (the posterior moves by about 1e-6 of `K R Kᵀ`,
/// ~1e-7 relative, three orders of magnitude above `TOL`).
#[test]
fn hot_positions_comparison_rejects_a_reference_with_r_one_ppm_off() {
    for seed in 0..32 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = model(&mut rng, 1.0);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let wrong = model(&mut rng, 1.0 + 1e-6);
        let x = state(&mut rng);
        let d = worst_difference(&m, &wrong, CovarianceUpdate::JosephUpper, &x, &mut rng);
        assert!(d > TOL, "seed {seed}: {d:e} not told apart");
    }
}

/// Negative control 2 (the obvious cheaper implementation): the short form `P - K C P`
/// on the structured model, where it cancels — a radar variance `r = 1e-10` against a
/// diagonal prior variance `a = 1e8` — is far from the closed form `a r / (a + r)` of the
/// posterior position variance, which the hot path, being Joseph's form, keeps to a few
/// rounding errors.
#[test]
fn hot_positions_keep_joseph_accuracy_where_the_short_form_cancels() {
    let model =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(0.5).unwrap(), 1.0, 1e-5)
            .unwrap();
    let (a, r): (f64, f64) = (1e8, model.obs_cov()[(0, 0)]);
    let prior = Gaussian::new(
        Vector4::new(1.0, 2.0, 0.5, -0.5),
        Matrix4::from_diagonal(&Vector4::new(a, a, 1e4, 1e4)),
    )
    .unwrap();
    let fix = Fix::full(Vector2::new(3.0, -1.0));
    let exact = a * r / (a + r);
    let err = |form: CovarianceUpdate| {
        let u = KalmanFilter::new(&model)
            .with_covariance_update(form)
            .update(&prior, &fix)
            .unwrap()
            .posterior;
        let worst = (0..2)
            .map(|i| (u.cov[(i, i)] - exact).abs())
            .fold(0.0, f64::max);
        worst / exact
    };
    let hot = err(CovarianceUpdate::JosephUpper);
    let short = err(CovarianceUpdate::Standard);
    assert!(hot < 1e-12, "hot path relative error {hot:e}");
    assert!(
        short > 1e-3,
        "short form relative error {short:e}: not told apart"
    );
}
