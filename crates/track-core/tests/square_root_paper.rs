//! Issue 14: the square-root filter's paper-structure path (the reduced update array
//! for `C = [I 0]` and the kinematic prediction over the array's non-zero columns)
//! against the Joseph covariance filter and against the same model without its
//! detected structure (the dense array path), on random viscous models, priors and
//! fixes with lost components (whole and partial): means, covariances,
//! log-likelihood terms, NIS and observed counts to rounding. Every filtered and
//! predicted factor comes out lower triangular, which only the specialised path gives
//! (the dense update's posterior factor is full), so the path is known to be taken.
//!
//! Negative control: the same comparison against a Joseph filter whose radar variance
//! is one part per million off fails (`comparison_rejects_r_one_ppm_off`); the
//! specialised blocks' own negative controls (a dropped cross term, a column left out
//! of the prediction) are unit tests in `src/square_root.rs`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::REFERENCE_REL;
use nalgebra::{Matrix2, Matrix4, SMatrix, Vector4};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use track_core::{
    ContinuousModel, CovarianceUpdate, FilterOutput, Fix, Gaussian, LinearGaussian,
    SquareRootFilter, filter_steps, position_observation,
};

#[derive(Debug, Clone)]
struct Case {
    model: LinearGaussian<f64, 4, 2>,
    prior: Gaussian<f64, 4>,
    fixes: Vec<Fix<f64, 2>>,
    /// The model's parameters, to build the references from.
    g: f64,
    q: f64,
    dt: f64,
    r: Matrix2<f64>,
}

fn paper_model(g: f64, q: f64, dt: f64, r: Matrix2<f64>) -> LinearGaussian<f64, 4, 2> {
    LinearGaussian::from_continuous(
        &ContinuousModel::viscous(g, q).unwrap(),
        dt,
        position_observation().unwrap(),
        r,
    )
    .unwrap()
}

/// Random viscous models (`g` in [0, 1), `q` over three decades, `dt` in [0.1, 3)),
/// full radar covariances (condition up to about 1e3), broad or tight priors, up to 12
/// fixes of which a component is lost with probability 1/4.
fn case() -> impl Strategy<Value = Case> {
    (
        0.0f64..1.0,
        -2.0f64..1.0,
        0.1f64..3.0,
        proptest::collection::vec(-2.0f64..2.0, 4),
        0.01f64..10.0,
        proptest::collection::vec(-3.0f64..3.0, 16),
        -1.0f64..3.0,
        proptest::collection::vec(-50.0f64..50.0, 4),
        (1usize..12).prop_flat_map(|n| {
            (
                proptest::collection::vec(-80.0f64..80.0, 2 * n),
                proptest::collection::vec(0u8..4, 2 * n),
            )
        }),
    )
        .prop_map(|(g, lq, dt, b, floor, a, lp, m0, (ys, masks))| {
            let b = Matrix2::from_iterator(b);
            let r = b * b.transpose() + Matrix2::identity() * floor;
            let q = 10f64.powf(lq);
            let a = Matrix4::from_iterator(a);
            let p0 = (a * a.transpose() + Matrix4::identity() * 0.1) * 10f64.powf(lp);
            let prior =
                Gaussian::new(Vector4::from_iterator(m0), (p0 + p0.transpose()) * 0.5).unwrap();
            let fixes = (0..ys.len() / 2)
                .map(|k| {
                    Fix::partial(std::array::from_fn(|c| {
                        (masks[2 * k + c] != 0).then_some(ys[2 * k + c])
                    }))
                })
                .collect();
            Case {
                model: paper_model(g, q, dt, r),
                prior,
                fixes,
                g,
                q,
                dt,
                r,
            }
        })
}

fn is_lower<const S: usize>(l: &SMatrix<f64, S, S>) -> bool {
    (0..S).all(|j| (0..j).all(|i| l[(i, j)] == 0.0))
}

/// `|a - b| <= REFERENCE_REL * max(1, |a|, |b|)` entry by entry (the scale of a whole
/// vector or matrix, as `tests/square_root.rs`).
fn close(a: &[f64], b: &[f64], what: &str) -> Result<(), String> {
    let scale = a.iter().chain(b).fold(1f64, |m, x| m.max(x.abs()));
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        if (x - y).abs() > REFERENCE_REL * scale {
            return Err(format!("{what}[{i}]: {x} vs {y} (scale {scale})"));
        }
    }
    Ok(())
}

fn compare(a: &FilterOutput<f64, 4>, b: &FilterOutput<f64, 4>) -> Result<(), String> {
    if a.observed != b.observed {
        return Err("observed counts".into());
    }
    close(&a.nis, &b.nis, "NIS")?;
    close(
        &a.log_likelihood_terms,
        &b.log_likelihood_terms,
        "ln L terms",
    )?;
    close(&[a.log_likelihood], &[b.log_likelihood], "ln L")?;
    for k in 0..a.len() {
        for (x, y, what) in [
            (&a.predicted[k], &b.predicted[k], "predicted"),
            (&a.filtered[k], &b.filtered[k], "filtered"),
        ] {
            close(
                x.mean.as_slice(),
                y.mean.as_slice(),
                &format!("{what} mean {k}"),
            )?;
            close(
                x.cov.as_slice(),
                y.cov.as_slice(),
                &format!("{what} cov {k}"),
            )?;
        }
    }
    Ok(())
}

/// The square-root filter on `c` against Joseph's on the model with `R (1 + r_off)`,
/// and against the square-root filter's dense path on that model.
fn check(c: &Case, r_off: f64) -> Result<(), String> {
    let f = SquareRootFilter::new(&c.model).unwrap();
    let sqrt = f.filter(&c.prior, &c.fixes).unwrap();
    for (k, (p, l)) in sqrt
        .predicted_sqrt
        .iter()
        .zip(&sqrt.filtered_sqrt)
        .enumerate()
    {
        if !is_lower(p) || !is_lower(l) {
            return Err(format!(
                "step {k}: a factor is not triangular (dense path taken)"
            ));
        }
    }
    let reference = paper_model(c.g, c.q, c.dt, c.r * (1.0 + r_off));
    let mut joseph = FilterOutput::default();
    filter_steps(
        &&reference,
        CovarianceUpdate::Joseph,
        &c.prior,
        &c.fixes,
        &mut joseph,
    )
    .unwrap();
    compare(&sqrt.output, &joseph)?;
    let dense = reference.without_structure();
    let dense_out = SquareRootFilter::new(&dense)
        .unwrap()
        .filter(&c.prior, &c.fixes)
        .unwrap();
    compare(&sqrt.output, &dense_out.output)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/square_root_paper.txt"))),
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x6e3be688),
        ..ProptestConfig::default()
    })]

    #[test]
    fn paper_structure_square_root_filter_matches_joseph_and_the_dense_array(c in case()) {
        check(&c, 0.0).map_err(TestCaseError::fail)?;
    }
}

#[test]
fn comparison_rejects_r_one_ppm_off() {
    // Negative control of `check`: with the references' R one part per million off,
    // the comparison fails on (nearly) every case; a run of 64 cases must reject most.
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = case();
    let mut rejected = 0;
    for _ in 0..64 {
        let c = strategy.new_tree(&mut runner).unwrap().current();
        if c.fixes.iter().all(|f| f.is_missing()) {
            rejected += 1; // nothing to condition on: R does not enter
            continue;
        }
        if check(&c, 1e-6).is_err() {
            rejected += 1;
        }
    }
    assert!(rejected >= 60, "only {rejected} of 64 rejected");
}

#[test]
fn paper_structure_factors_stay_triangular_through_lost_fixes() {
    // A whole lost fix returns the prior's factor: still triangular, and the next
    // update takes the reduced array again (the run above checks every factor).
    let m = paper_model(0.1, 0.5, 1.0, Matrix2::identity() * 16.0);
    let f = SquareRootFilter::new(&m).unwrap();
    let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 100.0).unwrap();
    let fixes = [
        Fix::missing(),
        Fix::partial([None, Some(2.0)]),
        Fix::full(nalgebra::Vector2::new(1.0, 3.0)),
    ];
    let out = f.filter(&prior, &fixes).unwrap();
    assert!(out.filtered_sqrt.iter().all(is_lower));
    assert!(out.predicted_sqrt.iter().all(is_lower));
}
