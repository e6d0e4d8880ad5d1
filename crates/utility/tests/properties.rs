//! Identities of the utilities as properties: order, translation and rotation
//! invariance, monotonicity of eq. 10, the jumps of the hard counts exactly at the radii,
//! and the logistic counts tending to the hard ones.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::{BOUND_SLACK, FORMULA, INVARIANCE, JUMP, REORDER};
use nalgebra::{Rotation2, Vector2};
use proptest::prelude::*;
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Edge, Kernel, KernelShape, RadiusTiers,
    TierSettings, Utility,
};

fn point() -> impl Strategy<Value = Vector2<f64>> {
    (-500.0..500.0f64, -500.0..500.0f64).prop_map(|(x, y)| Vector2::new(x, y))
}

fn kernel() -> impl Strategy<Value = Kernel> {
    (
        prop_oneof![
            Just(KernelShape::Gaussian),
            Just(KernelShape::Cauchy),
            Just(KernelShape::Exponential)
        ],
        5.0..300.0f64,
    )
        .prop_map(|(s, l)| Kernel::new(s, l).unwrap())
}

fn tier_settings(edge: Edge) -> impl Strategy<Value = TierSettings> {
    (
        1.0..100.0f64,
        0.0..300.0f64,
        0.0..2.0f64,
        0.0..2.0f64,
        0usize..4,
        0usize..6,
    )
        .prop_map(move |(r1, extra, w1, w2, c1, c2)| TierSettings {
            inner_radius: r1,
            outer_radius: r1 + extra,
            inner_weight: w1,
            outer_weight: w2,
            inner_cap: c1,
            outer_cap: c2,
            edge,
        })
}

fn area_settings(edge: Edge) -> impl Strategy<Value = AreaSettings> {
    (
        1.0..60.0f64,
        0.0..2.0f64,
        1.0..100.0f64,
        1.0..80.0f64,
        0.0..2.0f64,
        0usize..4,
    )
        .prop_map(move |(rc, wc, gap, half, wb, cap)| AreaSettings {
            close_radius: rc,
            close_weight: wc,
            standoff_radius: rc + gap + half,
            band_half_width: half,
            band_weight: wb,
            band_cap: cap,
            edge,
        })
}

fn edge() -> impl Strategy<Value = Edge> {
    prop_oneof![
        Just(Edge::HARD),
        (0.5..20.0f64).prop_map(|w| Edge::logistic(w).unwrap())
    ]
}

/// The radii at which a hard count of these settings jumps.
fn tier_radii(s: &TierSettings) -> Vec<f64> {
    vec![s.inner_radius, s.outer_radius]
}

fn area_radii(s: &AreaSettings) -> Vec<f64> {
    vec![
        s.close_radius,
        s.standoff_radius - s.band_half_width,
        s.standoff_radius + s.band_half_width,
    ]
}

/// Whether every drone is at least `margin` metres from every radius.
fn clear_of(target: &Vector2<f64>, drones: &[Vector2<f64>], radii: &[f64], margin: f64) -> bool {
    drones.iter().all(|p| {
        radii
            .iter()
            .all(|r| ((target - p).norm() - r).abs() > margin)
    })
}

fn all_utilities(k: Kernel, t: TierSettings, a: AreaSettings) -> Vec<Box<dyn Utility<2>>> {
    vec![
        Box::new(ClosestDrone::new(k)),
        Box::new(RadiusTiers::new(k, t).unwrap()),
        Box::new(AreaSurveillance::new(k, a).unwrap()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xc91e9fd2),
        ..ProptestConfig::default()
    })]

    #[test]
    fn utilities_do_not_depend_on_the_order_of_the_drones(
        k in kernel(), e in edge(),
        t in tier_settings(Edge::HARD), a in area_settings(Edge::HARD),
        target in point(), drones in prop::collection::vec(point(), 0..8),
        seed in any::<u64>(),
    ) {
        let t = TierSettings { edge: e, ..t };
        let a = AreaSettings { edge: e, ..a };
        let mut shuffled = drones.clone();
        // A seeded Fisher-Yates shuffle by a simple LCG (no generator needed here).
        let mut s = seed | 1;
        for i in (1..shuffled.len()).rev() {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            shuffled.swap(i, (s >> 33) as usize % (i + 1));
        }
        for u in all_utilities(k, t, a) {
            let x = u.instantaneous(&target, &drones);
            let y = u.instantaneous(&target, &shuffled);
            // Sums of at most 8 terms of order 1 in another order.
            prop_assert!((x - y).abs() <= REORDER * (1.0 + x.abs()), "{x} vs {y}");
        }
    }

    #[test]
    fn utilities_are_invariant_to_a_common_translation_and_rotation(
        k in kernel(), e in edge(),
        t in tier_settings(Edge::HARD), a in area_settings(Edge::HARD),
        target in point(), drones in prop::collection::vec(point(), 0..8),
        shift in point(), angle in 0.0..std::f64::consts::TAU,
    ) {
        let t = TierSettings { edge: e, ..t };
        let a = AreaSettings { edge: e, ..a };
        // A hard count flips under rounding only for a drone on a radius.
        prop_assume!(clear_of(&target, &drones, &tier_radii(&t), 1e-6));
        prop_assume!(clear_of(&target, &drones, &area_radii(&a), 1e-6));
        let rot = Rotation2::new(angle);
        let move_ = |p: &Vector2<f64>| rot * p + shift;
        let moved: Vec<_> = drones.iter().map(move_).collect();
        for u in all_utilities(k, t, a) {
            let x = u.instantaneous(&target, &drones);
            let y = u.instantaneous(&move_(&target), &moved);
            prop_assert!((x - y).abs() <= INVARIANCE, "{x} vs {y}");
        }
    }

    #[test]
    fn closest_drone_utility_never_decreases_when_the_closest_drone_moves_closer(
        k in kernel(), target in point(),
        drones in prop::collection::vec(point(), 1..8), lambda in 0.0..1.0f64,
    ) {
        let u = ClosestDrone::new(k);
        let before = u.instantaneous(&target, &drones);
        let i = (0..drones.len())
            .min_by(|&i, &j| (target - drones[i]).norm().total_cmp(&(target - drones[j]).norm()))
            .unwrap();
        let mut closer = drones.clone();
        closer[i] = target + (drones[i] - target) * lambda;
        let after = u.instantaneous(&target, &closer);
        prop_assert!(after >= before, "{after} < {before}");
        // F is strictly decreasing: a real step closer is a real gain while F has not
        // underflowed (distances within a few length scales).
        let d = (target - drones[i]).norm();
        if lambda < 0.9 && d > 1.0 && d < 3.0 * k.length_scale() {
            prop_assert!(after > before, "{after} <= {before}");
        }
    }

    #[test]
    fn hard_tier_counts_jump_exactly_at_r1_and_r2(
        k in kernel(), t in tier_settings(Edge::HARD),
        target in point(), angle in 0.0..std::f64::consts::TAU,
    ) {
        let t = TierSettings { inner_cap: t.inner_cap.max(1), outer_cap: t.outer_cap.max(1), ..t };
        prop_assume!(t.outer_radius > t.inner_radius * (1.0 + 1e-6));
        let u = RadiusTiers::new(k, t).unwrap();
        let dir = Vector2::new(angle.cos(), angle.sin());
        let at = |d: f64| u.instantaneous(&target, &[target + dir * d]);
        for (r, w) in [(t.inner_radius, t.inner_weight), (t.outer_radius, t.outer_weight)] {
            // Relative 1e-9 steps: the kernel moves by < 1e-8, a count by 0 or 1.
            let (inside, outside) = (r * (1.0 - 1e-9), r * (1.0 + 1e-9));
            prop_assert!((at(inside) - at(outside) - w).abs() < JUMP, "jump at {r}");
        }
        // No jump between the radii or beyond them.
        let mid = 0.5 * (t.inner_radius + t.outer_radius);
        prop_assert!((at(mid * (1.0 - 1e-9)) - at(mid * (1.0 + 1e-9))).abs() < JUMP);
        let far = t.outer_radius * 2.0;
        prop_assert!((at(far * (1.0 - 1e-9)) - at(far * (1.0 + 1e-9))).abs() < JUMP);
    }

    #[test]
    fn hard_area_counts_jump_exactly_at_the_close_radius_and_the_band_edges(
        k in kernel(), a in area_settings(Edge::HARD),
        target in point(), angle in 0.0..std::f64::consts::TAU,
    ) {
        let a = AreaSettings { band_cap: a.band_cap.max(1), ..a };
        let u = AreaSurveillance::new(k, a).unwrap();
        let dir = Vector2::new(angle.cos(), angle.sin());
        let at = |d: f64| u.instantaneous(&target, &[target + dir * d]);
        let (inner, outer) = (a.standoff_radius - a.band_half_width, a.standoff_radius + a.band_half_width);
        let step = |r: f64| at(r * (1.0 - 1e-9)) - at(r * (1.0 + 1e-9));
        if inner > a.close_radius * (1.0 + 1e-6) {
            prop_assert!((step(a.close_radius) - a.close_weight).abs() < JUMP);
            prop_assert!((step(inner) + a.band_weight).abs() < JUMP);
        }
        prop_assert!((step(outer) - a.band_weight).abs() < JUMP);
    }

    #[test]
    fn logistic_counts_tend_to_the_hard_counts_as_the_width_goes_to_zero(
        k in kernel(), t in tier_settings(Edge::HARD), a in area_settings(Edge::HARD),
        target in point(), drones in prop::collection::vec(point(), 0..8),
    ) {
        // Every drone at least 1 m from every edge: the logistic error of one count is
        // below e^{-1/w}, so at w = 0.01 m it is below 1e-43.
        prop_assume!(clear_of(&target, &drones, &tier_radii(&t), 1.0));
        prop_assume!(clear_of(&target, &drones, &area_radii(&a), 1.0));
        let hard_t = RadiusTiers::new(k, t).unwrap().instantaneous(&target, &drones);
        let hard_a = AreaSurveillance::new(k, a).unwrap().instantaneous(&target, &drones);
        // |σ(z) - 1[z > 0]| = σ(-|z|) <= e^{-|z|}, a band is off by at most two such
        // terms, and min(., cap) is 1-Lipschitz: with the smallest margin m to an edge,
        // |U_soft - U_hard| <= (w1 + w2) M e^{-m/w} (tiers), (w_c + 2 w_b) M e^{-m/w} (area).
        let margin = drones
            .iter()
            .flat_map(|p| {
                let d = (target - p).norm();
                tier_radii(&t).into_iter().chain(area_radii(&a)).map(move |r| (d - r).abs())
            })
            .fold(f64::INFINITY, f64::min);
        let m = drones.len() as f64;
        let mut last = (f64::INFINITY, f64::INFINITY);
        for w in [10.0, 1.0, 0.1, 0.01] {
            let e = Edge::logistic(w).unwrap();
            let st = RadiusTiers::new(k, TierSettings { edge: e, ..t }).unwrap();
            let sa = AreaSurveillance::new(k, AreaSettings { edge: e, ..a }).unwrap();
            let errs = (
                (st.instantaneous(&target, &drones) - hard_t).abs(),
                (sa.instantaneous(&target, &drones) - hard_a).abs(),
            );
            let decay = (-margin / w).exp();
            let bound_t = (t.inner_weight + t.outer_weight) * m * decay + BOUND_SLACK;
            let bound_a = (a.close_weight + 2.0 * a.band_weight) * m * decay + BOUND_SLACK;
            prop_assert!(errs.0 <= bound_t, "tiers, w = {w}: {} > {bound_t}", errs.0);
            prop_assert!(errs.1 <= bound_a, "area, w = {w}: {} > {bound_a}", errs.1);
            last = errs;
        }
        prop_assert!(last.0 < BOUND_SLACK && last.1 < BOUND_SLACK, "{last:?}");
    }
}

/// Target paths, the strategy's positions, per-scenario noise offsets, `H`, `M`, and the
/// radii `[r1, r2, r_c, inner band edge, outer band edge]`.
type EngineCase = (
    Vec<Vec<Vector2<f64>>>,
    Vec<Vector2<f64>>,
    Option<Vec<Vec<Vector2<f64>>>>,
    usize,
    usize,
    [f64; 5],
);

/// One randomly built case for the engine-vs-loop property: every coordinate, offset and
/// radius is a multiple of 1/2 and every on-edge target is a drone plus `(3k, 4k)` for a
/// radius `5k`, so a drone exactly on `r1`, `r2` or a band edge is at squared distance
/// exactly `r²` in both code paths.
fn engine_case(seed: u64) -> EngineCase {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let n = rng.random_range(2..10usize);
    let h = rng.random_range(1..4usize);
    let m = rng.random_range(0..4usize);
    let half = |rng: &mut rand_chacha::ChaCha8Rng, lo: i32, hi: i32| {
        f64::from(rng.random_range(lo..hi)) * 0.5
    };
    // Radii 5k: r1 <= r2; band edges rc < inner < outer.
    let k1 = rng.random_range(1..10i32);
    let k2 = k1 + rng.random_range(0..10i32);
    let kc = rng.random_range(1..8i32);
    let ki = kc + rng.random_range(1..6i32);
    let ko = ki + rng.random_range(1..8i32);
    let radii = [k1, k2, kc, ki, ko].map(|k| 5.0 * f64::from(k));
    let drones: Vec<Vector2<f64>> = (0..h * m)
        .map(|_| Vector2::new(half(&mut rng, -200, 200), half(&mut rng, -200, 200)))
        .collect();
    let noisy = rng.random_bool(0.5);
    let noise: Option<Vec<Vec<Vector2<f64>>>> = noisy.then(|| {
        (0..n)
            .map(|_| {
                (0..h * m)
                    .map(|_| Vector2::new(half(&mut rng, -8, 8), half(&mut rng, -8, 8)))
                    .collect()
            })
            .collect()
    });
    let paths = (0..n)
        .map(|s| {
            (0..h)
                .map(|step| {
                    if m > 0 && rng.random_bool(0.8) {
                        let j = rng.random_range(0..m);
                        let mut p = drones[step * m + j];
                        if let Some(z) = &noise {
                            p += z[s][step * m + j];
                        }
                        let k = radii[rng.random_range(0..5usize)] / 5.0;
                        let (sx, sy) = (
                            if rng.random_bool(0.5) { 1.0 } else { -1.0 },
                            if rng.random_bool(0.5) { 1.0 } else { -1.0 },
                        );
                        p + Vector2::new(sx * 3.0 * k, sy * 4.0 * k)
                    } else {
                        Vector2::new(half(&mut rng, -200, 200), half(&mut rng, -200, 200))
                    }
                })
                .collect()
        })
        .collect();
    (paths, drones, noise, h, m, radii)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xc91e9fd3),
        ..ProptestConfig::default()
    })]

    /// The vectorised `values_into` / `accumulate` against the per-scenario `mission`
    /// loop (the trait's scalar definition), with drones exactly on r1, r2 and the band
    /// edges, hard and logistic edges, with and without execution noise.
    #[test]
    fn vectorised_engine_matches_the_mission_loop_with_drones_on_the_edges(
        seed in any::<u64>(), k in kernel(),
        width in prop_oneof![Just(0.25f64), Just(2.0), Just(10.0)], gamma in 0.5..1.0f64,
    ) {
        use utility::{Discount, Evaluator, Scenarios, Strategy as Plan};
        let (paths, drones, noise, h, m, [r1, r2, rc, inner, outer]) = engine_case(seed);
        let mut scenarios = Scenarios::<2>::from_paths(h, &paths).unwrap();
        if let Some(z) = &noise {
            scenarios = scenarios
                .with_drone_noise(m, |s, out| {
                    out.copy_from_slice(&z[s]);
                    Ok(())
                })
                .unwrap();
        }
        let plan = Plan::new(&drones, h).unwrap();
        let discount = Discount::new(gamma).unwrap();
        let mut eval = Evaluator::new(&scenarios);
        for edge in [Edge::HARD, Edge::logistic(width).unwrap()] {
            let t = TierSettings { inner_radius: r1, outer_radius: r2, inner_cap: 1, outer_cap: 2, edge, ..TierSettings::default() };
            let a = AreaSettings {
                close_radius: rc,
                standoff_radius: 0.5 * (inner + outer),
                band_half_width: 0.5 * (outer - inner),
                band_cap: 2,
                edge,
                ..AreaSettings::default()
            };
            for u in all_utilities(k, t, a) {
                let mut values = vec![0.0; paths.len()];
                eval.values_into(&u, &plan, discount, &mut values).unwrap();
                for (s, path) in paths.iter().enumerate() {
                    let noisy: Vec<Vector2<f64>> = match &noise {
                        None => drones.clone(),
                        Some(z) => drones.iter().zip(&z[s]).map(|(p, o)| p + o).collect(),
                    };
                    let want = u.mission(path, &Plan::new(&noisy, h).unwrap(), discount).unwrap();
                    prop_assert!(
                        common::close(values[s], want, common::tolerance::ENGINE_VS_LOOP),
                        "scenario {s}: {} vs {want}", values[s]
                    );
                }
            }
        }
    }
}

/// The per-drone lanes of `u` for drones at the squared distances `qs`, combined (max
/// and sums in drone order) and finished: the utility through its decomposition.
fn through_lanes(u: &dyn Utility<2>, qs: &[f64]) -> f64 {
    let lanes = u.separable().expect("built-in utilities decompose");
    let k = lanes.sum_lanes();
    assert!(k <= utility::MAX_SUM_LANES);
    let (mut best, mut sums) = ([lanes.empty_best()], vec![0.0; k]);
    for &q in qs {
        let (mut b, mut n) = ([f64::NAN], vec![f64::NAN; k]);
        lanes.lanes_into(&[q], &mut b, &mut n);
        best[0] = best[0].max(b[0]);
        for (a, x) in sums.iter_mut().zip(&n) {
            *a += x;
        }
    }
    let mut value = [0.25];
    lanes.finish_into(&best, &sums, 2.0, &mut value);
    (value[0] - 0.25) / 2.0
}

/// Every utility of `(k, t, a)` through the per-drone lanes against `instantaneous`.
fn lanes_match_instantaneous(
    k: Kernel,
    t: TierSettings,
    a: AreaSettings,
    target: &Vector2<f64>,
    drones: &[Vector2<f64>],
) -> Result<(), TestCaseError> {
    let qs: Vec<f64> = drones.iter().map(|p| (target - p).norm_squared()).collect();
    for u in all_utilities(k, t, a) {
        let want = u.instantaneous(target, drones);
        let got = through_lanes(u.as_ref(), &qs);
        // F per drone instead of at the minimum (the same value, or within the kernel's
        // 4 ulps), sums of at most 8 counts in the same order, and the offset and weight
        // of the finish undone: a few roundings on order-1 values.
        prop_assert!(
            (got - want).abs() <= FORMULA * (1.0 + want.abs()),
            "{got} vs {want}"
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xc91e9fd4),
        ..ProptestConfig::default()
    })]

    /// The decomposition over drones (`Utility::separable`) is the utility: the oracle is
    /// `instantaneous`, which takes the minimum distance first and counts per drone.
    #[test]
    fn per_drone_lanes_reproduce_every_utility(
        k in kernel(), e in edge(),
        t in tier_settings(Edge::HARD), a in area_settings(Edge::HARD),
        target in point(), drones in prop::collection::vec(point(), 0..8),
    ) {
        let t = TierSettings { edge: e, ..t };
        let a = AreaSettings { edge: e, ..a };
        lanes_match_instantaneous(k, t, a, &target, &drones)?;
    }

    /// A drone exactly on a radius is counted by the lanes as by the utility (the edges
    /// are the hard counts' `<=` / `>=`).
    #[test]
    fn per_drone_lanes_count_drones_on_the_radii_like_the_utility(
        k in kernel(), t in tier_settings(Edge::HARD), a in area_settings(Edge::HARD),
        pick in 0usize..5, extra in prop::collection::vec(point(), 0..4),
    ) {
        let radii = [t.inner_radius, t.outer_radius, a.close_radius,
            a.standoff_radius - a.band_half_width, a.standoff_radius + a.band_half_width];
        let target = Vector2::new(3.0, -2.0);
        let mut drones = vec![target + Vector2::new(radii[pick], 0.0)];
        drones.extend(extra);
        lanes_match_instantaneous(k, t, a, &target, &drones)?;
    }

    /// `Scenarios::squared_distances_into`, `target_component` and `noise_component`
    /// against the scenarios' own per-scenario target and offset accessors.
    #[test]
    fn scenario_squared_distances_match_the_accessors(seed in any::<u64>()) {
        use utility::Scenarios;
        let (paths, drones, noise, h, m, _) = engine_case(seed);
        let mut scenarios = Scenarios::<2>::from_paths(h, &paths).unwrap();
        if let Some(z) = &noise {
            scenarios = scenarios
                .with_drone_noise(m, |s, out| {
                    out.copy_from_slice(&z[s]);
                    Ok(())
                })
                .unwrap();
        }
        let mut out = vec![0.0; paths.len()];
        for step in 0..h {
            for c in 0..2 {
                let x = scenarios.target_component(step, c).unwrap();
                for (s, &x) in x.iter().enumerate() {
                    prop_assert_eq!(x, scenarios.target(s, step)[c]);
                }
                for j in 0..m {
                    match scenarios.noise_component(step, j, c) {
                        Some(o) => {
                            for (s, &o) in o.iter().enumerate() {
                                prop_assert_eq!(o, scenarios.drone_offset(s, step, j)[c]);
                            }
                        }
                        None => prop_assert!(noise.is_none()),
                    }
                }
            }
            prop_assert!(scenarios.target_component(step, 2).is_none());
            prop_assert!(scenarios.noise_component(step, m, 0).is_none());
            for j in 0..m {
                let p = drones[step * m + j];
                scenarios.squared_distances_into(step, j, &p, &mut out).unwrap();
                for (s, &q) in out.iter().enumerate() {
                    let want = (scenarios.target(s, step) - (p + scenarios.drone_offset(s, step, j)))
                        .norm_squared();
                    // The same operations in the same order: equal to the bit.
                    prop_assert_eq!(q, want);
                }
            }
        }
    }
}

#[test]
fn scenario_squared_distances_reject_bad_arguments() {
    use utility::{Error, Scenarios};
    let paths = [[Vector2::new(0.0, 0.0)], [Vector2::new(1.0, 0.0)]];
    let s = Scenarios::<2>::from_paths(1, paths)
        .unwrap()
        .with_gaussian_drone_noise(
            2,
            1.0,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1),
        )
        .unwrap();
    let p = Vector2::new(1.0, 1.0);
    let mut out = vec![0.0; 2];
    assert!(matches!(
        s.squared_distances_into(1, 0, &p, &mut out),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        s.squared_distances_into(0, 2, &p, &mut out),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        s.squared_distances_into(0, 0, &p, &mut out[..1]),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        s.squared_distances_into(0, 0, &Vector2::new(f64::NAN, 0.0), &mut out),
        Err(Error::NonFinite { .. })
    ));
    s.squared_distances_into(0, 1, &p, &mut out).unwrap();
}
