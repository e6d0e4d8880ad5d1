//! Why particle Gibbs with ancestor sampling, with the widened-smoother proposal of
//! `x_0`, and not plain particle Gibbs: measured mixing on a range-bearing track of
//! n fixes (a pass 60-200 m from the radar), 2 chains after 50 sweeps of warm-up.
//!
//! The figure is the smallest bulk ESS per sweep over the components of `x_0` and of
//! `x_n` (the present). Plain particle Gibbs (no ancestor sampling) suffers path
//! degeneracy: its lineages coalesce onto the reference long before `k = 0`, so `x_0`
//! barely moves. The default must beat it at `x_0` by a factor 2 (measured figures are
//! printed and recorded in `docs/benchmarks/track-mcmc.md`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::paper_model;
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{Gaussian, RangeBearing, simulate_observed};
use track_mcmc::{
    ParticleGibbs, ParticleSettings, Proposal, RunSettings, Store, run_particle_gibbs,
};

/// (min ESS per sweep at x_0, at x_n, seconds per sweep) on `n` fixes.
fn mixing(settings: ParticleSettings, n: usize, draws: usize) -> (f64, f64, f64) {
    let model = paper_model();
    let prior = Gaussian::new(
        Vector4::new(-150.0, 80.0, 5.0, -2.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 1.0, 1.0)),
    )
    .unwrap();
    let radar = RangeBearing::new([0.0, 0.0], 5.0, 0.02).unwrap();
    let sim = simulate_observed(
        &&model,
        &radar,
        &prior,
        n,
        &mut ChaCha8Rng::seed_from_u64(5),
    )
    .unwrap();
    let mut fixes = sim.fixes;
    common::with_gaps(&mut fixes);
    let pg = ParticleGibbs::new(model, radar, prior, fixes, settings).unwrap();
    let warmup = 50;
    let run = RunSettings::default()
        .with_chains(2)
        .with_iterations(warmup, draws)
        .with_seed(11)
        .with_parallel(false)
        .with_store(Store::states::<4>([0, n]));
    let start = std::time::Instant::now();
    let post = run_particle_gibbs(&pg, &run).unwrap();
    let secs = start.elapsed().as_secs_f64() / (2 * (warmup + draws)) as f64;
    let min_ess = |k: usize| {
        (0..4)
            .map(|c| post.diagnostics(k, c).unwrap().unwrap().ess_bulk)
            .fold(f64::INFINITY, f64::min)
            / (2 * draws) as f64
    };
    (min_ess(0), min_ess(n), secs)
}

/// `timed`: also assert the per-second comparison (wall time: only in the `#[ignore]`
/// run, never in the default suite on a shared machine, where the load decides it).
fn compare(n: usize, particles: usize, draws: usize, timed: bool) {
    // PGAS alone: the variants below differ in the particle kernel only (the joint path
    // move, the default since the close-pass calibration, is measured last and in
    // `tests/close_pass_calibration.rs`).
    let base = ParticleSettings {
        particles,
        path_move_inflation: None,
        ..ParticleSettings::default()
    };
    let variants = [
        (
            "PGAS alone, bootstrap proposal, smoother x_0 proposal",
            base,
        ),
        (
            "plain PG (no ancestor sampling)",
            ParticleSettings {
                ancestor_sampling: false,
                ..base
            },
        ),
        (
            "PGAS, x_0 from its prior",
            ParticleSettings {
                initial_inflation: None,
                ..base
            },
        ),
        (
            "PGAS, linearised (EKF) proposal",
            ParticleSettings {
                proposal: Proposal::Linearised,
                ..base
            },
        ),
        (
            "PGAS + joint path move (the default)",
            ParticleSettings {
                particles,
                ..ParticleSettings::default()
            },
        ),
    ];
    let results: Vec<_> = variants
        .iter()
        .map(|(label, s)| {
            let r = mixing(*s, n, draws);
            println!(
                "n {n}, N {particles}: {label}: ESS/sweep x_0 {:.3}, x_n {:.3}; {:.2} ms/sweep",
                r.0,
                r.1,
                r.2 * 1e3
            );
            r
        })
        .collect();
    let (default, plain, linearised) = (results[0], results[1], results[3]);
    assert!(default.0 >= 2.0 * plain.0, "{default:?} vs {plain:?}");
    // The bootstrap default is at least as good per second as the EKF-guided proposal.
    if timed {
        assert!(
            default.0 / default.2 >= linearised.0 / linearised.2,
            "{default:?} vs {linearised:?}"
        );
    }
    // The present mixes well (its particles are fresh each sweep).
    assert!(default.1 > 0.1, "{default:?}");
}

/// The fast version: n = 25, 32 particles, 2 x 300 kept sweeps.
#[test]
fn ancestor_sampling_mixes_x0_faster_than_plain_particle_gibbs() {
    compare(25, 32, 300, false);
}

/// The size: `cargo test -p track-mcmc --release --test particle_mixing -- --ignored`.
#[test]
#[ignore]
fn ancestor_sampling_mixes_x0_faster_than_plain_particle_gibbs_at_n_50() {
    compare(50, 64, 400, true);
}
