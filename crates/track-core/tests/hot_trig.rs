//! Issue 17, session K: the range-bearing radar's sigma-point measurements and the
//! circular mean, rewritten around small-angle polynomials (`src/hot/trig.rs`), against their
//! definitions with libm:
//!
//! - `RangeBearing::measure_around` against `measure` of each point (the oracle:
//!   `atan2(dy, dx)` per point), on sigma-point clouds around random centres, spreads from
//!   a milliradian (the polynomial) to half a radian (libm's fallback), clouds straddling
//!   the ±π cut and the radar behind some points;
//! - `Observation::weighted_mean` against `atan2(Σ w sin θ, Σ w cos θ)` with libm.
//!
//! Negative controls: the comparison rejects a measurement that forgets to wrap the sum
//! into `(-π, π]` (wrong across the cut), and a mean that averages the angles
//! arithmetically (wrong across the cut).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::PI;

use nalgebra::{SVector, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{Observation, RangeBearing, wrap_angle};

/// Rounding of a bearing of magnitude up to π: a few ulps of π.
const BEARING_TOL: f64 = 1e-14;

/// A cloud of 2 S = 8 points around a random centre at 5 m to 5 km from the radar, with
/// a relative spread `spread` (of the range: the bearings spread by about as many radians).
fn cloud(rng: &mut ChaCha8Rng, radar: [f64; 2], spread: f64, near_cut: bool) -> Vec<Vector4<f64>> {
    let range = 10f64.powf(rng.random_range(0.7..3.7));
    let bearing = if near_cut {
        PI - rng.random_range(0.0..spread)
    } else {
        rng.random_range(-PI..PI)
    };
    let centre = Vector4::new(
        radar[0] + range * bearing.cos(),
        radar[1] + range * bearing.sin(),
        rng.random_range(-10.0..10.0),
        rng.random_range(-10.0..10.0),
    );
    (0..8)
        .map(|_| {
            centre
                + Vector4::from_fn(|i, _| {
                    if i < 2 {
                        range * spread * rng.random_range(-1.0..1.0)
                    } else {
                        rng.random_range(-1.0..1.0)
                    }
                })
        })
        .collect()
}

/// The worst bearing difference (wrapped) and whether every range agrees bit for bit,
/// of `points` against `measure` of each.
fn worst_against_measure(
    radar: &RangeBearing<f64>,
    xs: &[Vector4<f64>],
    ys: &[SVector<f64, 2>],
) -> (f64, bool) {
    let mut worst: f64 = 0.0;
    let mut ranges = true;
    for (x, y) in xs.iter().zip(ys) {
        let m = radar.measure(x).unwrap();
        ranges &= m[0] == y[0];
        worst = worst.max(wrap_angle(m[1] - y[1]).abs());
        // Both in (-π, π].
        assert!(y[1] > -PI && y[1] <= PI, "bearing {} outside (-π, π]", y[1]);
    }
    (worst, ranges)
}

#[test]
fn range_bearing_measure_around_equal_measure_to_rounding() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let radar = RangeBearing::new([50.0, -20.0], 5.0, 0.02).unwrap();
    let mut worst: f64 = 0.0;
    for case in 0..4000 {
        let spread = [1e-3, 1e-2, 0.05, 0.5][case % 4];
        let xs = cloud(&mut rng, radar.position(), spread, case % 3 == 0);
        // The first point as the centre, the other seven around it.
        let mut ys = vec![SVector::<f64, 2>::zeros(); xs.len() - 1];
        let y0 = radar.measure_around(&xs[0], &xs[1..], &mut ys).unwrap();
        let (w, ranges) = worst_against_measure(&radar, &xs[1..], &ys);
        assert!(ranges, "case {case}: a range differs");
        // The centre's measurement is measure's, bit for bit.
        assert_eq!(y0, radar.measure(&xs[0]).unwrap());
        worst = worst.max(w);
    }
    assert!(worst <= BEARING_TOL, "worst bearing difference {worst:e}");
}

/// The typed error of `measure` at range zero comes out of `measure_around` too, at the
/// centre or at a point.
#[test]
fn range_bearing_measure_around_report_range_zero() {
    let radar = RangeBearing::new([50.0, -20.0], 5.0, 0.02).unwrap();
    let xs = [
        Vector4::new(60.0, -20.0, 0.0, 0.0),
        Vector4::new(50.0, -20.0, 0.0, 0.0),
    ];
    let expected = format!("{:?}", radar.measure(&xs[1]).unwrap_err());
    let mut ys = [SVector::<f64, 2>::zeros(); 2];
    let e = radar.measure_around(&xs[0], &xs, &mut ys).unwrap_err();
    assert_eq!(format!("{e:?}"), expected);
    let e = radar.measure_around(&xs[1], &xs[..1], &mut ys).unwrap_err();
    assert_eq!(format!("{e:?}"), expected);
}

/// Negative control: the relative evaluation without the final wrap puts bearings of a
/// cloud straddling the cut outside `(-π, π]` by 2π: the bound check above (and any
/// comparison of unwrapped values) catches it. Here: the same comparison on unwrapped
/// values fails for clouds at the cut.
#[test]
fn measure_around_comparison_rejects_a_missing_wrap() {
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    let radar = RangeBearing::new([0.0, 0.0], 5.0, 0.02).unwrap();
    let mut caught = 0;
    for _ in 0..100 {
        let xs = cloud(&mut rng, radar.position(), 0.05, true);
        let (dx0, dy0) = (xs[0][0], xs[0][1]);
        let theta0 = dy0.atan2(dx0);
        let unwrapped: Vec<f64> = xs
            .iter()
            .map(|x| theta0 + (dx0 * x[1] - dy0 * x[0]).atan2(dx0 * x[0] + dy0 * x[1]))
            .collect();
        let worst = xs
            .iter()
            .zip(&unwrapped)
            .map(|(x, &b)| (radar.measure(x).unwrap()[1] - b).abs())
            .fold(0.0, f64::max);
        if worst > BEARING_TOL {
            caught += 1;
        }
    }
    // A cloud within 0.05 rad below π with an 0.05 spread crosses the cut in most cases.
    assert!(caught >= 30, "only {caught} of 100 clouds told apart");
}

/// The circular mean with the UKF's weights (including a negative centre weight) against
/// libm's `atan2(Σ w sin θ, Σ w cos θ)`.
#[test]
fn weighted_mean_is_the_circular_mean_to_rounding() {
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let radar = RangeBearing::new([0.0, 0.0], 5.0, 0.02).unwrap();
    let mut worst: f64 = 0.0;
    let mut arithmetic_worst: f64 = 0.0;
    for case in 0..4000 {
        let centre_bearing = if case % 2 == 0 {
            PI - rng.random_range(0.0..0.02)
        } else {
            rng.random_range(-PI..PI)
        };
        let spread = [1e-3, 0.03, 0.3][case % 3];
        let centre = Vector2::new(300.0, centre_bearing);
        let others: Vec<SVector<f64, 2>> = (0..8)
            .map(|_| {
                Vector2::new(
                    300.0 + rng.random_range(-5.0..5.0),
                    wrap_angle(centre_bearing + spread * rng.random_range(-1.0..1.0)),
                )
            })
            .collect();
        let (w0, wi) = if case % 4 < 2 {
            (0.0, 0.125)
        } else {
            // alpha = 0.3, beta = 2, kappa = 0 for four states: w0 = 1 - 1/alpha².
            let w0 = 1.0 - 1.0 / 0.09;
            (w0, (1.0 - w0) / 8.0)
        };
        let mean = Observation::<f64, 4, 2>::weighted_mean(&radar, &centre, w0, &others, wi);
        let (mut s, mut c) = (centre[1].sin() * w0, centre[1].cos() * w0);
        for p in &others {
            s += p[1].sin() * wi;
            c += p[1].cos() * wi;
        }
        let reference = wrap_angle(s.atan2(c));
        // Relative to the resultant's length (with a negative centre weight it can be
        // short, and the angle's rounding grows by its inverse).
        let resultant = s.hypot(c);
        worst = worst.max(wrap_angle(mean[1] - reference).abs() * resultant);
        let arithmetic = centre[1] * w0 + others.iter().map(|p| p[1] * wi).sum::<f64>();
        arithmetic_worst = arithmetic_worst.max(wrap_angle(arithmetic - reference).abs());
        assert!(mean[1] > -PI && mean[1] <= PI);
    }
    assert!(worst <= BEARING_TOL, "worst {worst:e}");
    assert!(
        arithmetic_worst > 1.0,
        "negative control: the arithmetic mean was not told apart ({arithmetic_worst:e})"
    );
}
