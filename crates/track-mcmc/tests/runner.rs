//! The runner: reproducibility, parallel = sequential, storage and typed errors.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{paper_model, problem};
use rand::Rng;
use track_mcmc::{
    BlockedGibbs, Error, RunSettings, Sampler, SingleSiteGibbs, Store, run_blocked, run_chains,
    run_single_site,
};

fn settings() -> RunSettings {
    RunSettings::default()
        .with_iterations(50, 200)
        .with_thin(2)
        .with_seed(42)
        .with_forecast(3)
        .with_store(Store::Components(vec![(0, 0), (5, 3), (12, 1)]))
}

#[test]
fn parallel_chains_are_bit_identical_to_sequential_chains() {
    let p = problem(&paper_model(), 12, 1);
    for parallel_first in [true, false] {
        let s = settings().with_parallel(parallel_first);
        let t = settings().with_parallel(!parallel_first);
        assert_eq!(run_blocked(&p, &s).unwrap(), run_blocked(&p, &t).unwrap());
        assert_eq!(
            run_single_site(&p, &s).unwrap(),
            run_single_site(&p, &t).unwrap()
        );
    }
    // And on a pool of one thread against the default pool.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let a = one.install(|| run_single_site(&p, &settings()).unwrap());
    assert_eq!(a, run_single_site(&p, &settings()).unwrap());
}

#[test]
fn seeded_runs_are_reproducible_and_seeds_and_chains_differ() {
    let p = problem(&paper_model(), 12, 2);
    let a = run_single_site(&p, &settings()).unwrap();
    let b = run_single_site(&p, &settings()).unwrap();
    assert_eq!(a, b);
    let c = run_single_site(&p, &settings().with_seed(43)).unwrap();
    assert_ne!(a.means(), c.means());
    let t = a.trace(5, 3).unwrap();
    assert_ne!(t.chains[0], t.chains[1], "chains must use distinct streams");
}

/// The forecast paths come from their own stream per chain: asking for a forecast (of
/// any horizon) leaves the chains' draws unchanged, and the forecast stream is
/// `2^63 + chain` of the same seed.
#[test]
fn forecasts_draw_from_their_own_streams_and_leave_the_chains_unchanged() {
    let p = problem(&paper_model(), 12, 3);
    let without = settings().with_forecast(0);
    for horizon in [1, 4] {
        let with = settings().with_forecast(horizon);
        for (a, b) in [
            (run_blocked(&p, &without), run_blocked(&p, &with)),
            (run_single_site(&p, &without), run_single_site(&p, &with)),
        ] {
            let (a, b) = (a.unwrap(), b.unwrap());
            assert_eq!(a.means(), b.means());
            assert_eq!(a.traces(), b.traces());
            assert_eq!(b.forecast().map(|f| f.horizon()), Some(horizon));
        }
    }
    let s = RunSettings::default().with_seed(9);
    let mut expected = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9);
    expected.set_stream((1 << 63) + 2);
    assert_eq!(s.forecast_rng(2).next_u64(), expected.next_u64());
    assert_ne!(s.forecast_rng(2).next_u64(), s.chain_rng(2).next_u64());
}

#[test]
fn chain_streams_derive_from_one_seed_by_stream_number() {
    let s = RunSettings::default().with_seed(9);
    let mut expected = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9);
    expected.set_stream(3);
    let mut got = s.chain_rng(3);
    assert_eq!(got.next_u64(), expected.next_u64());
    // Value stability: the first draw of chain 0 for seed 9 is pinned.
    let first = RunSettings::default().with_seed(9).chain_rng(0).next_u64();
    let again = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9).next_u64();
    assert_eq!(first, again);
}

#[test]
fn kept_draws_follow_thinning_and_storage_choices() {
    let p = problem(&paper_model(), 12, 3);
    let post = run_blocked(&p, &settings().with_iterations(0, 21).with_thin(4)).unwrap();
    assert_eq!(post.kept(), 5);
    assert_eq!(post.trace(0, 0).unwrap().chains.len(), 4);
    assert!(
        post.trace(0, 0)
            .unwrap()
            .chains
            .iter()
            .all(|c| c.len() == 5)
    );
    assert_eq!(post.forecast().unwrap().ensemble_size(), Some(20));
    assert!(post.trace(1, 0).is_none());

    let none = run_blocked(&p, &settings().with_store(Store::None)).unwrap();
    assert!(none.traces().is_empty());
    assert_eq!(none.means().len(), 13);
    let last = run_blocked(&p, &settings().with_store(Store::LastState)).unwrap();
    assert_eq!(last.traces().len(), 4);
    assert!(last.traces().iter().all(|t| t.k == 12));
    let all = run_blocked(&p, &settings().with_store(Store::All)).unwrap();
    assert_eq!(all.traces().len(), 13 * 4);
    // The summaries do not depend on what is stored.
    assert_eq!(none.means(), all.means());
}

#[test]
fn running_summaries_equal_the_two_pass_mean_and_variance_of_the_draws() {
    let p = problem(&paper_model(), 12, 4);
    let post = run_single_site(&p, &settings().with_store(Store::All)).unwrap();
    for k in [0, 6, 12] {
        for c in 0..4 {
            let t = post.trace(k, c).unwrap();
            let all: Vec<f64> = t.chains.iter().flatten().copied().collect();
            let n = all.len() as f64;
            let m = all.iter().sum::<f64>() / n;
            let v = all.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
            assert!((post.mean(k).unwrap()[c] - m).abs() < 1e-9 * (1.0 + m.abs()));
            assert!((post.variance(k).unwrap()[c] - v).abs() < 1e-9 * (1.0 + v));
        }
    }
}

#[test]
fn bad_settings_are_typed_errors() {
    let p = problem(&paper_model(), 12, 5);
    let cases = [
        (settings().with_chains(0), "chains"),
        (settings().with_iterations(10, 0), "draws"),
        (settings().with_thin(0), "thin"),
    ];
    for (s, name) in cases {
        match run_blocked(&p, &s) {
            Err(Error::InvalidSetting { name: got, .. }) => assert_eq!(got, name),
            other => panic!("{name}: expected InvalidSetting, got {other:?}"),
        }
    }
    assert!(matches!(
        run_single_site(&p, &settings().with_iterations(0, 5).with_thin(6)),
        Err(Error::ThinningLargerThanDraws { thin: 6, draws: 5 })
    ));
    assert!(matches!(
        run_blocked(&p, &settings().with_store(Store::Components(vec![(13, 0)]))),
        Err(Error::TraceOutOfRange { k: 13, n: 12, .. })
    ));
    assert!(matches!(
        run_blocked(&p, &settings().with_store(Store::Components(vec![(3, 4)]))),
        Err(Error::TraceOutOfRange { component: 4, .. })
    ));
    // Diagnostics of too short a trace are a typed error too.
    let post = run_blocked(&p, &settings().with_iterations(0, 3).with_thin(1)).unwrap();
    assert!(matches!(
        post.diagnostics(0, 0),
        Some(Err(Error::BadChains { .. }))
    ));
}

#[test]
fn a_problem_without_fixes_or_with_non_finite_fixes_is_refused() {
    let model = paper_model();
    let prior = common::paper_prior();
    assert!(matches!(
        track_mcmc::StateSpace::new(model.clone(), prior, vec![]),
        Err(Error::Core(track_core::Error::EmptySequence { .. }))
    ));
    let fixes = vec![common::full_fix(1.0, 2.0), common::full_fix(f64::NAN, 0.0)];
    assert!(matches!(
        track_mcmc::StateSpace::new(model, prior, fixes),
        Err(Error::Core(track_core::Error::NonFinite { index: 2, .. }))
    ));
}

/// A sampler built by the caller (here wrapping the blocked one in a box) runs through
/// the same runner; the runner is generic over the `Sampler` trait.
#[test]
fn the_runner_accepts_any_sampler_including_boxed_ones() {
    let p = problem(&paper_model(), 12, 6);
    let proto = BlockedGibbs::new(p.clone()).unwrap();
    let boxed = run_chains(&settings(), |_, _| Ok(Box::new(proto.clone()))).unwrap();
    assert_eq!(boxed, run_blocked(&p, &settings()).unwrap());
    let ss = SingleSiteGibbs::new(p.clone()).unwrap();
    assert_eq!(
        ss.distinct_factors(),
        1 + 4 + 1,
        "prior, interior (full, missing, 2 partial), last"
    );
    let mut s = ss.clone();
    let mut rng = settings().chain_rng(0);
    s.step(&mut rng).unwrap();
    let before = s.path().to_vec();
    let _ = rng.next_u64();
    s.step(&mut rng).unwrap();
    assert_ne!(before, s.path());
}

/// Value stability: the first kept draws of each sampler for a fixed seed are pinned,
/// so a change of the stream derivation or of the draw order is noticed (as rand's
/// value-stability tests do). Relative tolerance 1e-12: the same operations in the same
/// order, only a different compiler's contraction of multiply-adds may move the last bits.
#[test]
fn first_draws_for_a_fixed_seed_are_pinned() {
    let p = problem(&paper_model(), 12, 7);
    let s = RunSettings::default()
        .with_chains(2)
        .with_iterations(3, 2)
        .with_seed(2016)
        .with_store(Store::Components(vec![(12, 0), (0, 3)]));
    let got = [
        run_blocked(&p, &s)
            .unwrap()
            .trace(12, 0)
            .unwrap()
            .chains
            .clone(),
        run_single_site(&p, &s)
            .unwrap()
            .trace(0, 3)
            .unwrap()
            .chains
            .clone(),
    ];
    let pinned: [[[f64; 2]; 2]; 2] = [
        [
            [6.489763815886052, 5.9737293880900415],
            [7.648955307991429, 5.104797808576534],
        ],
        [
            [-0.022101598539797318, -0.8405801054907047],
            [1.0858466560724107, -1.769052602237843],
        ],
    ];
    for (g, p) in got.iter().zip(pinned.iter()) {
        for (gc, pc) in g.iter().zip(p.iter()) {
            for (a, b) in gc.iter().zip(pc.iter()) {
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                    "{a} vs pinned {b}"
                );
            }
        }
    }
}
