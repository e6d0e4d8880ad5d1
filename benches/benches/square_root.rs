//! The square-root (array) filter step against the Joseph step on the 4x2 paper model,
//! in one run (issue 14's target: at most 1.5x), and a filter + smoother pass of each.
//!
//! `cargo bench -p benches --bench square_root`

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    CovarianceUpdate, Fix, Gaussian, KalmanFilter, SqrtGaussian, SquareRootFilter, simulate,
};

fn state() -> Gaussian<f64, 4> {
    let a = Matrix4::new(
        3.0, 0.0, 0.0, 0.0, 0.4, 2.5, 0.0, 0.0, 0.3, 0.1, 0.8, 0.0, -0.2, 0.4, 0.1, 0.6,
    );
    Gaussian::new(Vector4::new(10.0, -5.0, 2.0, 1.0), a * a.transpose()).unwrap()
}

fn step(c: &mut Criterion) {
    let structured = benches::paper::model().unwrap();
    let general = structured.clone().without_structure();
    let x = state();
    let xs = SqrtGaussian::from_gaussian(&x).unwrap();
    let fix = Fix::full(Vector2::new(12.0, -4.0));
    let mut g = c.benchmark_group("sqrt_step_4x2");
    let joseph = KalmanFilter::new(&structured);
    g.bench_function("joseph_paper_structure", |b| {
        b.iter(|| joseph.step(black_box(&x), black_box(&fix)))
    });
    let joseph_general = KalmanFilter::new(&general);
    g.bench_function("joseph_general", |b| {
        b.iter(|| joseph_general.step(black_box(&x), black_box(&fix)))
    });
    let sqrt = SquareRootFilter::new(&structured).unwrap();
    g.bench_function("square_root_paper_structure", |b| {
        b.iter(|| sqrt.step(black_box(&xs), black_box(&fix)))
    });
    let sqrt_general = SquareRootFilter::new(&general).unwrap();
    g.bench_function("square_root_general", |b| {
        b.iter(|| sqrt_general.step(black_box(&xs), black_box(&fix)))
    });
    let predicted = sqrt.predict(&xs);
    g.bench_function("square_root_predict_only", |b| {
        b.iter(|| sqrt.predict(black_box(&xs)))
    });
    g.bench_function("square_root_update_only", |b| {
        b.iter(|| sqrt.update(black_box(&predicted), black_box(&fix)))
    });
    g.finish();
}

fn passes(c: &mut Criterion) {
    let model = benches::paper::model().unwrap();
    let prior = state();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let sim = simulate(&&model, &prior, 200, &mut rng).unwrap();
    let mut g = c.benchmark_group("sqrt_filter_rts_pass_200");
    let joseph = KalmanFilter::new(&model);
    g.bench_function("joseph", |b| {
        b.iter(|| {
            let out = joseph.filter(black_box(&prior), &sim.fixes).unwrap();
            joseph.smooth(&out).unwrap()
        })
    });
    let via_enum = KalmanFilter::new(&model).with_covariance_update(CovarianceUpdate::SquareRoot);
    g.bench_function("square_root_via_enum", |b| {
        b.iter(|| {
            let out = via_enum.filter(black_box(&prior), &sim.fixes).unwrap();
            via_enum.smooth(&out).unwrap()
        })
    });
    let sqrt = SquareRootFilter::new(&model).unwrap();
    g.bench_function("square_root", |b| {
        b.iter(|| {
            let out = sqrt.filter(black_box(&prior), &sim.fixes).unwrap();
            sqrt.smooth(&out).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, step, passes);
criterion_main!(benches);
