//! Benchmarks of `track-multi`: one scan of association (gating, the event likelihoods,
//! then GNN's optimal assignment or JPDA's exact per-cluster enumeration) and one whole
//! tracker step (prediction, association, updates, track management), for 10 targets and
//! 20 false alarms, and the growth with the targets (5, 10, 20, 40) and the clutter (0,
//! 20, 50, 100 false alarms), with the targets spread over 2 km x 2 km or crowded into
//! 400 m x 400 m (larger JPDA clusters).
//!
//! Run: `cargo bench -p benches --bench track_multi -- --warm-up-time 1 --measurement-time 2`.
//! Figures: `docs/benchmarks/track-multi.md`.

// A bench panics on a broken set-up, which is what it should do.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix4, SVector, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, KalmanFilter, LinearGaussian};
use track_multi::{
    DetectionSettings, Hypotheses, JpdaSettings, Method, PredictedMeasurement, TrackRules, Tracker,
    gnn, jpda,
};

fn model() -> LinearGaussian<f64, 4, 2> {
    let motion = ContinuousModel::<f64, 4>::viscous(0.1, 0.5).unwrap();
    LinearGaussian::position_radar(&motion, 1.0, 5.0).unwrap()
}

/// A scan: `n` predicted tracks (a steady-state-like covariance) spread over a square of
/// side `side` metres, their detections (p_detect 0.9) and `clutter` false alarms over
/// 2 km x 2 km.
struct Scan {
    predicted: Vec<Gaussian<f64, 4>>,
    detections: Vec<SVector<f64, 2>>,
    settings: DetectionSettings,
}

fn scan(n: usize, clutter: usize, side: f64, seed: u64) -> Scan {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cov = Matrix4::from_diagonal(&Vector4::new(20.0, 20.0, 2.0, 2.0));
    let predicted: Vec<_> = (0..n)
        .map(|_| {
            let m = Vector4::new(
                rng.random_range(0.0..side),
                rng.random_range(0.0..side),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            Gaussian::new(m, cov).unwrap()
        })
        .collect();
    let mut detections = Vec::new();
    for p in &predicted {
        if rng.random::<f64>() < 0.9 {
            detections.push(Vector2::new(
                p.mean[0] + rng.random_range(-8.0..8.0),
                p.mean[1] + rng.random_range(-8.0..8.0),
            ));
        }
    }
    for _ in 0..clutter {
        detections.push(Vector2::new(
            rng.random_range(0.0..2000.0),
            rng.random_range(0.0..2000.0),
        ));
    }
    Scan {
        predicted,
        detections,
        settings: DetectionSettings {
            p_detect: 0.9,
            clutter_density: (clutter.max(1) as f64) / 4e6,
            gate_probability: 0.99,
        },
    }
}

fn associate(c: &mut Criterion, name: &str, sizes: &[(usize, usize, f64)]) {
    let m = model();
    let mut group = c.benchmark_group(name);
    group.sample_size(30);
    for &(n, clutter, side) in sizes {
        let s = scan(n, clutter, side, 7);
        let id = format!("{n}x{clutter}/{side}m");
        group.bench_with_input(BenchmarkId::new("gnn", &id), &s, |b, s| {
            b.iter(|| {
                let z: Vec<_> = s
                    .predicted
                    .iter()
                    .map(|p| PredictedMeasurement::new(&m, p).unwrap())
                    .collect();
                let h = Hypotheses::new(&z, &s.detections, &s.settings).unwrap();
                black_box(gnn(&h).unwrap())
            });
        });
        group.bench_with_input(BenchmarkId::new("jpda", &id), &s, |b, s| {
            b.iter(|| {
                let z: Vec<_> = s
                    .predicted
                    .iter()
                    .map(|p| PredictedMeasurement::new(&m, p).unwrap())
                    .collect();
                let h = Hypotheses::new(&z, &s.detections, &s.settings).unwrap();
                black_box(jpda(&h, &JpdaSettings::default()).unwrap())
            });
        });
    }
    group.finish();
}

/// One association of 10 targets and 20 false alarms (the case), then the growth.
fn association(c: &mut Criterion) {
    associate(c, "association_10x20", &[(10, 20, 2000.0)]);
    associate(
        c,
        "association_targets",
        &[
            (5, 20, 2000.0),
            (20, 20, 2000.0),
            (40, 20, 2000.0),
            (10, 20, 400.0),
            (20, 20, 400.0),
        ],
    );
    associate(
        c,
        "association_clutter",
        &[(10, 0, 2000.0), (10, 50, 2000.0), (10, 100, 2000.0)],
    );
}

/// A whole tracker step on 10 confirmed tracks and 20 false alarms: the tracker is warmed
/// up on 30 scans of the same scene, then cloned for each timed step.
fn tracker_step(c: &mut Criterion) {
    let m = model();
    let prior = Gaussian::new(
        Vector4::zeros(),
        Matrix4::from_diagonal(&Vector4::new(1e6, 1e6, 4.0, 4.0)),
    )
    .unwrap();
    let s = scan(10, 20, 2000.0, 3);
    let kf = KalmanFilter::new(&m);
    let mut group = c.benchmark_group("tracker_step_10x20");
    group.sample_size(30);
    for (name, method) in [
        ("gnn", Method::Gnn),
        ("jpda", Method::Jpda(JpdaSettings::default())),
    ] {
        let mut tracker =
            Tracker::new(&m, &prior, s.settings, TrackRules::default(), method).unwrap();
        // Targets that stay put (detections at their means), clutter redrawn each scan.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..30 {
            let mut dets: Vec<_> = s
                .predicted
                .iter()
                .map(|p| (kf.predict(p).mean.fixed_rows::<2>(0)).into_owned())
                .collect();
            dets.extend((0..20).map(|_| {
                Vector2::new(rng.random_range(0.0..2000.0), rng.random_range(0.0..2000.0))
            }));
            tracker.step(&dets).unwrap();
        }
        group.bench_function(name, |b| {
            b.iter_batched(
                || tracker.clone(),
                |mut t| black_box(t.step(&s.detections).unwrap()),
                BatchSize::SmallInput,
            );
        });
    }
    group.finish();
}

criterion_group!(benches, association, tracker_step);
criterion_main!(benches);
