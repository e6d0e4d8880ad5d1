//! Expected utility of one strategy over a fixed scenario set (issue 6).
//!
//! Run: `cargo bench -p benches --bench utility -- --warm-up-time 1 --measurement-time 3`.
//! Targets: 3 drones x 6 steps x 1000 scenarios under 50 us; 20 drones x 30 steps
//! (1000 scenarios) under 5 ms; single core, no allocation per evaluation.

#![allow(clippy::unwrap_used, clippy::expect_used)] // bench set-up on fixed inputs

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use track_core::{Gaussian, KalmanFilter};
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Discount, Edge, Evaluator, Kernel, Position,
    RadiusTiers, Scenarios, Strategy, TierSettings, Utility,
};

/// The paper-like target: viscous motion, radar every second, forecast `horizon` steps.
fn scenarios(horizon: usize, count: usize, noisy_drones: Option<usize>) -> Scenarios<2> {
    let model = benches::paper::model().unwrap();
    let now = Gaussian::new(Vector4::new(0.0, 0.0, 5.0, 2.0), Matrix4::identity() * 9.0).unwrap();
    let forecast = KalmanFilter::new(&model).forecast(&now, horizon).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2016);
    let s = Scenarios::from_forecast(&forecast, count, &mut rng).unwrap();
    match noisy_drones {
        Some(m) => s.with_random_walk_drone_noise(m, 1.0, &mut rng).unwrap(),
        None => s,
    }
}

/// Drones spread on a circle of 80 m, closing in on the forecast mean.
fn strategy(drones: usize, horizon: usize) -> Vec<Position<2>> {
    let mut p = Vec::with_capacity(drones * horizon);
    for h in 0..horizon {
        for j in 0..drones {
            let a = std::f64::consts::TAU * j as f64 / drones as f64;
            let r = 80.0 * (1.0 - h as f64 / horizon as f64) + 10.0;
            let centre = Vector2::new(5.0 * (h + 1) as f64, 2.0 * (h + 1) as f64);
            p.push(centre + Vector2::new(r * a.cos(), r * a.sin()));
        }
    }
    p
}

/// A utility that keeps the trait's provided per-scenario `accumulate`: the scalar
/// baseline the vectorised kernels are compared with.
struct Scalar<U>(U);
impl<U: Utility<2>> Utility<2> for Scalar<U> {
    fn instantaneous(&self, target: &Position<2>, drones: &[Position<2>]) -> f64 {
        self.0.instantaneous(target, drones)
    }
}

fn utilities() -> Vec<(&'static str, Box<dyn Utility<2>>)> {
    let kernel = Kernel::gaussian(30.0).unwrap();
    let tiers = RadiusTiers::new(kernel, TierSettings::default()).unwrap();
    let smooth = RadiusTiers::new(
        kernel,
        TierSettings {
            edge: Edge::logistic(2.0).unwrap(),
            ..TierSettings::default()
        },
    )
    .unwrap();
    vec![
        ("closest_gaussian", Box::new(ClosestDrone::new(kernel))),
        (
            "closest_cauchy",
            Box::new(ClosestDrone::new(Kernel::cauchy(30.0).unwrap())),
        ),
        ("tiers_hard", Box::new(tiers)),
        ("tiers_logistic", Box::new(smooth)),
        (
            "area_hard",
            Box::new(AreaSurveillance::new(kernel, AreaSettings::default()).unwrap()),
        ),
        (
            "area_logistic",
            Box::new(
                AreaSurveillance::new(
                    kernel,
                    AreaSettings {
                        edge: Edge::logistic(2.0).unwrap(),
                        ..AreaSettings::default()
                    },
                )
                .unwrap(),
            ),
        ),
        (
            "closest_gaussian_scalar_baseline",
            Box::new(Scalar(ClosestDrone::new(kernel))),
        ),
        ("tiers_hard_scalar_baseline", Box::new(Scalar(tiers))),
    ]
}

/// The utilities also measured with the wide instruction set turned off.
const BASELINE_ISA: [&str; 4] = [
    "closest_gaussian",
    "tiers_hard",
    "area_hard",
    "tiers_logistic",
];

fn bench_case(c: &mut Criterion, group: &str, drones: usize, horizon: usize, count: usize) {
    let mut g = c.benchmark_group(group);
    for noise in [false, true] {
        let s = scenarios(horizon, count, noise.then_some(drones));
        let positions = strategy(drones, horizon);
        let strat = Strategy::new(&positions, horizon).unwrap();
        let mut eval = Evaluator::new(&s);
        for (name, u) in utilities() {
            let suffix = if noise { "noise" } else { "no_noise" };
            // Then, for some, the same evaluation restricted to the baseline instruction
            // set (SSE2): the speed-up of the AVX2 dispatch, measured in the same run.
            let variants: &[(&str, bool)] = if BASELINE_ISA.contains(&name) {
                &[("", false), ("_baseline_isa", true)]
            } else {
                &[("", false)]
            };
            for &(tag, baseline_only) in variants {
                utility::simd::set_baseline_only(baseline_only);
                let id = format!("{name}{tag}/{suffix}");
                g.bench_function(BenchmarkId::new(id, count), |b| {
                    b.iter(|| {
                        black_box(
                            eval.expected(u.as_ref(), black_box(&strat), Discount::NONE)
                                .unwrap(),
                        )
                    })
                });
            }
            utility::simd::set_baseline_only(false);
        }
    }
    g.finish();
}

fn small(c: &mut Criterion) {
    bench_case(c, "expected_3_drones_6_steps", 3, 6, 1000);
}

fn large(c: &mut Criterion) {
    bench_case(c, "expected_20_drones_30_steps", 20, 30, 1000);
}

fn paired(c: &mut Criterion) {
    let s = scenarios(6, 1000, Some(3));
    let a = strategy(3, 6);
    let b: Vec<_> = a.iter().map(|p| p + Vector2::new(5.0, -5.0)).collect();
    let (a, b) = (Strategy::new(&a, 6).unwrap(), Strategy::new(&b, 6).unwrap());
    let u = ClosestDrone::new(Kernel::gaussian(30.0).unwrap());
    let mut eval = Evaluator::new(&s);
    c.bench_function("paired_difference_3_drones_6_steps/1000", |bch| {
        bch.iter(|| black_box(eval.paired_difference(&u, &a, &b, Discount::NONE).unwrap()))
    });
}

fn scenario_count_sweep(c: &mut Criterion) {
    let mut g = c.benchmark_group("closest_gaussian_3_drones_6_steps_by_scenarios");
    let u = ClosestDrone::new(Kernel::gaussian(30.0).unwrap());
    for count in [100, 1000, 10_000] {
        let s = scenarios(6, count, Some(3));
        let positions = strategy(3, 6);
        let strat = Strategy::new(&positions, 6).unwrap();
        let mut eval = Evaluator::new(&s);
        g.bench_with_input(BenchmarkId::from_parameter(count), &count, |b, _| {
            b.iter(|| black_box(eval.mean(&u, &strat, Discount::NONE).unwrap()))
        });
    }
    g.finish();
}

criterion_group!(benches, small, large, paired, scenario_count_sweep);
criterion_main!(benches);
