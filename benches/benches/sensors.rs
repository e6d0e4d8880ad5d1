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

use benches::sensors_setup::{
    HORIZON, closest, drone, evaluation, forecast, information, now, starts, target,
};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix2, Vector2};
use planner::{Planner, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::ThreadPoolBuilder;
use track_core::{Fix, FusedStep, KalmanFilter, SensorFix};

fn plans(c: &mut Criterion) {
    let forecast = forecast();
    let info = information();
    let closest = closest();
    let drone = drone();
    let starts = starts();
    let evaluation = evaluation();
    let pool = ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut group = c.benchmark_group("sensors_plan_3x6_200_one_core");
    let p_info = Problem::new(
        std::slice::from_ref(&drone),
        &starts,
        &forecast,
        HORIZON,
        &info,
    )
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
        HORIZON,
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
    let raw: Vec<(Vector2<f64>, Matrix2<f64>)> = fused
        .sensors
        .iter()
        .map(|s| (*s.fix().value(), *s.cov()))
        .collect();
    let mut rebuilt = fused.clone();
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
    // The same step with the three drone fixes validated inside the loop
    // (`SensorFix::new`: finiteness, symmetry, the Cholesky factor, `R_j⁻¹`), into a
    // step whose vector is reused (no allocation): what a caller that receives raw
    // fixes pays per step.
    group.bench_function("radar_plus_3_drone_fixes_validated", |b| {
        b.iter(|| {
            rebuilt.sensors.clear();
            for (v, cov) in black_box(&raw) {
                rebuilt
                    .sensors
                    .push(SensorFix::new(Fix::full(*v), *cov).unwrap());
            }
            let predicted = kf.predict(black_box(&state));
            black_box(kf.update_fused(&predicted, &rebuilt).unwrap())
        });
    });
    group.finish();
}

criterion_group!(benches, plans, fusion);
criterion_main!(benches);
