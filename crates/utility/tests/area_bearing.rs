//! The area-by-bearing option of the area utility (issue 15): the bearing count against
//! brute force over subsets, hand-made swarms against the definition, two drones on one
//! spot counted once, and the option off leaving the paper's utility as it was.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::{PI, TAU};

use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use utility::{
    AreaSettings, AreaSurveillance, DistanceMap, Edge, Error, Kernel, Utility, spread_count,
};

/// The circular difference of two angles, in `[0, π]`.
fn circular(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

/// The oracle: the largest subset whose pairwise circular differences are all `>= gap`,
/// by enumerating all `2^n` subsets.
fn brute_force(angles: &[f64], gap: f64) -> usize {
    let n = angles.len();
    let mut best = 0;
    for mask in 0u32..(1 << n) {
        let chosen: Vec<f64> = (0..n)
            .filter(|&i| mask & (1 << i) != 0)
            .map(|i| angles[i])
            .collect();
        let ok = chosen
            .iter()
            .enumerate()
            .all(|(i, &a)| chosen[i + 1..].iter().all(|&b| circular(a, b) >= gap));
        if ok {
            best = best.max(chosen.len());
        }
    }
    best
}

/// The obvious wrong implementation: one greedy pass from the smallest angle (no
/// multi-start), which misses sets that must skip the first angle.
fn greedy_from_first(angles: &[f64], gap: f64) -> usize {
    let mut a: Vec<f64> = angles.iter().map(|b| b.rem_euclid(TAU)).collect();
    a.sort_by(f64::total_cmp);
    let Some(&first) = a.first() else { return 0 };
    let (mut count, mut last) = (1, first);
    for &x in &a[1..] {
        if x - last >= gap && x <= first + TAU - gap {
            count += 1;
            last = x;
        }
    }
    count
}

#[test]
fn spread_count_matches_brute_force_and_catches_a_single_greedy_pass() {
    // 4000 random sets of 0..=9 angles (clustered in 3 clumps half the time, so that
    // near-ties of the gap occur) and gaps 2π/N, N = 1..=12, with angles kept away from
    // the tolerance (1e-9 relative) by at least 1e-6 rad: the counts must agree exactly.
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let mut greedy_wrong = 0;
    let mut cases = 0;
    while cases < 4000 {
        let n = rng.random_range(0..=9usize);
        let sectors = rng.random_range(1..=12usize);
        let gap = TAU / sectors as f64;
        let clumped = rng.random_bool(0.5);
        let centres: [f64; 3] = [rng.random_range(-PI..PI), rng.random_range(-PI..PI), 0.0];
        let angles: Vec<f64> = (0..n)
            .map(|_| {
                if clumped {
                    centres[rng.random_range(0..3usize)] + rng.random_range(-0.6..0.6)
                } else {
                    rng.random_range(-PI..PI)
                }
            })
            .collect();
        let near_tie = angles.iter().enumerate().any(|(i, &a)| {
            angles[i + 1..]
                .iter()
                .any(|&b| (circular(a, b) - gap).abs() < 1e-6)
        });
        if near_tie {
            continue;
        }
        cases += 1;
        let want = brute_force(&angles, gap);
        let mut sorted = angles.clone();
        assert_eq!(
            spread_count(&mut sorted, gap),
            want,
            "{angles:?}, gap {gap}"
        );
        if greedy_from_first(&angles, gap) != want {
            greedy_wrong += 1;
        }
    }
    // Negative control: the single pass is wrong on some of these sets, so the oracle
    // comparison can fail.
    assert!(greedy_wrong > 0, "the single greedy pass was never wrong");
}

fn area() -> AreaSettings {
    // Close disc 25 m, band 100..200 m, w_c = 1, w_b = 0.5, cap 4.
    AreaSettings {
        band_cap: 4,
        ..AreaSettings::default()
    }
}

fn at(distance: f64, degrees: f64) -> Vector2<f64> {
    let b = degrees.to_radians();
    Vector2::new(distance * b.cos(), distance * b.sin())
}

#[test]
fn hand_made_swarms_count_by_bearing() {
    let plain = AreaSurveillance::new(Kernel::default(), area()).unwrap();
    let target = Vector2::new(10.0, -20.0);
    let around = |d: f64, b: f64| target + at(d, b);
    // (drones, N, band count m_b by the definition)
    let cases: Vec<(Vec<Vector2<f64>>, usize, usize)> = vec![
        // Two drones on one spot: one.
        (vec![around(150.0, 30.0), around(150.0, 30.0)], 4, 1),
        // Same bearing, different distances in the band: one.
        (vec![around(110.0, 30.0), around(190.0, 30.0)], 4, 1),
        // The four compass points: four for N = 4 (exactly 90° apart) and N = 5.
        (
            (0..4).map(|k| around(150.0, 90.0 * k as f64)).collect(),
            4,
            4,
        ),
        (
            (0..4).map(|k| around(150.0, 90.0 * k as f64)).collect(),
            5,
            4,
        ),
        // ... but only two for N = 3 (120°): opposite points only.
        (
            (0..4).map(|k| around(150.0, 90.0 * k as f64)).collect(),
            3,
            2,
        ),
        // 30° apart: two for N = 12, one for N = 11.
        (vec![around(150.0, 0.0), around(150.0, 30.0)], 12, 2),
        (vec![around(150.0, 0.0), around(150.0, 30.0)], 11, 1),
        // Across the ±180° cut: 350° and 10° are 20° apart.
        (vec![around(150.0, 170.0), around(150.0, -170.0)], 18, 2),
        (vec![around(150.0, 170.0), around(150.0, -170.0)], 17, 1),
        // A drone outside the band (and one in the close disc) does not count in it.
        (
            vec![around(10.0, 0.0), around(250.0, 90.0), around(150.0, 180.0)],
            4,
            1,
        ),
        // N = 1: at most one.
        (vec![around(150.0, 0.0), around(150.0, 180.0)], 1, 1),
    ];
    for (drones, sectors, mb) in cases {
        let by = plain.with_bearing_sectors(sectors).unwrap();
        let s = by.settings();
        // The definition: F(min d) + w_c min(n_c, 1) + w_b min(m_b, c_b).
        let dmin = drones
            .iter()
            .map(|p| (p - target).norm())
            .fold(f64::INFINITY, f64::min);
        let nc = drones
            .iter()
            .filter(|p| (*p - target).norm() <= s.close_radius)
            .count()
            .min(1);
        let want = Kernel::default().value(dmin)
            + s.close_weight * nc as f64
            + s.band_weight * mb.min(s.band_cap) as f64;
        let got = by.instantaneous(&target, &drones);
        assert!(
            (got - want).abs() <= 1e-12,
            "N = {sectors}, {drones:?}: {got} vs {want}"
        );
    }
}

#[test]
fn two_drones_on_one_spot_count_once_and_the_plain_band_counts_them_twice() {
    let plain = AreaSurveillance::new(Kernel::default(), area()).unwrap();
    let by = plain.with_bearing_sectors(6).unwrap();
    let target = Vector2::zeros();
    let one = [at(150.0, 45.0)];
    let two = [at(150.0, 45.0), at(150.0, 45.0)];
    // With the option the second drone on the spot adds nothing ...
    assert_eq!(
        by.instantaneous(&target, &two),
        by.instantaneous(&target, &one)
    );
    // ... and spread to the other side it adds w_b.
    let spread = [at(150.0, 45.0), at(150.0, 225.0)];
    let gain = by.instantaneous(&target, &spread) - by.instantaneous(&target, &one);
    assert!((gain - 0.5).abs() < 1e-12, "{gain}");
    // Negative control: the paper's band count rewards the stacked pair as two.
    let stacked = plain.instantaneous(&target, &two) - plain.instantaneous(&target, &one);
    assert!((stacked - 0.5).abs() < 1e-12, "{stacked}");
}

#[test]
fn spread_drones_score_the_same_with_and_without_the_option() {
    // Band drones at least 2π/N apart: m_b = n_b, the option changes nothing (random
    // swarms of 1..=6 drones on 6 equally spaced bearings, random distances in the band
    // and a random rotation, N = 6).
    let plain = AreaSurveillance::new(Kernel::default(), area()).unwrap();
    let by = plain.with_bearing_sectors(6).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..500 {
        let rotation = rng.random_range(0.0..360.0);
        let n = rng.random_range(1..=6usize);
        let drones: Vec<Vector2<f64>> = (0..n)
            .map(|k| {
                at(
                    rng.random_range(100.5..199.5),
                    rotation + 60.0 * k as f64 + 1e-4,
                )
            })
            .collect();
        let target = Vector2::zeros();
        assert_eq!(
            by.instantaneous(&target, &drones),
            plain.instantaneous(&target, &drones)
        );
    }
}

#[test]
fn bad_bearing_settings_are_typed_errors() {
    let plain = AreaSurveillance::new(Kernel::default(), area()).unwrap();
    assert!(matches!(
        plain.with_bearing_sectors(0),
        Err(Error::InvalidParameter {
            name: "bearing sectors",
            ..
        })
    ));
    let soft = AreaSurveillance::new(
        Kernel::default(),
        AreaSettings {
            edge: Edge::logistic(3.0).unwrap(),
            ..area()
        },
    )
    .unwrap();
    assert!(matches!(
        soft.with_bearing_sectors(4),
        Err(Error::InconsistentParameters { .. })
    ));
    assert_eq!(plain.bearing_sectors(), None);
    assert_eq!(
        plain.with_bearing_sectors(4).unwrap().bearing_sectors(),
        Some(4)
    );
}
