//! The paper's qualitative result (section IV, Fig. 3-4) on the paper-like scenario:
//! three drones at 20, 70 and 130 m from a target moving at 6 m/s, T = 6, five seeds.
//!
//! In this geometry the order is forced by physics (the nearer drone can reach the target
//! sooner), so these checks describe the plans rather than test the paper's claim: a
//! planner that sends each drone at its own earliest reachable step passes the ordering.
//! The claim is tested where it is a choice, with an all-rush negative control, in
//! `tests/paper_result.rs`.
//!
//! What is claimed, precisely (measured numbers in docs/model/planner.md):
//!
//! * eq. 10 (closest drone) and eq. 11 (radius tiers, either cap): every drone meets the
//!   target (its mean path comes within [`MEET`] of `P_h`) within the horizon, strictly
//!   later the farther it starts. A drone that never meets fails the test.
//! * Eagerness = the number of drones within [`EAGER`] of `P_h` at some step
//!   `h <= ceil(T / 2) = 3`. Eq. 11 rewarding up to three drones within `r1` (`inner_cap =
//!   3`, "awards more than one aircraft to be close") is strictly more eager than eq. 10
//!   on every seed; the negative control, eq. 11 with `inner_cap = 1` (only one drone
//!   rewarded within `r1`), is not (equal to eq. 10), so the eagerness comes from
//!   rewarding several close drones, as the paper explains it.
//! * The area utility rewards one close drone and up to two in the stand-off band
//!   (`150 ± 50` m) by design: its two nearer drones meet the target in distance order,
//!   the farthest holds the band at every step and never meets it, and the swarm is as
//!   eager as under eq. 10 (not more: the paper's "more eager" for its third utility is
//!   not reproduced by this utility's band, which keeps the third drone away).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::sync::OnceLock;

use common::*;
use planner::{Plan, Planner, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Kernel, RadiusTiers, TierSettings, Utility,
};

const DISTANCES: [f64; 3] = [20.0, 70.0, 130.0];
const T: usize = 6;
const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];
/// A drone "meets" the target when its mean position is within this distance of `P_h`
/// (metres; below the kernel length 20 m and the inner radius 25 m).
const MEET: f64 = 15.0;
/// The eagerness radius: half the inner radius `r1 = 25 m`, i.e. well inside the zone
/// eq. 11 rewards. (Measured margins: under eq. 11 with cap 3 the middle drone is within
/// 11.5 m at step 3, under eq. 10 it is still >= 14.5 m away.)
const EAGER: f64 = 12.5;

/// The utilities, in the order: eq. 10, eq. 11 cap 3, eq. 11 cap 1 (control), area.
fn utilities() -> [Box<dyn Utility<2> + Sync>; 4] {
    let k = Kernel::gaussian(20.0).unwrap();
    let tiers = |inner_cap| {
        RadiusTiers::new(
            k,
            TierSettings {
                inner_cap,
                ..TierSettings::default()
            },
        )
        .unwrap()
    };
    [
        Box::new(ClosestDrone::new(k)),
        Box::new(tiers(3)),
        Box::new(tiers(1)),
        Box::new(AreaSurveillance::new(k, AreaSettings::default()).unwrap()),
    ]
}

const NAMES: [&str; 4] = ["eq. 10", "eq. 11 cap 3", "eq. 11 cap 1", "area"];

fn plan_for(u: &(dyn Utility<2> + Sync), seed: u64) -> Plan<2> {
    let f = forecast(T);
    let models = [drone()];
    let s = starts(&DISTANCES);
    let problem = Problem::new(&models, &s, &f, T, u)
        .unwrap()
        .with_evaluation(evaluation(1000))
        .unwrap();
    let plan = SeedAndClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(seed))
        .unwrap();
    assert_admissible(&problem, &plan);
    plan
}

/// `plans()[seed index][utility index]`, computed once for both tests.
fn plans() -> &'static Vec<Vec<Plan<2>>> {
    static PLANS: OnceLock<Vec<Vec<Plan<2>>>> = OnceLock::new();
    PLANS.get_or_init(|| {
        let us = utilities();
        SEEDS
            .iter()
            .map(|&seed| us.iter().map(|u| plan_for(u.as_ref(), seed)).collect())
            .collect()
    })
}

fn distance(plan: &Plan<2>, i: usize, h: usize) -> f64 {
    (plan.mean_path(i)[h - 1] - plan.target_means()[h - 1]).norm()
}

/// The first step at which drone `i` meets the target, `None` if never.
fn meeting_step(plan: &Plan<2>, i: usize) -> Option<usize> {
    (1..=plan.horizon()).find(|&h| distance(plan, i, h) <= MEET)
}

/// The number of drones within [`EAGER`] of the target at some step `h <= ceil(T/2)`.
fn eagerness(plan: &Plan<2>) -> usize {
    let half = plan.horizon().div_ceil(2);
    (0..plan.drones())
        .filter(|&i| (1..=half).any(|h| distance(plan, i, h) <= EAGER))
        .count()
}

#[test]
fn farther_drones_meet_the_target_strictly_later_under_eq_10_and_eq_11() {
    for (seed, row) in SEEDS.iter().zip(plans()) {
        for (n, plan) in row.iter().enumerate().take(3) {
            let meet: Vec<usize> = (0..3)
                .map(|i| {
                    meeting_step(plan, i).unwrap_or_else(|| {
                        panic!(
                            "{}, seed {seed}: drone {i} never meets the target",
                            NAMES[n]
                        )
                    })
                })
                .collect();
            eprintln!("{}, seed {seed}: meets at {meet:?}", NAMES[n]);
            assert!(
                meet[0] < meet[1] && meet[1] < meet[2],
                "{}, seed {seed}: {meet:?}",
                NAMES[n]
            );
            assert_eq!(meet[0], 1, "the nearest drone meets the target at once");
        }
    }
}

#[test]
fn the_area_utility_meets_with_its_near_drones_and_holds_the_farthest_in_the_band() {
    let band = AreaSettings::default();
    let (lo, hi) = (
        band.standoff_radius - band.band_half_width,
        band.standoff_radius + band.band_half_width,
    );
    for (seed, row) in SEEDS.iter().zip(plans()) {
        let area = &row[3];
        let m0 = meeting_step(area, 0).expect("the nearest drone meets the target");
        let m1 = meeting_step(area, 1).expect("the middle drone meets the target");
        assert!(m0 < m1, "seed {seed}: {m0} vs {m1}");
        for h in 1..=T {
            let d = distance(area, 2, h);
            assert!(
                (lo..=hi).contains(&d),
                "seed {seed}, step {h}: band drone at {d} m"
            );
        }
        assert_eq!(meeting_step(area, 2), None);
    }
}

#[test]
fn rewarding_several_close_drones_makes_the_swarm_strictly_more_eager() {
    for (seed, row) in SEEDS.iter().zip(plans()) {
        let e: Vec<usize> = row.iter().map(eagerness).collect();
        eprintln!("seed {seed}: eagerness {e:?} ({NAMES:?})");
        // Eq. 11 with three drones rewarded within r1: strictly more eager than eq. 10.
        assert!(e[1] > e[0], "seed {seed}: {e:?}");
        // Negative control, eq. 11 with one drone rewarded within r1: not more eager
        // than eq. 10, strictly less than cap 3.
        assert!(e[2] <= e[0] && e[2] < e[1], "seed {seed}: {e:?}");
        // The area utility: as eager as eq. 10, no more (its band keeps a drone away).
        assert_eq!(e[3], e[0], "seed {seed}: {e:?}");
    }
}
