//! The information utility's per-drone looks (`utility::DroneLooks`, the planner's
//! incremental evaluation) against `InformationUtility::gain_at`, the oracle (itself
//! checked against the brute-force Kalman recursion in `tests/information.rs`): the
//! value of all the looks is `gain_at` bit for bit, the rest summary of every drone but
//! one plus that drone's look equals it to rounding, in the plane (closed form) and in
//! 3-D (Cholesky), with detection probabilities below 1, drones out of range and drones
//! without a sensor. Negative control: a rest summary that still holds the moved drone's
//! old look (a stale cache) fails the same comparison.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;
use utility::{DroneLooks, InformationUtility, MAX_REST_DRONES, Utility};

/// The range-scaled sensor with an anisotropic fix: `σ(d) = σ0 (1 + (d / 60)²)`,
/// `p_detect` inside 120 m, nothing beyond; the drone's 1 m² position variance added.
#[derive(Debug, Clone, Copy)]
struct Sensor {
    p: f64,
}

impl<const D: usize> utility::FixModel<D> for Sensor {
    fn look(&self, drone: &SVector<f64, D>, target: &SVector<f64, D>) -> (f64, SMatrix<f64, D, D>) {
        let d = (target - drone).norm();
        let s = 1.5 * (1.0 + (d / 60.0) * (d / 60.0));
        let mut r = SMatrix::<f64, D, D>::identity() * (s * s + 1.0);
        r[(0, 0)] *= 1.7;
        r[(1, 0)] = 0.4 * s;
        r[(0, 1)] = 0.4 * s;
        (if d <= 120.0 { self.p } else { 0.0 }, r)
    }
}

/// Radar-only covariances of three steps (any symmetric positive definite ones do).
fn covs<const D: usize>() -> Vec<SMatrix<f64, D, D>> {
    (0..3)
        .map(|h| {
            let mut p = SMatrix::<f64, D, D>::identity() * (90.0 + 20.0 * h as f64);
            p[(1, 0)] = 15.0;
            p[(0, 1)] = 15.0;
            p
        })
        .collect()
}

/// Every drone's look, `W` values each.
fn all_looks<const D: usize>(
    u: &InformationUtility<Sensor, D>,
    target: &SVector<f64, D>,
    drones: &[SVector<f64, D>],
) -> Vec<f64> {
    let w = u.look_len();
    let mut out = vec![0.0; w * drones.len()];
    for (j, d) in drones.iter().enumerate() {
        u.look(j, d, target, &mut out[j * w..(j + 1) * w]);
    }
    out
}

/// `value_with(rest(others), look_i)` for every drone `i`, against `gain_at`; with
/// `stale = Some(old)`, the summary keeps drone `i`'s look at `old` (its position before
/// a move) in place of one of the others'. Returns the largest relative gap.
fn worst_gap<const D: usize>(
    u: &InformationUtility<Sensor, D>,
    h: usize,
    target: &SVector<f64, D>,
    drones: &[SVector<f64, D>],
    stale: Option<&SVector<f64, D>>,
) -> f64 {
    let w = u.look_len();
    let exact = u.gain_at(h, target, drones);
    let looks = all_looks(u, target, drones);
    // The value of all the looks is gain_at's arithmetic.
    assert_eq!(u.value(h, &looks).to_bits(), exact.to_bits());
    let nd = drones.len();
    let mut gap: f64 = 0.0;
    for i in 0..nd {
        let mut others: Vec<f64> = (0..nd)
            .filter(|&j| j != i)
            .flat_map(|j| looks[j * w..(j + 1) * w].to_vec())
            .collect();
        if let Some(old) = stale {
            // The moved drone's old look left in the summary, in place of the drone
            // after it (or before it): the cache was not refreshed.
            let mut l = vec![0.0; w];
            u.look(i, old, target, &mut l);
            let slot = if i < nd - 1 { i } else { i - 1 };
            others[slot * w..(slot + 1) * w].copy_from_slice(&l);
        }
        let r = u.rest_len(nd - 1).unwrap();
        let mut rest = vec![0.0; r];
        u.rest(h, &others, &mut rest);
        let v = u.value_with(h, &rest, &looks[i * w..(i + 1) * w]);
        gap = gap.max((v - exact).abs() / (1.0 + exact.abs()));
    }
    gap
}

/// The summary splits the detection subsets by the moved drone and sums them in another
/// order: a few ulps of the `O(10)` nats summed, so 1e-12 relative leaves a factor 100.
const ROUNDING: f64 = 1e-12;

fn point<const D: usize>() -> impl Strategy<Value = SVector<f64, D>> {
    proptest::collection::vec(-150.0..150.0f64, D).prop_map(|v| SVector::from_column_slice(&v))
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 200,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xf7bb504e),
        ..ProptestConfig::default()
    })]

    #[test]
    fn planar_rest_plus_one_look_equals_gain_at(
        drones in proptest::collection::vec(point::<2>(), 1..=MAX_REST_DRONES + 1),
        target in point::<2>(),
        p in proptest::collection::vec(0.0..=1.0f64, 1..4),
        sensors in 1usize..6,
        h in 0usize..3,
    ) {
        // `sensors` < drones: the drones beyond carry none.
        let s = (0..sensors).map(|j| Sensor { p: p[j % p.len()] }).collect();
        let u = InformationUtility::new(&covs::<2>(), s).unwrap();
        prop_assert!(worst_gap(&u, h, &target, &drones, None) <= ROUNDING);
    }

    #[test]
    fn three_d_rest_plus_one_look_equals_gain_at(
        drones in proptest::collection::vec(point::<3>(), 1..=4),
        target in point::<3>(),
        p in 0.2..=1.0f64,
        h in 0usize..3,
    ) {
        let u = InformationUtility::new(&covs::<3>(), vec![Sensor { p }; 4]).unwrap();
        prop_assert!(worst_gap(&u, h, &target, &drones, None) <= ROUNDING);
    }
}

#[test]
fn rest_plus_one_look_rejects_a_stale_summary() {
    let u = InformationUtility::new(&covs::<2>(), vec![Sensor { p: 0.8 }; 3]).unwrap();
    let target = SVector::<f64, 2>::new(5.0, -3.0);
    let drones = [
        SVector::<f64, 2>::new(20.0, 0.0),
        SVector::<f64, 2>::new(-40.0, 30.0),
        SVector::<f64, 2>::new(0.0, 70.0),
    ];
    assert!(worst_gap(&u, 1, &target, &drones, None) <= ROUNDING);
    // Drone i's old look from (60, 40), 60-90 m from the target, left in the summary:
    // off by far more than rounding.
    let old = SVector::<f64, 2>::new(60.0, 40.0);
    let gap = worst_gap(&u, 1, &target, &drones, Some(&old));
    assert!(gap > 1e-3, "gap {gap}");
}

#[test]
fn bad_sensor_output_and_a_step_beyond_the_horizon_are_nan() {
    let bad = |_: &SVector<f64, 2>, _: &SVector<f64, 2>| (1.5, SMatrix::<f64, 2, 2>::identity());
    let u = InformationUtility::new(&covs::<2>(), vec![bad]).unwrap();
    let (x, d) = (
        SVector::<f64, 2>::zeros(),
        [SVector::<f64, 2>::new(1.0, 0.0)],
    );
    let mut l = vec![0.0; u.look_len()];
    u.look(0, &d[0], &x, &mut l);
    assert!(u.value(0, &l).is_nan());
    let good = InformationUtility::new(&covs::<2>(), vec![Sensor { p: 1.0 }]).unwrap();
    good.look(0, &d[0], &x, &mut l);
    assert!(good.value(3, &l).is_nan());
    assert!(good.gain_at(3, &x, &d).is_nan());
    // The utility exposes its looks to the planner.
    assert!(Utility::<2>::looks(&good).is_some());
}
