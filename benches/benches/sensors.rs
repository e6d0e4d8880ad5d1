//! Benchmarks of issue 16 (drones that see): the information-utility plan and the fused
//! filter step.
//!
//! Run: `cargo bench -p benches --bench sensors -- --warm-up-time 1 --measurement-time 3`.
//! Targets (one core): the whole plan (seed + hill-climb) with the information utility,
//! 3 drones, T = 6, 200 scenarios, under 50 ms; one filter step fusing the radar fix and
//! 3 drone fixes at most 4x one radar-only step.
//!
//! First an interleaved A/B run of the filter steps (as `kf_hand.rs`'s and
//! `nonlinear.rs`'s, `benches::ab`): every round times one pass of `AB_STEPS` steps of
//! each side in a rotated order, `SENSORS_AB_ROUNDS` rounds (31 by default), and prints
//! the median ns per step of each side and the median of the per-round ratios against
//! `radar_only` (the target's ratio is `validated / radar_only`). Sides: `radar_only`
//! (`step`), `fused` (`predict` + `update_fused` with the three `SensorFix`s built
//! before the loop) and `validated` (the same with the three `SensorFix::new` inside
//! the step). `SENSORS_AB_ONLY=1` skips criterion; `SENSORS_AB_SIDES=a,b` runs only
//! the named sides (to count one side's instructions under callgrind: instructions per
//! step = the count's difference between `SENSORS_AB_ROUNDS=3` and `1`, over
//! `2 AB_STEPS` steps).

// A bench panics on a broken set-up, which is what it should do.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Instant;

use benches::sensors_setup::{
    HORIZON, closest, drone, evaluation, forecast, information, now, starts, target,
};
use criterion::Criterion;
use nalgebra::{Matrix2, Vector2};
use planner::{Planner, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::ThreadPoolBuilder;
use track_core::{Fix, FusedStep, Gaussian, KalmanFilter, PaperModel, SensorFix};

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

/// The filter-step inputs: the plan's target and belief, a radar fix and three drone
/// fixes (correlated covariances of 1.5, 4 and 9 m² per axis).
struct StepInputs {
    model: PaperModel,
    state: Gaussian<f64, 4>,
    radar: Fix<f64, 2>,
    fused: FusedStep<f64, 2>,
    raw: Vec<(Vector2<f64>, Matrix2<f64>)>,
}

fn step_inputs() -> StepInputs {
    let radar = Fix::full(Vector2::new(3.0, -1.0));
    let sensors: Vec<SensorFix<f64, 2>> = [(1.0, 2.0, 1.5), (3.5, -2.0, 4.0), (5.0, 1.0, 9.0)]
        .iter()
        .map(|&(x, y, v)| {
            SensorFix::new(Fix::full(Vector2::new(x, y)), Matrix2::new(v, 0.3, 0.3, v)).unwrap()
        })
        .collect();
    let fused = FusedStep::new(radar, sensors);
    let raw = fused
        .sensors
        .iter()
        .map(|s| (*s.fix().value(), *s.cov()))
        .collect();
    StepInputs {
        model: target(),
        state: now(),
        radar,
        fused,
        raw,
    }
}

/// One radar-only step (`predict` + `update`): a posterior entry. Every side passes its
/// whole result through `black_box` (as criterion's `iter` does), so that no part of a
/// step is dropped as unused once inlined.
#[inline(always)]
fn radar_only_step(kf: &KalmanFilter<'_, f64, 4, 2>, inp: &StepInputs) -> f64 {
    let u = black_box(
        kf.step(black_box(&inp.state), black_box(&inp.radar))
            .unwrap(),
    );
    u.posterior.cov[(0, 0)]
}

/// One fused step with the drone fixes built beforehand.
#[inline(always)]
fn fused_step(kf: &KalmanFilter<'_, f64, 4, 2>, inp: &StepInputs) -> f64 {
    let predicted = kf.predict(black_box(&inp.state));
    let u = black_box(kf.update_fused(&predicted, black_box(&inp.fused)).unwrap());
    u.posterior.cov[(0, 0)]
}

/// One fused step with the three drone fixes validated inside it (`SensorFix::new`:
/// finiteness, symmetry, positive definiteness, `R_j⁻¹`), into a step whose vector is
/// reused (no allocation): what a caller that receives raw fixes pays per step.
#[inline(always)]
fn validated_step(
    kf: &KalmanFilter<'_, f64, 4, 2>,
    inp: &StepInputs,
    rebuilt: &mut FusedStep<f64, 2>,
) -> f64 {
    rebuilt.sensors.clear();
    for (v, cov) in black_box(&inp.raw) {
        rebuilt
            .sensors
            .push(SensorFix::new(Fix::full(*v), *cov).unwrap());
    }
    let predicted = kf.predict(black_box(&inp.state));
    let u = black_box(kf.update_fused(&predicted, rebuilt).unwrap());
    u.posterior.cov[(0, 0)]
}

/// Steps per A/B pass.
const AB_STEPS: usize = 20_000;

const AB_SIDES: [&str; 3] = ["radar_only", "fused", "validated"];

fn ab(inp: &StepInputs) {
    let rounds: usize = std::env::var("SENSORS_AB_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(31);
    let only = std::env::var("SENSORS_AB_SIDES").ok();
    let sides: Vec<&str> = AB_SIDES
        .into_iter()
        .filter(|s| {
            only.as_deref()
                .is_none_or(|o| o.split(',').any(|n| n == *s))
        })
        .collect();
    let kf = KalmanFilter::new(&inp.model);
    let mut rebuilt = inp.fused.clone();
    let mut sink = 0.0;
    let mut pass = |name: &str, sink: &mut f64| {
        for _ in 0..AB_STEPS {
            *sink += match name {
                "radar_only" => radar_only_step(&kf, inp),
                "fused" => fused_step(&kf, inp),
                _ => validated_step(&kf, inp, &mut rebuilt),
            };
        }
    };
    // Warm-up.
    for s in &sides {
        pass(s, &mut sink);
    }
    let ns = benches::ab::rounds(sides.len(), rounds, |i| {
        let t0 = Instant::now();
        pass(sides[i], &mut sink);
        t0.elapsed().as_secs_f64() * 1e9 / AB_STEPS as f64
    });
    println!("sensors A/B: {rounds} rounds, ns per step (checksum {sink:.6e})");
    for (i, name) in sides.iter().enumerate() {
        let mut v = ns[i].clone();
        let med = benches::ab::median(&mut v);
        println!(
            "  {name:12} median {med:7.1}  range {:7.1} - {:7.1}  ({AB_STEPS} steps a pass)",
            v[0],
            v[v.len() - 1]
        );
    }
    benches::ab::print_ratios(
        &sides,
        &ns,
        &[("fused", "radar_only"), ("validated", "radar_only")],
    );
}

fn fusion(c: &mut Criterion, inp: &StepInputs) {
    let kf = KalmanFilter::new(&inp.model);
    let mut rebuilt = inp.fused.clone();
    let mut group = c.benchmark_group("sensors_filter_step");
    group.bench_function("radar_only", |b| {
        b.iter(|| {
            black_box(
                kf.step(black_box(&inp.state), black_box(&inp.radar))
                    .unwrap(),
            )
        });
    });
    group.bench_function("radar_plus_3_drone_fixes", |b| {
        b.iter(|| {
            let predicted = kf.predict(black_box(&inp.state));
            black_box(kf.update_fused(&predicted, black_box(&inp.fused)).unwrap())
        });
    });
    // The same step with the three drone fixes validated inside the loop
    // (`SensorFix::new`), into a step whose vector is reused (no allocation): what a
    // caller that receives raw fixes pays per step.
    group.bench_function("radar_plus_3_drone_fixes_validated", |b| {
        b.iter(|| validated_step(&kf, inp, &mut rebuilt));
    });
    group.finish();
}

fn main() {
    let inp = step_inputs();
    if std::env::args().any(|a| a == "--test") {
        // `cargo test --benches` runs this binary with `--test`: one step of each side.
        let kf = KalmanFilter::new(&inp.model);
        let mut rebuilt = inp.fused.clone();
        assert!(radar_only_step(&kf, &inp).is_finite());
        assert_eq!(
            fused_step(&kf, &inp),
            validated_step(&kf, &inp, &mut rebuilt)
        );
        return;
    }
    ab(&inp);
    if std::env::var_os("SENSORS_AB_ONLY").is_none() {
        let mut c = Criterion::default().configure_from_args();
        plans(&mut c);
        fusion(&mut c, &inp);
        c.final_summary();
    }
}
