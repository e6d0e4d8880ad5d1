//! `swarm-mission associate`: tracks from a detections log with clutter, and its bad
//! inputs (exit 2, one line naming the file, the line and the field).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::fmt::Write as _;

use common::{bin, check_svg, read_csv, read_json, temp_dir, texts};
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::Gaussian;
use track_multi::{
    Area, DetectionSettings, Method, TargetSpec as Truth, TrackRules, Tracker, simulate_scene,
};

const MODEL: &str = "\
[target]
dt = 1.0
viscosity = 0.1
accel_psd = 0.5
meas_std = 5.0
prior_mean = [0.0, 0.0, 0.0, 0.0]
prior_cov = [[1e6, 0, 0, 0], [0, 1e6, 0, 0], [0, 0, 4.0, 0], [0, 0, 0, 4.0]]

[detections]
p_detect = 0.9
clutter_density = 2e-6
gate_probability = 0.99

[area]
min = [0.0, 0.0]
max = [2000.0, 2000.0]

[tracks]
confirm = [3, 4]
delete_after = 4
";

/// Two targets 1 km apart, 40 scans, 8 false alarms per scan; the log as `Y.csv` text.
fn log() -> String {
    let spec = mission::MultiTargetSpec::from_toml("M.toml", MODEL).unwrap();
    let targets: Vec<_> = [(400.0, 500.0, 2.0, 1.0), (1400.0, 1500.0, -1.0, -2.0)]
        .into_iter()
        .map(|(x, y, u, v)| {
            Truth::always(Gaussian::new(Vector4::new(x, y, u, v), Matrix4::identity()).unwrap())
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let area = Area::new([0.0, 0.0], [2000.0, 2000.0]).unwrap();
    let scene = simulate_scene(
        &spec.target.model,
        &targets,
        40,
        &spec.detections,
        &area,
        &mut rng,
    )
    .unwrap();
    let mut s = String::from("k,y1,y2\n");
    for scan in scene.scans.as_slice() {
        if scan.detections.is_empty() {
            let _ = writeln!(s, "{},,", scan.k);
        }
        for z in &scan.detections {
            let _ = writeln!(s, "{},{},{}", scan.k, z[0], z[1]);
        }
    }
    s
}

fn run(model: &str, log: &str, method: &str) -> (common::TestDir, std::process::Output) {
    let dir = temp_dir("associate");
    std::fs::write(dir.join("m.toml"), model).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    let out = bin(&dir)
        .args([
            "associate",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--method",
            method,
            "--out",
            "res",
        ])
        .output()
        .unwrap();
    (dir, out)
}

/// The CLI's tracks.csv is the library tracker's output on the same detections, row for
/// row, for both methods; the two targets are the two confirmed tracks.
#[test]
fn associate_writes_the_library_trackers_confirmed_tracks() {
    let text = log();
    for (name, method) in [
        ("gnn", Method::Gnn),
        ("jpda", Method::Jpda(Default::default())),
    ] {
        let (dir, out) = run(MODEL, &text, name);
        assert_eq!(out.status.code(), Some(0), "{}", texts(&out).1);
        let (header, rows) = read_csv(&dir.join("res/tracks.csv"));
        let mut want = vec!["k".to_string(), "track".to_string()];
        want.extend((1..=4).map(|i| format!("m{i}")));
        want.extend((1..=4).flat_map(|i| (1..=4).map(move |j| format!("P{i}{j}"))));
        assert_eq!(header, want);

        let spec = mission::MultiTargetSpec::from_toml("M.toml", MODEL).unwrap();
        let log = mission::DetectionLog::parse(std::path::Path::new("y.csv"), &text).unwrap();
        let mut tracker = Tracker::new(
            &spec.target.model,
            &spec.target.prior,
            spec.detections,
            spec.tracks,
            method,
        )
        .unwrap();
        let est = tracker.run(&log.scans).unwrap();
        assert_eq!(rows.len(), est.len());
        for (r, e) in rows.iter().zip(&est) {
            assert_eq!(r[0] as usize, e.k);
            assert_eq!(r[1] as u64, e.id);
            for i in 0..4 {
                assert_eq!(r[2 + i], e.state.mean[i]);
            }
        }
        let summary = read_json(&dir.join("res/summary.json"));
        assert_eq!(summary["method"], name);
        assert_eq!(summary["scans"], 40);
        assert_eq!(
            summary["confirmed_tracks"].as_array().unwrap().len(),
            2,
            "{summary}"
        );
        let svg = std::fs::read_to_string(dir.join("res/tracks.svg")).unwrap();
        check_svg(&svg);
    }
}

#[test]
fn model_without_multi_target_sections_takes_the_defaults() {
    let plain = MODEL.split("[detections]").next().unwrap();
    let spec = mission::MultiTargetSpec::from_toml("M.toml", plain).unwrap();
    assert_eq!(spec.detections, DetectionSettings::default());
    assert_eq!(spec.tracks, TrackRules::default());
    assert!(spec.area.is_none());
}

/// Runs associate on bad input; returns the one error line (exit 2, nothing written).
fn error_line(model: &str, log: &str) -> String {
    let (dir, out) = run(model, log, "gnn");
    assert_eq!(out.status.code(), Some(2), "exit code; {}", texts(&out).1);
    assert!(!dir.join("res").exists(), "the output folder was created");
    let (stdout, stderr) = texts(&out);
    assert!(stdout.is_empty());
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    lines[0].to_owned()
}

const GOOD_LOG: &str = "k,y1,y2\n1,10,20\n1,30,40\n2,,\n3,11,21\n";

/// The good log and model pass: the errors below come from the corrupted field.
#[test]
fn the_good_small_inputs_pass() {
    let (_, out) = run(MODEL, GOOD_LOG, "jpda");
    assert_eq!(out.status.code(), Some(0), "{}", texts(&out).1);
}

#[test]
fn rows_out_of_order_name_the_line_and_k() {
    let e = error_line(MODEL, "k,y1,y2\n1,10,20\n2,,\n1,30,40\n");
    assert!(
        e.contains("y.csv:4: field `k`") && e.contains("out of order"),
        "{e}"
    );
    let e = error_line(MODEL, "k,y1,y2\n1,10,20\n3,30,40\n");
    assert!(e.contains("y.csv:3: field `k`") && e.contains("k,,"), "{e}");
}

#[test]
fn non_finite_detection_names_the_line_and_coordinate() {
    let e = error_line(MODEL, "k,y1,y2\n1,10,20\n2,5,inf\n");
    assert!(
        e.contains("y.csv:3: field `y2`") && e.contains("not a finite"),
        "{e}"
    );
    let e = error_line(MODEL, "k,y1,y2\n1,NaN,20\n");
    assert!(e.contains("y.csv:2: field `y1`"), "{e}");
    let e = error_line(MODEL, "k,y1,y2\n1,,20\n");
    assert!(
        e.contains("y.csv:2: field `y1`") && e.contains("both coordinates"),
        "{e}"
    );
}

#[test]
fn negative_clutter_density_names_the_line_and_field() {
    let e = error_line(
        &MODEL.replace("clutter_density = 2e-6", "clutter_density = -2e-6"),
        GOOD_LOG,
    );
    assert!(
        e.contains("m.toml:11: field `detections.clutter_density`") && e.contains("> 0"),
        "{e}"
    );
}

#[test]
fn gate_probability_outside_open_unit_interval_names_the_line_and_field() {
    for g in ["1.0", "0.0", "1.5"] {
        let e = error_line(
            &MODEL.replace(
                "gate_probability = 0.99",
                &format!("gate_probability = {g}"),
            ),
            GOOD_LOG,
        );
        assert!(
            e.contains("m.toml:12: field `detections.gate_probability`") && e.contains("(0, 1)"),
            "{e}"
        );
    }
    let e = error_line(&MODEL.replace("p_detect = 0.9", "p_detect = 0.0"), GOOD_LOG);
    assert!(e.contains("m.toml:10: field `detections.p_detect`"), "{e}");
}

#[test]
fn area_with_min_not_below_max_names_the_line_and_axis() {
    let e = error_line(
        &MODEL.replace("max = [2000.0, 2000.0]", "max = [2000.0, 0.0]"),
        GOOD_LOG,
    );
    assert!(
        e.contains("m.toml:15: field `area.min`") && e.contains("axis 2"),
        "{e}"
    );
}

#[test]
fn bad_track_rules_name_the_line_and_field() {
    let e = error_line(
        &MODEL.replace("confirm = [3, 4]", "confirm = [4, 3]"),
        GOOD_LOG,
    );
    assert!(e.contains("m.toml:19: field `tracks.confirm`"), "{e}");
    let e = error_line(
        &MODEL.replace("delete_after = 4", "delete_after = 0"),
        GOOD_LOG,
    );
    assert!(e.contains("m.toml:20: field `tracks.delete_after`"), "{e}");
    let e = error_line(
        &MODEL.replace(
            "delete_after = 4",
            "delete_after = 4\ntentative_delete_after = 0",
        ),
        GOOD_LOG,
    );
    assert!(
        e.contains("m.toml:21: field `tracks.tentative_delete_after`"),
        "{e}"
    );
    let e = error_line(
        &MODEL.replace("delete_after = 4", "delete_afterr = 4"),
        GOOD_LOG,
    );
    assert!(
        e.contains("m.toml:20") && e.contains("unknown field"),
        "{e}"
    );
}
