//! The area-by-bearing option of the area utility (issue 15): the bearing coverage
//! against an interval merge and dense sampling of the circle, hand-made swarms against
//! the definition, two drones on one spot counted once, and drones already spread
//! scoring as without the option.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::{PI, TAU};

use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use utility::{
    AreaSettings, AreaSurveillance, DistanceMap, Edge, Error, Kernel, Utility, bearing_coverage,
};

/// The circular difference of two angles, in `[0, π]`.
fn circular(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

/// Oracle 1: the measure of the union of the arcs `[b - w/2, b + w/2]`, by unrolling
/// them onto `[0, 2π)` (an arc across 0 split in two), sorting and merging intervals;
/// in units of `w`.
fn union_merge(angles: &[f64], w: f64) -> f64 {
    let mut pieces: Vec<(f64, f64)> = Vec::new();
    for &b in angles {
        let lo = (b - w / 2.0).rem_euclid(TAU);
        let hi = lo + w;
        if hi <= TAU {
            pieces.push((lo, hi));
        } else {
            pieces.push((lo, TAU));
            pieces.push((0.0, hi - TAU));
        }
    }
    pieces.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut total, mut cur): (f64, Option<(f64, f64)>) = (0.0, None);
    for (lo, hi) in pieces {
        cur = match cur {
            Some((a, b)) if lo <= b => Some((a, b.max(hi))),
            Some((a, b)) => {
                total += b - a;
                Some((lo, hi))
            }
            None => Some((lo, hi)),
        };
    }
    if let Some((a, b)) = cur {
        total += b - a;
    }
    total.min(TAU) / w
}

/// Oracle 2: dense sampling of the circle, `m` points; in units of `w`.
fn union_sampled(angles: &[f64], w: f64, m: usize) -> f64 {
    let covered = (0..m)
        .filter(|&k| {
            let x = (k as f64 + 0.5) * TAU / m as f64;
            angles.iter().any(|&b| circular(x, b) <= w / 2.0)
        })
        .count();
    covered as f64 * TAU / m as f64 / w
}

/// The obvious wrong implementation: the gaps of the sorted bearings on a line, without
/// the gap across ±π (plus one arc for the last), so a cluster straddling the cut is
/// counted as spread.
fn linear_gaps(angles: &[f64], w: f64) -> f64 {
    let mut a = angles.to_vec();
    a.sort_by(f64::total_cmp);
    if a.is_empty() {
        return 0.0;
    }
    let inner: f64 = a.windows(2).map(|p| (p[1] - p[0]).min(w)).sum();
    (inner + w) / w
}

#[test]
fn bearing_coverage_matches_two_oracles_and_catches_the_linear_gaps() {
    // 3000 random sets of 0..=9 bearings (clustered in 3 clumps half the time, one clump
    // at the ±π cut) and widths 2π/N, N = 1..=12: against the interval merge to 1e-9,
    // and, for the first 300, against 20 000-point dense sampling to its resolution
    // (n arcs, two ends each, 2π/20 000 per end).
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let mut linear_wrong = 0;
    for case in 0..3000 {
        let n = rng.random_range(0..=9usize);
        let sectors = rng.random_range(1..=12usize);
        let w = TAU / sectors as f64;
        let clumped = rng.random_bool(0.5);
        let centres: [f64; 3] = [rng.random_range(-PI..PI), rng.random_range(-PI..PI), PI];
        let angles: Vec<f64> = (0..n)
            .map(|_| {
                if clumped {
                    centres[rng.random_range(0..3usize)] + rng.random_range(-0.6..0.6)
                } else {
                    rng.random_range(-PI..PI)
                }
            })
            .collect();
        let got = bearing_coverage(&mut angles.clone(), w);
        let want = union_merge(&angles, w);
        assert!(
            (got - want).abs() <= 1e-9,
            "{angles:?}, w {w}: {got} vs {want}"
        );
        if case < 300 {
            let m = 20_000;
            let sampled = union_sampled(&angles, w, m);
            let resolution = 2.0 * n as f64 * TAU / m as f64 / w;
            assert!(
                (got - sampled).abs() <= resolution + 1e-12,
                "{angles:?}, w {w}: {got} vs sampled {sampled}"
            );
        }
        if (linear_gaps(&angles, w) - want).abs() > 1e-6 {
            linear_wrong += 1;
        }
    }
    // Negative control: the linear version is wrong on some of these sets, so the
    // comparison with the oracles can fail.
    assert!(linear_wrong > 0, "the linear gaps were never wrong");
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
    // (drones, N, band coverage m_b by the definition)
    let cases: Vec<(Vec<Vector2<f64>>, usize, f64)> = vec![
        // Two drones on one spot: one.
        (vec![around(150.0, 30.0), around(150.0, 30.0)], 4, 1.0),
        // Same bearing, different distances in the band: one.
        (vec![around(110.0, 30.0), around(190.0, 30.0)], 4, 1.0),
        // The four compass points: four for N = 4 (arcs of 90°, touching) and N = 5 ...
        (
            (0..4).map(|k| around(150.0, 90.0 * k as f64)).collect(),
            4,
            4.0,
        ),
        (
            (0..4).map(|k| around(150.0, 90.0 * k as f64)).collect(),
            5,
            4.0,
        ),
        // ... the whole circle, 360°/120° = 3, for N = 3.
        (
            (0..4).map(|k| around(150.0, 90.0 * k as f64)).collect(),
            3,
            3.0,
        ),
        // 45° apart with arcs of 90°: 135°/90°.
        (vec![around(150.0, 0.0), around(150.0, 45.0)], 4, 1.5),
        // 30° apart: two for N = 12; (30° + 360°/11)/(360°/11) for N = 11.
        (vec![around(150.0, 0.0), around(150.0, 30.0)], 12, 2.0),
        (
            vec![around(150.0, 0.0), around(150.0, 30.0)],
            11,
            1.0 + 30.0 / (360.0 / 11.0),
        ),
        // Across the ±180° cut: 170° and -170° are 20° apart (arcs of 40° for N = 9).
        (vec![around(150.0, 170.0), around(150.0, -170.0)], 9, 1.5),
        // A drone outside the band (and one in the close disc) does not count in it.
        (
            vec![around(10.0, 0.0), around(250.0, 90.0), around(150.0, 180.0)],
            4,
            1.0,
        ),
        // N = 1: the arc is the whole circle, at most one.
        (vec![around(150.0, 0.0), around(150.0, 180.0)], 1, 1.0),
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
            + s.band_weight * mb.min(s.band_cap as f64);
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
    // Band drones at least 2π/N apart: m_b = n_b (to rounding), the option changes nothing (random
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
        let (a, b) = (
            by.instantaneous(&target, &drones),
            plain.instantaneous(&target, &drones),
        );
        assert!((a - b).abs() <= 1e-12, "{drones:?}: {a} vs {b}");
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
