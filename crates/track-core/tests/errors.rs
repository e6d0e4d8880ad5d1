//! Bad input gets a typed error naming what is wrong, never a panic.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use nalgebra::{Matrix2, Matrix4, SMatrix, Vector2, Vector4};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Error, Fix, Forecast, Gaussian, IrregularModel, KalmanFilter, LinearGaussian,
    filter_steps, nees, position_observation, simulate,
};

fn model() -> LinearGaussian<f64, 4, 2> {
    let target = ContinuousModel::uniform_motion(0.5).unwrap();
    LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 25.0,
    )
    .unwrap()
}

#[test]
fn non_finite_model_entries_are_rejected_with_their_name() {
    let m = model();
    let mut t = *m.transition();
    t[(1, 3)] = f64::NAN;
    let err = LinearGaussian::from_matrices(t, *m.process_cov(), *m.observation(), *m.obs_cov())
        .unwrap_err();
    assert!(
        matches!(
            err,
            Error::NonFinite {
                what: "transition T",
                index: 13
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("transition T"));
}

#[test]
fn non_psd_or_asymmetric_covariances_are_rejected() {
    let m = model();
    let mut q = *m.process_cov();
    q[(0, 0)] = -1.0;
    assert!(matches!(
        LinearGaussian::from_matrices(*m.transition(), q, *m.observation(), *m.obs_cov()),
        Err(Error::NotPositiveSemiDefinite {
            matrix: "process covariance Q",
            ..
        })
    ));
    let mut q = *m.process_cov();
    q[(0, 2)] += 0.1;
    let err = LinearGaussian::from_matrices(*m.transition(), q, *m.observation(), *m.obs_cov())
        .unwrap_err();
    assert!(
        matches!(
            err,
            Error::NotSymmetric {
                matrix: "process covariance Q",
                row: 0,
                col: 2,
                ..
            }
        ),
        "{err}"
    );
    // R must be positive definite, a PSD-but-singular R is refused.
    let r = Matrix2::new(1.0, 0.0, 0.0, 0.0);
    assert!(matches!(
        LinearGaussian::from_matrices(*m.transition(), *m.process_cov(), *m.observation(), r),
        Err(Error::NotPositiveDefinite {
            matrix: "measurement covariance R",
            ..
        })
    ));
    assert!(matches!(
        Gaussian::new(
            Vector4::zeros(),
            Matrix4::from_diagonal(&Vector4::new(1.0, -2.0, 1.0, 1.0))
        ),
        Err(Error::NotPositiveSemiDefinite { .. })
    ));
}

#[test]
fn a_singular_but_psd_process_noise_is_accepted() {
    // A discrete noise that drives only the velocities.
    let mut q = Matrix4::zeros();
    q[(2, 2)] = 1.0;
    q[(3, 3)] = 1.0;
    let m = model();
    assert!(
        LinearGaussian::from_matrices(*m.transition(), q, *m.observation(), *m.obs_cov()).is_ok()
    );
}

#[test]
fn empty_sequences_and_bad_fixes_are_typed_errors() {
    let m = model();
    let kf = KalmanFilter::new(&m);
    let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity()).unwrap();
    assert!(matches!(
        kf.filter(&prior, &[]),
        Err(Error::EmptySequence { what: "fixes" })
    ));
    let fixes = [
        Fix::full(Vector2::new(1.0, 2.0)),
        Fix::full(Vector2::new(f64::INFINITY, 2.0)),
    ];
    assert!(matches!(
        kf.filter(&prior, &fixes),
        Err(Error::NonFinite {
            what: "fix",
            index: 2
        })
    ));
    // A NaN in a lost component is no error: lost components are never read.
    let lost_nan = Fix::partial([Some(1.0), None]);
    assert!(kf.update(&prior, &lost_nan).is_ok());
    let bad_prior = Gaussian {
        mean: Vector4::new(0.0, f64::NAN, 0.0, 0.0),
        cov: Matrix4::identity(),
    };
    assert!(matches!(
        kf.filter(&bad_prior, &fixes[..1]),
        Err(Error::NonFinite {
            what: "prior mean",
            ..
        })
    ));
    assert!(matches!(
        kf.smooth(&Default::default()),
        Err(Error::EmptySequence { .. })
    ));
    assert!(matches!(
        kf.forecast(&prior, 0),
        Err(Error::InvalidParameter {
            name: "horizon",
            ..
        })
    ));
    let models = vec![m.clone()];
    let mut out = Default::default();
    assert!(matches!(
        filter_steps(
            &&models,
            Default::default(),
            &prior,
            &[fixes[0], fixes[0]],
            &mut out
        ),
        Err(Error::DimensionMismatch {
            expected: 2,
            found: 1,
            ..
        })
    ));
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert!(matches!(
        simulate(&&m, &prior, 0, &mut rng),
        Err(Error::EmptySequence { .. })
    ));
}

#[test]
fn singular_innovation_covariance_is_reported_with_its_step() {
    // An indefinite innovation covariance, from a prior whose covariance was corrupted
    // after validation (its fields are public).
    let m = model();
    let broken = Gaussian {
        mean: Vector4::zeros(),
        cov: Matrix4::from_diagonal(&Vector4::new(-100.0, 1.0, 1.0, 1.0)),
    };
    let err = KalmanFilter::new(&m)
        .update(&broken, &Fix::full(Vector2::new(1.0, 1.0)))
        .unwrap_err();
    assert_eq!(
        err,
        Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step: None
        }
    );
    let fixes = [Fix::full(Vector2::new(1.0, 1.0))];
    assert!(KalmanFilter::new(&m).filter(&broken, &fixes).is_err());
}

#[test]
fn irregular_and_forecast_inputs_are_checked() {
    let target = ContinuousModel::<f64, 4>::uniform_motion(0.5).unwrap();
    assert!(matches!(
        IrregularModel::new(
            target.clone(),
            0.0,
            position_observation().unwrap(),
            Matrix2::identity()
        ),
        Err(Error::InvalidParameter {
            name: "interval dt",
            ..
        })
    ));
    let im = IrregularModel::new(
        target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity(),
    )
    .unwrap();
    assert!(im.model_for(-0.5).is_err());
    assert!(matches!(
        im.models_for_times(0.0, &[]),
        Err(Error::EmptySequence { .. })
    ));
    assert!(matches!(
        im.models_for_times(0.0, &[1.0, f64::NAN]),
        Err(Error::NonFinite { index: 1, .. })
    ));
    assert!(matches!(
        Forecast::<f64, 4>::from_paths(3, &[]),
        Err(Error::EmptySequence { .. })
    ));
    assert!(matches!(
        Forecast::<f64, 4>::from_paths(3, &[vec![Vector4::zeros(); 2], vec![Vector4::zeros(); 3]]),
        Err(Error::DimensionMismatch {
            expected: 2,
            found: 3,
            ..
        })
    ));
    assert!(matches!(
        Forecast::from_paths(3, &[vec![Vector4::new(0.0, f64::NAN, 0.0, 0.0)]]),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        position_observation::<f64, 4, 3>(),
        Err(Error::DimensionMismatch { .. })
    ));
    let g = Gaussian::<f64, 4> {
        mean: Vector4::zeros(),
        cov: Matrix4::zeros(),
    };
    assert!(matches!(
        nees(&g, &Vector4::zeros()),
        Err(Error::NotPositiveDefinite { .. })
    ));
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -1e3f64..1e3,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => -1e300f64..1e300,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/errors.txt"))),
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x4adab3a8),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_bad_inputs_never_panic(
        t in proptest::collection::vec(any_f64(), 16),
        q in proptest::collection::vec(any_f64(), 16),
        c in proptest::collection::vec(any_f64(), 8),
        r in proptest::collection::vec(any_f64(), 4),
        m0 in proptest::collection::vec(any_f64(), 4),
        p0 in proptest::collection::vec(any_f64(), 16),
        ys in proptest::collection::vec(proptest::option::of(any_f64()), 0..12),
        g in any_f64(),
        psd in any_f64(),
        dt in any_f64(),
    ) {
        let _ = ContinuousModel::<f64, 4>::viscous(g, psd).and_then(|m| m.discretise(dt));
        let _ = ContinuousModel::new(SMatrix::<f64, 4, 4>::from_iterator(t.clone()), SMatrix::from_iterator(q.clone()))
            .and_then(|m| m.discretise(dt));
        let model = LinearGaussian::from_matrices(
            SMatrix::<f64, 4, 4>::from_iterator(t),
            SMatrix::from_iterator(q),
            SMatrix::<f64, 2, 4>::from_iterator(c),
            SMatrix::<f64, 2, 2>::from_iterator(r),
        );
        let prior = Gaussian::new(Vector4::from_iterator(m0), SMatrix::from_iterator(p0));
        let fixes: Vec<Fix<f64, 2>> = ys.chunks(2).map(|ch| Fix::partial([ch[0], ch.get(1).copied().flatten()])).collect();
        if let (Ok(model), Ok(prior)) = (&model, &prior) {
            let kf = KalmanFilter::new(model);
            if let Ok(out) = kf.filter(prior, &fixes) {
                let _ = kf.smooth(&out);
                let _ = kf.forecast_after(&out, 3);
            }
        }
        // Structurally valid models with random fixes: never a panic, and every Ok result
        // is finite.
        let good = model_for_fixes();
        let kf = KalmanFilter::new(&good);
        let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity()).unwrap();
        if let Ok(out) = kf.filter(&prior, &fixes) {
            prop_assert!(out.log_likelihood.is_finite());
            prop_assert!(out.filtered.iter().all(|g| g.mean.iter().all(|x| x.is_finite())));
        }
    }
}

fn model_for_fixes() -> LinearGaussian<f64, 4, 2> {
    model()
}

#[test]
fn runtime_sized_inputs_of_the_wrong_length_are_rejected() {
    assert!(matches!(
        Fix::<f64, 2>::from_slice(&[Some(1.0)]),
        Err(Error::DimensionMismatch {
            what: "fix",
            expected: 2,
            found: 1
        })
    ));
    assert!(matches!(
        Fix::<f64, 2>::from_slice(&[Some(1.0), Some(f64::NAN)]),
        Err(Error::NonFinite { index: 1, .. })
    ));
    assert_eq!(
        Fix::<f64, 2>::from_slice(&[None, Some(2.0)]).unwrap(),
        Fix::partial([None, Some(2.0)])
    );
    let rows = vec![vec![1.0, 0.0], vec![0.0]];
    assert!(matches!(
        track_core::matrix_from_rows::<f64, 2, 2>(&rows, "R"),
        Err(Error::DimensionMismatch {
            what: "R",
            expected: 2,
            found: 1
        })
    ));
    assert!(matches!(
        track_core::matrix_from_rows::<f64, 3, 2>(&rows, "R"),
        Err(Error::DimensionMismatch {
            expected: 3,
            found: 2,
            ..
        })
    ));
    let m =
        track_core::matrix_from_rows::<f64, 2, 2>(&[vec![1.0, 2.0], vec![3.0, 4.0]], "R").unwrap();
    assert_eq!(m[(0, 1)], 2.0);
    assert!(matches!(
        track_core::vector_from_slice::<f64, 4>(&[1.0, 2.0], "prior_mean"),
        Err(Error::DimensionMismatch {
            what: "prior_mean",
            expected: 4,
            found: 2
        })
    ));
}

#[test]
fn noise_scales_scale_the_covariances_and_bad_scales_are_rejected() {
    let m = model();
    let s = m.with_noise_scales(2.0, 0.5).unwrap();
    assert_eq!(*s.process_cov(), m.process_cov() * 2.0);
    assert_eq!(*s.obs_cov(), m.obs_cov() * 0.5);
    assert!(s.observation_is_selection() && s.transition_is_kinematic());
    assert!(m.with_noise_scales(0.0, 1.0).is_ok());
    for (q, r) in [
        (-1.0, 1.0),
        (1.0, 0.0),
        (f64::NAN, 1.0),
        (1.0, f64::INFINITY),
    ] {
        assert!(
            matches!(
                m.with_noise_scales(q, r),
                Err(Error::InvalidParameter { .. })
            ),
            "{q} {r}"
        );
    }
    assert!(m.with_obs_cov(Matrix2::new(1.0, 2.0, 2.0, 1.0)).is_err());
    assert_eq!(
        *m.with_obs_cov(Matrix2::identity()).unwrap().obs_cov(),
        Matrix2::identity()
    );
}

#[test]
fn position_radar_is_the_paper_observation_and_checks_its_noise() {
    let target = ContinuousModel::<f64, 4>::viscous(0.1, 0.5).unwrap();
    let radar = LinearGaussian::<f64, 4, 2>::position_radar(&target, 1.0, 4.0).unwrap();
    let manual = LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    assert_eq!(radar, manual);
    for bad in [0.0, -1.0, f64::NAN] {
        assert!(matches!(
            LinearGaussian::<f64, 4, 2>::position_radar(&target, 1.0, bad),
            Err(Error::InvalidParameter {
                name: "meas_std",
                ..
            })
        ));
    }
    assert!(matches!(
        LinearGaussian::<f64, 4, 1>::position_radar(&target, 1.0, 1.0),
        Err(Error::DimensionMismatch { .. })
    ));
}
