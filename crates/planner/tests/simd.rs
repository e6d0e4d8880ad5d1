//! Whole plans (seed, coordinate ascent, hill-climb; decomposed and generic evaluation)
//! are the same to the bit with the baseline instruction set and with the wide one
//! `utility::simd` dispatches to (AVX2 where the CPU has it).
//!
//! One test on purpose: `utility::simd::set_baseline_only` is process-wide, and no other
//! test of this binary may run while it is switched.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use planner::{Plan, Planner, PlanningScenarios, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::ThreadPoolBuilder;
use utility::simd::{self, InstructionSet};
use utility::{ClosestDrone, Kernel, Utility};

fn plan<U: Utility<2> + Sync, P: Planner<4, 2> + Sync>(
    u: &U,
    planner: &P,
    threads: usize,
) -> Plan<2> {
    let t = 6;
    let f = forecast(t);
    let models = [drone()];
    let s = starts(&[15.0, 60.0, 110.0]);
    let problem = Problem::new(&models, &s, &f, t, u)
        .unwrap()
        .with_evaluation(evaluation(403))
        .unwrap();
    let pool = ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
        planner
            .plan_on(&problem, &scenarios, &mut rng, &mut planner::NoObserver)
            .unwrap()
    })
}

/// A case: one plan, run twice.
type PlanFn<'a> = dyn Fn() -> Plan<2> + 'a;

/// The plan's commands and estimate, as bits.
fn bits(p: &Plan<2>) -> Vec<u64> {
    let e = p.expected();
    p.all_commands()
        .iter()
        .flat_map(|c| c.value().iter().copied())
        .chain([e.mean, e.std_error, e.std_dev])
        .map(f64::to_bits)
        .collect()
}

#[test]
fn plans_are_the_same_bits_at_every_instruction_set() {
    let closest = ClosestDrone::new(Kernel::gaussian(30.0).unwrap());
    let (tiers, area) = tiers_and_logistic_area();
    let whole = SeedAndClimb::default();
    let ascent = coordinate_ascent_planner();
    let wide = simd::active();
    println!("comparing {} with {}", InstructionSet::Baseline, wide);
    let cases: Vec<(&str, Box<PlanFn>)> = vec![
        ("closest", Box::new(|| plan(&closest, &whole, 1))),
        ("tiers", Box::new(|| plan(&tiers, &whole, 1))),
        ("tiers, 2 threads", Box::new(|| plan(&tiers, &whole, 2))),
        ("logistic area", Box::new(|| plan(&area, &whole, 1))),
        (
            "tiers, coordinate ascent",
            Box::new(|| plan(&tiers, &ascent, 1)),
        ),
        ("generic path", Box::new(|| plan(&Opaque(tiers), &whole, 1))),
    ];
    for (name, run) in &cases {
        simd::set_baseline_only(true);
        let base = run();
        simd::set_baseline_only(false);
        let fast = run();
        assert!(base.iterations() > 0, "{name}");
        assert_eq!(bits(&base), bits(&fast), "{name}");
    }
}
