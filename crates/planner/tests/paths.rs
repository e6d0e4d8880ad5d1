//! The two evaluation paths agree: a utility's per-drone decomposition (`Separable`, the
//! built-in utilities) against its plain `accumulate` (any other utility), and the lane
//! table against lanes computed on demand.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use planner::{
    HeuristicSeed, Plan, Planner, PlanningScenarios, Problem, SeedAndClimb, SeedSettings,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use utility::{Kernel, RadiusTiers, TierSettings, Utility};

fn plan_with<U: Utility<2> + Sync, P: Planner<4, 2>>(u: &U, planner: &P, seed: u64) -> Plan<2> {
    let t = 5;
    let f = forecast(t);
    let models = [drone()];
    let s = starts(&[15.0, 60.0, 110.0]);
    let problem = Problem::new(&models, &s, &f, t, u)
        .unwrap()
        .with_evaluation(evaluation(300))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    let plan = planner
        .plan_on(&problem, &scenarios, &mut rng, &mut planner::NoObserver)
        .unwrap();
    assert_admissible(&problem, &plan);
    plan
}

fn assert_same_plan(a: &Plan<2>, b: &Plan<2>, what: &str) {
    assert_eq!(a.rendezvous_step(0), b.rendezvous_step(0), "{what}");
    assert_eq!(
        (0..3).map(|i| a.rendezvous_step(i)).collect::<Vec<_>>(),
        (0..3).map(|i| b.rendezvous_step(i)).collect::<Vec<_>>(),
        "{what}"
    );
    // The same moves are accepted (gains differ by rounding only), so the same commands.
    assert_eq!(a.all_commands(), b.all_commands(), "{what}");
    let (x, y) = (a.expected().mean, b.expected().mean);
    assert!((x - y).abs() <= 1e-12 * x.abs(), "{what}: {x} vs {y}");
}

#[test]
fn the_decomposed_and_the_generic_evaluation_give_the_same_plans() {
    let (tiers, area) = tiers_and_logistic_area();
    let ascent = coordinate_ascent_planner();
    for seed in [1, 2] {
        let whole = SeedAndClimb::default();
        assert_same_plan(
            &plan_with(&tiers, &whole, seed),
            &plan_with(&Opaque(tiers), &whole, seed),
            "tiers, enumeration and climb",
        );
        assert_same_plan(
            &plan_with(&area, &whole, seed),
            &plan_with(&Opaque(area), &whole, seed),
            "logistic area, enumeration and climb",
        );
        assert_same_plan(
            &plan_with(&tiers, &ascent, seed),
            &plan_with(&Opaque(tiers), &ascent, seed),
            "tiers, coordinate ascent and climb",
        );
    }
}

#[test]
fn a_lane_table_and_lanes_computed_on_demand_give_identical_seeds() {
    let tiers = RadiusTiers::new(Kernel::gaussian(25.0).unwrap(), TierSettings::default()).unwrap();
    let settings = SeedSettings {
        enumeration_limit: 1,
        ..SeedSettings::default()
    };
    let table = HeuristicSeed::new(settings).unwrap();
    let on_demand = HeuristicSeed::new(SeedSettings {
        lane_table_limit: 0,
        ..settings
    })
    .unwrap();
    for seed in [3, 4] {
        let a = plan_with(&tiers, &table, seed);
        let b = plan_with(&tiers, &on_demand, seed);
        // The same arithmetic on the same values: identical to the bit.
        assert_eq!(a.all_commands(), b.all_commands());
        assert_eq!(a.expected(), b.expected());
    }
}
