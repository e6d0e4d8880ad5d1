//! The smoother on inputs it cannot trust: fewer per-step models than steps, and filter
//! outputs edited by hand through their public fields. Each gets a typed error, never a
//! panic and never silently wrong numbers; the unedited output beside each is the
//! negative control (it smooths, so the error comes from the edit).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use nalgebra::{Matrix2, Matrix4, SymmetricEigen, Vector4};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Error, FilterOutput, Gaussian, IrregularModel, KalmanFilter,
    LinearGaussian, Smoothed, filter_steps, position_observation, simulate, smooth_steps,
};

type Model = LinearGaussian<f64, 4, 2>;

fn model() -> Model {
    let target = ContinuousModel::viscous(0.2, 0.5).unwrap();
    LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap()
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(Vector4::new(0.0, 0.0, 1.0, 2.0), Matrix4::identity() * 50.0).unwrap()
}

/// A filter output over `n` simulated fixes (seeded), with every 4th fix lost.
fn output(n: usize) -> FilterOutput<f64, 4> {
    let m = model();
    let mut sim = simulate(&&m, &prior(), n, &mut ChaCha8Rng::seed_from_u64(11)).unwrap();
    for k in (0..n).step_by(4) {
        sim.fixes[k] = track_core::Fix::missing();
    }
    KalmanFilter::new(&m).filter(&prior(), &sim.fixes).unwrap()
}

fn smooth(out: &FilterOutput<f64, 4>) -> Result<Smoothed<f64, 4>, Error> {
    KalmanFilter::new(&model()).smooth(out)
}

fn at_step(e: Result<Smoothed<f64, 4>, Error>) -> (usize, Error) {
    match e {
        Err(Error::AtStep { step, source }) => (step, *source),
        other => panic!("expected an error at a step, got {other:?}"),
    }
}

#[test]
fn smooth_steps_with_fewer_models_than_steps_is_a_dimension_mismatch() {
    // Irregular intervals, one model per fix: the smoother given one model too few.
    let irregular = IrregularModel::new(
        ContinuousModel::viscous(0.2, 0.5).unwrap(),
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    let times: Vec<f64> = (1..=12)
        .map(|k| 0.7 * k as f64 + 0.1 * (k % 3) as f64)
        .collect();
    let models = irregular.models_for_times(0.0, &times).unwrap();
    let sim = simulate(&&model(), &prior(), 12, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    let mut out = FilterOutput::default();
    filter_steps(
        &&models,
        CovarianceUpdate::Joseph,
        &prior(),
        &sim.fixes,
        &mut out,
    )
    .unwrap();
    let mut smoothed = Smoothed::default();
    // Negative control: all the models smooth.
    smooth_steps(&&models, &out, &mut smoothed).unwrap();
    assert_eq!(smoothed.states.len(), 13);
    for few in [0, 1, 11] {
        let r = smooth_steps(&&models[..few], &out, &mut smoothed);
        assert_eq!(
            r,
            Err(Error::DimensionMismatch {
                what: "per-step models",
                expected: 12,
                found: few,
            }),
            "{few} models"
        );
        assert!(smoothed.states.is_empty(), "no partial output on error");
    }
    // More models than steps is fine (the filter allows it too).
    let mut more = models.clone();
    more.push(models[0].clone());
    smooth_steps(&&more, &out, &mut smoothed).unwrap();
}

#[test]
fn edited_output_with_wrong_lengths_is_a_dimension_mismatch() {
    let out = output(8);
    assert!(smooth(&out).is_ok() && out.validate().is_ok());
    let mismatch = |edit: &dyn Fn(&mut FilterOutput<f64, 4>), what: &str, found: usize| {
        let mut o = out.clone();
        edit(&mut o);
        assert_eq!(
            smooth(&o),
            Err(Error::DimensionMismatch {
                what: Box::leak(what.to_owned().into_boxed_str()),
                expected: o.filtered.len(),
                found,
            }),
            "{what}"
        );
    };
    mismatch(
        &|o| {
            o.predicted.pop();
        },
        "filter output predicted states",
        7,
    );
    mismatch(
        &|o| o.predicted.push(o.predicted[0]),
        "filter output predicted states",
        9,
    );
    // A filtered state removed: the other fields are now one too long.
    mismatch(
        &|o| {
            o.filtered.pop();
        },
        "filter output predicted states",
        8,
    );
    mismatch(
        &|o| o.log_likelihood_terms.truncate(2),
        "filter output log-likelihood terms",
        2,
    );
    mismatch(&|o| o.nis.clear(), "filter output NIS values", 0);
    mismatch(&|o| o.observed.push(2), "filter output observed counts", 9);
    let mut no_prior = out.clone();
    no_prior.prior = None;
    assert_eq!(
        smooth(&no_prior),
        Err(Error::EmptySequence {
            what: "filter output prior"
        })
    );
    // Consistently shortened: a valid output of 5 steps, smoothed.
    let mut short = out.clone();
    short.predicted.truncate(5);
    short.filtered.truncate(5);
    short.log_likelihood_terms.truncate(5);
    short.nis.truncate(5);
    short.observed.truncate(5);
    assert_eq!(smooth(&short).unwrap().states.len(), 6);
}

#[test]
fn edited_output_with_non_finite_entries_is_a_typed_error() {
    let out = output(8);
    let mut o = out.clone();
    o.filtered[2].mean[1] = f64::NAN;
    assert_eq!(
        at_step(smooth(&o)),
        (
            3,
            Error::NonFinite {
                what: "filtered mean",
                index: 1
            }
        )
    );
    let mut o = out.clone();
    o.predicted[0].cov[(3, 3)] = f64::INFINITY;
    let (step, e) = at_step(smooth(&o));
    assert_eq!(step, 1);
    assert!(matches!(
        e,
        Error::NonFinite {
            what: "predicted covariance",
            ..
        }
    ));
    let mut o = out.clone();
    o.prior.as_mut().unwrap().cov[(0, 1)] = f64::NAN;
    let (step, e) = at_step(smooth(&o));
    assert_eq!(step, 0);
    assert!(matches!(
        e,
        Error::NonFinite {
            what: "prior covariance",
            ..
        }
    ));
    let mut o = out.clone();
    o.nis[7] = f64::NAN;
    assert_eq!(at_step(smooth(&o)).0, 8);
    // Finite values whose sum overflows are no error.
    let mut o = out.clone();
    o.nis[2] = f64::MAX;
    o.log_likelihood_terms[2] = f64::MAX;
    assert!(o.validate().is_ok() && smooth(&o).is_ok());
    let mut o = out.clone();
    o.log_likelihood = f64::NEG_INFINITY;
    assert!(matches!(smooth(&o), Err(Error::NonFinite { .. })));
}

#[test]
fn edited_output_with_a_non_psd_covariance_is_a_typed_error() {
    let out = output(8);
    let kf_model = model();
    let kf = KalmanFilter::new(&kf_model);
    // An indefinite filtered covariance: a position variance made negative.
    let mut o = out.clone();
    o.filtered[4].cov[(0, 0)] = -o.filtered[4].cov[(0, 0)];
    let (step, e) = at_step(smooth(&o));
    assert_eq!(step, 5);
    assert!(
        matches!(
            e,
            Error::NotPositiveSemiDefinite {
                matrix: "filtered covariance",
                ..
            }
        ),
        "{e:?}"
    );
    // Why it must be caught: the unchecked backward step turns it into an indefinite
    // "smoothed" covariance, silently.
    let unchecked = kf
        .smooth_step(
            &o.filtered[4],
            &o.predicted[5],
            &smooth(&out).unwrap().states[6],
        )
        .unwrap();
    let eig = SymmetricEigen::new(unchecked.cov).eigenvalues;
    assert!(eig.min() < 0.0, "{eig}");
    // An asymmetric one.
    let mut o = out.clone();
    o.filtered[1].cov[(0, 2)] += 1.0;
    let (step, e) = at_step(smooth(&o));
    assert_eq!(step, 2);
    assert!(matches!(
        e,
        Error::NotSymmetric {
            matrix: "filtered covariance",
            ..
        }
    ));
    // A singular (PSD) predicted covariance: valid as a covariance, but the smoother
    // gain needs its factor.
    let mut o = out.clone();
    o.predicted[3].cov = Matrix4::zeros();
    assert_eq!(
        smooth(&o),
        Err(Error::NotPositiveDefinite {
            matrix: "predicted covariance",
            step: Some(4)
        })
    );
    // Negative control: the unedited output.
    assert!(smooth(&out).is_ok());
}

#[test]
fn edited_output_too_large_to_smooth_is_a_non_finite_error() {
    // Finite, symmetric, positive definite entries near 1e300: each valid, the backward
    // recursion overflows. An error, not an infinite or NaN smoothed state.
    let out = output(8);
    let mut o = out.clone();
    o.filtered[3].cov *= 1e300;
    assert!(o.validate().is_ok());
    assert!(matches!(
        smooth(&o),
        Err(Error::NonFinite {
            what: "smoothed state (the inputs overflow)",
            ..
        })
    ));
}

/// An edit of one field of an output: its lengths scrambled, or one entry poisoned.
#[derive(Debug, Clone)]
enum Edit {
    Length {
        field: usize,
        len: usize,
    },
    Poison {
        field: usize,
        step: usize,
        entry: usize,
        value: f64,
    },
    Negate {
        field: usize,
        step: usize,
    },
    DropPrior,
}

fn edit_strategy() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (0usize..5, 0usize..10).prop_map(|(field, len)| Edit::Length { field, len }),
        (
            0usize..3,
            0usize..8,
            0usize..20,
            prop_oneof![
                Just(f64::NAN),
                Just(f64::INFINITY),
                Just(-1e300),
                Just(1e300),
                -1e3f64..1e3
            ]
        )
            .prop_map(|(field, step, entry, value)| Edit::Poison {
                field,
                step,
                entry,
                value
            }),
        (0usize..2, 0usize..8).prop_map(|(field, step)| Edit::Negate { field, step }),
        Just(Edit::DropPrior),
    ]
}

fn resize<V: Clone>(v: &mut Vec<V>, len: usize) {
    if v.is_empty() {
        return;
    }
    let fill = v[0].clone();
    v.resize(len, fill);
}

fn apply(o: &mut FilterOutput<f64, 4>, edit: &Edit) {
    match *edit {
        Edit::Length { field, len } => match field {
            0 => resize(&mut o.predicted, len),
            1 => resize(&mut o.filtered, len),
            2 => resize(&mut o.log_likelihood_terms, len),
            3 => resize(&mut o.nis, len),
            _ => resize(&mut o.observed, len),
        },
        Edit::Poison {
            field,
            step,
            entry,
            value,
        } => {
            let g = match field {
                0 => o.predicted.get_mut(step),
                1 => o.filtered.get_mut(step),
                _ => o.prior.as_mut(),
            };
            if let Some(g) = g {
                if entry < 4 {
                    g.mean[entry] = value;
                } else {
                    g.cov[((entry - 4) / 4, (entry - 4) % 4)] = value;
                }
            }
        }
        Edit::Negate { field, step } => {
            let g = if field == 0 {
                o.predicted.get_mut(step)
            } else {
                o.filtered.get_mut(step)
            };
            if let Some(g) = g {
                g.cov = -g.cov;
            }
        }
        Edit::DropPrior => o.prior = None,
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 512,
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/smoother_inputs.txt"))),
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xf0a9d4c8),
        ..ProptestConfig::default()
    })]

    /// Up to three random edits of a valid 8-step output, smoothed with 0..10 per-step
    /// models: never a panic; an `Ok` only when the shape is consistent, every smoothed
    /// state finite and positive semi-definite.
    #[test]
    fn scrambled_filter_outputs_never_panic_the_smoother(
        edits in proptest::collection::vec(edit_strategy(), 0..4),
        n_models in 0usize..10,
    ) {
        let mut o = output(8);
        for e in &edits {
            apply(&mut o, e);
        }
        let models = vec![model(); n_models];
        let mut smoothed = Smoothed::default();
        let result = smooth_steps(&&models, &o, &mut smoothed);
        let n = o.filtered.len();
        let consistent = o.predicted.len() == n
            && o.log_likelihood_terms.len() == n
            && o.nis.len() == n
            && o.observed.len() == n;
        if result.is_ok() {
            prop_assert!(consistent && n > 0 && n_models >= n && o.prior.is_some());
            prop_assert_eq!(smoothed.states.len(), n + 1);
            for s in &smoothed.states {
                prop_assert!(s.mean.iter().chain(s.cov.iter()).all(|x| x.is_finite()));
                prop_assert!(track_core::check_covariance(&s.cov, "smoothed").is_ok());
            }
        } else {
            prop_assert!(smoothed.states.is_empty() || smoothed.states.len() <= n + 1);
        }
        if !consistent || n_models < n || n == 0 {
            prop_assert!(result.is_err());
        }
    }
}
