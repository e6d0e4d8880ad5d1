//! Simulation-based calibration (Talts et al. 2018) of particle Gibbs with ancestor
//! sampling under a range-bearing radar.
//!
//! Each replication draws a track from the network's prior (`x_0 ~ N(m0, P0)` about
//! 60-160 m from the radar, the paper's dynamics), range-bearing fixes (sd 5 m and 0.03
//! rad) with the common whole and per-component gaps, runs one chain and records the
//! rank of the true state among `L` thinned draws. The ranks are tested by `tests/common/calibration.rs` (Pearson's chi-square
//! over `B` bins and the dispersion of normal scores, each at `α / (2K)`, `K = 4`,
//! `α = 1e-3`). Negative controls: the same draws spread 1.2 and 0.8 times about their
//! mean must each be rejected by at least one state.
//!
//! The kept draws must be near-independent (autocorrelation distorts the rank
//! histogram), and the sampler's mixing differs along the path
//! (`tests/particle_mixing.rs`): the present and the middle mix in a few sweeps (ESS per
//! sweep 0.3-0.6), `x_0` in about a hundred (0.01-0.02). The fast version, thinned 10,
//! tests `x_{n/2}[1]` and `x_n[0, 2, 3]` (n = 8, 16 particles); the thorough one, thinned
//! 100, adds `x_0[2]` (n = 20, 32 particles). `x_0` is also checked, with every other
//! state, against importance sampling in `tests/particle_reference.rs`.
//!
//! Power per state (`common::calibration::power`, printed and asserted before sampling):
//! R = 600, L = 29, B = 10: 0.875 against a posterior 20 % too wide, 0.983 too narrow.
//! The thorough version (R = 1000, L = 49, B = 10, power above 0.99) runs with
//! `cargo test -p track-mcmc --release --test particle_sbc -- --ignored`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::calibration::{Scale, power, ranks_with_controls, test_ranks};
use common::tolerance::FAMILY_ALPHA;
use common::{paper_model, with_gaps};
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use track_core::{Gaussian, RangeBearing, simulate_observed};
use track_mcmc::{ParticleGibbs, ParticleSettings, RunSettings, Store, run_particle_gibbs};

struct Plan {
    reps: usize,
    n: usize,
    draws: usize,
    thin: usize,
    warmup: usize,
    bins: usize,
    particles: usize,
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(-100.0, 60.0, 4.0, -1.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 1.0, 1.0)),
    )
    .unwrap()
}

/// `ranks[quantity][variant][replication]`.
fn sbc(plan: &Plan, quantities: &[(usize, usize)], seed: u64) -> Vec<[Vec<usize>; 3]> {
    let model = paper_model();
    let prior = prior();
    let radar = RangeBearing::new([0.0, 0.0], 5.0, 0.03).unwrap();
    let per_rep: Vec<Vec<[usize; 3]>> = (0..plan.reps)
        .into_par_iter()
        .map(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(r as u64);
            let mut sim = simulate_observed(&&model, &radar, &prior, plan.n, &mut rng).unwrap();
            with_gaps(&mut sim.fixes);
            let truth: Vec<_> = std::iter::once(sim.initial)
                .chain(sim.states.iter().copied())
                .collect();
            let pg = ParticleGibbs::new(
                model.clone(),
                radar,
                prior,
                sim.fixes,
                ParticleSettings {
                    particles: plan.particles,
                    ..ParticleSettings::default()
                },
            )
            .unwrap();
            let settings = RunSettings::default()
                .with_chains(1)
                .with_iterations(plan.warmup, plan.draws * plan.thin)
                .with_thin(plan.thin)
                .with_seed((seed ^ 0x9a5).wrapping_add(r as u64))
                .with_parallel(false)
                .with_store(Store::Components(quantities.to_vec()));
            let post = run_particle_gibbs(&pg, &settings).unwrap();
            quantities
                .iter()
                .map(|&(k, c)| {
                    let draws = &post.trace(k, c).unwrap().chains[0];
                    let v = ranks_with_controls(draws, truth[k][c], Scale::Linear, &[1.2, 0.8]);
                    [v[0], v[1], v[2]]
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

fn check(plan: &Plan, quantities: &[(usize, usize)], seed: u64, min_power: f64) {
    let alpha = FAMILY_ALPHA / (2 * quantities.len()) as f64;
    let (wide, narrow) = (
        power(1.2, plan.reps, plan.draws, plan.bins, alpha),
        power(0.8, plan.reps, plan.draws, plan.bins, alpha),
    );
    println!(
        "PGAS: R {}, L {}, B {}: power 1.2x {wide:.3}, 0.8x {narrow:.3}",
        plan.reps, plan.draws, plan.bins
    );
    assert!(
        wide >= min_power && narrow >= min_power,
        "the plan lacks power"
    );
    let mut rejected = [false; 3];
    for (q, ((k, c), r)) in quantities
        .iter()
        .zip(sbc(plan, quantities, seed))
        .enumerate()
    {
        for (v, label) in ["sampler", "1.2x wide", "0.8x narrow"].iter().enumerate() {
            let verdict = test_ranks(&r[v], plan.draws, plan.bins, alpha, seed ^ q as u64);
            println!("  x_{k}[{c}], {label}: {verdict}");
            if v == 0 {
                assert!(verdict.accepts(), "x_{k}[{c}] is miscalibrated");
            }
            rejected[v] |= !verdict.accepts();
        }
    }
    assert!(rejected[1], "the 1.2x wide control passed");
    assert!(rejected[2], "the 0.8x narrow control passed");
}

#[test]
fn ranks_of_the_truth_are_uniform_for_particle_gibbs_under_a_range_bearing_radar() {
    check(
        &Plan {
            reps: 600,
            n: 8,
            draws: 29,
            thin: 10,
            warmup: 50,
            bins: 10,
            particles: 16,
        },
        &[(4, 1), (8, 0), (8, 2), (8, 3)],
        2014,
        0.85,
    );
}

/// `cargo test -p track-mcmc --release --test particle_sbc -- --ignored`.
#[test]
#[ignore]
fn ranks_of_the_truth_are_uniform_for_particle_gibbs_thoroughly() {
    check(
        &Plan {
            reps: 1000,
            n: 20,
            draws: 49,
            thin: 100,
            warmup: 200,
            bins: 10,
            particles: 32,
        },
        &[(0, 2), (10, 1), (20, 0), (20, 3)],
        1994,
        0.99,
    );
}
