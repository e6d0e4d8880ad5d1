//! GOSPA, OSPA and id switches on hand-made cases and against brute force over all
//! assignments.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::needless_range_loop,
    clippy::too_many_arguments,
    clippy::type_complexity
)] // test helpers outside #[test] fns

mod common;

use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_multi::{Error, MetricSettings, gospa, id_switches, ospa};

type P = Vector2<f64>;

fn pts(v: &[(f64, f64)]) -> Vec<P> {
    v.iter().map(|&(x, y)| Vector2::new(x, y)).collect()
}

fn s(cutoff: f64, order: f64) -> MetricSettings {
    MetricSettings { cutoff, order }
}

/// A hand-made case: truth, estimates, settings, GOSPA, OSPA, worked out by hand from the
/// definitions (Rahmathullah et al. 2017 Prop. 1 with alpha = 2; Schuhmacher et al. 2008
/// eq. 3).
struct Case {
    x: Vec<P>,
    y: Vec<P>,
    settings: MetricSettings,
    gospa: f64,
    ospa: f64,
}

fn hand_cases() -> Vec<Case> {
    vec![
        // Both empty: 0 and 0.
        Case {
            x: vec![],
            y: vec![],
            settings: s(10.0, 2.0),
            gospa: 0.0,
            ospa: 0.0,
        },
        // Two false estimates: GOSPA^2 = 2 c²/2 = c², so c; OSPA = c.
        Case {
            x: vec![],
            y: pts(&[(0.0, 0.0), (1.0, 1.0)]),
            settings: s(10.0, 2.0),
            gospa: 10.0,
            ospa: 10.0,
        },
        // One pair at distance 5 (3-4-5), c = 10: both 5.
        Case {
            x: pts(&[(0.0, 0.0)]),
            y: pts(&[(3.0, 4.0)]),
            settings: s(10.0, 2.0),
            gospa: 5.0,
            ospa: 5.0,
        },
        // The same pair beyond c = 4: GOSPA² = 16/2 + 16/2 = 16, so 4; OSPA = min(5, 4) = 4.
        Case {
            x: pts(&[(0.0, 0.0)]),
            y: pts(&[(3.0, 4.0)]),
            settings: s(4.0, 2.0),
            gospa: 4.0,
            ospa: 4.0,
        },
        // p = 1, c = 5: pair at 1, one miss (c/2 = 2.5): GOSPA 3.5; OSPA (1 + 5) / 2 = 3.
        Case {
            x: pts(&[(0.0, 0.0), (10.0, 0.0)]),
            y: pts(&[(1.0, 0.0)]),
            settings: s(5.0, 1.0),
            gospa: 3.5,
            ospa: 3.0,
        },
        // p = 1, c = 10: the optimal pairing (0-1.9, 2-3.5) costs 1.9 + 1.5 = 3.4, the
        // greedy one (2-1.9 first, then 0-3.5) 0.1 + 3.5 = 3.6. OSPA = 3.4 / 2 = 1.7.
        Case {
            x: pts(&[(0.0, 0.0), (2.0, 0.0)]),
            y: pts(&[(1.9, 0.0), (3.5, 0.0)]),
            settings: s(10.0, 1.0),
            gospa: 3.4,
            ospa: 1.7,
        },
    ]
}

type Metric = dyn Fn(&[P], &[P], &MetricSettings) -> f64;

fn agrees_on_hand_cases(metric: &Metric, want: impl Fn(&Case) -> f64) -> bool {
    hand_cases()
        .iter()
        .all(|c| (metric(&c.x, &c.y, &c.settings) - want(c)).abs() < 1e-12)
}

#[test]
fn gospa_matches_hand_made_cases() {
    assert!(agrees_on_hand_cases(
        &|x, y, s| gospa(x, y, s).unwrap().distance,
        |c| c.gospa
    ));
}

#[test]
fn ospa_matches_hand_made_cases() {
    assert!(agrees_on_hand_cases(
        &|x, y, s| ospa(x, y, s).unwrap(),
        |c| c.ospa
    ));
}

/// GOSPA with a greedy pairing (nearest pair first) and alpha = 1 (cardinality penalty
/// c^p, not c^p/2): each wrong variant fails the hand-made cases.
#[test]
fn gospa_hand_cases_reject_greedy_pairing_and_alpha_one() {
    fn greedy(x: &[P], y: &[P], s: &MetricSettings, penalty: f64) -> f64 {
        let mut pairs: Vec<(f64, usize, usize)> = x
            .iter()
            .enumerate()
            .flat_map(|(i, a)| {
                y.iter()
                    .enumerate()
                    .map(move |(j, b)| ((a - b).norm(), i, j))
            })
            .collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (mut ux, mut uy) = (vec![false; x.len()], vec![false; y.len()]);
        let mut sum = 0.0;
        let mut n = 0;
        for (d, i, j) in pairs {
            if !ux[i] && !uy[j] && d < s.cutoff {
                ux[i] = true;
                uy[j] = true;
                sum += d.powf(s.order);
                n += 1;
            }
        }
        (sum + penalty * s.cutoff.powf(s.order) * (x.len() + y.len() - 2 * n) as f64)
            .powf(1.0 / s.order)
    }
    // The greedy variant with the right penalty passes every case but the last.
    assert!(!agrees_on_hand_cases(
        &|x, y, s| greedy(x, y, s, 0.5),
        |c| c.gospa
    ));
    assert!(!agrees_on_hand_cases(
        &|x, y, s| brute_force_gospa(x, y, s, 1.0).0,
        |c| c.gospa
    ));
    assert!(agrees_on_hand_cases(
        &|x, y, s| brute_force_gospa(x, y, s, 0.5).0,
        |c| c.gospa
    ));
}

/// GOSPA's definition by brute force over every partial assignment γ (injective partial
/// maps from x to y), with cardinality penalty `penalty · c^p` per unassigned point
/// (alpha = 2: penalty 1/2). Returns (distance, localisation, number of pairs).
fn brute_force_gospa(x: &[P], y: &[P], s: &MetricSettings, penalty: f64) -> (f64, f64, usize) {
    fn rec(
        i: usize,
        x: &[P],
        y: &[P],
        used: &mut Vec<bool>,
        s: &MetricSettings,
        penalty: f64,
        loc: f64,
        pairs: usize,
        best: &mut (f64, f64, usize),
    ) {
        if i == x.len() {
            let total =
                loc + penalty * s.cutoff.powf(s.order) * (x.len() + y.len() - 2 * pairs) as f64;
            if total < best.0 {
                *best = (total, loc, pairs);
            }
            return;
        }
        rec(i + 1, x, y, used, s, penalty, loc, pairs, best);
        for j in 0..y.len() {
            if !used[j] {
                used[j] = true;
                rec(
                    i + 1,
                    x,
                    y,
                    used,
                    s,
                    penalty,
                    loc + (x[i] - y[j]).norm().powf(s.order),
                    pairs + 1,
                    best,
                );
                used[j] = false;
            }
        }
    }
    let mut best = (f64::INFINITY, 0.0, 0);
    rec(
        0,
        x,
        y,
        &mut vec![false; y.len()],
        s,
        penalty,
        0.0,
        0,
        &mut best,
    );
    (best.0.powf(1.0 / s.order), best.1, best.2)
}

/// OSPA's definition by brute force over every injection of the smaller set.
fn brute_force_ospa(x: &[P], y: &[P], s: &MetricSettings) -> f64 {
    let (a, b) = if x.len() <= y.len() { (x, y) } else { (y, x) };
    if b.is_empty() {
        return 0.0;
    }
    fn rec(
        i: usize,
        a: &[P],
        b: &[P],
        used: &mut Vec<bool>,
        s: &MetricSettings,
        sum: f64,
        best: &mut f64,
    ) {
        if i == a.len() {
            *best = best.min(sum);
            return;
        }
        for j in 0..b.len() {
            if !used[j] {
                used[j] = true;
                rec(
                    i + 1,
                    a,
                    b,
                    used,
                    s,
                    sum + (a[i] - b[j]).norm().min(s.cutoff).powf(s.order),
                    best,
                );
                used[j] = false;
            }
        }
    }
    let mut best = f64::INFINITY;
    rec(0, a, b, &mut vec![false; b.len()], s, 0.0, &mut best);
    let cp = s.cutoff.powf(s.order);
    ((best + cp * (b.len() - a.len()) as f64) / b.len() as f64).powf(1.0 / s.order)
}

fn random_sets(seed: u64) -> Vec<(Vec<P>, Vec<P>, MetricSettings)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..300)
        .map(|c| {
            let mut set = |n: usize| -> Vec<P> {
                (0..n)
                    .map(|_| Vector2::new(rng.random_range(0.0..30.0), rng.random_range(0.0..30.0)))
                    .collect()
            };
            let x = set(c % 5);
            let y = set((c / 5) % 6);
            let settings = s(rng.random_range(2.0..20.0), [1.0, 2.0, 3.0][c % 3]);
            (x, y, settings)
        })
        .collect()
}

#[test]
fn gospa_and_its_parts_match_brute_force() {
    for (x, y, st) in random_sets(1) {
        let g = gospa(&x, &y, &st).unwrap();
        let (d, loc, pairs) = brute_force_gospa(&x, &y, &st, 0.5);
        assert!(
            (g.distance - d).abs() < 1e-9 * (1.0 + d),
            "{} vs {d}",
            g.distance
        );
        // Parts: the same optimum's localisation and counts (ties between optima with
        // different splits have probability zero on continuous random points).
        assert!((g.localisation - loc).abs() < 1e-9 * (1.0 + loc));
        let half = st.cutoff.powf(st.order) / 2.0;
        assert!((g.missed - half * (x.len() - pairs) as f64).abs() < 1e-9 * (1.0 + g.missed));
        assert!(
            (g.false_tracks - half * (y.len() - pairs) as f64).abs()
                < 1e-9 * (1.0 + g.false_tracks)
        );
        let sum = g.localisation + g.missed + g.false_tracks;
        assert!((sum.powf(1.0 / st.order) - g.distance).abs() < 1e-12 * (1.0 + g.distance));
    }
}

#[test]
fn ospa_matches_brute_force() {
    for (x, y, st) in random_sets(2) {
        let o = ospa(&x, &y, &st).unwrap();
        let want = brute_force_ospa(&x, &y, &st);
        assert!((o - want).abs() < 1e-9 * (1.0 + want), "{o} vs {want}");
        assert!(o <= st.cutoff + 1e-12);
    }
}

#[test]
fn bad_metric_settings_and_points_are_typed_errors() {
    let x = pts(&[(0.0, 0.0)]);
    for (c, p, name) in [
        (0.0, 2.0, "cutoff"),
        (f64::NAN, 2.0, "cutoff"),
        (1.0, 0.5, "order"),
        (1.0, f64::INFINITY, "order"),
    ] {
        assert!(
            matches!(gospa(&x, &x, &s(c, p)), Err(Error::InvalidParameter { name: n, .. }) if n == name)
        );
        assert!(
            matches!(ospa(&x, &x, &s(c, p)), Err(Error::InvalidParameter { name: n, .. }) if n == name)
        );
    }
    let bad = pts(&[(0.0, 0.0), (f64::NAN, 0.0)]);
    assert_eq!(
        gospa(&x, &bad, &s(1.0, 2.0)).unwrap_err(),
        Error::NonFinite {
            row: 1,
            k: 0,
            component: 0
        }
    );
}

/// Two targets over six scans. Target 0: ids 1, 1, 2 (switch), unmatched, 1 (switch,
/// across the gap), 1: 2 switches. Target 1: id 3, 3, absent, absent, 3, 3: none.
fn id_case() -> (Vec<Vec<Option<P>>>, Vec<Vec<(u64, P)>>) {
    let a = |x: f64| Some(Vector2::new(x, 0.0));
    let b = |x: f64| Some(Vector2::new(x, 100.0));
    let truth = vec![
        vec![a(0.0), b(0.0)],
        vec![a(1.0), b(1.0)],
        vec![a(2.0), None],
        vec![a(3.0), None],
        vec![a(4.0), b(4.0)],
        vec![a(5.0), b(5.0)],
    ];
    let e = |id: u64, x: f64, y: f64| (id, Vector2::new(x, y));
    let estimates = vec![
        vec![e(1, 0.5, 0.0), e(3, 0.0, 99.0)],
        vec![e(1, 1.2, 0.0), e(3, 1.0, 101.0)],
        vec![e(2, 2.1, 0.0)],
        vec![e(2, 60.0, 0.0)], // too far from target 0 (c = 10): unmatched
        vec![e(1, 4.0, 1.0), e(3, 4.0, 100.0)],
        vec![e(1, 5.0, 0.0), e(3, 5.5, 100.0)],
    ];
    (truth, estimates)
}

#[test]
fn id_switches_match_hand_count() {
    let (truth, est) = id_case();
    // Target 0: 1 → 2 at scan 3, (unmatched at 4), 2 → 1 at scan 5: 2. Target 1: 0.
    assert_eq!(id_switches(&truth, &est, &s(10.0, 2.0)).unwrap(), 2);
}

/// A count that compares the ids of consecutive scans only (forgetting a target's id
/// when it is unmatched) gives 1 on the same case, missing the switch across the gap at
/// scan 5: the hand count rejects it.
#[test]
fn id_switch_hand_count_rejects_count_reset_by_gaps() {
    let (truth, est) = id_case();
    let c = s(10.0, 2.0);
    let mut count = 0;
    let mut previous: Vec<Option<u64>> = vec![None; 2];
    for (t, e) in truth.iter().zip(&est) {
        let present: Vec<usize> = (0..2).filter(|&i| t[i].is_some()).collect();
        let xs: Vec<P> = present.iter().map(|&i| t[i].unwrap()).collect();
        let ys: Vec<P> = e.iter().map(|p| p.1).collect();
        let g = gospa(&xs, &ys, &c).unwrap();
        let mut now: Vec<Option<u64>> = vec![None; 2];
        for (r, a) in g.assigned.iter().enumerate() {
            if let Some(j) = a {
                now[present[r]] = Some(e[*j].0);
            }
        }
        for i in 0..2 {
            if let (Some(p), Some(n)) = (previous[i], now[i])
                && p != n
            {
                count += 1;
            }
        }
        previous = now;
    }
    assert_eq!(count, 1);
    assert_ne!(count, 2);
}

#[test]
fn id_switches_reject_mismatched_scan_counts() {
    let (truth, mut est) = id_case();
    est.pop();
    assert!(matches!(
        id_switches(&truth, &est, &s(10.0, 2.0)),
        Err(Error::DimensionMismatch { .. })
    ));
}
