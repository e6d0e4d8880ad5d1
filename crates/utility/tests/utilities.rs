//! The three utilities against their formulas written out by hand, their parameter
//! checks, and the mission utility.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{
    close,
    tolerance::{FORMULA, LOGISTIC_FAR_TAIL},
};
use nalgebra::{Vector2, Vector3};
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Discount, DistanceMap, Edge, Error, FnMap,
    Kernel, KernelShape, RadiusTiers, Strategy, TierSettings, Utility,
};

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

#[test]
fn kernels_take_their_documented_values() {
    let g = Kernel::gaussian(10.0).unwrap();
    let c = Kernel::cauchy(10.0).unwrap();
    let e = Kernel::exponential(10.0).unwrap();
    assert!(close(g.value(10.0), (-0.5f64).exp(), FORMULA));
    assert!(close(c.value(10.0), 0.5, FORMULA));
    assert!(close(e.value(10.0), (-1.0f64).exp(), FORMULA));
    for k in [g, c, e] {
        assert_eq!(k.value(0.0), 1.0);
        assert_eq!(k.value(f64::INFINITY), 0.0);
        assert!(close(k.value_squared(49.0), k.value(7.0), FORMULA));
    }
    let d = Kernel::default();
    assert_eq!(d.shape(), KernelShape::Gaussian);
    assert_eq!(d.length_scale(), Kernel::DEFAULT_LENGTH_SCALE);
    assert_eq!(d, Kernel::gaussian(50.0).unwrap());
}

#[test]
fn closest_drone_is_the_kernel_of_the_smallest_distance() {
    let u = ClosestDrone::new(Kernel::gaussian(10.0).unwrap());
    // Distances 30 and 10 (a 6-8-10 triangle).
    let drones = [v(30.0, 0.0), v(6.0, 8.0)];
    let x = u.instantaneous(&v(0.0, 0.0), &drones);
    assert!(close(x, (-0.5f64).exp(), FORMULA));
}

#[test]
fn a_closure_is_a_distance_map() {
    let u = ClosestDrone::new(FnMap(|d: f64| 1.0 / (1.0 + d)));
    assert!(close(
        u.instantaneous(&v(1.0, 1.0), &[v(4.0, 5.0)]),
        1.0 / 6.0,
        FORMULA
    ));
    let boxed: Box<dyn DistanceMap> = Box::new(Kernel::cauchy(1.0).unwrap());
    assert!(close(
        ClosestDrone::new(boxed).instantaneous(&v(0.0, 0.0), &[v(1.0, 0.0)]),
        0.5,
        FORMULA
    ));
}

#[test]
fn empty_drone_set_has_utility_zero_for_every_builtin() {
    let t = v(3.0, 4.0);
    let utilities: Vec<Box<dyn Utility<2>>> = vec![
        Box::new(ClosestDrone::new(Kernel::gaussian(5.0).unwrap())),
        Box::new(ClosestDrone::new(Kernel::cauchy(5.0).unwrap())),
        Box::new(ClosestDrone::new(Kernel::exponential(5.0).unwrap())),
        Box::new(RadiusTiers::new(Kernel::default(), TierSettings::default()).unwrap()),
        Box::new(AreaSurveillance::new(Kernel::default(), AreaSettings::default()).unwrap()),
    ];
    for u in &utilities {
        assert_eq!(u.instantaneous(&t, &[]), 0.0);
    }
    // A user's map: the documented value F(+inf).
    let u = ClosestDrone::new(FnMap(|d: f64| -d.min(1e9)));
    assert_eq!(u.instantaneous(&t, &[]), -1e9);
}

fn tiers() -> RadiusTiers {
    RadiusTiers::new(
        Kernel::cauchy(10.0).unwrap(),
        TierSettings {
            inner_radius: 10.0,
            outer_radius: 100.0,
            inner_weight: 0.5,
            outer_weight: 0.25,
            inner_cap: 1,
            outer_cap: 3,
            edge: Edge::HARD,
        },
    )
    .unwrap()
}

#[test]
fn radius_tiers_add_saturating_count_rewards_to_the_proximity() {
    let u = tiers();
    let t = v(0.0, 0.0);
    // Distances 5, 20, 60, 150: n1 = 1, n2 = 3.
    let drones = [v(5.0, 0.0), v(0.0, 20.0), v(-60.0, 0.0), v(0.0, -150.0)];
    let f5 = 1.0 / (1.0 + 0.25);
    assert!(close(
        u.instantaneous(&t, &drones),
        f5 + 0.5 + 0.75,
        FORMULA
    ));
    // Two more drones at 3 m and 8 m: n1 = 3 and n2 = 5, both saturate.
    let more = [drones.as_slice(), &[v(3.0, 0.0), v(0.0, 8.0)]].concat();
    let f3 = 1.0 / (1.0 + 0.09);
    assert!(close(
        u.instantaneous(&t, &more),
        f3 + 0.5 * 1.0 + 0.25 * 3.0,
        FORMULA
    ));
}

#[test]
fn a_drone_exactly_on_a_radius_is_counted_and_a_logistic_edge_counts_it_half() {
    let hard = tiers();
    let t = v(0.0, 0.0);
    let on = [v(10.0, 0.0)];
    assert!(close(
        hard.instantaneous(&t, &on),
        0.5 + 0.5 + 0.25,
        FORMULA
    ));
    let soft = RadiusTiers::new(
        Kernel::cauchy(10.0).unwrap(),
        TierSettings {
            edge: Edge::logistic(1.0).unwrap(),
            ..*hard.settings()
        },
    )
    .unwrap();
    let s = 1.0 / (1.0 + (-90.0f64).exp());
    assert!(close(
        soft.instantaneous(&t, &on),
        0.5 + 0.5 * 0.5 + 0.25 * s,
        FORMULA
    ));
}

#[test]
fn area_surveillance_rewards_one_close_drone_and_capped_band_drones() {
    let u = AreaSurveillance::new(
        Kernel::cauchy(10.0).unwrap(),
        AreaSettings {
            close_radius: 25.0,
            close_weight: 1.0,
            standoff_radius: 150.0,
            band_half_width: 50.0,
            band_weight: 0.5,
            band_cap: 2,
            edge: Edge::HARD,
        },
    )
    .unwrap();
    let t = v(10.0, -10.0);
    let at = |d: f64, a: f64| t + v(d * a.cos(), d * a.sin());
    // Close: 10 m and 20 m (one rewarded); band: 100 (edge), 150, 180 (two rewarded);
    // outside: 30, 90, 201.
    let drones = [
        at(10.0, 0.1),
        at(20.0, 1.0),
        at(100.0, 2.0),
        at(150.0, 3.0),
        at(180.0, 4.0),
        at(30.0, 5.0),
        at(90.0, 5.5),
        at(201.0, 6.0),
    ];
    let f10 = 1.0 / (1.0 + 1.0);
    assert!(close(
        u.instantaneous(&t, &drones),
        f10 + 1.0 + 0.5 * 2.0,
        FORMULA
    ));
    // Only band drones: no close reward, the proximity of the nearest (100 m).
    let band = [at(100.5, 2.0), at(150.0, 3.0)];
    let f100 = 1.0 / (1.0 + 100.5f64.powi(2) / 100.0);
    assert!(close(u.instantaneous(&t, &band), f100 + 0.5 * 2.0, FORMULA));
}

#[test]
fn outer_radius_below_inner_radius_is_rejected() {
    let r = RadiusTiers::new(
        Kernel::default(),
        TierSettings {
            inner_radius: 50.0,
            outer_radius: 40.0,
            ..TierSettings::default()
        },
    );
    assert!(matches!(r, Err(Error::InconsistentParameters { .. })));
}

#[test]
fn negative_or_non_finite_parameters_are_rejected() {
    let base = TierSettings::default();
    let bad = [
        TierSettings {
            inner_radius: -1.0,
            ..base
        },
        TierSettings {
            outer_radius: f64::INFINITY,
            ..base
        },
        TierSettings {
            inner_weight: -0.1,
            ..base
        },
        TierSettings {
            outer_weight: f64::NAN,
            ..base
        },
    ];
    for s in bad {
        assert!(matches!(
            RadiusTiers::new(Kernel::default(), s),
            Err(Error::InvalidParameter { .. })
        ));
    }
    let a = AreaSettings::default();
    let bad = [
        AreaSettings {
            close_radius: -1.0,
            ..a
        },
        AreaSettings {
            close_weight: -1.0,
            ..a
        },
        AreaSettings {
            band_half_width: 0.0,
            ..a
        },
        AreaSettings {
            band_weight: f64::NAN,
            ..a
        },
        AreaSettings {
            standoff_radius: -5.0,
            ..a
        },
    ];
    for s in bad {
        assert!(matches!(
            AreaSurveillance::new(Kernel::default(), s),
            Err(Error::InvalidParameter { .. })
        ));
    }
    assert!(matches!(
        AreaSurveillance::new(
            Kernel::default(),
            AreaSettings {
                close_radius: 120.0,
                ..a
            }
        ),
        Err(Error::InconsistentParameters { .. })
    ));
    for l in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-300] {
        assert!(matches!(
            Kernel::gaussian(l),
            Err(Error::InvalidParameter { .. })
        ));
    }
    for w in [0.0, -1.0, f64::NAN] {
        assert!(matches!(
            Edge::logistic(w),
            Err(Error::InvalidParameter { .. })
        ));
    }
    for g in [0.0, -0.5, 1.5, f64::NAN] {
        assert!(matches!(
            Discount::new(g),
            Err(Error::InvalidParameter { .. })
        ));
    }
}

#[test]
fn mission_utility_is_the_discounted_sum_over_the_horizon() {
    let u = ClosestDrone::new(Kernel::cauchy(1.0).unwrap());
    let path = [v(0.0, 0.0), v(1.0, 0.0), v(2.0, 0.0)];
    // One drone at distances 0, 1, 3: U = 1, 1/2, 1/10.
    let drones = [v(0.0, 0.0), v(1.0, 1.0), v(2.0, 3.0)];
    let s = Strategy::new(&drones, 3).unwrap();
    let plain = u.mission(&path, &s, Discount::NONE).unwrap();
    assert!(close(plain, 1.0 + 0.5 + 0.1, FORMULA));
    let disc = u.mission(&path, &s, Discount::new(0.5).unwrap()).unwrap();
    assert!(close(disc, 1.0 + 0.25 + 0.025, FORMULA));
    assert!(matches!(
        u.mission(&path[..2], &s, Discount::NONE),
        Err(Error::DimensionMismatch { .. })
    ));
}

#[test]
fn malformed_strategies_are_rejected() {
    let p = [v(0.0, 0.0); 5];
    assert!(matches!(Strategy::new(&p, 0), Err(Error::Empty { .. })));
    assert!(matches!(
        Strategy::new(&p, 2),
        Err(Error::DimensionMismatch { .. })
    ));
    let mut q = [v(0.0, 0.0); 4];
    q[3].y = f64::NAN;
    assert!(matches!(
        Strategy::new(&q, 2),
        Err(Error::NonFinite { index: 3, .. })
    ));
    let empty = Strategy::<2>::new(&[], 4).unwrap();
    assert_eq!((empty.horizon(), empty.drones()), (4, 0));
}

#[test]
fn utilities_work_in_three_dimensions() {
    let u = ClosestDrone::new(Kernel::cauchy(1.0).unwrap());
    let x = u.instantaneous(&Vector3::new(1.0, 2.0, 3.0), &[Vector3::new(1.0, 4.0, 3.0)]);
    assert!(close(x, 1.0 / 5.0, FORMULA));
    let t = RadiusTiers::new(Kernel::cauchy(1.0).unwrap(), TierSettings::default()).unwrap();
    let x = t.instantaneous(&Vector3::zeros(), &[Vector3::new(0.0, 0.0, 20.0)]);
    assert!(close(x, 1.0 / 401.0 + 0.5 + 0.25, FORMULA));
}

#[test]
fn logistic_counts_of_a_drone_far_beyond_both_radii_are_zero() {
    // Found by the width -> 0 property: a drone 228 m away, r1 = 1 m, r2 = 50 m.
    for w in [10.0, 1.0, 0.1, 0.01] {
        let u = RadiusTiers::new(
            FnMap(|_: f64| 0.0),
            TierSettings {
                inner_radius: 1.0,
                outer_radius: 50.0,
                inner_weight: 1.0,
                outer_weight: 1.0,
                inner_cap: 1,
                outer_cap: 1,
                edge: Edge::logistic(w).unwrap(),
            },
        )
        .unwrap();
        let x = u.instantaneous(&v(0.0, 0.0), &[v(0.0, -228.0)]);
        // σ((50 - 228) / w) <= e^{-178 / w}, below 2e-8 for w = 10.
        assert!((0.0..LOGISTIC_FAR_TAIL).contains(&x), "w = {w}: {x}");
    }
}

#[test]
fn a_length_scale_whose_coefficient_underflows_is_rejected() {
    // 1/(2ℓ²) = 0 for ℓ = 1e200: F would be the constant 1, not strictly decreasing.
    for shape in [KernelShape::Gaussian, KernelShape::Cauchy] {
        assert!(matches!(
            Kernel::new(shape, 1e200),
            Err(Error::InvalidParameter {
                name: "kernel length scale",
                ..
            })
        ));
    }
    assert!(Kernel::exponential(1e200).is_ok()); // 1/ℓ = 1e-200 is still positive.
    assert!(matches!(
        Kernel::exponential(f64::MAX),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(Kernel::gaussian(1e150).is_ok());
}

#[test]
fn a_subnormal_logistic_width_is_rejected() {
    // 1/w = inf, so a drone exactly on a radius would give (r - d)/w = 0 * inf = NaN.
    assert!(matches!(
        Edge::logistic(1e-310),
        Err(Error::InvalidParameter {
            name: "logistic edge width",
            ..
        })
    ));
    assert!(Edge::logistic(1e-300).is_ok());
}

#[test]
fn a_band_touching_the_close_disc_is_rejected() {
    // r_s - δ = r_c: a drone at exactly r_c would be in the disc and in the band.
    let touching = AreaSettings {
        close_radius: 25.0,
        standoff_radius: 75.0,
        band_half_width: 50.0,
        ..AreaSettings::default()
    };
    assert!(matches!(
        AreaSurveillance::new(Kernel::default(), touching),
        Err(Error::InconsistentParameters { .. })
    ));
    let apart = AreaSettings {
        standoff_radius: 75.5,
        ..touching
    };
    assert!(AreaSurveillance::new(Kernel::default(), apart).is_ok());
}
