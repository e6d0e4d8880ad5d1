//! Simulation-based calibration (Talts et al. 2018) of the noise-learning sampler: the
//! process-noise intensity `q`, the measurement variance `s²` and the states.
//!
//! Each replication draws `q ~ IG(4, 1.5)` and `s² ~ IG(4, 48)` (means 0.5 m²/s³ and
//! 16 m², the paper's values), then a track from the network with `Q = q Q1` (`Q1` the
//! viscous model's discretisation at unit density) and `R = s² I` — with Student-t(5)
//! fix errors in the Student-t plan — loses fixes 3, 6 (y) and 9 (x), runs
//! [`track_mcmc::run_noise`] with the same priors, and records the rank of the truth
//! among `L` kept draws. For a correct sampler whose kept draws are near-independent the
//! rank is uniform on `0..=L`. Pearson's chi-square over `B` equal bins, `B - 1` degrees
//! of freedom, critical value at `1 - α / K` (`K` tests, `α = 1e-3` family-wise,
//! Bonferroni; statrs quantile); every expected bin count is at least 30.
//!
//! The chains are thinned by 2 (the collapsed move of `(q, s²)` accepts about 60-75 % of
//! its proposals after adaptation, and in the Gaussian plan's carry mode it is the only
//! move of `q` and `s²`, so they have an autocorrelation time of about 2 sweeps; the path
//! is an exact draw given them).
//!
//! The thorough version runs with
//! `cargo test -p track-mcmc --release --test noise_sbc -- --ignored`.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::FAMILY_ALPHA;
use common::{chi_square, paper_prior, rank_histograms, with_gaps};
use nalgebra::{Matrix2, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{ChiSquared as ChiSquaredDraw, Distribution, StandardNormal};
use rayon::prelude::*;
use statrs::distribution::{ChiSquared, ContinuousCDF};
use track_core::{ContinuousModel, Fix, LinearGaussian, PaperModel, simulate};
use track_mcmc::{
    InverseGamma, MeasurementNoise, NoiseSettings, Parameter, RunSettings, StateSpace, Store,
    run_noise,
};

struct Plan {
    name: &'static str,
    reps: usize,
    n: usize,
    draws: usize,
    thin: usize,
    bins: usize,
    /// Student-t(ν) fix errors (and model), or Gaussian.
    student: Option<f64>,
    /// The sampler's prior scale of `q` (1.5 is the truth's; another value is a negative
    /// control).
    sampler_q_scale: f64,
}

const Q_PRIOR: (f64, f64) = (4.0, 1.5);
const S2_PRIOR: (f64, f64) = (4.0, 48.0);

fn unit_model() -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.1, 1.0).unwrap(), 1.0, 4.0).unwrap()
}

/// The rank counts per bin of `q`, `s²`, `x_0[2]`, `x_{n/2}[1]`, `x_n[0]`.
fn sbc(plan: &Plan, seed: u64) -> Vec<Vec<usize>> {
    let unit = unit_model();
    let prior = paper_prior();
    let q_prior = InverseGamma::new(Q_PRIOR.0, Q_PRIOR.1).unwrap();
    let s2_prior = InverseGamma::new(S2_PRIOR.0, S2_PRIOR.1).unwrap();
    let states = [(0usize, 2usize), (plan.n / 2, 1), (plan.n, 0)];
    let ranks: Vec<Vec<usize>> = (0..plan.reps)
        .into_par_iter()
        .map(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(r as u64);
            let q = q_prior.sample(&mut rng).unwrap();
            let s2 = s2_prior.sample(&mut rng).unwrap();
            let truth = LinearGaussian::from_matrices(
                *unit.transition(),
                unit.process_cov() * q,
                *unit.observation(),
                Matrix2::identity() * s2,
            )
            .unwrap();
            let mut sim = simulate(&&truth, &prior, plan.n, &mut rng).unwrap();
            if let Some(nu) = plan.student {
                // y_k = C x_k + ε / sqrt(w_k), w_k ~ Gamma(ν/2, ν/2) = χ²_ν / ν.
                let chi = ChiSquaredDraw::new(nu).unwrap();
                for (f, x) in sim.fixes.iter_mut().zip(&sim.states) {
                    let w = chi.sample(&mut rng) / nu;
                    let e = Vector2::new(
                        StandardNormal.sample(&mut rng),
                        StandardNormal.sample(&mut rng),
                    ) * (s2 / w).sqrt();
                    *f = Fix::full(Vector2::new(x[0], x[1]) + e);
                }
            }
            with_gaps(&mut sim.fixes);
            let truth_path: Vec<_> = std::iter::once(sim.initial)
                .chain(sim.states.iter().copied())
                .collect();
            let problem = StateSpace::new(unit.clone(), prior, sim.fixes).unwrap();
            let mut noise = NoiseSettings::default()
                .with_learned_process(
                    1.0,
                    Some(InverseGamma::new(Q_PRIOR.0, plan.sampler_q_scale).unwrap()),
                )
                .with_measurement(MeasurementNoise::Isotropic {
                    prior: Some(s2_prior),
                });
            if let Some(nu) = plan.student {
                noise = noise.with_student_t(nu);
            }
            let settings = RunSettings::default()
                .with_chains(1)
                .with_iterations(200, plan.draws * plan.thin)
                .with_thin(plan.thin)
                .with_seed(seed ^ 0x5bc ^ r as u64)
                .with_parallel(false)
                .with_store(Store::Components(states.to_vec()));
            let post = run_noise(&problem, &noise, &settings).unwrap();
            let rank = |draws: &[f64], truth: f64| draws.iter().filter(|&&d| d < truth).count();
            let mut out = vec![
                rank(
                    &post.parameter(Parameter::ProcessIntensity).unwrap().chains[0],
                    q,
                ),
                rank(
                    &post
                        .parameter(Parameter::MeasurementVariance)
                        .unwrap()
                        .chains[0],
                    s2,
                ),
            ];
            for &(k, c) in &states {
                out.push(rank(&post.trace(k, c).unwrap().chains[0], truth_path[k][c]));
            }
            out
        })
        .collect();
    rank_histograms(&ranks, 5, plan.bins, plan.draws)
}

/// The largest chi-square statistic over its critical value, over the plans' quantities
/// (`only_q`: the `q` test alone).
fn worst_ratio(plans: &[Plan], seed: u64, only_q: bool) -> f64 {
    let names = ["q", "s2", "x_0[2]", "x_n/2[1]", "x_n[0]"];
    let per_plan = if only_q { 1 } else { names.len() };
    let tests = plans.len() * per_plan;
    let mut worst: f64 = 0.0;
    for plan in plans {
        assert_eq!(
            (plan.draws + 1) % plan.bins,
            0,
            "bins must split the ranks evenly"
        );
        assert!(
            plan.reps / plan.bins >= 30,
            "expected counts of at least 30"
        );
        let critical = ChiSquared::new((plan.bins - 1) as f64)
            .unwrap()
            .inverse_cdf(1.0 - FAMILY_ALPHA / tests as f64);
        for (counts, name) in sbc(plan, seed).iter().zip(names).take(per_plan) {
            let x2 = chi_square(counts);
            println!(
                "{}, {name}: chi-square {x2:.1} (critical {critical:.1}), counts {counts:?}",
                plan.name
            );
            worst = worst.max(x2 / critical);
        }
    }
    worst
}

#[test]
fn ranks_of_the_true_noise_levels_and_states_are_uniform() {
    let w = worst_ratio(
        &[
            Plan {
                name: "gaussian",
                reps: 400,
                n: 10,
                draws: 49,
                thin: 2,
                bins: 10,
                student: None,
                sampler_q_scale: Q_PRIOR.1,
            },
            Plan {
                name: "student-t(5)",
                reps: 400,
                n: 10,
                draws: 49,
                thin: 2,
                bins: 10,
                student: Some(5.0),
                sampler_q_scale: Q_PRIOR.1,
            },
        ],
        2018,
        false,
    );
    assert!(
        w < 1.0,
        "a chi-square statistic exceeds its critical value (ratio {w:.2})"
    );
}

/// A negative control: a sampler whose prior of `q` has three times the scale of the one the
/// truth is drawn from is miscalibrated in `q`, and the test must see it.
#[test]
fn sbc_rejects_a_sampler_with_the_wrong_prior_of_q() {
    let w = worst_ratio(
        &[Plan {
            name: "wrong q prior",
            reps: 400,
            n: 10,
            draws: 49,
            thin: 2,
            bins: 10,
            student: None,
            sampler_q_scale: 3.0 * Q_PRIOR.1,
        }],
        2018,
        true,
    );
    assert!(w > 1.0, "the miscalibrated sampler passed (ratio {w:.2})");
}

/// The thorough calibration:
/// `cargo test -p track-mcmc --release --test noise_sbc -- --ignored`
/// (about 2 minutes on the shared 2-core VM).
#[test]
#[ignore]
fn ranks_of_the_true_noise_levels_and_states_are_uniform_thoroughly() {
    let w = worst_ratio(
        &[
            Plan {
                name: "gaussian",
                reps: 2000,
                n: 30,
                draws: 99,
                thin: 3,
                bins: 20,
                student: None,
                sampler_q_scale: Q_PRIOR.1,
            },
            Plan {
                name: "student-t(5)",
                reps: 2000,
                n: 30,
                draws: 99,
                thin: 3,
                bins: 20,
                student: Some(5.0),
                sampler_q_scale: Q_PRIOR.1,
            },
        ],
        1994,
        false,
    );
    assert!(
        w < 1.0,
        "a chi-square statistic exceeds its critical value (ratio {w:.2})"
    );
}
