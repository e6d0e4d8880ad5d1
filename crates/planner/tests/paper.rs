//! The paper's qualitative result (section IV, Fig. 3-4) on the paper-like scenario:
//! three drones at 20, 70 and 130 m from a target moving at 6 m/s, T = 6.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use planner::{Plan, Planner, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Kernel, RadiusTiers, TierSettings, Utility,
};

const DISTANCES: [f64; 3] = [20.0, 70.0, 130.0];
/// A drone "meets" the target when its mean position is within this distance of `P_h`
/// (metres; below the kernel length and the inner radius).
const MEET: f64 = 15.0;

fn plan_for(u: &(dyn Utility<2> + Sync), seed: u64) -> Plan<2> {
    let f = forecast(6);
    let models = [drone()];
    let s = starts(&DISTANCES);
    let problem = Problem::new(&models, &s, &f, 6, u)
        .unwrap()
        .with_evaluation(evaluation(1000))
        .unwrap();
    let plan = SeedAndClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(seed))
        .unwrap();
    assert_admissible(&problem, &plan);
    plan
}

/// The first step at which drone `i` meets the target (`T + 1` if never).
fn meeting_step(plan: &Plan<2>, i: usize) -> usize {
    plan.mean_path(i)
        .iter()
        .zip(plan.target_means())
        .position(|(p, q)| (p - q).norm() <= MEET)
        .map_or(plan.horizon() + 1, |h| h + 1)
}

fn mean_distance(plan: &Plan<2>) -> f64 {
    (0..plan.drones())
        .flat_map(|i| plan.mean_path(i).iter().zip(plan.target_means()))
        .map(|(p, q)| (p - q).norm())
        .sum::<f64>()
        / (plan.drones() * plan.horizon()) as f64
}

fn utilities() -> [Box<dyn Utility<2> + Sync>; 3] {
    let k = Kernel::gaussian(20.0).unwrap();
    [
        Box::new(ClosestDrone::new(k)),
        // Eq. 11 rewarding up to three drones within r1 = 25 m and r2 = 100 m.
        Box::new(
            RadiusTiers::new(
                k,
                TierSettings {
                    inner_cap: 3,
                    ..TierSettings::default()
                },
            )
            .unwrap(),
        ),
        Box::new(AreaSurveillance::new(k, AreaSettings::default()).unwrap()),
    ]
}

#[test]
fn farther_drones_meet_the_target_later_for_every_utility() {
    for seed in [1, 2] {
        for (n, u) in utilities().iter().enumerate() {
            let plan = plan_for(u.as_ref(), seed);
            let meet: Vec<usize> = (0..3).map(|i| meeting_step(&plan, i)).collect();
            let rendezvous: Vec<usize> = (0..3).map(|i| plan.rendezvous_step(i).unwrap()).collect();
            eprintln!("utility {n}, seed {seed}: meets {meet:?}, seed rendezvous {rendezvous:?}");
            // Strictly later with distance (the paper's Fig. 3-4); the area utility's third
            // drone holds the stand-off band and never closes in (T + 1).
            assert!(
                meet[0] < meet[1] && meet[1] < meet[2],
                "utility {n}: {meet:?}"
            );
            // The seed's rendezvous steps are nondecreasing with distance too.
            assert!(rendezvous[0] <= rendezvous[1] && rendezvous[1] <= rendezvous[2]);
            assert_eq!(meet[0], 1, "the nearest drone meets the target at once");
        }
    }
}

#[test]
fn utilities_rewarding_several_drones_are_more_eager_than_the_closest_drone() {
    for seed in [1, 2] {
        let [closest, tiers, area] = utilities().map(|u| plan_for(u.as_ref(), seed));
        // Eq. 11 with several drones rewarded: the swarm closes in on the target more
        // (smaller mean drone-target distance) and its middle drone's seed rendezvous
        // is no later than under eq. 10.
        assert!(mean_distance(&tiers) < mean_distance(&closest));
        assert!(tiers.rendezvous_step(1) <= closest.rendezvous_step(1));
        // The area utility: the drones rewarded for closeness meet no later than under
        // eq. 10, and the third drone is kept in the stand-off band (100-200 m) at the end.
        for i in 0..2 {
            assert!(meeting_step(&area, i) <= meeting_step(&closest, i));
        }
        let end = (area.mean_path(2)[5] - area.target_means()[5]).norm();
        assert!((100.0..=200.0).contains(&end), "band drone at {end} m");
        eprintln!(
            "seed {seed}: mean distance closest {:.1} m, tiers {:.1} m, area {:.1} m",
            mean_distance(&closest),
            mean_distance(&tiers),
            mean_distance(&area)
        );
    }
}
