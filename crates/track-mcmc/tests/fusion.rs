//! Both samplers with drone fixes fused (issue 16, point 2): against the exact posterior
//! of the fused model, the RTS smoother over `track-core`'s fused filter, with lost radar
//! fixes and components and missing drone fixes; a learned radar noise applies to the
//! radar only.
//!
//! Bounds as in `tests/oracle.rs`: each compared scalar's z-score `(estimate - exact) /
//! MCSE` is approximately standard normal; a test of `K` comparisons fails when some
//! `|z|` exceeds `Φ⁻¹(1 - α / (2K))`, `α = FAMILY_ALPHA = 1e-3` (Bonferroni).
//!
//! Negative controls: the same sampler on the problem with one drone fix dropped (or, for
//! the noise sampler, the oracle with the learned radar level wrongly applied to the drone
//! fixes too) must be rejected by the same bound. Power: the exact wrong-variant
//! posterior is known, so each control first computes the z-score the wrong variant would
//! have at its worst state, `|m_wrong - m_exact| / (sd_wrong / sqrt(ESS_min))` with the
//! run's smallest ESS, and asserts it exceeds twice the bound (so the control's failure
//! is certain, not a matter of luck), then checks that the run is rejected.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::FAMILY_ALPHA;
use common::{bonferroni_z, paper_prior, with_gaps};
use nalgebra::{Matrix2, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Fix, FusedStep, Gaussian, KalmanFilter, PaperModel, SensorFix, simulate,
};
use track_mcmc::diagnostics::mcse_mean;
use track_mcmc::{
    InverseGamma, MeasurementNoise, NoiseSettings, Posterior, ProcessNoise, RunSettings,
    StateSpace, Store, run_blocked, run_noise, run_single_site,
};

/// A poor radar: 15 m per axis.
fn poor_radar(meas_std: f64) -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, meas_std).unwrap()
}

/// The step whose full, precise drone fix the negative controls drop.
const DROPPED_STEP: usize = 8;

/// A track of `n` radar fixes (with `common::with_gaps`' lost fixes and components)
/// and 0 to 3 drone fixes per step (sd 1 to 5 m per axis, correlated, each missing with
/// probability 0.3, one with a lost component), simulated from the true positions with
/// their stated covariances; step `DROPPED_STEP` has one full 1.5 m fix, first.
fn problem(model: &PaperModel, n: usize, seed: u64) -> StateSpace<4, 2> {
    let prior = paper_prior();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sim = simulate(&model, &prior, n, &mut rng).unwrap();
    with_gaps(&mut sim.fixes);
    let sensors = sim
        .states
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let k = i + 1;
            let truth = Vector2::new(x[0], x[1]);
            let mut out = vec![];
            for j in 0..3 {
                let forced = k == DROPPED_STEP && j == 0;
                if !forced && rng.random::<f64>() < 0.3 {
                    continue;
                }
                let (sd, rho) = if forced {
                    (1.5, 0.0)
                } else {
                    (rng.random_range(1.0..5.0), rng.random_range(-0.5..0.5))
                };
                let cov = Matrix2::new(sd * sd, rho * sd * sd, rho * sd * sd, sd * sd);
                let l = cov.cholesky().unwrap().l();
                let z = Vector2::new(normal(&mut rng), normal(&mut rng));
                let y = truth + l * z;
                let fix = if k == 5 && j == 1 {
                    Fix::partial([Some(y[0]), None])
                } else {
                    Fix::full(y)
                };
                out.push(SensorFix::new(fix, cov).unwrap());
            }
            out
        })
        .collect();
    StateSpace::new(model.clone(), prior, sim.fixes)
        .unwrap()
        .with_sensor_fixes(sensors)
        .unwrap()
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    use rand::distr::Distribution;
    rand_distr::StandardNormal.sample(rng)
}

/// The problem with the first drone fix of `DROPPED_STEP` removed.
fn without_dropped(p: &StateSpace<4, 2>, model: &PaperModel) -> StateSpace<4, 2> {
    let sensors = (1..=p.len())
        .map(|k| {
            let mut s = p.sensor_fixes(k).to_vec();
            if k == DROPPED_STEP {
                s.remove(0);
            }
            s
        })
        .collect();
    StateSpace::new(model.clone(), *p.prior(), p.fixes().to_vec())
        .unwrap()
        .with_sensor_fixes(sensors)
        .unwrap()
}

/// The exact posterior marginals of `p`'s fused model under `model` (radar `R` from the
/// model, drone covariances scaled by `sensor_scale`).
fn fused_rts(model: &PaperModel, p: &StateSpace<4, 2>, sensor_scale: f64) -> Vec<Gaussian<f64, 4>> {
    let steps: Vec<_> = (1..=p.len())
        .map(|k| {
            FusedStep::new(
                p.fixes()[k - 1],
                p.sensor_fixes(k)
                    .iter()
                    .map(|s| SensorFix::new(*s.fix(), s.cov() * sensor_scale).unwrap())
                    .collect(),
            )
        })
        .collect();
    let kf = KalmanFilter::new(model);
    kf.smooth(&kf.filter_fused(p.prior(), &steps).unwrap())
        .unwrap()
        .states
}

/// The worst `|z|` of the means and variances of every state against `exact`, and the
/// smallest ESS of the mean over the compared traces.
fn worst_z(post: &Posterior<4>, exact: &[Gaussian<f64, 4>]) -> (f64, String, f64) {
    let mut worst = (0f64, String::new());
    let mut min_ess = f64::INFINITY;
    for (k, s) in exact.iter().enumerate() {
        for c in 0..4 {
            let t = post.trace(k, c).unwrap();
            let n = (t.chains.len() * t.chains[0].len()) as f64;
            let m = t.chains.iter().flatten().sum::<f64>() / n;
            let mcse = mcse_mean(&t.chains).unwrap();
            let sd = (t
                .chains
                .iter()
                .flatten()
                .map(|x| (x - m) * (x - m))
                .sum::<f64>()
                / n)
                .sqrt();
            min_ess = min_ess.min((sd / mcse).powi(2));
            let zm = (m - s.mean[c]) / mcse;
            let sq: Vec<Vec<f64>> = t
                .chains
                .iter()
                .map(|ch| ch.iter().map(|x| (x - m) * (x - m)).collect())
                .collect();
            let v = sq.iter().flatten().sum::<f64>() / n;
            let zv = (v - s.cov[(c, c)]) / mcse_mean(&sq).unwrap();
            for (z, what) in [(zm, "mean"), (zv, "variance")] {
                if z.abs() > worst.0 {
                    worst = (z.abs(), format!("{what} of x_{k}[{c}]: z {z:.2}"));
                }
            }
        }
    }
    (worst.0, worst.1, min_ess)
}

/// The z-score the wrong variant `wrong` would have, at its worst state mean, against
/// `exact` with `ess` effective draws: the control's computed power.
fn control_z(wrong: &[Gaussian<f64, 4>], exact: &[Gaussian<f64, 4>], ess: f64) -> f64 {
    wrong
        .iter()
        .zip(exact)
        .flat_map(|(w, e)| {
            (0..4).map(move |c| (w.mean[c] - e.mean[c]).abs() / (w.cov[(c, c)].sqrt() / ess.sqrt()))
        })
        .fold(0.0, f64::max)
}

const N: usize = 14;

fn blocked_settings(seed: u64) -> RunSettings {
    RunSettings::default()
        .with_iterations(0, 3000)
        .with_seed(seed)
        .with_store(Store::All)
}

/// The single-site chain's autocorrelation time on this model is a few hundred sweeps
/// (tests/oracle.rs): 4 x 40 000 sweeps, every 10th kept.
fn single_settings(seed: u64) -> RunSettings {
    RunSettings::default()
        .with_iterations(2000, 40_000)
        .with_thin(10)
        .with_seed(seed)
        .with_store(Store::All)
}

fn z_crit() -> f64 {
    bonferroni_z(FAMILY_ALPHA, (N + 1) * 4 * 2)
}

#[test]
fn blocked_gibbs_with_drone_fixes_matches_the_fused_rts_smoother() {
    let model = poor_radar(15.0);
    let p = problem(&model, N, 31);
    let exact = fused_rts(&model, &p, 1.0);
    let post = run_blocked(&p, &blocked_settings(1)).unwrap();
    let (z, what, _) = worst_z(&post, &exact);
    assert!(z < z_crit(), "{what} (bound {:.2})", z_crit());
}

#[test]
fn blocked_gibbs_rejects_a_dropped_drone_fix() {
    let model = poor_radar(15.0);
    let p = problem(&model, N, 31);
    let exact = fused_rts(&model, &p, 1.0);
    let wrong = without_dropped(&p, &model);
    let post = run_blocked(&wrong, &blocked_settings(1)).unwrap();
    let (z, what, ess) = worst_z(&post, &exact);
    let power = control_z(&fused_rts(&model, &wrong, 1.0), &exact, ess);
    assert!(
        power > 2.0 * z_crit(),
        "control's expected z only {power:.1}"
    );
    assert!(z > z_crit(), "dropped fix not detected: {what}");
}

#[test]
fn single_site_gibbs_with_drone_fixes_matches_the_fused_rts_smoother() {
    let model = poor_radar(15.0);
    let p = problem(&model, N, 32);
    let exact = fused_rts(&model, &p, 1.0);
    let post = run_single_site(&p, &single_settings(2)).unwrap();
    let (z, what, _) = worst_z(&post, &exact);
    assert!(z < z_crit(), "{what} (bound {:.2})", z_crit());
}

#[test]
fn single_site_gibbs_rejects_a_dropped_drone_fix() {
    let model = poor_radar(15.0);
    let p = problem(&model, N, 32);
    let exact = fused_rts(&model, &p, 1.0);
    let wrong = without_dropped(&p, &model);
    let post = run_single_site(&wrong, &single_settings(2)).unwrap();
    let (z, what, ess) = worst_z(&post, &exact);
    let power = control_z(&fused_rts(&model, &wrong, 1.0), &exact, ess);
    assert!(
        power > 2.0 * z_crit(),
        "control's expected z only {power:.1}"
    );
    assert!(z > z_crit(), "dropped fix not detected: {what}");
}

/// The problem's nominal radar is 4 m (`R = 16 I`), the learned radar variance's prior
/// is pinned at `s² = 225` (shape 10^8: posterior sd 10^-4 relative) and `q` is known:
/// the noise sampler's states are the fused posterior with the radar at 15 m and the
/// drone fixes at their own covariances.
fn learned_radar_run() -> (StateSpace<4, 2>, Posterior<4>) {
    let nominal = poor_radar(4.0);
    let p = problem(&poor_radar(15.0), N, 33);
    let p = StateSpace::new(nominal, *p.prior(), p.fixes().to_vec())
        .unwrap()
        .with_sensor_fixes((1..=p.len()).map(|k| p.sensor_fixes(k).to_vec()).collect())
        .unwrap();
    let a = 1e8;
    let noise = NoiseSettings::default()
        .with_process(ProcessNoise::Known)
        .with_measurement(MeasurementNoise::Isotropic {
            prior: Some(InverseGamma::new(a, 225.0 * (a - 1.0)).unwrap()),
        });
    let settings = RunSettings::default()
        .with_iterations(200, 3000)
        .with_seed(5)
        .with_store(Store::All);
    let post = run_noise(&p, &noise, &settings).unwrap();
    (p, post)
}

#[test]
fn learned_radar_noise_applies_to_the_radar_only() {
    let (p, post) = learned_radar_run();
    let exact = fused_rts(&poor_radar(15.0), &p, 1.0);
    let (z, what, _) = worst_z(&post, &exact);
    assert!(z < z_crit(), "{what} (bound {:.2})", z_crit());
}

/// Negative control: the posterior in which the learned level also scales the drone
/// fixes' covariances (by 225 / 16) is rejected.
#[test]
fn learned_radar_noise_rejects_scaling_the_drone_fixes_too() {
    let (p, post) = learned_radar_run();
    let exact = fused_rts(&poor_radar(15.0), &p, 1.0);
    let wrong = fused_rts(&poor_radar(15.0), &p, 225.0 / 16.0);
    let (z, what, ess) = worst_z(&post, &wrong);
    assert!(control_z(&exact, &wrong, ess) > 2.0 * z_crit());
    assert!(z > z_crit(), "scaled drone fixes not rejected: {what}");
}

#[test]
fn sensor_fixes_must_be_one_list_per_step() {
    let model = poor_radar(15.0);
    let p = problem(&model, N, 31);
    let short = StateSpace::new(model, *p.prior(), p.fixes().to_vec())
        .unwrap()
        .with_sensor_fixes(vec![vec![]; N - 1]);
    assert!(short.is_err());
    assert!(p.sensor_fixes(0).is_empty() && p.sensor_fixes(N + 1).is_empty());
}
