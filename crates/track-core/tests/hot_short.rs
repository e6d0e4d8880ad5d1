//! Issue 14 (session B): the structured hot path of `CovarianceUpdate::Standard`
//! (`src/hot.rs`, `update_positions_short`: the short form `P - K C P` on the upper
//! triangle for the paper's radar `C = [I 0]`, the form of the hand-written baseline
//! `hand_kf::step_struct_cv`) against the oracle the brief names: the general dense filter
//! with the same form on the same model with its structure removed
//! (`LinearGaussian::without_structure`: dense `T P Tᵀ`, `C P Cᵀ` and `P - K (P Cᵀ)ᵀ`
//! symmetrised), step by step along random tracks with full, partial and lost fixes.
//! Predicted and filtered beliefs, innovation covariances, NIS and log-likelihood terms
//! agree to rounding; the lean step is the full step bit for bit; the output is exactly
//! symmetric.
//!
//! Negative controls: the comparison fails against a general filter whose `R` is one part
//! per million off (an algebra slip or a dropped term moves the posterior far more), and
//! against the general filter with Joseph's form (so the fast path really is the short
//! form, not a faster Joseph: they differ by far more than rounding where the short
//! form cancels, tiny `R` against a broad prior).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Fix, Gaussian, KalmanFilter, LinearGaussian,
    position_observation,
};

/// 1e4 unit roundoffs, as `tests/hot_positions.rs`: the same algebra with products
/// grouped otherwise and the upper triangle mirrored instead of averaged.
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

/// The worst relative difference between `Standard` on the structured `hot` model and
/// the general filter with `oracle_form` on `reference` (structure removed) along a
/// 20-step track, both sides stepped from the reference's state. Asserts the lean step
/// is the full step bit for bit and that the output is exactly symmetric.
fn worst_difference(
    hot: &LinearGaussian<f64, 4, 2>,
    reference: &LinearGaussian<f64, 4, 2>,
    oracle_form: CovarianceUpdate,
    prior: &Gaussian<f64, 4>,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let general = reference.clone().without_structure();
    assert!(!general.observation_is_selection() && !general.transition_is_kinematic());
    let fast = KalmanFilter::new(hot).with_covariance_update(CovarianceUpdate::Standard);
    let oracle = KalmanFilter::new(&general).with_covariance_update(oracle_form);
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
        let dv = (uf.innovation - uo.innovation).amax();
        worst = worst.max(dv / uo.innovation.amax().max(1.0));
        let full = fast.step(&x, &f).unwrap().posterior;
        assert_eq!(fast.step_lean(&x, &f).unwrap(), full);
        assert_eq!(fast.update_lean(&po, &f).unwrap(), uf.posterior);
        assert_eq!(uf.posterior.cov, uf.posterior.cov.transpose());
        x = uo.posterior;
    }
    worst
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x4f505244),
        ..ProptestConfig::default()
    })]

    /// The short-form hot path equals the general dense filter's short form to rounding.
    #[test]
    fn hot_short_path_matches_the_general_short_form(seed in any::<u64>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = model(&mut rng, 1.0);
        let x = state(&mut rng);
        let d = worst_difference(&m, &m, CovarianceUpdate::Standard, &x, &mut rng);
        prop_assert!(d <= TOL, "worst relative difference {:e}", d);
    }
}

/// Negative control 1: against a general short-form filter with `R` one part per million
/// too large the comparison fails for every seed (about 1e-7 relative, three orders of
/// magnitude above `TOL`).
#[test]
fn hot_short_comparison_rejects_a_reference_with_r_one_ppm_off() {
    for seed in 0..32 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = model(&mut rng, 1.0);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let wrong = model(&mut rng, 1.0 + 1e-6);
        let x = state(&mut rng);
        let d = worst_difference(&m, &wrong, CovarianceUpdate::Standard, &x, &mut rng);
        assert!(d > TOL, "seed {seed}: {d:e} not told apart");
    }
}

/// Negative control 2: the fast path is the short form the user asked for, not Joseph's.
/// Where the short form cancels (a radar variance `r = 1e-10` against a prior position
/// variance `a = 1e8`), the structured `Standard` update is far from the closed form
/// `a r / (a + r)` exactly as the general short form is (both relative errors above
/// 1e-3), while the general Joseph form keeps it to rounding: a fast path that computed
/// Joseph's form (or anything else more accurate) would fail the first assertion.
#[test]
fn hot_short_is_the_short_form_where_it_cancels() {
    let model =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(0.5).unwrap(), 1.0, 1e-5)
            .unwrap();
    let general = model.clone().without_structure();
    let (a, r): (f64, f64) = (1e8, model.obs_cov()[(0, 0)]);
    let prior = Gaussian::new(
        Vector4::new(1.0, 2.0, 0.5, -0.5),
        Matrix4::from_diagonal(&Vector4::new(a, a, 1e4, 1e4)),
    )
    .unwrap();
    let fix = Fix::full(Vector2::new(3.0, -1.0));
    let exact = a * r / (a + r);
    let err = |m: &LinearGaussian<f64, 4, 2>, form: CovarianceUpdate| {
        let u = KalmanFilter::new(m)
            .with_covariance_update(form)
            .update(&prior, &fix)
            .unwrap()
            .posterior;
        let worst = (0..2)
            .map(|i| (u.cov[(i, i)] - exact).abs())
            .fold(0.0, f64::max);
        worst / exact
    };
    let hot = err(&model, CovarianceUpdate::Standard);
    let general_short = err(&general, CovarianceUpdate::Standard);
    let joseph = err(&general, CovarianceUpdate::Joseph);
    assert!(hot > 1e-3, "hot short-form relative error {hot:e}");
    assert!(general_short > 1e-3, "general short form {general_short:e}");
    assert!(joseph < 1e-12, "Joseph relative error {joseph:e}");
}
