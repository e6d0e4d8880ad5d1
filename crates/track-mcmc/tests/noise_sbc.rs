//! Simulation-based calibration (Talts et al. 2018) of every learned configuration of the
//! noise-learning sampler, each by its own test, with its power stated and its negative
//! controls: `q` alone, `s²` alone, both, a full `R` (inverse-Wishart), `R = s² R1` for a
//! correlated anisotropic `R1`, Student-t fixes with `ν` known and learned, irregular
//! intervals, the viscosity `g` (with `q` and `s²`, on irregular intervals); every
//! replication loses fix 3 whole and one component of fixes 6 and 9.
//!
//! Each replication draws the learned levels from the sampler's priors (the known ones
//! are fixed at the paper's values: `q = 0.5 m²/s³`, `R = 16 I m²`), a track from the
//! network, runs [`track_mcmc::run_noise`] with the same priors and records the rank of
//! the truth among `L` kept draws for every learned level (positive ones on the log
//! scale, a covariance on the linear one) and three states (`x_0[2]`, `x_{n/2}[1]`,
//! `x_n[0]`). The tests of the ranks, their power and the controls are those of
//! `tests/common/calibration.rs`: Pearson's chi-square and the two-sided dispersion
//! test of normal scores, each at `α / (2K)` for `K` quantities (`α = 1e-3` family-wise,
//! Bonferroni). The controls take the same chains' draws spread 1.2 and 0.8 times about
//! their mean (a posterior 20 % too wide and 20 % too narrow): each control must be
//! rejected, by at least one learned level and by at least one state.
//!
//! Power (computed by `common::calibration::power`, checked against a simulation in
//! `tests/calibration_power.rs`): the default plans (R = 600 replications, L = 49 draws,
//! B = 10 bins, K = 4 to 7 quantities) have power 0.92 to 0.94 against 20 % too wide and
//! 0.99 against 20 % too narrow, per quantity; the thorough plans (R = 2000, L = 99, B = 20) at least 0.999 against both. Each
//! test asserts its computed power (at least 0.9 by default, 0.8 thorough) once its
//! quantities are known, after sampling.
//!
//! The chains are thinned (the collapsed move accepts about 60-75 % of its proposals;
//! the learned `ν` and the full `R` move by Gibbs steps and a random walk, more slowly;
//! with `g` learned, `ln g` keeps an autocorrelation of about 0.2 at lag 6, so that plan
//! is thinned by 20, the thorough one by 25), so that the kept draws are near
//! independent, as the ranks' uniformity needs (autocorrelated draws over-disperse the
//! ranks and inflate the dispersion statistic).
//!
//! The thorough versions run with
//! `cargo test -p track-mcmc --release --test noise_sbc -- --ignored`.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::calibration::{Scale, power, ranks_with_controls, test_ranks};
use common::tolerance::FAMILY_ALPHA;
use common::{paper_prior, with_gaps};
use nalgebra::{Matrix2, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{ChiSquared as ChiSquaredDraw, Distribution, Gamma, StandardNormal};
use rayon::prelude::*;
use track_core::{
    ContinuousModel, Fix, IrregularModel, LinearGaussian, PaperModel, position_observation,
    simulate,
};
use track_mcmc::{
    DegreesOfFreedom, GammaPrior, InverseGamma, InverseWishart, MeasurementNoise, NoiseSettings,
    Parameter, ProcessNoise, RunSettings, StateSpace, Store, run_noise,
};

/// The configurations, each calibrated by its own test.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Config {
    QOnly,
    S2Only,
    Both,
    FullR,
    ScaledR,
    StudentKnown,
    StudentLearned,
    Irregular,
    /// The viscosity g with q and s², on irregular intervals.
    Viscosity,
}

struct Plan {
    config: Config,
    reps: usize,
    n: usize,
    draws: usize,
    thin: usize,
    bins: usize,
    seed: u64,
}

const Q_PRIOR: (f64, f64) = (4.0, 1.5);
const S2_PRIOR: (f64, f64) = (4.0, 48.0);
const Q_KNOWN: f64 = 0.5;
const S2_KNOWN: f64 = 16.0;
/// `R1` of `R = s² R1`: axes of different variance, correlation 0.5.
const R1: [[f64; 2]; 2] = [[1.0, 0.75], [0.75, 2.25]];
/// The known Student-t degrees of freedom.
const NU_KNOWN: f64 = 5.0;
/// The learned `ν`'s prior `Gamma(8, 2)` (mean 4: heavy tails the fixes can show in a
/// short track; the default `Gamma(2, 0.1)` is nearly flat over `ν > 10`, where the fixes
/// carry no information).
const NU_PRIOR: GammaPrior = GammaPrior {
    shape: 8.0,
    rate: 2.0,
};
/// The learned viscosity's prior `Gamma(4, 40)` (mean 0.1 1/s, the paper's; sd 0.05),
/// and the reference the problem's models are discretised at.
const G_PRIOR: GammaPrior = GammaPrior {
    shape: 4.0,
    rate: 40.0,
};
const G_REFERENCE: f64 = 0.1;

fn r1() -> Matrix2<f64> {
    Matrix2::new(R1[0][0], R1[0][1], R1[1][0], R1[1][1])
}

/// The inverse-Wishart prior of a full `R`: 7 degrees of freedom, mean
/// `[[16, 6], [6, 25]]`.
fn iw_prior() -> InverseWishart<2> {
    InverseWishart::new(7.0, Matrix2::new(16.0, 6.0, 6.0, 25.0) * 4.0).unwrap()
}

fn unit_model() -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.1, 1.0).unwrap(), 1.0, 1.0).unwrap()
}

/// One replication's truth and the quantities to rank.
struct Truth {
    g: f64,
    q: f64,
    r: Matrix2<f64>,
    nu: Option<f64>,
}

fn learns_q(c: Config) -> bool {
    !matches!(c, Config::S2Only)
}

fn learns_s2(c: Config) -> bool {
    !matches!(c, Config::QOnly | Config::FullR)
}

fn draw_truth(c: Config, rng: &mut ChaCha8Rng) -> Truth {
    let q_prior = InverseGamma::new(Q_PRIOR.0, Q_PRIOR.1).unwrap();
    let s2_prior = InverseGamma::new(S2_PRIOR.0, S2_PRIOR.1).unwrap();
    let q = if learns_q(c) {
        q_prior.sample(rng).unwrap()
    } else {
        Q_KNOWN
    };
    let r = match c {
        Config::FullR => iw_prior().sample(rng).unwrap(),
        Config::ScaledR => r1() * s2_prior.sample(rng).unwrap(),
        Config::QOnly => Matrix2::identity() * S2_KNOWN,
        _ => Matrix2::identity() * s2_prior.sample(rng).unwrap(),
    };
    let nu = match c {
        Config::StudentKnown => Some(NU_KNOWN),
        Config::StudentLearned => Some(
            Gamma::new(NU_PRIOR.shape, 1.0 / NU_PRIOR.rate)
                .unwrap()
                .sample(rng),
        ),
        _ => None,
    };
    let g = if c == Config::Viscosity {
        Gamma::new(G_PRIOR.shape, 1.0 / G_PRIOR.rate)
            .unwrap()
            .sample(rng)
    } else {
        G_REFERENCE
    };
    Truth { g, q, r, nu }
}

fn settings_for(c: Config) -> NoiseSettings<2> {
    let q_prior = Some(InverseGamma::new(Q_PRIOR.0, Q_PRIOR.1).unwrap());
    let s2_prior = Some(InverseGamma::new(S2_PRIOR.0, S2_PRIOR.1).unwrap());
    let base = NoiseSettings::default().with_learned_process(1.0, q_prior);
    match c {
        Config::QOnly => base.with_measurement(MeasurementNoise::Known),
        Config::S2Only => base
            .with_process(ProcessNoise::Known)
            .with_measurement(MeasurementNoise::Isotropic { prior: s2_prior }),
        Config::Both | Config::Irregular => {
            base.with_measurement(MeasurementNoise::Isotropic { prior: s2_prior })
        }
        Config::Viscosity => base
            .with_measurement(MeasurementNoise::Isotropic { prior: s2_prior })
            .with_learned_viscosity(G_REFERENCE, Some(G_PRIOR)),
        Config::FullR => base.with_measurement(MeasurementNoise::Full {
            prior: Some(iw_prior()),
        }),
        Config::ScaledR => base.with_measurement(MeasurementNoise::Scaled {
            unit: r1(),
            prior: s2_prior,
        }),
        Config::StudentKnown => base
            .with_measurement(MeasurementNoise::Isotropic { prior: s2_prior })
            .with_student_t(NU_KNOWN),
        Config::StudentLearned => {
            let mut s = base.with_measurement(MeasurementNoise::Isotropic { prior: s2_prior });
            s.fixes = track_mcmc::FixNoise::StudentT(DegreesOfFreedom::Learned {
                prior: NU_PRIOR,
                initial: 4.0,
                step: 0.5,
            });
            s
        }
    }
}

/// The learned quantities of a configuration: (parameter, scale, truth).
fn learned(c: Config, t: &Truth) -> Vec<(Parameter, Scale, f64)> {
    let mut out = Vec::new();
    if learns_q(c) {
        out.push((Parameter::ProcessIntensity, Scale::Log, t.q));
    }
    match c {
        Config::FullR => {
            out.push((
                Parameter::ObsCov { row: 0, col: 0 },
                Scale::Log,
                t.r[(0, 0)],
            ));
            out.push((
                Parameter::ObsCov { row: 0, col: 1 },
                Scale::Linear,
                t.r[(0, 1)],
            ));
            out.push((
                Parameter::ObsCov { row: 1, col: 1 },
                Scale::Log,
                t.r[(1, 1)],
            ));
        }
        Config::ScaledR => out.push((
            Parameter::MeasurementVariance,
            Scale::Log,
            t.r[(0, 0)] / R1[0][0],
        )),
        _ if learns_s2(c) => out.push((Parameter::MeasurementVariance, Scale::Log, t.r[(0, 0)])),
        _ => {}
    }
    if c == Config::StudentLearned {
        out.push((Parameter::DegreesOfFreedom, Scale::Log, t.nu.unwrap()));
    }
    if c == Config::Viscosity {
        out.push((Parameter::Viscosity, Scale::Log, t.g));
    }
    out
}

/// `ranks[quantity][variant][replication]`: variant 0 the sampler's, 1 spread 1.2x, 2
/// spread 0.8x; and the quantities' names.
fn sbc(plan: &Plan) -> (Vec<String>, Vec<[Vec<usize>; 3]>) {
    let unit = unit_model();
    let prior = paper_prior();
    let c = plan.config;
    let states = [(0usize, 2usize), (plan.n / 2, 1), (plan.n, 0)];
    let irregular_times: Vec<f64> = (1..=plan.n)
        .map(|k| k as f64 + 0.35 * (k % 3) as f64)
        .collect();
    let per_rep: Vec<(Vec<String>, Vec<Vec<usize>>)> = (0..plan.reps)
        .into_par_iter()
        .map(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(plan.seed);
            rng.set_stream(r as u64);
            let t = draw_truth(c, &mut rng);
            // The unit models (Q1 at unit intensity, at viscosity g) and the truth's models.
            let unit_at = |g: f64| -> Vec<LinearGaussian<f64, 4, 2>> {
                if matches!(c, Config::Irregular | Config::Viscosity) {
                    IrregularModel::new(
                        ContinuousModel::viscous(g, 1.0).unwrap(),
                        1.0,
                        position_observation().unwrap(),
                        Matrix2::identity(),
                    )
                    .unwrap()
                    .models_for_times(0.0, &irregular_times)
                    .unwrap()
                } else {
                    vec![unit.clone()]
                }
            };
            let unit_steps = unit_at(G_REFERENCE);
            let truth_steps: Vec<LinearGaussian<f64, 4, 2>> = unit_at(t.g)
                .iter()
                .map(|m| {
                    LinearGaussian::from_matrices(
                        *m.transition(),
                        m.process_cov() * t.q,
                        *m.observation(),
                        t.r,
                    )
                    .unwrap()
                })
                .collect();
            let mut sim = if truth_steps.len() == 1 {
                simulate(&&truth_steps[0], &prior, plan.n, &mut rng).unwrap()
            } else {
                simulate(&truth_steps.as_slice(), &prior, plan.n, &mut rng).unwrap()
            };
            if let Some(nu) = t.nu {
                // y_k = C x_k + ε / sqrt(w_k), ε ~ N(0, R), w_k ~ χ²_ν / ν.
                let chi = ChiSquaredDraw::new(nu).unwrap();
                let l = t.r.cholesky().unwrap().l();
                for (f, x) in sim.fixes.iter_mut().zip(&sim.states) {
                    let w = chi.sample(&mut rng) / nu;
                    let z = Vector2::new(
                        StandardNormal.sample(&mut rng),
                        StandardNormal.sample(&mut rng),
                    );
                    *f = Fix::full(Vector2::new(x[0], x[1]) + l * z / w.sqrt());
                }
            }
            with_gaps(&mut sim.fixes);
            let truth_path: Vec<_> = std::iter::once(sim.initial)
                .chain(sim.states.iter().copied())
                .collect();
            // The sampler's nominal model: Q1 (q learned) or the known q's Q; R the
            // known one (or a nominal start when learned).
            let nominal = |m: &LinearGaussian<f64, 4, 2>| {
                let q_scale = if learns_q(c) { 1.0 } else { Q_KNOWN };
                let r = match c {
                    Config::QOnly => Matrix2::identity() * S2_KNOWN,
                    Config::ScaledR => r1() * 16.0,
                    _ => Matrix2::identity() * 16.0,
                };
                LinearGaussian::from_matrices(
                    *m.transition(),
                    m.process_cov() * q_scale,
                    *m.observation(),
                    r,
                )
                .unwrap()
            };
            let problem = if unit_steps.len() == 1 {
                StateSpace::new(nominal(&unit_steps[0]), prior, sim.fixes).unwrap()
            } else {
                let steps: Vec<_> = unit_steps.iter().map(nominal).collect();
                let forecast = steps[steps.len() - 1].clone();
                StateSpace::with_step_models(steps, forecast, prior, sim.fixes).unwrap()
            };
            let settings = RunSettings::default()
                .with_chains(1)
                .with_iterations(200, plan.draws * plan.thin)
                .with_thin(plan.thin)
                .with_seed(plan.seed ^ 0x5bc ^ r as u64)
                .with_parallel(false)
                .with_store(Store::Components(states.to_vec()));
            let post = run_noise(&problem, &settings_for(c), &settings).unwrap();
            let mut names = Vec::new();
            let mut ranks = Vec::new();
            for (p, scale, truth) in learned(c, &t) {
                let draws = &post.parameter(p).unwrap().chains[0];
                names.push(format!("{p:?}"));
                ranks.push(ranks_with_controls(draws, truth, scale, &[1.2, 0.8]));
            }
            for &(k, comp) in &states {
                let draws = &post.trace(k, comp).unwrap().chains[0];
                names.push(format!("x_{k}[{comp}]"));
                ranks.push(ranks_with_controls(
                    draws,
                    truth_path[k][comp],
                    Scale::Linear,
                    &[1.2, 0.8],
                ));
            }
            (names, ranks)
        })
        .collect();
    let names = per_rep[0].0.clone();
    let out = (0..names.len())
        .map(|q| {
            let col = |v: usize| per_rep.iter().map(|(_, r)| r[q][v]).collect::<Vec<_>>();
            [col(0), col(1), col(2)]
        })
        .collect();
    (names, out)
}

/// Runs the plan: every quantity's ranks are accepted, and each control (1.2x wide,
/// 0.8x narrow) is rejected by at least one learned level and at least one state (the
/// family-wise test fails, and it fails on the noise levels themselves); the computed
/// power per quantity is at least `min_power`.
fn calibrate(plan: &Plan, min_power: f64) {
    let (names, ranks) = sbc(plan);
    let k = names.len();
    let levels = k - 3;
    let alpha = FAMILY_ALPHA / (2 * k) as f64;
    let (wide, narrow) = (
        power(1.2, plan.reps, plan.draws, plan.bins, alpha),
        power(0.8, plan.reps, plan.draws, plan.bins, alpha),
    );
    println!(
        "{:?}: {k} quantities, R {}, L {}, B {}: power 1.2x {wide:.3}, 0.8x {narrow:.3}",
        plan.config, plan.reps, plan.draws, plan.bins
    );
    assert!(
        wide >= min_power && narrow >= min_power,
        "the plan lacks power"
    );
    let mut failures = Vec::new();
    // rejected[v][0]: some learned level rejects variant v; [1]: some state does.
    let mut rejected = [[false; 2]; 3];
    for (q, (name, r)) in names.iter().zip(&ranks).enumerate() {
        for (v, label) in ["sampler", "1.2x wide", "0.8x narrow"].iter().enumerate() {
            let verdict = test_ranks(&r[v], plan.draws, plan.bins, alpha, plan.seed ^ (q as u64));
            println!("  {:?} {name}, {label}: {verdict}", plan.config);
            if !verdict.accepts() {
                rejected[v][usize::from(q >= levels)] = true;
            }
            if v == 0 && !verdict.accepts() {
                failures.push(format!("{name}: {verdict}"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{:?} is miscalibrated: {failures:#?}",
        plan.config
    );
    for (v, label) in [(1, "1.2x wide"), (2, "0.8x narrow")] {
        assert!(
            rejected[v][0] && rejected[v][1],
            "{:?}: the {label} control was not rejected (levels {}, states {})",
            plan.config,
            rejected[v][0],
            rejected[v][1]
        );
    }
}

fn default_plan(config: Config, seed: u64) -> Plan {
    Plan {
        config,
        reps: 600,
        n: 10,
        draws: 49,
        thin: 2,
        bins: 10,
        seed,
    }
}

fn thorough_plan(config: Config, seed: u64) -> Plan {
    Plan {
        config,
        reps: 2000,
        n: 30,
        draws: 99,
        thin: 3,
        bins: 20,
        seed,
    }
}

#[test]
fn q_alone_is_calibrated() {
    calibrate(&default_plan(Config::QOnly, 2018), 0.9);
}

#[test]
fn s2_alone_is_calibrated() {
    calibrate(&default_plan(Config::S2Only, 2019), 0.9);
}

#[test]
fn q_and_s2_together_are_calibrated() {
    calibrate(&default_plan(Config::Both, 2020), 0.9);
}

#[test]
fn a_full_measurement_covariance_is_calibrated() {
    calibrate(
        &Plan {
            thin: 3,
            ..default_plan(Config::FullR, 2021)
        },
        0.9,
    );
}

#[test]
fn a_scaled_anisotropic_correlated_measurement_covariance_is_calibrated() {
    calibrate(&default_plan(Config::ScaledR, 2022), 0.9);
}

#[test]
fn student_t_fixes_with_known_degrees_of_freedom_are_calibrated() {
    calibrate(&default_plan(Config::StudentKnown, 2023), 0.9);
}

#[test]
fn student_t_fixes_with_learned_degrees_of_freedom_are_calibrated() {
    calibrate(
        &Plan {
            n: 20,
            thin: 8,
            ..default_plan(Config::StudentLearned, 2024)
        },
        0.9,
    );
}

#[test]
fn a_learned_viscosity_is_calibrated_with_q_and_s2_on_irregular_intervals() {
    calibrate(
        &Plan {
            n: 20,
            thin: 20,
            ..default_plan(Config::Viscosity, 2026)
        },
        0.9,
    );
}

#[test]
fn irregular_intervals_are_calibrated() {
    calibrate(&default_plan(Config::Irregular, 2025), 0.9);
}

/// The thorough calibration of every configuration:
/// `cargo test -p track-mcmc --release --test noise_sbc -- --ignored`.
#[test]
#[ignore]
fn every_configuration_is_calibrated_thoroughly() {
    for (i, config) in [
        Config::QOnly,
        Config::S2Only,
        Config::Both,
        Config::FullR,
        Config::ScaledR,
        Config::StudentKnown,
        Config::StudentLearned,
        Config::Irregular,
        Config::Viscosity,
    ]
    .into_iter()
    .enumerate()
    {
        let mut plan = thorough_plan(config, 1994 + i as u64);
        match config {
            Config::FullR => plan.thin = 6,
            Config::StudentLearned => plan.thin = 12,
            // ln g has a lag-6 autocorrelation of about 0.2 at n = 20: thinned to 25.
            Config::Viscosity => plan.thin = 25,
            _ => {}
        }
        calibrate(&plan, 0.8);
    }
}
