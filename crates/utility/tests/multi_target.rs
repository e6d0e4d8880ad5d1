//! Utilities over several targets (issue 19) against a direct computation: one target
//! is today's utility to the bit; on several, the sum and the worst target match a loop
//! written out by hand over scenarios, steps and targets.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Combine, Discount, Error, Evaluator, Kernel,
    MultiTarget, RadiusTiers, Scenarios, Strategy, TierSettings, Utility,
};

type P = Vector2<f64>;

fn v(x: f64, y: f64) -> P {
    Vector2::new(x, y)
}

/// `count` random target paths of `horizon` steps around `centre` (metres).
fn paths(rng: &mut ChaCha8Rng, count: usize, horizon: usize, centre: P) -> Scenarios<2> {
    let paths: Vec<Vec<P>> = (0..count)
        .map(|_| {
            let start = centre + v(rng.random_range(-40.0..40.0), rng.random_range(-40.0..40.0));
            let vel = v(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
            (1..=horizon).map(|h| start + vel * h as f64).collect()
        })
        .collect();
    Scenarios::from_paths(horizon, &paths).unwrap()
}

/// A strategy of 3 drones over `horizon` steps, flying east from spread starts.
fn drones(horizon: usize) -> Vec<P> {
    (0..horizon)
        .flat_map(|h| {
            let h = h as f64;
            [
                v(5.0 * h, 10.0),
                v(150.0 + 4.0 * h, -30.0),
                v(40.0, 120.0 - 3.0 * h),
            ]
        })
        .collect()
}

/// The three built-in utilities of the paper, boxed.
fn utilities() -> Vec<(&'static str, Box<dyn Utility<2>>)> {
    let k = Kernel::gaussian(40.0).unwrap();
    vec![
        ("closest", Box::new(ClosestDrone::new(k))),
        (
            "tiers",
            Box::new(RadiusTiers::new(k, TierSettings::default()).unwrap()),
        ),
        (
            "area",
            Box::new(AreaSurveillance::new(k, AreaSettings::default()).unwrap()),
        ),
    ]
}

/// The direct computation: for each scenario `s`, `Σ_h γ^h combine_k U(x_{k,s,h},
/// drones_h + ε_{s,h})`, one target at a time through `instantaneous` (no batch, no
/// vectorised kernel).
fn direct(
    sc: &Scenarios<2>,
    u: &dyn Utility<2>,
    combine: Combine,
    strategy: &Strategy<'_, 2>,
    discount: Discount,
) -> Vec<f64> {
    (0..sc.len())
        .map(|s| {
            (0..sc.horizon())
                .map(|h| {
                    let at: Vec<P> = strategy
                        .at(h)
                        .iter()
                        .enumerate()
                        .map(|(j, p)| p + sc.drone_offset(s, h, j))
                        .collect();
                    let per: Vec<f64> = (0..sc.targets())
                        .map(|k| u.instantaneous(&sc.target_of(k, s, h), &at))
                        .collect();
                    let c = match combine {
                        Combine::Sum => per.iter().sum::<f64>(),
                        Combine::Worst => per.iter().copied().fold(f64::INFINITY, f64::min),
                    };
                    discount.weight(h) * c
                })
                .sum()
        })
        .collect()
}

fn three_targets(rng: &mut ChaCha8Rng, n: usize, t: usize) -> Scenarios<2> {
    let first = paths(rng, n, t, v(0.0, 0.0));
    let others = [
        paths(rng, n, t, v(160.0, -20.0)),
        paths(rng, n, t, v(40.0, 130.0)),
    ];
    first
        .with_targets(&others)
        .unwrap()
        .with_gaussian_drone_noise(3, 3.0, rng)
        .unwrap()
}

#[test]
fn one_target_is_the_single_target_utility_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (n, t) = (203, 5); // not a multiple of the 8-lane block
    let sc = paths(&mut rng, n, t, v(20.0, 0.0))
        .with_gaussian_drone_noise(3, 3.0, &mut rng)
        .unwrap();
    assert_eq!(sc.targets(), 1);
    let pos = drones(t);
    let strategy = Strategy::new(&pos, t).unwrap();
    let g = Discount::new(0.9).unwrap();
    for (name, u) in utilities() {
        let mut plain = vec![0.0; n];
        Evaluator::new(&sc)
            .values_into(&u, &strategy, g, &mut plain)
            .unwrap();
        for combine in [Combine::Sum, Combine::Worst] {
            let multi = MultiTarget::new(&u, combine);
            let mut got = vec![0.0; n];
            Evaluator::new(&sc)
                .values_into(&multi, &strategy, g, &mut got)
                .unwrap();
            let same = plain
                .iter()
                .zip(&got)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{name} {combine:?}: one target differs from U");
            let x = sc.target(7, 2);
            assert_eq!(
                multi.instantaneous_over(&[x], strategy.at(2)).to_bits(),
                u.instantaneous(&x, strategy.at(2)).to_bits()
            );
        }
    }
}

#[test]
fn sum_and_worst_over_three_targets_match_the_direct_computation() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (n, t) = (61, 4);
    let sc = three_targets(&mut rng, n, t);
    assert_eq!(sc.targets(), 3);
    let pos = drones(t);
    let strategy = Strategy::new(&pos, t).unwrap();
    let g = Discount::new(0.8).unwrap();
    for (name, u) in utilities() {
        for combine in [Combine::Sum, Combine::Worst] {
            let want = direct(&sc, &u, combine, &strategy, g);
            let multi = MultiTarget::new(&u, combine);
            let mut got = vec![0.0; n];
            Evaluator::new(&sc)
                .values_into(&multi, &strategy, g, &mut got)
                .unwrap();
            for (s, (a, b)) in want.iter().zip(&got).enumerate() {
                // The batch adds the targets' weighted terms one by one: rounding only.
                assert!(
                    (a - b).abs() <= 1e-12 * (1.0 + a.abs()),
                    "{name} {combine:?} scenario {s}: direct {a}, evaluator {b}"
                );
            }
            // The same through `mission_over` along scenario 5's paths, noise aside.
            let paths: Vec<Vec<P>> = (0..3)
                .map(|k| (0..t).map(|h| sc.target_of(k, 5, h)).collect())
                .collect();
            let refs: Vec<&[P]> = paths.iter().map(Vec::as_slice).collect();
            let m = multi.mission_over(&refs, &strategy, g).unwrap();
            let by_hand: f64 = (0..t)
                .map(|h| {
                    let per = (0..3).map(|k| u.instantaneous(&paths[k][h], strategy.at(h)));
                    g.weight(h)
                        * match combine {
                            Combine::Sum => per.sum::<f64>(),
                            Combine::Worst => per.fold(f64::INFINITY, f64::min),
                        }
                })
                .sum();
            assert!((m - by_hand).abs() <= 1e-12 * (1.0 + m.abs()), "{name}");
        }
    }
}

/// Negative controls of the test above: the direct computation tells apart a utility
/// that scores only the first target (today's utility on several targets), and the sum
/// from the worst target.
#[test]
fn direct_computation_rejects_scoring_only_the_first_target() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (n, t) = (61, 4);
    let sc = three_targets(&mut rng, n, t);
    let pos = drones(t);
    let strategy = Strategy::new(&pos, t).unwrap();
    let g = Discount::NONE;
    let u = ClosestDrone::new(Kernel::gaussian(40.0).unwrap());
    let want = direct(&sc, &u, Combine::Sum, &strategy, g);
    let mut first_only = vec![0.0; n];
    Evaluator::new(&sc)
        .values_into(&u, &strategy, g, &mut first_only)
        .unwrap();
    let far = want
        .iter()
        .zip(&first_only)
        .filter(|(a, b)| (*a - *b).abs() > 1e-6)
        .count();
    assert!(
        far > n / 2,
        "only {far} of {n} scenarios tell the wrong variant apart"
    );
    let mut worst = vec![0.0; n];
    Evaluator::new(&sc)
        .values_into(
            &MultiTarget::new(u, Combine::Worst),
            &strategy,
            g,
            &mut worst,
        )
        .unwrap();
    assert!(want.iter().zip(&worst).all(|(s, w)| s >= w));
    assert!(want.iter().zip(&worst).any(|(s, w)| s - w > 1e-3));
}

#[test]
fn hand_made_case_has_the_written_out_values() {
    // Cauchy F(d) = 1 / (1 + (d / 10)^2); one drone at (0, 10).
    let u = ClosestDrone::new(Kernel::cauchy(10.0).unwrap());
    let targets = [v(0.0, 0.0), v(100.0, 0.0), v(0.0, 20.0)];
    let drones = [v(0.0, 10.0)];
    let f = |d2: f64| 1.0 / (1.0 + d2 / 100.0);
    let each = [f(100.0), f(100.0 * 100.0 + 100.0), f(100.0)];
    let sum = MultiTarget::new(u, Combine::Sum).instantaneous_over(&targets, &drones);
    let worst = MultiTarget::new(u, Combine::Worst).instantaneous_over(&targets, &drones);
    assert!((sum - each.iter().sum::<f64>()).abs() < 1e-15);
    assert!((worst - each[1]).abs() < 1e-15);
    // No target: zero for both.
    assert_eq!(
        MultiTarget::new(u, Combine::Sum).instantaneous_over(&[], &drones),
        0.0
    );
    assert_eq!(
        MultiTarget::new(u, Combine::Worst).instantaneous_over(&[], &drones),
        0.0
    );
}

#[test]
fn worst_target_keeps_a_nan_from_any_target() {
    let nan_far = utility::FnMap(|d: f64| if d > 50.0 { f64::NAN } else { 1.0 });
    let u = MultiTarget::new(ClosestDrone::new(nan_far), Combine::Worst);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let sc = paths(&mut rng, 4, 2, v(0.0, 0.0))
        .with_targets(&[paths(&mut rng, 4, 2, v(500.0, 0.0))])
        .unwrap();
    let pos = vec![v(0.0, 0.0); 2];
    let strategy = Strategy::new(&pos, 2).unwrap();
    let err = Evaluator::new(&sc)
        .expected(&u, &strategy, Discount::NONE)
        .unwrap_err();
    assert!(matches!(err, Error::NonFinite { .. }), "{err:?}");
}

#[test]
fn targets_of_another_count_or_horizon_are_rejected() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let a = paths(&mut rng, 10, 3, v(0.0, 0.0));
    let fewer = paths(&mut rng, 9, 3, v(0.0, 0.0));
    let shorter = paths(&mut rng, 10, 2, v(0.0, 0.0));
    assert!(matches!(
        a.clone().with_targets(&[fewer]),
        Err(Error::DimensionMismatch {
            expected: 10,
            found: 9,
            ..
        })
    ));
    assert!(matches!(
        a.clone().with_targets(&[shorter]),
        Err(Error::DimensionMismatch {
            expected: 3,
            found: 2,
            ..
        })
    ));
    let two = a.clone().with_targets(std::slice::from_ref(&a)).unwrap();
    assert!(matches!(
        two.with_targets(&[a]),
        Err(Error::InvalidParameter { .. })
    ));
}
