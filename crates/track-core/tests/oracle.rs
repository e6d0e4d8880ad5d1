//! The filter, smoother and log-likelihood against the exact answer: the stacked joint
//! Gaussian of `x_0..x_n, y_1..y_n` conditioned by dense linear algebra
//! (`common::DenseOracle`), on random small models with lost fixes and lost components.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::DenseOracle;
use common::tolerance::ORACLE_REL;
use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;
use track_core::{CovarianceUpdate, Fix, Gaussian, KalmanFilter, LinearGaussian};

fn close(a: &[f64], b: &[f64], what: &str) -> Result<(), TestCaseError> {
    let scale = a.iter().chain(b).fold(1f64, |m, x| m.max(x.abs()));
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        prop_assert!(
            (x - y).abs() <= ORACLE_REL * scale,
            "{}[{}]: {} vs {} (scale {})",
            what,
            i,
            x,
            y,
            scale
        );
    }
    Ok(())
}

/// A random covariance `A Aᵀ + floor I`.
fn cov<const S: usize>(entries: &[f64], floor: f64) -> SMatrix<f64, S, S> {
    let a = SMatrix::<f64, S, S>::from_iterator(entries.iter().copied());
    a * a.transpose() + SMatrix::identity() * floor
}

#[derive(Debug, Clone)]
struct Problem<const S: usize, const M: usize> {
    model: LinearGaussian<f64, S, M>,
    prior: Gaussian<f64, S>,
    fixes: Vec<Fix<f64, M>>,
}

fn problem<const S: usize, const M: usize>(
    selection: bool,
) -> impl Strategy<Value = Problem<S, M>> {
    let n = 1usize..7;
    (
        proptest::collection::vec(-1.1f64..1.1, S * S),
        proptest::collection::vec(-1.0f64..1.0, S * S),
        proptest::collection::vec(-1.5f64..1.5, M * S),
        proptest::collection::vec(-1.0f64..1.0, M * M),
        proptest::collection::vec(-2.0f64..2.0, S * S),
        proptest::collection::vec(-5.0f64..5.0, S),
        n.prop_flat_map(|n| {
            (
                proptest::collection::vec(-10.0f64..10.0, n * M),
                proptest::collection::vec(0u8..4, n * M),
            )
        }),
    )
        .prop_map(move |(t, q, c, r, p0, m0, (ys, masks))| {
            let transition = SMatrix::<f64, S, S>::from_iterator(t);
            let observation = if selection {
                let mut c = SMatrix::<f64, M, S>::zeros();
                for i in 0..M {
                    c[(i, i)] = 1.0;
                }
                c
            } else {
                SMatrix::<f64, M, S>::from_iterator(c)
            };
            let model = LinearGaussian::from_matrices(
                transition,
                cov::<S>(&q, 0.05),
                observation,
                cov::<M>(&r, 0.1),
            )
            .unwrap();
            let prior = Gaussian::new(SVector::from_iterator(m0), cov::<S>(&p0, 0.1)).unwrap();
            let n = ys.len() / M;
            let fixes = (0..n)
                .map(|k| {
                    // A component is lost with probability 1/4.
                    let vals: [Option<f64>; M] =
                        std::array::from_fn(|a| (masks[k * M + a] != 0).then_some(ys[k * M + a]));
                    Fix::partial(vals)
                })
                .collect();
            Problem {
                model,
                prior,
                fixes,
            }
        })
}

fn check<const S: usize, const M: usize>(p: &Problem<S, M>) -> Result<(), TestCaseError> {
    let oracle = DenseOracle::new(&p.model, &p.prior, &p.fixes);
    for form in [
        CovarianceUpdate::Joseph,
        CovarianceUpdate::Standard,
        CovarianceUpdate::SquareRoot,
    ] {
        for general in [false, true] {
            let model = if general {
                p.model.clone().without_structure()
            } else {
                p.model.clone()
            };
            let kf = KalmanFilter::new(&model).with_covariance_update(form);
            let out = kf.filter(&p.prior, &p.fixes).unwrap();
            for (k, (f, o)) in out.filtered.iter().zip(&oracle.filtered).enumerate() {
                close(
                    f.mean.as_slice(),
                    o.mean.as_slice(),
                    &format!("filtered mean {k}"),
                )?;
                close(
                    f.cov.as_slice(),
                    o.cov.as_slice(),
                    &format!("filtered cov {k}"),
                )?;
            }
            close(
                &[out.log_likelihood],
                &[oracle.log_likelihood],
                "log-likelihood",
            )?;
            let smoothed = kf.smooth(&out).unwrap();
            for (k, (s, o)) in smoothed.states.iter().zip(&oracle.smoothed).enumerate() {
                close(
                    s.mean.as_slice(),
                    o.mean.as_slice(),
                    &format!("smoothed mean {k}"),
                )?;
                close(
                    s.cov.as_slice(),
                    o.cov.as_slice(),
                    &format!("smoothed cov {k}"),
                )?;
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 64,
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/oracle.txt"))),
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x54a25ebe),
        ..ProptestConfig::default()
    })]

    #[test]
    fn filter_smoother_and_likelihood_equal_dense_oracle_4x2(p in problem::<4, 2>(false)) {
        check(&p)?;
    }

    #[test]
    fn selection_fast_path_equals_dense_oracle_4x2(p in problem::<4, 2>(true)) {
        check(&p)?;
    }

    #[test]
    fn filter_smoother_and_likelihood_equal_dense_oracle_3x2(p in problem::<3, 2>(false)) {
        check(&p)?;
    }

    #[test]
    fn filter_smoother_and_likelihood_equal_dense_oracle_6x3(p in problem::<6, 3>(true)) {
        check(&p)?;
    }

    #[test]
    fn filter_smoother_and_likelihood_equal_dense_oracle_2x1(p in problem::<2, 1>(false)) {
        check(&p)?;
    }
}

#[test]
fn lost_fix_contributes_nothing_and_returns_the_prediction() {
    let model = LinearGaussian::from_matrices(
        SMatrix::<f64, 2, 2>::new(1.0, 1.0, 0.0, 1.0),
        SMatrix::<f64, 2, 2>::identity() * 0.1,
        SMatrix::<f64, 1, 2>::new(1.0, 0.0),
        SMatrix::<f64, 1, 1>::new(4.0),
    )
    .unwrap();
    let kf = KalmanFilter::new(&model);
    let prior = Gaussian::new(SVector::<f64, 2>::new(1.0, 2.0), SMatrix::identity()).unwrap();
    let u = kf.update(&prior, &Fix::missing()).unwrap();
    assert_eq!(u.posterior, prior);
    assert_eq!(u.log_likelihood, 0.0);
    assert_eq!(u.observed, 0);
    let out = kf
        .filter(
            &prior,
            &[
                Fix::missing(),
                Fix::full(SVector::<f64, 1>::new(3.0)),
                Fix::missing(),
            ],
        )
        .unwrap();
    assert_eq!(out.log_likelihood_terms[0], 0.0);
    assert_eq!(out.log_likelihood_terms[2], 0.0);
    assert_eq!(out.log_likelihood, out.log_likelihood_terms[1]);
    assert_eq!(out.filtered[2], out.predicted[2]);
}
