//! Simulation-based calibration (Talts, Betancourt, Simpson, Vehtari, Gelman,
//! "Validating Bayesian inference algorithms with simulation-based calibration", 2018)
//! of the two samplers with known noise.
//!
//! Each replication draws a track from the network's prior (`x_0 ~ N(m0, P0)`, the
//! dynamics, the fixes, with whole and per-component gaps), runs the sampler on its
//! fixes and records the rank of the true state among `L` posterior draws, for four
//! states (`x_0[2]`, `x_{n/2}[1]`, `x_n[0]`, `x_n[3]`). The ranks are tested by
//! `tests/common/calibration.rs`: Pearson's chi-square over `B` bins and the two-sided
//! dispersion test of normal scores, each at `α / (2K)` (`K = 4` quantities, `α = 1e-3`
//! family-wise, Bonferroni). The negative controls are the same chains' draws spread
//! 1.2 and 0.8 times about their mean (a posterior 20 % too wide or too narrow): each must
//! be rejected by at least one state.
//!
//! Power per state (computed by `common::calibration::power`, printed by each test):
//! blocked, R = 600, L = 49, B = 10: 0.94 against 20 % too wide, 0.996 against 20 % too
//! narrow; single-site, R = 800, L = 19, B = 10: 0.92 and 0.99 (the single-site chain is
//! thinned to about twice its autocorrelation time, a few hundred sweeps, so that its
//! draws are near-independent; its replications cost 500 times more). The thorough
//! versions (R = 4000 / 1000, L = 99, B = 20) have power above 0.99 for both samplers and
//! both errors, asserted before they sample.
//!
//! The thorough version runs with
//! `cargo test -p track-mcmc --release --test sbc -- --ignored`.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::calibration::{Scale, power, ranks_with_controls, test_ranks};
use common::tolerance::FAMILY_ALPHA;
use common::{paper_model, paper_prior, with_gaps};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use track_core::simulate;
use track_mcmc::{RunSettings, StateSpace, Store, run_blocked, run_single_site};

#[derive(Clone, Copy, Debug)]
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
}

/// `ranks[quantity][variant][replication]` (variant 0 the sampler's, 1 spread 1.2x,
/// 2 spread 0.8x).
fn sbc(plan: &Plan, quantities: &[(usize, usize)], seed: u64) -> Vec<[Vec<usize>; 3]> {
    let model = paper_model();
    let prior = paper_prior();
    let per_rep: Vec<Vec<Vec<usize>>> = (0..plan.reps)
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
                .with_seed((seed ^ 0x5bc).wrapping_add(r as u64))
                .with_parallel(false)
                .with_store(Store::Components(quantities.to_vec()));
            let post = match plan.kind {
                Kind::Blocked => run_blocked(&problem, &settings),
                Kind::SingleSite => run_single_site(&problem, &settings),
            }
            .unwrap();
            quantities
                .iter()
                .map(|&(k, c)| {
                    let draws = &post.trace(k, c).unwrap().chains[0];
                    ranks_with_controls(draws, truth[k][c], Scale::Linear, &[1.2, 0.8])
                })
                .collect()
        })
        .collect();
    (0..quantities.len())
        .map(|q| {
            let col = |v: usize| per_rep.iter().map(|r| r[q][v]).collect::<Vec<_>>();
            [col(0), col(1), col(2)]
        })
        .collect()
}

/// The sampler's ranks are accepted for every state; each control is rejected by at
/// least one; the computed power per state is at least `min_power`.
fn check(plan: &Plan, seed: u64, min_power: f64) {
    let n = plan.n;
    let quantities = [(0, 2), (n / 2, 1), (n, 0), (n, 3)];
    let alpha = FAMILY_ALPHA / (2 * quantities.len()) as f64;
    let (wide, narrow) = (
        power(1.2, plan.reps, plan.draws, plan.bins, alpha),
        power(0.8, plan.reps, plan.draws, plan.bins, alpha),
    );
    println!(
        "{:?}: R {}, L {}, B {}: power 1.2x {wide:.3}, 0.8x {narrow:.3}",
        plan.kind, plan.reps, plan.draws, plan.bins
    );
    assert!(
        wide >= min_power && narrow >= min_power,
        "the plan lacks power"
    );
    let mut rejected = [false; 3];
    for (q, ((k, c), r)) in quantities
        .iter()
        .zip(sbc(plan, &quantities, seed))
        .enumerate()
    {
        for (v, label) in ["sampler", "1.2x wide", "0.8x narrow"].iter().enumerate() {
            let verdict = test_ranks(&r[v], plan.draws, plan.bins, alpha, seed ^ q as u64);
            println!("  {:?} x_{k}[{c}], {label}: {verdict}", plan.kind);
            if v == 0 {
                assert!(
                    verdict.accepts(),
                    "{:?} x_{k}[{c}] is miscalibrated",
                    plan.kind
                );
            }
            rejected[v] |= !verdict.accepts();
        }
    }
    assert!(rejected[1], "{:?}: the 1.2x wide control passed", plan.kind);
    assert!(
        rejected[2],
        "{:?}: the 0.8x narrow control passed",
        plan.kind
    );
}

#[test]
fn ranks_of_the_truth_are_uniform_for_the_blocked_sampler() {
    check(
        &Plan {
            kind: Kind::Blocked,
            reps: 600,
            n: 10,
            draws: 49,
            thin: 1,
            warmup: 0,
            bins: 10,
        },
        2018,
        0.9,
    );
}

#[test]
fn ranks_of_the_truth_are_uniform_for_the_single_site_sampler() {
    check(
        &Plan {
            kind: Kind::SingleSite,
            reps: 800,
            n: 10,
            draws: 19,
            thin: 500,
            warmup: 2000,
            bins: 10,
        },
        2018,
        0.9,
    );
}

/// The thorough calibration: `cargo test -p track-mcmc --release --test sbc -- --ignored`
/// (about 5 minutes on the shared 2-core VM).
#[test]
#[ignore]
fn ranks_of_the_truth_are_uniform_for_both_samplers_thoroughly() {
    check(
        &Plan {
            kind: Kind::Blocked,
            reps: 4000,
            n: 30,
            draws: 99,
            thin: 1,
            warmup: 0,
            bins: 20,
        },
        1994,
        0.8,
    );
    check(
        &Plan {
            kind: Kind::SingleSite,
            reps: 1000,
            n: 30,
            draws: 99,
            thin: 800,
            warmup: 4000,
            bins: 20,
        },
        1994,
        0.8,
    );
}
