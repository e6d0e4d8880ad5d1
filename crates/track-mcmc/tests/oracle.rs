//! Both samplers against the exact posterior: the RTS smoother's means and marginal
//! variances, the filter's marginal at `k = n` and the Kalman forecast.
//!
//! Bounds: for each compared scalar the z-score `(estimate - exact) / MCSE` is
//! approximately standard normal (Monte Carlo CLT, with the MCSE from the
//! rank-free `ess_mean` of the chains). A test making `K` comparisons fails when any
//! `|z|` exceeds `Φ⁻¹(1 - α / (2K))`, `α = FAMILY_ALPHA = 1e-3` (Bonferroni), so a
//! correct sampler fails a given seed with probability below 1e-3. For a variance the
//! estimate is the mean of the squared deviations `(x - mean)²`, and its MCSE is that
//! series' MCSE (for a Gaussian marginal, `σ² sqrt(2 / ESS)`).

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::{EXACT_ABS, FAMILY_ALPHA};
use common::{bonferroni_z, paper_model, paper_prior, problem, singular_q_model};
use track_core::{
    CovarianceUpdate, Gaussian, KalmanFilter, PaperModel, filter_steps, smooth_steps,
};
use track_mcmc::diagnostics::mcse_mean;
use track_mcmc::{
    Error, Posterior, RunSettings, SingleSiteGibbs, StateSpace, Store, run_blocked, run_single_site,
};

/// z-scores of the mean and of the variance of trace `(k, c)` against the exact
/// marginal `N(mean, var)`.
fn z_scores(post: &Posterior<4>, k: usize, c: usize, mean: f64, var: f64) -> (f64, f64) {
    let t = post.trace(k, c).unwrap();
    let n = (t.chains.len() * t.chains[0].len()) as f64;
    let m = t.chains.iter().flatten().sum::<f64>() / n;
    z_scores_about(&t.chains, m, mean, var)
}

/// z-scores of the sample mean `m` of `chains` and of their variance about `m` against
/// the exact marginal `N(mean, var)`.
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

/// The RTS smoother's marginals of `problem` under `model`, the exact posterior.
fn rts_marginals(model: &PaperModel, problem: &StateSpace<4, 2>) -> Vec<Gaussian<f64, 4>> {
    let kf = KalmanFilter::new(model);
    let filtered = kf.filter(problem.prior(), problem.fixes()).unwrap();
    kf.smooth(&filtered).unwrap().states
}

fn check_against_smoother(post: &Posterior<4>, smoothed: &[Gaussian<f64, 4>], what: &str) {
    let comparisons = smoothed.len() * 4 * 2;
    let z_crit = bonferroni_z(FAMILY_ALPHA, comparisons);
    for (k, s) in smoothed.iter().enumerate() {
        for c in 0..4 {
            let (zm, zv) = z_scores(post, k, c, s.mean[c], s.cov[(c, c)]);
            assert!(
                zm.abs() < z_crit,
                "{what}: mean of x_{k}[{c}] off by {zm:.2} MCSE (bound {z_crit:.2})"
            );
            assert!(
                zv.abs() < z_crit,
                "{what}: variance of x_{k}[{c}] off by {zv:.2} MCSE (bound {z_crit:.2})"
            );
        }
    }
    // The running (Welford) summaries agree with the stored draws exactly.
    for k in [0, smoothed.len() / 2, smoothed.len() - 1] {
        let d = post.trace(k, 0).unwrap().diagnostics().unwrap();
        assert!((post.mean(k).unwrap()[0] - d.mean).abs() < EXACT_ABS * (1.0 + d.mean.abs()));
        let v = post.variance(k).unwrap()[0];
        assert!((v - d.sd * d.sd).abs() < 1e-9 * v.max(1.0));
    }
}

#[test]
fn blocked_gibbs_matches_the_rts_smoother_within_bonferroni_mcse_bounds() {
    let model = paper_model();
    let p = problem(&model, 30, 11);
    let smoothed = rts_marginals(&model, &p);
    let settings = RunSettings::default()
        .with_iterations(0, 4000)
        .with_seed(5)
        .with_store(Store::All);
    let post = run_blocked(&p, &settings).unwrap();
    check_against_smoother(&post, &smoothed, "blocked");
}

#[test]
fn single_site_gibbs_matches_the_rts_smoother_within_bonferroni_mcse_bounds() {
    let model = paper_model();
    let p = problem(&model, 20, 12);
    let smoothed = rts_marginals(&model, &p);
    // The chain's autocorrelation time on this model is a few hundred sweeps: 4 x 40 000
    // sweeps, every 10th kept, give bulk ESS of several hundred per component.
    let settings = RunSettings::default()
        .with_iterations(2000, 40_000)
        .with_thin(10)
        .with_seed(6)
        .with_store(Store::All);
    let post = run_single_site(&p, &settings).unwrap();
    check_against_smoother(&post, &smoothed, "single-site");
    let worst = post.worst().unwrap().unwrap();
    assert!(worst.max_rhat < 1.05, "max R-hat {}", worst.max_rhat);
    assert!(
        worst.min_ess_bulk > 100.0,
        "min bulk ESS {}",
        worst.min_ess_bulk
    );
    assert!(
        worst.min_ess_tail > 100.0,
        "min tail ESS {}",
        worst.min_ess_tail
    );
}

#[test]
fn both_samplers_match_the_filter_marginal_at_the_present() {
    let model = paper_model();
    let p = problem(&model, 40, 13);
    let n = p.len();
    let filtered = KalmanFilter::new(&model)
        .filter(p.prior(), p.fixes())
        .unwrap();
    let exact = filtered.filtered[n - 1];
    let blocked = RunSettings::default().with_iterations(0, 5000).with_seed(1);
    let single = RunSettings::default()
        .with_iterations(3000, 40_000)
        .with_thin(10)
        .with_seed(2);
    let posts = [
        run_blocked(&p, &blocked).unwrap(),
        run_single_site(&p, &single).unwrap(),
    ];
    let z_crit = bonferroni_z(FAMILY_ALPHA, posts.len() * 4 * 2);
    for post in &posts {
        for c in 0..4 {
            let (zm, zv) = z_scores(post, n, c, exact.mean[c], exact.cov[(c, c)]);
            assert!(
                zm.abs() < z_crit && zv.abs() < z_crit,
                "x_n[{c}]: z {zm:.2}, {zv:.2}"
            );
        }
    }
}

#[test]
fn posterior_predictive_matches_the_kalman_forecast() {
    let model = paper_model();
    let p = problem(&model, 25, 14);
    let kf = KalmanFilter::new(&model);
    let exact = kf
        .forecast_after(&kf.filter(p.prior(), p.fixes()).unwrap(), 5)
        .unwrap();
    let blocked = RunSettings::default()
        .with_iterations(0, 4000)
        .with_seed(3)
        .with_forecast(5);
    let single = RunSettings::default()
        .with_iterations(3000, 40_000)
        .with_thin(10)
        .with_seed(4)
        .with_forecast(5);
    let posts = [
        run_blocked(&p, &blocked).unwrap(),
        run_single_site(&p, &single).unwrap(),
    ];
    let z_crit = bonferroni_z(FAMILY_ALPHA, posts.len() * 5 * 4 * 2);
    for post in &posts {
        let f = post.forecast().unwrap();
        assert!(f.is_ensemble());
        assert_eq!(f.present(), 25);
        assert_eq!(f.ensemble_size(), Some(post.chains() * post.kept()));
        for h in 1..=5 {
            let g = exact.marginal(h).unwrap();
            for c in 0..4 {
                let chains = post.forecast_trace(h, c).unwrap();
                let m = f.marginal(h).unwrap().mean[c];
                let (zm, zv) = z_scores_about(&chains, m, g.mean[c], g.cov[(c, c)]);
                assert!(
                    zm.abs() < z_crit && zv.abs() < z_crit,
                    "x_(n+{h})[{c}]: z {zm:.2}, {zv:.2} (bound {z_crit:.2})"
                );
            }
        }
    }
}

#[test]
fn single_site_refuses_a_singular_process_noise() {
    let p = problem(&singular_q_model(), 10, 15);
    match SingleSiteGibbs::new(p.clone()) {
        Err(Error::SingularCovariance { matrix, .. }) => assert!(matrix.contains('Q')),
        other => panic!("expected SingularCovariance, got {other:?}"),
    }
    let err = run_single_site(&p, &RunSettings::default()).unwrap_err();
    assert!(err.to_string().contains("blocked"), "{err}");
}

#[test]
fn blocked_gibbs_with_singular_noise_is_exact() {
    let model = singular_q_model();
    let p = problem(&model, 20, 16);
    let smoothed = rts_marginals(&model, &p);
    let settings = RunSettings::default()
        .with_iterations(0, 4000)
        .with_seed(8)
        .with_store(Store::All);
    let post = run_blocked(&p, &settings).unwrap();
    check_against_smoother(&post, &smoothed, "blocked, singular Q");
    // Q drives only the velocities: every draw satisfies p_{k+1} = p_k + a v_k exactly.
    let a = model.transition()[(0, 2)];
    for k in 0..20 {
        let (pk, vk, pn) = (
            post.trace(k, 0).unwrap(),
            post.trace(k, 2).unwrap(),
            post.trace(k + 1, 0).unwrap(),
        );
        for c in 0..pk.chains.len() {
            for i in 0..pk.chains[c].len() {
                let gap = pn.chains[c][i] - pk.chains[c][i] - a * vk.chains[c][i];
                assert!(
                    gap.abs() < EXACT_ABS * 1e2,
                    "k={k}: constraint violated by {gap:e}"
                );
            }
        }
    }
}

#[test]
fn both_samplers_match_the_smoother_with_irregular_step_models() {
    let target = track_core::ContinuousModel::viscous(0.1, 0.5).unwrap();
    let model = track_core::IrregularModel::new(
        target,
        1.0,
        track_core::position_observation().unwrap(),
        nalgebra::Matrix2::identity() * 16.0,
    )
    .unwrap();
    let times: Vec<f64> = (1..=12)
        .map(|i| i as f64 + 0.4 * ((i * 7) % 3) as f64)
        .collect();
    let steps = model.models_for_times(0.0, &times).unwrap();
    let prior = paper_prior();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(17);
    let mut sim = track_core::simulate(&steps.as_slice(), &prior, 12, &mut rng).unwrap();
    common::with_gaps(&mut sim.fixes);
    let p = StateSpace::with_step_models(
        steps.clone(),
        model.nominal().clone(),
        prior,
        sim.fixes.clone(),
    )
    .unwrap();
    let mut out = track_core::FilterOutput::with_capacity(12);
    filter_steps(
        &steps.as_slice(),
        CovarianceUpdate::Joseph,
        &prior,
        &sim.fixes,
        &mut out,
    )
    .unwrap();
    let mut smoothed = track_core::Smoothed::with_capacity(12);
    smooth_steps(&steps.as_slice(), &out, &mut smoothed).unwrap();
    let blocked = RunSettings::default()
        .with_iterations(0, 4000)
        .with_seed(9)
        .with_store(Store::All);
    check_against_smoother(
        &run_blocked(&p, &blocked).unwrap(),
        &smoothed.states,
        "blocked, irregular",
    );
    let single = RunSettings::default()
        .with_iterations(3000, 40_000)
        .with_thin(10)
        .with_seed(10)
        .with_store(Store::All);
    check_against_smoother(
        &run_single_site(&p, &single).unwrap(),
        &smoothed.states,
        "single-site, irregular",
    );
}
