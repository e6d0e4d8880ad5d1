//! The comparison of the default planner with the baselines at equal evaluation budgets,
//! on fresh values (docs/planner-baselines.md), and the default planner's gap to a long
//! search. Heavy: run with
//!
//! ```text
//! cargo test -p planner --test baselines_table -- --ignored --nocapture
//! ```
//!
//! For each problem (the paper-like 3 x 6, a 10 x 15), utility (eq. 10, eq. 11) and
//! seed: the default planner (`SeedAndClimb::default()`, 200 planning scenarios) spends
//! `B` evaluations; greedy, random shooting and the cross-entropy method get the same `B`
//! on the same scenarios. Every plan is then evaluated on 5000 common fresh scenarios
//! (an independent stream), and the default planner's paired gain over each, with its
//! paired standard error, is reported. The long search: the best (on 1000 other
//! scenarios) of a cross-entropy run from coasting and one warm-started at the default
//! plan, each of `L` evaluations; its fresh gain over the default plan is the gap.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use nalgebra::{Matrix4, Vector4};
use planner::{
    CrossEntropy, Greedy, NoFlyZone, NoFlyZones, Plan, Planner, PlanningScenarios, Problem,
    RandomShooting, SeedAndClimb, scenario_values,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::Gaussian;
use utility::{ClosestDrone, Kernel, RadiusTiers, TierSettings, Utility};

fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Ten drones at rest around the target at bearings `36° i + 17°` and distances
/// `40 + 40 i` m, `i = 0..10`.
fn ring(n: usize) -> Vec<Gaussian<f64, 4>> {
    (0..n)
        .map(|i| {
            let a = (36.0 * i as f64 + 17.0).to_radians();
            let d = 40.0 + 40.0 * i as f64;
            Gaussian::new(
                Vector4::new(d * a.cos(), d * a.sin(), 0.0, 0.0),
                Matrix4::identity(),
            )
            .unwrap()
        })
        .collect()
}

/// Mean and standard error of `a_s - b_s`.
fn paired(a: &[f64], b: &[f64]) -> (f64, f64) {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len() as f64;
    let m = d.iter().sum::<f64>() / n;
    let v = d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (v / n).sqrt())
}

fn mean(a: &[f64]) -> (f64, f64) {
    let z = vec![0.0; a.len()];
    paired(a, &z)
}

/// A problem of the table: label, drones, horizon, utility, the long search's budget.
type Case<'a> = (
    &'a str,
    &'a [Gaussian<f64, 4>],
    usize,
    &'a (dyn Utility<2> + Sync),
    usize,
);

struct Row {
    label: String,
    budget: usize,
    fresh: Vec<(f64, f64)>,
    gains: Vec<(f64, f64)>,
    gap: (f64, f64),
}

fn compare(
    label: &str,
    starts: &[Gaussian<f64, 4>],
    t: usize,
    u: &(dyn Utility<2> + Sync),
    seed: u64,
    long: usize,
) -> Row {
    compare_in(label, starts, t, u, seed, long, None)
}

/// [`compare`] in an airspace (zones and a separation), every plan checked admissible;
/// `long = 0` skips the long search (the gap is then `NaN`).
fn compare_in(
    label: &str,
    starts: &[Gaussian<f64, 4>],
    t: usize,
    u: &(dyn Utility<2> + Sync),
    seed: u64,
    long: usize,
    airspace: Option<(&NoFlyZones, f64)>,
) -> Row {
    let f = forecast(t);
    let models = [drone()];
    let make = |n: usize| {
        let p = Problem::new(&models, starts, &f, t, u)
            .unwrap()
            .with_evaluation(evaluation(n))
            .unwrap();
        match airspace {
            Some((z, sep)) => p.with_no_fly(z).unwrap().with_separation(sep).unwrap(),
            None => p,
        }
    };
    let problem = make(200);
    let mut r = rng(seed, 0);
    let scenarios = PlanningScenarios::draw(&problem, &mut r).unwrap();
    let mut obs = planner::NoObserver;
    let default = SeedAndClimb::default()
        .plan_on(&problem, &scenarios, &mut r, &mut obs)
        .unwrap();
    let b = default.stats().evaluations;
    let greedy = Greedy::with_budget(b)
        .plan_on(&problem, &scenarios, &mut r, &mut obs)
        .unwrap();
    let shooting = RandomShooting { max_evaluations: b }
        .plan_on(&problem, &scenarios, &mut r, &mut obs)
        .unwrap();
    let cem = CrossEntropy::with_budget(b)
        .plan_on(&problem, &scenarios, &mut r, &mut obs)
        .unwrap();
    if let Some((_, sep)) = airspace {
        for p in [&default, &greedy, &shooting, &cem] {
            assert!(p.zone_violations().is_empty(), "{label} {seed}");
            assert!(p.closest_approach().unwrap().lower >= sep - 1e-9);
        }
    }
    // The long search, on its own 1000 scenarios.
    let best_long: Option<Plan<2>> = (long > 0).then(|| {
        let long_problem = make(1000);
        let long_scn = PlanningScenarios::draw(&long_problem, &mut rng(seed, 2)).unwrap();
        let cold = CrossEntropy {
            population: 100,
            ..CrossEntropy::with_budget(long)
        }
        .plan_on(&long_problem, &long_scn, &mut rng(seed, 3), &mut obs)
        .unwrap();
        let warm_commands = default.all_commands().to_vec();
        let warm_problem = make(1000).with_warm_start(&warm_commands).unwrap();
        let warm = CrossEntropy {
            population: 100,
            initial_std: 0.05,
            ..CrossEntropy::with_budget(long)
        }
        .plan_on(&warm_problem, &long_scn, &mut rng(seed, 4), &mut obs)
        .unwrap();
        if cold.expected().mean > warm.expected().mean {
            cold
        } else {
            warm
        }
    });
    // Fresh, common scenarios for every plan.
    let fresh_problem = make(5000);
    let fresh = PlanningScenarios::draw(&fresh_problem, &mut rng(seed, 1)).unwrap();
    let values = |p: &Plan<2>| scenario_values(&fresh_problem, &fresh, p.all_commands()).unwrap();
    let d = values(&default);
    let others: Vec<Vec<f64>> = [&greedy, &shooting, &cem].map(values).into();
    let gap = best_long
        .as_ref()
        .map_or((f64::NAN, f64::NAN), |l| paired(&values(l), &d));
    Row {
        label: format!("{label}, seed {seed}"),
        budget: b,
        fresh: std::iter::once(mean(&d))
            .chain(others.iter().map(|o| mean(o)))
            .collect(),
        gains: others.iter().map(|o| paired(&d, o)).collect(),
        gap,
    }
}

#[test]
#[ignore = "heavy: the comparison table of docs/planner-baselines.md"]
fn default_planner_against_the_baselines_at_equal_budgets() {
    let k = Kernel::gaussian(20.0).unwrap();
    let closest = ClosestDrone::new(k);
    let tiers = RadiusTiers::new(k, TierSettings::default()).unwrap();
    let paper = starts(&[20.0, 70.0, 130.0]);
    let ring10 = ring(10);
    println!(
        "| problem | B | default | greedy | random shooting | CEM | default - greedy | default - shooting | default - CEM | long search - default |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut worst = f64::INFINITY;
    let cases: [Case<'_>; 4] = [
        ("3x6 eq. 10", &paper, 6, &closest, 10_000),
        ("3x6 eq. 11", &paper, 6, &tiers, 10_000),
        ("10x15 eq. 10", &ring10, 15, &closest, 4_000),
        ("10x15 eq. 11", &ring10, 15, &tiers, 4_000),
    ];
    for (label, s, t, u, long) in cases {
        for seed in [1, 2] {
            let r = compare(label, s, t, u, seed, long);
            let f: Vec<String> = r
                .fresh
                .iter()
                .map(|(m, s)| format!("{m:.3} ± {s:.3}"))
                .collect();
            let g: Vec<String> = r
                .gains
                .iter()
                .map(|(m, s)| format!("{m:+.3} ± {s:.3} ({:.1} SE)", m / s))
                .collect();
            for (m, s) in &r.gains {
                worst = worst.min(m / s);
            }
            println!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:+.3} ± {:.3} |",
                r.label, r.budget, f[0], f[1], f[2], f[3], g[0], g[1], g[2], r.gap.0, r.gap.1
            );
        }
    }
    println!("smallest gain: {worst:.1} paired SE");
    // The claim of docs/planner-baselines.md: the default planner beats every baseline
    // by at least 2 paired standard errors on every row.
    assert!(worst >= 2.0, "smallest gain {worst} paired SE");
}

/// An airspace row's problem: label, drones, horizon, utility, zones.
type ZonedCase<'a> = (
    &'a str,
    &'a [Gaussian<f64, 4>],
    usize,
    &'a (dyn Utility<2> + Sync),
    &'a NoFlyZones,
);

/// The zones of the airspace rows: for 3x6 a wall between the near drone (20 m south,
/// north of it) and the other two; for 10x15 a square west of the target (between the
/// drones at bearings 161° and 197° and the target) and a bar south of it (across the
/// drone at 269°). Separation 10 m in both.
fn zones_3x6() -> NoFlyZones {
    NoFlyZones::from_zones(vec![
        NoFlyZone::new(
            "wall",
            &[[-30.0, -50.0], [30.0, -50.0], [30.0, -42.0], [-30.0, -42.0]],
        )
        .unwrap(),
    ])
    .unwrap()
}

fn zones_10x15() -> NoFlyZones {
    NoFlyZones::from_zones(vec![
        NoFlyZone::new(
            "west",
            &[
                [-120.0, -30.0],
                [-60.0, -30.0],
                [-60.0, 30.0],
                [-120.0, 30.0],
            ],
        )
        .unwrap(),
        NoFlyZone::new(
            "south",
            &[
                [-40.0, -200.0],
                [40.0, -200.0],
                [40.0, -150.0],
                [-40.0, -150.0],
            ],
        )
        .unwrap(),
    ])
    .unwrap()
}

/// The airspace rows of docs/planner-baselines.md: the same comparison with the zones
/// above and a 10 m separation (no long search). Heavy:
///
/// ```text
/// cargo test -p planner --test baselines_table airspace -- --ignored --nocapture
/// ```
#[test]
#[ignore = "heavy: the airspace rows of docs/planner-baselines.md"]
fn default_planner_against_the_baselines_in_an_airspace() {
    let k = Kernel::gaussian(20.0).unwrap();
    let closest = ClosestDrone::new(k);
    let tiers = RadiusTiers::new(k, TierSettings::default()).unwrap();
    let paper = starts(&[20.0, 70.0, 130.0]);
    let ring10 = ring(10);
    let (z3, z10) = (zones_3x6(), zones_10x15());
    let sep = 10.0;
    println!(
        "| problem (zones + 10 m separation) | B | default | greedy | random shooting | CEM | default - greedy | default - shooting | default - CEM |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let cases: [ZonedCase<'_>; 4] = [
        ("3x6 eq. 10, wall", &paper, 6, &closest, &z3),
        ("3x6 eq. 11, wall", &paper, 6, &tiers, &z3),
        ("10x15 eq. 10, west + south", &ring10, 15, &closest, &z10),
        ("10x15 eq. 11, west + south", &ring10, 15, &tiers, &z10),
    ];
    let mut below = Vec::new();
    for (label, s, t, u, z) in cases {
        for seed in [1, 2] {
            let r = compare_in(label, s, t, u, seed, 0, Some((z, sep)));
            let f: Vec<String> = r
                .fresh
                .iter()
                .map(|(m, s)| format!("{m:.3} ± {s:.3}"))
                .collect();
            let g: Vec<String> = r
                .gains
                .iter()
                .map(|(m, s)| format!("{m:+.3} ± {s:.3} ({:.1} SE)", m / s))
                .collect();
            for (name, (m, s)) in ["greedy", "shooting", "CEM"].iter().zip(&r.gains) {
                if m / s < 2.0 {
                    below.push(format!("{}: {name} {:.1} SE", r.label, m / s));
                }
            }
            println!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.label, r.budget, f[0], f[1], f[2], f[3], g[0], g[1], g[2]
            );
        }
    }
    // Reported, not asserted: the doc says where the default does not win by 2 SE.
    println!("below 2 paired SE: {below:?}");
}
