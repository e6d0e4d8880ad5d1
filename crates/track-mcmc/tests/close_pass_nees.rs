//! The paper's point under a range-bearing radar (issue 17): a target passing a few
//! hundred metres from the radar, where the extended and unscented RTS smoothers are
//! overconfident against the exact posterior (particle Gibbs with ancestor sampling).
//!
//! Over `RUNS` independent simulations (truth drawn from the model, seeded), the NEES of
//! the position at the step of closest approach, `(p - m)ᵀ P⁻¹ (p - m)` with `(m, P)`
//! the smoother's marginal or the posterior's sample mean and covariance, is averaged. A
//! calibrated estimator has `E[NEES] = 2` (the posterior's own chi-square with 2 degrees
//! of freedom: the truth is a draw from the exact posterior given the data), and the
//! average of `RUNS` lies in the two-sided 99 % chi-square interval `χ²_{2R}/R`. The
//! exact sampler must lie inside; the EKF smoother (the linearised, wrong variant: the
//! negative control) must lie outside, above it (overconfident).
//!
//! Run: `cargo test -p track-mcmc --test close_pass_nees -- --ignored --nocapture`
//! (about a minute with the test profile's optimisation); the printed table is the one in
//! `docs/model/track-mcmc.md`, "The paper's point under a range-bearing radar".
//!
//! Measured (2026-12-17, the table in the docs): EKF 2.459, IEKF 2.235, UKF 2.240, PGAS
//! 2.329 at the closest approach against the interval [1.655, 2.383]; the EKF is only 3 %
//! above the bound, so this control is weak (on the first 100 runs alone the EKF is
//! inside). Over all steps PGAS averages 3.18, outside the interval and not asserted: it
//! is far off at the first steps (NEES 21.7 at k = 1 over 100 runs), see the docs; open.
//!
//! Power: the PG average's own Monte Carlo error (400 kept sweeps, ESS of the position
//! at the closest approach around 100-300 per run) inflates its NEES by about
//! `1 + 2/ESS` (a sample covariance from ESS effective draws), under 2 %, well inside the
//! interval's half-width of about 15 % at `R = 200`; an EKF average 40 % too high is
//! rejected with probability above 0.99.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Gaussian, Iterations, LinearGaussian, Linearisation, NonlinearFilter,
    RangeBearing, chi_square_interval, simulate_observed,
};
use track_mcmc::{ParticleGibbs, ParticleSettings, Sampler};

const RUNS: usize = 200;
const N_STEPS: usize = 30;
const WARMUP: usize = 100;
const KEPT: usize = 400;
const PARTICLES: usize = 64;

/// The radar at the origin; the target starts 300 m west and 150 m north at 20 m/s
/// eastwards (prior sd 30 m and 2 m/s), so it passes about 150 m from the radar at
/// `k ≈ 15`. Range noise 20 m, bearing noise 0.1 rad (15 m across at 150 m).
fn setting() -> (
    LinearGaussian<f64, 4, 2>,
    RangeBearing<f64>,
    Gaussian<f64, 4>,
) {
    let c = ContinuousModel::<f64, 4>::viscous(0.05, 1.0).unwrap();
    let dynamics = LinearGaussian::position_radar(&c, 1.0, 1.0).unwrap();
    let radar = RangeBearing::new([0.0, 0.0], 20.0, 0.1).unwrap();
    let prior = Gaussian::new(
        Vector4::new(-300.0, 150.0, 20.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(900.0, 900.0, 4.0, 4.0)),
    )
    .unwrap();
    (dynamics, radar, prior)
}

/// NEES of the position `p` under `N(m, P)` (the 2x2 position block).
fn nees2(m: Vector2<f64>, p: Matrix2<f64>, truth: Vector2<f64>) -> f64 {
    let d = truth - m;
    let chol = p.cholesky().expect("position covariance positive definite");
    d.dot(&chol.solve(&d))
}

fn pos(g: &Gaussian<f64, 4>) -> (Vector2<f64>, Matrix2<f64>) {
    (
        Vector2::new(g.mean[0], g.mean[1]),
        g.cov.fixed_view::<2, 2>(0, 0).into_owned(),
    )
}

#[test]
#[ignore = "about a minute: the documented close-pass NEES study (docs/model/track-mcmc.md)"]
fn smoothers_are_overconfident_at_a_close_pass_and_particle_gibbs_is_calibrated() {
    let (dynamics, radar, prior) = setting();
    let names = ["EKF (ERTS)", "IEKF (ERTS)", "UKF (URTS)", "PGAS (exact)"];
    let mut sums = [0.0f64; 4];
    let mut sums_all = [0.0f64; 4];
    let mut closest_range = 0.0;
    for run in 0..RUNS {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + run as u64);
        let sim = simulate_observed(&&dynamics, &radar, &prior, N_STEPS, &mut rng).unwrap();
        // The step of closest approach of the true path.
        let (kc, rc) = (1..=N_STEPS)
            .map(|k| (k, sim.states[k - 1].fixed_rows::<2>(0).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        closest_range += rc / RUNS as f64;
        let truth = |k: usize| {
            let x = if k == 0 {
                sim.initial
            } else {
                sim.states[k - 1]
            };
            Vector2::new(x[0], x[1])
        };
        let filters = [
            Linearisation::Extended,
            Linearisation::Iterated(Iterations::default()),
            Linearisation::default(),
        ];
        for (i, lin) in filters.into_iter().enumerate() {
            let f = NonlinearFilter::new(&dynamics, &radar, lin).unwrap();
            let out = f.filter(&prior, &sim.fixes).unwrap();
            let s = f.smooth(&out).unwrap();
            let (m, p) = pos(&s.states[kc]);
            sums[i] += nees2(m, p, truth(kc));
            for k in 1..=N_STEPS {
                let (m, p) = pos(&s.states[k]);
                sums_all[i] += nees2(m, p, truth(k)) / N_STEPS as f64;
            }
        }
        let mut pg = ParticleGibbs::new(
            dynamics.clone(),
            radar,
            prior,
            sim.fixes.clone(),
            ParticleSettings {
                particles: PARTICLES,
                ..ParticleSettings::default()
            },
        )
        .unwrap();
        for _ in 0..WARMUP {
            pg.step(&mut rng).unwrap();
        }
        // Running sums of the position draws at every step: mean and covariance.
        let mut s1 = vec![Vector2::<f64>::zeros(); N_STEPS + 1];
        let mut s2 = vec![Matrix2::<f64>::zeros(); N_STEPS + 1];
        for _ in 0..KEPT {
            pg.step(&mut rng).unwrap();
            for (k, x) in pg.path().iter().enumerate() {
                let p = Vector2::new(x[0], x[1]);
                s1[k] += p;
                s2[k] += p * p.transpose();
            }
        }
        let moments = |k: usize| {
            let m = s1[k] / KEPT as f64;
            let c = (s2[k] / KEPT as f64 - m * m.transpose()) * (KEPT as f64 / (KEPT as f64 - 1.0));
            (m, c)
        };
        let (m, c) = moments(kc);
        sums[3] += nees2(m, c, truth(kc));
        for k in 1..=N_STEPS {
            let (m, c) = moments(k);
            sums_all[3] += nees2(m, c, truth(k)) / N_STEPS as f64;
        }
    }
    let (lo, hi) = chi_square_interval(2.0, RUNS, 0.99).unwrap();
    println!(
        "{RUNS} runs, n = {N_STEPS}, mean closest range {closest_range:.0} m; 99 % interval of \
         the average NEES (2 dof): [{lo:.3}, {hi:.3}]"
    );
    println!("| estimator | mean NEES at closest approach | mean NEES over k = 1..n |");
    println!("|---|---|---|");
    let avg: Vec<f64> = sums.iter().map(|s| s / RUNS as f64).collect();
    let avg_all: Vec<f64> = sums_all.iter().map(|s| s / RUNS as f64).collect();
    for i in 0..4 {
        println!("| {} | {:.3} | {:.3} |", names[i], avg[i], avg_all[i]);
    }
    assert!(
        (lo..=hi).contains(&avg[3]),
        "exact posterior NEES {} outside [{lo}, {hi}]",
        avg[3]
    );
    // Negative control: the linearised smoother is caught as overconfident.
    assert!(avg[0] > hi, "EKF smoother NEES {} not above {hi}", avg[0]);
}
