//! `CovarianceUpdate::JosephUpper` (issue 14): Joseph's form evaluated as `L P - F Kᵀ` on
//! the upper triangle, with the predict's `T P Tᵀ + Q` on the upper triangle. Checked
//! against the default `CovarianceUpdate::Joseph` (the oracle: the same algebra in the
//! existing evaluation) over random dense models and models with the paper's structure,
//! full, partial and lost fixes, in f64 and f32: predicted and filtered beliefs, NIS and
//! log-likelihood terms agree to rounding; its lean step equals its full step bit for bit;
//! it rejects what Joseph rejects. Negative control: the same comparison against a Joseph
//! filter whose radar covariance is off by one part per million fails.
//!
//! Its symmetry, eigenvalue bound and definiteness are tested beside Joseph's in
//! `tests/joseph.rs`, its accuracy where the short form cancels in `tests/consistency.rs`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::{UPPER_VS_JOSEPH_F32, UPPER_VS_JOSEPH_F64};
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Fix, Gaussian, KalmanFilter, LinearGaussian, Real,
    position_observation,
};

/// A random model (as in `tests/lean.rs`): dense `T`, `Q`, `C`, `R`, or the paper's
/// structure (viscous target, position radar) with random parameters. `r_scale`
/// multiplies `R` (the negative control's wrong reference).
fn model(rng: &mut ChaCha8Rng, structured: bool, r_scale: f64) -> LinearGaussian<f64, 4, 2> {
    let b = Matrix2::from_fn(|_, _| rng.random_range(-2.0..2.0));
    let r = (b * b.transpose() + Matrix2::identity() * rng.random_range(0.01..10.0)) * r_scale;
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
fn fix<T: Real>(y: Vector2<T>, mask: u8) -> Fix<T, 2> {
    Fix::partial([
        (mask & 1 != 0).then_some(y[0]),
        (mask & 2 != 0).then_some(y[1]),
    ])
}

fn cast_model(m: &LinearGaussian<f64, 4, 2>) -> LinearGaussian<f32, 4, 2> {
    let c = m.observation().cast::<f32>();
    let m32 = LinearGaussian::from_matrices(
        m.transition().cast::<f32>(),
        m.process_cov().cast::<f32>(),
        c,
        m.obs_cov().cast::<f32>(),
    )
    .unwrap();
    assert_eq!(m32.observation_is_selection(), m.observation_is_selection());
    m32
}

/// `max |a - b| / max(1, max |b|)` over a belief's mean and covariance (in f64).
fn rel_diff<T: Real>(a: &Gaussian<T, 4>, b: &Gaussian<T, 4>) -> f64 {
    let f = |x: T| track_core::to_f64(x);
    let am = a.mean.map(f);
    let bm = b.mean.map(f);
    let ac = a.cov.map(f);
    let bc = b.cov.map(f);
    let dm = (am - bm).amax() / bm.amax().max(1.0);
    let dc = (ac - bc).amax() / bc.amax().max(1.0);
    dm.max(dc)
}

/// The worst relative difference between `JosephUpper` and `reference` (Joseph, on
/// `reference_model`) over a 20-step random track: predicted, filtered, NIS and
/// log-likelihood term at every step, both sides stepped from the reference's state (so
/// that rounding does not compound). Also asserts the lean step and the batch filter.
fn worst_difference<T: Real>(
    upper_model: &LinearGaussian<T, 4, 2>,
    reference_model: &LinearGaussian<T, 4, 2>,
    prior: &Gaussian<T, 4>,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let upper =
        KalmanFilter::new(upper_model).with_covariance_update(CovarianceUpdate::JosephUpper);
    let joseph = KalmanFilter::new(reference_model);
    let mut x = *prior;
    let mut worst = 0f64;
    let mut fixes = Vec::new();
    for _ in 0..20 {
        let y =
            Vector2::from_fn(|_, _| nalgebra::convert::<f64, T>(rng.random_range(-100.0..100.0)));
        let mask: u8 = rng.random_range(0..4);
        let f = fix(y, mask);
        fixes.push(f);
        let (pu, pj) = (upper.predict(&x), joseph.predict(&x));
        worst = worst.max(rel_diff(&pu, &pj));
        let uu = upper.update(&pj, &f).unwrap();
        let uj = joseph.update(&pj, &f).unwrap();
        worst = worst.max(rel_diff(&uu.posterior, &uj.posterior));
        let scalar = |a: T, b: T| {
            let (a, b) = (track_core::to_f64(a), track_core::to_f64(b));
            (a - b).abs() / b.abs().max(1.0)
        };
        worst = worst.max(scalar(uu.nis, uj.nis));
        worst = worst.max(scalar(uu.log_likelihood, uj.log_likelihood));
        // Its own lean step: the full step's posterior, bit for bit.
        let full = upper.step(&x, &f).unwrap().posterior;
        assert_eq!(upper.step_lean(&x, &f).unwrap(), full);
        assert_eq!(upper.update_lean(&pj, &f).unwrap(), uu.posterior);
        x = uj.posterior;
    }
    // The batch filter is its steps, bit for bit.
    let out = upper.filter(prior, &fixes).unwrap();
    let mut s = *prior;
    for (k, f) in fixes.iter().enumerate() {
        let p = upper.predict(&s);
        assert_eq!(out.predicted[k], p);
        let u = upper.update(&p, f).unwrap();
        assert_eq!(out.filtered[k], u.posterior);
        assert_eq!(out.log_likelihood_terms[k], u.log_likelihood);
        s = u.posterior;
    }
    worst
}

const CASES: u64 = 200;

#[test]
fn joseph_upper_matches_joseph_to_rounding_in_f64() {
    let mut worst = 0f64;
    for seed in 0..CASES {
        for structured in [false, true] {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let m = model(&mut rng, structured, 1.0);
            let x = state(&mut rng);
            worst = worst.max(worst_difference(&m, &m, &x, &mut rng));
        }
    }
    assert!(
        worst <= UPPER_VS_JOSEPH_F64,
        "worst relative difference {worst:e}"
    );
}

#[test]
fn joseph_upper_matches_joseph_to_rounding_in_f32() {
    let mut worst = 0f64;
    for seed in 0..CASES {
        for structured in [false, true] {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let m = cast_model(&model(&mut rng, structured, 1.0));
            let x = state(&mut rng);
            let x = Gaussian {
                mean: x.mean.cast::<f32>(),
                cov: x.cov.cast::<f32>(),
            };
            worst = worst.max(worst_difference(&m, &m, &x, &mut rng));
        }
    }
    assert!(
        worst <= UPPER_VS_JOSEPH_F32,
        "worst relative difference {worst:e}"
    );
}

/// The negative control: against a Joseph filter whose `R` is one part per million too
/// large, the f64 comparison fails for every seed, on both paths (the posterior moves by
/// about 1e-6 of `K R Kᵀ`, far above the tolerance).
#[test]
fn joseph_upper_comparison_rejects_a_reference_with_r_one_ppm_off() {
    for seed in 0..32 {
        for structured in [false, true] {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let m = model(&mut rng, structured, 1.0);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let wrong = model(&mut rng, structured, 1.0 + 1e-6);
            let x = state(&mut rng);
            let d = worst_difference(&m, &wrong, &x, &mut rng);
            assert!(
                d > UPPER_VS_JOSEPH_F64,
                "seed {seed}, structured {structured}: {d:e} not told apart"
            );
        }
    }
}

/// The same errors as Joseph's, and a lost fix returns the prediction.
#[test]
fn joseph_upper_rejects_what_joseph_rejects() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for structured in [false, true] {
        let m = model(&mut rng, structured, 1.0);
        let upper = KalmanFilter::new(&m).with_covariance_update(CovarianceUpdate::JosephUpper);
        let joseph = KalmanFilter::new(&m);
        let x = state(&mut rng);
        assert_eq!(
            upper.step_lean(&x, &Fix::missing()).unwrap(),
            upper.predict(&x)
        );
        for f in [
            Fix::full(Vector2::new(f64::NAN, 1.0)),
            Fix::full(Vector2::new(1e300, -1e300)),
            Fix::partial([Some(1e305), None]),
        ] {
            let a = upper.step(&x, &f).map(|u| u.posterior);
            let b = upper.step_lean(&x, &f);
            let j = joseph.step(&x, &f).map(|u| u.posterior);
            assert!(a.is_err(), "{f:?}");
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
            assert_eq!(format!("{a:?}"), format!("{j:?}"));
        }
    }
}
