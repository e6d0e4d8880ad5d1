//! The expected-utility engine against a brute-force loop over scenarios, its standard
//! errors, common random numbers, and the scenario constructors.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{
    close,
    fixtures::{forecast, strategy_positions, utilities},
    tolerance::{ENGINE_VS_LOOP, EXACT_STATISTICS, FORMULA, MC_Z, MEAN_IDENTITY, SECOND_MOMENTS},
};
use nalgebra::{SVector, Vector2, Vector3, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::Forecast;
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Discount, Edge, Error, Estimate, Evaluator,
    Kernel, Position, RadiusTiers, Scenarios, Strategy, TierSettings, Utility,
};

/// The oracle: for each scenario, rebuild the drones' positions and call `mission`.
fn brute_force<const D: usize>(
    u: &dyn Utility<D>,
    scenarios: &Scenarios<D>,
    positions: &[Position<D>],
    horizon: usize,
    discount: Discount,
) -> Vec<f64> {
    let m = positions.len() / horizon;
    (0..scenarios.len())
        .map(|s| {
            let path: Vec<_> = (0..horizon).map(|h| scenarios.target(s, h)).collect();
            let moved: Vec<_> = (0..horizon * m)
                .map(|i| positions[i] + scenarios.drone_offset(s, i / m, i % m))
                .collect();
            u.mission(&path, &Strategy::new(&moved, horizon).unwrap(), discount)
                .unwrap()
        })
        .collect()
}

#[test]
fn engine_matches_the_per_scenario_mission_loop_with_and_without_noise() {
    let h = 6;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let plain = Scenarios::<2>::from_forecast(&forecast(h), 300, &mut rng).unwrap();
    let noisy = plain
        .clone()
        .with_random_walk_drone_noise(4, 3.0, &mut rng)
        .unwrap();
    let positions = strategy_positions(4, h, 40.0, 0.3);
    let strategy = Strategy::new(&positions, h).unwrap();
    for scenarios in [&plain, &noisy] {
        let mut eval = Evaluator::new(scenarios);
        for u in utilities::<2>() {
            for discount in [Discount::NONE, Discount::new(0.8).unwrap()] {
                let oracle = brute_force(u.as_ref(), scenarios, &positions, h, discount);
                let mut got = vec![0.0; scenarios.len()];
                eval.values_into(u.as_ref(), &strategy, discount, &mut got)
                    .unwrap();
                for (a, b) in got.iter().zip(&oracle) {
                    assert!(close(*a, *b, ENGINE_VS_LOOP), "{a} vs {b}");
                }
                let e = eval.expected(u.as_ref(), &strategy, discount).unwrap();
                let o = Estimate::from_values(&oracle).unwrap();
                assert!(close(e.mean, o.mean, ENGINE_VS_LOOP));
                assert!(close(e.std_error, o.std_error, SECOND_MOMENTS));
                assert!(close(
                    eval.mean(u.as_ref(), &strategy, discount).unwrap(),
                    o.mean,
                    ENGINE_VS_LOOP
                ));
            }
        }
    }
}

#[test]
fn engine_matches_the_loop_in_three_dimensions_and_for_an_empty_drone_set() {
    let h = 4;
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let paths: Vec<Vec<Vector3<f64>>> = (0..50)
        .map(|s| {
            (0..h)
                .map(|k| Vector3::new(k as f64, s as f64 * 0.7, (s % 7) as f64 * 3.0))
                .collect()
        })
        .collect();
    let scenarios = Scenarios::from_paths(h, &paths)
        .unwrap()
        .with_gaussian_drone_noise(3, 2.0, &mut rng)
        .unwrap();
    let positions: Vec<_> = (0..3 * h)
        .map(|i| Vector3::new(i as f64, 10.0, 5.0 * (i % 3) as f64))
        .collect();
    let strategy = Strategy::new(&positions, h).unwrap();
    let mut eval = Evaluator::new(&scenarios);
    for u in utilities::<3>() {
        let oracle = brute_force(u.as_ref(), &scenarios, &positions, h, Discount::NONE);
        let e = eval
            .expected(u.as_ref(), &strategy, Discount::NONE)
            .unwrap();
        assert!(close(
            e.mean,
            Estimate::from_values(&oracle).unwrap().mean,
            ENGINE_VS_LOOP
        ));
    }
    // No drones (scenarios without noise): every built-in utility is 0.
    let bare = Scenarios::from_paths(h, &paths).unwrap();
    let none = Strategy::<3>::new(&[], h).unwrap();
    let mut eval = Evaluator::new(&bare);
    for u in utilities::<3>() {
        let e = eval.expected(u.as_ref(), &none, Discount::NONE).unwrap();
        assert_eq!((e.mean, e.std_error), (0.0, 0.0));
    }
}

#[test]
fn estimate_is_the_sample_mean_with_its_standard_error() {
    let e = Estimate::from_values(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert_eq!(e.mean, 2.5);
    assert!(close(e.std_dev, (5.0f64 / 3.0).sqrt(), EXACT_STATISTICS));
    assert!(close(
        e.std_error,
        (5.0f64 / 3.0).sqrt() / 2.0,
        EXACT_STATISTICS
    ));
    assert_eq!(e.count, 4);
    assert!(matches!(
        Estimate::from_values(&[1.0]),
        Err(Error::Empty { .. })
    ));
}

/// Common random numbers: two nearby strategies are strongly correlated across
/// scenarios, so the paired standard error is far below the unpaired one, and below the
/// spread of the difference of two estimates on independent scenario sets.
#[test]
fn paired_standard_error_is_smaller_than_unpaired_on_correlated_strategies() {
    let h = 6;
    let f = forecast(h);
    let u = RadiusTiers::new(
        Kernel::gaussian(25.0).unwrap(),
        TierSettings {
            edge: Edge::logistic(5.0).unwrap(),
            ..TierSettings::default()
        },
    )
    .unwrap();
    let a = strategy_positions(3, h, 30.0, 0.0);
    let b = strategy_positions(3, h, 33.0, 0.05);
    let (sa, sb) = (Strategy::new(&a, h).unwrap(), Strategy::new(&b, h).unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(2016);
    let n = 1000;
    let common = Scenarios::<2>::from_forecast(&f, n, &mut rng)
        .unwrap()
        .with_random_walk_drone_noise(3, 1.0, &mut rng)
        .unwrap();
    let mut eval = Evaluator::new(&common);
    let p = eval
        .paired_difference(&u, &sa, &sb, Discount::NONE)
        .unwrap();
    // The identity of the paired estimate: the mean difference is the difference of means.
    assert!(close(p.difference.mean, p.a.mean - p.b.mean, MEAN_IDENTITY));
    assert!(p.correlation > 0.9, "correlation {}", p.correlation);
    assert!(p.difference.std_error < 0.5 * p.unpaired_std_error, "{p:?}");
    // Var(a - b) = Var a + Var b - 2 Cov(a, b), the algebra behind it.
    let var_identity =
        p.a.std_dev.powi(2) + p.b.std_dev.powi(2) - 2.0 * p.correlation * p.a.std_dev * p.b.std_dev;
    assert!(close(
        p.difference.std_dev.powi(2),
        var_identity,
        SECOND_MOMENTS
    ));

    // Independent scenario sets: the difference of two estimates has the unpaired error.
    let mut diffs = vec![];
    for rep in 0..40u64 {
        let mut r1 = ChaCha8Rng::seed_from_u64(10_000 + 2 * rep);
        let mut r2 = ChaCha8Rng::seed_from_u64(10_001 + 2 * rep);
        let s1 = Scenarios::<2>::from_forecast(&f, n, &mut r1)
            .unwrap()
            .with_random_walk_drone_noise(3, 1.0, &mut r1)
            .unwrap();
        let s2 = Scenarios::<2>::from_forecast(&f, n, &mut r2)
            .unwrap()
            .with_random_walk_drone_noise(3, 1.0, &mut r2)
            .unwrap();
        let ea = s1.expected(&u, &sa, Discount::NONE).unwrap();
        let eb = s2.expected(&u, &sb, Discount::NONE).unwrap();
        diffs.push(ea.mean - eb.mean);
    }
    let spread = Estimate::from_values(&diffs).unwrap().std_dev;
    // With 40 replicates the sample sd is within a factor 0.7..1.3 of the truth with
    // probability > 0.99 (chi-square with 39 dof: 0.49..1.72 for the variance).
    assert!(
        spread > 0.7 * p.unpaired_std_error && spread < 1.3 * p.unpaired_std_error,
        "{spread} vs {}",
        p.unpaired_std_error
    );
    assert!(p.difference.std_error < 0.5 * spread);
}

#[test]
fn scenario_targets_follow_the_forecast_means() {
    let h = 5;
    let f = forecast(h);
    let n = 4000;
    let s = Scenarios::<2>::from_forecast(&f, n, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
    assert_eq!((s.len(), s.horizon(), s.noisy_drones()), (n, h, None));
    // 10 z-tests (5 steps x 2 components): Bonferroni, MC_Z.
    for (k, g) in f.marginals().iter().enumerate() {
        for c in 0..2 {
            let mean = (0..n).map(|i| s.target(i, k)[c]).sum::<f64>() / n as f64;
            let se = (g.cov[(c, c)] / n as f64).sqrt();
            assert!((mean - g.mean[c]).abs() < MC_Z * se, "step {k} comp {c}");
        }
    }
}

#[test]
fn from_forecast_takes_the_first_components_and_is_reproducible() {
    let path: Vec<Vector4<f64>> = (1..=3)
        .map(|k| Vector4::new(k as f64, -(k as f64), 9.0, 9.0))
        .collect();
    let f = Forecast::from_paths(0, std::slice::from_ref(&path)).unwrap();
    let s = Scenarios::<2>::from_forecast(&f, 2, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
    for i in 0..2 {
        for (k, x) in path.iter().enumerate() {
            assert_eq!(s.target(i, k), Vector2::new(x[0], x[1]));
        }
    }
    let g = forecast(4);
    let a = Scenarios::<2>::from_forecast(&g, 10, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
    let b = Scenarios::<2>::from_forecast(&g, 10, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
    assert_eq!(a, b);
}

#[test]
fn a_state_smaller_than_the_dimension_is_rejected() {
    let f = Forecast::<f64, 2>::from_paths(0, &[vec![SVector::<f64, 2>::zeros(); 3]]).unwrap();
    let r = Scenarios::<3>::from_forecast(&f, 5, &mut ChaCha8Rng::seed_from_u64(1));
    assert_eq!(
        r,
        Err(Error::StateTooSmall {
            state: 2,
            dimension: 3
        })
    );
}

#[test]
fn random_walk_noise_grows_like_the_square_root_of_the_step() {
    let (h, n, sd) = (4, 4000, 2.0);
    let paths = vec![vec![Vector2::zeros(); h]; n];
    let s = Scenarios::from_paths(h, &paths)
        .unwrap()
        .with_random_walk_drone_noise(2, sd, &mut ChaCha8Rng::seed_from_u64(8))
        .unwrap();
    // The sample variance of N(0, v) has relative sd sqrt(2/n) = 0.022; 16 comparisons,
    // Bonferroni z = 4.5: within 10 %.
    for k in 0..h {
        for j in 0..2 {
            for c in 0..2 {
                let var = (0..n)
                    .map(|i| s.drone_offset(i, k, j)[c].powi(2))
                    .sum::<f64>()
                    / n as f64;
                let expected = sd * sd * (k + 1) as f64;
                assert!(
                    (var / expected - 1.0).abs() < MC_Z * (2.0 / n as f64).sqrt(),
                    "{var} vs {expected}"
                );
            }
        }
    }
}

#[test]
fn mismatched_inputs_are_typed_errors() {
    let paths = vec![vec![Vector2::new(0.0, 0.0); 3]; 4];
    assert!(matches!(
        Scenarios::from_paths(3, &paths[..1]),
        Err(Error::Empty { .. })
    ));
    assert!(matches!(
        Scenarios::from_paths(0, &paths),
        Err(Error::Empty { .. })
    ));
    assert!(matches!(
        Scenarios::from_paths(2, &paths),
        Err(Error::DimensionMismatch { .. })
    ));
    let mut bad = paths.clone();
    bad[2][1].x = f64::NAN;
    assert!(matches!(
        Scenarios::from_paths(3, &bad),
        Err(Error::NonFinite { index: 7, .. })
    ));
    let noisy = Scenarios::from_paths(3, &paths)
        .unwrap()
        .with_gaussian_drone_noise(2, 1.0, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    assert!(matches!(
        Scenarios::from_paths(3, &paths)
            .unwrap()
            .with_gaussian_drone_noise(2, -1.0, &mut ChaCha8Rng::seed_from_u64(1)),
        Err(Error::InvalidParameter { .. })
    ));
    let u = ClosestDrone::new(Kernel::default());
    let three = [Vector2::zeros(); 9];
    let wrong_drones = Strategy::new(&three, 3).unwrap();
    let mut eval = Evaluator::new(&noisy);
    assert!(matches!(
        eval.expected(&u, &wrong_drones, Discount::NONE),
        Err(Error::DimensionMismatch {
            expected: 2,
            found: 3,
            ..
        })
    ));
    let six = [Vector2::zeros(); 6];
    let wrong_horizon = Strategy::new(&six, 2).unwrap();
    assert!(matches!(
        eval.expected(&u, &wrong_horizon, Discount::NONE),
        Err(Error::DimensionMismatch {
            expected: 3,
            found: 2,
            ..
        })
    ));
    let ok = Strategy::new(&six, 3).unwrap();
    let mut short = vec![0.0; 3];
    assert!(matches!(
        eval.values_into(&u, &ok, Discount::NONE, &mut short),
        Err(Error::DimensionMismatch { .. })
    ));
    let failing = Scenarios::<2>::from_sampler(3, 2, |s, _| {
        if s == 1 {
            Err(Error::Sampler {
                scenario: s,
                message: "radar log ended".into(),
            })
        } else {
            Ok(())
        }
    });
    assert!(matches!(failing, Err(Error::Sampler { scenario: 1, .. })));
}

#[test]
fn evaluation_is_deterministic_and_independent_of_the_evaluator() {
    let h = 6;
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let s = Scenarios::<2>::from_forecast(&forecast(h), 500, &mut rng)
        .unwrap()
        .with_random_walk_drone_noise(3, 1.0, &mut rng)
        .unwrap();
    let a = strategy_positions(3, h, 30.0, 0.0);
    let b = strategy_positions(3, h, 60.0, 1.0);
    let (sa, sb) = (Strategy::new(&a, h).unwrap(), Strategy::new(&b, h).unwrap());
    for u in utilities::<2>() {
        let mut one = Evaluator::new(&s);
        let mut two = Evaluator::new(&s);
        let first = one.expected(u.as_ref(), &sa, Discount::NONE).unwrap();
        // Another strategy in between must not leak through the reused buffers.
        one.expected(u.as_ref(), &sb, Discount::NONE).unwrap();
        let again = one.expected(u.as_ref(), &sa, Discount::NONE).unwrap();
        let fresh = two.expected(u.as_ref(), &sa, Discount::NONE).unwrap();
        assert_eq!(first.mean.to_bits(), again.mean.to_bits());
        assert_eq!(first.mean.to_bits(), fresh.mean.to_bits());
        assert_eq!(first.std_error.to_bits(), fresh.std_error.to_bits());
    }
}

/// Value stability: the first drone-noise draws of seed 1 are pinned, so a change of the
/// drawing order (which would silently change every seeded experiment) fails here.
#[test]
fn gaussian_drone_noise_of_a_seed_is_stable() {
    let paths = vec![vec![Vector2::zeros(); 2]; 2];
    let s = Scenarios::from_paths(2, &paths)
        .unwrap()
        .with_gaussian_drone_noise(2, 1.0, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let first = s.drone_offset(0, 0, 0);
    let second = s.drone_offset(0, 0, 1);
    // The draws are N(0, 1): pinned values, and in the order step-major, drone, component.
    let pinned = [
        -0.234_847_058_555_920_97,
        -1.410_817_700_610_999_4,
        0.333_028_629_479_271_7,
        -1.126_766_324_374_209_2,
    ];
    assert_eq!([first.x, first.y, second.x, second.y], pinned);
    // The same numbers as drawing N(0, 1) directly from the stream.
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let direct: Vec<f64> = (0..4)
        .map(|_| rand_distr::Distribution::<f64>::sample(&rand_distr::StandardNormal, &mut rng))
        .collect();
    assert_eq!(direct, pinned);
}

#[test]
fn a_nan_utility_value_is_a_typed_error_not_an_estimate() {
    let scenarios =
        Scenarios::<2>::from_forecast(&forecast(3), 50, &mut ChaCha8Rng::seed_from_u64(8)).unwrap();
    let p = strategy_positions(2, 3, 40.0, 0.0);
    let s = Strategy::new(&p, 3).unwrap();
    // A user map that is NaN beyond 30 m (a bug in the user's code, or a 0/0).
    let nan_far = ClosestDrone::new(utility::FnMap(
        |d: f64| if d < 30.0 { 1.0 } else { f64::NAN },
    ));
    let inf = ClosestDrone::new(utility::FnMap(|_: f64| f64::INFINITY));
    let mut eval = Evaluator::new(&scenarios);
    for result in [
        eval.expected(&nan_far, &s, Discount::NONE).map(|e| e.mean),
        eval.mean(&nan_far, &s, Discount::NONE),
        eval.expected(&inf, &s, Discount::NONE).map(|e| e.mean),
        eval.paired_difference(&nan_far, &s, &s, Discount::NONE)
            .map(|p| p.difference.mean),
        eval.values_into(&nan_far, &s, Discount::NONE, &mut vec![0.0; 50])
            .map(|()| 0.0),
        eval.step_values_into(&nan_far, 1, s.at(1), &mut vec![0.0; 50])
            .map(|()| 0.0),
    ] {
        assert!(
            matches!(
                result,
                Err(Error::NonFinite {
                    what: "utility value",
                    ..
                })
            ),
            "{result:?}"
        );
    }
    // The index is the first scenario whose value is not finite.
    let mut values = vec![0.0; 50];
    let err = eval.values_into(&nan_far, &s, Discount::NONE, &mut values);
    let first = values.iter().position(|v| !v.is_finite()).unwrap();
    assert_eq!(
        err,
        Err(Error::NonFinite {
            what: "utility value",
            index: first
        })
    );
    assert_eq!(
        Estimate::from_values(&[1.0, f64::NAN, 2.0]),
        Err(Error::NonFinite {
            what: "utility value",
            index: 1
        })
    );
}

#[test]
fn step_values_are_the_undiscounted_instantaneous_utilities_of_one_step() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let scenarios = Scenarios::<2>::from_forecast(&forecast(4), 40, &mut rng)
        .unwrap()
        .with_gaussian_drone_noise(3, 2.0, &mut rng)
        .unwrap();
    let p = strategy_positions(3, 4, 30.0, 0.3);
    let s = Strategy::new(&p, 4).unwrap();
    let mut eval = Evaluator::new(&scenarios);
    let mut out = vec![0.0; 40];
    for u in utilities::<2>() {
        let mut sum = vec![0.0; 40];
        for h in 0..4 {
            eval.step_values_into(&u, h, s.at(h), &mut out).unwrap();
            for (i, &v) in out.iter().enumerate() {
                let drones: Vec<_> = (0..3)
                    .map(|j| s.at(h)[j] + scenarios.drone_offset(i, h, j))
                    .collect();
                let want = u.instantaneous(&scenarios.target(i, h), &drones);
                assert!(
                    close(v, want, ENGINE_VS_LOOP),
                    "h = {h}, s = {i}: {v} vs {want}"
                );
                sum[i] += 0.9f64.powi(h as i32) * v;
            }
        }
        // The discounted sum of the step values is the mission value.
        let mut mission = vec![0.0; 40];
        eval.values_into(&u, &s, Discount::new(0.9).unwrap(), &mut mission)
            .unwrap();
        for (a, b) in sum.iter().zip(&mission) {
            assert!(close(*a, *b, ENGINE_VS_LOOP));
        }
    }
    // Bad input.
    let u = ClosestDrone::<Kernel>::default();
    assert!(matches!(
        eval.step_values_into(&u, 4, s.at(0), &mut out),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        eval.step_values_into(&u, 0, &s.at(0)[..2], &mut out),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        eval.step_values_into(&u, 0, s.at(0), &mut [0.0; 3]),
        Err(Error::DimensionMismatch { .. })
    ));
    let bad = [
        Vector2::new(0.0, f64::NAN),
        Vector2::zeros(),
        Vector2::zeros(),
    ];
    assert!(matches!(
        eval.step_values_into(&u, 0, &bad, &mut out),
        Err(Error::NonFinite {
            what: "step drone position",
            index: 0
        })
    ));
}

#[test]
fn a_paired_estimate_from_stored_values_equals_the_evaluated_one() {
    let scenarios =
        Scenarios::<2>::from_forecast(&forecast(5), 300, &mut ChaCha8Rng::seed_from_u64(4))
            .unwrap();
    let (pa, pb) = (
        strategy_positions(2, 5, 40.0, 0.0),
        strategy_positions(2, 5, 35.0, 0.2),
    );
    let (a, b) = (
        Strategy::new(&pa, 5).unwrap(),
        Strategy::new(&pb, 5).unwrap(),
    );
    let u = ClosestDrone::new(Kernel::gaussian(30.0).unwrap());
    let mut eval = Evaluator::new(&scenarios);
    let direct = eval.paired_difference(&u, &a, &b, Discount::NONE).unwrap();
    // A planner stores the incumbent's values once and pairs new candidates with them.
    eval.expected(&u, &a, Discount::NONE).unwrap();
    let incumbent = eval.last_values().to_vec();
    eval.expected(&u, &b, Discount::NONE).unwrap();
    let stored = utility::PairedEstimate::from_values(&incumbent, eval.last_values()).unwrap();
    assert_eq!(stored, direct);
    // A hand-computed case: a = (1, 2, 3, 4), b = (1, 1, 2, 2): Δ = (0, 1, 1, 2).
    let p =
        utility::PairedEstimate::from_values(&[1.0, 2.0, 3.0, 4.0], &[1.0, 1.0, 2.0, 2.0]).unwrap();
    assert!(close(p.difference.mean, 1.0, FORMULA));
    assert!(close(p.difference.std_dev, (2.0f64 / 3.0).sqrt(), FORMULA));
    // cov = 4/3, sd_a = sqrt(5/3), sd_b = sqrt(1/3): ρ = 4 / sqrt(5) / 2 = 0.894..
    assert!(close(p.correlation, 2.0 / 5f64.sqrt(), FORMULA));
    assert!(matches!(
        utility::PairedEstimate::from_values(&[1.0, 2.0], &[1.0, 2.0, 3.0]),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        utility::PairedEstimate::from_values(&[1.0], &[1.0]),
        Err(Error::Empty { .. })
    ));
}

#[test]
fn scenarios_from_a_forecast_can_stop_before_its_horizon() {
    let f = forecast(8);
    let full = Scenarios::<2>::from_forecast(&f, 30, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
    let same = Scenarios::<2>::from_forecast_horizon(&f, 8, 30, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    assert_eq!(full, same);
    let short = Scenarios::<2>::from_forecast_horizon(&f, 3, 30, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    assert_eq!((short.len(), short.horizon()), (30, 3));
    for s in 0..30 {
        for h in 0..3 {
            assert_eq!(short.target(s, h), full.target(s, h));
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    assert!(matches!(
        Scenarios::<2>::from_forecast_horizon(&f, 9, 30, &mut rng),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        Scenarios::<2>::from_forecast_horizon(&f, 0, 30, &mut rng),
        Err(Error::Empty { .. })
    ));
}

/// Targets of `n` scenarios spread within 5 m of the origin (one step).
fn targets_near_origin(n: usize) -> Vec<Vec<Vector2<f64>>> {
    (0..n)
        .map(|s| {
            let a = s as f64 * 0.7;
            vec![Vector2::new(5.0 * a.cos(), 5.0 * a.sin()) * (s % 5) as f64 / 4.0]
        })
        .collect()
}

#[test]
fn logistic_counts_of_a_drone_far_from_every_scenario_match_the_scalar_loop_bit_for_bit() {
    // A drone beyond r + 40 w in every scenario takes the far-drone shortcut (constant
    // counts, no sqrt/exp/division); moving one target next to it forces the full path.
    // Either way the engine must reproduce `instantaneous` exactly: with F = 0 and one
    // step the two add the same terms in the same order. The tiers' outer edge is at
    // 100 + 40 * 2 = 180 m, the area's at 200 + 80 = 280 m.
    use utility::FnMap;
    let zero = FnMap(|_: f64| 0.0);
    let soft = Edge::logistic(2.0).unwrap();
    let tiers = RadiusTiers::new(
        zero,
        TierSettings {
            edge: soft,
            ..TierSettings::default()
        },
    )
    .unwrap();
    let area = AreaSurveillance::new(
        zero,
        AreaSettings {
            edge: soft,
            ..AreaSettings::default()
        },
    )
    .unwrap();
    let n = 37; // not a multiple of any block or chunk size
    for (far_everywhere, paths) in [
        (true, targets_near_origin(n)),
        (false, {
            let mut p = targets_near_origin(n);
            p[20][0] = Vector2::new(290.0, 0.0); // 10 m from the drone: in transition
            p
        }),
    ] {
        let scenarios = Scenarios::from_paths(1, &paths).unwrap();
        let drone = [Vector2::new(300.0, 0.0)];
        let strategy = Strategy::new(&drone, 1).unwrap();
        let mut eval = Evaluator::new(&scenarios);
        for u in [&tiers as &dyn Utility<2>, &area] {
            let mut values = vec![0.0; n];
            eval.values_into(u, &strategy, Discount::NONE, &mut values)
                .unwrap();
            for (s, path) in paths.iter().enumerate() {
                let want = u.instantaneous(&path[0], &drone);
                assert_eq!(values[s], want, "far everywhere: {far_everywhere}, s = {s}");
                // The far counts are the logistic ones within the clamp's 4.3e-18 (per
                // count, times the weights of at most 1).
                if (path[0] - drone[0]).norm() > 290.0 {
                    assert!((0.0..2e-17).contains(&values[s]), "{}", values[s]);
                }
            }
        }
    }
}

#[test]
fn far_and_near_drones_together_match_the_mission_loop_with_noise() {
    // Four drones: one beyond the far edges in every scenario (shortcut), one in the
    // transitions, and two crossing the far edge (tiers: 100 + 40 * 1.5 = 160 m, area:
    // 260 m) in some scenarios only (full path), over four steps with execution noise
    // and a discount. The targets are within 10 m of (k, 0) at step k.
    let soft = Edge::logistic(1.5).unwrap();
    let kernel = Kernel::gaussian(40.0).unwrap();
    let utilities: Vec<Box<dyn Utility<2>>> = vec![
        Box::new(
            RadiusTiers::new(
                kernel,
                TierSettings {
                    edge: soft,
                    ..TierSettings::default()
                },
            )
            .unwrap(),
        ),
        Box::new(
            AreaSurveillance::new(
                kernel,
                AreaSettings {
                    edge: soft,
                    ..AreaSettings::default()
                },
            )
            .unwrap(),
        ),
    ];
    let (n, h, m) = (70, 4, 4);
    let paths: Vec<Vec<Vector2<f64>>> = (0..n)
        .map(|s| {
            (0..h)
                .map(|k| Vector2::new(k as f64, 0.0) + targets_near_origin(n)[s][0] * 2.0)
                .collect()
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(61);
    let scenarios = Scenarios::from_paths(h, &paths)
        .unwrap()
        .with_random_walk_drone_noise(m, 1.0, &mut rng)
        .unwrap();
    let drones: Vec<Vector2<f64>> = (0..h)
        .flat_map(|_| {
            [
                Vector2::new(0.0, 500.0),
                Vector2::new(90.0, 0.0),
                Vector2::new(-161.0, 0.0),
                Vector2::new(0.0, -262.0),
            ]
        })
        .collect();
    let strategy = Strategy::new(&drones, h).unwrap();
    let discount = Discount::new(0.9).unwrap();
    let mut eval = Evaluator::new(&scenarios);
    for u in &utilities {
        let mut values = vec![0.0; n];
        eval.values_into(u.as_ref(), &strategy, discount, &mut values)
            .unwrap();
        for (s, path) in paths.iter().enumerate() {
            let noisy: Vec<Vector2<f64>> = (0..h)
                .flat_map(|k| {
                    let drones = &drones;
                    let scenarios = &scenarios;
                    (0..m).map(move |j| drones[k * m + j] + scenarios.drone_offset(s, k, j))
                })
                .collect();
            let want = u
                .mission(path, &Strategy::new(&noisy, h).unwrap(), discount)
                .unwrap();
            assert!(
                close(values[s], want, ENGINE_VS_LOOP),
                "s = {s}: {} vs {want}",
                values[s]
            );
        }
    }
}
