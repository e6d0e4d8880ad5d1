//! `track --drone-fixes` (issue 16): the drones' sensor fixes fused with the radar's.
//! Oracle: the library's fused filter and smoother (`KalmanFilter::filter_fused`,
//! `smooth`) on sensor fixes built here by hand from the file's rows (the fix
//! `drone + z`, its covariance `σ(|z|)² I + drone_std² I` with `σ` the sensor's formula
//! written out), against the CLI's `filtered.csv` and `smoothed.csv`. Negative controls:
//! the radar-only filter and the fusion without the drone's own uncertainty both differ
//! from the CLI's output by far more than the tolerance. Bad input: one line naming the
//! file, line and field, exit code 2, each with its valid neighbour accepted.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)] // test helpers

mod common;

use std::path::Path;

use common::{FIXES_CSV, MODEL_TOML, bin, read_csv, temp_dir, texts};
use mission::{DroneFixes, Error, Measurements, ModelDrone, TargetSpec};
use nalgebra::{Matrix2, Vector2};
use track_core::{FilterOutput, Fix, FusedStep, KalmanFilter, SensorFix};

/// Two drones with sensors (σ(d) = σ0 (1 + (d / scale)²)).
const DRONES: &str = "
[[drones]]
name = \"north\"
[drones.sensor]
range_std0 = 0.5
range_scale = 20.0

[[drones]]
name = \"east\"
[drones.sensor]
range_std0 = 1.0
range_scale = 40.0
p_detect = 0.8
max_range = 200.0
";

/// Fixes at steps 1, 2, 4, 6 (where the radar is lost), 7; `east` by index at step 4.
const FIXES: &str = "\
k,drone,z1,z2,drone_x,drone_y,drone_std
1,north,-3.0,-9.5,5.0,10.0,1.5
1,east,-20.1,1.2,22.0,0.0,2.0
2,north,1.1,-7.9,3.5,10.0,1.5
4,2,-11.8,5.9,20.0,-2.0,0.5
6,east,-10.3,3.1,22.0,9.0,2.0
6,north,0.5,-4.2,12.5,11.0,0.0
7,north,0.0,-3.1,15.0,10.0,1.0
";

/// `(k, σ0, scale, z, drone, drone_std)` of a row.
type Row = (usize, f64, f64, [f64; 2], [f64; 2], f64);

/// Each row of `FIXES`, by hand.
fn rows() -> Vec<Row> {
    let (n, e) = ((0.5, 20.0), (1.0, 40.0));
    vec![
        (1, n.0, n.1, [-3.0, -9.5], [5.0, 10.0], 1.5),
        (1, e.0, e.1, [-20.1, 1.2], [22.0, 0.0], 2.0),
        (2, n.0, n.1, [1.1, -7.9], [3.5, 10.0], 1.5),
        (4, e.0, e.1, [-11.8, 5.9], [20.0, -2.0], 0.5),
        (6, e.0, e.1, [-10.3, 3.1], [22.0, 9.0], 2.0),
        (6, n.0, n.1, [0.5, -4.2], [12.5, 11.0], 0.0),
        (7, n.0, n.1, [0.0, -3.1], [15.0, 10.0], 1.0),
    ]
}

/// The oracle's fused steps; `own_std` false leaves out the drone's uncertainty (the
/// negative control).
fn steps(radar: &Measurements, own_std: bool) -> Vec<FusedStep<f64, 2>> {
    let mut out: Vec<FusedStep<f64, 2>> = radar
        .fixes
        .iter()
        .map(|f| FusedStep::radar_only(*f))
        .collect();
    for (k, s0, scale, z, at, std) in rows() {
        let d = (z[0] * z[0] + z[1] * z[1]).sqrt();
        let sigma = s0 * (1.0 + (d / scale) * (d / scale));
        let var = sigma * sigma + if own_std { std * std } else { 0.0 };
        let y = Vector2::new(at[0] + z[0], at[1] + z[1]);
        out[k - 1]
            .sensors
            .push(SensorFix::new(Fix::full(y), Matrix2::identity() * var).unwrap());
    }
    out
}

fn write(dir: &Path, fixes: &str) {
    std::fs::write(dir.join("m.toml"), format!("{MODEL_TOML}{DRONES}")).unwrap();
    std::fs::write(dir.join("y.csv"), FIXES_CSV).unwrap();
    std::fs::write(dir.join("f.csv"), fixes).unwrap();
}

/// The largest relative difference between a state CSV's rows and the beliefs.
fn worst(rows: &[Vec<f64>], beliefs: &[track_core::Gaussian<f64, 4>]) -> f64 {
    assert_eq!(rows.len(), beliefs.len());
    let mut worst: f64 = 0.0;
    for (r, g) in rows.iter().zip(beliefs) {
        let want: Vec<f64> = g
            .mean
            .iter()
            .chain(g.cov.iter().copied().collect::<Vec<_>>().iter())
            .copied()
            .collect();
        // Columns: k, m1..m4, then the covariance row by row (symmetric, so the order of
        // nalgebra's column-major iteration does not matter).
        for (a, b) in r[1..17].iter().zip(&want) {
            worst = worst.max((a - b).abs() / (1.0 + b.abs()));
        }
    }
    worst
}

#[test]
fn cli_track_with_drone_fixes_is_the_librarys_fused_filter() {
    let dir = temp_dir("drone-fixes");
    write(&dir, FIXES);
    let out = bin(&dir)
        .args([
            "track",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--drone-fixes",
            "f.csv",
            "--out",
            "res",
        ])
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("7 drone fixes"), "{stdout}");

    let spec = TargetSpec::from_file(&dir.join("m.toml")).unwrap();
    let radar = Measurements::from_file(&dir.join("y.csv")).unwrap();
    let kf = KalmanFilter::new(&spec.model);
    let fused = kf.filter_fused(&spec.prior, &steps(&radar, true)).unwrap();
    let smoothed = kf.smooth(&fused).unwrap();
    let (_, filtered_rows) = read_csv(&dir.join("res/filtered.csv"));
    let (_, smoothed_rows) = read_csv(&dir.join("res/smoothed.csv"));
    // Round-trip printing, the same operations: agreement to rounding.
    let tolerance = 1e-12;
    assert!(worst(&filtered_rows, &fused.filtered) <= tolerance);
    assert!(worst(&smoothed_rows, &smoothed.states) <= tolerance);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("res/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["drone_fixes"], 7);
    assert!((summary["loglik"].as_f64().unwrap() - fused.log_likelihood).abs() < 1e-9);

    // Negative controls: the radar alone, and the fixes without the drone's own
    // position uncertainty, are far from the CLI's output.
    let alone: FilterOutput<f64, 4> = kf.filter(&spec.prior, &radar.fixes).unwrap();
    assert!(worst(&filtered_rows, &alone.filtered) > 1e-3);
    let careless = kf.filter_fused(&spec.prior, &steps(&radar, false)).unwrap();
    assert!(worst(&filtered_rows, &careless.filtered) > 1e-3);
    // The fusion mattered where the radar was lost (step 6).
    assert!(fused.filtered[5].cov[(0, 0)] < 0.5 * alone.filtered[5].cov[(0, 0)]);
}

#[test]
fn the_library_reader_builds_the_same_fixes() {
    let drones = ModelDrone::from_toml("m.toml", &format!("{MODEL_TOML}{DRONES}")).unwrap();
    assert_eq!(drones.len(), 2);
    assert_eq!(drones[1].name, "east");
    let f = DroneFixes::parse(Path::new("f.csv"), FIXES, &drones, 8).unwrap();
    assert_eq!(f.len(), 7);
    let radar = Measurements::parse(Path::new("y.csv"), FIXES_CSV).unwrap();
    let want = steps(&radar, true);
    for k in 0..8 {
        assert_eq!(f.steps[k].len(), want[k].sensors.len(), "step {}", k + 1);
        for (a, b) in f.steps[k].iter().zip(&want[k].sensors) {
            assert!((a.fix().value() - b.fix().value()).norm() < 1e-12);
            assert!((a.cov() - b.cov()).norm() < 1e-12 * b.cov().norm());
        }
    }
    // The model file with drones is still a target model (and without them too).
    assert!(TargetSpec::from_toml("m.toml", &format!("{MODEL_TOML}{DRONES}")).is_ok());
    assert!(
        ModelDrone::from_toml("m.toml", MODEL_TOML)
            .unwrap()
            .is_empty()
    );
}

/// Runs `track` on `fixes`; returns its stderr after asserting exit code 2 and one line.
fn refused(fixes: &str) -> String {
    let dir = temp_dir("drone-fixes-bad");
    write(&dir, fixes);
    let out = bin(&dir)
        .args([
            "track",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--drone-fixes",
            "f.csv",
            "--out",
            "res",
        ])
        .output()
        .unwrap();
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(!dir.join("res").exists());
    stderr
}

#[test]
fn bad_drone_fix_files_name_the_file_line_and_field() {
    let header = "k,drone,z1,z2,drone_x,drone_y,drone_std\n";
    let good = "1,north,1.0,2.0,3.0,4.0,1.0\n";
    for (rows, line, field, says) in [
        (
            "1,south,1.0,2.0,3.0,4.0,1.0\n",
            2,
            "drone",
            "unknown drone `south`",
        ),
        ("1,3,1.0,2.0,3.0,4.0,1.0\n", 2, "drone", "unknown drone `3`"),
        ("1,north,NaN,2.0,3.0,4.0,1.0\n", 2, "z1", "not a finite"),
        ("1,north,1.0,inf,3.0,4.0,1.0\n", 2, "z2", "not a finite"),
        ("1,north,1.0,2.0,x,4.0,1.0\n", 2, "drone_x", "not a finite"),
        ("1,north,1.0,2.0,3.0,4.0,-1.0\n", 2, "drone_std", ">= 0"),
        (
            "3,north,1.0,2.0,3.0,4.0,1.0\n2,east,1.0,2.0,3.0,4.0,1.0\n",
            3,
            "k",
            "step order",
        ),
        ("9,north,1.0,2.0,3.0,4.0,1.0\n", 2, "k", "1..=8"),
        ("0,north,1.0,2.0,3.0,4.0,1.0\n", 2, "k", "1..=8"),
        (
            "1,north,1.0,2.0,3.0,4.0,1.0\n1,north,1.0,2.0,3.0,4.0,1.0\n",
            3,
            "drone",
            "two fixes",
        ),
    ] {
        let msg = refused(&format!("{header}{rows}"));
        assert!(msg.contains(&format!("f.csv:{line}:")), "{msg}");
        assert!(msg.contains(&format!("field `{field}`")), "{msg}");
        assert!(msg.contains(says), "{msg}");
    }
    let msg = refused("k,drone,z1,z2,drone_x,drone_y\n1,north,1,2,3,4\n");
    assert!(
        msg.contains("f.csv:1:") && msg.contains("field `drone_std`"),
        "{msg}"
    );
    // A drone in the model file without a sensor.
    let dir = temp_dir("drone-fixes-no-sensor");
    std::fs::write(
        dir.join("m.toml"),
        format!("{MODEL_TOML}\n[[drones]]\nname = \"blind\"\n"),
    )
    .unwrap();
    std::fs::write(dir.join("y.csv"), FIXES_CSV).unwrap();
    std::fs::write(dir.join("f.csv"), format!("{header}{good}")).unwrap();
    let out = bin(&dir)
        .args([
            "track",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--drone-fixes",
            "f.csv",
            "--out",
            "res",
        ])
        .output()
        .unwrap();
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr.contains("m.toml") && stderr.contains("drones[0].sensor"),
        "{stderr}"
    );
    // With --filter: refused as an option.
    let dir = temp_dir("drone-fixes-filter");
    write(&dir, &format!("{header}{good}"));
    let out = bin(&dir)
        .args([
            "track",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--drone-fixes",
            "f.csv",
            "--filter",
            "ukf",
            "--out",
            "res",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    // Negative control of all of the above: the nearest valid files are accepted.
    for rows in [
        good,
        "1,2,1.0,2.0,3.0,4.0,1.0\n",
        "1,north,1.0,2.0,3.0,4.0,0.0\n",
        "2,north,1.0,2.0,3.0,4.0,1.0\n2,east,1.0,2.0,3.0,4.0,1.0\n8,east,1,2,3,4,1\n",
    ] {
        let dir = temp_dir("drone-fixes-ok");
        write(&dir, &format!("{header}{rows}"));
        let out = bin(&dir)
            .args([
                "track",
                "--model",
                "m.toml",
                "--measurements",
                "y.csv",
                "--drone-fixes",
                "f.csv",
                "--out",
                "res",
            ])
            .output()
            .unwrap();
        assert!(out.status.success(), "{rows}: {}", texts(&out).1);
    }
    // The library error is typed.
    let drones = ModelDrone::from_toml("m.toml", &format!("{MODEL_TOML}{DRONES}")).unwrap();
    let e = DroneFixes::parse(
        Path::new("f.csv"),
        "k,drone,z1,z2,drone_x,drone_y,drone_std\n1,x,1,2,3,4,1\n",
        &drones,
        8,
    )
    .unwrap_err();
    assert!(matches!(e, Error::Input { .. }));
}

#[test]
fn cli_sample_with_drone_fixes_draws_the_fused_posterior() {
    // FFBS draws from the exact posterior given the radar and drone fixes, whose means
    // are the fused RTS smoother's. Bound: 4.5 Monte Carlo standard errors (sd / sqrt
    // of the number of draws, 2 chains x 1000 exact FFBS draws), Bonferroni over the
    // 2 x 9 position means. Power: the radar-only smoother's means differ from the
    // fused ones by metres where the drones saw (the negative control below), hundreds
    // of standard errors of ~0.03 m.
    let dir = temp_dir("drone-fixes-sample");
    write(&dir, FIXES);
    let out = bin(&dir)
        .args([
            "sample",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--drone-fixes",
            "f.csv",
            "--sampler",
            "ffbs",
            "--chains",
            "2",
            "--warmup",
            "20",
            "--draws",
            "1000",
            "--seed",
            "5",
            "--forecast",
            "0",
            "--out",
            "res",
        ])
        .output()
        .unwrap();
    let (_, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    let (header, rows) = read_csv(&dir.join("res/posterior.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let spec = TargetSpec::from_file(&dir.join("m.toml")).unwrap();
    let radar = Measurements::from_file(&dir.join("y.csv")).unwrap();
    let kf = KalmanFilter::new(&spec.model);
    let fused = kf
        .smooth(&kf.filter_fused(&spec.prior, &steps(&radar, true)).unwrap())
        .unwrap();
    let alone = kf
        .smooth(&kf.filter(&spec.prior, &radar.fixes).unwrap())
        .unwrap();
    let within = |states: &[track_core::Gaussian<f64, 4>]| -> bool {
        rows.iter().all(|r| {
            let k = r[0] as usize;
            (0..2).all(|i| {
                let se = r[col(&format!("sd{}", i + 1))] / 2000f64.sqrt();
                (r[col(&format!("mean{}", i + 1))] - states[k].mean[i]).abs() <= 4.5 * se
            })
        })
    };
    assert_eq!(rows.len(), 9);
    assert!(within(&fused.states));
    // Negative control: the radar-only posterior is rejected by the same check.
    assert!(!within(&alone.states));
    // Samplers that do not take other sensors' fixes: refused as an option.
    let out = bin(&dir)
        .args([
            "sample",
            "--model",
            "m.toml",
            "--measurements",
            "y.csv",
            "--drone-fixes",
            "f.csv",
            "--sampler",
            "pgas",
            "--out",
            "res2",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(texts(&out).1.contains("--drone-fixes"));
}
