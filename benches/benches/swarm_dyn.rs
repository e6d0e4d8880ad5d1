//! Benchmarks of `swarm-dyn`: one rendezvous solve, the whole `S_ij` matrix, rollouts.
//!
//! Run: `cargo bench -p benches --bench swarm_dyn -- --warm-up-time 1 --measurement-time 3`.
//! Targets (issue 5): the 3 x 6 matrix under 50 µs, 20 x 30 under 10 ms, single core.

// A bench panics on a broken set-up, which is what it should do.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{
    Command, DroneParams, FollowSettings, PlanarDrone, RendezvousTable, RolloutSampler,
};
use track_core::Gaussian;

fn drone() -> PlanarDrone {
    PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: 0.4,
        vmax: 15.0,
        accel_psd: 0.2,
        fix_std: 2.0,
    })
    .unwrap_or_else(|e| panic!("bench drone: {e}"))
}

/// Drones scattered within 300 m of the origin with random velocities below Vmax; the
/// target path moves at 8 m/s.
fn scenario(nd: usize, t: usize, seed: u64) -> (Vec<Vector4<f64>>, Vec<Vector2<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let starts = (0..nd)
        .map(|_| {
            Vector4::new(
                rng.random_range(-300.0..300.0),
                rng.random_range(-300.0..300.0),
                rng.random_range(-8.0..8.0),
                rng.random_range(-8.0..8.0),
            )
        })
        .collect();
    let points = (1..=t)
        .map(|k| Vector2::new(50.0 + 6.0 * k as f64, -20.0 + 5.0 * k as f64))
        .collect();
    (starts, points)
}

fn bench_solve(c: &mut Criterion) {
    let model = drone();
    let mut group = c.benchmark_group("swarm_dyn/rendezvous_solve");
    let start = Vector4::new(0.0, 0.0, 3.0, -2.0);
    for j in [6usize, 20, 50] {
        // A reachable point at 90% of the reach (some commands saturate) and an
        // unreachable one at twice the reach.
        let free = model.coasting_position(&start, j);
        let r = model.reach_radius(j);
        let mut out = vec![Command::zero(); j];
        for (label, scale) in [("reachable", 0.9), ("unreachable", 2.0)] {
            let p = free + Vector2::new(0.6, 0.8) * (scale * r);
            group.bench_with_input(BenchmarkId::new(label, j), &j, |b, _| {
                b.iter(|| {
                    black_box(model.rendezvous_into(black_box(&start), black_box(&p), &mut out))
                })
            });
        }
    }
    group.finish();
}

fn bench_table(c: &mut Criterion) {
    let model = [drone()];
    let follow = FollowSettings::default();
    let mut group = c.benchmark_group("swarm_dyn/rendezvous_table");
    for (nd, t) in [(3usize, 6usize), (20, 30)] {
        let (starts, points) = scenario(nd, t, 42);
        let mut table = RendezvousTable::new();
        // Fill once so the timed loop refills without allocating.
        table
            .compute_into(&model, &starts, &points, &follow)
            .unwrap_or_else(|e| panic!("table: {e}"));
        group.bench_function(BenchmarkId::from_parameter(format!("{nd}x{t}")), |b| {
            b.iter(|| {
                black_box(table.compute_into(
                    &model,
                    black_box(&starts),
                    black_box(&points),
                    &follow,
                ))
            })
        });
    }
    group.finish();
}

fn bench_rollout(c: &mut Criterion) {
    let model = drone();
    let mut group = c.benchmark_group("swarm_dyn/rollout");
    let start = Vector4::new(0.0, 0.0, 3.0, -2.0);
    let belief = Gaussian {
        mean: start,
        cov: nalgebra::Matrix4::identity(),
    };
    let sampler = RolloutSampler::new(&model, &belief).unwrap_or_else(|e| panic!("sampler: {e}"));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for t in [6usize, 30] {
        let (commands, _) = model
            .rendezvous(&start, &Vector2::new(100.0, 50.0), t)
            .unwrap_or_else(|e| panic!("rendezvous: {e}"));
        let mut positions = vec![Vector2::zeros(); t];
        group.bench_with_input(BenchmarkId::new("mean_positions", t), &t, |b, _| {
            b.iter(|| {
                black_box(model.position_path_into(&start, black_box(&commands), &mut positions))
            })
        });
        let mut path = vec![Vector4::zeros(); t];
        group.bench_with_input(BenchmarkId::new("stochastic_path", t), &t, |b, _| {
            b.iter(|| black_box(sampler.sample_into(black_box(&commands), &mut rng, &mut path)))
        });
        let points: Vec<Vector2<f64>> = (1..=t)
            .map(|k| Vector2::new(6.0 * k as f64, 5.0 * k as f64))
            .collect();
        let mut out = vec![Command::zero(); t];
        let follow = FollowSettings::default();
        group.bench_with_input(BenchmarkId::new("follow", t), &t, |b, _| {
            b.iter(|| {
                black_box(model.follow_into(
                    &start,
                    &Vector2::zeros(),
                    black_box(&points),
                    &follow,
                    &mut out,
                ))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_solve, bench_table, bench_rollout);
criterion_main!(benches);
