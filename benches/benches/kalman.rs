//! Kalman filter and RTS smoother: one step of the 4x2 model against the hand-written
//! static Joseph baseline, and whole filter + smoother passes.
//!
//! `cargo bench -p benches --bench kalman`

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use benches::baseline::{self, Model};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{FilterOutput, Fix, Gaussian, KalmanFilter, LinearGaussian, Smoothed, simulate};

fn baseline_of(m: &LinearGaussian<f64, 4, 2>) -> Model {
    Model {
        t: *m.transition(),
        q: *m.process_cov(),
        c: *m.observation(),
        r: *m.obs_cov(),
    }
}

fn state() -> Gaussian<f64, 4> {
    let a = Matrix4::new(
        3.0, 0.0, 0.0, 0.0, 0.4, 2.5, 0.0, 0.0, 0.3, 0.1, 0.8, 0.0, -0.2, 0.4, 0.1, 0.6,
    );
    Gaussian::new(Vector4::new(10.0, -5.0, 2.0, 1.0), a * a.transpose()).unwrap()
}

fn step(c: &mut Criterion) {
    let structured = benches::paper::model().unwrap();
    let general = structured.clone().without_structure();
    let base = baseline_of(&structured);
    let x = state();
    let y = Vector2::new(12.0, -4.0);
    let fix = Fix::full(y);
    let mut g = c.benchmark_group("kf_step_4x2");
    g.bench_function("baseline_static_joseph", |b| {
        b.iter(|| {
            baseline::joseph_step(
                black_box(&base),
                black_box(&x.mean),
                black_box(&x.cov),
                black_box(&y),
            )
        })
    });
    let kf_general = KalmanFilter::new(&general);
    g.bench_function("library_general", |b| {
        b.iter(|| kf_general.step(black_box(&x), black_box(&fix)))
    });
    let kf_paper = KalmanFilter::new(&structured);
    g.bench_function("library_paper_structure", |b| {
        b.iter(|| kf_paper.step(black_box(&x), black_box(&fix)))
    });
    g.finish();

    // One RTS backward step from a realistic (filtered, predicted, next) triple.
    let kf = KalmanFilter::new(&structured);
    let filtered = kf.step(&x, &fix).unwrap().posterior;
    let predicted = kf.predict(&filtered);
    let next = kf
        .update(&predicted, &Fix::full(Vector2::new(14.0, -3.0)))
        .unwrap()
        .posterior;
    let mut g = c.benchmark_group("rts_step_4x2");
    g.bench_function("baseline_static_stable", |b| {
        b.iter(|| {
            baseline::rts_step(
                black_box(&base),
                black_box(&filtered.mean),
                black_box(&filtered.cov),
                black_box(&predicted.mean),
                black_box(&predicted.cov),
                black_box(&next.mean),
                black_box(&next.cov),
            )
        })
    });
    g.bench_function("baseline_static_textbook", |b| {
        b.iter(|| {
            baseline::rts_step_textbook(
                black_box(&base),
                black_box(&filtered.mean),
                black_box(&filtered.cov),
                black_box(&predicted.mean),
                black_box(&predicted.cov),
                black_box(&next.mean),
                black_box(&next.cov),
            )
        })
    });
    g.bench_function("library_general", |b| {
        b.iter(|| {
            kf_general.smooth_step(
                black_box(&filtered),
                black_box(&predicted),
                black_box(&next),
            )
        })
    });
    g.bench_function("library_paper_structure", |b| {
        b.iter(|| {
            kf_paper.smooth_step(
                black_box(&filtered),
                black_box(&predicted),
                black_box(&next),
            )
        })
    });
    g.finish();
}

fn passes(c: &mut Criterion) {
    let model = benches::paper::model().unwrap();
    let kf = KalmanFilter::new(&model);
    let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 100.0).unwrap();
    let mut g = c.benchmark_group("filter_rts_pass");
    g.sample_size(20);
    for n in [1_000usize, 100_000] {
        let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let mut out = FilterOutput::with_capacity(n);
        let mut smoothed = Smoothed::with_capacity(n);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::new("filter", n), &n, |b, _| {
            b.iter(|| {
                kf.filter_into(black_box(&prior), black_box(&sim.fixes), &mut out)
                    .unwrap()
            })
        });
        kf.filter_into(&prior, &sim.fixes, &mut out).unwrap();
        g.bench_with_input(BenchmarkId::new("rts", n), &n, |b, _| {
            b.iter(|| kf.smooth_into(black_box(&out), &mut smoothed).unwrap())
        });
        g.bench_with_input(BenchmarkId::new("filter_plus_rts", n), &n, |b, _| {
            b.iter(|| {
                kf.filter_into(black_box(&prior), black_box(&sim.fixes), &mut out)
                    .unwrap();
                kf.smooth_into(&out, &mut smoothed).unwrap();
            })
        });
    }
    g.finish();
}

criterion_group!(benches, step, passes);
criterion_main!(benches);
