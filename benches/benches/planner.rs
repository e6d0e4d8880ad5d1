//! Benchmarks of `planner`: the whole plan (seed + hill-climb) and the seed alone for
//! 3 x 6, 10 x 20 and 20 x 30 (drones x horizon), one receding-horizon step, the growth
//! with the scenario count, and the parallel speed-up (1 vs 2 rayon threads).
//!
//! Run: `cargo bench -p benches --bench planner -- --warm-up-time 1 --measurement-time 3`.
//! Targets (issue 7, single core): 3 x 6 whole plan with 1000 scenarios under 20 ms;
//! 20 x 30 whole plan under 1 s. Issue 15 (`planner/no_fly`, row
//! `separated_two_zones`): 3 x 6 with a separation and two zones at most 1.5x the
//! unconstrained plan of the same run; (`planner/separation`) 20 x 30 with a separation
//! under 1 s. Instruction counts of the 3 x 6 cases: `src/bin/plan_count.rs`.

// A bench panics on a broken set-up, which is what it should do.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use benches::planner_setup::{
    binding_pairs, drone, forecast, large_planner, now, ring_starts, starts, target, tiers,
    two_zones, wind_drift,
};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::Vector2;
use planner::{
    Beliefs, EvaluationSettings, HeuristicSeed, Models, Planner, Problem, RecedingHorizon,
    RecedingSettings, SeedAndClimb,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::{ThreadPool, ThreadPoolBuilder};
use track_core::Fix;
use utility::{ClosestDrone, Kernel};

fn pool(threads: usize) -> ThreadPool {
    ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap_or_else(|e| panic!("{e}"))
}

fn bench_plans(c: &mut Criterion) {
    let u = tiers();
    let models = [drone()];
    let one = pool(1);
    let mut group = c.benchmark_group("planner/whole_plan");
    group.sample_size(10);
    for &(nd, t, n) in &[(3usize, 6usize, 1000usize), (10, 20, 200), (20, 30, 200)] {
        let f = forecast(t);
        let s = starts(nd);
        let problem = Problem::new(&models, &s, &f, t, &u)
            .and_then(|p| {
                p.with_evaluation(EvaluationSettings {
                    scenarios: n,
                    drone_noise: true,
                })
            })
            .unwrap_or_else(|e| panic!("{e}"));
        let planner = if nd == 3 {
            SeedAndClimb::default()
        } else {
            large_planner(nd, t)
        };
        let id = format!("{nd}x{t}/N{n}");
        // "1thread", then the same plan restricted to the baseline instruction set
        // (SSE2): the speed-up of the AVX2 dispatch, measured in the same run.
        for (name, baseline_only) in [("1thread", false), ("1thread_baseline_isa", true)] {
            utility::simd::set_baseline_only(baseline_only);
            group.bench_function(BenchmarkId::new(name, &id), |b| {
                b.iter(|| {
                    one.install(|| {
                        let mut rng = ChaCha8Rng::seed_from_u64(1);
                        black_box(
                            planner
                                .plan(&problem, &mut rng)
                                .unwrap_or_else(|e| panic!("{e}")),
                        )
                    })
                })
            });
        }
        utility::simd::set_baseline_only(false);
        let seed = HeuristicSeed {
            settings: planner.seed,
        };
        group.bench_function(BenchmarkId::new("seed_only_1thread", &id), |b| {
            b.iter(|| {
                one.install(|| {
                    let mut rng = ChaCha8Rng::seed_from_u64(1);
                    black_box(
                        seed.plan(&problem, &mut rng)
                            .unwrap_or_else(|e| panic!("{e}")),
                    )
                })
            })
        });
        let two = pool(2);
        group.bench_function(BenchmarkId::new("2threads", &id), |b| {
            b.iter(|| {
                two.install(|| {
                    let mut rng = ChaCha8Rng::seed_from_u64(1);
                    black_box(
                        planner
                            .plan(&problem, &mut rng)
                            .unwrap_or_else(|e| panic!("{e}")),
                    )
                })
            })
        });
    }
    group.finish();
}

fn bench_scenarios(c: &mut Criterion) {
    let u = tiers();
    let models = [drone()];
    let one = pool(1);
    let mut group = c.benchmark_group("planner/seed_3x6_by_scenarios");
    let f = forecast(6);
    let s = starts(3);
    for &n in &[250usize, 1000, 4000] {
        let problem = Problem::new(&models, &s, &f, 6, &u)
            .and_then(|p| {
                p.with_evaluation(EvaluationSettings {
                    scenarios: n,
                    drone_noise: true,
                })
            })
            .unwrap_or_else(|e| panic!("{e}"));
        group.bench_with_input(BenchmarkId::from_parameter(n), &problem, |b, problem| {
            b.iter(|| {
                one.install(|| {
                    let mut rng = ChaCha8Rng::seed_from_u64(1);
                    black_box(
                        HeuristicSeed::default()
                            .plan(problem, &mut rng)
                            .unwrap_or_else(|e| panic!("{e}")),
                    )
                })
            })
        });
    }
    group.finish();
}

fn bench_receding(c: &mut Criterion) {
    let one = pool(1);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let settings = RecedingSettings {
        target_fix_loss: 0.2,
        drone_fix_loss: 0.2,
        ..RecedingSettings::default()
    };
    let lp = one.install(|| {
        RecedingHorizon::start(
            SeedAndClimb::default(),
            ClosestDrone::new(Kernel::gaussian(20.0).unwrap_or_else(|e| panic!("{e}"))),
            Models {
                target: target(),
                drones: vec![drone()],
            },
            Beliefs {
                target: now(),
                drones: starts(3),
            },
            settings,
            &mut rng,
        )
        .unwrap_or_else(|e| panic!("{e}"))
    });
    let tf = Fix::full(Vector2::new(6.0, 0.5));
    let df: Vec<_> = lp
        .beliefs()
        .drones
        .iter()
        .map(|g| Fix::full(Vector2::new(g.mean[0], g.mean[1] + 1.0)))
        .collect();
    c.bench_function("planner/receding_step_3x6_N1000_1thread", |b| {
        b.iter_batched(
            || (lp.clone(), ChaCha8Rng::seed_from_u64(9)),
            |(mut l, mut r)| {
                one.install(|| {
                    black_box(
                        l.step(&tf, &df, &mut r)
                            .map(|d| d.commands.len())
                            .unwrap_or(0),
                    )
                })
            },
            criterion::BatchSize::LargeInput,
        )
    });
}

/// Issue 18: the 3 x 6 whole plan (N = 1000) and its seed alone (the rendezvous matrix
/// and the seed's sweeps) in a gusty 9 m/s wind, its belief uncertain (the closed loop's
/// case: 2 m/s on the mean wind), against still air, in the same run. Target: at most
/// 1.2x the still-air cost.
fn bench_wind(c: &mut Criterion) {
    let u = tiers();
    let models = [drone()];
    let one = pool(1);
    let (nd, t, n) = (3usize, 6usize, 1000usize);
    let f = forecast(t);
    let s = starts(nd);
    let drift = wind_drift();
    let still = Problem::new(&models, &s, &f, t, &u)
        .and_then(|p| {
            p.with_evaluation(EvaluationSettings {
                scenarios: n,
                drone_noise: true,
            })
        })
        .unwrap_or_else(|e| panic!("{e}"));
    let in_wind = still.with_wind(&drift);
    let planner = SeedAndClimb::default();
    let seed = HeuristicSeed {
        settings: planner.seed,
    };
    let mut group = c.benchmark_group("planner/wind_3x6_N1000_1thread");
    group.sample_size(10);
    for (name, problem) in [("still_air", &still), ("wind", &in_wind)] {
        group.bench_function(BenchmarkId::new("whole_plan", name), |b| {
            b.iter(|| {
                one.install(|| {
                    let mut rng = ChaCha8Rng::seed_from_u64(1);
                    black_box(
                        planner
                            .plan(problem, &mut rng)
                            .unwrap_or_else(|e| panic!("{e}")),
                    )
                })
            })
        });
        group.bench_function(BenchmarkId::new("seed_only", name), |b| {
            b.iter(|| {
                one.install(|| {
                    let mut rng = ChaCha8Rng::seed_from_u64(1);
                    black_box(
                        seed.plan(problem, &mut rng)
                            .unwrap_or_else(|e| panic!("{e}")),
                    )
                })
            })
        });
    }
    group.finish();
}

/// Issue 15: the 3 x 6 whole plan (N = 1000, 1 thread) with two no-fly zones (a wall
/// between the near drone and the others, an L between the middle and the far drone,
/// both crossed by the unconstrained plan's paths) against the same plan without zones,
/// in the same run; with a separation of 10 m alone and with the zones (the issue's
/// target: "the 3x6 plan with separation and two zones at most 1.5x the unconstrained
/// plan in the same run").
fn bench_no_fly(c: &mut Criterion) {
    let u = tiers();
    let models = [drone()];
    let one = pool(1);
    let (t, nd) = (6, 3);
    let f = forecast(t);
    let s = starts(nd);
    let zones = two_zones();
    let base = Problem::new(&models, &s, &f, t, &u)
        .and_then(|p| {
            p.with_evaluation(EvaluationSettings {
                scenarios: 1000,
                drone_noise: true,
            })
        })
        .unwrap_or_else(|e| panic!("{e}"));
    let zoned = base.with_no_fly(&zones).unwrap_or_else(|e| panic!("{e}"));
    // The target case: separation (10 m) and the two zones together; and the
    // separation alone, in the same run.
    let both = zoned
        .with_separation(10.0)
        .unwrap_or_else(|e| panic!("{e}"));
    let separated = base.with_separation(10.0).unwrap_or_else(|e| panic!("{e}"));
    let planner = SeedAndClimb::default();
    let mut group = c.benchmark_group("planner/no_fly");
    group.sample_size(10);
    for (name, problem) in [
        ("unconstrained", &base),
        ("two_zones", &zoned),
        ("separated", &separated),
        ("separated_two_zones", &both),
    ] {
        group.bench_function(BenchmarkId::new(name, "3x6/N1000/1thread"), |b| {
            b.iter(|| {
                one.install(|| {
                    let mut rng = ChaCha8Rng::seed_from_u64(1);
                    black_box(
                        planner
                            .plan(problem, &mut rng)
                            .unwrap_or_else(|e| panic!("{e}")),
                    )
                })
            })
        });
    }
    group.finish();
}

/// Issue 15: the whole plan with a separation between drones against the unconstrained
/// plan, in the same run (target: 3 x 6 at most 1.5x, together with no-fly zones; 20 x
/// 30 with separation under 1 s on one core; 20 x 30 from the spiral `ring_starts` with
/// a separation of 10 m, where it binds).
fn bench_separation(c: &mut Criterion) {
    let u = tiers();
    let models = [drone()];
    let one = pool(1);
    let mut group = c.benchmark_group("planner/separation");
    group.sample_size(10);
    for &(nd, t, n) in &[(3usize, 6usize, 1000usize), (20, 30, 200)] {
        let f = forecast(t);
        // 20 x 30: the spiral of `ring_starts`, which admits a separation that binds
        // (the scattered starts have a pair 3.06 m apart: only 2.5 m fitted, barely
        // binding).
        let s = if nd == 3 { starts(nd) } else { ring_starts(nd) };
        let free = Problem::new(&models, &s, &f, t, &u)
            .and_then(|p| {
                p.with_evaluation(EvaluationSettings {
                    scenarios: n,
                    drone_noise: true,
                })
            })
            .unwrap_or_else(|e| panic!("{e}"));
        let metres = 10.0;
        let separated = free
            .with_separation(metres)
            .unwrap_or_else(|e| panic!("{e}"));
        let planner = if nd == 3 {
            SeedAndClimb::default()
        } else {
            large_planner(nd, t)
        };
        let id = format!("{nd}x{t}/N{n}");
        // Where the separation binds in the plan timed (printed once, outside the timing).
        let plan = one
            .install(|| planner.plan(&separated, &mut ChaCha8Rng::seed_from_u64(1)))
            .unwrap_or_else(|e| panic!("{e}"));
        let (binding, near, least) = binding_pairs(&separated, &plan, metres);
        eprintln!(
            "{id}: separation {metres} m binds (within 1 %) for {binding} of {} pairs, \
             {near} within 5 % (closest approach {least:.3} m)",
            nd * (nd - 1) / 2
        );
        for (name, problem) in [("unconstrained", &free), ("separated", &separated)] {
            group.bench_function(BenchmarkId::new(name, &id), |b| {
                b.iter(|| {
                    one.install(|| {
                        let mut rng = ChaCha8Rng::seed_from_u64(1);
                        black_box(
                            planner
                                .plan(problem, &mut rng)
                                .unwrap_or_else(|e| panic!("{e}")),
                        )
                    })
                })
            });
        }
    }
    group.finish();
}

criterion_group!(
    benches,
    bench_plans,
    bench_scenarios,
    bench_receding,
    bench_wind,
    bench_no_fly,
    bench_separation
);
criterion_main!(benches);
