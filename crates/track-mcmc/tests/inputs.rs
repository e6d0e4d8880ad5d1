//! Both samplers, and the noise-learning sampler, with known control inputs
//! `x_k = T x_{k-1} + B u_k + φ_k`, against the exact posterior with inputs (the RTS
//! smoother and the Kalman forecast of `track-core` with the same inputs), the exact
//! full conditionals and the closed-form `q` conditional; each check beside its negative
//! control (a sampler that ignores the inputs, an oracle whose smoother drops them, a
//! conditional without `b_{k+1}`), and the typed errors of inputs that are too short.
//!
//! Statistical bounds as in `tests/oracle.rs`: each compared scalar's z-score against
//! its MCSE is approximately standard normal; a test of `K` comparisons fails when some
//! `|z|` exceeds `Φ⁻¹(1 - α / (2K))`, `α = FAMILY_ALPHA = 1e-3` (Bonferroni).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::tolerance::FAMILY_ALPHA;
use common::{bonferroni_z, paper_model, paper_prior, with_gaps};
use nalgebra::{Matrix4, Matrix4x2, SMatrix, SVector, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{ControlInputs, Forecast, Gaussian, KalmanFilter, PaperModel, simulate};
use track_mcmc::diagnostics::mcse_mean;
use track_mcmc::{
    Error, NoiseGibbs, NoiseSettings, Parameter, Posterior, RunSettings, SingleSiteGibbs,
    StateSpace, Store, run_blocked, run_noise, run_single_site,
};

/// Commands act on the velocities: one second of acceleration.
fn b_matrix() -> Matrix4x2<f64> {
    Matrix4x2::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
}

/// `count` commands of up to 2 m/s² per axis (against `q = 0.5 m²/s³`: each shifts the
/// velocity by several process-noise sds), seeded.
fn inputs(count: usize, seed: u64) -> ControlInputs<f64, 4> {
    inputs_up_to(2.0, count, seed)
}

/// `count` commands uniform in `[-a, a]` m/s² per axis, seeded.
fn inputs_up_to(a: f64, count: usize, seed: u64) -> ControlInputs<f64, 4> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let u: Vec<Vector2<f64>> = (0..count)
        .map(|_| Vector2::from_fn(|_, _| rng.random_range(-a..a)))
        .collect();
    ControlInputs::new(&b_matrix(), &u).unwrap()
}

/// A track of `n` fixes simulated under `model` with the first `n` inputs (gaps as
/// `common::with_gaps`), and the problem with all the inputs (`n + H` for a forecast).
fn problem_with(
    model: &PaperModel,
    n: usize,
    inputs: &ControlInputs<f64, 4>,
    seed: u64,
) -> StateSpace<4, 2> {
    let prior = paper_prior();
    let mut sim = simulate(
        &inputs.over(model),
        &prior,
        n,
        &mut ChaCha8Rng::seed_from_u64(seed),
    )
    .unwrap();
    with_gaps(&mut sim.fixes);
    StateSpace::new(model.clone(), prior, sim.fixes)
        .unwrap()
        .with_inputs(inputs.clone())
        .unwrap()
}

/// The same track without its inputs (a sampler that ignores them).
fn without_inputs(p: &StateSpace<4, 2>) -> StateSpace<4, 2> {
    StateSpace::new(paper_model(), *p.prior(), p.fixes().to_vec()).unwrap()
}

/// The exact posterior with inputs: the RTS smoother's marginals and the forecast of `h`
/// steps.
fn exact(
    model: &PaperModel,
    p: &StateSpace<4, 2>,
    h: usize,
) -> (Vec<Gaussian<f64, 4>>, Forecast<f64, 4>) {
    let kf = KalmanFilter::new(model);
    let inputs = p.inputs().unwrap();
    let out = kf.filter_with_inputs(p.prior(), p.fixes(), inputs).unwrap();
    let forecast = kf.forecast_after_with_inputs(&out, h, inputs).unwrap();
    (kf.smooth(&out).unwrap().states, forecast)
}

/// The exact smoother of a smoother that drops the input (the filter's predicted means
/// without `b_{k+1}`): the negative control of the oracle.
fn smoother_dropping_the_input(model: &PaperModel, p: &StateSpace<4, 2>) -> Vec<Gaussian<f64, 4>> {
    let kf = KalmanFilter::new(model);
    let inputs = p.inputs().unwrap();
    let mut out = kf.filter_with_inputs(p.prior(), p.fixes(), inputs).unwrap();
    for k in 0..out.len() {
        out.predicted[k].mean -= inputs.effects()[k];
    }
    kf.smooth(&out).unwrap().states
}

/// z-scores of the mean and the variance of `chains` about their mean `m` against
/// `N(mean, var)`.
fn z_scores_about(chains: &[Vec<f64>], m: f64, mean: f64, var: f64) -> (f64, f64) {
    let n = (chains.len() * chains[0].len()) as f64;
    let z_mean = (m - mean) / mcse_mean(chains).unwrap();
    let sq: Vec<Vec<f64>> = chains
        .iter()
        .map(|ch| ch.iter().map(|x| (x - m) * (x - m)).collect())
        .collect();
    let var_hat = sq.iter().flatten().sum::<f64>() / n;
    let z_var = (var_hat - var) / mcse_mean(&sq).unwrap();
    (z_mean, z_var)
}

/// The largest `|z|` of the states' means and variances against `smoothed`, and of the
/// forecast's against `forecast` (if given), with the number of comparisons.
fn worst_z(
    post: &Posterior<4>,
    smoothed: &[Gaussian<f64, 4>],
    forecast: Option<&Forecast<f64, 4>>,
) -> (f64, usize) {
    let (mut worst, mut count) = (0f64, 0);
    for (k, s) in smoothed.iter().enumerate() {
        for c in 0..4 {
            let t = post.trace(k, c).unwrap();
            let n = (t.chains.len() * t.chains[0].len()) as f64;
            let m = t.chains.iter().flatten().sum::<f64>() / n;
            let (zm, zv) = z_scores_about(&t.chains, m, s.mean[c], s.cov[(c, c)]);
            worst = worst.max(zm.abs()).max(zv.abs());
            count += 2;
        }
    }
    if let Some(exact) = forecast {
        let f = post.forecast().unwrap();
        for h in 1..=exact.horizon() {
            let g = exact.marginal(h).unwrap();
            for c in 0..4 {
                let chains = post.forecast_trace(h, c).unwrap();
                let m = f.marginal(h).unwrap().mean[c];
                let (zm, zv) = z_scores_about(&chains, m, g.mean[c], g.cov[(c, c)]);
                worst = worst.max(zm.abs()).max(zv.abs());
                count += 2;
            }
        }
    }
    (worst, count)
}

const N: usize = 25;
const H: usize = 5;

fn blocked_settings() -> RunSettings {
    RunSettings::default()
        .with_iterations(0, 3000)
        .with_seed(5)
        .with_store(Store::All)
        .with_forecast(H)
}

/// FFBS with inputs: 26 states x 4 components and 5 forecast steps x 4, means and
/// variances, 248 comparisons at Bonferroni bound 4.13.
#[test]
fn blocked_gibbs_with_inputs_matches_the_rts_smoother_and_forecast_with_inputs() {
    let model = paper_model();
    let p = problem_with(&model, N, &inputs(N + H, 1), 11);
    let (smoothed, forecast) = exact(&model, &p, H);
    let post = run_blocked(&p, &blocked_settings()).unwrap();
    let (worst, count) = worst_z(&post, &smoothed, Some(&forecast));
    let z_crit = bonferroni_z(FAMILY_ALPHA, count);
    assert!(worst < z_crit, "worst |z| {worst:.2} (bound {z_crit:.2})");
}

/// Negative controls of the check above, on the same runs and bound: a blocked sampler
/// that ignores the inputs, and the correct sampler against a smoother that drops the
/// input. Power: the inputs move the posterior means by many posterior sds (the velocity
/// by up to 2 m/s per step against sds of about 1 m/s), hundreds of MCSE at 12 000 draws,
/// so the worst `|z|` lies far beyond the bound (measured 395 and 385, against 2.8 for
/// the correct pair).
#[test]
fn blocked_gibbs_check_rejects_a_sampler_ignoring_the_inputs_and_a_smoother_dropping_them() {
    let model = paper_model();
    let p = problem_with(&model, N, &inputs(N + H, 1), 11);
    let (smoothed, forecast) = exact(&model, &p, H);
    let ignoring = run_blocked(&without_inputs(&p), &blocked_settings()).unwrap();
    let (worst, count) = worst_z(&ignoring, &smoothed, Some(&forecast));
    let z_crit = bonferroni_z(FAMILY_ALPHA, count);
    assert!(
        worst > z_crit,
        "a sampler ignoring the inputs passed: {worst:.2}"
    );
    let post = run_blocked(&p, &blocked_settings()).unwrap();
    let (worst, count) = worst_z(&post, &smoother_dropping_the_input(&model, &p), None);
    let z_crit = bonferroni_z(FAMILY_ALPHA, count);
    assert!(
        worst > z_crit,
        "a smoother dropping the inputs passed: {worst:.2}"
    );
}

fn single_settings() -> RunSettings {
    // As tests/oracle.rs: autocorrelation times of a few hundred sweeps on this model.
    RunSettings::default()
        .with_iterations(2000, 30_000)
        .with_thin(10)
        .with_seed(6)
        .with_store(Store::All)
        .with_forecast(H)
}

/// Single-site Gibbs with inputs: 16 states and 5 forecast steps, 168 comparisons; the
/// sampler ignoring the inputs fails the same check (power as for FFBS: worst `|z|`
/// measured 361 against 2.8 for the correct sampler).
#[test]
fn single_site_gibbs_with_inputs_matches_the_rts_smoother_and_rejects_ignoring_them() {
    let model = paper_model();
    let n = 15;
    let p = problem_with(&model, n, &inputs(n + H, 2), 12);
    let (smoothed, forecast) = exact(&model, &p, H);
    let post = run_single_site(&p, &single_settings()).unwrap();
    let (worst, count) = worst_z(&post, &smoothed, Some(&forecast));
    let z_crit = bonferroni_z(FAMILY_ALPHA, count);
    assert!(worst < z_crit, "worst |z| {worst:.2} (bound {z_crit:.2})");
    let ignoring = run_single_site(&without_inputs(&p), &single_settings()).unwrap();
    let (worst, _) = worst_z(&ignoring, &smoothed, Some(&forecast));
    assert!(
        worst > z_crit,
        "a sampler ignoring the inputs passed: {worst:.2}"
    );
}

/// The full conditional of each site against the dense product of its three Gaussian
/// factors, `N(x_k; T x_{k-1} + b_k, Q) N(x_{k+1}; T x_k + b_{k+1}, Q) N(y_k; C x_k, R)`
/// (the prior's `N(x_0; m0, P0)` at `k = 0`), formed here with explicit inverses; the
/// negative control drops `b_{k+1}` from the second factor and misses.
#[test]
fn single_site_full_conditionals_with_inputs_match_the_dense_conditional() {
    let model = paper_model();
    let n = 12;
    let p = problem_with(&model, n, &inputs(n, 3), 13);
    let b = p.inputs().unwrap().effects().to_vec();
    let mut s = SingleSiteGibbs::new(p.clone()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let path: Vec<SVector<f64, 4>> = (0..=n)
        .map(|_| SVector::from_fn(|_, _| rng.random_range(-20.0..20.0)))
        .collect();
    s.set_path(&path).unwrap();
    let (t, q, c, r) = (
        *model.transition(),
        *model.process_cov(),
        *model.observation(),
        *model.obs_cov(),
    );
    let qi = q.try_inverse().unwrap();
    let dense = |k: usize, drop_next: bool| -> Gaussian<f64, 4> {
        let mut lambda = SMatrix::<f64, 4, 4>::zeros();
        let mut h = SVector::<f64, 4>::zeros();
        if k == 0 {
            let pi = p.prior().cov.try_inverse().unwrap();
            lambda += pi;
            h += pi * p.prior().mean;
        } else {
            lambda += qi;
            h += qi * (t * path[k - 1] + b[k - 1]);
            let fix = &p.fixes()[k - 1];
            for j in 0..2 {
                if let Some(y) = fix.get(j) {
                    let cj = c.row(j).transpose();
                    lambda += cj * cj.transpose() / r[(j, j)];
                    h += cj * y / r[(j, j)];
                }
            }
        }
        if k < n {
            let next = if drop_next {
                path[k + 1]
            } else {
                path[k + 1] - b[k]
            };
            lambda += t.transpose() * qi * t;
            h += t.transpose() * qi * next;
        }
        let cov = lambda.try_inverse().unwrap();
        Gaussian { mean: cov * h, cov }
    };
    let (mut right, mut wrong) = (0f64, 0f64);
    for k in 0..=n {
        let got = s.full_conditional(k).unwrap();
        let scale = got.mean.amax().max(1.0);
        right = right.max((got.mean - dense(k, false).mean).amax() / scale);
        right = right.max((got.cov - dense(k, false).cov).amax() / got.cov.amax());
        if k < n {
            wrong = wrong.max((got.mean - dense(k, true).mean).amax() / scale);
        }
    }
    // Explicit inverses of well-conditioned 4x4 matrices against Cholesky factors.
    assert!(right < 1e-9, "relative gap {right:e}");
    assert!(wrong > 1e-3, "dropping b_(k+1) passed: {wrong:e}");
    assert!(diag_r(&r));
}

/// The paper's R is diagonal (the dense conditional above uses it per component).
fn diag_r(r: &SMatrix<f64, 2, 2>) -> bool {
    r[(0, 1)] == 0.0 && r[(1, 0)] == 0.0
}

/// The paper's model's `Q` is built with `accel_psd = 0.5`: `Q1 = Q / 0.5`.
const Q_REF: f64 = 0.5;

/// `q | x ~ IG(a + ½ Σ rank Q1, b + ½ Σ d_kᵀ Q1⁻¹ d_k)` with `d_k = x_k - T x_{k-1} - b_k`;
/// the control, the residuals without `b_k`, gives another scale.
#[test]
fn the_q_conditional_with_inputs_uses_the_residuals_net_of_the_input() {
    let model = paper_model();
    let n = 12;
    let p = problem_with(&model, n, &inputs(n, 4), 14);
    let b = p.inputs().unwrap().effects().to_vec();
    let settings = NoiseSettings::known().with_learned_process(Q_REF, None);
    let s = NoiseGibbs::new(p.clone(), &settings).unwrap();
    let path: Vec<SVector<f64, 4>> = (0..=n)
        .map(|k| SVector::from_fn(|i, _| (k * (i + 1)) as f64 * 0.7 - 3.0))
        .collect();
    let q1_inv: Matrix4<f64> = (model.process_cov() / Q_REF).try_inverse().unwrap();
    let t = model.transition();
    let scale = |net: bool| -> f64 {
        let ss: f64 = (1..=n)
            .map(|k| {
                let mut d = path[k] - t * path[k - 1];
                if net {
                    d -= b[k - 1];
                }
                (d.transpose() * q1_inv * d)[(0, 0)]
            })
            .sum();
        Q_REF + 0.5 * ss
    };
    let got = s.process_conditional(&path).unwrap();
    assert!((got.scale - scale(true)).abs() < 1e-9 * got.scale);
    assert!((got.scale - scale(false)).abs() > 1e-3 * got.scale);
}

/// Learned `q`, `s²` and viscosity `g` on a long track with inputs: each posterior mean
/// within `z_crit` posterior sds of the truth (one replication, 3 parameters, Bonferroni
/// at `FAMILY_ALPHA`: 3.41), which holds for a calibrated posterior with `n = 150`
/// fixes (the likelihood dominates the vague priors). The same sampler without the
/// inputs attributes the commands to process noise: the commands (up to 5 m/s²) add
/// about `25/3 m²/s²` of velocity variance per step against `Q_vv ≈ 0.45`, so its `q`
/// comes out high; but `q` is identified to only about 30 % by 4 m fixes, so this
/// control's margin is small (measured `z = 4.2` against the bound 3.41; the correct
/// sampler's worst `|z|` 2.4). The sharp check of the learned-noise path is the exact
/// equivalence below (`learned_noise_with_inputs_equals_the_shifted_problem_without_them`).
#[test]
fn learned_noise_and_viscosity_with_inputs_cover_the_truth_and_reject_ignoring_them() {
    let model = paper_model();
    let n = 150;
    let p = problem_with(&model, n, &inputs_up_to(5.0, n, 5), 15);
    let noise = NoiseSettings::default()
        .with_learned_process(Q_REF, None)
        .with_learned_viscosity(0.1, None);
    let settings = RunSettings::default()
        .with_iterations(300, 1500)
        .with_seed(8)
        .with_store(Store::LastState);
    let z_crit = bonferroni_z(FAMILY_ALPHA, 3);
    let z = |post: &Posterior<4>, which: Parameter, truth: f64| -> f64 {
        let t = post.parameter(which).unwrap();
        let m = t.mean();
        let n = t.chains.iter().map(Vec::len).sum::<usize>() as f64;
        let sd = (t
            .chains
            .iter()
            .flatten()
            .map(|x| (x - m).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        (m - truth) / sd
    };
    let post = run_noise(&p, &noise, &settings).unwrap();
    for (which, truth) in [
        (Parameter::ProcessIntensity, Q_REF),
        (Parameter::MeasurementVariance, 16.0),
        (Parameter::Viscosity, 0.1),
    ] {
        let zi = z(&post, which, truth);
        assert!(zi.abs() < z_crit, "{which}: z {zi:.2} (bound {z_crit:.2})");
    }
    let ignoring = run_noise(&without_inputs(&p), &noise, &settings).unwrap();
    let zq = z(&ignoring, Parameter::ProcessIntensity, Q_REF);
    assert!(zq > z_crit, "q without the inputs: z {zq:.2}");
}

/// With nothing learned the noise sampler is the blocked sampler bit for bit, inputs
/// included (the forecast too).
#[test]
fn with_nothing_learned_and_inputs_the_noise_sampler_is_the_blocked_sampler_bit_for_bit() {
    let p = problem_with(&paper_model(), 15, &inputs(15 + 3, 6), 16);
    let settings = RunSettings::default()
        .with_iterations(5, 200)
        .with_seed(17)
        .with_forecast(3)
        .with_store(Store::All);
    assert_eq!(
        run_blocked(&p, &settings).unwrap(),
        run_noise(&p, &NoiseSettings::known(), &settings).unwrap()
    );
}

#[test]
fn inputs_shorter_than_the_fixes_are_a_typed_error() {
    let model = paper_model();
    let p = problem_with(&model, 10, &inputs(10, 7), 17);
    let plain = without_inputs(&p);
    match plain.clone().with_inputs(inputs(9, 7)) {
        Err(Error::Core(track_core::Error::DimensionMismatch {
            expected: 10,
            found: 9,
            ..
        })) => {}
        other => panic!("expected a dimension mismatch, got {other:?}"),
    }
    // Negative control: one per fix is accepted.
    assert!(plain.with_inputs(inputs(10, 7)).is_ok());
}

/// A forecast needs an input for each of its steps: a horizon beyond them is refused by
/// every sampler's run (not propagated without the commands); the horizon they cover
/// runs.
#[test]
fn a_forecast_beyond_the_inputs_is_a_typed_error_for_every_sampler() {
    let model = paper_model();
    let p = problem_with(&model, 10, &inputs(10 + 2, 8), 18);
    let settings = |h: usize| {
        RunSettings::default()
            .with_iterations(200, 50)
            .with_seed(1)
            .with_forecast(h)
    };
    let refused = |r: Result<Posterior<4>, Error>| match r {
        Err(Error::Core(track_core::Error::DimensionMismatch {
            expected: 3,
            found: 2,
            ..
        })) => {}
        other => panic!("expected a dimension mismatch, got {:?}", other.map(|_| ())),
    };
    refused(run_blocked(&p, &settings(3)));
    refused(run_single_site(&p, &settings(3)));
    refused(run_noise(&p, &NoiseSettings::default(), &settings(3)));
    assert!(run_blocked(&p, &settings(2)).is_ok());
    assert!(run_single_site(&p, &settings(2)).is_ok());
    assert!(run_noise(&p, &NoiseSettings::default(), &settings(2)).is_ok());
    // Without a forecast the inputs need cover only the fixes.
    assert!(run_blocked(&p, &settings(0)).is_ok());
}

/// The input is a known shift (a closed form): with `c_k = T c_{k-1} + b_k`, `c_0 = 0`,
/// the track `x_k` with inputs is `x'_k + c_k` for the track `x'_k` without them whose
/// fixes are `y_k - C c_k`. So the noise-learning sampler (`q`, `s²` and the collapsed
/// move) on the problem with inputs draws, from the same seeds, the same `q` and `s²`
/// and the states of the shifted problem plus `c_k`, to rounding: every step that reads
/// the inputs (the forward filter, the backward offsets, the `q` residuals, the
/// forecast) is checked at once. The negative control, the sampler ignoring the inputs
/// on the unshifted fixes, is far from it.
#[test]
fn learned_noise_with_inputs_equals_the_shifted_problem_without_them() {
    let model = paper_model();
    let (n, h) = (40, 3);
    let p = problem_with(&model, n, &inputs(n + h, 9), 19);
    let b = p.inputs().unwrap().effects().to_vec();
    let (t, c) = (*model.transition(), *model.observation());
    let mut shift = vec![SVector::<f64, 4>::zeros(); n + h + 1];
    for k in 1..=n + h {
        shift[k] = t * shift[k - 1] + b[k - 1];
    }
    let fixes: Vec<_> = p
        .fixes()
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let cy = c * shift[i + 1];
            track_core::Fix::partial([0, 1].map(|j| f.get(j).map(|y| y - cy[j])))
        })
        .collect();
    let shifted = StateSpace::new(model.clone(), *p.prior(), fixes).unwrap();
    let noise = NoiseSettings::default().with_learned_process(Q_REF, None);
    let settings = RunSettings::default()
        .with_iterations(200, 300)
        .with_seed(3)
        .with_forecast(h)
        .with_store(Store::All);
    let with = run_noise(&p, &noise, &settings).unwrap();
    let gap = |other: &Posterior<4>| -> f64 {
        let mut w = 0f64;
        for which in [Parameter::ProcessIntensity, Parameter::MeasurementVariance] {
            let (a, b) = (
                with.parameter(which).unwrap(),
                other.parameter(which).unwrap(),
            );
            for (x, y) in a.chains.iter().flatten().zip(b.chains.iter().flatten()) {
                w = w.max((x - y).abs() / x.abs());
            }
        }
        for k in 0..=n {
            for comp in 0..4 {
                let (a, b) = (with.trace(k, comp).unwrap(), other.trace(k, comp).unwrap());
                for (x, y) in a.chains.iter().flatten().zip(b.chains.iter().flatten()) {
                    w = w.max((x - (y + shift[k][comp])).abs() / (1.0 + x.abs()));
                }
            }
        }
        for hh in 1..=h {
            for comp in 0..4 {
                let (a, b) = (
                    with.forecast_trace(hh, comp).unwrap(),
                    other.forecast_trace(hh, comp).unwrap(),
                );
                for (x, y) in a.iter().flatten().zip(b.iter().flatten()) {
                    w = w.max((x - (y + shift[n + hh][comp])).abs() / (1.0 + x.abs()));
                }
            }
        }
        w
    };
    let equal = gap(&run_noise(&shifted, &noise, &settings).unwrap());
    // Rounding of the shifted arithmetic (sums of terms of order 10^2 to 10^3, compounded
    // over 500 sweeps of a contracting chain): measured 4e-14, so 1e-6 has a wide margin
    // (and the control misses it by 18, relative).
    assert!(equal < 1e-6, "gap {equal:e}");
    let ignoring = gap(&run_noise(&without_inputs(&p), &noise, &settings).unwrap());
    assert!(ignoring > 1e-2, "ignoring the inputs: gap {ignoring:e}");
}

/// Changes nothing.
struct Nothing;

impl track_mcmc::GibbsBlock<4, 2> for Nothing {
    fn update<R: rand::Rng + ?Sized>(
        &mut self,
        _: track_mcmc::BlockContext<'_, 4, 2>,
        _: &mut R,
    ) -> Result<(), Error> {
        Ok(())
    }
}

/// A user's block in the sweep ([`track_mcmc::ExtendedGibbs`]) and a boxed trait-object
/// sampler keep the inputs: with a block that changes nothing, the extended sampler is
/// the blocked sampler with inputs draw for draw (the forecast too), and both refuse a
/// horizon beyond the inputs, through the box as well.
#[test]
fn extended_and_boxed_samplers_carry_the_inputs_and_their_forecast_limit() {
    use track_mcmc::{BlockedGibbs, DynSampler, ExtendedGibbs, run_chains};
    let p = problem_with(&paper_model(), 15, &inputs(15 + 3, 10), 20);
    let settings = |h: usize| {
        RunSettings::default()
            .with_iterations(5, 200)
            .with_seed(17)
            .with_forecast(h)
            .with_store(Store::All)
    };
    let plain = run_blocked(&p, &settings(3)).unwrap();
    let extended = run_chains(&settings(3), |_, _| ExtendedGibbs::new(p.clone(), Nothing)).unwrap();
    assert_eq!(plain, extended);
    // Negative control: the extended sampler without the inputs draws otherwise.
    let ignoring = run_chains(&settings(3), |_, _| {
        ExtendedGibbs::new(without_inputs(&p), Nothing)
    })
    .unwrap();
    assert_ne!(plain, ignoring);
    assert!(run_chains(&settings(4), |_, _| ExtendedGibbs::new(p.clone(), Nothing)).is_err());
    type Boxed = Box<dyn DynSampler<4> + Send>;
    let boxed = |h: usize| {
        run_chains(&settings(h), |_, _| -> Result<Boxed, Error> {
            Ok(Box::new(BlockedGibbs::new(p.clone())?))
        })
    };
    assert_eq!(boxed(3).unwrap(), plain);
    assert!(matches!(
        boxed(4),
        Err(Error::Core(track_core::Error::DimensionMismatch { .. }))
    ));
}
