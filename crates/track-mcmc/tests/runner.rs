//! The runner: reproducibility, parallel = sequential, storage and typed errors.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{paper_model, problem, tolerance};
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

/// The pooled mean and sd (`N - 1`) of the draws of every chain, by two passes.
fn two_pass(chains: &[Vec<f64>]) -> (f64, f64) {
    let all: Vec<f64> = chains.iter().flatten().copied().collect();
    let n = all.len() as f64;
    let m = all.iter().sum::<f64>() / n;
    let v = all.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}

/// A plausible wrong pooling: the mean of the chain means and the mean of the chain sds
/// (ignores the spread between chains).
fn mean_of_chain_sds(chains: &[Vec<f64>]) -> (f64, f64) {
    let per: Vec<(f64, f64)> = chains
        .iter()
        .map(|c| two_pass(std::slice::from_ref(c)))
        .collect();
    let k = per.len() as f64;
    (
        per.iter().map(|p| p.0).sum::<f64>() / k,
        per.iter().map(|p| p.1).sum::<f64>() / k,
    )
}

/// The largest relative difference, over every state and component, between the
/// posterior's streamed mean and sd and `reference` of its stored draws (all stored).
fn streamed_error(
    post: &track_mcmc::Posterior<4>,
    reference: fn(&[Vec<f64>]) -> (f64, f64),
) -> f64 {
    let mut worst: f64 = 0.0;
    for t in post.traces() {
        let (m, sd) = reference(&t.chains);
        let scale = m.abs() + sd;
        let streamed_m = post.mean(t.k).unwrap()[t.component];
        let streamed_sd = post.sd(t.k).unwrap()[t.component];
        worst = worst
            .max((streamed_m - m).abs() / scale)
            .max((streamed_sd - sd).abs() / scale);
    }
    worst
}

fn streamed_posteriors() -> Vec<track_mcmc::Posterior<4>> {
    let p = problem(&paper_model(), 15, 6);
    let s = RunSettings::default()
        .with_chains(3)
        .with_iterations(30, 301)
        .with_thin(3)
        .with_seed(8)
        .with_store(Store::All);
    vec![
        run_blocked(&p, &s).unwrap(),
        run_single_site(&p, &s).unwrap(),
    ]
}

/// The means and sds of every state are streamed (nothing stored): they equal the
/// two-pass mean and sd of all stored draws of all chains to 1e-12 relative, for both
/// samplers, with thinning and unequal chain contributions to the pooled spread.
#[test]
fn streamed_means_and_sds_match_the_stored_draws_to_1e_12() {
    for post in streamed_posteriors() {
        assert_eq!(post.traces().len(), 16 * 4);
        let e = streamed_error(&post, two_pass);
        assert!(e <= tolerance::STREAMING_REL, "relative error {e}");
    }
}

/// Negative control of the test above: the same comparison against a wrong pooling (the
/// average of the chains' sds, which ignores the spread of the chain means) fails.
#[test]
fn streamed_means_and_sds_check_rejects_the_average_of_chain_sds() {
    for post in streamed_posteriors() {
        let e = streamed_error(&post, mean_of_chain_sds);
        assert!(e > tolerance::STREAMING_REL, "relative error {e}");
    }
}

/// `Posterior::trace_diagnostics` runs on rayon's pool: on 1 and on 2 threads its
/// results are bit-identical, and equal to the serial `Trace::diagnostics` in order.
#[test]
fn trace_diagnostics_on_one_and_two_threads_are_bit_identical() {
    let p = problem(&paper_model(), 20, 7);
    let post = run_single_site(&p, &settings().with_store(Store::All)).unwrap();
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| post.trace_diagnostics())
    };
    let bits = |d: &[track_mcmc::Result<track_mcmc::Diagnostics>]| -> Vec<[u64; 6]> {
        d.iter()
            .map(|d| {
                let d = d.as_ref().unwrap();
                [d.mean, d.sd, d.rhat, d.ess_bulk, d.ess_tail, d.mcse_mean].map(f64::to_bits)
            })
            .collect()
    };
    let serial: Vec<_> = post.traces().iter().map(|t| t.diagnostics()).collect();
    assert_eq!(bits(&on(1)), bits(&serial));
    assert_eq!(bits(&on(2)), bits(&serial));
}

/// Negative control of the bit-identity check: the diagnostics of the same draws
/// reduced in another order (the chains reversed) differ in the last bits for some
/// trace, so a non-deterministic reduction order would be caught.
#[test]
fn trace_diagnostics_bit_check_rejects_another_reduction_order() {
    let p = problem(&paper_model(), 20, 7);
    let post = run_single_site(&p, &settings().with_store(Store::All)).unwrap();
    let differs = post.traces().iter().any(|t| {
        let mut rev = t.chains.clone();
        rev.reverse();
        let (a, b) = (
            t.diagnostics().unwrap(),
            track_mcmc::Diagnostics::of(&rev).unwrap(),
        );
        a.mean.to_bits() != b.mean.to_bits() || a.sd.to_bits() != b.sd.to_bits()
    });
    assert!(differs);
}

#[test]
fn store_states_keeps_every_component_of_the_chosen_states() {
    assert_eq!(
        Store::states::<2>([3, 0]),
        Store::Components(vec![(3, 0), (3, 1), (0, 0), (0, 1)])
    );
    let p = problem(&paper_model(), 12, 3);
    let post = run_blocked(&p, &settings().with_store(Store::states::<4>([12, 4]))).unwrap();
    assert_eq!(post.traces().len(), 8);
    assert!(post.trace(4, 3).is_some() && post.trace(5, 0).is_none());
}
