//! The closed loop with several targets (issue 19): `[[targets]]` scenarios tracked from
//! detections with clutter, the swarm re-planned on the confirmed tracks; the CLI's
//! `run` and `run --monte-carlo`, and the bad input of `[[targets]]`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{bin, temp_dir, texts};
use mission::{Scenario, run_multi_mission};
use nalgebra::Vector2;
use utility::{ClosestDrone, Combine, Kernel, MultiTarget, Utility};

/// The campaign's scenario (docs/multi-target.toml), read as a user would.
const CAMPAIGN: &str = include_str!("../../../docs/multi-target.toml");

/// The campaign shortened for the default suite: fewer intervals and scenarios.
fn small() -> Scenario {
    let mut scn = Scenario::from_toml("multi-target.toml", CAMPAIGN).unwrap();
    scn.mission_steps = 6;
    scn.planner.evaluation.scenarios = 30;
    scn.planner.planner.climb.max_evaluations = 60;
    scn
}

#[test]
fn three_targets_are_tracked_through_clutter_and_the_drones_split_among_them() {
    let scn = small();
    let spec = scn.multi.as_ref().unwrap();
    assert_eq!(spec.targets.len(), 3);
    assert!(spec.clutter);
    let run = run_multi_mission(&scn).unwrap();
    assert_eq!(run.steps.len(), 6);
    // The history's scans hold clutter (1.2 false alarms per scan on average: P(none in
    // 8 scans) = e^{-9.6} < 1e-4).
    assert!(run.history.iter().any(|s| s.clutter.iter().any(|&c| c)));
    // A plan exists at the present, and at the end each true target has a track within
    // the cut-off (confirmation is 2 of 3 scans at p_detect 0.9; the number of confirmed
    // tracks is not asserted here).
    let first = run.first_plan.as_ref().expect("a plan at the present");
    assert!(first.rendezvous_target(0).is_some());
    let last = run.steps.last().unwrap();
    assert!(last.errors.iter().all(Option::is_some), "{:?}", last.errors);
    // The drones do not all go after one target: at the end at least two targets have a
    // drone nearest to them.
    let mut near: Vec<usize> = last.nearest_target.clone();
    near.sort_unstable();
    near.dedup();
    assert!(near.len() >= 2, "every drone nearest one target: {near:?}");
    // Every applied command is admissible (|u| <= g Vmax, g = 1 1/s, Vmax = 30 m/s).
    for st in &run.steps {
        for u in &st.commands {
            assert!(u.norm() <= 30.0 * (1.0 + 1e-9), "|u| = {}", u.norm());
        }
    }
    assert!(run.metrics.utility.is_finite() && run.metrics.rmse.is_finite());
    assert_eq!(run.split.coverage.len(), 3);
    let drones: f64 = run.split.drones.iter().sum();
    assert!(
        (drones - 6.0).abs() < 1e-12,
        "the split counts every drone once"
    );
}

/// The realised utility of each interval, recomputed from the recorded true positions
/// by the utility crate directly: the sum over the three targets of eq. 10 with the
/// scenario's Gaussian kernel (40 m).
fn recomputed(st: &mission::MultiStep, only_first: bool) -> f64 {
    let per = ClosestDrone::new(Kernel::gaussian(40.0).unwrap());
    let d: Vec<Vector2<f64>> = st.drones.iter().map(|x| Vector2::new(x[0], x[1])).collect();
    let t: Vec<Vector2<f64>> = st
        .targets
        .iter()
        .map(|x| Vector2::new(x[0], x[1]))
        .collect();
    if only_first {
        per.instantaneous(&t[0], &d)
    } else {
        MultiTarget::new(per, Combine::Sum).instantaneous_over(&t, &d)
    }
}

#[test]
fn realised_utility_is_the_sum_over_the_true_targets() {
    let run = run_multi_mission(&small()).unwrap();
    for st in &run.steps {
        let want = recomputed(st, false);
        assert!((st.utility - want).abs() <= 1e-12 * (1.0 + want.abs()));
    }
    let total: f64 = run.steps.iter().map(|s| s.utility).sum();
    assert!((run.metrics.utility - total).abs() <= 1e-12 * (1.0 + total.abs()));
}

/// Negative control: the recomputation tells a run scored on the first target only apart
/// (the drones are spread, so the other targets' terms are not all zero).
#[test]
fn realised_utility_check_rejects_scoring_the_first_target_only() {
    let run = run_multi_mission(&small()).unwrap();
    let differs = run
        .steps
        .iter()
        .filter(|st| (st.utility - recomputed(st, true)).abs() > 1e-9)
        .count();
    assert!(differs > 0, "no interval tells the wrong variant apart");
}

#[test]
fn a_run_is_reproducible_from_its_seed_and_changes_with_it() {
    let a = run_multi_mission(&small()).unwrap();
    let b = run_multi_mission(&small()).unwrap();
    assert_eq!(a.metrics.utility.to_bits(), b.metrics.utility.to_bits());
    assert_eq!(a.steps, b.steps);
    let c = run_multi_mission(&small().with_seed(20)).unwrap();
    assert_ne!(a.steps[0].scan, c.steps[0].scan);
}

#[test]
fn the_paper_scenario_has_no_targets_table() {
    assert!(Scenario::paper().unwrap().multi.is_none());
}

/// The campaign file, shortened through its own keys for the CLI tests.
fn small_text() -> String {
    CAMPAIGN
        .replace("mission_steps = 20", "mission_steps = 3")
        .replace("scenarios = 100", "scenarios = 20")
        .replace("max_evaluations = 1000", "max_evaluations = 30")
}

#[test]
fn cli_run_writes_the_mission_the_tracks_and_the_figure() {
    let dir = temp_dir("multi-run");
    std::fs::write(dir.join("s.toml"), small_text()).unwrap();
    let out = bin(&dir)
        .args(["run", "--scenario", "s.toml", "--out", "res"])
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let mission = std::fs::read_to_string(dir.join("res/mission.csv")).unwrap();
    let header = mission.lines().next().unwrap();
    assert!(header.starts_with("k,t,utility,expected,gospa,tracks,T1_x1,T1_x2,T1_min_distance"));
    assert!(header.ends_with("d6_u2,d6_target"), "{header}");
    assert_eq!(mission.lines().count(), 1 + 3);
    let tracks = std::fs::read_to_string(dir.join("res/tracks.csv")).unwrap();
    assert!(tracks.starts_with("k,track,m1,m2,m3,m4,P11,"));
    let svg = std::fs::read_to_string(dir.join("res/fig_targets.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("clutter"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("res/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["targets"].as_array().unwrap().len(), 3);
    assert!(summary["mission_utility"].as_f64().unwrap().is_finite());
}

#[test]
fn cli_monte_carlo_adds_per_target_columns() {
    let dir = temp_dir("multi-mc");
    std::fs::write(
        dir.join("s.toml"),
        small_text().replace("mission_steps = 3", "mission_steps = 2"),
    )
    .unwrap();
    let out = bin(&dir)
        .args([
            "run",
            "--scenario",
            "s.toml",
            "--monte-carlo",
            "2",
            "--out",
            "mc",
        ])
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let csv = std::fs::read_to_string(dir.join("mc/montecarlo.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert_eq!(
        header,
        "run,seed,tracking_rmse,mean_nees,first_rendezvous,mission_utility,\
         expected_utility_first_plan,gospa,target1_coverage,target2_coverage,\
         target3_coverage,target1_drones,target2_drones,target3_drones"
    );
    assert_eq!(csv.lines().count(), 3);
    assert!(stdout.contains("target 1"), "{stdout}");
}

/// Runs `run` on a scenario text; returns the one error line (exit 2, no output).
fn run_error(text: &str) -> String {
    let dir = temp_dir("multi-bad");
    std::fs::write(dir.join("s.toml"), text).unwrap();
    let out = bin(&dir)
        .args(["run", "--scenario", "s.toml", "--out", "res"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "exit code");
    assert!(!dir.join("res").exists(), "the output folder was created");
    let (_, stderr) = texts(&out);
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    lines[0].to_owned()
}

#[test]
fn targets_together_with_target_is_refused_naming_both() {
    let text = small_text().replacen(
        "[[targets]]",
        "[target]\ndt = 1.0\nviscosity = 0.02\naccel_psd = 0.5\nmeas_std = 5.0\nprior_mean = [0.0, 0.0, 0.0, 0.0]\nprior_cov = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]\n\n[[targets]]",
        1,
    );
    let e = run_error(&text);
    assert!(
        e.contains("s.toml:") && e.contains("targets") && e.contains("[target]"),
        "{e}"
    );
}

#[test]
fn an_empty_targets_array_is_refused() {
    let start = CAMPAIGN.find("[[targets]]").unwrap();
    let end = CAMPAIGN.find("[detections]").unwrap();
    let text = format!("targets = []\n{}{}", &CAMPAIGN[..start], &CAMPAIGN[end..]);
    // `targets = []` must come before any table: put it at the top.
    let e = run_error(&text);
    assert!(
        e.contains("s.toml:1") && e.contains("targets") && e.contains("at least one"),
        "{e}"
    );
}

#[test]
fn a_second_target_with_another_interval_is_refused_naming_it() {
    let text = small_text().replacen(
        "dt = 1.0\nviscosity = 0.02\naccel_psd = 0.5\nmeas_std = 5.0\nprior_mean = [250.0",
        "dt = 2.0\nviscosity = 0.02\naccel_psd = 0.5\nmeas_std = 5.0\nprior_mean = [250.0",
        1,
    );
    let e = run_error(&text);
    assert!(e.contains("targets[1].dt"), "{e}");
}

#[test]
fn an_unknown_combination_of_targets_is_refused_with_its_line() {
    let text = small_text().replace("over_targets = \"sum\"", "over_targets = \"max\"");
    let e = run_error(&text);
    assert!(
        e.contains("s.toml:") && e.contains("utility.over_targets") && e.contains("\"worst\""),
        "{e}"
    );
}

#[test]
fn detections_without_targets_are_refused() {
    let e = run_error(&format!(
        "{}\n[detections]\np_detect = 0.9\n",
        mission::DEFAULT_SCENARIO
    ));
    assert!(e.contains("detections") && e.contains("[[targets]]"), "{e}");
}

#[test]
fn a_negative_clutter_density_is_refused_with_its_line() {
    let e = run_error(&small_text().replace("clutter_density = 1e-6", "clutter_density = -1e-6"));
    assert!(
        e.contains("s.toml:") && e.contains("detections.clutter_density"),
        "{e}"
    );
}

#[test]
fn targets_with_wind_are_refused() {
    let e = run_error(&format!(
        "{}\n[wind]\nvelocity = [3.0, 0.0]\n",
        small_text()
    ));
    assert!(e.contains("wind") && e.contains("[[targets]]"), "{e}");
}

#[test]
fn plan_with_targets_is_refused_pointing_to_run() {
    let dir = temp_dir("multi-plan");
    std::fs::write(dir.join("s.toml"), small_text()).unwrap();
    let out = bin(&dir)
        .args(["plan", "--scenario", "s.toml", "--out", "res"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let (_, stderr) = texts(&out);
    assert!(
        stderr.contains("targets") && stderr.contains("run"),
        "{stderr}"
    );
}
