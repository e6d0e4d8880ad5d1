//! The planner's hot-loop entry points allocate nothing when given their buffers.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a failure is a test failure

mod common;

use common::paper_drone;
use nalgebra::{Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, FollowSettings, RendezvousTable, RolloutSampler};
use track_core::Gaussian;

#[test]
fn rendezvous_follow_rollout_table_refill_and_sigma_radii_allocate_nothing() {
    let drone = paper_drone();
    // The counter sees allocations (so the assertions below can fail).
    let probe = allocation_counter::measure(|| {
        std::hint::black_box(vec![0u8; 64]);
    });
    assert!(probe.count_total >= 1);

    let start = Vector4::new(0.0, 0.0, 3.0, -1.0);
    let points: Vec<Vector2<f64>> = (1..=30)
        .map(|k| Vector2::new(40.0 + 6.0 * k as f64, 5.0 * k as f64))
        .collect();
    let mut cmds = vec![Command::zero(); 30];
    let mut positions = vec![Vector2::zeros(); 30];
    let mut states = vec![Vector4::zeros(); 30];
    let mut covs = vec![nalgebra::Matrix2::zeros(); 30];
    let belief = Gaussian {
        mean: start,
        cov: Matrix4::identity(),
    };
    let sampler = RolloutSampler::new(&drone, &belief).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let models = [drone.clone()];
    let starts = vec![start; 20];
    let follow = FollowSettings::default();
    let mut table = RendezvousTable::new();
    table
        .compute_into(&models, &starts, &points, &follow)
        .unwrap();

    let info = allocation_counter::measure(|| {
        for j in [1, 6, 20, 30] {
            drone
                .rendezvous_into(&start, &points[j - 1], &mut cmds[..j])
                .unwrap();
        }
        drone
            .follow_into(&start, &Vector2::zeros(), &points, &follow, &mut cmds)
            .unwrap();
        drone
            .position_path_into(&start, &cmds, &mut positions)
            .unwrap();
        drone.mean_path_into(&start, &cmds, &mut states).unwrap();
        drone
            .position_covariances_into(&belief.cov, &mut covs)
            .unwrap();
        sampler.sample_into(&cmds, &mut rng, &mut states).unwrap();
        table
            .compute_into(&models, &starts, &points, &follow)
            .unwrap();
        for c in &covs {
            std::hint::black_box(swarm_dyn::one_sigma_radius(c).unwrap());
        }
        let c3 = nalgebra::Matrix3::new(4.0, 1.0, 0.0, 1.0, 3.0, 0.5, 0.0, 0.5, 1.0);
        std::hint::black_box(swarm_dyn::one_sigma_radius(&c3).unwrap());
        let c4 = nalgebra::Matrix4::<f64>::identity() * 2.0 + Matrix4::repeat(0.5);
        std::hint::black_box(swarm_dyn::one_sigma_radius(&c4).unwrap());
    });
    assert_eq!(info.count_total, 0, "{info:?}");
}
