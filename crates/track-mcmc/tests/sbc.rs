//! Simulation-based calibration (Talts, Betancourt, Simpson, Vehtari, Gelman,
//! "Validating Bayesian inference algorithms with simulation-based calibration", 2018).
//!
//! Each replication draws a track from the network's prior (`x_0 ~ N(m0, P0)`, the
//! dynamics, the fixes, with whole and per-component gaps), runs the sampler on its
//! fixes and records the rank of the true state among `L` posterior draws. For a correct
//! sampler (and near-independent draws) the rank is uniform on `0..=L`. The ranks are
//! grouped in `B` equal bins and compared with the uniform by Pearson's chi-square,
//! `B - 1` degrees of freedom; the critical value is the chi-square quantile at
//! `1 - α / K` (statrs), `K` the number of (sampler, quantity) tests, `α = 1e-3`
//! family-wise (Bonferroni). The expected count per bin is at least 30, where the
//! chi-square approximation is accurate.
//!
//! The single-site chain is thinned to about twice its autocorrelation time on this
//! model (a few hundred sweeps) so that its draws are near-independent, as SBC needs.
//!
//! The thorough version runs with
//! `cargo test -p track-mcmc --release --test sbc -- --ignored`.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::FAMILY_ALPHA;
use common::{chi_square, paper_model, paper_prior, rank_histograms, with_gaps};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use statrs::distribution::{ChiSquared, ContinuousCDF};
use track_core::simulate;
use track_mcmc::{RunSettings, StateSpace, Store, run_blocked, run_single_site};

#[derive(Clone, Copy)]
enum Kind {
    Blocked,
    SingleSite,
}

struct Plan {
    kind: Kind,
    reps: usize,
    n: usize,
    draws: usize,
    thin: usize,
    warmup: usize,
    bins: usize,
    /// Scale of the draws about their mean (1 for the sampler as is; a negative control
    /// inflates it).
    distort: f64,
}

/// The bin counts of the ranks of each quantity.
fn sbc(plan: &Plan, quantities: &[(usize, usize)], seed: u64) -> Vec<Vec<usize>> {
    let model = paper_model();
    let prior = paper_prior();
    let ranks: Vec<Vec<usize>> = (0..plan.reps)
        .into_par_iter()
        .map(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(r as u64);
            let mut sim = simulate(&&model, &prior, plan.n, &mut rng).unwrap();
            with_gaps(&mut sim.fixes);
            let truth: Vec<_> = std::iter::once(sim.initial)
                .chain(sim.states.iter().copied())
                .collect();
            let problem = StateSpace::new(model.clone(), prior, sim.fixes).unwrap();
            let settings = RunSettings::default()
                .with_chains(1)
                .with_iterations(plan.warmup, plan.draws * plan.thin)
                .with_thin(plan.thin)
                .with_seed(seed ^ 0x5bc)
                .with_parallel(false)
                .with_store(Store::Components(quantities.to_vec()));
            let settings = RunSettings {
                seed: settings.seed.wrapping_add(r as u64),
                ..settings
            };
            let post = match plan.kind {
                Kind::Blocked => run_blocked(&problem, &settings),
                Kind::SingleSite => run_single_site(&problem, &settings),
            }
            .unwrap();
            quantities
                .iter()
                .map(|&(k, c)| {
                    let draws = &post.trace(k, c).unwrap().chains[0];
                    let m = draws.iter().sum::<f64>() / draws.len() as f64;
                    draws
                        .iter()
                        .filter(|&&d| m + plan.distort * (d - m) < truth[k][c])
                        .count()
                })
                .collect()
        })
        .collect();
    rank_histograms(&ranks, quantities.len(), plan.bins, plan.draws)
}

fn worst_ratio(plans: &[Plan], seed: u64) -> f64 {
    let n = plans[0].n;
    let quantities = [(0, 2), (n / 2, 1), (n, 0), (n, 3)];
    let tests = plans.len() * quantities.len();
    let mut worst: f64 = 0.0;
    for plan in plans {
        assert_eq!(
            (plan.draws + 1) % plan.bins,
            0,
            "bins must split the ranks evenly"
        );
        let critical = ChiSquared::new((plan.bins - 1) as f64)
            .unwrap()
            .inverse_cdf(1.0 - FAMILY_ALPHA / tests as f64);
        for (counts, q) in sbc(plan, &quantities, seed).iter().zip(&quantities) {
            let x2 = chi_square(counts);
            let name = match plan.kind {
                Kind::Blocked => "blocked",
                Kind::SingleSite => "single-site",
            };
            println!(
                "{name}, x_{}[{}]: chi-square {x2:.1} (critical {critical:.1}), counts {counts:?}",
                q.0, q.1
            );
            worst = worst.max(x2 / critical);
        }
    }
    worst
}

fn check(plans: &[Plan], seed: u64) {
    let w = worst_ratio(plans, seed);
    assert!(
        w < 1.0,
        "a chi-square statistic exceeds its critical value (ratio {w:.2})"
    );
}

#[test]
fn ranks_of_the_truth_are_uniform_for_both_samplers() {
    check(
        &[
            Plan {
                kind: Kind::Blocked,
                reps: 400,
                n: 10,
                draws: 49,
                thin: 1,
                warmup: 0,
                bins: 10,
                distort: 1.0,
            },
            Plan {
                kind: Kind::SingleSite,
                reps: 300,
                n: 10,
                draws: 19,
                thin: 500,
                warmup: 2000,
                bins: 10,
                distort: 1.0,
            },
        ],
        2018,
    );
}

/// A negative control: the same test on draws spread 30 % too wide (a sampler with the
/// wrong posterior variance) must fail, so the calibration test has power.
#[test]
fn sbc_rejects_draws_with_an_inflated_spread() {
    let w = worst_ratio(
        &[Plan {
            kind: Kind::Blocked,
            reps: 400,
            n: 10,
            draws: 49,
            thin: 1,
            warmup: 0,
            bins: 10,
            distort: 1.3,
        }],
        2018,
    );
    assert!(w > 1.0, "the inflated sampler passed (ratio {w:.2})");
}

/// The thorough calibration: `cargo test -p track-mcmc --release --test sbc -- --ignored`
/// (about 5 minutes on the shared 2-core VM; it passed on 2026-12-13).
#[test]
#[ignore]
fn ranks_of_the_truth_are_uniform_for_both_samplers_thoroughly() {
    check(
        &[
            Plan {
                kind: Kind::Blocked,
                reps: 4000,
                n: 30,
                draws: 99,
                thin: 1,
                warmup: 0,
                bins: 20,
                distort: 1.0,
            },
            Plan {
                kind: Kind::SingleSite,
                reps: 1000,
                n: 30,
                draws: 99,
                thin: 800,
                warmup: 4000,
                bins: 20,
                distort: 1.0,
            },
        ],
        1994,
    );
}
