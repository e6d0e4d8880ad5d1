//! Discretisation (paper eq. 3-5) against closed forms and a published example.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::tolerance::{DISCRETISATION_REL, PUBLISHED_8_DIGITS};
use common::{assert_close_mat, assert_close_slice};
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Matrix4x2, Matrix6, SMatrix};
use proptest::prelude::*;
use track_core::{ContinuousModel, Error, IrregularModel, van_loan};

/// Per axis closed forms of the viscous model, written from the integrals directly (not
/// from the library's series): T = [[1, (1-e^{-gD})/g], [0, e^{-gD}]],
/// Q_pp = q/g² ∫(1-e^{-gs})² ds, Q_pv = q/g ∫(1-e^{-gs}) e^{-gs} ds, Q_vv = q ∫e^{-2gs} ds.
fn viscous_closed_form(g: f64, q: f64, d: f64) -> (Matrix4<f64>, Matrix4<f64>) {
    let (a, b, qpp, qpv, qvv) = if g == 0.0 {
        (d, 1.0, q * d.powi(3) / 3.0, q * d * d / 2.0, q * d)
    } else {
        let e = (-g * d).exp();
        let e2 = (-2.0 * g * d).exp();
        (
            (1.0 - e) / g,
            e,
            q / (g * g) * (d - 2.0 * (1.0 - e) / g + (1.0 - e2) / (2.0 * g)),
            q / g * ((1.0 - e) / g - (1.0 - e2) / (2.0 * g)),
            q * (1.0 - e2) / (2.0 * g),
        )
    };
    let t = Matrix4::new(
        1.0, 0.0, a, 0.0, //
        0.0, 1.0, 0.0, a, //
        0.0, 0.0, b, 0.0, //
        0.0, 0.0, 0.0, b,
    );
    let qm = Matrix4::new(
        qpp, 0.0, qpv, 0.0, //
        0.0, qpp, 0.0, qpv, //
        qpv, 0.0, qvv, 0.0, //
        0.0, qpv, 0.0, qvv,
    );
    (t, qm)
}

#[test]
fn uniform_motion_matches_closed_form() {
    let model = ContinuousModel::<f64, 4>::uniform_motion(0.7).unwrap();
    for d in [0.01, 0.1, 1.0, 2.5, 10.0] {
        let (t, q) = viscous_closed_form(0.0, 0.7, d);
        let fast = model.discretise(d).unwrap();
        let vl = model.discretise_van_loan(d).unwrap();
        assert_close_mat(&fast.transition, &t, DISCRETISATION_REL, "closed T");
        assert_close_mat(&fast.process_cov, &q, DISCRETISATION_REL, "closed Q");
        assert_close_mat(&vl.transition, &t, DISCRETISATION_REL, "Van Loan T");
        assert_close_mat(&vl.process_cov, &q, DISCRETISATION_REL, "Van Loan Q");
    }
}

#[test]
fn viscous_motion_matches_closed_form() {
    // gD from 1e-3 to 10: both sides of the library's series threshold.
    for (g, d) in [
        (0.3, 0.5),
        (0.05, 1.0),
        (1.0, 1.0),
        (2.0, 5.0),
        (0.2, 0.01),
        (0.9, 0.5),
    ] {
        let model = ContinuousModel::<f64, 4>::viscous(g, 2.0).unwrap();
        let (t, q) = viscous_closed_form(g, 2.0, d);
        let fast = model.discretise(d).unwrap();
        let vl = model.discretise_van_loan(d).unwrap();
        // The textbook closed form loses ~ (gD)^-2 digits to cancellation for tiny gD;
        // compare it at a tolerance that reflects that, and the two exact methods tightly.
        let x: f64 = g * d;
        let closed_tol = DISCRETISATION_REL.max(1e-15 / (x * x * x));
        assert_close_mat(&fast.transition, &t, closed_tol, "closed T");
        assert_close_mat(&fast.process_cov, &q, closed_tol, "closed Q");
        assert_close_mat(
            &fast.transition,
            &vl.transition,
            DISCRETISATION_REL,
            "series vs Van Loan T",
        );
        assert_close_mat(
            &fast.process_cov,
            &vl.process_cov,
            DISCRETISATION_REL,
            "series vs Van Loan Q",
        );
    }
}

#[test]
fn viscous_series_is_accurate_for_tiny_viscosity() {
    // g D = 1e-9: the direct formula has lost everything; the series must equal the
    // g = 0 limit to first order in g D.
    let model = ContinuousModel::<f64, 4>::viscous(1e-9, 1.0).unwrap();
    let (t0, q0) = viscous_closed_form(0.0, 1.0, 1.0);
    let d = model.discretise(1.0).unwrap();
    assert_close_mat(&d.transition, &t0, 1e-8, "T near g = 0");
    assert_close_mat(&d.process_cov, &q0, 1e-8, "Q near g = 0");
    let vl = model.discretise_van_loan(1.0).unwrap();
    assert_close_mat(
        &d.process_cov,
        &vl.process_cov,
        DISCRETISATION_REL,
        "series vs Van Loan",
    );
}

#[test]
fn van_loan_reproduces_published_rotation_example() {
    // A = [[0, 1], [-1, 0]], Σ_B = G Gᵀ with G = [0, 2]ᵀ, D = 0.1.
    let a = Matrix2::new(0.0, 1.0, -1.0, 0.0);
    let sigma = Matrix2::new(0.0, 0.0, 0.0, 4.0);
    let d = van_loan(&a, &sigma, 0.1).unwrap();
    let t = Matrix2::new(0.99500417, 0.09983342, -0.09983342, 0.99500417);
    let q = Matrix2::new(0.00133067, 0.01993342, 0.01993342, 0.39866933);
    assert_close_mat(&d.transition, &t, PUBLISHED_8_DIGITS / 1e-3, "T");
    for (x, y) in d.process_cov.iter().zip(q.iter()) {
        assert!((x - y).abs() < PUBLISHED_8_DIGITS, "Q: {x} vs {y}");
    }
    assert!((d.transition[(0, 0)] - 0.1f64.cos()).abs() < 1e-15);
    assert!((d.transition[(0, 1)] - 0.1f64.sin()).abs() < 1e-15);
}

#[test]
fn wrong_final_product_of_van_loan_is_caught_by_the_rotation_example() {
    // The erroneous Q = F12 F22ᵀ differs from the published value by far more than the
    // published precision, so the test above would fail on that bug.
    let a = Matrix2::new(0.0, 1.0, -1.0, 0.0);
    let m = nalgebra::DMatrix::from_row_slice(
        4,
        4,
        &[
            0.0, -0.1, 0.0, 0.0, 0.1, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0, -0.1, 0.0, 0.0, 0.1, 0.0,
        ],
    )
    .exp();
    let f12 = Matrix2::new(m[(0, 2)], m[(0, 3)], m[(1, 2)], m[(1, 3)]);
    let f22 = Matrix2::new(m[(2, 2)], m[(2, 3)], m[(3, 2)], m[(3, 3)]);
    let wrong = f12 * f22.transpose();
    let right = f22.transpose() * f12;
    let published = Matrix2::new(0.00133067, 0.01993342, 0.01993342, 0.39866933);
    assert!((wrong - published).amax() > 100.0 * PUBLISHED_8_DIGITS);
    assert!((right - published).amax() < PUBLISHED_8_DIGITS);
    let _ = a;
}

#[test]
fn three_dimensional_viscous_model_has_three_axes() {
    let model = ContinuousModel::<f64, 6>::viscous(0.3, 1.5).unwrap();
    let d = model.discretise(0.5).unwrap();
    let vl = model.discretise_van_loan(0.5).unwrap();
    assert_close_mat(&d.transition, &vl.transition, DISCRETISATION_REL, "T");
    assert_close_mat(&d.process_cov, &vl.process_cov, DISCRETISATION_REL, "Q");
    let (t4, q4) = viscous_closed_form(0.3, 1.5, 0.5);
    for axis in 0..3 {
        assert!((d.transition[(axis, axis + 3)] - t4[(0, 2)]).abs() < 1e-15);
        assert!((d.process_cov[(axis, axis)] - q4[(0, 0)]).abs() < 1e-15);
    }
    assert_eq!(d.process_cov[(0, 1)], 0.0);
}

#[test]
fn zero_order_hold_input_matrix_matches_closed_form() {
    // F = ∫_0^D e^{As} ds [0; I]: per axis [(D - a)/g, a] with a = (1 - e^{-gD})/g, and
    // [D²/2, D] at g = 0.
    let input = Matrix4x2::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0);
    for (g, d) in [(0.0, 1.0), (0.4, 0.5), (1.5, 2.0)] {
        let model = ContinuousModel::<f64, 4>::viscous(g, 1.0).unwrap();
        let f = model.discretise_input(&input, d).unwrap();
        let (fp, fv) = if g == 0.0 {
            (d * d / 2.0, d)
        } else {
            let a = (1.0 - (-g * d).exp()) / g;
            ((d - a) / g, a)
        };
        let expected = Matrix4x2::new(fp, 0.0, 0.0, fp, fv, 0.0, 0.0, fv);
        assert_close_mat(&f, &expected, DISCRETISATION_REL, "F");
    }
}

#[test]
fn irregular_intervals_reuse_the_nominal_model_and_compute_others() {
    let target = ContinuousModel::<f64, 4>::viscous(0.2, 0.5).unwrap();
    let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let model = IrregularModel::new(target.clone(), 1.0, c, Matrix2::identity() * 9.0).unwrap();
    assert!(matches!(
        model.model_for(1.0).unwrap(),
        std::borrow::Cow::Borrowed(_)
    ));
    let odd = model.model_for(0.37).unwrap();
    let direct = target.discretise_van_loan(0.37).unwrap();
    assert_close_mat(
        odd.transition(),
        &direct.transition,
        DISCRETISATION_REL,
        "T(0.37)",
    );
    assert_close_mat(
        odd.process_cov(),
        &direct.process_cov,
        DISCRETISATION_REL,
        "Q(0.37)",
    );
    // Two half steps compose to one whole step (the semigroup property of exp(A D)).
    let half = model.model_for(0.5).unwrap();
    let whole = model.model_for(1.0).unwrap();
    let t2 = half.transition() * half.transition();
    let q2 =
        half.transition() * half.process_cov() * half.transition().transpose() + half.process_cov();
    assert_close_mat(&t2, whole.transition(), DISCRETISATION_REL, "T semigroup");
    assert_close_mat(&q2, whole.process_cov(), DISCRETISATION_REL, "Q semigroup");
    let models = model.models_for_times(0.0, &[1.0, 1.4, 3.0]).unwrap();
    assert_eq!(models.len(), 3);
    assert_close_mat(
        models[2].transition(),
        model.model_for(1.6).unwrap().transition(),
        0.0,
        "T(1.6)",
    );
    assert!(matches!(
        model.models_for_times(0.0, &[1.0, 1.0]),
        Err(Error::InvalidParameter {
            name: "fix time",
            ..
        })
    ));
}

#[test]
fn bad_continuous_parameters_are_typed_errors() {
    assert!(matches!(
        ContinuousModel::<f64, 4>::viscous(-0.1, 1.0),
        Err(Error::InvalidParameter {
            name: "viscosity",
            ..
        })
    ));
    assert!(matches!(
        ContinuousModel::<f64, 4>::viscous(0.1, f64::NAN),
        Err(Error::InvalidParameter {
            name: "accel_psd",
            ..
        })
    ));
    assert!(matches!(
        ContinuousModel::<f64, 3>::viscous(0.1, 1.0),
        Err(Error::InvalidParameter {
            name: "state size",
            ..
        })
    ));
    let m = ContinuousModel::<f64, 4>::uniform_motion(1.0).unwrap();
    for dt in [0.0, -1.0, f64::INFINITY, f64::NAN] {
        assert!(m.discretise(dt).is_err(), "dt = {dt}");
    }
    let mut sigma = Matrix4::zeros();
    sigma[(2, 2)] = -1.0;
    assert!(matches!(
        ContinuousModel::new(Matrix4::zeros(), sigma),
        Err(Error::NotPositiveSemiDefinite { .. })
    ));
    sigma[(2, 2)] = 1.0;
    sigma[(0, 1)] = 0.5;
    assert!(matches!(
        ContinuousModel::new(Matrix4::zeros(), sigma),
        Err(Error::NotSymmetric { .. })
    ));
    let mut a = Matrix6::zeros();
    a[(0, 0)] = f64::NAN;
    assert!(matches!(
        ContinuousModel::new(a, Matrix6::zeros()),
        Err(Error::NonFinite {
            what: "drift A",
            ..
        })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/discretisation.txt"))),
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xaf0f10f1),
        ..ProptestConfig::default()
    })]

    #[test]
    fn closed_form_equals_van_loan_for_any_viscous_model(g in 0.0f64..3.0, q in 0.0f64..10.0, d in 0.01f64..5.0) {
        let model = ContinuousModel::<f64, 4>::viscous(g, q).unwrap();
        let a = model.discretise(d).unwrap();
        let b = model.discretise_van_loan(d).unwrap();
        // Van Loan's block holds exp(-A D), which grows like e^{gD}: its rounding is
        // amplified by that factor (e^{15} ≈ 3e6 here at most), the closed form's is not.
        let tol = 1e-11 + 1e-15 * (g * d).exp();
        for (x, y) in a.transition.iter().zip(b.transition.iter()) {
            prop_assert!((x - y).abs() <= tol * 1f64.max(x.abs()));
        }
        let scale = b.process_cov.amax().max(1e-300);
        for (x, y) in a.process_cov.iter().zip(b.process_cov.iter()) {
            prop_assert!((x - y).abs() <= tol * scale, "{} vs {}", x, y);
        }
    }

    #[test]
    fn van_loan_q_is_symmetric_psd_for_random_models(
        entries in proptest::collection::vec(-2.0f64..2.0, 9),
        g in proptest::collection::vec(-1.0f64..1.0, 3),
        d in 0.01f64..2.0,
    ) {
        let a = SMatrix::<f64, 3, 3>::from_iterator(entries);
        let gv = nalgebra::Vector3::from_iterator(g);
        let sigma = gv * gv.transpose();
        let disc = van_loan(&a, &sigma, d).unwrap();
        prop_assert!(track_core::check_covariance(&disc.process_cov, "Q").is_ok());
        // Q equals the quadrature of its integral (composite Simpson, 400 panels).
        let n = 400;
        let h = d / n as f64;
        let mut quad = SMatrix::<f64, 3, 3>::zeros();
        for i in 0..=n {
            let s = i as f64 * h;
            let e = (a * s).exp();
            let w = if i == 0 || i == n { 1.0 } else if i % 2 == 1 { 4.0 } else { 2.0 };
            quad += e * sigma * e.transpose() * (w * h / 3.0);
        }
        let scale = quad.amax().max(1e-12);
        for (x, y) in disc.process_cov.iter().zip(quad.iter()) {
            prop_assert!((x - y).abs() <= 1e-7 * scale, "{} vs {}", x, y);
        }
        let t = (a * d).exp();
        assert_close_slice(disc.transition.as_slice(), t.as_slice(), 1e-12, "T");
    }
}
