//! Maximum-likelihood fit of `g`, `q` and `σ` (issue 14): the whole fit (BFGS, gradient,
//! observed information) on n = 200 and 1000 regular fixes, and one exact log-likelihood
//! evaluation (a filter pass) for scale. Target: the fit on n = 1000 under 50 ms.
//!
//! `fit/fit_irregular_lost/1000` and `fit/log_likelihood_irregular_lost/1000`: the same
//! target at irregular times (intervals 0.5 to 2 s, a closed-form discretisation per
//! distinct interval and per evaluation, `track_core::IntervalModels`), every 7th fix
//! lost and every 5th missing its `y2`. `fit/fit_jittered_lost/1000` and
//! `fit/log_likelihood_jittered_lost/1000`: the same at a 1 s period with clock jitter
//! (`benches::paper::jittered_times`: every interval distinct, one closed form per fix).
//!
//! `cargo bench -p benches --bench fit`; the same fits by CPU time (a loaded machine
//! stretches wall time): `cargo run --release -p benches --bin fit_cpu`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{FitSettings, FixTimes, MaximumLikelihood, ViscousParameters, simulate};

fn fit(c: &mut Criterion) {
    // The paper's target (g = 0.1, q = 0.5, σ = 4), fitted from a start off by 2x in
    // each parameter.
    let model = benches::paper::model().unwrap();
    let prior = benches::paper::prior().unwrap();
    let start = ViscousParameters {
        viscosity: 0.2,
        accel_psd: 0.25,
        meas_std: 8.0,
    };
    let mut g = c.benchmark_group("fit");
    g.sample_size(20);
    for n in [200usize, 1000] {
        let mut rng = ChaCha8Rng::seed_from_u64(14);
        let fixes = simulate(&&model, &prior, n, &mut rng).unwrap().fixes;
        let ml =
            MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
        let report = ml.fit(&start, &FitSettings::default()).unwrap();
        eprintln!(
            "fit/{n}: {} iterations, estimate {:?}",
            report.iterations,
            report.parameters().to_array()
        );
        g.bench_with_input(BenchmarkId::new("fit", n), &n, |b, _| {
            b.iter(|| ml.fit(black_box(&start), &FitSettings::default()).unwrap())
        });
        g.bench_with_input(BenchmarkId::new("log_likelihood", n), &n, |b, _| {
            b.iter(|| ml.log_likelihood(black_box(&start)).unwrap())
        });
    }
    let n = 1000;
    let (times, fixes) = benches::paper::irregular_lost_log(n, 14).unwrap();
    let ml = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &prior,
        FixTimes::Timestamped {
            t0: 0.0,
            times: &times,
        },
    )
    .unwrap();
    let report = ml.fit(&start, &FitSettings::default()).unwrap();
    eprintln!(
        "fit_irregular_lost/{n}: {} iterations, estimate {:?}",
        report.iterations,
        report.parameters().to_array()
    );
    g.bench_with_input(BenchmarkId::new("fit_irregular_lost", n), &n, |b, _| {
        b.iter(|| ml.fit(black_box(&start), &FitSettings::default()).unwrap())
    });
    g.bench_with_input(
        BenchmarkId::new("log_likelihood_irregular_lost", n),
        &n,
        |b, _| b.iter(|| ml.log_likelihood(black_box(&start)).unwrap()),
    );
    // Every interval distinct (clock jitter): one closed form per fix, its q-free terms
    // kept for the last three viscosities (`IntervalModels`).
    let (times, fixes) = benches::paper::jittered_lost_log(n, 14).unwrap();
    let ml = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &prior,
        FixTimes::Timestamped {
            t0: 0.0,
            times: &times,
        },
    )
    .unwrap();
    let report = ml.fit(&start, &FitSettings::default()).unwrap();
    eprintln!(
        "fit_jittered_lost/{n}: {} iterations, estimate {:?}",
        report.iterations,
        report.parameters().to_array()
    );
    g.bench_with_input(BenchmarkId::new("fit_jittered_lost", n), &n, |b, _| {
        b.iter(|| ml.fit(black_box(&start), &FitSettings::default()).unwrap())
    });
    g.bench_with_input(
        BenchmarkId::new("log_likelihood_jittered_lost", n),
        &n,
        |b, _| b.iter(|| ml.log_likelihood(black_box(&start)).unwrap()),
    );
    g.finish();
}

criterion_group!(benches, fit);
criterion_main!(benches);
