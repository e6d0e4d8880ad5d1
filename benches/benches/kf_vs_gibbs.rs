//! KF versus Gibbs (issue 3): one sweep of each sampler and one Kalman filter + RTS
//! smoother pass, for n = 50, 200 and 1000 fixes of the paper's target.
//!
//! Run: `cargo bench -p benches --bench kf_vs_gibbs -- --warm-up-time 1 --measurement-time 3`
//!
//! - `kf_rts/n`: `filter_into` + `smooth_into` into preallocated outputs;
//! - `blocked_sweep/n`: one FFBS path draw with the backward factors cached (the noise
//!   is known, so they do not change between sweeps);
//! - `blocked_sweep_refreshed/n`: forward filter and backward factors recomputed, then
//!   the draw: what each sweep costs once a Gibbs step changes the noise model;
//! - `single_site_sweep/n`: one systematic scan of the `n + 1` states (throughput in
//!   state updates per second).

// A bench panics on a broken set-up, which is what it should do.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use benches::paper;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{FilterOutput, KalmanFilter, PaperModel, Smoothed, simulate};
use track_mcmc::{BlockedGibbs, Sampler, SingleSiteGibbs, StateSpace};

const SIZES: [usize; 3] = [50, 200, 1000];

fn setup(n: usize) -> (PaperModel, StateSpace<4, 2>) {
    let (model, prior) = (paper::model().unwrap(), paper::prior().unwrap());
    let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(n as u64)).unwrap();
    let problem = StateSpace::new(model.clone(), prior, sim.fixes).unwrap();
    (model, problem)
}

fn kf_vs_gibbs(c: &mut Criterion) {
    let mut g = c.benchmark_group("kf_rts");
    for n in SIZES {
        let (model, problem) = setup(n);
        let kf = KalmanFilter::new(&model);
        let mut out = FilterOutput::with_capacity(n);
        let mut sm = Smoothed::with_capacity(n);
        g.throughput(Throughput::Elements(n as u64 + 1));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                kf.filter_into(problem.prior(), problem.fixes(), &mut out)
                    .unwrap();
                kf.smooth_into(&out, &mut sm).unwrap();
                black_box(&sm);
            })
        });
    }
    g.finish();

    blocked_sweeps(c, "blocked_sweep", 1, false);
    blocked_sweeps(c, "blocked_sweep_refreshed", 2, true);

    let mut g = c.benchmark_group("single_site_sweep");
    for n in SIZES {
        let (_, problem) = setup(n);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut s = SingleSiteGibbs::with_prior_start(problem, &mut rng).unwrap();
        g.throughput(Throughput::Elements(n as u64 + 1));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                s.step(&mut rng).unwrap();
                black_box(s.path());
            })
        });
    }
    g.finish();
}

/// One FFBS draw per iteration, after recomputing the filter and backward factors when
/// `refresh` (a loop-invariant branch, predicted for free next to a sweep).
fn blocked_sweeps(c: &mut Criterion, group: &str, seed: u64, refresh: bool) {
    let mut g = c.benchmark_group(group);
    for n in SIZES {
        let (_, problem) = setup(n);
        let mut s = BlockedGibbs::new(problem).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        g.throughput(Throughput::Elements(n as u64 + 1));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                if refresh {
                    s.refresh().unwrap();
                }
                s.step(&mut rng).unwrap();
                black_box(s.path());
            })
        });
    }
    g.finish();
}

criterion_group!(benches, kf_vs_gibbs);
criterion_main!(benches);
