//! Rollouts: the mean path and covariances against dense algebra, and against the Monte
//! Carlo moments of stochastic rollouts within their sampling error.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a failure is a test failure

mod common;

use common::paper_drone;
use common::tolerance::{FEW_FLOPS_ABS, FEW_FLOPS_REL, ONE_ULP, ROLLOUT_REL};
use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use statrs::distribution::{ContinuousCDF, Normal};
use swarm_dyn::{Command, Error, PlanarDrone, RolloutSampler, one_sigma_radius};
use track_core::Gaussian;

fn start_belief() -> Gaussian<f64, 4> {
    let l = Matrix4::new(
        2.0, 0.0, 0.0, 0.0, //
        0.5, 1.5, 0.0, 0.0, //
        0.2, -0.1, 0.8, 0.0, //
        0.0, 0.3, 0.1, 0.6,
    );
    Gaussian::new(Vector4::new(10.0, -20.0, 4.0, 1.0), l * l.transpose()).unwrap()
}

fn some_commands(drone: &PlanarDrone, n: usize) -> Vec<Command<2>> {
    let start = start_belief().mean;
    let (mut c, _) = drone
        .rendezvous(&start, &Vector2::new(80.0, 10.0), n / 2)
        .unwrap();
    while c.len() < n {
        c.push(
            drone
                .clamped_command(Vector2::new(-3.0, 2.0 * c.len() as f64))
                .unwrap(),
        );
    }
    c
}

#[test]
fn rollout_covariance_equals_the_closed_sum() {
    // P_k = E^k P_0 E^kT + Σ_{m<k} E^m Q E^mT, by dense powers.
    let drone = paper_drone();
    let start = start_belief();
    let cmds = some_commands(&drone, 12);
    let r = drone.rollout(&start, &cmds).unwrap();
    let e = drone.transition();
    for k in 1..=12 {
        let mut ek = Matrix4::identity();
        let mut sum = Matrix4::zeros();
        for _ in 0..k {
            sum += ek * drone.process_cov() * ek.transpose();
            ek = e * ek;
        }
        let oracle = ek * start.cov * ek.transpose() + sum;
        assert!((r.at(k).unwrap().cov - oracle).amax() < FEW_FLOPS_REL * oracle.amax());
        let pos = r.position_cov(k).unwrap();
        assert!((pos - oracle.fixed_view::<2, 2>(0, 0)).amax() < FEW_FLOPS_REL * oracle.amax());
    }
    assert_eq!(r.len(), 12);
    assert_eq!(r.at(0), Some(&start));
    assert!(r.at(13).is_none());
}

#[test]
fn one_sigma_radius_is_the_root_of_the_largest_eigenvalue() {
    let c = Matrix2::<f64>::new(5.0, 2.0, 2.0, 2.0);
    let eig = c.symmetric_eigen().eigenvalues;
    let expected = eig.max().sqrt();
    assert!((one_sigma_radius(&c).unwrap() - expected).abs() < FEW_FLOPS_ABS);
    assert!((one_sigma_radius(&(Matrix2::identity() * 9.0)).unwrap() - 3.0).abs() < ONE_ULP);
    let c3 = nalgebra::Matrix3::<f64>::new(4.0, 1.0, 0.0, 1.0, 3.0, 0.5, 0.0, 0.5, 1.0);
    let expected3 = c3.symmetric_eigen().eigenvalues.max().sqrt();
    assert!((one_sigma_radius(&c3).unwrap() - expected3).abs() < FEW_FLOPS_ABS);
}

/// Compares the rollout's mean and covariance at every step with the moments of `n`
/// sampled paths.
///
/// Bounds: a sample mean has standard error sqrt(Σ_ii / n); an entry of the sample
/// covariance of Gaussian draws has variance (Σ_ij² + Σ_ii Σ_jj) / (n - 1) (Wishart
/// moments, Anderson 2003, §3.3). Over `steps` steps there are 4 mean and 10 covariance
/// tests per step; with a family-wise level of 1e-3 split by Bonferroni, each two-sided
/// z-test uses z = Φ⁻¹(1 - 1e-3 / (2 · 14 · steps)) (4.53 for 12 steps: 168 tests at
/// 6.0e-6 each). The means are exactly Gaussian; a sample variance is a scaled
/// χ²(n - 1) with skewness sqrt(8 / (n - 1)) = 0.045 at n = 4000 (an off-diagonal entry
/// is less skewed), whose one-term Edgeworth correction multiplies the upper tail at
/// z = 4.53 by 1.7 and the lower one by 0.3: the two-sided level of each test is
/// unchanged to first order, and at most 1.7 times the nominal one in any case.
fn check_monte_carlo(n: usize, seed: u64) {
    let drone = paper_drone();
    let start = start_belief();
    let steps = 12;
    let cmds = some_commands(&drone, steps);
    let rollout = drone.rollout(&start, &cmds).unwrap();
    let sampler = RolloutSampler::new(&drone, &start).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sum = vec![Vector4::<f64>::zeros(); steps];
    let mut sum_sq = vec![Matrix4::<f64>::zeros(); steps];
    let mut path = vec![Vector4::zeros(); steps];
    // Centre on the model mean to avoid cancellation; the sample mean is removed below.
    for _ in 0..n {
        sampler.sample_into(&cmds, &mut rng, &mut path).unwrap();
        for k in 0..steps {
            let d = path[k] - rollout.states[k].mean;
            sum[k] += d;
            sum_sq[k] += d * d.transpose();
        }
    }
    let tests = 14 * steps;
    let z = Normal::standard().inverse_cdf(1.0 - 1e-3 / (2.0 * tests as f64));
    let nf = n as f64;
    for k in 0..steps {
        let sigma = rollout.states[k].cov;
        let mean_dev = sum[k] / nf;
        let sample_cov = (sum_sq[k] - mean_dev * mean_dev.transpose() * nf) / (nf - 1.0);
        for i in 0..4 {
            let se = (sigma[(i, i)] / nf).sqrt();
            assert!(
                mean_dev[i].abs() <= z * se,
                "step {} mean {i}: {} > {}",
                k + 1,
                mean_dev[i],
                z * se
            );
            for j in i..4 {
                let se =
                    ((sigma[(i, j)].powi(2) + sigma[(i, i)] * sigma[(j, j)]) / (nf - 1.0)).sqrt();
                let dev = sample_cov[(i, j)] - sigma[(i, j)];
                assert!(
                    dev.abs() <= z * se,
                    "step {} cov ({i},{j}): {dev} > {}",
                    k + 1,
                    z * se
                );
            }
        }
    }
}

#[test]
fn rollout_moments_equal_monte_carlo_moments_within_sampling_error() {
    check_monte_carlo(4000, 2024);
}

/// The thorough version: `cargo test -p swarm-dyn --release --test rollout -- --ignored`.
#[test]
#[ignore]
fn rollout_moments_equal_monte_carlo_moments_thorough() {
    for seed in 0..5 {
        check_monte_carlo(200_000, seed);
    }
}

#[test]
fn sampler_is_reproducible_from_a_seed_and_the_mean_path_is_its_noise_free_limit() {
    let drone = paper_drone();
    let start = start_belief();
    let cmds = some_commands(&drone, 8);
    let sampler = RolloutSampler::new(&drone, &start).unwrap();
    let a = sampler
        .sample_paths(&cmds, 3, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let b = sampler
        .sample_paths(&cmds, 3, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    assert_eq!(a, b);
    assert_ne!(a[0], a[1]);
    // A noise-free drone from a known start follows the mean path exactly.
    let quiet = PlanarDrone::new(swarm_dyn::DroneParams {
        accel_psd: 0.0,
        ..*drone.params()
    })
    .unwrap();
    let known = Gaussian {
        mean: start.mean,
        cov: Matrix4::zeros(),
    };
    let s = RolloutSampler::new(&quiet, &known).unwrap();
    let mut path = vec![Vector4::zeros(); 8];
    s.sample_into(&cmds, &mut ChaCha8Rng::seed_from_u64(3), &mut path)
        .unwrap();
    let mut mean = vec![Vector4::zeros(); 8];
    quiet.mean_path_into(&start.mean, &cmds, &mut mean).unwrap();
    for (p, m) in path.iter().zip(&mean) {
        assert!((p - m).amax() < FEW_FLOPS_ABS);
    }
}

#[test]
fn rollout_buffers_of_the_wrong_length_are_typed_errors() {
    let drone = paper_drone();
    let cmds = some_commands(&drone, 4);
    let mut short = vec![Vector2::zeros(); 3];
    assert!(matches!(
        drone.position_path_into(&Vector4::zeros(), &cmds, &mut short),
        Err(Error::DimensionMismatch {
            expected: 4,
            found: 3,
            ..
        })
    ));
    let sampler = RolloutSampler::new(&drone, &start_belief()).unwrap();
    let mut path = vec![Vector4::zeros(); 5];
    assert!(matches!(
        sampler.sample_into(&cmds, &mut ChaCha8Rng::seed_from_u64(0), &mut path),
        Err(Error::DimensionMismatch { .. })
    ));
    let bad = Gaussian {
        mean: Vector4::zeros(),
        cov: -Matrix4::identity(),
    };
    assert!(matches!(drone.rollout(&bad, &cmds), Err(Error::Track(_))));
    let mut covs = vec![Matrix2::zeros(); 3];
    assert!(matches!(
        drone.position_covariances_into(&-Matrix4::identity(), &mut covs),
        Err(Error::Track(_))
    ));
    let mut asym = Matrix4::identity();
    asym[(0, 1)] = 0.5;
    assert!(matches!(
        drone.position_covariances_into(&asym, &mut covs),
        Err(Error::Track(_))
    ));
    // A known start (zero) and a singular positive semi-definite start are accepted.
    assert!(
        drone
            .position_covariances_into(&Matrix4::zeros(), &mut covs)
            .is_ok()
    );
    let singular = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 0.0, 0.0));
    assert!(
        drone
            .position_covariances_into(&singular, &mut covs)
            .is_ok()
    );
}

#[test]
fn sampler_draws_are_stable_in_the_documented_order() {
    // Rebuild the path from a clone of the generator: S standard normals for x_0 (through
    // the start covariance's square root), then S per step for w (through L, L L^T = Q).
    let drone = paper_drone();
    let start = Gaussian::new(
        Vector4::new(10.0, -20.0, 4.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(4.0, 9.0, 1.0, 0.25)),
    )
    .unwrap();
    let start_sqrt = Matrix4::from_diagonal(&Vector4::new(2.0, 3.0, 1.0, 0.5));
    let cmds = some_commands(&drone, 8);
    let sampler = RolloutSampler::new(&drone, &start).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut twin = rng.clone();
    let mut path = vec![Vector4::zeros(); 8];
    sampler.sample_into(&cmds, &mut rng, &mut path).unwrap();
    let l = drone.process_cov_sqrt();
    assert!(
        (l * l.transpose() - drone.process_cov()).amax()
            <= FEW_FLOPS_REL * drone.process_cov().amax()
    );
    let normals = |rng: &mut ChaCha8Rng| Vector4::from_fn(|_, _| StandardNormal.sample(rng));
    let mut x = start.mean + start_sqrt * normals(&mut twin);
    for (c, got) in cmds.iter().zip(&path) {
        x = drone.transition() * x + drone.input_matrix() * c.value() + l * normals(&mut twin);
        assert!(
            (got - x).amax() <= ROLLOUT_REL * (1.0 + x.amax()),
            "{got} vs {x}"
        );
    }
    // Both generators consumed exactly the documented number of draws.
    assert_eq!(
        rand::Rng::next_u64(&mut rng),
        rand::Rng::next_u64(&mut twin)
    );
}

#[test]
fn one_sigma_radius_rejects_non_finite_and_indefinite_covariances() {
    assert!(matches!(
        one_sigma_radius(&Matrix2::new(1.0, 0.0, 0.0, f64::NAN)),
        Err(Error::NonFinite { index: 3, .. })
    ));
    assert!(matches!(
        one_sigma_radius(&nalgebra::Matrix3::from_diagonal_element(f64::INFINITY)),
        Err(Error::NonFinite { index: 0, .. })
    ));
    // Clearly indefinite: eigenvalues 3 and -1.
    for bad in [
        Matrix2::new(1.0, 2.0, 2.0, 1.0),
        Matrix2::new(-1.0, 0.0, 0.0, 4.0),
    ] {
        assert!(matches!(
            one_sigma_radius(&bad),
            Err(Error::Track(
                track_core::Error::NotPositiveSemiDefinite { .. }
            ))
        ));
    }
    let bad3 = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(2.0, -0.5, 1.0));
    assert!(matches!(one_sigma_radius(&bad3), Err(Error::Track(_))));
    let bad1 = nalgebra::Matrix1::new(-1.0);
    assert!(matches!(one_sigma_radius(&bad1), Err(Error::Track(_))));
    // A negative eigenvalue within rounding of a singular covariance is accepted.
    let singular = Matrix2::new(1.0, 1.0, 1.0, 1.0 - 1e-15);
    assert!((one_sigma_radius(&singular).unwrap() - 2f64.sqrt()).abs() < FEW_FLOPS_REL);
    assert_eq!(one_sigma_radius(&Matrix2::zeros()).unwrap(), 0.0);
    assert_eq!(one_sigma_radius(&nalgebra::Matrix3::zeros()).unwrap(), 0.0);
}

proptest::proptest! {
    #![proptest_config(proptest::test_runner::Config {
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x34f2fa83),
        ..proptest::test_runner::Config::default()
    })]

    /// The stack eigenvalue paths (closed form for D = 2, nalgebra's 3x3, Jacobi for
    /// D >= 4) against the dense (heap) symmetric eigen-decomposition of random
    /// covariances L Lᵀ.
    #[test]
    fn one_sigma_radius_matches_dense_eigenvalues_for_two_to_five_dimensions(
        entries in proptest::collection::vec(-3.0f64..3.0, 25),
    ) {
        fn check<const D: usize>(entries: &[f64]) -> Result<(), proptest::test_runner::TestCaseError> {
            let l = nalgebra::SMatrix::<f64, D, D>::from_fn(|i, j| entries[i * 5 + j]);
            let cov = l * l.transpose();
            let dense = nalgebra::DMatrix::from_fn(D, D, |i, j| cov[(i, j)]);
            let lmax = dense.symmetric_eigenvalues().max().max(0.0);
            let ours = one_sigma_radius(&cov).unwrap();
            proptest::prop_assert!((ours - lmax.sqrt()).abs() <= FEW_FLOPS_REL * (1.0 + lmax.sqrt()), "D {}: {} vs {}", D, ours, lmax.sqrt());
            Ok(())
        }
        check::<2>(&entries)?;
        check::<3>(&entries)?;
        check::<4>(&entries)?;
        check::<5>(&entries)?;
    }
}
