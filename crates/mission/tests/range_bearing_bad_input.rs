//! Bad input for the range-bearing radar (issue 17): a log with the wrong columns for
//! the model's radar, a bearing outside `[-π, π]` (degrees only with the `bearing_deg`
//! column), a negative range, a bad `[target.radar]`, a radar at the target's position
//! (range zero). Each is a typed error naming the file, the line and the field, exit
//! code 2 on the command line; each has a negative control (the nearest valid input is
//! accepted), so a reader that refused everything would fail.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::f64::consts::PI;
use std::path::Path;

use common::{FIXES_CSV, MODEL_TOML, bin, log_args, temp_dir, texts};
use mission::{Error, Measurements, Quantity, TargetSpec};

const RADAR: &str = "\
[target]
dt = 1.0
accel_psd = 0.5
prior_mean = [-1500.0, 250.0, 25.0, 0.0]
prior_cov = [[400.0, 0.0, 0.0, 0.0], [0.0, 400.0, 0.0, 0.0], [0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 4.0]]

[target.radar]
kind = \"range-bearing\"
position = [0.0, 0.0]
range_std = 10.0
bearing_std = 0.02
";

const LOG: &str = "k,range,bearing\n1,1500.3,2.97\n2,1480.1,2.96\n3,,2.95\n";

fn parse(text: &str) -> Result<Measurements, Error> {
    Measurements::parse(Path::new("y.csv"), text)
}

/// The one-line message of an input error, with its location.
fn message(r: Result<impl std::fmt::Debug, Error>) -> String {
    match r {
        Err(e @ Error::Input { .. }) => e.to_string(),
        other => panic!("expected an input error, got {other:?}"),
    }
}

#[test]
fn a_range_bearing_log_is_read_in_radians_with_lost_components() {
    let m = parse(LOG).unwrap();
    assert_eq!(m.quantity, Quantity::RangeBearing);
    assert_eq!(m.fixes[0].get(0), Some(1500.3));
    assert_eq!(m.fixes[0].get(1), Some(2.97));
    assert_eq!(m.fixes[2].get(0), None);
    // -π is wrapped to π (bearings in (-π, π]).
    let m = parse("t,bearing,range\n0.5,-3.141592653589793,10\n").unwrap();
    assert_eq!(m.fixes[0].get(1), Some(PI));
    assert_eq!(m.fixes[0].get(0), Some(10.0));
}

#[test]
fn a_bearing_outside_pi_is_refused_naming_radians_and_the_degrees_column() {
    let e = message(parse("k,range,bearing\n1,100,2.0\n2,100,45\n"));
    assert!(e.starts_with("y.csv:3:"), "{e}");
    assert!(
        e.contains("field `bearing`") || e.contains("bearing"),
        "{e}"
    );
    assert!(
        e.contains("[-pi, pi]") && e.contains("radians") && e.contains("bearing_deg"),
        "{e}"
    );
    let e = message(parse("k,range,bearing\n1,100,-3.2\n"));
    assert!(e.starts_with("y.csv:2:"), "{e}");
    // Negative control: the ends of the interval, and π printed with 8 digits (within
    // BEARING_SLACK), are accepted.
    assert!(parse("k,range,bearing\n1,100,3.1415927\n2,100,-3.14159265\n").is_ok());
}

#[test]
fn degrees_are_accepted_only_in_a_bearing_deg_column() {
    let m = parse("k,range,bearing_deg\n1,100,90\n2,100,-180\n").unwrap();
    assert!((m.fixes[0].get(1).unwrap() - PI / 2.0).abs() < 1e-15);
    assert_eq!(m.fixes[1].get(1), Some(PI));
    let e = message(parse("k,range,bearing_deg\n1,100,200\n"));
    assert!(
        e.starts_with("y.csv:2:") && e.contains("bearing_deg") && e.contains("180"),
        "{e}"
    );
    // A unit spelt otherwise is an unknown column that says how to give degrees.
    let e = message(parse("k,range,bearing_degrees\n1,100,20\n"));
    assert!(
        e.starts_with("y.csv:1:") && e.contains("bearing_deg"),
        "{e}"
    );
    let e = message(parse("k,range,bearing,bearing_deg\n1,100,1,20\n"));
    assert!(e.contains("not both"), "{e}");
}

#[test]
fn a_negative_range_is_refused() {
    let e = message(parse("k,range,bearing\n1,100,0.5\n2,-0.5,0.5\n"));
    assert!(
        e.starts_with("y.csv:3:") && e.contains("range") && e.contains(">= 0"),
        "{e}"
    );
    // Negative control: a range of zero is a measurement.
    assert!(parse("k,range,bearing\n1,0,0.5\n").is_ok());
}

#[test]
fn mixed_or_incomplete_columns_are_refused() {
    let e = message(parse("k,y1,bearing\n1,100,0.5\n"));
    assert!(e.contains("not both"), "{e}");
    let e = message(parse("k,range\n1,100\n"));
    assert!(e.contains("no column `bearing`"), "{e}");
    let e = message(parse("k,bearing\n1,1\n"));
    assert!(e.contains("no column `range`"), "{e}");
}

#[test]
fn a_bad_radar_table_is_named_with_its_line() {
    let e = message(TargetSpec::from_toml(
        "m.toml",
        &RADAR.replace("\"range-bearing\"", "\"polar\""),
    ));
    assert!(
        e.starts_with("m.toml:8:") && e.contains("target.radar.kind"),
        "{e}"
    );
    let e = message(TargetSpec::from_toml(
        "m.toml",
        &RADAR.replace("bearing_std = 0.02", "bearing_std = 5.0"),
    ));
    assert!(e.starts_with("m.toml:11:") && e.contains("radians"), "{e}");
    let e = message(TargetSpec::from_toml(
        "m.toml",
        &RADAR.replace("range_std = 10.0", "range_std = -1.0"),
    ));
    assert!(
        e.starts_with("m.toml:10:") && e.contains("target.radar.range_std"),
        "{e}"
    );
    let e = message(TargetSpec::from_toml(
        "m.toml",
        &RADAR.replace("accel_psd = 0.5", "accel_psd = 0.5\nmeas_std = 3.0"),
    ));
    assert!(
        e.contains("target.meas_std") && e.contains("not both"),
        "{e}"
    );
    let e = message(TargetSpec::from_toml(
        "m.toml",
        &RADAR.replace("position = [0.0, 0.0]", "position = [0.0]"),
    ));
    assert!(e.contains("target.radar.position"), "{e}");
    // Negative control: the table as given, and bearing_std = 2 rad (< π), are read.
    assert!(
        TargetSpec::from_toml("m.toml", RADAR)
            .unwrap()
            .radar
            .is_some()
    );
    let wide = RADAR.replace("bearing_std = 0.02", "bearing_std = 2.0");
    assert!(TargetSpec::from_toml("m.toml", &wide).is_ok());
}

/// Runs `cmd` on the model and log texts; returns the one stderr line of exit code 2.
fn cli_error(cmd: &str, model: &str, log: &str) -> String {
    let dir = temp_dir("rb-bad");
    std::fs::write(dir.join("m.toml"), model).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    let out = bin(&dir)
        .args(log_args(cmd, "m.toml", "y.csv", &["--out", "res"]))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stdout}{stderr}");
    assert!(!dir.join("res").exists(), "the output folder was created");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    lines[0]
        .strip_prefix("error: ")
        .expect("the line starts with `error: `")
        .to_owned()
}

#[test]
fn a_log_with_the_wrong_columns_for_the_models_radar_is_exit_2() {
    // Cartesian fixes for a range-bearing radar.
    let e = cli_error("track", RADAR, FIXES_CSV);
    assert!(
        e.contains("y.csv:") && e.contains("y1") && e.contains("range,bearing"),
        "{e}"
    );
    let e = cli_error("sample", RADAR, FIXES_CSV);
    assert!(e.contains("y.csv:") && e.contains("range,bearing"), "{e}");
    // Range and bearing for the Cartesian radar.
    let e = cli_error("track", MODEL_TOML, LOG);
    assert!(
        e.contains("y.csv:1:") && e.contains("range") && e.contains("y1,y2"),
        "{e}"
    );
}

#[test]
fn bad_values_in_a_range_bearing_log_are_exit_2_with_file_line_and_field() {
    let e = cli_error("track", RADAR, "k,range,bearing\n1,1500,2.9\n2,1500,181\n");
    assert!(
        e.starts_with("y.csv:3:") && e.contains("bearing") && e.contains("radians"),
        "{e}"
    );
    let e = cli_error("track", RADAR, "k,range,bearing\n1,-3,2.9\n");
    assert!(e.starts_with("y.csv:2:") && e.contains("range"), "{e}");
}

/// The radar on the target's predicted path: the prior is at the radar and at rest, so
/// the predicted position of step 1 is exactly the radar's.
fn radar_on_target() -> String {
    RADAR
        .replace("[-1500.0, 250.0, 25.0, 0.0]", "[0.0, 0.0, 0.0, 0.0]")
        .replace("accel_psd = 0.5", "accel_psd = 0.5\nviscosity = 0.1")
}

#[test]
fn a_radar_at_the_targets_position_is_a_typed_error_at_that_step_not_nan() {
    let log = "k,range,bearing\n# first fix\n1,3.0,0.5\n2,4.0,0.6\n";
    let spec = TargetSpec::from_toml("m.toml", &radar_on_target()).unwrap();
    let meas = Measurements::parse(Path::new("y.csv"), log).unwrap();
    for filter in [
        track_core::Linearisation::Extended,
        track_core::Linearisation::Iterated(Default::default()),
        track_core::Linearisation::default(),
    ] {
        let e = message(mission::track_with(&spec, &meas, 2, Some(filter)));
        assert!(e.starts_with("y.csv:3:") && e.contains("range zero"), "{e}");
        assert!(e.contains("step 1"), "{e}");
    }
    let e = cli_error("track", &radar_on_target(), log);
    assert!(e.starts_with("y.csv:3:") && e.contains("range zero"), "{e}");
    // Negative control: the radar 100 m away, same log: finite outputs.
    let moved = radar_on_target().replace("position = [0.0, 0.0]", "position = [100.0, 0.0]");
    let spec = TargetSpec::from_toml("m.toml", &moved).unwrap();
    let r = mission::track(&spec, &meas, 2).unwrap();
    assert!(
        r.filtered
            .filtered
            .iter()
            .all(|g| g.mean.iter().all(|v| v.is_finite()))
    );
}

/// Particle Gibbs takes a timestamped log now (`range_bearing.rs`); what stays refused
/// is a log whose first fix does not follow the prior's time: one line naming the log,
/// the fix's line and the field `t`. Control: the same log after the prior's time runs.
#[test]
fn particle_gibbs_on_a_timestamped_log_before_the_priors_time_is_exit_2() {
    let late = RADAR.replace("dt = 1.0\n", "dt = 1.0\nprior_time = 5.0\n");
    let log = "t,range,bearing\n1,1500,2.9\n2,1480,2.9\n";
    let e = cli_error("sample", &late, log);
    assert!(
        e.starts_with("y.csv:2:") && e.contains("`t`") && e.contains("prior_time"),
        "{e}"
    );
    let dir = temp_dir("rb-times-ok");
    std::fs::write(dir.join("m.toml"), RADAR).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    let args = [
        "--chains", "1", "--warmup", "20", "--draws", "20", "--out", "res",
    ];
    let out = bin(&dir)
        .args(log_args("sample", "m.toml", "y.csv", &args))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stdout}{stderr}");
}
