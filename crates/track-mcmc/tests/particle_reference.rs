//! Particle Gibbs with ancestor sampling under a range-bearing radar against a long-run
//! reference on a short series: self-normalised importance sampling of the whole path
//! (4e5 paths, `x_0` from a widened EKF smoother marginal and the dynamics after it,
//! written here independently of the sampler: its own `h`, wrapping and Gaussian
//! densities), on a target 20-40 m from the radar where the exact
//! posterior is visibly not Gaussian.
//!
//! Every posterior mean and sd of `x_0 .. x_n` (all four components) is compared with
//! `z = |PG - IS| / sqrt(MCSE_PG² + SE_IS²)` against the Bonferroni bound at
//! `FAMILY_ALPHA` over the 40 comparisons (z = 4.06). Negative control beside it: the
//! same comparison of the sds on the chains' draws spread 1.2 times about their mean (a
//! sampler 20 % too wide) must fail. Power: the sds' relative standard errors are 2-4 %
//! for the sampler (8000 draws, bulk ESS 500-4000 per state) and about 1.5-2 % for the
//! reference (IS ESS 4500), so a 20 % error is 4-8 combined standard errors away per
//! state: power about 0.5 at the worst-mixing state and above 0.99 at most others; the
//! control needs one of 20 (measured: z = 12.9 against the bound 4.21; the sampler's own
//! worst z is 2.31 for the means and 1.14 for the sds).
//!
//! A further check on the same case: the UKF smoother's means differ from the exact
//! posterior by more than the Monte Carlo error somewhere (the linearisation is biased
//! here), which is what the exact sampler is for.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::bonferroni_z;
use common::tolerance::FAMILY_ALPHA;
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Fix, Gaussian, LinearGaussian, Linearisation, NonlinearFilter, RangeBearing,
    simulate_observed, standard_normal,
};
use track_mcmc::{ParticleGibbs, ParticleSettings, RunSettings, Store, run_particle_gibbs};

const N_STEPS: usize = 4;
const RADAR: [f64; 2] = [0.0, 0.0];
const RANGE_STD: f64 = 3.0;
const BEARING_STD: f64 = 0.08;

struct Case {
    dynamics: LinearGaussian<f64, 4, 2>,
    radar: RangeBearing<f64>,
    prior: Gaussian<f64, 4>,
    fixes: Vec<Fix<f64, 2>>,
}

fn case() -> Case {
    let target = ContinuousModel::<f64, 4>::viscous(0.1, 0.5).unwrap();
    let dynamics = LinearGaussian::position_radar(&target, 1.0, 1.0).unwrap();
    let radar = RangeBearing::new(RADAR, RANGE_STD, BEARING_STD).unwrap();
    let prior = Gaussian::new(
        Vector4::new(-30.0, 25.0, 6.0, -3.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 1.0, 1.0)),
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2014);
    let sim = simulate_observed(&&dynamics, &radar, &prior, N_STEPS, &mut rng).unwrap();
    let mut fixes = sim.fixes;
    // A lost range at k = 2.
    fixes[1] = Fix::partial([None, fixes[1].get(1)]);
    Case {
        dynamics,
        radar,
        prior,
        fixes,
    }
}

/// `ln p(y_{1:n} | x_{1:n})`, written from the model: range and bearing from the radar,
/// the bearing residual wrapped into (-π, π], Gaussian noise, observed components only.
fn log_lik(path: &[Vector4<f64>], fixes: &[Fix<f64, 2>]) -> f64 {
    let mut l = 0.0;
    for (k, fix) in fixes.iter().enumerate() {
        let x = path[k + 1];
        let (dx, dy) = (x[0] - RADAR[0], x[1] - RADAR[1]);
        if let Some(r) = fix.get(0) {
            let e = (r - dx.hypot(dy)) / RANGE_STD;
            l -= 0.5 * e * e + RANGE_STD.ln();
        }
        if let Some(b) = fix.get(1) {
            let mut d = b - dy.atan2(dx);
            while d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            }
            while d <= -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            let e = d / BEARING_STD;
            l -= 0.5 * e * e + BEARING_STD.ln();
        }
    }
    l
}

/// Moments by self-normalised importance sampling from the path's prior:
/// `(mean, sd, se_mean, se_sd)` per `(k, component)`, and the IS effective sample size.
#[allow(clippy::type_complexity)]
fn importance_sampling(c: &Case, paths: usize, seed: u64) -> (Vec<[[f64; 4]; 4]>, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // The proposal: x_0 from the EKF smoother's x_0 | y with 3 times its covariance,
    // then the dynamics; the weight p(x_0) / q(x_0) · Π p(y_k | x_k) makes it exact
    // whatever the proposal (it only decides the ESS).
    let f = NonlinearFilter::new(&c.dynamics, &c.radar, Linearisation::Extended).unwrap();
    let s0 = f
        .smooth(&f.filter(&c.prior, &c.fixes).unwrap())
        .unwrap()
        .states[0];
    let q0 = s0.cov * 3.0;
    let l0 = q0.cholesky().unwrap().l();
    let (p0_inv, q0_inv) = (
        c.prior.cov.try_inverse().unwrap(),
        q0.try_inverse().unwrap(),
    );
    let half_ln_ratio = 0.5 * (q0.determinant() / c.prior.cov.determinant()).ln();
    let q = c.dynamics.process_cov().cholesky().unwrap().l();
    let t = *c.dynamics.transition();
    let mut all = Vec::with_capacity(paths);
    let mut logw = Vec::with_capacity(paths);
    let mut path = vec![Vector4::zeros(); N_STEPS + 1];
    for _ in 0..paths {
        let z = standard_normal::<f64, 4, _>(&mut rng);
        path[0] = s0.mean + l0 * z;
        for k in 1..=N_STEPS {
            path[k] = t * path[k - 1] + q * standard_normal::<f64, 4, _>(&mut rng);
        }
        let d0 = path[0] - c.prior.mean;
        let dq = path[0] - s0.mean;
        let log_ratio = half_ln_ratio - 0.5 * (d0.dot(&(p0_inv * d0)) - dq.dot(&(q0_inv * dq)));
        logw.push(log_ratio + log_lik(&path, &c.fixes));
        all.push(path.clone());
    }
    let max = logw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = logw.iter().map(|l| (l - max).exp()).collect();
    let sum: f64 = w.iter().sum();
    let w: Vec<f64> = w.iter().map(|x| x / sum).collect();
    let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
    let mut out = vec![[[0.0; 4]; 4]; N_STEPS + 1];
    for k in 0..=N_STEPS {
        for comp in 0..4 {
            let mean: f64 = w.iter().zip(&all).map(|(w, p)| w * p[k][comp]).sum();
            let var: f64 = w
                .iter()
                .zip(&all)
                .map(|(w, p)| w * (p[k][comp] - mean).powi(2))
                .sum();
            // Delta-method standard errors of self-normalised estimates.
            let se_mean = w
                .iter()
                .zip(&all)
                .map(|(w, p)| (w * (p[k][comp] - mean)).powi(2))
                .sum::<f64>()
                .sqrt();
            let se_var = w
                .iter()
                .zip(&all)
                .map(|(w, p)| (w * ((p[k][comp] - mean).powi(2) - var)).powi(2))
                .sum::<f64>()
                .sqrt();
            let sd = var.sqrt();
            out[k][comp] = [mean, sd, se_mean, se_var / (2.0 * sd)];
        }
    }
    (out, ess)
}

struct PgMoments {
    /// `(mean, sd, mcse_mean, mcse_sd, ess_bulk)` per (k, component), draws as they are.
    exact: Vec<[[f64; 5]; 4]>,
    /// The same with the draws spread 1.2x about their mean.
    wide: Vec<[[f64; 5]; 4]>,
}

fn particle_gibbs(c: &Case) -> PgMoments {
    let pg = ParticleGibbs::new(
        c.dynamics.clone(),
        c.radar,
        c.prior,
        c.fixes.clone(),
        ParticleSettings {
            particles: 32,
            ..ParticleSettings::default()
        },
    )
    .unwrap();
    let settings = RunSettings::default()
        .with_chains(4)
        .with_iterations(200, 2000)
        .with_seed(1994)
        .with_store(Store::states::<4>(0..=N_STEPS));
    let post = run_particle_gibbs(&pg, &settings).unwrap();
    let mut exact = vec![[[0.0; 5]; 4]; N_STEPS + 1];
    let mut wide = exact.clone();
    for k in 0..=N_STEPS {
        for comp in 0..4 {
            let trace = post.trace(k, comp).unwrap();
            let d = trace.diagnostics().unwrap();
            assert!(d.rhat < 1.05, "x_{k}[{comp}]: R-hat {}", d.rhat);
            exact[k][comp] = [d.mean, d.sd, d.mcse_mean, d.mcse_sd, d.ess_bulk];
            let spread: Vec<Vec<f64>> = trace
                .chains
                .iter()
                .map(|ch| ch.iter().map(|x| d.mean + 1.2 * (x - d.mean)).collect())
                .collect();
            let dw = track_mcmc::Diagnostics::of(&spread).unwrap();
            wide[k][comp] = [dw.mean, dw.sd, dw.mcse_mean, dw.mcse_sd, dw.ess_bulk];
        }
    }
    PgMoments { exact, wide }
}

/// The largest z of the means and of the sds.
fn worst_z(pg: &[[[f64; 5]; 4]], is: &[[[f64; 4]; 4]]) -> (f64, f64) {
    let (mut zm, mut zs) = (0.0f64, 0.0f64);
    for k in 0..=N_STEPS {
        for comp in 0..4 {
            let [m, s, mm, ms, _] = pg[k][comp];
            let [mi, si, smi, ssi] = is[k][comp];
            zm = zm.max((m - mi).abs() / (mm * mm + smi * smi).sqrt());
            zs = zs.max((s - si).abs() / (ms * ms + ssi * ssi).sqrt());
        }
    }
    (zm, zs)
}

#[test]
fn particle_gibbs_moments_match_importance_sampling() {
    let c = case();
    let pg = particle_gibbs(&c);
    let (is, ess) = importance_sampling(&c, 400_000, 7);
    println!("IS ESS {ess:.0}");
    assert!(ess > 3000.0, "the reference is too noisy (ESS {ess})");
    for k in 0..=N_STEPS {
        println!(
            "x_{k}: PG mean {:?} sd {:?} ess {:?}; IS mean {:?} sd {:?}",
            pg.exact[k].map(|v| (v[0] * 100.0).round() / 100.0),
            pg.exact[k].map(|v| (v[1] * 1000.0).round() / 1000.0),
            pg.exact[k].map(|v| v[4].round()),
            is[k].map(|v| (v[0] * 100.0).round() / 100.0),
            is[k].map(|v| (v[1] * 1000.0).round() / 1000.0),
        );
    }
    let bound = bonferroni_z(FAMILY_ALPHA, 2 * 4 * (N_STEPS + 1));
    let (zm, zs) = worst_z(&pg.exact, &is);
    println!("worst z: means {zm:.2}, sds {zs:.2} (bound {bound:.2})");
    assert!(zm <= bound && zs <= bound, "means z {zm}, sds z {zs}");
}

#[test]
fn particle_gibbs_moments_match_importance_sampling_rejects_sd_twenty_percent_wide() {
    let c = case();
    let (is, _) = importance_sampling(&c, 400_000, 7);
    let pg = particle_gibbs(&c);
    let bound = bonferroni_z(FAMILY_ALPHA, 2 * 4 * (N_STEPS + 1));
    let (_, zs) = worst_z(&pg.wide, &is);
    println!("1.2x wide: worst sd z {zs:.2} (bound {bound:.2})");
    assert!(zs > bound, "a sampler 20 % too wide passed (z {zs})");
}

/// The linearised smoothers are not the exact posterior here: some UKF/EKF smoothed mean
/// is more than the bound away from the IS reference, in IS standard errors (measured:
/// EKF 82, UKF 105).
#[test]
fn linearised_smoothers_are_biased_on_the_close_pass() {
    let c = case();
    let (is, _) = importance_sampling(&c, 400_000, 7);
    let bound = bonferroni_z(FAMILY_ALPHA, 2 * 4 * (N_STEPS + 1));
    for lin in [Linearisation::Extended, Linearisation::default()] {
        let f = NonlinearFilter::new(&c.dynamics, &c.radar, lin).unwrap();
        let s = f.smooth(&f.filter(&c.prior, &c.fixes).unwrap()).unwrap();
        let mut worst = 0.0f64;
        for k in 0..=N_STEPS {
            for comp in 0..4 {
                let [mi, _, smi, _] = is[k][comp];
                worst = worst.max((s.states[k].mean[comp] - mi).abs() / smi);
            }
        }
        println!("{lin:?}: worst mean z {worst:.1}");
        assert!(
            worst > bound,
            "{lin:?} matched the exact posterior (z {worst})"
        );
    }
}
