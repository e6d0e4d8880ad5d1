//! In-place rescaling of a model's noise (`set_process_cov_scaled`,
//! `set_obs_cov_scaled`) against the model built from scratch with the scaled matrices,
//! and its typed errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, SMatrix, Vector4};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Error, FilterOutput, Gaussian, LinearGaussian, PaperModel,
    filter_steps, simulate,
};

/// A random covariance `A Aᵀ + floor I`.
fn cov<const S: usize>(entries: &[f64], floor: f64) -> SMatrix<f64, S, S> {
    let a = SMatrix::<f64, S, S>::from_iterator(entries.iter().copied());
    a * a.transpose() + SMatrix::identity() * floor
}

/// A scale spread over twelve orders of magnitude.
fn scale() -> impl Strategy<Value = f64> {
    (-6.0f64..6.0).prop_map(|e| 10f64.powf(e))
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/rescale.txt"))),
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x92caa86e),
        ..ProptestConfig::default()
    })]

    /// A working copy whose noise was set to anything before (so the call overwrites, it
    /// does not scale cumulatively) equals, bit for bit, the model built from scratch by
    /// `from_matrices(T, q Q, C, r R)` (whose symmetrisation leaves the already symmetric
    /// products as they are), structure included; and `with_noise_scales` agrees.
    #[test]
    fn in_place_rescale_equals_the_model_built_from_scratch(
        t in proptest::collection::vec(-1.1f64..1.1, 16),
        q in proptest::collection::vec(-1.0f64..1.0, 16),
        c in proptest::collection::vec(-1.5f64..1.5, 8),
        r in proptest::collection::vec(-1.0f64..1.0, 4),
        selection in any::<bool>(),
        q_scale in scale(),
        r_scale in scale(),
        before in (scale(), scale()),
    ) {
        let transition = SMatrix::<f64, 4, 4>::from_iterator(t);
        let observation = if selection {
            track_core::position_observation().unwrap()
        } else {
            SMatrix::<f64, 2, 4>::from_iterator(c)
        };
        let unit = LinearGaussian::from_matrices(
            transition,
            cov::<4>(&q, 0.05),
            observation,
            cov::<2>(&r, 0.1),
        )
        .unwrap();
        let mut working = unit.with_noise_scales(before.0, before.1).unwrap();
        working.set_process_cov_scaled(&unit, q_scale).unwrap();
        working.set_obs_cov_scaled(&unit, r_scale).unwrap();
        let scratch = LinearGaussian::from_matrices(
            *unit.transition(),
            unit.process_cov() * q_scale,
            *unit.observation(),
            unit.obs_cov() * r_scale,
        )
        .unwrap();
        prop_assert_eq!(&working, &scratch);
        prop_assert_eq!(&working, &unit.with_noise_scales(q_scale, r_scale).unwrap());
        prop_assert_eq!(working.observation_is_selection(), selection);
    }
}

/// The Student-t use: per-step copies made once, `R_k = s² R1 / w_k` set in place, give
/// the filter output of per-step models built from scratch, bit for bit.
#[test]
fn per_step_models_rescaled_in_place_filter_like_models_built_from_scratch() {
    let unit =
        PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, 1.0).unwrap();
    let prior = Gaussian::new(Vector4::zeros(), SMatrix::identity() * 25.0).unwrap();
    let sim = simulate(&&unit, &prior, 40, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
    let weights: Vec<f64> = (0..40).map(|k| 0.05 + f64::from(k % 7) * 0.4).collect();
    let mut working = vec![unit.clone(); 40];
    let mut scratch = Vec::new();
    for (m, &w) in working.iter_mut().zip(&weights) {
        m.set_process_cov_scaled(&unit, 0.8).unwrap();
        m.set_obs_cov_scaled(&unit, 16.0 / w).unwrap();
        scratch.push(
            LinearGaussian::from_matrices(
                *unit.transition(),
                unit.process_cov() * 0.8,
                *unit.observation(),
                unit.obs_cov() * (16.0 / w),
            )
            .unwrap(),
        );
    }
    let mut a = FilterOutput::with_capacity(40);
    let mut b = FilterOutput::with_capacity(40);
    let joseph = CovarianceUpdate::Joseph;
    filter_steps(&working.as_slice(), joseph, &prior, &sim.fixes, &mut a).unwrap();
    filter_steps(&scratch.as_slice(), joseph, &prior, &sim.fixes, &mut b).unwrap();
    assert_eq!(a, b);
    // The weights matter: unweighted models filter differently.
    let mut plain = FilterOutput::with_capacity(40);
    let flat = unit.with_noise_scales(0.8, 16.0).unwrap();
    filter_steps(&&flat, joseph, &prior, &sim.fixes, &mut plain).unwrap();
    assert_ne!(a.log_likelihood, plain.log_likelihood);
}

/// A non-finite or out-of-domain scale, or a product that overflows, is a typed error
/// and leaves the model as it was.
#[test]
fn bad_in_place_scales_are_typed_errors_and_change_nothing() {
    let unit =
        PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, 4.0).unwrap();
    let mut m = unit.with_noise_scales(2.0, 3.0).unwrap();
    let before = m.clone();
    for s in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, 0.0, -0.0] {
        let err = m.set_obs_cov_scaled(&unit, s).unwrap_err();
        assert!(
            matches!(
                err,
                Error::InvalidParameter {
                    name: "measurement noise scale",
                    ..
                }
            ),
            "{s}: {err}"
        );
        assert_eq!(m, before);
    }
    for s in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, -1e-300] {
        let err = m.set_process_cov_scaled(&unit, s).unwrap_err();
        assert!(
            matches!(
                err,
                Error::InvalidParameter {
                    name: "process noise scale",
                    ..
                }
            ),
            "{s}: {err}"
        );
        assert_eq!(m, before);
    }
    // R = 16 I times f64::MAX overflows; so does a Q whose largest entry exceeds 1.
    let err = m.set_obs_cov_scaled(&unit, f64::MAX).unwrap_err();
    assert!(
        matches!(
            err,
            Error::NonFinite {
                what: "scaled measurement covariance R",
                index: 0
            }
        ),
        "{err}"
    );
    let loud = unit.with_noise_scales(100.0, 1.0).unwrap();
    assert!(loud.process_cov().max() > 1.0);
    let err = m.set_process_cov_scaled(&loud, f64::MAX).unwrap_err();
    assert!(matches!(err, Error::NonFinite { .. }), "{err}");
    assert_eq!(m, before);
    // Zero process noise is allowed (a deterministic motion), zero measurement noise not.
    m.set_process_cov_scaled(&unit, 0.0).unwrap();
    assert_eq!(*m.process_cov(), SMatrix::<f64, 4, 4>::zeros());
    assert_eq!(*m.obs_cov(), Matrix2::identity() * 48.0);
}
