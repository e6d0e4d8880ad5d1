//! Inputs that would exhaust the machine are refused up front: exit code 2 within a
//! second, one line naming the file and field (or the flag), under a 1 GB address-space
//! limit (so a refusal that comes after a huge allocation would abort instead). Each
//! refusal has its negative control: the same input at a plausible size runs, and the
//! limit is what refuses (lowering it refuses a run that passes by default).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::{MODEL_TOML, SMALL_SCENARIO, bin, temp_dir, texts};

/// The address-space limit the refusals run under, KiB (1 GiB): far below what any of
/// the refused inputs would allocate (hundreds of GB), far above what the binary needs
/// to start and refuse.
const ULIMIT_KB: u64 = 1 << 20;

/// A refusal must come within this time (the "within a second").
const REFUSAL_TIME: Duration = Duration::from_secs(1);

/// Runs the binary with `args` in `dir` under `ulimit -v ULIMIT_KB`; returns the exit
/// code, the stderr text and the wall time.
fn run_limited(dir: &Path, args: &[&str]) -> (Option<i32>, String, Duration) {
    let exe = assert_cmd::cargo::cargo_bin("swarm-mission");
    let mut script = format!("ulimit -v {ULIMIT_KB}; exec '{}'", exe.display());
    for a in args {
        script.push_str(&format!(" '{a}'"));
    }
    let clock = Instant::now();
    let out = std::process::Command::new("sh")
        .arg("-c")
        .arg(&script)
        .current_dir(dir)
        .output()
        .unwrap();
    let took = clock.elapsed();
    (out.status.code(), texts(&out).1, took)
}

/// Asserts a refusal: exit code 2, one line starting with `prefix`, within
/// [`REFUSAL_TIME`], nothing written.
fn assert_refused(dir: &Path, args: &[&str], prefix: &str) -> String {
    let (code, stderr, took) = run_limited(dir, args);
    assert_eq!(code, Some(2), "{args:?}: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    assert!(
        lines[0].starts_with(&format!("error: {prefix}")),
        "expected `{prefix}`: {stderr}"
    );
    assert!(took < REFUSAL_TIME, "{args:?} took {took:?}");
    assert!(!dir.join("res").exists(), "the output folder was created");
    lines[0].to_owned()
}

#[test]
fn a_step_number_jumping_to_a_billion_is_refused_naming_the_line_and_k() {
    let dir = temp_dir("limit-k");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(
        dir.join("y.csv"),
        "k,y1,y2\n1,2.0,1.0\n1000000000,4.0,2.0\n",
    )
    .unwrap();
    let e = assert_refused(
        &dir,
        &[
            "track",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--out",
            "res",
        ],
        "y.csv:3: field `k`: ",
    );
    assert!(e.contains("memory") && e.contains("--max-memory"), "{e}");
}

#[test]
fn a_step_number_jumping_to_a_thousand_runs() {
    let dir = temp_dir("limit-k-ok");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), "k,y1,y2\n1,2.0,1.0\n1000,4.0,2.0\n").unwrap();
    let (code, stderr, _) = run_limited(
        &dir,
        &[
            "track",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--out",
            "res",
        ],
    );
    assert_eq!(code, Some(0), "{stderr}");
    let filtered = std::fs::read_to_string(dir.join("res/filtered.csv")).unwrap();
    assert_eq!(filtered.lines().count(), 1 + 1000);
}

#[test]
fn a_forecast_of_a_hundred_million_steps_is_refused_naming_the_flag() {
    let dir = temp_dir("limit-forecast");
    common::write_inputs(&dir);
    assert_refused(
        &dir,
        &[
            "track",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--forecast",
            "100000000",
            "--out",
            "res",
        ],
        "--forecast: ",
    );
}

#[test]
fn a_forecast_below_the_limit_runs_and_a_lowered_limit_refuses_it() {
    let dir = temp_dir("limit-forecast-ok");
    common::write_inputs(&dir);
    let args = [
        "track",
        "--model",
        "m.toml",
        "--measurements",
        "y.csv",
        "--forecast",
        "10000",
        "--out",
        "res",
    ];
    let (code, stderr, _) = run_limited(&dir, &args);
    assert_eq!(code, Some(0), "{stderr}");
    std::fs::remove_dir_all(dir.join("res")).unwrap();
    // 10 008 steps of 2 KiB each are about 20 MB: a 1 MB limit refuses them.
    let mut lowered = args.to_vec();
    lowered.extend(["--max-memory", "1M"]);
    assert_refused(&dir, &lowered, "--forecast: ");
}

/// The small scenario with `from` replaced by `to`, written as `s.toml` in a new folder.
fn scenario_dir(name: &str, from: &str, to: &str) -> common::TestDir {
    let dir = temp_dir(name);
    assert!(SMALL_SCENARIO.contains(from));
    std::fs::write(dir.join("s.toml"), SMALL_SCENARIO.replace(from, to)).unwrap();
    dir
}

#[test]
fn a_horizon_of_a_hundred_thousand_is_refused_by_every_scenario_command() {
    let dir = scenario_dir("limit-horizon", "horizon = 3", "horizon = 100000");
    for cmd in [
        vec!["plan", "--scenario", "s.toml", "--out", "res"],
        vec![
            "plan",
            "--all-utilities",
            "--scenario",
            "s.toml",
            "--out",
            "res",
        ],
        vec!["run", "--scenario", "s.toml", "--out", "res"],
        vec![
            "run",
            "--monte-carlo",
            "4",
            "--scenario",
            "s.toml",
            "--out",
            "res",
        ],
        vec!["--scenario", "s.toml", "--out", "res"],
    ] {
        assert_refused(&dir, &cmd, "s.toml:5: field `horizon`: ");
    }
}

#[test]
fn a_hundred_million_scenarios_is_refused_naming_the_field_without_internal_names() {
    for value in ["100000000", "1e8"] {
        let dir = scenario_dir(
            "limit-scenarios",
            "scenarios = 20",
            &format!("scenarios = {value}"),
        );
        let e = assert_refused(
            &dir,
            &["plan", "--scenario", "s.toml", "--out", "res"],
            "s.toml:35: field `planner.scenarios`: ",
        );
        assert!(!e.contains("::") && !e.contains("MAX_"), "{e}");
    }
}

#[test]
fn the_small_scenario_passes_the_default_limits_and_a_lowered_work_limit_refuses_it() {
    let dir = scenario_dir("limit-small", "horizon = 3", "horizon = 3");
    let (code, stderr, _) = run_limited(&dir, &["plan", "--scenario", "s.toml", "--out", "res"]);
    assert_eq!(code, Some(0), "{stderr}");
    std::fs::remove_dir_all(dir.join("res")).unwrap();
    assert_refused(
        &dir,
        &[
            "plan",
            "--scenario",
            "s.toml",
            "--out",
            "res",
            "--max-work",
            "1000",
        ],
        "s.toml:",
    );
}

#[test]
fn a_billion_monte_carlo_runs_are_refused_naming_the_flag() {
    let dir = scenario_dir("limit-mc", "horizon = 3", "horizon = 3");
    assert_refused(
        &dir,
        &[
            "run",
            "--monte-carlo",
            "1000000000",
            "--scenario",
            "s.toml",
            "--out",
            "res",
        ],
        "--monte-carlo: ",
    );
}

#[test]
fn a_bad_limit_value_exits_with_code_2() {
    let dir = temp_dir("limit-bad");
    for v in [["--max-memory", "lots"], ["--max-work", "-1"]] {
        let out = bin(&dir)
            .args(["plan", "--out", "res", v[0], v[1]])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{v:?}");
        assert!(texts(&out).1.contains(v[0]), "{}", texts(&out).1);
    }
}

#[test]
fn huge_history_mission_steps_and_sampler_sizes_are_refused_naming_each_field() {
    let cases = [
        (
            "history = 6",
            "history = 1000000000",
            "s.toml:3: field `history`: ",
        ),
        (
            "mission_steps = 4",
            "mission_steps = 1000000000",
            "s.toml:4: field `mission_steps`: ",
        ),
        (
            "draws = 100",
            "draws = 1000000000",
            "field `sampler.draws`: ",
        ),
        (
            "chains = 2",
            "chains = 100000000",
            "field `sampler.chains`: ",
        ),
    ];
    for (from, to, prefix) in cases {
        let dir = scenario_dir("limit-fields", from, to);
        let e = assert_refused(&dir, &["--scenario", "s.toml", "--out", "res"], "s.toml:");
        assert!(e.contains(prefix), "{to}: {e}");
    }
}

/// The default run's Gibbs step is refused naming its scenario field, never a `sample`
/// flag the default run does not have (the control: `--draws` appears nowhere).
#[test]
fn the_default_runs_gibbs_step_is_refused_naming_the_scenario_field() {
    let dir = scenario_dir("limit-gibbs", "draws = 100", "draws = 100000000");
    let e = assert_refused(&dir, &["--scenario", "s.toml", "--out", "res"], "s.toml:");
    assert!(
        e.contains("field `sampler.draws`") && !e.contains("--draws"),
        "{e}"
    );
}

#[test]
fn too_many_threads_are_refused() {
    let dir = scenario_dir("limit-threads", "horizon = 3", "horizon = 3");
    assert_refused(
        &dir,
        &[
            "run",
            "--monte-carlo",
            "2",
            "--threads",
            "1000000",
            "--scenario",
            "s.toml",
            "--out",
            "res",
        ],
        "invalid value for --threads",
    );
}

/// The address space of the binary doing almost nothing (a 1-fix `track`), KiB: it ran
/// under 12 MB (measured); a margin for other builds.
const BASELINE_KB: u64 = 32 * 1024;

/// Runs `track` on a `steps`-step log under `ulimit -v kb`; returns the exit code.
fn track_under(dir: &Path, steps: usize, kb: u64) -> Option<i32> {
    let mut log = String::from("k,y1,y2\n");
    for k in 1..=steps {
        log.push_str(&format!("{k},{},{}\n", 2.0 * k as f64, k as f64));
    }
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    let _ = std::fs::remove_dir_all(dir.join("res"));
    let exe = assert_cmd::cargo::cargo_bin("swarm-mission");
    let script = format!(
        "ulimit -v {kb}; exec '{}' track --model m.toml --measurements y.csv --forecast 0 --out res",
        exe.display()
    );
    let out = std::process::Command::new("sh")
        .arg("-c")
        .arg(&script)
        .current_dir(dir)
        .output()
        .unwrap();
    out.status.code()
}

/// The memory estimate of `track` is an upper bound: 50 000 steps run under an address
/// space of the estimate (`Need::track`, about 98 MB) plus the baseline.
#[test]
fn track_runs_within_its_memory_estimate() {
    let dir = temp_dir("limit-estimate");
    let steps = 50_000;
    let estimate = mission::Need::track(steps, 0, mission::Culprit::flag("--forecast")).memory;
    let kb = BASELINE_KB + (estimate / 1024.0) as u64;
    assert_eq!(track_under(&dir, steps, kb), Some(0));
}

/// The control: under a third of the estimate the same run fails (the allocator aborts),
/// so the bound above is not vacuous.
#[test]
fn track_within_a_third_of_its_memory_estimate_rejects_the_run() {
    let dir = temp_dir("limit-estimate-low");
    let steps = 50_000;
    let estimate = mission::Need::track(steps, 0, mission::Culprit::flag("--forecast")).memory;
    let kb = (estimate / 3.0 / 1024.0) as u64;
    assert_ne!(track_under(&dir, steps, kb), Some(0));
}
