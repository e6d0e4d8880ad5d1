//! Issue 14: the axis-separable default update and prediction (`src/hot.rs`,
//! `update_axes`, `predict_axes`). With the
//! paper's radar `C = [I 0]`, a diagonal `R` and a prior covariance whose cross-axis
//! entries are exactly zero, the default (`Joseph`) update runs as `M` independent
//! two-state updates, one per axis.
//!
//! Oracles, step by step along random tracks of random separable models (kinematic `T`
//! with random `a`, `b` (some `b = 1`), `Q = Q₂ ⊗ I` for a random 2x2 covariance `Q₂`, a
//! random diagonal `R`, diagonal-block priors; full, partial (either axis, or two of
//! three, lost) and lost fixes; `M = 2` and `M = 3`):
//!
//! - the joint structured path on the same model (`LinearGaussian::without_axis_split`:
//!   the block Joseph form for full fixes, the selecting path for partial ones): equal
//!   **bit for bit** in every output (posterior, innovation and its covariance, NIS,
//!   log-likelihood term, observed count), and the batch filter's whole output;
//! - the general dense path (`LinearGaussian::without_structure`): equal to rounding
//!   (`TOL`; measured worst over 2000 seeds 1.2e-14 relative for 4x2, 6e-15 for 6x3,
//!   2.3e-14 in the coupled cases).
//!
//! The prediction splits likewise (`predict_axes`, a `Q` without cross-axis entries), bit
//! for bit the joint kinematic prediction. Coupled cases (an `R` with an off-diagonal
//! term; a `Q` or a prior with one cross-axis term) are not separable, take the joint
//! path and still match the dense oracle.
//!
//! Negative control: the per-axis path reads only the within-axis entries, so forced
//! onto a coupled prior it computes what it computes on that prior with its cross-axis
//! terms dropped (`src/hot.rs`'s unit test `per_axis_path_ignores_the_cross_terms` shows
//! the equality); that result, against the dense oracle on the coupled prior, fails the
//! same `TOL` check for every seed (by at least 4e-3 relative over 2000 seeds, 3.5e10
//! times `TOL`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, SMatrix, SVector};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{Fix, Gaussian, KalmanFilter, LinearGaussian, position_observation};

/// Rounding between the per-axis (joint structured) arithmetic and the dense products:
/// 1e3 unit roundoffs, relative to the largest entry (measured worst about 1e-14).
const TOL: f64 = 1e3 * f64::EPSILON / 2.0;

/// A random separable model: `T = [[I, a I], [0, b I]]`, `Q = Q₂ ⊗ I`, `C = [I 0]`,
/// `R` diagonal; with `r_coupling != 0` the first two axes' noise is correlated by it.
fn model<const S: usize, const M: usize>(
    rng: &mut ChaCha8Rng,
    r_coupling: f64,
) -> LinearGaussian<f64, S, M> {
    let a = rng.random_range(0.1..3.0);
    let b = if rng.random_bool(0.3) {
        1.0
    } else {
        rng.random_range(0.3..1.0)
    };
    let l = Matrix2::new(
        rng.random_range(0.1..2.0),
        0.0,
        rng.random_range(-1.0..1.0),
        rng.random_range(0.1..2.0),
    );
    let q2 = l * l.transpose();
    let mut t = SMatrix::<f64, S, S>::identity();
    let mut q = SMatrix::<f64, S, S>::zeros();
    for x in 0..M {
        t[(x, M + x)] = a;
        t[(M + x, M + x)] = b;
        q[(x, x)] = q2[(0, 0)];
        q[(x, M + x)] = q2[(0, 1)];
        q[(M + x, x)] = q2[(1, 0)];
        q[(M + x, M + x)] = q2[(1, 1)];
    }
    let mut r = SMatrix::<f64, M, M>::zeros();
    for x in 0..M {
        r[(x, x)] = rng.random_range(0.5..50.0);
    }
    r[(0, 1)] = r_coupling * (r[(0, 0)] * r[(1, 1)]).sqrt();
    r[(1, 0)] = r[(0, 1)];
    let m = LinearGaussian::from_matrices(t, q, position_observation().unwrap(), r).unwrap();
    assert!(m.observation_is_selection() && m.transition_is_kinematic());
    assert_eq!(m.axes_separable(), r_coupling == 0.0);
    assert!(m.process_separable());
    m
}

/// [`model`] with `Q + c u uᵀ`, `u = e_0 + e_1` (the first two positions' noise
/// correlated, `c` a tenth of `Q_00`): the prediction is not separable.
fn model_coupled_q<const S: usize, const M: usize>(
    rng: &mut ChaCha8Rng,
) -> LinearGaussian<f64, S, M> {
    let m = model::<S, M>(rng, 0.0);
    let mut q = *m.process_cov();
    let c = 0.1 * q[(0, 0)];
    for (a, b) in [(0, 0), (1, 1), (0, 1), (1, 0)] {
        q[(a, b)] += c;
    }
    let out =
        LinearGaussian::from_matrices(*m.transition(), q, *m.observation(), *m.obs_cov()).unwrap();
    assert!(out.axes_separable() && !out.process_separable());
    out
}

/// A random prior with a 2x2 covariance per axis; with `cross`, the entries `(i, j)` and
/// `(j, i)` (of different axes) get a covariance of `c = 0.3 √(P_ii P_jj)` (and `c` is
/// added to `P_ii` and `P_jj`, which keeps it a covariance).
fn prior<const S: usize, const M: usize>(
    rng: &mut ChaCha8Rng,
    cross: Option<(usize, usize)>,
) -> Gaussian<f64, S> {
    let mut cov = SMatrix::<f64, S, S>::zeros();
    for x in 0..M {
        let l = Matrix2::new(
            rng.random_range(1.0..100.0),
            0.0,
            rng.random_range(-10.0..10.0),
            rng.random_range(0.5..10.0),
        );
        let c = l * l.transpose();
        let (v, idx) = (M + x, [x, M + x]);
        for (i, &gi) in idx.iter().enumerate() {
            for (j, &gj) in idx.iter().enumerate() {
                cov[(gi, gj)] = c[(i, j)];
            }
        }
        assert!(cov[(v, v)] > 0.0);
    }
    if let Some((i, j)) = cross {
        assert_ne!(i % M, j % M);
        // `+ c u uᵀ` with `u = e_i + e_j`: still a covariance, one cross-axis term.
        let c = 0.3 * (cov[(i, i)] * cov[(j, j)]).sqrt();
        for (a, b) in [(i, i), (j, j), (i, j), (j, i)] {
            cov[(a, b)] += c;
        }
    }
    let mean = SVector::<f64, S>::from_fn(|_, _| rng.random_range(-50.0..50.0));
    Gaussian::new(mean, cov).unwrap()
}

/// Mostly full fixes; some with a random non-empty set of lost components, some lost.
fn fix<const M: usize>(rng: &mut ChaCha8Rng, k: usize) -> Fix<f64, M> {
    let y = SVector::<f64, M>::from_fn(|i, _| 3.0 * k as f64 * (i as f64 - 0.5))
        + SVector::<f64, M>::from_fn(|_, _| rng.random_range(-10.0..10.0));
    match rng.random_range(0..8) {
        0 => Fix::missing(),
        1 | 2 => {
            let lost = rng.random_range(0..M);
            let mut values = [None; M];
            for (i, v) in values.iter_mut().enumerate() {
                // Component `lost` is lost; with M = 3 sometimes another one too.
                if i != lost && !(M > 2 && rng.random_bool(0.3) && i == (lost + 1) % M) {
                    *v = Some(y[i]);
                }
            }
            Fix::partial(values)
        }
        _ => Fix::full(y),
    }
}

/// `max |a - b| / max(1, max |b|)` over mean and covariance.
fn rel_diff<const S: usize>(a: &Gaussian<f64, S>, b: &Gaussian<f64, S>) -> f64 {
    let dm = (a.mean - b.mean).amax() / b.mean.amax().max(1.0);
    let dc = (a.cov - b.cov).amax() / b.cov.amax().max(1.0);
    dm.max(dc)
}

/// The worst relative difference of an update's outputs from the oracle's.
fn update_diff<const S: usize, const M: usize>(
    u: &track_core::Update<f64, S, M>,
    o: &track_core::Update<f64, S, M>,
) -> f64 {
    assert_eq!(u.observed, o.observed);
    let scalar = |a: f64, b: f64| (a - b).abs() / b.abs().max(1.0);
    let ds = (u.innovation_cov - o.innovation_cov).amax() / o.innovation_cov.amax().max(1.0);
    let dv = (u.innovation - o.innovation).amax() / o.innovation.amax().max(1.0);
    rel_diff(&u.posterior, &o.posterior)
        .max(scalar(u.nis, o.nis))
        .max(scalar(u.log_likelihood, o.log_likelihood))
        .max(ds)
        .max(dv)
}

fn cross_axis_zero<const S: usize, const M: usize>(p: &SMatrix<f64, S, S>) -> bool {
    (0..S).all(|j| (0..S).all(|i| i % M == j % M || p[(i, j)] == 0.0))
}

/// A 12-step track of a separable model from a diagonal-block prior: per axis against
/// the joint path bit for bit (asserted), and the worst relative difference from the
/// dense path (returned).
fn separable_track<const S: usize, const M: usize>(seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = model::<S, M>(&mut rng, 0.0);
    let joint_model = m.clone().without_axis_split();
    let dense_model = m.clone().without_structure();
    assert!(!joint_model.axes_separable() && !dense_model.axes_separable());
    let (fast, joint, dense) = (
        KalmanFilter::new(&m),
        KalmanFilter::new(&joint_model),
        KalmanFilter::new(&dense_model),
    );
    let x0 = prior::<S, M>(&mut rng, None);
    let fixes: Vec<Fix<f64, M>> = (0..12).map(|k| fix(&mut rng, k)).collect();
    let mut x = x0;
    let mut worst = 0f64;
    for f in &fixes {
        let predicted = fast.predict(&x);
        assert!(
            cross_axis_zero::<S, M>(&predicted.cov),
            "premise: exact zeros stay zeros"
        );
        assert_eq!(
            predicted,
            joint.predict(&x),
            "per axis against the joint prediction"
        );
        let u = fast.step(&x, f).unwrap();
        assert_eq!(
            u,
            joint.step(&x, f).unwrap(),
            "per axis against the joint path"
        );
        assert_eq!(fast.step_lean(&x, f).unwrap(), u.posterior);
        assert_eq!(u.posterior.cov, u.posterior.cov.transpose());
        worst = worst.max(rel_diff(&predicted, &dense.predict(&x)));
        worst = worst.max(update_diff(&u, &dense.update(&predicted, f).unwrap()));
        x = u.posterior;
    }
    assert_eq!(
        fast.filter(&x0, &fixes).unwrap(),
        joint.filter(&x0, &fixes).unwrap()
    );
    worst
}

/// A 12-step track of a coupled case (`r_coupling` in `R`, a `Q` with a cross-axis term
/// for `r_coupling = NaN`, or a prior with the cross term `cross`): the model or the prior is not separable, and the default filter matches
/// the dense path; returns the worst relative difference. With `drop_cross`, the side
/// under test is updated from the prior with its cross-axis terms dropped (what the
/// per-axis path forced onto the coupled prior computes): the negative control.
fn coupled_track<const S: usize, const M: usize>(
    seed: u64,
    r_coupling: f64,
    cross: Option<(usize, usize)>,
    drop_cross: bool,
) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = if r_coupling.is_nan() {
        model_coupled_q::<S, M>(&mut rng)
    } else {
        model::<S, M>(&mut rng, r_coupling)
    };
    let dense_model = m.clone().without_structure();
    let (fast, dense) = (KalmanFilter::new(&m), KalmanFilter::new(&dense_model));
    let mut x = prior::<S, M>(&mut rng, cross);
    let mut worst = 0f64;
    for k in 0..12 {
        let f = Fix::full(fix::<M>(&mut rng, k).value().map(|v| v + 1.0));
        let predicted = fast.predict(&x);
        let side = if drop_cross {
            let mut p = predicted;
            for j in 0..S {
                for i in 0..S {
                    if i % M != j % M {
                        p.cov[(i, j)] = 0.0;
                    }
                }
            }
            p
        } else {
            predicted
        };
        let u = fast.update(&side, &f).unwrap();
        let o = dense.update(&dense.predict(&x), &f).unwrap();
        worst = worst.max(update_diff(&u, &o));
        x = o.posterior;
        if drop_cross {
            // One step shows it; later steps would start from the oracle's state anyway.
            break;
        }
    }
    worst
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x81731fe6),
        ..ProptestConfig::default()
    })]

    /// 4x2: per axis is the joint path bit for bit, and the dense path to rounding.
    #[test]
    fn per_axis_update_is_the_joint_update_4x2(seed in any::<u64>()) {
        let d = separable_track::<4, 2>(seed);
        prop_assert!(d <= TOL, "worst relative difference from the dense path {:e}", d);
    }

    /// 6x3: the same.
    #[test]
    fn per_axis_update_is_the_joint_update_6x3(seed in any::<u64>()) {
        let d = separable_track::<6, 3>(seed);
        prop_assert!(d <= TOL, "worst relative difference from the dense path {:e}", d);
    }

    /// An `R` with an off-diagonal term (correlation 1e-3): not separable, the joint path,
    /// the dense path's numbers.
    #[test]
    fn coupled_r_takes_the_joint_path(seed in any::<u64>()) {
        prop_assert!(coupled_track::<4, 2>(seed, 1e-3, None, false) <= TOL);
        prop_assert!(coupled_track::<6, 3>(seed, 1e-3, None, false) <= TOL);
    }

    /// A `Q` with a cross-axis term: the joint prediction (and then the joint update), the
    /// dense path's numbers.
    #[test]
    fn coupled_q_takes_the_joint_path(seed in any::<u64>()) {
        prop_assert!(coupled_track::<4, 2>(seed, f64::NAN, None, false) <= TOL);
        prop_assert!(coupled_track::<6, 3>(seed, f64::NAN, None, false) <= TOL);
    }

    /// A prior with one cross-axis term: the joint path, the dense path's numbers.
    #[test]
    fn coupled_prior_takes_the_joint_path(seed in any::<u64>(), which in 0usize..4) {
        let cross4 = [(0, 1), (0, 3), (1, 2), (2, 3)][which];
        prop_assert!(coupled_track::<4, 2>(seed, 0.0, Some(cross4), false) <= TOL);
        let cross6 = [(0, 1), (0, 5), (2, 3), (4, 5)][which];
        prop_assert!(coupled_track::<6, 3>(seed, 0.0, Some(cross6), false) <= TOL);
    }
}

/// Negative control: the per-axis arithmetic on a coupled prior (its cross-axis terms
/// ignored) is caught by the same check against the dense oracle, for every seed and
/// every position of the cross term.
#[test]
fn per_axis_on_a_coupled_prior_is_caught() {
    let mut least = f64::INFINITY;
    for seed in 0..32 {
        for cross in [(0, 1), (0, 3), (1, 2), (2, 3)] {
            let d = coupled_track::<4, 2>(seed, 0.0, Some(cross), true);
            assert!(
                d > TOL,
                "seed {seed}, cross term {cross:?}: {d:e} not told apart"
            );
            least = least.min(d);
        }
        let d = coupled_track::<6, 3>(seed, 0.0, Some((0, 4)), true);
        assert!(d > TOL, "seed {seed}, 6x3: {d:e} not told apart");
        least = least.min(d);
    }
    assert!(least > 1e3 * TOL, "the control is weak: {least:e}");
}

/// The premises of the detection: `R` exactly diagonal; one off-diagonal entry of 1e-300
/// (not a zero) switches it off, and so do the in-place setters and scalings that change
/// `R` (the per-axis path follows every change of `R`).
#[test]
fn separability_follows_r() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let m = model::<4, 2>(&mut rng, 0.0);
    assert!(m.axes_separable());
    let mut r = *m.obs_cov();
    r[(0, 1)] = 1e-300;
    r[(1, 0)] = 1e-300;
    let coupled = m.with_obs_cov(r).unwrap();
    assert!(!coupled.axes_separable());
    let mut back = coupled.clone();
    back.set_obs_cov_scaled(&m, 2.0).unwrap();
    assert!(back.axes_separable());
    let mut again = m.clone();
    again.set_obs_cov_scaled(&coupled, 0.5).unwrap();
    assert!(!again.axes_separable());
    assert!(m.with_noise_scales(3.0, 4.0).unwrap().axes_separable());
    assert!(!m.clone().without_structure().axes_separable());
    // And the prediction's premise follows `Q`.
    let q_coupled = model_coupled_q::<4, 2>(&mut rng);
    let mut mq = m.clone();
    assert!(mq.process_separable());
    mq.set_process_cov_scaled(&q_coupled, 1.0).unwrap();
    assert!(!mq.process_separable());
    mq.set_process_cov_scaled(&m, 2.0).unwrap();
    assert!(mq.process_separable());
    assert!(m.with_noise_scales(0.0, 1.0).unwrap().process_separable());
    let without = m.clone().without_axis_split();
    assert!(!without.process_separable() && !without.axes_separable());
}
