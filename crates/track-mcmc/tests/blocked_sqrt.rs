//! Issue 14 (session B): the factored backward sampler in the blocked Gibbs sampler
//! (`BlockedGibbs::with_covariance_update(CovarianceUpdate::SquareRoot)`: the
//! square-root filter and `track_core::SqrtBackwardSampler`'s factors in the sampler's
//! own buffers).
//!
//! Oracle: the dense joint posterior of the whole path `x_{0:n}` in closed form, by
//! Gaussian conditioning of the stacked prior on the stacked fixes (no Kalman recursion:
//! `Σ_post = Σ - Σ Hᵀ (H Σ Hᵀ + R)⁻¹ H Σ`), with known inputs, a lost fix and partial
//! fixes. The draws are independent (each sweep is an exact draw), so for a functional
//! `f = uᵀ X` with exact mean `μ_f` and variance `v_f`, over `N` draws the sample mean's
//! z-score `(mean - μ_f) / sqrt(v_f / N)` and the sample variance's
//! `(var - v_f) / (v_f sqrt(2 / N))` are standard normal to `O(1/sqrt(N))`. `K = 24`
//! functionals (the 4 components at three times and 12 random directions), `2K` checks,
//! Bonferroni at family level `α = 1e-3`: a correct sampler fails a seed with probability
//! below about 1e-3.
//!
//! Power: a sampler whose covariance is 20 % too wide has, on every functional, a variance
//! z-score of about `0.2 / sqrt(2 / N) = 8.9` at `N = 4000` against the bound 3.6: power
//! essentially 1 (the negative control asserts it on the same draws, spread 1.2x in
//! variance about the exact mean).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{bonferroni_z, paper_model, paper_prior};
use nalgebra::{DMatrix, DVector, Matrix2, Matrix4, SVector, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::SensorFix;
use track_core::{
    ControlInputs, CovarianceUpdate, Fix, Gaussian, LinearGaussian, SmallCholesky,
    position_observation, simulate,
};
use track_mcmc::{BlockedGibbs, Error, Sampler, StateSpace};

const ALPHA: f64 = 1e-3;
const DRAWS: usize = 4000;

/// The exact joint posterior of `x_{0:n}` (stacked, `4 (n + 1)`) by dense conditioning.
fn joint_posterior(
    model: &LinearGaussian<f64, 4, 2>,
    prior: &Gaussian<f64, 4>,
    fixes: &[Fix<f64, 2>],
    inputs: &[SVector<f64, 4>],
) -> (DVector<f64>, DMatrix<f64>) {
    let n = fixes.len();
    let d = 4 * (n + 1);
    let t = model.transition();
    let q = model.process_cov();
    // Prior means and covariances: m_k = T m_{k-1} + b_k, cov(x_i, x_j) = T^{j-i} P_i.
    let mut means = vec![prior.mean];
    let mut covs = vec![prior.cov];
    for k in 1..=n {
        means.push(t * means[k - 1] + inputs[k - 1]);
        covs.push(t * covs[k - 1] * t.transpose() + q);
    }
    let mut mu = DVector::zeros(d);
    let mut sigma = DMatrix::zeros(d, d);
    for i in 0..=n {
        mu.rows_mut(4 * i, 4).copy_from(&means[i]);
        let mut c = covs[i];
        for j in i..=n {
            // c = cov(x_j, x_i) = T^{j-i} P_i.
            sigma.view_mut((4 * j, 4 * i), (4, 4)).copy_from(&c);
            sigma
                .view_mut((4 * i, 4 * j), (4, 4))
                .copy_from(&c.transpose());
            c = t * c;
        }
    }
    // The observed components, stacked.
    let mut rows: Vec<(usize, usize, f64)> = Vec::new(); // (state index, component, value)
    for (k, f) in fixes.iter().enumerate() {
        for c in 0..2 {
            if let Some(y) = f.get(c) {
                rows.push((k + 1, c, y));
            }
        }
    }
    let m = rows.len();
    let mut h = DMatrix::zeros(m, d);
    let mut y = DVector::zeros(m);
    let mut r = DMatrix::zeros(m, m);
    let ro = model.obs_cov();
    for (a, &(k, c, v)) in rows.iter().enumerate() {
        h[(a, 4 * k + c)] = 1.0;
        y[a] = v;
        for (b, &(k2, c2, _)) in rows.iter().enumerate() {
            if k2 == k {
                r[(a, b)] = ro[(c, c2)];
            }
        }
    }
    let s = &h * &sigma * h.transpose() + r;
    let chol = s.cholesky().unwrap();
    let hs = &h * &sigma;
    let mean = &mu + hs.transpose() * chol.solve(&(y - &h * &mu));
    let cov = &sigma - hs.transpose() * chol.solve(&hs);
    (mean, (&cov + cov.transpose()) * 0.5)
}

struct Case {
    problem: StateSpace<4, 2>,
    mean: DVector<f64>,
    cov: DMatrix<f64>,
}

/// The paper's model, 12 fixes with a lost one and two partial ones, and known inputs.
fn case() -> Case {
    let model = paper_model();
    let prior = paper_prior();
    let n = 12;
    let mut sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(21)).unwrap();
    sim.fixes[3] = Fix::missing();
    sim.fixes[6] = Fix::partial([sim.fixes[6].get(0), None]);
    sim.fixes[9] = Fix::partial([None, sim.fixes[9].get(1)]);
    let effects: Vec<SVector<f64, 4>> = (0..n)
        .map(|k| Vector4::new(0.5, -0.25, 0.1 * (k as f64).sin(), 0.05))
        .collect();
    let (mean, cov) = joint_posterior(&model, &prior, &sim.fixes, &effects);
    let problem = StateSpace::new(model, prior, sim.fixes)
        .unwrap()
        .with_inputs(ControlInputs::from_effects(effects).unwrap())
        .unwrap();
    Case { problem, mean, cov }
}

fn stack(path: &[SVector<f64, 4>]) -> DVector<f64> {
    DVector::from_iterator(4 * path.len(), path.iter().flat_map(|x| x.iter().copied()))
}

/// `DRAWS` stacked paths from `sampler` (one sweep each).
fn draws(sampler: &mut BlockedGibbs<4, 2>, seed: u64) -> Vec<DVector<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..DRAWS)
        .map(|_| {
            sampler.step(&mut rng).unwrap();
            stack(sampler.path())
        })
        .collect()
}

/// The functionals: components 0..4 of x_0, x_6 and x_12, and 12 random unit directions.
fn functionals(dim: usize) -> Vec<DVector<f64>> {
    let mut out = Vec::new();
    for k in [0, 6, 12] {
        for c in 0..4 {
            let mut u = DVector::zeros(dim);
            u[4 * k + c] = 1.0;
            out.push(u);
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for _ in 0..12 {
        let u = DVector::from_fn(dim, |_, _| rng.random_range(-1.0..1.0));
        out.push(u.normalize());
    }
    out
}

/// The largest |z| of the mean and variance checks over the functionals, and the bound.
fn worst_z(xs: &[DVector<f64>], mean: &DVector<f64>, cov: &DMatrix<f64>) -> (f64, f64) {
    let us = functionals(mean.len());
    let z_crit = bonferroni_z(ALPHA, 2 * us.len());
    let n = xs.len() as f64;
    let mut worst = 0f64;
    for u in &us {
        let mu = u.dot(mean);
        let v = (cov * u).dot(u);
        let f: Vec<f64> = xs.iter().map(|x| u.dot(x)).collect();
        let m = f.iter().sum::<f64>() / n;
        let var = f.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
        let z_mean = (m - mu) / (v / n).sqrt();
        let z_var = (var - v) / (v * (2.0 / n).sqrt());
        worst = worst.max(z_mean.abs()).max(z_var.abs());
    }
    (worst, z_crit)
}

#[test]
fn factored_blocked_draws_match_the_dense_joint_posterior() {
    let c = case();
    let mut s = BlockedGibbs::new(c.problem.clone())
        .unwrap()
        .with_covariance_update(CovarianceUpdate::SquareRoot)
        .unwrap();
    assert_eq!(s.covariance_update(), CovarianceUpdate::SquareRoot);
    let xs = draws(&mut s, 1);
    let (worst, z_crit) = worst_z(&xs, &c.mean, &c.cov);
    assert!(worst < z_crit, "worst |z| {worst:.2} (bound {z_crit:.2})");

    // Negative control: the same draws spread 1.2x in variance about the exact mean (a
    // sampler whose covariance is 20 % too wide) fail the same check.
    let wide: Vec<DVector<f64>> = xs
        .iter()
        .map(|x| &c.mean + (x - &c.mean) * 1.2f64.sqrt())
        .collect();
    let (worst_wide, _) = worst_z(&wide, &c.mean, &c.cov);
    eprintln!("worst |z| {worst:.2}, 20 % too wide {worst_wide:.2}, bound {z_crit:.2}");
    assert!(
        worst_wide > z_crit,
        "20 % too wide not rejected: {worst_wide:.2} (bound {z_crit:.2})"
    );
}

/// The factored sampler's backward steps propagate to the dense posterior's marginal
/// means and covariances (`m_{k|n} = o_k + G_k m_{k+1|n}`,
/// `P_{k|n} = L_k L_kᵀ + G_k P_{k+1|n} G_kᵀ`) to rounding, and agree with the
/// covariance-form sampler's to rounding: the same posterior. Negative control: the
/// covariance form's factors on a problem with `R` one part in 1e4 larger do not.
#[test]
fn factored_backward_steps_propagate_to_the_dense_posterior() {
    let c = case();
    let plain = BlockedGibbs::new(c.problem.clone()).unwrap();
    let sqrt = plain
        .clone()
        .with_covariance_update(CovarianceUpdate::SquareRoot)
        .unwrap();
    let n = c.problem.len();
    let propagate = |s: &BlockedGibbs<4, 2>| {
        let mut out = vec![(Vector4::zeros(), Matrix4::zeros()); n + 1];
        let last = s.backward_step(n).unwrap();
        let (mut m, mut p) = (last.offset, last.sqrt * last.sqrt.transpose());
        out[n] = (m, p);
        for k in (0..n).rev() {
            let b = s.backward_step(k).unwrap();
            m = b.offset + b.gain * m;
            p = b.sqrt * b.sqrt.transpose() + b.gain * p * b.gain.transpose();
            out[k] = (m, p);
        }
        out
    };
    let diff = |a: &[(Vector4<f64>, Matrix4<f64>)]| {
        let mut worst = 0f64;
        for (k, (m, p)) in a.iter().enumerate() {
            let em = c.mean.rows(4 * k, 4);
            let ep = c.cov.view((4 * k, 4 * k), (4, 4));
            worst = worst.max((m - em).amax() / em.amax().max(1.0));
            worst = worst.max((p - ep).amax() / ep.amax());
        }
        worst
    };
    let tol = 1e-9;
    let d_sqrt = diff(&propagate(&sqrt));
    let d_plain = diff(&propagate(&plain));
    assert!(d_sqrt < tol, "factored: {d_sqrt:e}");
    assert!(d_plain < tol, "covariance form: {d_plain:e}");
    // The filter outputs of the two forms agree too (the factored one is L Lᵀ).
    let (a, b) = (plain.filter_output(), sqrt.filter_output());
    assert!((a.log_likelihood - b.log_likelihood).abs() < 1e-9 * a.log_likelihood.abs());

    // Negative control: R 1e-4 larger moves the posterior by about 1e-5, above `tol`.
    let m = paper_model();
    let wrong_model = LinearGaussian::from_matrices(
        *m.transition(),
        *m.process_cov(),
        *m.observation(),
        m.obs_cov() * (1.0 + 1e-4),
    )
    .unwrap();
    let wrong = StateSpace::new(wrong_model, *c.problem.prior(), c.problem.fixes().to_vec())
        .unwrap()
        .with_inputs(c.problem.inputs().unwrap().clone())
        .unwrap();
    let wrong = BlockedGibbs::new(wrong)
        .unwrap()
        .with_covariance_update(CovarianceUpdate::SquareRoot)
        .unwrap();
    let d_wrong = diff(&propagate(&wrong));
    eprintln!(
        "propagated: factored {d_sqrt:e}, covariance form {d_plain:e}, R 1e-4 off {d_wrong:e}"
    );
    assert!(d_wrong > tol, "R 1e-4 off not told apart: {d_wrong:e}");
}

/// The factored sampler refreshes into its buffers without allocating, sweep after sweep
/// (the square-root filter output, offsets, gains and square roots are kept).
#[test]
fn factored_refresh_and_sweeps_do_not_allocate() {
    let c = case();
    let mut s = BlockedGibbs::new(c.problem)
        .unwrap()
        .with_covariance_update(CovarianceUpdate::SquareRoot)
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    s.refresh().unwrap();
    s.step(&mut rng).unwrap();
    let info = allocation_counter::measure(|| {
        for _ in 0..10 {
            s.refresh().unwrap();
            s.step(&mut rng).unwrap();
        }
    });
    assert_eq!(info.count_total, 0);
}

/// The smoothed means `m_{k|n}` propagated through a sampler's backward steps.
fn smoothed_means(s: &BlockedGibbs<4, 2>) -> Vec<Vector4<f64>> {
    let n = s.problem().len();
    let mut out = vec![Vector4::zeros(); n + 1];
    let mut m = s.backward_step(n).unwrap().offset;
    out[n] = m;
    for k in (0..n).rev() {
        let b = s.backward_step(k).unwrap();
        m = b.offset + b.gain * m;
        out[k] = m;
    }
    out
}

/// Tiny radar noise against a huge prior (track-core's square-root definiteness case, in
/// f64): the uniform-motion transition with a singular `Q = diag(0, 0, 1e-6, 1e-6)`, a
/// prior of 1e8 m² (and m²/s²), a radar variance of 1e-8 m², 200 fixes of a straight
/// track. Probed over prior 1e4-1e8 and radar variance 1e-6-1e-10: in f64 the default
/// Joseph form keeps every filtered covariance definite here (its bound,
/// `CovarianceUpdate::Joseph`, holds), the short form `Standard` does not (filtered
/// variances <= 0 from 1e6 / 1e-10 on), and the covariance-form sampler then samples from
/// the eigen square root of a clamped matrix without a word. The f32 case where Joseph's
/// form fails too is `track-core`'s `tests/square_root_ffbs.rs` (the blocked sampler is
/// f64 only).
fn tiny_noise_problem() -> StateSpace<4, 2> {
    let (n, dt) = (200, 1.0);
    let q = Matrix4::from_diagonal(&Vector4::new(0.0, 0.0, 1e-6, 1e-6));
    let t = Matrix4::new(
        1.0, 0.0, dt, 0.0, 0.0, 1.0, 0.0, dt, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    );
    let m = LinearGaussian::from_matrices(
        t,
        q,
        position_observation().unwrap(),
        Matrix2::identity() * 1e-8,
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let fixes: Vec<Fix<f64, 2>> = (0..n)
        .map(|k| {
            let x = k as f64 * 3.0 + rng.random_range(-1e-4..1e-4);
            Fix::full(Vector2::new(x, 2.0 * x))
        })
        .collect();
    let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 1e8).unwrap();
    StateSpace::new(m, prior, fixes).unwrap()
}

/// Smoothed means of the factored sampler against the Joseph covariance-form sampler's
/// (which stays definite in f64 on this case), in metres (and m/s): the two forms'
/// rounding over a 1e16 conditioning range. 5 % of the radar's standard deviation
/// (1e-4 m); measured 1.1e-6 m.
const TINY_NOISE_MEANS_ABS: f64 = 5e-6;

#[test]
fn factored_sampler_samples_where_the_short_form_loses_definiteness() {
    let problem = tiny_noise_problem();
    let mut sqrt = BlockedGibbs::new(problem.clone())
        .unwrap()
        .with_covariance_update(CovarianceUpdate::SquareRoot)
        .unwrap();
    // Every filtered covariance of the factored pass is L Lᵀ with a Cholesky factor, every
    // backward factor finite, and the draws finite.
    for g in &sqrt.filter_output().filtered {
        assert!(SmallCholesky::new(&g.cov).is_some(), "factored: indefinite");
    }
    for k in 0..=problem.len() {
        let b = sqrt.backward_step(k).unwrap();
        assert!(
            b.offset
                .iter()
                .chain(b.gain.iter())
                .chain(b.sqrt.iter())
                .all(|x| x.is_finite())
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        sqrt.step(&mut rng).unwrap();
        assert!(sqrt.path().iter().all(|x| x.iter().all(|v| v.is_finite())));
    }
    // Its posterior is the definite Joseph sampler's (the smoothed means agree).
    let joseph = BlockedGibbs::new(problem.clone()).unwrap();
    for g in &joseph.filter_output().filtered {
        assert!(SmallCholesky::new(&g.cov).is_some(), "Joseph: indefinite");
    }
    let (a, b) = (smoothed_means(&sqrt), smoothed_means(&joseph));
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).amax())
        .fold(0.0, f64::max);
    eprintln!("tiny noise: smoothed means differ by {worst:e}");
    assert!(
        worst < TINY_NOISE_MEANS_ABS,
        "smoothed means differ by {worst:e}"
    );

    // The negative control: the covariance form with the short update loses definiteness
    // on the same problem (a filtered variance <= 0), and its sampler does not say so.
    let short = BlockedGibbs::new(problem)
        .unwrap()
        .with_covariance_update(CovarianceUpdate::Standard)
        .unwrap();
    let lost = short
        .filter_output()
        .filtered
        .iter()
        .filter(|g| (0..4).any(|i| g.cov[(i, i)] <= 0.0))
        .count();
    assert!(lost > 0, "the short form stayed definite");
}

/// Bad input: the factored sampler with other sensors' fixes is a typed error, not a
/// silent fall-back to the covariance form.
#[test]
fn factored_sampler_refuses_other_sensors_fixes() {
    let c = case();
    let n = c.problem.len();
    let sensors = vec![Vec::<SensorFix<f64, 2>>::new(); n];
    let fused = c.problem.clone().with_sensor_fixes(sensors).unwrap();
    let err = BlockedGibbs::new(fused)
        .unwrap()
        .with_covariance_update(CovarianceUpdate::SquareRoot)
        .unwrap_err();
    assert!(matches!(err, Error::Unsupported { .. }), "{err}");
}
