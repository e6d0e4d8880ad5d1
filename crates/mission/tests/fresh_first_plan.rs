//! `run` reports a fresh value of its first plan: the first plan's commands re-evaluated
//! on scenarios independent of the ones the plan was chosen on (docs/cli.md, `run`'s
//! `summary.json`).
//!
//! Oracle: an independent re-evaluation, here, of the first plan's commands on its own
//! problem (rebuilt from the scenario: the present belief's forecast, the drones' starts,
//! the utility, the evaluation settings) with the documented stream (`seed`, stream
//! `40 + 1` for the tiers utility): it must equal `run`'s fresh value and standard error.
//! Control: the same re-evaluation on the closed loop's stream (`Stream::ClosedLoop`, the
//! one the planner drew its scenarios from) reproduces the in-sample value, so the check
//! tells the two apart: a `run` that reported the in-sample value as fresh fails it (the
//! in-sample and fresh values differ here by far more than rounding).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use mission::{Scenario, Stream, run_mission_after, stream, track_history};
use planner::{Problem, fresh_estimate};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{Gaussian, KalmanFilter};

fn small() -> Scenario {
    let mut s = Scenario::paper().unwrap();
    s.mission_steps = 2;
    s.planner.evaluation.scenarios = 200;
    s.planner.planner.climb.max_evaluations = 200;
    s
}

#[test]
fn runs_fresh_value_is_an_independent_re_evaluation_of_the_first_plan() {
    let s = small();
    let tracked = track_history(&s).unwrap();
    let present = *tracked.present().unwrap();
    let run = run_mission_after(&s, tracked).unwrap();
    let plan = run.first_plan.as_ref().unwrap();
    let fresh = run.metrics.fresh_first_plan.expect("a fresh value");
    // The first plan's problem, rebuilt.
    let models = s.drone_models().unwrap();
    let starts: Vec<Gaussian<f64, 4>> = s.drones.iter().map(|d| d.start).collect();
    let forecast = KalmanFilter::new(&s.target.model)
        .forecast(&present, s.horizon)
        .unwrap();
    let utility = s.build_utility(s.utility.kind, &present).unwrap();
    let problem = Problem::new(&models, &starts, &forecast, s.horizon, &*utility)
        .unwrap()
        .with_discount(s.utility.discount)
        .with_evaluation(s.planner.evaluation)
        .unwrap();
    let n = s.planner.evaluation.scenarios;
    let mut documented = ChaCha8Rng::seed_from_u64(s.seed);
    documented.set_stream(Stream::FreshValues as u64 + 1); // tiers: index 1
    let again = fresh_estimate(&problem, plan.all_commands(), n, &mut documented).unwrap();
    eprintln!(
        "in-sample {:.4}, fresh {:.4} ± {:.4}, re-evaluated {:.4} ± {:.4}",
        run.metrics.expected_first_plan, fresh.mean, fresh.std_error, again.mean, again.std_error
    );
    assert_eq!(fresh, again);
    // Control: on the planner's own stream the same evaluation is the in-sample value,
    // which differs from the fresh one.
    let mut planning = stream(s.seed, Stream::ClosedLoop);
    let in_sample = fresh_estimate(&problem, plan.all_commands(), n, &mut planning).unwrap();
    assert!(
        (in_sample.mean - run.metrics.expected_first_plan).abs()
            <= 1e-9 * (1.0 + in_sample.mean.abs()),
        "{} vs {}",
        in_sample.mean,
        run.metrics.expected_first_plan
    );
    assert!(
        (fresh.mean - run.metrics.expected_first_plan).abs() > 1e-6,
        "fresh {} equals the in-sample value",
        fresh.mean
    );
}

#[test]
fn runs_summary_and_table_report_the_fresh_value() {
    let s = small();
    let report = mission::run_report(&s).unwrap();
    let summary = report.output.get("summary.json").expect("summary.json");
    let v: serde_json::Value = serde_json::from_slice(summary).unwrap();
    let fresh = v["fresh_expected_utility_first_plan"].as_f64().unwrap();
    let se = v["fresh_std_error_first_plan"].as_f64().unwrap();
    assert!(fresh.is_finite() && se > 0.0, "{fresh} {se}");
    assert_ne!(fresh, v["expected_utility_first_plan"].as_f64().unwrap());
    assert!(
        report.table.contains("fresh (independent scenarios)"),
        "{}",
        report.table
    );
}
