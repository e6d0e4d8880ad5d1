//! Issue 17, task N: the range-bearing radar's arithmetic rewritten for speed, against
//! the definitions it replaces:
//!
//! - the Jacobian from one division (`1/r²`, and `1/r = r · (1/r²)`) against the four
//!   quotients `dx/r, dy/r, -dy/r², dx/r²` of the previous code, within
//!   [`JACOBIAN_EPS`] relative per entry (the rounding analysis: four roundings of `u`
//!   against the quotient's one, so at most 2.5 `eps`), over offsets from a millimetre
//!   to a thousand kilometres in every direction;
//! - the UKF's sigma-point measurements and circular mean from one division per point
//!   (`RangeBearing`'s `measure_and_mean_around`) against `measure` of each point (the
//!   ranges bit for bit, the bearings within [`BEARING_TOL`], as `tests/hot_trig.rs`
//!   bounds `measure_around`) and against libm's `atan2(Σ w sin θ, Σ w cos θ)` of those
//!   measurements; the range's mean the default's sum bit for bit.
//!
//! Negative controls: the Jacobian rounded through `f32` (a precision loss of the kind a
//! careless rewrite makes) fails the Jacobian bound; the bearings taken to first order,
//! `θ₀ + sin φ` (the series dropped), fail the bearing bound.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::PI;

use nalgebra::{SVector, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{Observation, RangeBearing, wrap_angle};

/// The Jacobian's bound, relative per entry, in units of `f64::EPSILON`.
const JACOBIAN_EPS: f64 = 3.0;

/// Rounding of a bearing of magnitude up to π: a few ulps of π (as `tests/hot_trig.rs`).
const BEARING_TOL: f64 = 1e-14;

/// The worst relative difference per entry (in `eps`) of `j` against the quotients.
fn jacobian_eps(j: &nalgebra::SMatrix<f64, 2, 4>, dx: f64, dy: f64) -> f64 {
    let r2 = dx * dx + dy * dy;
    let r = r2.sqrt();
    let reference = [dx / r, dy / r, -dy / r2, dx / r2];
    let got = [j[(0, 0)], j[(0, 1)], j[(1, 0)], j[(1, 1)]];
    let mut worst: f64 = 0.0;
    for (g, e) in got.iter().zip(reference) {
        worst = worst.max((g - e).abs() / (f64::EPSILON * e.abs().max(f64::MIN_POSITIVE)));
    }
    // The velocity columns stay exactly zero.
    assert!(j.fixed_columns::<2>(2).iter().all(|&v| v == 0.0));
    worst
}

/// The Jacobian from one division is within a few `eps` of the four quotients; the
/// `f32`-rounded Jacobian is not (negative control). Also `measure_with_jacobian`'s is
/// `jacobian`'s bit for bit.
#[test]
fn jacobian_from_one_division_is_the_quotients_to_rounding() {
    let mut rng = ChaCha8Rng::seed_from_u64(170);
    let radar = RangeBearing::new([50.0, -20.0], 5.0, 0.02).unwrap();
    let (mut worst, mut control): (f64, f64) = (0.0, 0.0);
    for _ in 0..200_000 {
        let range = 10f64.powf(rng.random_range(-3.0..6.0));
        let bearing: f64 = rng.random_range(-PI..PI);
        let x = Vector4::new(
            50.0 + range * bearing.cos(),
            -20.0 + range * bearing.sin(),
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
        );
        let (dx, dy) = (x[0] - 50.0, x[1] + 20.0);
        let j = Observation::<f64, 4, 2>::jacobian(&radar, &x).unwrap();
        let (_, jj) = Observation::<f64, 4, 2>::measure_with_jacobian(&radar, &x).unwrap();
        assert_eq!(j, jj);
        worst = worst.max(jacobian_eps(&j, dx, dy));
        let j32 = j.map(|v| f64::from(v as f32));
        control = control.max(jacobian_eps(&j32, dx, dy));
    }
    println!("jacobian: worst {worst:.3} eps; f32-rounded {control:.3e} eps");
    assert!(worst <= JACOBIAN_EPS, "worst {worst} eps");
    assert!(
        control > 100.0 * JACOBIAN_EPS,
        "negative control: {control} eps"
    );
}

/// A cloud of 9 points (the first the centre) around a random centre at 5 m to 5 km
/// from the radar, with a relative spread `spread` (as `tests/hot_trig.rs`).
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
    (0..9)
        .map(|k| {
            if k == 0 {
                return centre;
            }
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

/// `measure_and_mean_around` against `measure` of each point and the libm circular mean
/// of those measurements, with the UKF's weights (one with a negative centre weight),
/// spreads from a milliradian to half a radian (libm's fallback beyond 0.1), clouds
/// across the ±π cut. Negative control: the bearings to first order (`θ₀ + sin φ`).
#[test]
fn measure_and_mean_around_is_measure_and_the_circular_mean_to_rounding() {
    let mut rng = ChaCha8Rng::seed_from_u64(171);
    let radar = RangeBearing::new([50.0, -20.0], 5.0, 0.02).unwrap();
    let (mut worst, mut worst_mean, mut control): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for case in 0..8000 {
        let spread = [1e-3, 1e-2, 0.05, 0.5][case % 4];
        let xs = cloud(&mut rng, radar.position(), spread, case % 3 == 0);
        let (w0, wi) = if case % 2 == 0 {
            (0.0, 0.125)
        } else {
            let w0 = 1.0 - 1.0 / 0.09;
            (w0, (1.0 - w0) / 8.0)
        };
        let mut ys = vec![SVector::<f64, 2>::zeros(); 8];
        let (y0, mean) = Observation::<f64, 4, 2>::measure_and_mean_around(
            &radar,
            &xs[0],
            &xs[1..],
            &mut ys,
            w0,
            wi,
        )
        .unwrap();
        let m0 = radar.measure(&xs[0]).unwrap();
        // The centre's range bit for bit; its bearing within BEARING_TOL since task R
        // (from `atan2_fast`, within 2 ulps of libm's `atan2` as tested, not libm's itself).
        assert_eq!(y0[0], m0[0], "case {case}: the centre's range");
        assert!(
            wrap_angle(y0[1] - m0[1]).abs() <= BEARING_TOL,
            "case {case}: the centre's bearing"
        );
        let (mut s, mut c) = (m0[1].sin() * w0, m0[1].cos() * w0);
        let mut range = m0[0] * w0;
        for (x, y) in xs[1..].iter().zip(&ys) {
            let m = radar.measure(x).unwrap();
            assert_eq!(m[0], y[0], "case {case}: a range");
            assert!(y[1] > -PI && y[1] <= PI, "bearing {} outside (-π, π]", y[1]);
            worst = worst.max(wrap_angle(m[1] - y[1]).abs());
            s += m[1].sin() * wi;
            c += m[1].cos() * wi;
            range += m[0] * wi;
            // The control: θ₀ + sin φ with sin φ = (u₀ × u) / (r₀ r).
            let (dx0, dy0) = (xs[0][0] - 50.0, xs[0][1] + 20.0);
            let (dx, dy) = (x[0] - 50.0, x[1] + 20.0);
            let sin = (dx0 * dy - dy0 * dx) / (m0[0] * m[0]);
            if (1e-2..0.1).contains(&spread) {
                control = control.max(wrap_angle(m[1] - (m0[1] + sin)).abs());
            }
        }
        assert_eq!(mean[0], range, "case {case}: the range's mean");
        assert!(mean[1] > -PI && mean[1] <= PI);
        let reference = s.atan2(c);
        worst_mean = worst_mean.max(wrap_angle(mean[1] - reference).abs() * s.hypot(c));
    }
    println!("bearings: worst {worst:e}; mean {worst_mean:e}; first-order control {control:e}");
    assert!(worst <= BEARING_TOL, "worst bearing difference {worst:e}");
    assert!(
        worst_mean <= BEARING_TOL,
        "worst mean difference {worst_mean:e}"
    );
    assert!(control > 1e3 * BEARING_TOL, "negative control: {control:e}");
}

/// The typed error of `measure` at range zero comes out of `measure_and_mean_around`,
/// at the centre or at a point.
#[test]
fn measure_and_mean_around_reports_range_zero() {
    let radar = RangeBearing::new([50.0, -20.0], 5.0, 0.02).unwrap();
    let xs = [
        Vector4::new(60.0, -20.0, 0.0, 0.0),
        Vector4::new(50.0, -20.0, 0.0, 0.0),
    ];
    let expected = format!("{:?}", radar.measure(&xs[1]).unwrap_err());
    let mut ys = [SVector::<f64, 2>::zeros(); 2];
    let e =
        Observation::<f64, 4, 2>::measure_and_mean_around(&radar, &xs[0], &xs, &mut ys, 0.0, 0.5)
            .unwrap_err();
    assert_eq!(format!("{e:?}"), expected);
    let e = Observation::<f64, 4, 2>::measure_and_mean_around(
        &radar,
        &xs[1],
        &xs[..1],
        &mut ys,
        0.0,
        1.0,
    )
    .unwrap_err();
    assert_eq!(format!("{e:?}"), expected);
}
