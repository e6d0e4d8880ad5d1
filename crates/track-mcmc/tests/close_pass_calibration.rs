//! Why particle Gibbs was miscalibrated at the first steps of a close pass, and the fix
//! (issue 17): on a 10-step series of the close-pass study's setting
//! (`tests/close_pass_nees.rs`: radar at the origin, range sd 20 m, bearing sd 0.1 rad,
//! process noise `viscous(0.05, 1)`: a position sd of about 0.6 m and a velocity sd of
//! 1 m/s over one interval, against a posterior sd of several metres), the samplers'
//! posterior means and sds of every state are compared with a long-run reference:
//! self-normalised importance sampling of the whole path (`x_0` from the EKF smoother's
//! marginal with 4 times its covariance, then the dynamics), written here independently of
//! the sampler (its own `h`, wrapping and Gaussian densities).
//!
//! `z = |MCMC - IS| / sqrt(MCSE² + SE_IS²)` against the Bonferroni bound at
//! `FAMILY_ALPHA` over the 88 comparisons (z = 4.39).
//!
//! The diagnosis (`#[ignore]` test `diagnosis_pgas_alone_is_slow_mixing_not_a_defect`,
//! its printed figures in `docs/model/track-mcmc.md`): PGAS alone, run long enough (8
//! chains), agrees with the reference within its Monte Carlo error, so the kernel is
//! exact; but its ESS per sweep of `x_0` is about 0.01. With a small process noise, the
//! ancestor-sampling weights `w_{k-1}^j N(x'_k; T x_{k-1}^j, Q)` vanish for every
//! particle but the reference's own ancestor, so the path's "rigid" component (the
//! track as a whole, fixed by `x_0`) moves only by a step of size `Q` per sweep. One
//! chain of 400 sweeps then has a handful of effective draws of `x_0`, and a sample
//! covariance from a handful of draws is far too small: the NEES of 21.7 at k = 1.
//!
//! The fix: the joint path move (an independence Metropolis-Hastings step of the whole
//! path, proposed from the UKF's backward kernels, their covariances times
//! `DEFAULT_PATH_MOVE_INFLATION` = 1, and corrected by the exact nonlinear posterior),
//! interleaved with every PGAS sweep.
//!
//! Default-suite tests: the default sampler (PGAS + path move) matches the reference, and
//! its negative control, the same proposal with the Metropolis-Hastings correction
//! skipped (every proposal accepted: the chain's draws are then the proposal's, whose
//! marginals are exactly the UKF smoother's, covariances times the inflation), must not.
//! Power: with 4 x 1500 draws of ESS >= 1000 per state, the sampler's sds have relative
//! standard errors of about 2-3 %, the reference's (IS ESS > 5000) about 1-2 %; the
//! control differs from the exact posterior by its bias (the UKF's, several IS standard
//! errors on this case, `tests/particle_reference.rs` measures 105 on a closer pass):
//! measured z 8.8 for the means, 6.3 for the sds against the bound 4.39 (with 1.2 times
//! the covariance: 8.2 and 14.8).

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
use track_mcmc::{
    DEFAULT_PATH_MOVE_INFLATION, ParticleGibbs, ParticleSettings, RunSettings, Store,
    run_particle_gibbs,
};

const N_STEPS: usize = 10;
/// The close-pass study's own length (`tests/close_pass_nees.rs`).
const N_LONG: usize = 30;
const RANGE_STD: f64 = 20.0;
const BEARING_STD: f64 = 0.1;

struct Case {
    dynamics: LinearGaussian<f64, 4, 2>,
    radar: RangeBearing<f64>,
    prior: Gaussian<f64, 4>,
    fixes: Vec<Fix<f64, 2>>,
    n: usize,
}

/// The close-pass study's setting, started 7 steps before the closest approach (about
/// 150 m north of the radar at k ≈ 7), 10 fixes.
fn case() -> Case {
    case_of(N_STEPS, -140.0)
}

/// The close-pass study's setting with `n` fixes from `x_0 ≈ (x, 150)`.
fn case_of(n: usize, x: f64) -> Case {
    let c = ContinuousModel::<f64, 4>::viscous(0.05, 1.0).unwrap();
    let dynamics = LinearGaussian::position_radar(&c, 1.0, 1.0).unwrap();
    let radar = RangeBearing::new([0.0, 0.0], RANGE_STD, BEARING_STD).unwrap();
    let prior = Gaussian::new(
        Vector4::new(x, 150.0, 20.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(900.0, 900.0, 4.0, 4.0)),
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1017);
    let sim = simulate_observed(&&dynamics, &radar, &prior, n, &mut rng).unwrap();
    Case {
        dynamics,
        radar,
        prior,
        fixes: sim.fixes,
        n,
    }
}

/// `ln p(y_{1:n} | x_{1:n})` written from the model: range and bearing from the origin,
/// the bearing residual wrapped into (-π, π], Gaussian noise.
fn log_lik(path: &[Vector4<f64>], fixes: &[Fix<f64, 2>]) -> f64 {
    let mut l = 0.0;
    for (k, fix) in fixes.iter().enumerate() {
        let x = path[k + 1];
        if let Some(r) = fix.get(0) {
            let e = (r - x[0].hypot(x[1])) / RANGE_STD;
            l -= 0.5 * e * e;
        }
        if let Some(b) = fix.get(1) {
            let mut d = b - x[1].atan2(x[0]);
            while d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            }
            while d <= -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            let e = d / BEARING_STD;
            l -= 0.5 * e * e;
        }
    }
    l
}

/// `[mean, sd, se_mean, se_sd]` per `(k, component)`.
type Moments = Vec<[[f64; 4]; 4]>;

/// Self-normalised importance sampling of the path; returns the moments and the IS ESS.
fn importance_sampling(c: &Case, paths: usize, seed: u64) -> (Moments, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let f = NonlinearFilter::new(&c.dynamics, &c.radar, Linearisation::Extended).unwrap();
    let s0 = f
        .smooth(&f.filter(&c.prior, &c.fixes).unwrap())
        .unwrap()
        .states[0];
    let q0 = s0.cov * 4.0;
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
    let mut path = vec![Vector4::zeros(); c.n + 1];
    for _ in 0..paths {
        path[0] = s0.mean + l0 * standard_normal::<f64, 4, _>(&mut rng);
        for k in 1..=c.n {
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
    let mut out = vec![[[0.0; 4]; 4]; c.n + 1];
    for k in 0..=c.n {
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

/// A sampler's moments with Monte Carlo standard errors, and the smallest bulk ESS per
/// sweep over the components of `x_0` and of `x_n`; also the path moves' acceptance rate.
struct Run {
    moments: Moments,
    ess_per_sweep: (f64, f64),
    acceptance: f64,
}

fn run(c: &Case, settings: ParticleSettings, chains: usize, warmup: usize, kept: usize) -> Run {
    let pg = ParticleGibbs::new(
        c.dynamics.clone(),
        c.radar,
        c.prior,
        c.fixes.clone(),
        settings,
    )
    .unwrap();
    let rs = RunSettings::default()
        .with_chains(chains)
        .with_iterations(warmup, kept)
        .with_seed(4417)
        .with_store(Store::states::<4>(0..=c.n));
    let post = run_particle_gibbs(&pg, &rs).unwrap();
    let mut moments = vec![[[0.0; 4]; 4]; c.n + 1];
    let mut min_ess = [f64::INFINITY; 2];
    for k in 0..=c.n {
        for comp in 0..4 {
            let d = post.diagnostics(k, comp).unwrap().unwrap();
            moments[k][comp] = [d.mean, d.sd, d.mcse_mean, d.mcse_sd];
            let per = d.ess_bulk / (chains * kept) as f64;
            if k == 0 {
                min_ess[0] = min_ess[0].min(per);
            }
            if k == c.n {
                min_ess[1] = min_ess[1].min(per);
            }
        }
    }
    // One more chain by hand for the acceptance rate.
    let mut one = pg.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..200 {
        use track_mcmc::Sampler;
        one.step(&mut rng).unwrap();
    }
    let (proposed, accepted) = one.path_moves();
    Run {
        moments,
        ess_per_sweep: (min_ess[0], min_ess[1]),
        acceptance: if proposed == 0 {
            0.0
        } else {
            accepted as f64 / proposed as f64
        },
    }
}

/// The largest z of the means and of the sds against the reference.
fn worst_z(m: &Moments, is: &Moments) -> (f64, f64) {
    let (mut zm, mut zs) = (0.0f64, 0.0f64);
    for k in 0..m.len() {
        for comp in 0..4 {
            let [a, s, sa, ss] = m[k][comp];
            let [ai, si, sai, ssi] = is[k][comp];
            zm = zm.max((a - ai).abs() / (sa * sa + sai * sai).sqrt());
            zs = zs.max((s - si).abs() / (ss * ss + ssi * ssi).sqrt());
        }
    }
    (zm, zs)
}

fn bound_of(n: usize) -> f64 {
    bonferroni_z(FAMILY_ALPHA, 2 * 4 * (n + 1))
}

fn bound() -> f64 {
    bound_of(N_STEPS)
}

fn reference(c: &Case) -> Moments {
    let (is, ess) = importance_sampling(c, 300_000 * c.n / N_STEPS, 77);
    println!("IS ESS {ess:.0}");
    assert!(ess > 3000.0, "the reference is too noisy (ESS {ess})");
    is
}

fn report(label: &str, r: &Run, is: &Moments) -> (f64, f64) {
    let (zm, zs) = worst_z(&r.moments, is);
    let bound = || bound_of(is.len() - 1);
    println!(
        "{label}: ESS/sweep x_0 {:.4}, x_n {:.3}; path-move acceptance {:.3}; worst z means \
         {zm:.2}, sds {zs:.2} (bound {:.2}); x_0 sd {:?} (IS {:?})",
        r.ess_per_sweep.0,
        r.ess_per_sweep.1,
        r.acceptance,
        bound(),
        r.moments[0].map(|v| (v[1] * 100.0).round() / 100.0),
        is[0].map(|v| (v[1] * 100.0).round() / 100.0),
    );
    (zm, zs)
}

fn pgas_alone() -> ParticleSettings {
    ParticleSettings {
        path_move_inflation: None,
        ..ParticleSettings::default()
    }
}

#[test]
fn the_default_sampler_matches_the_reference_at_every_state_of_a_close_pass() {
    let c = case();
    let is = reference(&c);
    let r = run(&c, ParticleSettings::default(), 4, 200, 1500);
    let (zm, zs) = report("PGAS + path move (default)", &r, &is);
    assert!(zm <= bound() && zs <= bound(), "means z {zm}, sds z {zs}");
    // The move is what mixes x_0: well above PGAS alone's 0.01 per sweep.
    assert!(r.ess_per_sweep.0 > 0.1, "{:?}", r.ess_per_sweep);
}

/// The negative control: the path move with its Metropolis-Hastings correction skipped
/// accepts every proposal, so each kept path is a draw of the proposal: the UKF
/// smoother's marginals with `DEFAULT_PATH_MOVE_INFLATION` times their covariance
/// (exactly, for linear dynamics: the backward kernels' joint). The same comparison must
/// reject it.
#[test]
fn the_path_move_without_its_correction_is_rejected_by_the_reference() {
    let c = case();
    let is = reference(&c);
    let f = NonlinearFilter::new(&c.dynamics, &c.radar, Linearisation::default()).unwrap();
    let s = f.smooth(&f.filter(&c.prior, &c.fixes).unwrap()).unwrap();
    // As many draws (6000) as the default's run: the sds' and means' standard errors of
    // independent draws.
    let draws = 6000.0f64;
    let mut m = vec![[[0.0; 4]; 4]; c.n + 1];
    for k in 0..=c.n {
        for comp in 0..4 {
            let sd = (s.states[k].cov[(comp, comp)] * DEFAULT_PATH_MOVE_INFLATION).sqrt();
            m[k][comp] = [
                s.states[k].mean[comp],
                sd,
                sd / draws.sqrt(),
                sd / (2.0 * draws).sqrt(),
            ];
        }
    }
    let (zm, zs) = worst_z(&m, &is);
    println!(
        "uncorrected path move (UKF smoother x {DEFAULT_PATH_MOVE_INFLATION}): worst z means \
         {zm:.2}, sds {zs:.2} (bound {:.2})",
        bound()
    );
    assert!(zm > bound() || zs > bound(), "means z {zm}, sds z {zs}");
}

/// The diagnosis: PGAS alone is exact but mixes `x_0` at about 0.01 ESS per sweep; the
/// study's configuration (one chain of 400 sweeps) is far from the reference in sd, 8
/// long chains agree. `cargo test -p track-mcmc --test close_pass_calibration --
/// --ignored --nocapture` (about a minute).
#[test]
#[ignore = "about a minute: the diagnosis recorded in docs/model/track-mcmc.md"]
fn diagnosis_pgas_alone_is_slow_mixing_not_a_defect() {
    let c = case();
    let is = reference(&c);
    let short = run(&c, pgas_alone(), 1, 100, 400);
    report("PGAS alone, 1 chain x 400", &short, &is);
    let long = run(&c, pgas_alone(), 8, 500, 6000);
    let (zm, zs) = report("PGAS alone, 8 chains x 6000", &long, &is);
    assert!(zm <= bound() && zs <= bound(), "means z {zm}, sds z {zs}");
    for inflation in [1.0, 1.2, 1.5, 2.0] {
        let s = ParticleSettings {
            path_move_inflation: Some(inflation),
            ..ParticleSettings::default()
        };
        let r = run(&c, s, 4, 200, 1500);
        report(&format!("PGAS + path move x {inflation}"), &r, &is);
    }
}

/// The diagnosis on the study's own 30-step pass (from 300 m west), where importance
/// sampling from the dynamics no longer gives a usable reference (ESS 355 from 9e5
/// paths): the ESS per sweep of PGAS alone (one chain of 400 sweeps as in the study, and
/// 8 long chains) and of the path move, and the two independent samplers' agreement
/// (the long PGAS-alone run as the reference, its own MCSEs in the z).
#[test]
#[ignore = "a few minutes: the 30-step diagnosis recorded in docs/model/track-mcmc.md"]
fn diagnosis_on_the_study_length() {
    let c = case_of(N_LONG, -300.0);
    let long = run(&c, pgas_alone(), 8, 500, 6000);
    let reference = long.moments.clone();
    report("n 30: PGAS alone, 8 chains x 6000", &long, &reference);
    let short = run(&c, pgas_alone(), 1, 100, 400);
    report("n 30: PGAS alone, 1 chain x 400", &short, &reference);
    for inflation in [1.0, 1.2] {
        let s = ParticleSettings {
            path_move_inflation: Some(inflation),
            ..ParticleSettings::default()
        };
        let r = run(&c, s, 4, 200, 1500);
        let (zm, zs) = report(
            &format!("n 30: PGAS + path move x {inflation}"),
            &r,
            &reference,
        );
        assert!(
            zm <= bound_of(N_LONG) && zs <= bound_of(N_LONG),
            "{zm} {zs}"
        );
    }
}
