//! Honest plan values: the fresh value of a plan (its commands re-evaluated on
//! independent scenarios) is unbiased, the in-sample value of a plan chosen on few
//! scenarios is not.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::{SAME_SCENARIOS_REL, UNBIASED_T};
use common::*;
use planner::{
    EvaluationSettings, NoObserver, Planner, PlanningScenarios, Problem, SeedAndClimb,
    evaluate_commands, fresh_estimate,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use utility::{ClosestDrone, Kernel};

const T: usize = 6;
const DISTANCES: [f64; 3] = [20.0, 70.0, 130.0];

fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

#[test]
fn evaluating_a_plan_on_its_own_scenarios_reproduces_its_in_sample_value() {
    let f = forecast(T);
    let models = [drone()];
    let s = starts(&DISTANCES);
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let problem = Problem::new(&models, &s, &f, T, &u)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let mut r = rng(3, 0);
    let scenarios = PlanningScenarios::draw(&problem, &mut r).unwrap();
    let plan = SeedAndClimb::default()
        .plan_on(&problem, &scenarios, &mut r, &mut NoObserver)
        .unwrap();
    let again = evaluate_commands(&problem, &scenarios, plan.all_commands()).unwrap();
    let want = plan.expected();
    assert!((again.mean - want.mean).abs() <= SAME_SCENARIOS_REL * want.mean.abs());
    assert!((again.std_error - want.std_error).abs() <= 1e-9 * want.std_error);
    // And the independent oracle agrees (swarm-dyn rollout + whole-horizon evaluator).
    let oracle = oracle_value(&problem, &scenarios, plan.all_commands());
    assert!((oracle - want.mean).abs() <= SAME_SCENARIOS_REL * want.mean.abs());
    // A fresh estimate is reproducible from its seed and stored on the plan.
    let a = fresh_estimate(&problem, plan.all_commands(), 300, &mut rng(3, 1)).unwrap();
    let plan = plan
        .with_fresh_estimate(&problem, 300, &mut rng(3, 1))
        .unwrap();
    assert_eq!(plan.fresh(), Some(&a));
}

#[test]
fn fresh_estimate_rejects_too_few_scenarios_and_wrong_lengths() {
    let f = forecast(T);
    let models = [drone()];
    let s = starts(&DISTANCES);
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let problem = Problem::new(&models, &s, &f, T, &u).unwrap();
    let zero = vec![swarm_dyn::Command::<2>::zero(); 3 * T];
    assert!(matches!(
        fresh_estimate(&problem, &zero, 1, &mut rng(1, 1)),
        Err(planner::Error::InvalidSetting { .. })
    ));
    assert!(matches!(
        fresh_estimate(&problem, &zero[1..], 10, &mut rng(1, 1)),
        Err(planner::Error::DimensionMismatch { .. })
    ));
}

/// Per repetition `r = 1..R`: the in-sample value, the fresh value (as many fresh
/// scenarios as planning ones) and the long-run value (20 000 fresh scenarios) of the
/// default planner's plan chosen on only `N = 8` scenarios.
struct Values {
    in_sample: Vec<f64>,
    fresh: Vec<f64>,
    long_run: Vec<f64>,
}

const R: u64 = 40;
const FEW: usize = 8;
const LONG: usize = 20_000;

fn values() -> &'static Values {
    static V: std::sync::OnceLock<Values> = std::sync::OnceLock::new();
    V.get_or_init(|| {
        let f = forecast(T);
        let models = [drone()];
        let s = starts(&DISTANCES);
        let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
        let problem = Problem::new(&models, &s, &f, T, &u)
            .unwrap()
            .with_evaluation(EvaluationSettings {
                scenarios: FEW,
                drone_noise: true,
            })
            .unwrap();
        let mut v = Values {
            in_sample: vec![],
            fresh: vec![],
            long_run: vec![],
        };
        for r in 0..R {
            let plan = SeedAndClimb::default()
                .plan(&problem, &mut rng(100 + r, 0))
                .unwrap()
                .with_fresh_estimate(&problem, FEW, &mut rng(100 + r, 1))
                .unwrap();
            let long =
                fresh_estimate(&problem, plan.all_commands(), LONG, &mut rng(100 + r, 2)).unwrap();
            v.in_sample.push(plan.expected().mean);
            v.fresh.push(plan.fresh().unwrap().mean);
            v.long_run.push(long.mean);
        }
        v
    })
}

/// `mean(d) / (sd(d) / sqrt(R))` of the paired differences `d_r = a_r - b_r`.
fn t_statistic(a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len() as f64;
    let m = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    m / (var / n).sqrt()
}

/// The fresh value of a plan chosen on 8 scenarios is unbiased for its long-run value:
/// over 40 independent plans the mean of `fresh - long_run` is within
/// [`UNBIASED_T`] = 4 of its estimated standard errors of zero (false alarm about 3e-4).
///
/// Power: the same test on the in-sample value
/// (`in_sample_value_of_a_plan_chosen_on_few_scenarios_fails_the_unbiasedness_test`)
/// measures t ≈ 9.3 (a bias of 0.21 utility units, 4 % of the long-run value 5.25), so
/// a bias of half of it (t ≈ 4.7 for the same spread) would already be detected; the
/// fresh values measure t ≈ 1.0.
#[test]
fn fresh_value_is_unbiased_for_the_long_run_value() {
    let v = values();
    let t = t_statistic(&v.fresh, &v.long_run);
    eprintln!("fresh - long run: t = {t:.2}");
    assert!(t.abs() <= UNBIASED_T, "t = {t}");
}

/// Negative control of `fresh_value_is_unbiased_for_the_long_run_value`: the in-sample
/// value of the same plans (the maximum over candidates of a noisy sample average, the
/// optimiser's curse) is biased upward, and the same test rejects it.
#[test]
fn in_sample_value_of_a_plan_chosen_on_few_scenarios_fails_the_unbiasedness_test() {
    let v = values();
    let t = t_statistic(&v.in_sample, &v.long_run);
    let bias: f64 = v
        .in_sample
        .iter()
        .zip(&v.long_run)
        .map(|(a, b)| a - b)
        .sum::<f64>()
        / R as f64;
    let mean: f64 = v.long_run.iter().sum::<f64>() / R as f64;
    eprintln!("in sample - long run: t = {t:.2}, bias {bias:.3} (long-run mean {mean:.3})");
    assert!(t > UNBIASED_T, "t = {t}");
}
