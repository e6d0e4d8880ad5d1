//! The paper's point under a range-bearing radar (issue 17): targets passing a few tens
//! to a few hundred metres from the radar, where the extended and unscented RTS smoothers
//! are overconfident against the exact posterior (particle Gibbs with ancestor sampling
//! and the joint path move, the default sampler).
//!
//! Over `runs` independent simulations (truth drawn from the model, seeded), the NEES of
//! the full state at every step `k = 1..n`, `(x - m)ᵀ P⁻¹ (x - m)` with `(m, P)` the
//! smoother's marginal or the sampler's sample mean and covariance, is averaged per step.
//! With the exact posterior mean and covariance, `E[NEES | y] = tr(P⁻¹ P) = 4` whatever the
//! posterior's shape (the truth is a draw from the exact posterior given the data), and
//! the average of `runs` is compared with the chi-square interval `χ²_{4R}/R`, two-sided,
//! Bonferroni over the `n` steps at family level 0.01 (exact for a Gaussian posterior,
//! an approximation otherwise: the NEES's spread differs from the chi-square's where the
//! posterior is not Gaussian).
//!
//! Asserted: the default sampler lies inside at every step; its negative control, the
//! configuration of the first study (PGAS alone, one chain of 400 sweeps), lies outside at
//! some step (it was 21.7 at k = 1 for the 2-dof position NEES); in the second geometry
//! the EKF and UKF smoothers lie outside at some step, above (overconfident).
//!
//! Run: `cargo test -p track-mcmc --release --test close_pass_nees -- --ignored
//! --nocapture` (a few minutes); the printed tables are in `docs/model/track-mcmc.md`,
//! "The paper's point under a range-bearing radar".
//!
//! Measured (2026-12-17, the tables in the docs): on the 150 m pass every estimator is
//! inside at every step (the default sampler 3.80-4.46 against [3.32, 4.76]) but the old
//! configuration (56 at k = 2, inf at k = 1: a chain that never moved); on the 60 m pass
//! the EKF smoother is 6.3-10.2 at every step, the UKF smoother up to 5.14 (7 of 20 steps
//! above [3.34, 4.73]), the default sampler 3.60-4.37.
//!
//! Power: the sampler's own Monte Carlo error (ESS of every state about 250-350 over the
//! kept sweeps with the path move: 400 at the 150 m pass, 2 000 at the 60 m one) inflates its NEES by about `1 + (d + 1)/ESS` (a sample
//! covariance from ESS effective draws, d = 4), under 2 %, against the interval's
//! half-width of about 17 % at `R = 200` (the chi-square's relative sd is
//! `sqrt(2/(4R)) = 5 %`, times the Bonferroni z of 3.4); a smoother or a sampler whose
//! average is 40 % off at some step is rejected at that step with probability above 0.99.
//! The old configuration's ESS of `x_0` is about 4 over 400 sweeps, which inflates its
//! NEES several-fold at the first steps.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Gaussian, Iterations, LinearGaussian, Linearisation, NonlinearFilter,
    RangeBearing, chi_square_interval, simulate_observed,
};
use track_mcmc::{ParticleGibbs, ParticleSettings, Sampler};

const WARMUP: usize = 100;
/// The kept sweeps of the old configuration (the negative control).
const KEPT_OLD: usize = 400;
const PARTICLES: usize = 64;

/// A close pass: the radar at the origin, the target from `start` at `velocity`.
struct Geometry {
    name: &'static str,
    range_std: f64,
    bearing_std: f64,
    start: [f64; 2],
    velocity: [f64; 2],
    /// Prior sd of the position and of the velocity.
    prior_sd: [f64; 2],
    n: usize,
    runs: usize,
    /// The default sampler's kept sweeps per run.
    kept: usize,
}

/// The first study's: 300 m west and 150 m north at 20 m/s eastwards (prior sd 30 m and
/// 2 m/s), closest approach about 150 m at `k ≈ 15`; range noise 20 m, bearing noise
/// 0.1 rad (15 m across at 150 m).
const WIDE_PASS: Geometry = Geometry {
    name: "150 m pass, range sd 20 m, bearing sd 0.1 rad",
    range_std: 20.0,
    bearing_std: 0.1,
    start: [-300.0, 150.0],
    velocity: [20.0, 0.0],
    prior_sd: [30.0, 2.0],
    n: 30,
    runs: 200,
    kept: 400,
};

/// The linearisation's failure: a precise range (2 m) and a coarse bearing (0.3 rad),
/// the target passing about 60 m from the radar, so that the bearing's uncertainty across
/// (18 m at 60 m) is a sizeable fraction of the range and the posterior of the position
/// is a banana bent around the radar.
const BANANA_PASS: Geometry = Geometry {
    name: "60 m pass, range sd 2 m, bearing sd 0.3 rad",
    range_std: 2.0,
    bearing_std: 0.3,
    start: [-100.0, 60.0],
    velocity: [10.0, 0.0],
    prior_sd: [20.0, 2.0],
    n: 20,
    runs: 200,
    kept: 2000,
};

fn setting(
    g: &Geometry,
) -> (
    LinearGaussian<f64, 4, 2>,
    RangeBearing<f64>,
    Gaussian<f64, 4>,
) {
    let c = ContinuousModel::<f64, 4>::viscous(0.05, 1.0).unwrap();
    let dynamics = LinearGaussian::position_radar(&c, 1.0, 1.0).unwrap();
    let radar = RangeBearing::new([0.0, 0.0], g.range_std, g.bearing_std).unwrap();
    let (sp, sv) = (g.prior_sd[0].powi(2), g.prior_sd[1].powi(2));
    let prior = Gaussian::new(
        Vector4::new(g.start[0], g.start[1], g.velocity[0], g.velocity[1]),
        Matrix4::from_diagonal(&Vector4::new(sp, sp, sv, sv)),
    )
    .unwrap();
    (dynamics, radar, prior)
}

/// NEES of the state `x` under `N(m, P)`; `+∞` for a `P` that is not positive definite
/// (a chain that has not moved: a sample covariance of rank < 4).
fn nees(m: &Vector4<f64>, p: &Matrix4<f64>, x: &Vector4<f64>) -> f64 {
    let d = x - m;
    p.cholesky()
        .map_or(f64::INFINITY, |chol| d.dot(&chol.solve(&d)))
}

/// Per-step NEES (`k = 1..n`, index `k - 1`) of the sampler's sample moments.
fn sampler_nees(
    pg: &mut ParticleGibbs<RangeBearing<f64>, 4, 2, 2>,
    truth: &[Vector4<f64>],
    kept: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<f64> {
    let n = truth.len() - 1;
    for _ in 0..WARMUP {
        pg.step(rng).unwrap();
    }
    let mut s1 = vec![Vector4::<f64>::zeros(); n + 1];
    let mut s2 = vec![Matrix4::<f64>::zeros(); n + 1];
    for _ in 0..kept {
        pg.step(rng).unwrap();
        for (k, x) in pg.path().iter().enumerate() {
            s1[k] += x;
            s2[k] += x * x.transpose();
        }
    }
    (1..=n)
        .map(|k| {
            let m = s1[k] / kept as f64;
            let c = (s2[k] / kept as f64 - m * m.transpose()) * (kept as f64 / (kept as f64 - 1.0));
            nees(&m, &c, &truth[k])
        })
        .collect()
}

const NAMES: [&str; 5] = [
    "EKF (ERTS)",
    "IEKF (ERTS)",
    "UKF (URTS)",
    "PGAS + path move (default), 1 chain",
    "PGAS alone, 1 x 400 (old)",
];

/// The per-step average NEES of the five estimators (`[estimator][k - 1]`) and the mean
/// closest range of the true paths.
fn study(g: &Geometry) -> (Vec<Vec<f64>>, f64) {
    let (dynamics, radar, prior) = setting(g);
    let n = g.n;
    let mut sums = vec![vec![0.0f64; n]; NAMES.len()];
    let mut closest_range = 0.0;
    for run in 0..g.runs {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + run as u64);
        let sim = simulate_observed(&&dynamics, &radar, &prior, n, &mut rng).unwrap();
        let truth: Vec<Vector4<f64>> = std::iter::once(sim.initial)
            .chain(sim.states.iter().copied())
            .collect();
        closest_range += (1..=n)
            .map(|k| truth[k].fixed_rows::<2>(0).norm())
            .fold(f64::INFINITY, f64::min)
            / g.runs as f64;
        let filters = [
            Linearisation::Extended,
            Linearisation::Iterated(Iterations::default()),
            Linearisation::default(),
        ];
        for (i, lin) in filters.into_iter().enumerate() {
            let f = NonlinearFilter::new(&dynamics, &radar, lin).unwrap();
            let s = f.smooth(&f.filter(&prior, &sim.fixes).unwrap()).unwrap();
            for k in 1..=n {
                sums[i][k - 1] += nees(&s.states[k].mean, &s.states[k].cov, &truth[k]);
            }
        }
        for (i, (settings, kept)) in [
            (
                ParticleSettings {
                    particles: PARTICLES,
                    ..ParticleSettings::default()
                },
                g.kept,
            ),
            (
                ParticleSettings {
                    particles: PARTICLES,
                    path_move_inflation: None,
                    ..ParticleSettings::default()
                },
                KEPT_OLD,
            ),
        ]
        .into_iter()
        .enumerate()
        {
            let mut pg =
                ParticleGibbs::new(dynamics.clone(), radar, prior, sim.fixes.clone(), settings)
                    .unwrap();
            let e = sampler_nees(&mut pg, &truth, kept, &mut rng);
            for k in 1..=n {
                sums[3 + i][k - 1] += e[k - 1];
            }
        }
    }
    for s in &mut sums {
        for v in s.iter_mut() {
            *v /= g.runs as f64;
        }
    }
    (sums, closest_range)
}

/// Prints the table; returns the per-step interval.
fn print(g: &Geometry, avg: &[Vec<f64>], closest: f64) -> (f64, f64) {
    let (lo, hi) = chi_square_interval(4.0, g.runs, 1.0 - 0.01 / g.n as f64).unwrap();
    println!(
        "\n{}: {} runs, n = {}, mean closest range {closest:.0} m; per-step interval of the \
         average NEES (4 dof, Bonferroni over {} steps, family 0.01): [{lo:.3}, {hi:.3}]",
        g.name, g.runs, g.n, g.n
    );
    println!("| estimator | max over k | at k | min over k | steps outside | mean over k |");
    println!("|---|---|---|---|---|---|");
    for (name, a) in NAMES.iter().zip(avg) {
        let (kmax, max) = a
            .iter()
            .enumerate()
            .max_by(|x, y| x.1.total_cmp(y.1))
            .unwrap();
        let min = a.iter().copied().fold(f64::INFINITY, f64::min);
        let outside = a.iter().filter(|v| !(lo..=hi).contains(*v)).count();
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        println!(
            "| {name} | {max:.2} | {} | {min:.2} | {outside} | {mean:.2} |",
            kmax + 1
        );
    }
    println!("per step (k: EKF IEKF UKF PGAS+move PGAS-old):");
    for k in 0..g.n {
        println!(
            "{:>2}: {:.2} {:.2} {:.2} {:.2} {:.2}",
            k + 1,
            avg[0][k],
            avg[1][k],
            avg[2][k],
            avg[3][k],
            avg[4][k]
        );
    }
    (lo, hi)
}

fn check_sampler(avg: &[Vec<f64>], lo: f64, hi: f64) {
    for (k, v) in avg[3].iter().enumerate() {
        assert!(
            (lo..=hi).contains(v),
            "default sampler's NEES {v} outside [{lo}, {hi}] at k = {}",
            k + 1
        );
    }
    // Negative control: the old configuration is caught.
    assert!(
        avg[4].iter().any(|v| !(lo..=hi).contains(v)),
        "PGAS alone (1 x 400) passed: {:?}",
        avg[4]
    );
}

#[test]
#[ignore = "minutes: the documented close-pass NEES study (docs/model/track-mcmc.md)"]
fn particle_gibbs_with_the_path_move_is_calibrated_at_every_step_of_a_close_pass() {
    let (avg, closest) = study(&WIDE_PASS);
    let (lo, hi) = print(&WIDE_PASS, &avg, closest);
    check_sampler(&avg, lo, hi);
}

#[test]
#[ignore = "minutes: the documented close-pass NEES study (docs/model/track-mcmc.md)"]
fn smoothers_are_overconfident_where_the_bearing_is_coarse_against_the_range() {
    let (avg, closest) = study(&BANANA_PASS);
    let (lo, hi) = print(&BANANA_PASS, &avg, closest);
    check_sampler(&avg, lo, hi);
    // The paper's point: the linearised smoothers are caught, above the interval.
    for i in [0, 2] {
        assert!(
            avg[i].iter().any(|v| *v > hi),
            "{} inside at every step: {:?}",
            NAMES[i],
            avg[i]
        );
    }
}

/// The fast version in the default suite: the 60 m pass over 10 steps and 40 runs
/// (per-step interval about [2.6, 5.7]). The default sampler must be inside at every
/// step and the EKF smoother above at some step (its negative control: measured 6.3-10.2
/// over the full study). Power: the interval's half-width is about 40 % here, the EKF's
/// excess 60-150 % at every step; the sampler's finite-ESS inflation (ESS about 50 of 400
/// kept) is about 10 %.
#[test]
fn fast_close_pass_the_exact_posterior_is_calibrated_and_the_ekf_smoother_is_not() {
    let g = Geometry {
        n: 10,
        runs: 40,
        kept: 400,
        ..BANANA_PASS
    };
    let (avg, closest) = study(&g);
    let (lo, hi) = print(&g, &avg, closest);
    for (k, v) in avg[3].iter().enumerate() {
        assert!(
            (lo..=hi).contains(v),
            "default sampler's NEES {v} outside [{lo}, {hi}] at k = {}",
            k + 1
        );
    }
    assert!(avg[0].iter().any(|v| *v > hi), "EKF inside: {:?}", avg[0]);
}

/// Mixing on the banana pass: ESS per sweep of `x_1` and the path move's acceptance for
/// a few inflations, on three seeded runs (a diagnostic, printed only).
#[test]
#[ignore = "a diagnostic of the banana pass's mixing"]
fn banana_pass_mixing() {
    use track_mcmc::{RunSettings, Store, run_particle_gibbs};
    let g = &BANANA_PASS;
    let (dynamics, radar, prior) = setting(g);
    for run in 0..3u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + run);
        let sim = simulate_observed(&&dynamics, &radar, &prior, g.n, &mut rng).unwrap();
        for inflation in [None, Some(1.0), Some(1.5), Some(2.0), Some(3.0)] {
            let settings = ParticleSettings {
                particles: PARTICLES,
                path_move_inflation: inflation,
                ..ParticleSettings::default()
            };
            let pg =
                ParticleGibbs::new(dynamics.clone(), radar, prior, sim.fixes.clone(), settings)
                    .unwrap();
            let rs = RunSettings::default()
                .with_chains(4)
                .with_iterations(100, 1000)
                .with_seed(3)
                .with_store(Store::states::<4>([0, 1, 10, g.n]));
            let post = run_particle_gibbs(&pg, &rs).unwrap();
            let ess = |k: usize| {
                (0..4)
                    .map(|c| post.diagnostics(k, c).unwrap().unwrap().ess_bulk / 4000.0)
                    .fold(f64::INFINITY, f64::min)
            };
            let mut one = pg.clone();
            for _ in 0..300 {
                one.step(&mut rng).unwrap();
            }
            let (p, a) = one.path_moves();
            println!(
                "run {run}, inflation {inflation:?}: ESS/sweep x_0 {:.3} x_1 {:.3} x_10 {:.3} x_n {:.3}; acceptance {:.3}",
                ess(0),
                ess(1),
                ess(10),
                ess(g.n),
                a as f64 / p.max(1) as f64
            );
        }
    }
}
