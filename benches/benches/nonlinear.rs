//! The nonlinear filters' step (predict + update) on the paper's 4-state model with a
//! range-bearing radar about 300 m away, against the linear Kalman step on the same
//! 4-state model (issue 17: EKF <= 1.5x, UKF <= 3x the linear step).
//!
//! `cargo bench -p benches --bench nonlinear`

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix4, Vector2, Vector4};
use track_core::{
    Fix, Gaussian, Iterations, KalmanFilter, Linearisation, NonlinearFilter, RangeBearing,
    SigmaPoints,
};

fn state() -> Gaussian<f64, 4> {
    let a = Matrix4::new(
        3.0, 0.0, 0.0, 0.0, 0.4, 2.5, 0.0, 0.0, 0.3, 0.1, 0.8, 0.0, -0.2, 0.4, 0.1, 0.6,
    );
    Gaussian::new(Vector4::new(-250.0, 120.0, 2.0, -8.0), a * a.transpose()).unwrap()
}

fn step(c: &mut Criterion) {
    let model = benches::paper::model().unwrap();
    let general = model.clone().without_structure();
    let radar = RangeBearing::new([50.0, -20.0], 5.0, 0.02).unwrap();
    let x = state();
    // A fix near the predicted position (range ~ 330 m, bearing ~ 2.7 rad).
    let linear_fix = Fix::full(Vector2::new(-246.0, 112.0));
    let rb_fix = Fix::full(Vector2::new(330.0, 2.70));
    let mut g = c.benchmark_group("nonlinear_step_4x2");
    let kf = KalmanFilter::new(&model);
    g.bench_function("kalman_paper_structure", |b| {
        b.iter(|| kf.step(black_box(&x), black_box(&linear_fix)))
    });
    let kf_general = KalmanFilter::new(&general);
    g.bench_function("kalman_general", |b| {
        b.iter(|| kf_general.step(black_box(&x), black_box(&linear_fix)))
    });
    for (name, lin) in [
        ("ekf_range_bearing", Linearisation::Extended),
        (
            "iekf_range_bearing",
            Linearisation::Iterated(Iterations::default()),
        ),
        (
            "ukf_range_bearing",
            Linearisation::Unscented(SigmaPoints::default()),
        ),
    ] {
        let f = NonlinearFilter::new(&model, &radar, lin).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| f.step(black_box(&x), black_box(&rb_fix)))
        });
    }
    // Issue 17, session F: the lean steps (no log-likelihood), against the linear lean
    // step on the paper's structure.
    g.bench_function("kalman_paper_structure_lean", |b| {
        b.iter(|| kf.step_lean(black_box(&x), black_box(&linear_fix)))
    });
    for (name, lin) in [
        ("ekf_range_bearing_lean", Linearisation::Extended),
        (
            "ukf_range_bearing_lean",
            Linearisation::Unscented(SigmaPoints::default()),
        ),
    ] {
        let f = NonlinearFilter::new(&model, &radar, lin).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| f.step_lean(black_box(&x), black_box(&rb_fix)))
        });
    }
    g.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
