//! The power computation of the calibration tests (`tests/common/calibration.rs`) against
//! a direct simulation of its alternative, and its false-alarm rate at no error.
//!
//! The oracle: `E` experiments, each of `R` replications whose truth is `N(0, 1)` and
//! whose `L` draws are independent `N(0, c²)`, run through the same `test_ranks`; the
//! fraction of experiments rejected estimates the power with binomial standard error
//! `sqrt(p (1 - p) / E)`. The computed power is the larger of the two tests' powers, a
//! lower bound of the pair's, with the dispersion test's by a normal approximation: it
//! must lie no more than 4 such errors plus 0.02 (that approximation) above the
//! simulated one, and no more than 4 errors plus 0.15 (the pair's union) below it.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::calibration::{power, rank, test_ranks};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn simulated_power(c: f64, reps: usize, draws: usize, bins: usize, alpha: f64, e: usize) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut rejected = 0;
    for x in 0..e {
        let ranks: Vec<usize> = (0..reps)
            .map(|_| {
                let truth: f64 = StandardNormal.sample(&mut rng);
                let d: Vec<f64> = (0..draws)
                    .map(|_| {
                        let z: f64 = StandardNormal.sample(&mut rng);
                        c * z
                    })
                    .collect::<Vec<f64>>();
                rank(&d, truth)
            })
            .collect();
        if !test_ranks(&ranks, draws, bins, alpha, x as u64).accepts() {
            rejected += 1;
        }
    }
    rejected as f64 / e as f64
}

#[test]
fn the_computed_power_is_a_lower_bound_matching_the_simulated_one() {
    for (c, reps, draws, bins, alpha) in [
        (1.2, 400, 49, 10, 1e-4),
        (0.8, 400, 49, 10, 1e-4),
        (1.2, 200, 49, 5, 1e-3),
        (1.1, 400, 99, 10, 1e-3),
    ] {
        let e = 400;
        let computed = power(c, reps, draws, bins, alpha);
        let simulated = simulated_power(c, reps, draws, bins, alpha, e);
        let se = (simulated * (1.0 - simulated) / e as f64)
            .sqrt()
            .max(1.0 / e as f64);
        println!(
            "c {c}, R {reps}, L {draws}, B {bins}, alpha {alpha}: computed {computed:.3}, simulated {simulated:.3} (se {se:.3})"
        );
        assert!(
            computed <= simulated + 4.0 * se + 0.02,
            "computed power above the simulated one"
        );
        assert!(
            computed >= simulated - 4.0 * se - 0.15,
            "computed power far below the simulated one"
        );
    }
}

/// At no error (`c = 1`) the rejection rate is the false-alarm rate: the computed power is
/// at most about `alpha` (each test's own rate; the bound is the larger of the two).
#[test]
fn at_no_error_the_power_is_the_false_alarm_rate() {
    for alpha in [1e-3, 1e-2, 5e-2] {
        let p = power(1.0, 400, 49, 10, alpha);
        println!("alpha {alpha}: power at c = 1 is {p:.4}");
        assert!(p < 1.5 * alpha && p > 0.5 * alpha, "alpha {alpha}: {p}");
    }
}

/// Prints the powers of the plans used by the calibration tests (a table for their doc
/// comments): `cargo test -p track-mcmc --test calibration_power -- --nocapture powers`.
#[test]
fn powers_of_the_plans() {
    for (reps, draws, bins, k) in [
        (400, 49, 10, 10),
        (400, 49, 10, 14),
        (600, 49, 10, 10),
        (1000, 49, 10, 10),
        (2000, 99, 20, 10),
        (2000, 99, 20, 14),
    ] {
        let alpha = 1e-3 / k as f64;
        println!(
            "R {reps}, L {draws}, B {bins}, {k} Bonferroni tests: power 1.2x {:.3}, 0.8x {:.3}",
            power(1.2, reps, draws, bins, alpha),
            power(0.8, reps, draws, bins, alpha)
        );
    }
}
