//! A range-bearing radar in a scenario's `[target]` (issue 17): `plan`, `run` and `run
//! --monte-carlo` simulate `(range, bearing)` fixes, the command centre tracks with the
//! UKF (DESIGN.md's default sigma points) and the planner gets its forecast. The
//! closed-loop track's NEES is checked against chi-square bounds over missions, with the
//! obvious wrong trackers (the Cartesian Kalman filter fed converted fixes with the
//! radar's range variance on both axes; a UKF that ignores the bearing's wrap, on a
//! target crossing `±π`) as negative controls; bad input is one line
//! naming the file and the field, exit 2.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::path::Path;

use common::{bin, read_csv, temp_dir, texts};
use mission::{MissionRun, SCENARIO_LINEARISATION, Scenario, run_mission};
use nalgebra::{Matrix2, Vector2};
use nalgebra::{SMatrix, SVector};
use track_core::{
    Fix, Gaussian, KalmanFilter, LinearGaussian, NonlinearFilter, Observation, RangeBearing,
    chi_square_interval, nees, position_observation,
};

/// A target about 1.5 km from the radar (cross-range sd `1500 · 0.02 = 30` m, three
/// times the range sd), one drone near it, a small planner budget.
const RADAR_SCENARIO: &str = "\
name = \"radar loop\"
seed = 1
history = 10
mission_steps = 6
horizon = 3
fix_loss = 0.1
rendezvous_radius = 25.0

[target]
dt = 1.0
viscosity = 0.05
accel_psd = 0.5
prior_mean = [1500.0, 200.0, -3.0, 2.0]
prior_cov = [[400.0, 0.0, 0.0, 0.0], [0.0, 400.0, 0.0, 0.0], [0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 4.0]]

[target.radar]
kind = \"range-bearing\"
position = [0.0, 0.0]
range_std = 10.0
bearing_std = 0.02

[[drones]]
name = \"a\"
position = [1600.0, 300.0]
viscosity = 1.0
vmax = 20.0

[utility]
kind = \"closest\"
length_scale = 30.0

[planner]
scenarios = 10
max_evaluations = 20
";

fn scenario(seed: u64) -> Scenario {
    Scenario::from_toml("s.toml", RADAR_SCENARIO)
        .unwrap()
        .with_seed(seed)
}

#[test]
fn plan_run_and_monte_carlo_take_a_radar_scenario() {
    let dir = temp_dir("radar-scenario");
    std::fs::write(dir.join("s.toml"), RADAR_SCENARIO).unwrap();
    for (args, files) in [
        (
            vec!["plan", "--scenario", "s.toml", "--out", "p"],
            vec!["p/plan.csv", "p/plan.json", "p/forecast.csv"],
        ),
        (
            vec!["run", "--scenario", "s.toml", "--out", "r"],
            vec!["r/mission.csv", "r/summary.json"],
        ),
        (
            vec![
                "run",
                "--scenario",
                "s.toml",
                "--monte-carlo",
                "3",
                "--out",
                "m",
            ],
            vec!["m/montecarlo.csv"],
        ),
    ] {
        let out = bin(&dir).args(&args).output().unwrap();
        let (stdout, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(0), "{args:?}: {stdout}{stderr}");
        for f in files {
            assert!(dir.join(f).exists(), "{f} missing after {args:?}");
        }
    }
    let (header, rows) = read_csv(&dir.join("m/montecarlo.csv"));
    for col in ["seed", "tracking_rmse", "mean_nees"] {
        assert!(header.iter().any(|h| h == col), "{col} not in {header:?}");
    }
    assert_eq!(rows.len(), 3);
    let rmse = header.iter().position(|h| h == "tracking_rmse").unwrap();
    // Finite, and of the order of the cross-range noise (30 m), not of the 1.5 km range.
    assert!(rows.iter().all(|r| r[rmse].is_finite() && r[rmse] < 200.0));
    // The loop's mission.csv has the filtered estimate near the truth.
    let (h, rows) = read_csv(&dir.join("r/mission.csv"));
    let (x1, m1) = (
        h.iter().position(|c| c == "x1").unwrap(),
        h.iter().position(|c| c == "m1").unwrap(),
    );
    assert!(rows.iter().all(|r| (r[x1] - r[m1]).abs() < 200.0));
}

/// The fixes of a mission as the command centre got them: the history's (lost ones
/// missing) then each interval's, missing where the loop lost it.
fn loop_fixes(run: &MissionRun, history: usize) -> Vec<Fix<f64, 2>> {
    let mut fixes = run.tracked.fixes.clone();
    for s in &run.steps {
        fixes.push(if s.fix_lost {
            Fix::missing()
        } else {
            run.tracked.truth.fixes[history + s.k - 1]
        });
    }
    fixes
}

/// The closed loop's target belief is the UKF's over the same fixes (the oracle: the
/// batch `NonlinearFilter::filter`, a separate code path from the loop's per-interval
/// step). A loop that kept the Kalman update (the placeholder linear radar) on the
/// `(range, bearing)` fixes would be 1.5 km off.
#[test]
fn the_loops_target_belief_is_the_batch_ukf_over_the_same_fixes() {
    // The first seed whose loop lost a fix (fix_loss = 0.1 over 6 intervals).
    let (scn, run) = (1..=30)
        .map(|seed| {
            let scn = scenario(seed);
            let run = run_mission(&scn).unwrap();
            (scn, run)
        })
        .find(|(_, run)| run.steps.iter().any(|s| s.fix_lost))
        .unwrap();
    let radar = scn.target.radar.unwrap();
    let f = NonlinearFilter::new(&scn.target.model, &radar, SCENARIO_LINEARISATION).unwrap();
    let out = f
        .filter(&scn.target.prior, &loop_fixes(&run, scn.history))
        .unwrap();
    assert!(
        run.steps.iter().any(|s| s.fix_lost),
        "no lost fix exercised"
    );
    for s in &run.steps {
        let batch = &out.filtered[scn.history + s.k - 1];
        let scale = batch.cov.abs().max();
        assert!((s.estimate.mean - batch.mean).abs().max() < 1e-9 * 2000.0);
        assert!((s.estimate.cov - batch.cov).abs().max() < 1e-9 * scale);
    }
}

/// The Cartesian Kalman filter fed the fixes converted to positions, with the radar's
/// range variance on both axes (the placeholder linear radar of a radar model): the
/// obvious wrong tracker, overconfident across the beam by `(r σθ / σr)² = 9`.
fn converted_kf_nees(scn: &Scenario, run: &MissionRun) -> f64 {
    let radar = scn.target.radar.unwrap();
    let p = radar.position();
    let converted: Vec<Fix<f64, 2>> = loop_fixes(run, scn.history)
        .iter()
        .map(|f| match (f.get(0), f.get(1)) {
            (Some(r), Some(b)) => Fix::full(Vector2::new(p[0] + r * b.cos(), p[1] + r * b.sin())),
            _ => Fix::missing(),
        })
        .collect();
    let model = LinearGaussian::from_matrices(
        *scn.target.model.transition(),
        *scn.target.model.process_cov(),
        position_observation::<f64, 4, 2>().unwrap(),
        Matrix2::identity() * radar.range_std().powi(2),
    )
    .unwrap();
    let out = KalmanFilter::new(&model)
        .filter(&scn.target.prior, &converted)
        .unwrap();
    let last: &Gaussian<f64, 4> = out.filtered.last().unwrap();
    nees(last, &run.steps.last().unwrap().target).unwrap()
}

/// Over 40 missions (seeds 1..=40) the closed-loop UKF track's NEES at the last interval
/// averages inside the two-sided 99.9% chi-square interval of `χ²(4 · 40) / 40`
/// (about [2.7, 5.6]; the missions are independent, one NEES each). The negative
/// control: the converted-fix Kalman filter on the same fixes is refused by the same
/// interval. Power: its cross-beam variance is understated 9-fold, so its NEES is of the
/// order of 10 or more per mission; the measured mean is far above the upper bound (a
/// margin of several times the bound's distance from 4), so the test rejects it with
/// probability close to 1, while a consistent tracker passes with probability 0.999.
/// Measured (2026-12-17): UKF 4.06, converted KF 12.45, interval [2.69, 5.64].
#[test]
fn closed_loop_ukf_nees_is_within_chi_square_bounds_and_the_converted_kf_is_not() {
    let runs = 40;
    let (lo, hi) = chi_square_interval(4.0, runs, 0.999).unwrap();
    let mut ukf = 0.0;
    let mut wrong = 0.0;
    for seed in 1..=runs as u64 {
        let scn = scenario(seed);
        let run = run_mission(&scn).unwrap();
        ukf += run.steps.last().unwrap().nees;
        wrong += converted_kf_nees(&scn, &run);
    }
    let (ukf, wrong) = (ukf / runs as f64, wrong / runs as f64);
    eprintln!("mean NEES: UKF {ukf:.3}, converted KF {wrong:.3}, bounds [{lo:.3}, {hi:.3}]");
    assert!(
        (lo..=hi).contains(&ukf),
        "UKF mean NEES {ukf} outside [{lo}, {hi}]"
    );
    assert!(
        wrong > hi,
        "the converted KF's NEES {wrong} was not caught (<= {hi})"
    );
}

/// Runs `args` in a folder holding `s.toml = text`; the one stderr line of exit 2.
fn cli_error(name: &str, text: &str, args: &[&str]) -> String {
    let dir = temp_dir(name);
    std::fs::write(dir.join("s.toml"), text).unwrap();
    let out = bin(&dir).args(args).output().unwrap();
    let (stdout, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stdout}{stderr}");
    assert!(!Path::new(&dir.join("o")).exists(), "output written");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    lines[0].to_owned()
}

fn run_error(name: &str, text: &str) -> String {
    cli_error(name, text, &["run", "--scenario", "s.toml", "--out", "o"])
}

#[test]
fn bad_radar_keys_in_a_scenario_are_one_line_naming_file_and_field() {
    for (from, to, field) in [
        (
            "bearing_std = 0.02",
            "bearing_std = 5.0",
            "target.radar.bearing_std",
        ),
        (
            "range_std = 10.0",
            "range_std = -1.0",
            "target.radar.range_std",
        ),
        (
            "kind = \"range-bearing\"",
            "kind = \"cartesian\"",
            "target.radar.kind",
        ),
        (
            "position = [0.0, 0.0]",
            "position = [0.0]",
            "target.radar.position",
        ),
        (
            "bearing_std = 0.02",
            "bearing_std = 0.02\nbearing_unit = \"deg\"",
            "bearing_unit",
        ),
        (
            "prior_mean",
            "meas_std = 5.0\nprior_mean",
            "target.meas_std",
        ),
    ] {
        assert!(RADAR_SCENARIO.contains(from));
        let e = run_error("radar-key", &RADAR_SCENARIO.replacen(from, to, 1));
        assert!(e.contains("s.toml:") && e.contains(field), "{to}: {e}");
    }
}

#[test]
fn a_radar_at_the_targets_start_is_refused_naming_the_radar_position() {
    let text = RADAR_SCENARIO.replace("position = [0.0, 0.0]", "position = [1500.0, 200.0]");
    let e = run_error("radar-start", &text);
    assert!(
        e.contains("s.toml:") && e.contains("target.radar.position") && e.contains("start"),
        "{e}"
    );
    // Negative control: a metre away the scenario parses (the range is defined).
    let near = RADAR_SCENARIO.replace("position = [0.0, 0.0]", "position = [1501.0, 200.0]");
    assert!(Scenario::from_toml("s.toml", &near).is_ok());
}

#[test]
fn a_radar_with_drone_sensors_or_several_targets_or_the_full_report_is_refused() {
    let sensors = format!(
        "{RADAR_SCENARIO}\n[[drones]]\nname = \"b\"\nposition = [1400.0, 100.0]\nviscosity = 1.0\nvmax = 20.0\n\n[drones.sensor]\nrange_std0 = 1.0\nrange_scale = 60.0\np_detect = 0.9\nmax_range = 300.0\n"
    );
    let e = run_error("radar-sensor", &sensors);
    assert!(
        e.contains("s.toml:") && e.contains("drones[1].sensor"),
        "{e}"
    );
    let e = cli_error(
        "radar-report",
        RADAR_SCENARIO,
        &["--scenario", "s.toml", "--out", "o"],
    );
    assert!(e.contains("s.toml:") && e.contains("target.radar"), "{e}");

    let campaign = include_str!("../../../docs/multi-target.toml");
    let first = "meas_std = 5.0\nprior_mean = [-300.0";
    let second = "\n[[targets]]           # moving north";
    assert!(campaign.contains(first) && campaign.contains(second));
    let radar = "[targets.radar]\nkind = \"range-bearing\"\nposition = [0.0, 0.0]\nrange_std = 10.0\nbearing_std = 0.02\n";
    let multi = campaign
        .replacen(first, "prior_mean = [-300.0", 1)
        .replacen(second, &format!("\n{radar}{second}"), 1);
    let e = run_error("radar-multi", &multi);
    assert!(
        e.contains("s.toml:") && e.contains("targets[0].radar"),
        "{e}"
    );
    // Negative control: without the sensor drone the radar scenario runs (the sensor
    // refusal is not a refusal of every radar scenario).
    assert!(Scenario::from_toml("s.toml", RADAR_SCENARIO).is_ok());
}

/// The radar scenario with the target west of the radar moving south at 25 m/s: its
/// bearing crosses the `±π` line at about `k = 12` (the viscosity slows it), four intervals before the mission's
/// last (`k = 16`).
fn behind_the_radar(seed: u64) -> Scenario {
    let text = RADAR_SCENARIO
        .replace(
            "prior_mean = [1500.0, 200.0, -3.0, 2.0]",
            "prior_mean = [-1500.0, 220.0, 0.0, -25.0]",
        )
        .replace("position = [1600.0, 300.0]", "position = [-1400.0, 100.0]")
        .replace("vmax = 20.0", "vmax = 30.0");
    Scenario::from_toml("s.toml", &text)
        .unwrap()
        .with_seed(seed)
}

/// The range-bearing radar with the bearing treated as an ordinary number: no wrapping
/// of residuals, the arithmetic mean of the sigma points' bearings (the obvious wrong
/// tracker for a target crossing the `±π` line).
struct NoWrap(RangeBearing<f64>);

impl Observation<f64, 4, 2> for NoWrap {
    fn measure(&self, x: &SVector<f64, 4>) -> track_core::Result<SVector<f64, 2>> {
        self.0.measure(x)
    }
    fn jacobian(&self, x: &SVector<f64, 4>) -> track_core::Result<SMatrix<f64, 2, 4>> {
        Observation::<f64, 4, 2>::jacobian(&self.0, x)
    }
    fn noise_cov(&self) -> &SMatrix<f64, 2, 2> {
        Observation::<f64, 4, 2>::noise_cov(&self.0)
    }
}

/// Over 40 missions (seeds 1..=40; at least 30 cross `±π` between `x_1` and the end) the closed-loop UKF's NEES
/// at the last interval averages inside the 99.9% chi-square interval of `χ²(160)/40`;
/// the negative control, the same UKF ignoring the wrap on the same fixes (a failed
/// filter counted as NEES = ∞), is far above it. Power: at the crossing the unwrapped
/// residual is about `2π / 0.02 ≈ 314` bearing sds, which throws the estimate off by
/// far more than its covariance four intervals later. Measured (2026-12-17): 37 of 40
/// crossed; UKF 3.27, no-wrap UKF 5.5e4, interval [2.69, 5.64].
#[test]
fn closed_loop_ukf_across_the_bearing_wrap_is_consistent_and_a_no_wrap_ukf_is_not() {
    let runs = 40;
    let (lo, hi) = chi_square_interval(4.0, runs, 0.999).unwrap();
    let (mut ukf, mut wrong, mut crossed) = (0.0, 0.0, 0);
    for seed in 1..=runs as u64 {
        let scn = behind_the_radar(seed);
        let run = run_mission(&scn).unwrap();
        let last = run.steps.last().unwrap();
        let first = run.tracked.truth.states[0];
        crossed += usize::from(first[1] > 0.0 && last.target[1] < 0.0);
        ukf += last.nees;
        let radar = NoWrap(scn.target.radar.unwrap());
        let f = NonlinearFilter::new(&scn.target.model, &radar, SCENARIO_LINEARISATION).unwrap();
        wrong += f
            .filter(&scn.target.prior, &loop_fixes(&run, scn.history))
            .ok()
            .and_then(|o| nees(o.filtered.last().unwrap(), &last.target).ok())
            .filter(|v| v.is_finite())
            .unwrap_or(f64::INFINITY);
    }
    let (ukf, wrong) = (ukf / runs as f64, wrong / runs as f64);
    eprintln!(
        "across the wrap ({crossed} of {runs} crossed): UKF {ukf:.3}, no-wrap UKF {wrong:.3e}, \
         bounds [{lo:.3}, {hi:.3}]"
    );
    assert!(
        crossed >= 30,
        "only {crossed} of {runs} missions crossed the wrap"
    );
    assert!(
        (lo..=hi).contains(&ukf),
        "UKF mean NEES {ukf} outside [{lo}, {hi}]"
    );
    assert!(wrong > 10.0 * hi, "the no-wrap UKF was not caught: {wrong}");
}

/// [`RADAR_SCENARIO`] with `keys` added to its `[target.radar]` table.
fn with_radar_keys(keys: &str) -> String {
    let anchor = "bearing_std = 0.02\n";
    assert!(RADAR_SCENARIO.contains(anchor));
    RADAR_SCENARIO.replacen(anchor, &format!("{anchor}{keys}\n"), 1)
}

/// The worst differences of a run's beliefs (the history's `x_{k|k}` and every loop
/// interval's) from the batch filter `lin` over the same fixes: `(means, covariances
/// relative to their scale)`.
fn belief_gap(scn: &Scenario, run: &MissionRun, lin: track_core::Linearisation<f64>) -> (f64, f64) {
    let radar = scn.target.radar.unwrap();
    let f = NonlinearFilter::new(&scn.target.model, &radar, lin).unwrap();
    let out = f
        .filter(&scn.target.prior, &loop_fixes(run, scn.history))
        .unwrap();
    let (mut dm, mut dc) = (0.0f64, 0.0f64);
    let pairs = run.tracked.filtered.iter().zip(&out.filtered).chain(
        run.steps
            .iter()
            .map(|s| (&s.estimate, &out.filtered[scn.history + s.k - 1])),
    );
    for (got, batch) in pairs {
        dm = dm.max((got.mean - batch.mean).abs().max());
        dc = dc.max((got.cov - batch.cov).abs().max() / batch.cov.abs().max());
    }
    (dm, dc)
}

/// A scenario's `[target.radar] filter` chooses the command centre's tracker, over the
/// history (`plan`'s belief) and in the closed loop (`run`, `run --monte-carlo`): with
/// `filter = "ekf"`, `"iekf"` and `"ukf"` with other sigma points (`ukf_alpha = 0.5`,
/// `ukf_beta = 1`, `ukf_kappa = 1`) the run's beliefs equal the batch filter of that kind
/// over the same fixes to 1e-9 (the oracle: `NonlinearFilter::filter`, a separate code
/// path from the loop's per-interval step). Negative controls: each run's beliefs differ
/// from the default UKF's batch by more than 1e-4 m, fifty times the pass tolerance (so a
/// loop that ignored the key is caught), and the default scenario equals `filter = "ukf"` with the default sigma
/// points written out, bit for bit (today's behaviour unchanged).
#[test]
fn a_scenarios_radar_filter_key_chooses_the_loops_tracker() {
    use track_core::{Iterations, Linearisation, SigmaPoints};
    let seed = (1..=30)
        .find(|&s| {
            run_mission(&scenario(s))
                .unwrap()
                .steps
                .iter()
                .any(|st| st.fix_lost)
        })
        .unwrap();
    let cases = [
        ("filter = \"ekf\"", Linearisation::Extended),
        (
            "filter = \"iekf\"",
            Linearisation::Iterated(Iterations::default()),
        ),
        (
            "filter = \"ukf\"\nukf_alpha = 0.5\nukf_beta = 1.0\nukf_kappa = 1.0",
            Linearisation::Unscented(SigmaPoints {
                alpha: 0.5,
                beta: 1.0,
                kappa: 1.0,
            }),
        ),
    ];
    for (keys, lin) in cases {
        let scn = Scenario::from_toml("s.toml", &with_radar_keys(keys))
            .unwrap()
            .with_seed(seed);
        assert_eq!(scn.target.radar_filter, lin);
        let run = run_mission(&scn).unwrap();
        let (dm, dc) = belief_gap(&scn, &run, lin);
        assert!(dm < 1e-9 * 2000.0 && dc < 1e-9, "{keys}: {dm} {dc}");
        let (cm, _) = belief_gap(&scn, &run, SCENARIO_LINEARISATION);
        // Well above the pass tolerance (2e-6 m): measured 0.11 m (EKF), 0.10 m (IEKF),
        // 1.5e-3 m (the other sigma points).
        assert!(cm > 1e-4, "{keys}: the default UKF's beliefs ({cm})");
    }
    let default = run_mission(&scenario(seed)).unwrap();
    let explicit = Scenario::from_toml(
        "s.toml",
        &with_radar_keys("filter = \"ukf\"\nukf_alpha = 1.0\nukf_beta = 2.0\nukf_kappa = 0.0"),
    )
    .unwrap()
    .with_seed(seed);
    assert_eq!(scenario(seed).target.radar_filter, SCENARIO_LINEARISATION);
    let explicit = run_mission(&explicit).unwrap();
    assert_eq!(default.tracked.filtered, explicit.tracked.filtered);
    for (a, b) in default.steps.iter().zip(&explicit.steps) {
        assert_eq!(a.estimate, b.estimate);
        assert_eq!(a.drones, b.drones);
    }
}

/// `plan`, `run` and `run --monte-carlo` take the keys (exit 0, with an EKF tracker).
#[test]
fn plan_run_and_monte_carlo_take_a_radar_filter_key() {
    let dir = temp_dir("radar-filter-cli");
    std::fs::write(dir.join("s.toml"), with_radar_keys("filter = \"ekf\"")).unwrap();
    for args in [
        vec!["plan", "--scenario", "s.toml", "--out", "p"],
        vec!["run", "--scenario", "s.toml", "--out", "r"],
        vec![
            "run",
            "--scenario",
            "s.toml",
            "--monte-carlo",
            "2",
            "--out",
            "m",
        ],
    ] {
        let out = bin(&dir).args(&args).output().unwrap();
        let (stdout, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(0), "{args:?}: {stdout}{stderr}");
    }
}

/// Bad tracker keys are exit 2 with one line naming the file, the key's line and the
/// field: an unknown filter name, a sigma-point key with a non-UKF filter, sigma points
/// the UKF refuses (`alpha <= 0`, `4 + kappa <= 0`, a non-number), and the keys in a
/// model file (`track` takes `--filter`). Control: the same keys with good values run
/// (above).
#[test]
fn bad_radar_filter_keys_are_one_line_naming_file_line_and_field() {
    // The radar table's keys start on line 18 of the scenario: `filter` or the first
    // added key is on line 19.
    for (keys, field, what) in [
        ("filter = \"kf\"", "target.radar.filter", "unknown filter"),
        (
            "filter = \"ekf\"\nukf_alpha = 0.5",
            "target.radar.ukf_alpha",
            "ukf",
        ),
        (
            "filter = \"iekf\"\nukf_kappa = 1.0",
            "target.radar.ukf_kappa",
            "ukf",
        ),
        ("ukf_alpha = 0.0", "target.radar.ukf_alpha", "> 0"),
        ("ukf_kappa = -5.0", "target.radar.ukf_kappa", "kappa"),
        ("ukf_beta = \"two\"", "ukf_beta", ""),
    ] {
        let text = with_radar_keys(keys);
        let line = text
            .lines()
            .position(|l| l.starts_with(field.rsplit('.').next().unwrap()))
            .unwrap()
            + 1;
        let e = run_error("radar-filter-key", &text);
        assert!(
            e.contains(&format!("s.toml:{line}:")) && e.contains(field) && e.contains(what),
            "{keys}: {e}"
        );
    }
    // A model file refuses the keys.
    let dir = temp_dir("radar-filter-model");
    let model = "[target]\ndt = 1.0\naccel_psd = 0.5\n\
        prior_mean = [1500.0, 200.0, -3.0, 2.0]\n\
        prior_cov = [[400.0, 0.0, 0.0, 0.0], [0.0, 400.0, 0.0, 0.0], [0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 4.0]]\n\
        [target.radar]\nkind = \"range-bearing\"\nposition = [0.0, 0.0]\nrange_std = 10.0\n\
        bearing_std = 0.02\nfilter = \"ekf\"\n";
    std::fs::write(dir.join("m.toml"), model).unwrap();
    std::fs::write(dir.join("y.csv"), "k,range,bearing\n1,1500,0.13\n").unwrap();
    let out = bin(&dir)
        .args(common::log_args(
            "track",
            "m.toml",
            "y.csv",
            &["--out", "o"],
        ))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stdout}{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].contains("m.toml:11:")
            && lines[0].contains("target.radar.filter")
            && lines[0].contains("--filter"),
        "{stderr}"
    );
}
