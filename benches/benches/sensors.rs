//! Benchmarks of issue 16 (drones that see): the information-utility plan and the fused
//! filter step.
//!
//! Run: `cargo bench -p benches --bench sensors -- --warm-up-time 1 --measurement-time 3`.
//! Targets (one core): the whole plan (seed + hill-climb) with the information utility,
//! 3 drones, T = 6, 200 scenarios, under 50 ms; one filter step fusing the radar fix and
//! 3 drone fixes at most 4x one radar-only step.

// A bench panics on a broken set-up, which is what it should do.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use planner::{EvaluationSettings, Planner, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::ThreadPoolBuilder;
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{ContinuousModel, Fix, FusedStep, Gaussian, KalmanFilter, PaperModel, SensorFix};
use utility::{ClosestDrone, InformationUtility, Kernel, radar_only_position_covs};

fn target() -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.05, 0.5).unwrap(), 1.0, 15.0).unwrap()
}

fn now() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(0.0, 0.0, 4.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
    )
    .unwrap()
}

/// The range-scaled sensor (σ0 = 1 m, scale 100 m, p = 0.9 inside 200 m) plus the
/// drone's own 1 m² position variance.
fn sensor(drone: &Vector2<f64>, target: &Vector2<f64>) -> (f64, Matrix2<f64>) {
    let d = (target - drone).norm();
    let s = 1.0 + (d / 100.0) * (d / 100.0);
    (
        if d <= 200.0 { 0.9 } else { 0.0 },
        Matrix2::identity() * (s * s + 1.0),
    )
}

fn plans(c: &mut Criterion) {
    let model = target();
    let kf = KalmanFilter::new(&model);
    let forecast = kf.forecast(&now(), 6).unwrap();
    let covs = radar_only_position_covs(&kf, &now(), 6, true).unwrap();
    let info = InformationUtility::new(&covs, vec![sensor; 3]).unwrap();
    let closest = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let drone = PlanarDrone::new(DroneParams {
        viscosity: 0.5,
        vmax: 25.0,
        ..DroneParams::default()
    })
    .unwrap();
    let starts = [(0.0, -180.0), (40.0, 230.0), (-150.0, 0.0)]
        .map(|(x, y)| Gaussian::new(Vector4::new(x, y, 0.0, 0.0), Matrix4::identity()).unwrap());
    let evaluation = EvaluationSettings {
        scenarios: 200,
        drone_noise: true,
    };
    let pool = ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut group = c.benchmark_group("sensors_plan_3x6_200_one_core");
    let p_info = Problem::new(std::slice::from_ref(&drone), &starts, &forecast, 6, &info)
        .unwrap()
        .with_evaluation(evaluation)
        .unwrap();
    group.bench_function("information", |b| {
        b.iter(|| {
            pool.install(|| {
                let mut rng = ChaCha8Rng::seed_from_u64(3);
                black_box(SeedAndClimb::default().plan(&p_info, &mut rng).unwrap())
            })
        });
    });
    let p_closest = Problem::new(
        std::slice::from_ref(&drone),
        &starts,
        &forecast,
        6,
        &closest,
    )
    .unwrap()
    .with_evaluation(evaluation)
    .unwrap();
    group.bench_function("closest_drone", |b| {
        b.iter(|| {
            pool.install(|| {
                let mut rng = ChaCha8Rng::seed_from_u64(3);
                black_box(SeedAndClimb::default().plan(&p_closest, &mut rng).unwrap())
            })
        });
    });
    group.finish();
}

fn fusion(c: &mut Criterion) {
    let model = target();
    let kf = KalmanFilter::new(&model);
    let state = now();
    let radar = Fix::full(Vector2::new(3.0, -1.0));
    let sensors: Vec<SensorFix<f64, 2>> = [(1.0, 2.0, 1.5), (3.5, -2.0, 4.0), (5.0, 1.0, 9.0)]
        .iter()
        .map(|&(x, y, v)| {
            SensorFix::new(Fix::full(Vector2::new(x, y)), Matrix2::new(v, 0.3, 0.3, v)).unwrap()
        })
        .collect();
    let fused = FusedStep::new(radar, sensors);
    let mut group = c.benchmark_group("sensors_filter_step");
    group.bench_function("radar_only", |b| {
        b.iter(|| black_box(kf.step(black_box(&state), black_box(&radar)).unwrap()));
    });
    group.bench_function("radar_plus_3_drone_fixes", |b| {
        b.iter(|| {
            let predicted = kf.predict(black_box(&state));
            black_box(kf.update_fused(&predicted, black_box(&fused)).unwrap())
        });
    });
    group.finish();
}

criterion_group!(benches, plans, fusion);
criterion_main!(benches);
