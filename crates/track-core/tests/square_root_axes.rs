//! Issue 14: the per-axis square-root step (`src/square_root.rs`, `predict_axes_sqrt`,
//! `update_axes_sqrt`). With the paper's radar `C = [I 0]`, a diagonal `R`, a kinematic
//! `T` with a `Q` without cross-axis entries and a factor whose cross-axis entries are
//! exactly zero (per axis only `L[p, p]`, `L[v, p]`, `L[v, v]`), the square-root filter
//! runs one scalar update and one 2x4 array per axis.
//!
//! Oracles, step by step along random tracks of random separable models (kinematic `T`
//! with random `a`, `b` (some `b = 1`), `Q = Q₂ ⊗ I` for a random 2x2 covariance `Q₂`
//! (some singular: `Q₂` of rank one), a random diagonal `R`, per-axis factor priors;
//! full, partial (either axis; two of three) and lost fixes; `M = 2` and `M = 3`):
//!
//! - the joint square-root path on the same model (`LinearGaussian::without_axis_split`:
//!   the reduced array of the paper's structure and the kinematic prediction's array):
//!   `L Lᵀ`, mean, log-likelihood, NIS, innovation and its covariance to `TOL` relative;
//! - the dense Joseph path (`LinearGaussian::without_structure`, `KalmanFilter`): the
//!   same to `TOL`;
//! - the factor stays lower triangular with a positive diagonal and no cross-axis entry.
//!
//! Coupled cases (an `R` with an off-diagonal term, a factor with one cross-axis entry)
//! are not separable and take the joint path (bit for bit that of the model with the
//! split switched off, and the dense path's numbers to `TOL`).
//!
//! Negative controls: a per-axis update that forgets to scale `L[v, p]` by `σ / s`
//! (the obvious slip) fails the `TOL` check against the dense oracle on every track;
//! the per-axis path forced onto a coupled factor (`src/square_root.rs`'s unit test
//! `per_axis_sqrt_forced_on_a_coupled_factor_is_caught`) is told apart by more than 1e-3 relative
//! (1e10 times `TOL`).
//! Power: 128 cases per property, each a 12-step track; the wrong variants miss `TOL` by
//! ten orders of magnitude, so a single track catches them.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, SMatrix, SVector};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    Fix, Gaussian, KalmanFilter, LinearGaussian, SqrtGaussian, SquareRootFilter, Update,
    position_observation,
};

/// Rounding between the per-axis, the joint array and the dense Joseph arithmetic: 1e3
/// unit roundoffs relative to the largest entry (the measured worst is printed by
/// `worst_differences_are_reported`, about 1e-14).
const TOL: f64 = 1e3 * f64::EPSILON / 2.0;

/// A random separable model: `T = [[I, a I], [0, b I]]`, `Q = Q₂ ⊗ I` (rank one with
/// `singular`), `C = [I 0]`, `R` diagonal; with `r_coupling != 0` the first two axes'
/// noise is correlated by it.
fn model<const S: usize, const M: usize>(
    rng: &mut ChaCha8Rng,
    r_coupling: f64,
    singular: bool,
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
        if singular {
            0.0
        } else {
            rng.random_range(0.1..2.0)
        },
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
    assert_eq!(m.axes_separable(), r_coupling == 0.0);
    assert!(m.process_separable());
    m
}

/// A random factor prior with the per-axis pattern (positive diagonal); with `cross`,
/// the one entry `(i, j)` (`i > j`, of different axes) set to a tenth of `L[i, i]`.
fn prior<const S: usize, const M: usize>(
    rng: &mut ChaCha8Rng,
    cross: Option<(usize, usize)>,
) -> SqrtGaussian<f64, S> {
    let mut l = SMatrix::<f64, S, S>::zeros();
    for x in 0..M {
        l[(x, x)] = rng.random_range(1.0..100.0);
        l[(M + x, x)] = rng.random_range(-10.0..10.0);
        l[(M + x, M + x)] = rng.random_range(0.5..10.0);
    }
    if let Some((i, j)) = cross {
        assert!(i > j && i % M != j % M);
        l[(i, j)] = 0.1 * l[(i, i)];
    }
    let mean = SVector::<f64, S>::from_fn(|_, _| rng.random_range(-50.0..50.0));
    SqrtGaussian { mean, sqrt_cov: l }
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
    u: &Update<f64, S, M>,
    o: &Update<f64, S, M>,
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

/// Lower triangular, positive diagonal, no cross-axis entry.
fn per_axis_pattern<const S: usize, const M: usize>(l: &SMatrix<f64, S, S>) -> bool {
    (0..S).all(|j| {
        (0..S).all(|i| {
            if i == j {
                l[(i, j)] > 0.0
            } else if j < M && i == j + M {
                true
            } else {
                l[(i, j)] == 0.0
            }
        })
    })
}

/// The worst differences of a 12-step separable track: (per axis against the joint
/// square-root path, per axis against the dense Joseph path, the "forgot to scale
/// `L[v, p]`" variant against the dense path).
fn separable_track<const S: usize, const M: usize>(seed: u64) -> (f64, f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let singular = rng.random_bool(0.2);
    let m = model::<S, M>(&mut rng, 0.0, singular);
    let joint_model = m.clone().without_axis_split();
    let dense_model = m.clone().without_structure();
    let fast = SquareRootFilter::new(&m).unwrap();
    let joint = SquareRootFilter::new(&joint_model).unwrap();
    let dense = KalmanFilter::new(&dense_model);
    let mut x = prior::<S, M>(&mut rng, None);
    let (mut vs_joint, mut vs_dense, mut wrong) = (0f64, 0f64, 0f64);
    for k in 0..12 {
        let f = fix::<M>(&mut rng, k);
        let g = x.to_gaussian();
        let predicted = fast.predict(&x);
        assert!(
            per_axis_pattern::<S, M>(&predicted.sqrt_cov),
            "predicted factor {}",
            predicted.sqrt_cov
        );
        let dense_predicted = dense.predict(&g);
        vs_joint = vs_joint.max(rel_diff(
            &predicted.to_gaussian(),
            &joint.predict(&x).to_gaussian(),
        ));
        vs_dense = vs_dense.max(rel_diff(&predicted.to_gaussian(), &dense_predicted));
        let (post, u) = fast.step(&x, &f).unwrap();
        assert!(per_axis_pattern::<S, M>(&post.sqrt_cov), "posterior factor");
        assert_eq!(
            fast.step_lean(&x, &f).unwrap(),
            post,
            "lean step bit for bit"
        );
        // `step` runs the fused per-axis step (the posterior factor from the prediction
        // array's Gram entries): predict-then-update to rounding, not bit for bit.
        let (two_post, two_u) = fast.update(&predicted, &f).unwrap();
        vs_joint = vs_joint
            .max(update_diff(&u, &two_u))
            .max(rel_diff(&post.to_gaussian(), &two_post.to_gaussian()));
        // The joint square-root step from the same factor.
        let (_, uj) = joint.step(&x, &f).unwrap();
        vs_joint = vs_joint.max(update_diff(&u, &uj));
        // The dense Joseph update of the dense prediction.
        let o = dense.update(&dense_predicted, &f).unwrap();
        vs_dense = vs_dense.max(update_diff(&u, &o));
        // Negative control: L[v, p] left unscaled on the updated axes.
        let mut bad = post;
        for i in 0..M {
            if f.observed()[i] {
                bad.sqrt_cov[(M + i, i)] = predicted.sqrt_cov[(M + i, i)];
            }
        }
        wrong = wrong.max(rel_diff(&bad.to_gaussian(), &o.posterior));
        x = post;
    }
    (vs_joint, vs_dense, wrong)
}

/// The batch filter (and the smoother over it, to `SMOOTH_TOL`) per axis against the
/// joint path: from a
/// diagonal-block Gaussian prior the per-axis factor is used from the first step.
fn batch_track<const S: usize, const M: usize>(seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = model::<S, M>(&mut rng, 0.0, false);
    let joint_model = m.clone().without_axis_split();
    let fast = SquareRootFilter::new(&m).unwrap();
    let joint = SquareRootFilter::new(&joint_model).unwrap();
    let dense_model = m.clone().without_structure();
    let dense = KalmanFilter::new(&dense_model);
    let x0 = prior::<S, M>(&mut rng, None).to_gaussian();
    let fixes: Vec<Fix<f64, M>> = (0..12).map(|k| fix(&mut rng, k)).collect();
    let a = fast.filter(&x0, &fixes).unwrap();
    let b = joint.filter(&x0, &fixes).unwrap();
    let o = dense.filter(&x0, &fixes).unwrap();
    for l in a.predicted_sqrt.iter().chain(&a.filtered_sqrt) {
        assert!(per_axis_pattern::<S, M>(l), "batch factor {l}");
    }
    let scalar = |a: f64, b: f64| (a - b).abs() / b.abs().max(1.0);
    let mut worst = scalar(a.output.log_likelihood, b.output.log_likelihood)
        .max(scalar(a.output.log_likelihood, o.log_likelihood));
    for k in 0..fixes.len() {
        worst = worst
            .max(rel_diff(&a.output.filtered[k], &b.output.filtered[k]))
            .max(rel_diff(&a.output.filtered[k], &o.filtered[k]))
            .max(rel_diff(&a.output.predicted[k], &o.predicted[k]))
            .max(scalar(a.output.nis[k], o.nis[k]));
    }
    // The smoother over both outputs: its gains' triangular solves amplify the filters'
    // rounding-level differences (seed 15404808628864217582: filters 1.0e-14 apart,
    // smoothed 2.3e-13), so its own bound `SMOOTH_TOL`, scaled to the caller's `10 TOL`.
    let sa = fast.smooth(&a).unwrap();
    let sb = joint.smooth(&b).unwrap();
    for (p, q) in sa.smoothed.states.iter().zip(&sb.smoothed.states) {
        worst = worst.max(rel_diff(p, q) * (10.0 * TOL / SMOOTH_TOL));
    }
    worst
}

/// The smoother's agreement bound: 1e5 unit roundoffs (see [`batch_track`]).
const SMOOTH_TOL: f64 = 1e5 * f64::EPSILON / 2.0;

/// A coupled case's step: bit for bit the joint path of the model with the split off
/// (factor with one cross-axis entry), and the dense path to rounding (returned).
fn coupled_step<const S: usize, const M: usize>(
    seed: u64,
    r_coupling: f64,
    cross: Option<(usize, usize)>,
) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = model::<S, M>(&mut rng, r_coupling, false);
    let dense_model = m.clone().without_structure();
    let fast = SquareRootFilter::new(&m).unwrap();
    let dense = KalmanFilter::new(&dense_model);
    let x = prior::<S, M>(&mut rng, cross);
    let f = Fix::full(fix::<M>(&mut rng, 3).value().map(|v| v + 1.0));
    let (_, u) = fast.update(&x, &f).unwrap();
    let (_, us) = fast.step(&x, &f).unwrap();
    if cross.is_some() {
        let off = m.clone().without_axis_split();
        let joint = SquareRootFilter::new(&off).unwrap();
        assert_eq!(fast.update(&x, &f).unwrap(), joint.update(&x, &f).unwrap());
        assert_eq!(fast.step(&x, &f).unwrap(), joint.step(&x, &f).unwrap());
        assert_eq!(fast.predict(&x), joint.predict(&x));
    }
    let g = x.to_gaussian();
    let o = dense.update(&g, &f).unwrap();
    let os = dense.step(&g, &f).unwrap();
    update_diff(&u, &o).max(update_diff(&us, &os))
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x63273e40),
        ..ProptestConfig::default()
    })]

    /// 4x2: per axis against the joint square-root path and the dense Joseph path; the
    /// unscaled-`L[v, p]` variant is caught on the same track.
    #[test]
    fn per_axis_sqrt_step_matches_joint_and_dense_4x2(seed in any::<u64>()) {
        let (j, d, wrong) = separable_track::<4, 2>(seed);
        prop_assert!(j <= TOL, "against the joint square-root path {:e}", j);
        prop_assert!(d <= TOL, "against the dense Joseph path {:e}", d);
        prop_assert!(wrong > 1e3 * TOL, "negative control not caught: {:e}", wrong);
    }

    /// 6x3: the same.
    #[test]
    fn per_axis_sqrt_step_matches_joint_and_dense_6x3(seed in any::<u64>()) {
        let (j, d, wrong) = separable_track::<6, 3>(seed);
        prop_assert!(j <= TOL, "against the joint square-root path {:e}", j);
        prop_assert!(d <= TOL, "against the dense Joseph path {:e}", d);
        prop_assert!(wrong > 1e3 * TOL, "negative control not caught: {:e}", wrong);
    }

    /// The batch filter and the smoother over it.
    #[test]
    fn per_axis_sqrt_batch_and_smoother_match(seed in any::<u64>()) {
        // The two sides factor the prior differently (per axis by Cholesky, jointly by
        // `psd_sqrt`'s eigen square root) and the differences accumulate over 12 steps
        // (seed 6791109023499278340: 1.2e-13), hence a bound ten times `TOL`.
        prop_assert!(batch_track::<4, 2>(seed) <= 10.0 * TOL);
        prop_assert!(batch_track::<6, 3>(seed) <= 10.0 * TOL);
    }

    /// An `R` with an off-diagonal term: the joint update, the dense numbers.
    #[test]
    fn coupled_r_takes_the_joint_sqrt_path(seed in any::<u64>()) {
        prop_assert!(coupled_step::<4, 2>(seed, 1e-3, None) <= TOL);
        prop_assert!(coupled_step::<6, 3>(seed, 1e-3, None) <= TOL);
    }

    /// A factor with one cross-axis entry: the joint path bit for bit, the dense numbers.
    #[test]
    fn coupled_factor_takes_the_joint_sqrt_path(seed in any::<u64>(), which in 0usize..3) {
        let cross4 = [(1, 0), (3, 0), (2, 1)][which];
        prop_assert!(coupled_step::<4, 2>(seed, 0.0, Some(cross4)) <= TOL);
        let cross6 = [(1, 0), (5, 0), (4, 2)][which];
        prop_assert!(coupled_step::<6, 3>(seed, 0.0, Some(cross6)) <= TOL);
    }
}

/// The measured worst differences over 200 seeds (printed with `--nocapture`), and that
/// they stay below `TOL`.
#[test]
fn worst_differences_are_reported() {
    let (mut j, mut d, mut w) = (0f64, 0f64, f64::INFINITY);
    for seed in 0..200 {
        let (a, b, c) = separable_track::<4, 2>(seed);
        j = j.max(a);
        d = d.max(b);
        w = w.min(c);
    }
    println!("4x2 over 200 tracks: vs joint {j:e}, vs dense {d:e}, control least {w:e}");
    assert!(j <= TOL && d <= TOL && w > 1e3 * TOL);
}
