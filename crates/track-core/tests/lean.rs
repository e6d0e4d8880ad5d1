//! `KalmanFilter::step_lean` / `update_lean` (issue 14) against the full
//! `KalmanFilter::step` / `update`: over random models (dense and with the paper's
//! structure, both covariance forms) and random fixes (full, partial, lost), the lean
//! posterior equals the full one bit for bit, and the two reject the same inputs with the
//! same error. Negative control: the same comparison against a full step that wrongly
//! treats a lost component as observed must fail.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Fix, Gaussian, KalmanFilter, LinearGaussian,
    position_observation,
};

/// A random model: dense `T`, `Q`, `C`, `R`, or the paper's structure (viscous target,
/// position radar) with random parameters.
fn model(rng: &mut ChaCha8Rng, structured: bool) -> LinearGaussian<f64, 4, 2> {
    let b = Matrix2::from_fn(|_, _| rng.random_range(-2.0..2.0));
    let r = b * b.transpose() + Matrix2::identity() * rng.random_range(0.01..10.0);
    if structured {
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
    } else {
        let t = Matrix4::from_fn(|_, _| rng.random_range(-1.2..1.2));
        let a = Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let q = a * a.transpose() + Matrix4::identity() * 0.01;
        let c = Matrix2x4::from_fn(|_, _| rng.random_range(-1.5..1.5));
        LinearGaussian::from_matrices(t, q, c, r).unwrap()
    }
}

fn state(rng: &mut ChaCha8Rng) -> Gaussian<f64, 4> {
    let a = Matrix4::from_fn(|_, _| rng.random_range(-3.0..3.0));
    let cov = a * a.transpose() + Matrix4::identity() * 0.1;
    let mean = Vector4::from_fn(|_, _| rng.random_range(-50.0..50.0));
    Gaussian::new(mean, (cov + cov.transpose()) * 0.5).unwrap()
}

/// `mask` bit `i` set: component `i` observed.
fn fix(y: Vector2<f64>, mask: u8) -> Fix<f64, 2> {
    Fix::partial([
        (mask & 1 != 0).then_some(y[0]),
        (mask & 2 != 0).then_some(y[1]),
    ])
}

/// Steps a random track with both variants side by side; `Err` names the first
/// difference. `wrong_full` makes the full side observe every component (the negative
/// control's deliberately wrong reference).
fn compare(seed: u64, structured: bool, standard: bool, wrong_full: bool) -> Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = model(&mut rng, structured);
    let form = if standard {
        CovarianceUpdate::Standard
    } else {
        CovarianceUpdate::Joseph
    };
    let kf = KalmanFilter::new(&m).with_covariance_update(form);
    let mut full = state(&mut rng);
    let mut lean = full;
    for k in 0..20 {
        let y = Vector2::from_fn(|_, _| rng.random_range(-100.0..100.0));
        let mask: u8 = rng.random_range(0..4);
        let f = fix(y, mask);
        let f_full = if wrong_full { Fix::full(y) } else { f };
        let a = kf.step(&full, &f_full).map(|u| u.posterior);
        let b = kf.step_lean(&lean, &f);
        match (a, b) {
            (Ok(a), Ok(b)) => {
                if a != b {
                    return Err(format!("step {k} (mask {mask}): {a:?} != {b:?}"));
                }
                full = a;
                lean = b;
            }
            (a, b) => return Err(format!("step {k}: {a:?} vs {b:?}")),
        }
        // The update alone, from the same prior.
        let p = kf.predict(&full);
        let ua = kf.update(&p, &f_full).map(|u| u.posterior);
        let ub = kf.update_lean(&p, &f);
        if ua != ub {
            return Err(format!("update {k}: {ua:?} vs {ub:?}"));
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xe8d50c1),
        ..ProptestConfig::default()
    })]

    #[test]
    fn lean_step_matches_full_step(seed in any::<u64>(), structured in any::<bool>(), standard in any::<bool>()) {
        prop_assert_eq!(compare(seed, structured, standard, false), Ok(()));
    }
}

/// The negative control: a reference that observes the lost components differs, so the
/// comparison above can fail. Over 32 seeds each track of 20 steps has lost components
/// with probability 1 - (1/4)^20; every seed must be caught.
#[test]
fn lean_step_rejects_a_reference_that_ignores_lost_components() {
    for seed in 0..32 {
        for (structured, standard) in [(false, false), (true, false), (true, true)] {
            assert!(
                compare(seed, structured, standard, true).is_err(),
                "seed {seed}: the wrong reference was not told apart"
            );
        }
    }
}

/// A lost fix returns the prediction; the lean step, like the full one, leaves it as is.
#[test]
fn lean_step_on_a_lost_fix_returns_the_prediction() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for structured in [false, true] {
        let m = model(&mut rng, structured);
        let kf = KalmanFilter::new(&m);
        let x = state(&mut rng);
        assert_eq!(kf.step_lean(&x, &Fix::missing()).unwrap(), kf.predict(&x));
    }
}

/// The same errors: a non-finite fix component, and a fix so large the update overflows.
#[test]
fn lean_step_errors_as_the_full_step() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for structured in [false, true] {
        let m = model(&mut rng, structured);
        let kf = KalmanFilter::new(&m);
        let x = state(&mut rng);
        for f in [
            Fix::full(Vector2::new(f64::NAN, 1.0)),
            Fix::full(Vector2::new(1e300, -1e300)),
            Fix::partial([Some(1e305), None]),
        ] {
            let a = kf.step(&x, &f).map(|u| u.posterior);
            let b = kf.step_lean(&x, &f);
            assert!(a.is_err(), "{f:?}");
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
    }
}
