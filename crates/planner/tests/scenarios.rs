//! The drones' execution noise in the planning scenarios against swarm-dyn's own
//! sampler: the deviation added to a candidate's mean path is the one a noisy rollout of
//! that candidate from the same generator state has.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::LINEAR_SPLIT_ABS;
use common::*;
use nalgebra::{Vector2, Vector4};
use planner::{PlanningScenarios, Problem};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{PlanarDrone, RolloutSampler};
use utility::{ClosestDrone, Kernel};

/// The draw order is documented: `N` whole forecast paths, then per scenario the drones
/// `0 .. Nd` (start deviation, then one process noise per step). Replaying it with
/// `RolloutSampler`s from the drones' real start beliefs under admissible non-zero
/// commands must give, in every scenario, step and drone, the mean path of those
/// commands plus the scenario's offset (the model is linear and the command known).
#[test]
fn a_rollout_sampler_from_the_same_generator_state_reproduces_mean_path_plus_offset() {
    let t = 5;
    let n = 40;
    let f = forecast(t);
    let models = [drone()];
    let mut s = starts(&[20.0, 70.0, 130.0]);
    // Distinct start covariances and a moving drone, so that the start deviation matters.
    for (i, g) in s.iter_mut().enumerate() {
        g.cov *= 1.0 + i as f64;
        g.mean += Vector4::new(0.0, 0.0, 3.0 * i as f64, -1.0);
    }
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let problem = Problem::new(&models, &s, &f, t, &u)
        .unwrap()
        .with_evaluation(evaluation(n))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut replay = rng.clone();
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    assert!(scenarios.has_drone_noise());

    let model = problem.model(0);
    let bound = model.speed_limit().command_bound();
    let commands: Vec<Vec<_>> = (0..3)
        .map(|i| {
            (0..t)
                .map(|k| {
                    let th = 0.7 * (i * t + k) as f64;
                    model
                        .command(Vector2::new(th.cos(), th.sin()) * (0.3 * bound))
                        .unwrap()
                })
                .collect()
        })
        .collect();
    let means: Vec<Vec<Vector2<f64>>> = (0..3)
        .map(|i| {
            let mut p = vec![Vector2::zeros(); t];
            model
                .position_path_into(&s[i].mean, &commands[i], &mut p)
                .unwrap();
            p
        })
        .collect();

    let mut path = vec![Vector4::zeros(); f.horizon()];
    for _ in 0..n {
        f.sample_path_into(&mut replay, &mut path).unwrap();
    }
    let samplers: Vec<_> = s
        .iter()
        .map(|g| RolloutSampler::new(model, g).unwrap())
        .collect();
    let mut states = vec![Vector4::zeros(); t];
    let mut worst: f64 = 0.0;
    for sc in 0..n {
        for (i, sampler) in samplers.iter().enumerate() {
            sampler
                .sample_into(&commands[i], &mut replay, &mut states)
                .unwrap();
            for h in 0..t {
                let noisy = PlanarDrone::position(&states[h]);
                let split = means[i][h] + scenarios.offset(sc, h, i);
                let err = (noisy - split).norm();
                worst = worst.max(err);
                assert!(
                    err <= LINEAR_SPLIT_ABS,
                    "scenario {sc}, step {h}, drone {i}: {noisy} vs {split}"
                );
            }
        }
    }
    // The offsets are real noise, not zeros: the start covariance alone gives >= 1 m.
    let spread: f64 = (0..n)
        .map(|sc| scenarios.offset(sc, t - 1, 2).norm())
        .sum::<f64>()
        / n as f64;
    assert!(spread > 1.0, "mean |offset| {spread} m");
    eprintln!("largest |rollout - (mean + offset)| = {worst:.2e} m");
}
