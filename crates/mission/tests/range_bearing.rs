//! The range-bearing radar in `swarm-mission` (issue 17): `[target.radar]` in `M.toml`,
//! `k,range,bearing` logs, `track --filter ekf|iekf|ukf` and `sample --sampler pgas`.
//!
//! Oracle: the library's filters, smoothers and sampler (`track_core::NonlinearFilter`,
//! `track_mcmc::run_particle_gibbs`) run in the test on a model built here from the same
//! numbers, independently of the CLI's file readers. CSV and JSON numbers are written in
//! the shortest round-trip form, so the CLI's outputs must equal the library's exactly.
//! Each comparison has a negative control: the same check against another filter (or
//! other UKF parameters, or another seed) must fail, so a CLI that ran the wrong filter
//! would be caught.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::path::Path;

use common::{bin, log_args, read_csv, read_json, temp_dir, texts};
use nalgebra::{Matrix2, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, FilterOutput, Fix, Gaussian, Iterations, KalmanFilter, LinearGaussian,
    Linearisation, NonlinearFilter, RangeBearing, SigmaPoints, Smoothed, position_observation,
    simulate_observed,
};

/// The radar at the origin; the target starts 1.5 km west and 250 m north of it at
/// 25 m/s eastwards, so it passes within a few hundred metres of the radar.
const RADAR_TOML: &str = "\
[target]
dt = 1.0
viscosity = 0.05
accel_psd = 0.5
prior_mean = [-1500.0, 250.0, 25.0, 0.0]
prior_cov = [[400.0, 0.0, 0.0, 0.0], [0.0, 400.0, 0.0, 0.0], [0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 4.0]]

[target.radar]
kind = \"range-bearing\"
position = [0.0, 0.0]
range_std = 10.0
bearing_std = 0.02
";

/// The model of [`RADAR_TOML`], built from its numbers (not read from the file).
fn model() -> (
    LinearGaussian<f64, 4, 2>,
    RangeBearing<f64>,
    Gaussian<f64, 4>,
) {
    let c = ContinuousModel::viscous(0.05, 0.5).unwrap();
    // The observation of the dynamics model is not used by the nonlinear filters.
    let m = LinearGaussian::from_continuous(
        &c,
        1.0,
        position_observation::<f64, 4, 2>().unwrap(),
        Matrix2::identity() * 100.0,
    )
    .unwrap();
    let radar = RangeBearing::new([0.0, 0.0], 10.0, 0.02).unwrap();
    let prior = Gaussian::new(
        Vector4::new(-1500.0, 250.0, 25.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(400.0, 400.0, 4.0, 4.0)),
    )
    .unwrap();
    (m, radar, prior)
}

/// A simulated log of `n` fixes (seeded), with fix 5 missing its bearing and fix 9 its
/// range (partial fixes), and the CSV text.
fn fixes(n: usize) -> (Vec<Fix<f64, 2>>, String) {
    let (m, radar, prior) = model();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let sim = simulate_observed(&&m, &radar, &prior, n, &mut rng).unwrap();
    let mut fixes = sim.fixes;
    fixes[4] = Fix::partial([fixes[4].get(0), None]);
    fixes[8] = Fix::partial([None, fixes[8].get(1)]);
    let mut csv = String::from("k,range,bearing\n");
    for (i, f) in fixes.iter().enumerate() {
        let c = |j: usize| f.get(j).map(|v| v.to_string()).unwrap_or_default();
        csv.push_str(&format!("{},{},{}\n", i + 1, c(0), c(1)));
    }
    (fixes, csv)
}

/// Writes the model and log into a fresh folder.
fn inputs(name: &str, model: &str, log: &str) -> common::TestDir {
    let dir = temp_dir(name);
    std::fs::write(dir.join("m.toml"), model).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    dir
}

/// Runs `track` with `extra` options into `dir/res`; panics unless it succeeds.
fn run_track(dir: &Path, extra: &[&str]) {
    let mut args = vec!["--out", "res"];
    args.extend_from_slice(extra);
    let out = bin(dir)
        .args(log_args("track", "m.toml", "y.csv", &args))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "track failed: {stdout}{stderr}");
}

/// The rows of a state CSV (`k,m1..m4,P11..P44`), 21 numbers each.
fn rows(path: &Path) -> Vec<Vec<f64>> {
    let (header, rows) = read_csv(path);
    assert_eq!(header.len(), 21, "{header:?}");
    assert_eq!(header[0], "k");
    assert_eq!(header[1], "m1");
    assert_eq!(header[20], "P44");
    rows
}

/// The 21 numbers of a row for `(k, g)`.
fn row_of(k: usize, g: &Gaussian<f64, 4>) -> Vec<f64> {
    let mut v = vec![k as f64];
    v.extend(g.mean.iter());
    // The CSV is row-major (P11, P12, ...).
    for i in 0..4 {
        for j in 0..4 {
            v.push(g.cov[(i, j)]);
        }
    }
    v
}

/// The largest absolute difference between the CLI's filtered and smoothed CSVs and the
/// library's output, over every number.
fn difference(dir: &Path, filtered: &FilterOutput<f64, 4>, smoothed: &Smoothed<f64, 4>) -> f64 {
    let f = rows(&dir.join("res/filtered.csv"));
    let s = rows(&dir.join("res/smoothed.csv"));
    assert_eq!(f.len(), filtered.len());
    assert_eq!(s.len(), smoothed.states.len());
    let mut worst = 0.0f64;
    for (i, (r, g)) in f.iter().zip(&filtered.filtered).enumerate() {
        for (a, b) in r.iter().zip(row_of(i + 1, g)) {
            worst = worst.max((a - b).abs());
        }
    }
    for (k, (r, g)) in s.iter().zip(&smoothed.states).enumerate() {
        for (a, b) in r.iter().zip(row_of(k, g)) {
            worst = worst.max((a - b).abs());
        }
    }
    worst
}

/// The library's filter and smoother of the log under `lin`.
fn library(
    lin: Linearisation<f64>,
    fixes: &[Fix<f64, 2>],
) -> (FilterOutput<f64, 4>, Smoothed<f64, 4>) {
    let (m, radar, prior) = model();
    let f = NonlinearFilter::new(&m, &radar, lin).unwrap();
    let out = f.filter(&prior, fixes).unwrap();
    let s = f.smooth(&out).unwrap();
    (out, s)
}

/// The smallest difference between two filters' outputs that the negative controls must
/// exceed: far above rounding (the CLI must match exactly) and far below the differences
/// between EKF, IEKF and UKF on this pass near the radar (metres in the means).
const DISCRIMINATES: f64 = 1e-6;

#[test]
fn track_default_is_the_libraries_ukf_and_unscented_smoother_exactly() {
    let (fx, csv) = fixes(40);
    let dir = inputs("rb-ukf", RADAR_TOML, &csv);
    run_track(&dir, &[]);
    let (f, s) = library(Linearisation::default(), &fx);
    assert_eq!(difference(&dir, &f, &s), 0.0);
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["filter"], "ukf");
    assert_eq!(summary["loglik"].as_f64().unwrap(), f.log_likelihood);
    assert_eq!(summary["radar"]["kind"], "range-bearing");
    assert!(summary["observation"].is_null());
    assert_eq!(summary["obs_cov"][1][1].as_f64().unwrap(), 0.02 * 0.02);
    assert_eq!(summary["observed_components"], 78);
    // The forecast is the Kalman filter's from the last filtered state.
    let (_, fc) = read_csv(&dir.join("res/forecast.csv"));
    assert_eq!(fc.len(), 6);
    // Negative control: the EKF's output differs, so the comparison would catch a CLI
    // that ran the EKF by default.
    let (fe, se) = library(Linearisation::Extended, &fx);
    assert!(difference(&dir, &fe, &se) > DISCRIMINATES);
}

#[test]
fn track_filter_ekf_and_iekf_are_the_libraries_exactly() {
    let (fx, csv) = fixes(40);
    let dir = inputs("rb-ekf", RADAR_TOML, &csv);
    run_track(&dir, &["--filter", "ekf", "--forecast", "0"]);
    let (f, s) = library(Linearisation::Extended, &fx);
    assert_eq!(difference(&dir, &f, &s), 0.0);
    assert!(!dir.join("res/forecast.csv").exists());
    let iekf = Linearisation::Iterated(Iterations::default());
    // Negative control: the IEKF differs from the EKF on this log.
    let (fi, si) = library(iekf, &fx);
    assert!(difference(&dir, &fi, &si) > DISCRIMINATES);

    let dir = inputs("rb-iekf", RADAR_TOML, &csv);
    run_track(&dir, &["--filter", "iekf"]);
    assert_eq!(difference(&dir, &fi, &si), 0.0);
    assert_eq!(read_json(&dir.join("res/summary.json"))["filter"], "iekf");
    assert!(difference(&dir, &f, &s) > DISCRIMINATES);
}

#[test]
fn ukf_parameters_reach_the_filter() {
    let (fx, csv) = fixes(40);
    let dir = inputs("rb-alpha", RADAR_TOML, &csv);
    // Without --filter the --ukf-* options imply the UKF.
    run_track(
        &dir,
        &["--ukf-alpha", "0.5", "--ukf-beta", "1", "--ukf-kappa", "-1"],
    );
    let points = SigmaPoints {
        alpha: 0.5,
        beta: 1.0,
        kappa: -1.0,
    };
    let (f, s) = library(Linearisation::Unscented(points), &fx);
    assert_eq!(difference(&dir, &f, &s), 0.0);
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["ukf"]["alpha"].as_f64().unwrap(), 0.5);
    // Negative control: the default sigma points give another output.
    let (fd, sd) = library(Linearisation::default(), &fx);
    assert!(difference(&dir, &fd, &sd) > DISCRIMINATES);
}

#[test]
fn a_linear_radar_with_filter_ukf_reduces_to_the_kalman_filter() {
    let dir = temp_dir("rb-linear");
    common::write_inputs(&dir);
    run_track(&dir, &["--filter", "ukf"]);
    let spec = mission::TargetSpec::from_file(&dir.join("m.toml")).unwrap();
    let meas = mission::Measurements::from_file(&dir.join("y.csv")).unwrap();
    let kf = KalmanFilter::new(&spec.model);
    let out = kf.filter(&spec.prior, &meas.fixes).unwrap();
    let sm = kf.smooth(&out).unwrap();
    // The UKF on a linear observation is the Kalman filter to rounding: relative to the
    // log's scale (positions of ~100 m, covariances of ~1e2), 1e-9.
    let d = difference(&dir, &out, &sm);
    assert!(d < 1e-9, "UKF vs Kalman: {d}");
    assert_eq!(read_json(&dir.join("res/summary.json"))["filter"], "ukf");
    // Without --filter the Kalman filter runs and summary.json has no filter key (the
    // paper's outputs unchanged).
    let dir2 = temp_dir("rb-linear-default");
    common::write_inputs(&dir2);
    run_track(&dir2, &[]);
    assert_eq!(difference(&dir2, &out, &sm), 0.0);
    assert!(
        read_json(&dir2.join("res/summary.json"))
            .get("filter")
            .is_none()
    );
}

/// The options of the short `sample` runs: 2 chains x 100 draws after 30 warm-up
/// sweeps of 32 particles (about a second in a debug build).
const SAMPLE_ARGS: &[&str] = &[
    "--chains",
    "2",
    "--warmup",
    "30",
    "--draws",
    "100",
    "--particles",
    "32",
    "--seed",
    "5",
    "--forecast",
    "3",
    "--out",
    "res",
];

#[test]
fn sample_on_a_range_bearing_radar_is_the_libraries_particle_gibbs_exactly() {
    let (fx, csv) = fixes(20);
    let dir = inputs("rb-sample", RADAR_TOML, &csv);
    let out = bin(&dir)
        .args(log_args("sample", "m.toml", "y.csv", SAMPLE_ARGS))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stdout}{stderr}");
    assert!(stdout.starts_with("sample (pgas)"), "{stdout}");
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["sampler"], "pgas");
    assert_eq!(summary["particles"], 32);
    let (m, radar, prior) = model();
    let library = |seed: u64| {
        let proto = track_mcmc::ParticleGibbs::new(
            m.clone(),
            radar,
            prior,
            fx.clone(),
            track_mcmc::ParticleSettings {
                particles: 32,
                ..Default::default()
            },
        )
        .unwrap();
        let run = track_mcmc::RunSettings::default()
            .with_chains(2)
            .with_iterations(30, 100)
            .with_thin(1)
            .with_seed(seed)
            .with_store(track_mcmc::Store::All)
            .with_forecast(3);
        track_mcmc::run_particle_gibbs(&proto, &run).unwrap()
    };
    let (header, rows) = read_csv(&dir.join("res/posterior.csv"));
    assert_eq!(header[1], "mean1");
    assert_eq!(rows.len(), 20 + 1 + 3);
    let worst = |p: &track_mcmc::Posterior<4>| {
        let mut w = 0.0f64;
        // The states x_0 .. x_n (the predictive rows are drawn by another stream).
        for r in rows.iter().filter(|r| r[0] <= 20.0) {
            let k = r[0] as usize;
            let mean = p.mean(k).unwrap();
            let sd = p.sd(k).unwrap();
            for i in 0..4 {
                w = w.max((r[1 + i] - mean[i]).abs());
                w = w.max((r[5 + i] - sd[i]).abs());
            }
        }
        w
    };
    assert_eq!(worst(&library(5)), 0.0);
    // Negative control: another seed's chains give other means.
    assert!(worst(&library(6)) > DISCRIMINATES);
}

/// `sample` on a timestamped `t,range,bearing` log (irregular intervals, pgas by
/// default, with `--learn-noise --student-t 4`) is the library's particle Gibbs over one
/// exact discretisation per interval (`ParticleGibbs::with_step_models` with
/// `IrregularModel::models_for_times`, the prior one nominal interval before the first
/// fix) exactly: every state's mean and sd and the learned levels. Negative control: the
/// library's sampler reading the same fixes as regular 1 s steps (same seed) differs.
#[test]
fn sample_on_a_timestamped_range_bearing_log_is_the_libraries_per_step_particle_gibbs() {
    let (fx, _) = fixes(20);
    // Intervals 0.4 .. 1.9 s, irregular.
    let times: Vec<f64> = (0..20)
        .scan(0.0, |t, i| {
            *t += [0.4, 1.9, 0.7, 1.3][i % 4];
            Some(*t)
        })
        .collect();
    let mut csv = String::from("t,range,bearing\n");
    for (t, f) in times.iter().zip(&fx) {
        let c = |j: usize| f.get(j).map(|v| v.to_string()).unwrap_or_default();
        csv.push_str(&format!("{t},{},{}\n", c(0), c(1)));
    }
    let dir = inputs("rb-sample-times", RADAR_TOML, &csv);
    let mut args = SAMPLE_ARGS.to_vec();
    args.extend(["--learn-noise", "--student-t", "4"]);
    let out = bin(&dir)
        .args(log_args("sample", "m.toml", "y.csv", &args))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stdout}{stderr}");
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["sampler"], "pgas");
    let noise = &summary["noise"];
    let (m, radar, prior) = model();
    let irregular = track_core::IrregularModel::new(
        ContinuousModel::viscous(0.05, 0.5).unwrap(),
        1.0,
        position_observation::<f64, 4, 2>().unwrap(),
        Matrix2::identity() * 100.0,
    )
    .unwrap();
    let steps = irregular.models_for_times(times[0] - 1.0, &times).unwrap();
    let library = |per_step: bool| {
        let settings = track_mcmc::NoiseSettings::<2>::known()
            .with_learned_process(0.5, None)
            .with_measurement(track_mcmc::MeasurementNoise::PerComponent {
                priors: [None, None],
            })
            .with_student_t(4.0);
        let particle = track_mcmc::ParticleSettings {
            particles: 32,
            ..Default::default()
        };
        let proto = if per_step {
            track_mcmc::ParticleGibbs::with_step_models(
                steps.clone(),
                m.clone(),
                radar,
                prior,
                fx.clone(),
                particle,
            )
        } else {
            track_mcmc::ParticleGibbs::new(m.clone(), radar, prior, fx.clone(), particle)
        }
        .unwrap()
        .with_noise(&settings)
        .unwrap();
        let run = track_mcmc::RunSettings::default()
            .with_chains(2)
            .with_iterations(30, 100)
            .with_thin(1)
            .with_seed(5)
            .with_store(track_mcmc::Store::All)
            .with_forecast(3);
        track_mcmc::run_particle_gibbs(&proto, &run).unwrap()
    };
    let (_, rows) = read_csv(&dir.join("res/posterior.csv"));
    assert_eq!(rows.len(), 20 + 1 + 3);
    let worst = |p: &track_mcmc::Posterior<4>| {
        let mut w = 0.0f64;
        for r in rows.iter().filter(|r| r[0] <= 20.0) {
            let k = r[0] as usize;
            let (mean, sd) = (p.mean(k).unwrap(), p.sd(k).unwrap());
            for i in 0..4 {
                w = w.max((r[1 + i] - mean[i]).abs());
                w = w.max((r[5 + i] - sd[i]).abs());
            }
        }
        let q = p
            .parameter(track_mcmc::Parameter::ProcessIntensity)
            .unwrap()
            .mean();
        w.max((noise["q"]["mean"].as_f64().unwrap() - q).abs())
    };
    assert_eq!(worst(&library(true)), 0.0);
    assert!(worst(&library(false)) > DISCRIMINATES, "the control");
}

/// `sample --learn-noise --student-t 4` on a range-bearing radar (pgas, its default) is
/// the library's particle Gibbs with the same noise settings exactly: the learned `q`,
/// range and bearing variances in `summary.json`, `posterior.csv` and `fix_weights.csv`.
/// Negative control: the library with another seed differs. (The levels' calibration
/// is `track-mcmc`'s `tests/particle_noise_sbc.rs`; these chains are far too short for a
/// coverage check.)
#[test]
fn sample_pgas_learns_the_noise_levels_and_takes_student_t_fixes_as_the_library() {
    let (fx, csv) = fixes(20);
    let dir = inputs("rb-sample-noise", RADAR_TOML, &csv);
    let mut args = SAMPLE_ARGS.to_vec();
    args.extend(["--learn-noise", "--student-t", "4"]);
    let out = bin(&dir)
        .args(log_args("sample", "m.toml", "y.csv", &args))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stdout}{stderr}");
    assert!(
        stdout.contains("range_var") && stdout.contains("bearing_var"),
        "{stdout}"
    );
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["sampler"], "pgas");
    assert_eq!(summary["learn_noise"], true);
    assert_eq!(summary["student_t"], 4.0);
    let noise = &summary["noise"];
    assert!(noise.get("meas_var").is_none(), "{noise}");
    let (m, radar, prior) = model();
    let library = |seed: u64| {
        let settings = track_mcmc::NoiseSettings::<2>::known()
            .with_learned_process(0.5, None)
            .with_measurement(track_mcmc::MeasurementNoise::PerComponent {
                priors: [None, None],
            })
            .with_student_t(4.0);
        let proto = track_mcmc::ParticleGibbs::new(
            m.clone(),
            radar,
            prior,
            fx.clone(),
            track_mcmc::ParticleSettings {
                particles: 32,
                ..Default::default()
            },
        )
        .unwrap()
        .with_noise(&settings)
        .unwrap();
        let run = track_mcmc::RunSettings::default()
            .with_chains(2)
            .with_iterations(30, 100)
            .with_thin(1)
            .with_seed(seed)
            .with_store(track_mcmc::Store::All)
            .with_forecast(3);
        track_mcmc::run_particle_gibbs(&proto, &run).unwrap()
    };
    let levels = [
        ("q", track_mcmc::Parameter::ProcessIntensity),
        (
            "range_var",
            track_mcmc::Parameter::ObsCov { row: 0, col: 0 },
        ),
        (
            "bearing_var",
            track_mcmc::Parameter::ObsCov { row: 1, col: 1 },
        ),
    ];
    let worst = |p: &track_mcmc::Posterior<4>| {
        let mut w = 0.0f64;
        for (name, param) in levels {
            let mean = p.parameter(param).unwrap().mean();
            w = w.max((noise[name]["mean"].as_f64().unwrap() - mean).abs() / mean);
        }
        let (_, rows) = read_csv(&dir.join("res/posterior.csv"));
        for r in rows.iter().filter(|r| r[0] <= 20.0) {
            let mean = p.mean(r[0] as usize).unwrap();
            for i in 0..4 {
                w = w.max((r[1 + i] - mean[i]).abs());
            }
        }
        let (header, weights) = read_csv(&dir.join("res/fix_weights.csv"));
        assert_eq!(header, ["k", "weight"]);
        assert_eq!(weights.len(), 20);
        for (r, lw) in weights.iter().zip(p.fix_weights()) {
            w = w.max((r[1] - lw).abs());
        }
        w
    };
    assert_eq!(worst(&library(5)), 0.0);
    assert!(worst(&library(6)) > DISCRIMINATES, "the control");
    for (name, _) in levels {
        let (lo, mean, hi) = (
            noise[name]["q025"].as_f64().unwrap(),
            noise[name]["mean"].as_f64().unwrap(),
            noise[name]["q975"].as_f64().unwrap(),
        );
        assert!(
            0.0 < lo && lo < mean && mean < hi,
            "{name}: {lo} {mean} {hi}"
        );
        assert!(noise[name]["ess"].as_f64().unwrap() > 0.0);
    }
}

/// The noise options' bad input with pgas: `--student-t` out of its domain, and pgas
/// asked to learn the noise of a Cartesian radar (FFBS is exact there), each one line
/// naming the option, exit code 2, no output folder.
#[test]
fn pgas_noise_options_out_of_their_domain_are_exit_2() {
    let (_, csv) = fixes(10);
    let dir = inputs("rb-noise-bad", RADAR_TOML, &csv);
    for nu in ["0", "-2"] {
        let e = input_error(&dir, "sample", &["--student-t", nu]);
        assert!(e.contains("--student-t"), "{e}");
    }
    let e = input_error(
        &dir,
        "sample",
        &["--learn-noise", "--sampler", "single-site"],
    );
    assert!(e.contains("--sampler"), "{e}");
    let lin = temp_dir("rb-noise-linear");
    common::write_inputs(&lin);
    for flags in [&["--learn-noise"][..], &["--student-t", "4"][..]] {
        let mut extra = vec!["--sampler", "pgas", "--warmup", "200"];
        extra.extend_from_slice(flags);
        let e = input_error(&lin, "sample", &extra);
        assert!(
            e.contains("--sampler") && e.contains("ffbs"),
            "{flags:?}: {e}"
        );
    }
}

/// Runs `cmd` with `extra` and returns the one stderr line of its exit code 2.
fn input_error(dir: &Path, cmd: &str, extra: &[&str]) -> String {
    let mut args = vec!["--out", "res"];
    args.extend_from_slice(extra);
    let out = bin(dir)
        .args(log_args(cmd, "m.toml", "y.csv", &args))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stdout}{stderr}");
    assert!(!dir.join("res").exists(), "the output folder was created");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    lines[0].to_owned()
}

#[test]
fn a_linear_only_sampler_asked_for_a_range_bearing_radar_is_exit_2() {
    let (_, csv) = fixes(10);
    let dir = inputs("rb-ffbs", RADAR_TOML, &csv);
    for sampler in ["ffbs", "single-site"] {
        let e = input_error(&dir, "sample", &["--sampler", sampler]);
        assert!(
            e.contains("--sampler") && e.contains(sampler) && e.contains("pgas"),
            "{e}"
        );
    }
    // The noise options go with pgas (below), not with a linear-only sampler.
    let e = input_error(&dir, "sample", &["--learn-noise", "--sampler", "ffbs"]);
    assert!(e.contains("--sampler") && e.contains("pgas"), "{e}");
    let e = input_error(&dir, "sample", &["--student-t", "4", "--sampler", "ffbs"]);
    assert!(e.contains("--sampler") && e.contains("pgas"), "{e}");
    // Negative control: pgas on the same files succeeds (above), and the linear samplers
    // are not refused on a Cartesian radar.
    let lin = temp_dir("rb-ffbs-linear");
    common::write_inputs(&lin);
    let out = bin(&lin)
        .args(log_args(
            "sample",
            "m.toml",
            "y.csv",
            &[
                "--chains", "1", "--warmup", "5", "--draws", "100", "--out", "res",
            ],
        ))
        .output()
        .unwrap();
    assert!(out.status.success(), "{:?}", texts(&out));
}

#[test]
fn ukf_options_out_of_their_domain_or_with_another_filter_are_exit_2() {
    let (_, csv) = fixes(10);
    let dir = inputs("rb-opts", RADAR_TOML, &csv);
    let e = input_error(&dir, "track", &["--ukf-alpha", "0"]);
    assert!(e.contains("--ukf-alpha") && e.contains("> 0"), "{e}");
    let e = input_error(&dir, "track", &["--ukf-kappa", "-4"]);
    assert!(e.contains("--ukf-kappa"), "{e}");
    let e = input_error(&dir, "track", &["--filter", "ekf", "--ukf-beta", "1"]);
    assert!(
        e.contains("--ukf-beta") && e.contains("--filter ukf"),
        "{e}"
    );
}

#[test]
fn commands_without_a_range_bearing_radar_yet_refuse_it() {
    let (_, csv) = fixes(10);
    let dir = inputs("rb-fit", RADAR_TOML, &csv);
    let e = input_error(&dir, "fit", &[]);
    assert!(e.contains("m.toml") && e.contains("target.radar"), "{e}");
    // Scenarios take the radar since issue 17's closed loop (tests/radar_scenario.rs).
    let scenario = format!("horizon = 4\n{RADAR_TOML}\n[[drones]]\nposition = [10.0, 0.0]\n");
    assert!(mission::Scenario::from_toml("s.toml", &scenario).is_ok());
}
