//! The paper's collaborative result (section IV, Fig. 3-4), tested where it is a choice
//! and not physics (DESIGN.md, "Planner", last paragraph).
//!
//! Geometry: a target at 30 m/s (east), faster than the drones (`Vmax = 20 m/s`, `g = 1`
//! 1/s): a drone that meets it cannot hold it. Three drones at rest 15 m from the
//! forecast mean `P_2` at bearings `β, β + 120°, β + 240°`, `β ∈ {0°, 40°, 80°}`: every
//! one of them can reach the target at step 2 (checked: the all-rush plan has every
//! drone on `P_2`), so physics does not force an order. Seeds 1 and 2; 500 planning
//! scenarios; fresh values on 4000 independent scenarios.
//!
//! Claims, for a planner `P` (the default [`SeedAndClimb`]):
//!
//! * eq. 10 (closest drone): the rendezvous stagger: the drones' meeting steps (the first
//!   step within [`MEET`] of `P_h`) are not all equal and at no step are all three
//!   within [`MEET`]; and the plan beats the all-rush plan on fresh scenarios by at
//!   least 2 paired standard errors;
//! * eq. 11 with `inner_cap = 3` (up to three drones rewarded within `r1 = 25 m`): more
//!   drones are with the target at once (the most drones within [`MEET`] of `P_h` at one
//!   step) than under eq. 10, on every geometry and seed.
//!
//! Negative controls: eq. 11 with the default `inner_cap = 1` fails the tiers claim;
//! the same claims for [`AllRush`] (every drone to the earliest step
//! all can reach, the plan physics alone suggests) fail. Measured (docs/model/planner.md):
//! eq. 10 gains 1.68-1.81 ± 0.012 over all-rush (> 100 paired SE); eq. 11 cap 3 has all
//! three drones within 12.5 m at one step on every case, eq. 10 at most two. The default
//! tiers (`inner_cap = 1`) do not reproduce the "more eager" behaviour (1 or 2 drones
//! together, as eq. 10): it needs `inner_cap = 3` here. At `inner_cap = 2` the claim is
//! false for these geometries as a property of the utility, not a planner gap: eq. 10
//! already has two drones together (β = 0°, 80°), cap 2 rewards at most two within
//! `r1`, and a long search finds no cap-2 plan with three together (the cap-3 plan is
//! 0.417 ± 0.006 worse under cap 2 at β = 0°, seed 1);
//! `tiers_cap_two_counterexample_is_a_property_of_the_utility` pins it, and
//! `tests/cap_two_grid.rs` settles it by an exhaustive grid search independent of the
//! planner (no cap-2 plan both more eager and better in the failing cells). With 4 and 5
//! drones at caps 2-4 (`eagerness_by_drones_and_cap_table`, ignored) the rule is: eq. 11
//! is more eager when its cap exceeds what the eq. 10 plan already brings together (all
//! 35 such cells; the converse holds in 17 of 19);
//! `tiers_are_more_eager_when_the_cap_exceeds_what_eq_10_brings_together` pins it on
//! two cells (control: the wording "a cap of at least 2" is contradicted).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use nalgebra::{Matrix4, Vector4};
use planner::{
    AllRush, CrossEntropy, NoObserver, Plan, Planner, PlanningScenarios, Problem, SeedAndClimb,
    scenario_values,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{Forecast, Gaussian, KalmanFilter};
use utility::{ClosestDrone, Kernel, RadiusTiers, TierSettings, Utility};

const T: usize = 6;
const BETAS: [f64; 3] = [0.0, 40.0, 80.0];
const SEEDS: [u64; 2] = [1, 2];
/// A drone is with the target when its mean is within this distance of `P_h` (metres):
/// half the inner radius `r1 = 25 m` of eq. 11, well inside the kernel length 20 m.
const MEET: f64 = 12.5;
/// The least paired gain over the all-rush plan, in paired standard errors.
const Z: f64 = 2.0;

fn fast_target() -> Forecast<f64, 4> {
    let now = Gaussian::new(Vector4::new(0.0, 0.0, 30.0, 0.0), Matrix4::identity() * 4.0).unwrap();
    KalmanFilter::new(&target_model())
        .forecast(&now, T)
        .unwrap()
}

fn slow_drone() -> PlanarDrone {
    PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: 1.0,
        vmax: 20.0,
        accel_psd: 0.2,
        fix_std: 2.0,
    })
    .unwrap()
}

/// Three drones at rest 15 m from `P_2` at bearings `β + 120° i`.
fn ring_at_p2(f: &Forecast<f64, 4>, beta: f64) -> Vec<Gaussian<f64, 4>> {
    let p = f.means().nth(1).unwrap();
    (0..3)
        .map(|i| {
            let a = (beta + 120.0 * i as f64).to_radians();
            Gaussian::new(
                Vector4::new(p[0] + 15.0 * a.cos(), p[1] + 15.0 * a.sin(), 0.0, 0.0),
                Matrix4::identity(),
            )
            .unwrap()
        })
        .collect()
}

fn dist(plan: &Plan<2>, i: usize, h: usize) -> f64 {
    (plan.mean_path(i)[h] - plan.target_means()[h]).norm()
}

/// The first step (1-based) drone `i` is within [`MEET`]; `T + 1` if never.
fn meeting_step(plan: &Plan<2>, i: usize) -> usize {
    (0..T)
        .find(|&h| dist(plan, i, h) <= MEET)
        .map_or(T + 1, |h| h + 1)
}

/// The most drones within [`MEET`] of the target at one step.
fn together(plan: &Plan<2>) -> usize {
    (0..T)
        .map(|h| (0..3).filter(|&i| dist(plan, i, h) <= MEET).count())
        .max()
        .unwrap()
}

/// Plans with `planner` and the all-rush plan for `u`; returns (plan, fresh paired gain
/// over all-rush and its standard error).
fn plan_and_gain<P: Planner<4, 2>>(
    planner: &P,
    u: &(dyn Utility<2> + Sync),
    beta: f64,
    seed: u64,
) -> (Plan<2>, f64, f64) {
    let f = fast_target();
    let models = [slow_drone()];
    let s = ring_at_p2(&f, beta);
    let make = |n| {
        Problem::new(&models, &s, &f, T, u)
            .unwrap()
            .with_evaluation(evaluation(n))
            .unwrap()
    };
    let problem = make(500);
    let plan = planner
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(seed))
        .unwrap();
    assert_admissible(&problem, &plan);
    let rush = AllRush::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(seed))
        .unwrap();
    // Precondition: every drone can be on the target at step 2.
    assert_eq!(rush.rendezvous_step(0), Some(2));
    assert!((0..3).all(|i| dist(&rush, i, 1) <= 1e-6));
    let fresh_problem = make(4000);
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(1);
    let fresh = PlanningScenarios::draw(&fresh_problem, &mut r).unwrap();
    let a = scenario_values(&fresh_problem, &fresh, plan.all_commands()).unwrap();
    let b = scenario_values(&fresh_problem, &fresh, rush.all_commands()).unwrap();
    let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    let n = d.len() as f64;
    let m = d.iter().sum::<f64>() / n;
    let se = (d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    (plan, m, se)
}

/// Eq. 11 with the default settings but `inner_cap`.
fn tiers(inner_cap: usize) -> RadiusTiers {
    RadiusTiers::new(
        Kernel::gaussian(20.0).unwrap(),
        TierSettings {
            inner_cap,
            ..TierSettings::default()
        },
    )
    .unwrap()
}

/// Checks the claims for `planner`, eq. 11 with `inner_cap` (3 for the claim); the
/// first failure as an error.
fn claims<P: Planner<4, 2>>(planner: &P, inner_cap: usize) -> Result<(), String> {
    let closest = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let tiers = tiers(inner_cap);
    for beta in BETAS {
        for seed in SEEDS {
            let (p10, gain, se) = plan_and_gain(planner, &closest, beta, seed);
            let steps: Vec<usize> = (0..3).map(|i| meeting_step(&p10, i)).collect();
            let case = format!("β = {beta}°, seed {seed}");
            eprintln!("{case}: eq. 10 meets at {steps:?}, gain {gain:.3} ± {se:.3}");
            if steps.iter().all(|&s| s == steps[0]) || together(&p10) == 3 {
                return Err(format!("{case}: eq. 10 does not stagger ({steps:?})"));
            }
            let beats = gain > Z * se;
            if !beats {
                return Err(format!("{case}: eq. 10 gains {gain} ± {se} over all-rush"));
            }
            let (p11, _, _) = plan_and_gain(planner, &tiers, beta, seed);
            let (a, b) = (together(&p11), together(&p10));
            eprintln!("{case}: together eq. 11 cap {inner_cap} {a}, eq. 10 {b}");
            if a <= b {
                return Err(format!(
                    "{case}: eq. 11 cap {inner_cap} has {a} drones together, eq. 10 {b}"
                ));
            }
        }
    }
    Ok(())
}

#[test]
fn closest_drone_plans_stagger_and_beat_all_rush_and_tiers_meet_together() {
    claims(&SeedAndClimb::default(), 3).unwrap();
}

/// The negative control of the tiers claim: with the default `inner_cap = 1` eq. 11
/// rewards one drone in the inner tier, as eq. 10 does, so the "more drones together"
/// check must fail (the stagger and all-rush checks before it pass for this planner).
#[test]
fn tiers_check_rejects_an_inner_cap_of_one() {
    let e = claims(&SeedAndClimb::default(), 1).unwrap_err();
    assert!(e.contains("drones together"), "{e}");
}

#[test]
fn paper_result_check_rejects_the_all_rush_planner() {
    let e = claims(&AllRush::default(), 3).unwrap_err();
    assert!(e.contains("does not stagger"), "{e}");
}

/// The paired fresh value `J(a) - J(b)` under `u` (4000 scenarios, stream 1 of `seed`),
/// mean and standard error.
fn paired_fresh(
    u: &(dyn Utility<2> + Sync),
    beta: f64,
    seed: u64,
    a: &Plan<2>,
    b: &Plan<2>,
) -> (f64, f64) {
    let f = fast_target();
    let models = [slow_drone()];
    let s = ring_at_p2(&f, beta);
    let problem = Problem::new(&models, &s, &f, T, u)
        .unwrap()
        .with_evaluation(evaluation(4000))
        .unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(1);
    let fresh = PlanningScenarios::draw(&problem, &mut r).unwrap();
    let va = scenario_values(&problem, &fresh, a.all_commands()).unwrap();
    let vb = scenario_values(&problem, &fresh, b.all_commands()).unwrap();
    let d: Vec<f64> = va.iter().zip(&vb).map(|(x, y)| x - y).collect();
    let n = d.len() as f64;
    let m = d.iter().sum::<f64>() / n;
    let se = (d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    (m, se)
}

/// The cap-2 counterexample, pinned (docs/model/planner.md, "The paper's result where it
/// is a choice"). At β = 0°, seed 1 eq. 10 already has two drones together, and eq. 11
/// with `inner_cap = 2` rewards at most two drones within `r1`: its plan has two
/// together too, so "more than eq. 10" fails. It is the utility, not the planner: the
/// cap-3 plan (three together) is *worse* under the cap-2 utility than the cap-2 plan
/// (paired, fresh scenarios, by more than 2 SE), so no planner should move the third
/// drone in; the long search (`cap_two_optimum_is_no_more_eager_than_eq_10`, ignored)
/// finds no cap-2 plan with three together on any case. Control: under the cap-3 utility the same comparison
/// goes the other way (the cap-3 plan wins by more than 2 SE), so the comparison can tell.
#[test]
fn tiers_cap_two_counterexample_is_a_property_of_the_utility() {
    let (beta, seed) = (0.0, 1);
    let closest = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let (cap2, cap3) = (tiers(2), tiers(3));
    let planner = SeedAndClimb::default();
    let (p10, _, _) = plan_and_gain(&planner, &closest, beta, seed);
    let (p2, _, _) = plan_and_gain(&planner, &cap2, beta, seed);
    let (p3, _, _) = plan_and_gain(&planner, &cap3, beta, seed);
    let t = [together(&p10), together(&p2), together(&p3)];
    eprintln!("together: eq. 10, cap 2, cap 3 = {t:?}");
    assert_eq!(t, [2, 2, 3]);
    let (m2, se2) = paired_fresh(&cap2, beta, seed, &p3, &p2);
    let (m3, se3) = paired_fresh(&cap3, beta, seed, &p3, &p2);
    eprintln!(
        "cap-3 plan - cap-2 plan: under cap 2 {m2:.4} ± {se2:.4}, under cap 3 {m3:.4} ± {se3:.4}"
    );
    assert!(m2 < -Z * se2, "under cap 2: {m2} ± {se2}");
    // Control: the comparison detects a utility that does reward the third drone.
    assert!(m3 > Z * se3, "under cap 3: {m3} ± {se3}");
    // And the full check fails at cap 2 exactly there.
    let e = claims(&planner, 2).unwrap_err();
    assert!(
        e.contains("β = 0°, seed 1") && e.contains("2 drones together, eq. 10 2"),
        "{e}"
    );
}

/// The long search (the best of a cold cross-entropy run and one warm-started at the
/// default plan, 30 000 evaluations each, population 100, on the planning scenarios):
/// under eq. 11 cap 2 its plan never has three drones together, and at β = 0°, seed 1
/// no more than its plan under eq. 10 (the claim fails for the long search's best plan,
/// in-sample, not only for the default planner; not a certified optimum; measured: on five of the six cases, 2 against 2), while its plan
/// under cap 3 has more than under eq. 10 on every case (the claim holds). Heavy (about 2 min
/// in release): `cargo test -p planner --release --test paper_result -- --ignored`.
#[test]
#[ignore]
fn cap_two_optimum_is_no_more_eager_than_eq_10() {
    let closest = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let (cap2, cap3) = (tiers(2), tiers(3));
    let us: [&(dyn Utility<2> + Sync); 3] = [&closest, &cap2, &cap3];
    for beta in BETAS {
        for seed in SEEDS {
            let f = fast_target();
            let models = [slow_drone()];
            let s = ring_at_p2(&f, beta);
            let t: Vec<(usize, f64, f64)> = us
                .iter()
                .map(|&u| {
                    let problem = Problem::new(&models, &s, &f, T, u)
                        .unwrap()
                        .with_evaluation(evaluation(500))
                        .unwrap();
                    let mut r = ChaCha8Rng::seed_from_u64(seed);
                    let scn = PlanningScenarios::draw(&problem, &mut r).unwrap();
                    let default = SeedAndClimb::default()
                        .plan_on(&problem, &scn, &mut r, &mut NoObserver)
                        .unwrap();
                    let mut best = default.clone();
                    for (stream, std) in [(0u64, 0.5), (1, 0.05)] {
                        let warm = default.all_commands().to_vec();
                        let p = Problem::new(&models, &s, &f, T, u)
                            .unwrap()
                            .with_evaluation(evaluation(500))
                            .unwrap();
                        let p = if stream == 1 {
                            p.with_warm_start(&warm).unwrap()
                        } else {
                            p
                        };
                        let mut rr = ChaCha8Rng::seed_from_u64(100 + stream);
                        let c = CrossEntropy {
                            population: 100,
                            initial_std: std,
                            ..CrossEntropy::with_budget(30_000)
                        }
                        .plan_on(&p, &scn, &mut rr, &mut NoObserver)
                        .unwrap();
                        if c.expected().mean > best.expected().mean {
                            best = c;
                        }
                    }
                    (
                        together(&best),
                        best.expected().mean,
                        default.expected().mean,
                    )
                })
                .collect();
            eprintln!(
                "β = {beta}°, seed {seed}: (together, long J, default J) eq. 10, cap 2, cap 3: {t:?}"
            );
            // Cap 2 never brings a third drone in; at β = 0°, seed 1 its best plan is no
            // more eager than eq. 10's (measured: the same on four more cases, and at
            // β = 80°, seed 2 it is, 2 against 1).
            assert!(t[1].0 <= 2, "β = {beta}°, seed {seed}: {t:?}");
            if beta == 0.0 && seed == 1 {
                assert!(t[1].0 <= t[0].0, "β = {beta}°, seed {seed}: {t:?}");
            }
            assert!(t[2].0 > t[0].0, "β = {beta}°, seed {seed}: {t:?}");
        }
    }
}

/// The inner radius `r1` of eq. 11 (default tiers), metres.
const R1: f64 = 25.0;
/// The early window of `tests/paper.rs`: steps `1..=H_EARLY`.
const H_EARLY: usize = 3;

/// "Meet early", measured (docs/model/planner.md): on the default planner's plans (chosen
/// on the 500 planning scenarios; counted on their noise-free mean paths), the drones
/// within `r1` of `P_h` at some step `h <= 3` and the mean first step within `r1` (`T + 1`
/// for a drone never within), then the same within [`MEET`], for eq. 10, eq. 11 cap 2
/// and cap 3. Prints the table; the
/// only assertion is the precondition `plan_and_gain` checks. Run:
/// `cargo test -p planner --test paper_result -- --ignored early_meeting --nocapture`.
#[test]
#[ignore]
fn early_meeting_table() {
    let closest = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let (cap2, cap3) = (tiers(2), tiers(3));
    let us: [(&str, &(dyn Utility<2> + Sync)); 3] =
        [("eq. 10", &closest), ("cap 2", &cap2), ("cap 3", &cap3)];
    for beta in BETAS {
        for seed in SEEDS {
            let mut row = format!("| {beta}°, {seed} |");
            for (_, u) in us {
                let (p, _, _) = plan_and_gain(&SeedAndClimb::default(), u, beta, seed);
                for radius in [R1, MEET] {
                    let first: Vec<usize> = (0..3)
                        .map(|i| {
                            (0..T)
                                .find(|&h| dist(&p, i, h) <= radius)
                                .map_or(T + 1, |h| h + 1)
                        })
                        .collect();
                    let early = first.iter().filter(|&&s| s <= H_EARLY).count();
                    let mean = first.iter().sum::<usize>() as f64 / 3.0;
                    row.push_str(&format!(" {early} / {mean:.2} {first:?} |"));
                }
            }
            eprintln!("{row}");
        }
    }
}

/// `n` drones at rest 15 m from `P_2` at bearings `β + (360° / n) i`.
fn ring_n(f: &Forecast<f64, 4>, beta: f64, n: usize) -> Vec<Gaussian<f64, 4>> {
    let p = f.means().nth(1).unwrap();
    (0..n)
        .map(|i| {
            let a = (beta + 360.0 / n as f64 * i as f64).to_radians();
            Gaussian::new(
                Vector4::new(p[0] + 15.0 * a.cos(), p[1] + 15.0 * a.sin(), 0.0, 0.0),
                Matrix4::identity(),
            )
            .unwrap()
        })
        .collect()
}

/// The most of a plan's drones within [`MEET`] of the target at one step.
fn together_all(plan: &Plan<2>) -> usize {
    (0..T)
        .map(|h| {
            (0..plan.drones())
                .filter(|&i| dist(plan, i, h) <= MEET)
                .count()
        })
        .max()
        .unwrap()
}

/// The default planner's plan for `n` drones of [`ring_n`] under `u` (500 planning
/// scenarios, `seed`), after checking the precondition that the all-rush plan puts every
/// drone on `P_2`.
fn plan_n(u: &(dyn Utility<2> + Sync), beta: f64, seed: u64, n: usize) -> Plan<2> {
    let f = fast_target();
    let models = [slow_drone()];
    let s = ring_n(&f, beta, n);
    let problem = Problem::new(&models, &s, &f, T, u)
        .unwrap()
        .with_evaluation(evaluation(500))
        .unwrap();
    let rush = AllRush::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(seed))
        .unwrap();
    assert!((0..n).all(|i| dist(&rush, i, 1) <= 1e-6), "precondition");
    let plan = SeedAndClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(seed))
        .unwrap();
    assert_admissible(&problem, &plan);
    plan
}

/// [`paired_fresh`] for `n` drones of [`ring_n`].
fn paired_fresh_n(
    u: &(dyn Utility<2> + Sync),
    beta: f64,
    seed: u64,
    n: usize,
    a: &Plan<2>,
    b: &Plan<2>,
) -> (f64, f64) {
    let f = fast_target();
    let models = [slow_drone()];
    let s = ring_n(&f, beta, n);
    let problem = Problem::new(&models, &s, &f, T, u)
        .unwrap()
        .with_evaluation(evaluation(4000))
        .unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(1);
    let fresh = PlanningScenarios::draw(&problem, &mut r).unwrap();
    let va = scenario_values(&problem, &fresh, a.all_commands()).unwrap();
    let vb = scenario_values(&problem, &fresh, b.all_commands()).unwrap();
    let d: Vec<f64> = va.iter().zip(&vb).map(|(x, y)| x - y).collect();
    let m = d.iter().sum::<f64>() / d.len() as f64;
    let se =
        (d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (d.len() as f64 - 1.0) / d.len() as f64)
            .sqrt();
    (m, se)
}

/// "More eager" with 4 and 5 drones at caps 2, 3 and 4 (docs/model/planner.md): for each
/// geometry (the ring of [`ring_n`], β ∈ {0°, 40°, 80°}, seeds 1 and 2) the most drones
/// together under eq. 10 (`n10`) and under eq. 11 at each cap (`nc`), and, on 4000 fresh
/// scenarios under the cap's utility, the paired value of the cap's plan over the eq. 10
/// plan. Prints the table; no assertion beyond the precondition. Run:
/// `cargo test -p planner --test paper_result -- --ignored eagerness_by --nocapture`.
#[test]
#[ignore]
fn eagerness_by_drones_and_cap_table() {
    let closest = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    for n in [3, 4, 5] {
        for beta in BETAS {
            for seed in SEEDS {
                let p10 = plan_n(&closest, beta, seed, n);
                let n10 = together_all(&p10);
                let mut row = format!("| {n} | {beta}°, {seed} | {n10} |");
                for cap in [2, 3, 4] {
                    let u = tiers(cap);
                    let pc = plan_n(&u, beta, seed, n);
                    let nc = together_all(&pc);
                    let (m, se) = paired_fresh_n(&u, beta, seed, n, &pc, &p10);
                    row.push_str(&format!(" {nc} ({m:+.3} ± {se:.3}) |"));
                }
                eprintln!("{row}");
            }
        }
    }
}

/// The rule (docs/model/planner.md, measured by [`eagerness_by_drones_and_cap_table`]):
/// eq. 11 with inner cap `c` is "more eager" than eq. 10 (more drones within [`MEET`] at
/// one step) when `c` exceeds what the eq. 10 plan already brings together, `n10`; then
/// its plan brings `min(c, n)` together. Eq. 11 pays `w1 min(n1, c)`: a drone beyond `n10`
/// earns `w1` only while the cap is not reached. Checks `predicted(c, n10)` against the
/// plans on `cases` (drones, β, seed, caps); the first contradiction as an error.
fn eagerness_rule(
    cases: &[(usize, f64, u64, usize, &[usize])],
    predicted: impl Fn(usize, usize) -> bool,
) -> Result<(), String> {
    let closest = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    for &(n, beta, seed, expected_n10, caps) in cases {
        let n10 = together_all(&plan_n(&closest, beta, seed, n));
        // Pinned: were `n10` to rise to `n`, every cap would fall in the "not more eager"
        // branch and a rule check without this line would pass on nothing.
        assert_eq!(
            n10, expected_n10,
            "{n} drones, β = {beta}°, seed {seed}: eq. 10 brings {n10} together"
        );
        for &c in caps {
            let nc = together_all(&plan_n(&tiers(c), beta, seed, n));
            let case =
                format!("{n} drones, β = {beta}°, seed {seed}, cap {c}: {nc} vs eq. 10 {n10}");
            eprintln!("{case}");
            if predicted(c, n10) != (nc > n10) {
                return Err(case);
            }
            if c > n10 && nc != c.min(n) {
                return Err(format!("{case}: not min(c, n)"));
            }
        }
    }
    Ok(())
}

/// Four drones (eq. 10 brings two together) at caps 2 and 3, five drones (eq. 10 brings
/// three together) at caps 3 and 4: more eager exactly at the cap above `n10`, with
/// `min(c, n)` together. Negative control: the wording, "a cap of at least 2"
/// is more eager, is contradicted on the same plans (cap 2 with four drones, cap 3 with
/// five: as many together as eq. 10). Not every case of the table follows the converse
/// (cap 2 at β = 0°, seed 1 brings three together with four and five drones, eq. 10 two):
/// these cases are chosen where it does; the forward direction held on all 35 cases of
/// the table.
#[test]
fn tiers_are_more_eager_when_the_cap_exceeds_what_eq_10_brings_together() {
    let four: (usize, f64, u64, usize, &[usize]) = (4, 40.0, 1, 2, &[2, 3]);
    let five: (usize, f64, u64, usize, &[usize]) = (5, 80.0, 1, 3, &[3, 4]);
    eagerness_rule(&[four, five], |c, n10| c > n10).unwrap();
    // Negative control on each case separately (the check stops at the first
    // contradiction): the wording fails at the cap equal to `n10`.
    let e = eagerness_rule(&[four], |c, _| c >= 2).unwrap_err();
    assert!(e.contains("cap 2: 2 vs eq. 10 2"), "{e}");
    let e = eagerness_rule(&[five], |c, _| c >= 2).unwrap_err();
    assert!(e.contains("cap 3: 3 vs eq. 10 3"), "{e}");
}
