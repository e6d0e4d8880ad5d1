//! Particle Gibbs (PGAS and its joint path move) on a timestamped log: one dynamics
//! model per interval ([`ParticleGibbs::with_step_models`]).
//!
//! - On a linear (Cartesian) radar the exact posterior is Gaussian: its marginals are the
//!   RTS smoother's over the same per-step models, its present `x_n | y_{1:n}` the Kalman
//!   filter's last belief (an independent recursion). Every mean and sd of `x_0 .. x_n` is
//!   compared with `z = |PG - exact| / MCSE_PG` against the Bonferroni bound at
//!   `FAMILY_ALPHA`. Negative control beside it: the same sampler given the nominal
//!   interval for every step (the log read as regular) is caught against the exact
//!   irregular posterior.
//! - Under a range-bearing radar, against self-normalised importance sampling of the
//!   whole path written here independently: its own closed-form uniform-motion `T_k` and
//!   `Q_k` per interval (not the library's Van Loan), its own `h`, wrapping and
//!   densities. Control: the regular-interval sampler is caught.
//! - With all step models equal, the per-step sampler is the one-model sampler, draw
//!   for draw (the paper's case unchanged); the learned `q`'s conditional with per-step
//!   `Q_k = q Q1_k` is the closed form (control: one `Q1` for every step differs).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::bonferroni_z;
use common::tolerance::FAMILY_ALPHA;
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Fix, Gaussian, IrregularModel, LinearGaussian, RangeBearing, filter_steps,
    smooth_steps, standard_normal,
};
use track_mcmc::{
    NoiseSettings, ParticleGibbs, ParticleSettings, RunSettings, Sampler, Store, run_particle_gibbs,
};

/// Fix times (seconds; the prior at t = 0): intervals 0.5, 2.5, 0.3, 1.7, 0.4, 3.0, so a
/// regular reading (nominal 1 s) is wrong by a factor 0.3 to 3 on every step.
const TIMES: [f64; 6] = [0.5, 3.0, 3.3, 5.0, 5.4, 8.4];
const NOMINAL_DT: f64 = 1.0;
const Q: f64 = 0.5;

fn c_matrix() -> Matrix2x4<f64> {
    Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(-30.0, 25.0, 4.0, -2.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 1.0, 1.0)),
    )
    .unwrap()
}

/// The irregular model of a uniform-motion target (q = 0.5 m²/s³) seen by a Cartesian
/// radar of 3 m noise per axis.
fn irregular() -> IrregularModel<f64, 4, 2> {
    let target = ContinuousModel::<f64, 4>::uniform_motion(Q).unwrap();
    IrregularModel::new(target, NOMINAL_DT, c_matrix(), Matrix2::identity() * 9.0).unwrap()
}

struct Linear {
    steps: Vec<LinearGaussian<f64, 4, 2>>,
    nominal: LinearGaussian<f64, 4, 2>,
    fixes: Vec<Fix<f64, 2>>,
}

/// A simulated log at `TIMES` with the second fix's p2 lost and the last fix lost (the
/// present is predicted over the last, 3 s interval).
fn linear_case() -> Linear {
    let model = irregular();
    let steps = model.models_for_times(0.0, &TIMES).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let sim = track_core::simulate(&steps.as_slice(), &prior(), TIMES.len(), &mut rng).unwrap();
    let mut fixes = sim.fixes;
    fixes[1] = Fix::partial([fixes[1].get(0), None]);
    let last = fixes.len() - 1;
    fixes[last] = Fix::missing();
    Linear {
        steps,
        nominal: model.nominal().clone(),
        fixes,
    }
}

/// `(mean, sd, mcse_mean, mcse_sd)` of every `(k, component)` of a particle Gibbs run.
fn moments<O>(pg: &ParticleGibbs<O, 4, 2, 2>, n: usize, seed: u64) -> Vec<[[f64; 4]; 4]>
where
    O: track_core::Observation<f64, 4, 2> + Clone + Send + Sync,
{
    let settings = RunSettings::default()
        .with_chains(4)
        .with_iterations(200, 1500)
        .with_seed(seed)
        .with_store(Store::states::<4>(0..=n));
    let post = run_particle_gibbs(pg, &settings).unwrap();
    let mut out = vec![[[0.0; 4]; 4]; n + 1];
    for k in 0..=n {
        for comp in 0..4 {
            let d = post.trace(k, comp).unwrap().diagnostics().unwrap();
            assert!(d.rhat < 1.05, "x_{k}[{comp}]: R-hat {}", d.rhat);
            out[k][comp] = [d.mean, d.sd, d.mcse_mean, d.mcse_sd];
        }
    }
    out
}

fn settings() -> ParticleSettings {
    ParticleSettings {
        particles: 32,
        ..ParticleSettings::default()
    }
}

/// The worst z of the means and of the sds against reference `(mean, sd, se_mean, se_sd)`.
fn worst_z(pg: &[[[f64; 4]; 4]], reference: &[[[f64; 4]; 4]]) -> (f64, f64) {
    let (mut zm, mut zs) = (0.0f64, 0.0f64);
    for (p, r) in pg.iter().zip(reference) {
        for comp in 0..4 {
            let [m, s, mm, ms] = p[comp];
            let [mr, sr, smr, ssr] = r[comp];
            zm = zm.max((m - mr).abs() / (mm * mm + smr * smr).sqrt());
            zs = zs.max((s - sr).abs() / (ms * ms + ssr * ssr).sqrt());
        }
    }
    (zm, zs)
}

/// The exact marginals of the linear case: the RTS smoother over the per-step models
/// (`k = 0` the smoothed prior), no Monte Carlo error; and the Kalman filter's present.
fn exact_linear(c: &Linear) -> (Vec<[[f64; 4]; 4]>, Gaussian<f64, 4>) {
    let mut out = track_core::FilterOutput::with_capacity(c.fixes.len());
    filter_steps(
        &c.steps.as_slice(),
        track_core::CovarianceUpdate::default(),
        &prior(),
        &c.fixes,
        &mut out,
    )
    .unwrap();
    let present = *out.filtered.last().unwrap();
    let mut s = track_core::Smoothed::with_capacity(c.fixes.len());
    smooth_steps(&c.steps.as_slice(), &out, &mut s).unwrap();
    let rows = s
        .states
        .iter()
        .map(|g| std::array::from_fn(|i| [g.mean[i], g.cov[(i, i)].sqrt(), 0.0, 0.0]))
        .collect();
    (rows, present)
}

/// The power of the check: with 6000 draws at bulk ESS of several hundred or more per
/// state, the MCSE of a mean is below 5 % of its sd and of an sd about 3-5 %, so the
/// regular reading (means off by metres on the 3 s step, sds off by tens of percent) is
/// many MCSE away; the exact sampler's worst z at this seed is printed.
#[test]
fn pgas_on_irregular_intervals_matches_the_exact_gaussian_posterior() {
    let c = linear_case();
    let n = c.fixes.len();
    let (exact, present) = exact_linear(&c);
    // The smoother's last state is the filter's present (two recursions agree).
    for i in 0..4 {
        assert!((exact[n][i][0] - present.mean[i]).abs() < 1e-9);
    }
    let pg = ParticleGibbs::with_step_models(
        c.steps.clone(),
        c.nominal.clone(),
        c.nominal.clone(),
        prior(),
        c.fixes.clone(),
        settings(),
    )
    .unwrap();
    assert!(pg.has_step_models());
    let m = moments(&pg, n, 2014);
    let bound = bonferroni_z(FAMILY_ALPHA, 2 * 4 * (n + 1));
    for k in [0, n] {
        println!(
            "x_{k}: PG mean {:?} sd {:?}; exact mean {:?} sd {:?}",
            m[k].map(|v| (v[0] * 100.0).round() / 100.0),
            m[k].map(|v| (v[1] * 1000.0).round() / 1000.0),
            exact[k].map(|v| (v[0] * 100.0).round() / 100.0),
            exact[k].map(|v| (v[1] * 1000.0).round() / 1000.0),
        );
    }
    let (zm, zs) = worst_z(&m, &exact);
    println!("worst z: means {zm:.2}, sds {zs:.2} (bound {bound:.2})");
    assert!(zm <= bound && zs <= bound, "means z {zm}, sds z {zs}");
}

#[test]
fn pgas_on_irregular_intervals_matches_the_exact_gaussian_posterior_rejects_regular_reading() {
    let c = linear_case();
    let n = c.fixes.len();
    let (exact, _) = exact_linear(&c);
    let regular = ParticleGibbs::new(
        c.nominal.clone(),
        c.nominal.clone(),
        prior(),
        c.fixes.clone(),
        settings(),
    )
    .unwrap();
    let m = moments(&regular, n, 2014);
    let bound = bonferroni_z(FAMILY_ALPHA, 2 * 4 * (n + 1));
    let (zm, zs) = worst_z(&m, &exact);
    println!("regular reading: worst z means {zm:.1}, sds {zs:.1} (bound {bound:.2})");
    assert!(
        zm > bound || zs > bound,
        "the log read as regular passed (means z {zm}, sds z {zs})"
    );
}

/// With every step model the nominal one, the per-step sampler makes the same draws as
/// the one-model sampler, bit for bit (with the path move and learned noise levels and
/// Student-t weights): the regular case's numbers are unchanged. Control: one step's
/// interval moved by 1 % changes the draws.
#[test]
fn equal_step_models_give_the_one_model_samplers_draws_bit_for_bit() {
    let c = linear_case();
    let n = c.fixes.len();
    let radar = RangeBearing::new([0.0, 0.0], 3.0, 0.05).unwrap();
    let mut fixes: Vec<Fix<f64, 2>> = (0..n)
        .map(|k| Fix::full(Vector2::new(35.0 + k as f64, 0.7 + 0.01 * k as f64)))
        .collect();
    fixes[2] = Fix::partial([None, Some(0.72)]);
    let noise = NoiseSettings::<2>::known()
        .with_learned_process(Q, None)
        .with_measurement(track_mcmc::MeasurementNoise::PerComponent {
            priors: [None, None],
        })
        .with_student_t(5.0);
    let run = |steps: Option<Vec<LinearGaussian<f64, 4, 2>>>| -> Vec<f64> {
        let pg = match steps {
            None => {
                ParticleGibbs::new(c.nominal.clone(), radar, prior(), fixes.clone(), settings())
            }
            Some(s) => ParticleGibbs::with_step_models(
                s,
                c.nominal.clone(),
                radar,
                prior(),
                fixes.clone(),
                settings(),
            ),
        }
        .unwrap()
        .with_noise(&noise)
        .unwrap();
        let mut pg = pg;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut out = Vec::new();
        for _ in 0..30 {
            pg.step(&mut rng).unwrap();
            out.extend(pg.path().iter().flat_map(|x| x.iter().copied()));
            out.extend(pg.parameter_values().iter().copied());
        }
        out
    };
    let one = run(None);
    let equal = run(Some(vec![c.nominal.clone(); n]));
    assert_eq!(one, equal);
    let mut moved = vec![c.nominal.clone(); n];
    moved[3] = irregular().model_for(1.01).unwrap().into_owned();
    assert_ne!(one, run(Some(moved)));
}

/// Closed-form uniform motion over `dt`: `T = [[I, dt I], [0, I]]`,
/// `Q = q [[dt³/3 I, dt²/2 I], [dt²/2 I, dt I]]` (Bar-Shalom et al. 2001, 6.2.2).
fn uniform(dt: f64, q: f64) -> (Matrix4<f64>, Matrix4<f64>) {
    let mut t = Matrix4::identity();
    t[(0, 2)] = dt;
    t[(1, 3)] = dt;
    let (a, b, c) = (dt.powi(3) / 3.0, dt * dt / 2.0, dt);
    let qm = Matrix4::new(
        a, 0.0, b, 0.0, //
        0.0, a, 0.0, b, //
        b, 0.0, c, 0.0, //
        0.0, b, 0.0, c,
    ) * q;
    (t, qm)
}

/// The conditional `q | x` of a path over per-step models is
/// `IG(a + n S / 2, b + ½ Σ_k d_kᵀ Q1_k⁻¹ d_k)` with `Q1_k` the unit-intensity closed form
/// over interval `k`; control: the nominal `Q1` on every step gives another scale.
#[test]
fn learned_q_conditional_over_intervals_is_the_closed_form() {
    let c = linear_case();
    let n = c.fixes.len();
    let radar = RangeBearing::new([0.0, 0.0], 3.0, 0.05).unwrap();
    let fixes: Vec<Fix<f64, 2>> = (0..n)
        .map(|k| Fix::full(Vector2::new(35.0 + k as f64, 0.7)))
        .collect();
    let pg = ParticleGibbs::with_step_models(
        c.steps.clone(),
        c.nominal.clone(),
        radar,
        prior(),
        fixes,
        settings(),
    )
    .unwrap()
    .with_noise(&NoiseSettings::<2>::known().with_learned_process(Q, None))
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let path: Vec<Vector4<f64>> = (0..=n)
        .map(|k| Vector4::new(-30.0 + 4.0 * k as f64, 25.0, 4.0, -2.0) + standard_normal(&mut rng))
        .collect();
    let got = pg.process_conditional(&path).unwrap();
    let mut prev_t = 0.0;
    let (mut sum, mut sum_nominal) = (0.0, 0.0);
    let (t_nom, q1_nom) = uniform(NOMINAL_DT, 1.0);
    for k in 1..=n {
        let (t, q1) = uniform(TIMES[k - 1] - prev_t, 1.0);
        prev_t = TIMES[k - 1];
        let d = path[k] - t * path[k - 1];
        sum += d.dot(&(q1.try_inverse().unwrap() * d));
        let dn = path[k] - t_nom * path[k - 1];
        sum_nominal += dn.dot(&(q1_nom.try_inverse().unwrap() * dn));
    }
    // The default prior IG(2, reference).
    let (shape, scale) = (2.0 + (n * 4) as f64 / 2.0, Q + 0.5 * sum);
    println!(
        "scale {} vs {scale} (nominal {})",
        got.scale,
        Q + 0.5 * sum_nominal
    );
    assert!((got.shape - shape).abs() < 1e-12);
    assert!((got.scale - scale).abs() < 1e-8 * scale);
    assert!((got.scale - (Q + 0.5 * sum_nominal)).abs() > 0.01 * scale);
}

// ---------------------------------------------------------------------------------------
// Range-bearing radar on the same intervals, against importance sampling.

const RADAR: [f64; 2] = [0.0, 0.0];
const RANGE_STD: f64 = 3.0;
const BEARING_STD: f64 = 0.08;
/// Four fixes: intervals 0.5, 2.5, 0.3, 1.7 s.
const RB_STEPS: usize = 4;

struct RbCase {
    steps: Vec<LinearGaussian<f64, 4, 2>>,
    nominal: LinearGaussian<f64, 4, 2>,
    radar: RangeBearing<f64>,
    fixes: Vec<Fix<f64, 2>>,
}

fn rb_case() -> RbCase {
    let model = irregular();
    let steps = model.models_for_times(0.0, &TIMES[..RB_STEPS]).unwrap();
    let radar = RangeBearing::new(RADAR, RANGE_STD, BEARING_STD).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let sim =
        track_core::simulate_observed(&steps.as_slice(), &radar, &prior(), RB_STEPS, &mut rng)
            .unwrap();
    let mut fixes = sim.fixes;
    fixes[1] = Fix::partial([None, fixes[1].get(1)]);
    RbCase {
        steps,
        nominal: model.nominal().clone(),
        radar,
        fixes,
    }
}

/// `ln p(y_{1:n} | x_{1:n})` written from the model: range and bearing, the bearing
/// residual wrapped into (-π, π], observed components only.
fn rb_log_lik(path: &[Vector4<f64>], fixes: &[Fix<f64, 2>]) -> f64 {
    let mut l = 0.0;
    for (k, fix) in fixes.iter().enumerate() {
        let x = path[k + 1];
        let (dx, dy) = (x[0] - RADAR[0], x[1] - RADAR[1]);
        if let Some(r) = fix.get(0) {
            let e = (r - dx.hypot(dy)) / RANGE_STD;
            l -= 0.5 * e * e;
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
            l -= 0.5 * e * e;
        }
    }
    l
}

/// Self-normalised importance sampling of the path: `x_0` from the EKF smoother's
/// `x_0 | y` with 3 times its covariance (only the proposal: the weight
/// `N(x_0; m0, P0) / q(x_0) · p(y_{1:n} | x_{1:n})` makes it exact, the proposal only
/// decides the ESS, which is asserted), `x_k` from the closed-form dynamics of each
/// interval. Returns `(mean, sd, se_mean, se_sd)` per `(k, component)` and the IS ESS.
fn rb_importance_sampling(c: &RbCase, paths: usize, seed: u64) -> (Vec<[[f64; 4]; 4]>, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let p0 = prior();
    let mut out = track_core::FilterOutput::with_capacity(RB_STEPS);
    let models = c.steps.as_slice();
    track_core::filter_nonlinear_steps(
        &models,
        &c.radar,
        track_core::Linearisation::Extended,
        &p0,
        &c.fixes,
        &mut out,
    )
    .unwrap();
    let mut sm = track_core::Smoothed::with_capacity(RB_STEPS);
    track_core::smooth_nonlinear_steps(&models, track_core::Linearisation::Extended, &out, &mut sm)
        .unwrap();
    let s0 = sm.states[0];
    let q0 = s0.cov * 3.0;
    let l0 = q0.cholesky().unwrap().l();
    let (p0_inv, q0_inv) = (p0.cov.try_inverse().unwrap(), q0.try_inverse().unwrap());
    let half_ln_ratio = 0.5 * (q0.determinant() / p0.cov.determinant()).ln();
    let mut dyns = Vec::new();
    let mut prev = 0.0;
    for &t in &TIMES[..RB_STEPS] {
        let (tm, qm) = uniform(t - prev, Q);
        dyns.push((tm, qm.cholesky().unwrap().l()));
        prev = t;
    }
    let mut all = Vec::with_capacity(paths);
    let mut logw = Vec::with_capacity(paths);
    let mut path = vec![Vector4::zeros(); RB_STEPS + 1];
    for _ in 0..paths {
        path[0] = s0.mean + l0 * standard_normal::<f64, 4, _>(&mut rng);
        for k in 1..=RB_STEPS {
            let (t, lq) = &dyns[k - 1];
            path[k] = t * path[k - 1] + lq * standard_normal::<f64, 4, _>(&mut rng);
        }
        let (d0, dq) = (path[0] - p0.mean, path[0] - s0.mean);
        let log_ratio = half_ln_ratio - 0.5 * (d0.dot(&(p0_inv * d0)) - dq.dot(&(q0_inv * dq)));
        logw.push(log_ratio + rb_log_lik(&path, &c.fixes));
        all.push(path.clone());
    }
    let max = logw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = logw.iter().map(|l| (l - max).exp()).collect();
    let sum: f64 = w.iter().sum();
    let w: Vec<f64> = w.iter().map(|x| x / sum).collect();
    let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
    let mut out = vec![[[0.0; 4]; 4]; RB_STEPS + 1];
    for k in 0..=RB_STEPS {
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

/// Power: as the linear case's; the IS reference's ESS is asserted above 3000 so its own
/// standard errors stay of the sampler's order.
#[test]
fn pgas_on_irregular_intervals_under_range_bearing_matches_importance_sampling() {
    let c = rb_case();
    let (is, ess) = rb_importance_sampling(&c, 1_000_000, 7);
    println!("IS ESS {ess:.0}");
    assert!(ess > 3000.0, "the reference is too noisy (ESS {ess})");
    let pg = ParticleGibbs::with_step_models(
        c.steps.clone(),
        c.nominal.clone(),
        c.radar,
        prior(),
        c.fixes.clone(),
        settings(),
    )
    .unwrap();
    let m = moments(&pg, RB_STEPS, 1994);
    let bound = bonferroni_z(FAMILY_ALPHA, 2 * 4 * (RB_STEPS + 1));
    let (zm, zs) = worst_z(&m, &is);
    println!("worst z: means {zm:.2}, sds {zs:.2} (bound {bound:.2})");
    assert!(zm <= bound && zs <= bound, "means z {zm}, sds z {zs}");
    // Control: the same fixes read as regular intervals.
    let regular = ParticleGibbs::new(
        c.nominal.clone(),
        c.radar,
        prior(),
        c.fixes.clone(),
        settings(),
    )
    .unwrap();
    let mr = moments(&regular, RB_STEPS, 1994);
    let (zm, zs) = worst_z(&mr, &is);
    println!("regular reading: worst z means {zm:.1}, sds {zs:.1}");
    assert!(zm > bound || zs > bound, "the regular reading passed");
}
