//! The observation trait's range-bearing radar: `h` against its closed form, the
//! Jacobian against central finite differences (with a negative control: a Jacobian with
//! a sign error fails the same check), angle wrapping into (-π, π], bad parameters.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::PI;

use nalgebra::{Matrix2x4, SVector, Vector2, Vector4};
use proptest::prelude::*;
use track_core::{Error, LinearGaussian, Observation, RangeBearing, wrap_angle};

/// Central differences with step `h = 1e-5 max(1, |x|)`: truncation `h² |h'''| / 6` and
/// rounding `u |h| / h`, both below 1e-7 relative for ranges of 1 m to 10 km; 1e-6.
const FD_REL: f64 = 1e-6;

fn fd_jacobian<O: Observation<f64, 4, 2>>(o: &O, x: &Vector4<f64>) -> Matrix2x4<f64> {
    let mut j = Matrix2x4::zeros();
    for c in 0..4 {
        let h = 1e-5 * x[c].abs().max(1.0);
        let (mut a, mut b) = (*x, *x);
        a[c] += h;
        b[c] -= h;
        let d = o.residual(&o.measure(&a).unwrap(), &o.measure(&b).unwrap()) / (2.0 * h);
        j.set_column(c, &d);
    }
    j
}

fn jacobian_error<O: Observation<f64, 4, 2>>(o: &O, x: &Vector4<f64>) -> f64 {
    let a = o.jacobian(x).unwrap();
    let b = fd_jacobian(o, x);
    // Per row: the bearing row is 1/r times the range row.
    (0..2)
        .map(|i| {
            let scale = a.row(i).amax().max(b.row(i).amax());
            (a.row(i) - b.row(i)).amax() / scale
        })
        .fold(0.0, f64::max)
}

fn radar() -> RangeBearing<f64> {
    RangeBearing::new([50.0, -20.0], 5.0, 0.01).unwrap()
}

/// A radar with the bearing row's sign wrong (as if atan2(dx, dy) were differentiated).
struct WrongJacobian(RangeBearing<f64>);

impl Observation<f64, 4, 2> for WrongJacobian {
    fn measure(&self, x: &Vector4<f64>) -> track_core::Result<Vector2<f64>> {
        self.0.measure(x)
    }
    fn jacobian(&self, x: &Vector4<f64>) -> track_core::Result<Matrix2x4<f64>> {
        let mut j = Observation::<f64, 4, 2>::jacobian(&self.0, x)?;
        j[(1, 0)] = -j[(1, 0)];
        Ok(j)
    }
    fn noise_cov(&self) -> &nalgebra::Matrix2<f64> {
        Observation::<f64, 4, 2>::noise_cov(&self.0)
    }
    fn angular(&self) -> [bool; 2] {
        [false, true]
    }
}

fn state() -> impl Strategy<Value = Vector4<f64>> {
    (1.0f64..5000.0, -PI..PI, -30.0f64..30.0, -30.0f64..30.0)
        .prop_map(|(r, th, v1, v2)| Vector4::new(50.0 + r * th.cos(), -20.0 + r * th.sin(), v1, v2))
}

proptest! {
    #![proptest_config(ProptestConfig {
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x41fa0c80),
        ..ProptestConfig::default()
    })]

    #[test]
    fn jacobian_matches_finite_differences(x in state()) {
        let e = jacobian_error(&radar(), &x);
        prop_assert!(e <= FD_REL, "{e:e}");
    }

    #[test]
    fn jacobian_matches_finite_differences_rejects_a_sign_error(x in state()) {
        // |∂θ/∂p1| = |dy| / r²: zero only when the target is on the radar's p1 axis.
        let d = x[1] + 20.0;
        let r = ((x[0] - 50.0).powi(2) + d * d).sqrt();
        prop_assume!(d.abs() > 0.05 * r);
        let e = jacobian_error(&WrongJacobian(radar()), &x);
        prop_assert!(e > 100.0 * FD_REL, "{e:e}");
    }

    #[test]
    fn measure_is_range_and_bearing_in_the_half_open_interval(x in state()) {
        let y = radar().measure(&x).unwrap();
        let (dx, dy) = (x[0] - 50.0, x[1] + 20.0);
        prop_assert!((y[0] - dx.hypot(dy)).abs() <= 1e-12 * y[0]);
        prop_assert!(y[1] > -PI && y[1] <= PI);
        prop_assert!((y[1].sin() - dy / y[0]).abs() < 1e-12);
        prop_assert!((y[1].cos() - dx / y[0]).abs() < 1e-12);
    }

    #[test]
    fn wrap_angle_is_in_the_half_open_interval_and_congruent(a in -100.0f64..100.0) {
        let w = wrap_angle(a);
        prop_assert!(w > -PI && w <= PI, "{a} -> {w}");
        let turns = (a - w) / (2.0 * PI);
        prop_assert!((turns - turns.round()).abs() < 1e-12, "{a} -> {w}");
    }

    #[test]
    fn bearing_residual_is_wrapped(a in -PI..PI, b in -PI..PI) {
        let o = radar();
        let r = Observation::<f64, 4, 2>::residual(&o, &Vector2::new(1.0, a), &Vector2::new(1.0, b));
        prop_assert!(r[1] > -PI && r[1] <= PI);
        prop_assert!(congruent_mod_two_pi(r[1], a - b), "{a} - {b} -> {}", r[1]);
        // Control: a residual off by 0.5 rad either way (within (-π, π] or not) is not
        // congruent; the former one-sided check passed the `+ 0.5` one.
        prop_assert!(!congruent_mod_two_pi(r[1] + 0.5, a - b));
        prop_assert!(!congruent_mod_two_pi(r[1] - 0.5, a - b));
        prop_assert_eq!(r[0], 0.0);
    }
}

/// `x ≡ y (mod 2π)` to 1e-12 (absolute: `|x - y| < 4π` here), two-sided: the distance of
/// `x - y` to the nearest multiple of 2π.
fn congruent_mod_two_pi(x: f64, y: f64) -> bool {
    let d = x - y;
    ((d / (2.0 * PI)).round() * 2.0 * PI - d).abs() < 1e-12
}

/// The check is two-sided: an error of either sign is caught (the one-sided form,
/// `k 2π - d < 1e-12`, let every positive error through).
#[test]
fn congruence_check_catches_errors_of_either_sign() {
    assert!(congruent_mod_two_pi(0.3 + 2.0 * PI, 0.3));
    assert!(congruent_mod_two_pi(-3.0, 3.0 - 6.0));
    for e in [1e-9, 0.5, -1e-9, -0.5] {
        assert!(!congruent_mod_two_pi(0.3 + e, 0.3), "{e}");
        assert!(!congruent_mod_two_pi(0.3 + 2.0 * PI + e, 0.3), "{e}");
    }
}

#[test]
fn residual_across_the_cut_is_small() {
    let o = radar();
    let r = Observation::<f64, 4, 2>::residual(
        &o,
        &Vector2::new(0.0, -PI + 0.01),
        &Vector2::new(0.0, PI - 0.01),
    );
    assert!((r[1] - 0.02).abs() < 1e-12, "{}", r[1]);
}

#[test]
fn circular_mean_of_points_straddling_the_cut_is_near_pi() {
    let o = radar();
    let pts = [Vector2::new(1.0, PI - 0.02), Vector2::new(1.0, -PI + 0.02)];
    let m = Observation::<f64, 4, 2>::weighted_mean(&o, &Vector2::new(1.0, PI), 0.5, &pts, 0.25);
    assert!(
        (m[1] - PI).abs() < 1e-12 || (m[1] + PI).abs() < 1e-12,
        "{}",
        m[1]
    );
    assert!(m[1] > -PI);
    assert!((m[0] - 1.0).abs() < 1e-15);
}

#[test]
fn range_zero_is_a_typed_error_not_nan() {
    let x = Vector4::new(50.0, -20.0, 3.0, 1.0);
    let o = radar();
    assert!(matches!(
        Observation::<f64, 4, 2>::measure(&o, &x),
        Err(Error::ObservationUndefined { .. })
    ));
    assert!(matches!(
        Observation::<f64, 4, 2>::jacobian(&o, &x),
        Err(Error::ObservationUndefined { .. })
    ));
    // A NaN state too.
    let nan = Vector4::new(f64::NAN, 0.0, 0.0, 0.0);
    assert!(Observation::<f64, 4, 2>::measure(&o, &nan).is_err());
}

#[test]
fn bad_radar_parameters_are_rejected() {
    assert!(matches!(
        RangeBearing::new([0.0, 0.0], 0.0, 0.01),
        Err(Error::InvalidParameter {
            name: "range_std",
            ..
        })
    ));
    assert!(matches!(
        RangeBearing::new([0.0, 0.0], 1.0, -0.01),
        Err(Error::InvalidParameter {
            name: "bearing_std",
            ..
        })
    ));
    assert!(matches!(
        RangeBearing::new([f64::INFINITY, 0.0], 1.0, 0.01),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn the_linear_radar_is_an_observation() {
    let target = track_core::ContinuousModel::<f64, 4>::viscous(0.1, 0.5).unwrap();
    let m = LinearGaussian::<f64, 4, 2>::position_radar(&target, 1.0, 3.0).unwrap();
    let x = Vector4::new(1.0, 2.0, 3.0, 4.0);
    assert_eq!(m.measure(&x).unwrap(), SVector::<f64, 2>::new(1.0, 2.0));
    assert_eq!(m.jacobian(&x).unwrap(), *m.observation());
    assert_eq!(Observation::angular(&m), [false, false]);
}
