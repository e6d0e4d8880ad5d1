//! The hot loops give the same bits with the baseline instruction set and with the wide
//! one `utility::simd` dispatches to (AVX2 where the CPU has it): every built-in utility's
//! per-scenario values, estimates and per-drone lanes.
//!
//! On a CPU without AVX2 both runs take the baseline and the test checks nothing more
//! than determinism; it prints which instruction set it compared.
//!
//! This file holds one test on purpose: `set_baseline_only` is process-wide, and no
//! other test of this binary may run while it is switched.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::fixtures::{forecast, strategy_positions, utilities};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use utility::simd::{self, InstructionSet};
use utility::{Discount, Estimate, Evaluator, Scenarios, Strategy, Utility};

/// Everything the engine computes for `u`, as bits: the per-scenario mission values, the
/// estimate, and (for a decomposable utility) each drone's lanes at the first step, their
/// finish, and the combined finish of two drones.
fn outputs(
    u: &dyn Utility<2>,
    scenarios: &Scenarios<2>,
    positions: &[nalgebra::Vector2<f64>],
) -> Vec<u64> {
    let h = scenarios.horizon();
    let n = scenarios.len();
    let strategy = Strategy::new(positions, h).unwrap();
    let mut eval = Evaluator::new(scenarios);
    let mut values = vec![0.0; n];
    eval.values_into(u, &strategy, Discount::new(0.9).unwrap(), &mut values)
        .unwrap();
    let e: Estimate = eval.expected(u, &strategy, Discount::NONE).unwrap();
    let mut out: Vec<f64> = values;
    out.extend([e.mean, e.std_error, e.std_dev]);
    if let Some(sep) = u.separable() {
        let k = sep.sum_lanes();
        let m = positions.len() / h;
        let mut blocks = vec![vec![0.0; (1 + k) * n]; m];
        let mut q = vec![0.0; n];
        for (j, block) in blocks.iter_mut().enumerate() {
            scenarios
                .squared_distances_into(0, j, &positions[j], &mut q)
                .unwrap();
            let (best, sums) = block.split_at_mut(n);
            sep.lanes_into(&q, best, sums);
            out.extend_from_slice(&q);
            out.extend_from_slice(block);
            let mut acc = vec![0.5; n];
            let (best, sums) = block.split_at(n);
            sep.finish_into(best, sums, 0.7, &mut acc);
            out.extend(acc);
        }
        let mut acc = vec![0.25; n];
        sep.finish_combined_into(&blocks[0], &blocks[1], 0.8, &mut acc);
        out.extend(acc);
    }
    out.into_iter().map(f64::to_bits).collect()
}

#[test]
fn every_built_in_utility_gives_the_same_bits_at_every_instruction_set() {
    // 1003 scenarios: full blocks of 8 and of 4 lanes, and a partial tail of each.
    let h = 5;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let plain = Scenarios::<2>::from_forecast(&forecast(h), 1003, &mut rng).unwrap();
    let noisy = plain
        .clone()
        .with_random_walk_drone_noise(4, 2.0, &mut rng)
        .unwrap();
    let positions = strategy_positions(4, h, 40.0, 0.3);
    let wide = simd::active();
    println!("comparing {} with {}", InstructionSet::Baseline, wide);
    let mut compared = 0;
    for (name, scenarios) in [("no noise", &plain), ("noise", &noisy)] {
        for (i, u) in utilities::<2>().iter().enumerate() {
            simd::set_baseline_only(true);
            assert_eq!(simd::active(), InstructionSet::Baseline);
            let base = outputs(u.as_ref(), scenarios, &positions);
            simd::set_baseline_only(false);
            assert_eq!(simd::active(), wide);
            let fast = outputs(u.as_ref(), scenarios, &positions);
            assert_eq!(base.len(), fast.len());
            let differ = base.iter().zip(&fast).filter(|(a, b)| a != b).count();
            assert_eq!(
                differ,
                0,
                "utility {i}, {name}: {differ} of {} values differ",
                base.len()
            );
            compared += base.len();
        }
    }
    assert!(compared > 100_000, "{compared}");
}
