//! The batch filter and smoother allocate nothing per step when given their buffers.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use nalgebra::{Matrix2, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, FilterOutput, Gaussian, KalmanFilter, LinearGaussian, Smoothed,
    position_observation, simulate,
};

#[test]
fn filter_and_smoother_over_1e5_steps_allocate_nothing_per_step() {
    let target = ContinuousModel::viscous(0.1, 0.5).unwrap();
    let model = LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 100.0).unwrap();
    let kf = KalmanFilter::new(&model);
    // The counter sees allocations (so the assertions below can fail).
    let probe = allocation_counter::measure(|| {
        std::hint::black_box(vec![0u8; 64]);
    });
    assert!(probe.count_total >= 1);
    // Filtering into fresh, unreserved buffers does allocate (grows per step).
    let sim = simulate(&&model, &prior, 1000, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
    let growing = allocation_counter::measure(|| {
        let mut out = FilterOutput::default();
        kf.filter_into(&prior, &sim.fixes, &mut out).unwrap();
    });
    assert!(growing.count_total > 10);
    let mut counts = vec![];
    for n in [1_000, 100_000] {
        let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let mut out = FilterOutput::with_capacity(n);
        let mut smoothed = Smoothed::with_capacity(n);
        let info = allocation_counter::measure(|| {
            kf.filter_into(&prior, &sim.fixes, &mut out).unwrap();
            kf.smooth_into(&out, &mut smoothed).unwrap();
        });
        assert_eq!(smoothed.states.len(), n + 1);
        counts.push(info.count_total);
    }
    // Nothing at all: the prior (positive definite) is checked by a stack Cholesky factor.
    assert_eq!(counts, [0, 0]);
}
