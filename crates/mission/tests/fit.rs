//! `swarm-mission fit`: the files it writes against track-core's fit of the same log (the
//! oracle), the fitted model read back, and the bad inputs that exit 2 naming the file.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{FIXES_CSV, MODEL_TOML, bin, json_close, log_args, read_json, temp_dir, texts};
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, FitSettings, Fix, FixTimes, Gaussian, LinearGaussian, MaximumLikelihood,
    ViscousParameters, simulate,
};

/// `MODEL_TOML`'s prior.
fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 4.0, 4.0)),
    )
    .unwrap()
}

/// 300 fixes of g = 0.4, q = 1.5, σ = 2 (every 9th lost), from `MODEL_TOML`'s prior.
fn log(seed: u64) -> Vec<Fix<f64, 2>> {
    let m = LinearGaussian::position_radar(&ContinuousModel::viscous(0.4, 1.5).unwrap(), 1.0, 2.0)
        .unwrap();
    let mut fixes = simulate(&&m, &prior(), 300, &mut ChaCha8Rng::seed_from_u64(seed))
        .unwrap()
        .fixes;
    for f in fixes.iter_mut().step_by(9) {
        *f = Fix::missing();
    }
    fixes
}

/// The start: `MODEL_TOML`'s values.
const START: ViscousParameters = ViscousParameters {
    viscosity: 0.1,
    accel_psd: 0.5,
    meas_std: 4.0,
};

fn run_fit(dir: &std::path::Path) -> std::process::Output {
    bin(dir)
        .args(log_args("fit", "m.toml", "y.csv", &["--out", "res"]))
        .output()
        .unwrap()
}

#[test]
fn fit_json_matches_track_core_fit() {
    let dir = temp_dir("fit");
    let fixes = log(3);
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), mission::fixes_to_csv(&fixes)).unwrap();
    let out = run_fit(&dir);
    assert!(out.status.success(), "{}", texts(&out).1);

    // The oracle: the library on the fixes as the CSV holds them.
    let text = std::fs::read_to_string(dir.join("y.csv")).unwrap();
    let meas = mission::Measurements::parse(std::path::Path::new("y.csv"), &text).unwrap();
    let prior = prior();
    let ml =
        MaximumLikelihood::<4, 2>::new(&meas.fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();

    let json = read_json(&dir.join("res/fit.json"));
    for (name, e) in ["viscosity", "accel_psd", "meas_std"]
        .iter()
        .zip(fit.estimates())
    {
        let read = |f: &str| json[name][f].as_f64().unwrap();
        assert!(json_close(read("estimate"), e.estimate), "{name}");
        assert!(json_close(read("std_error"), e.std_error), "{name}");
    }
    assert!(json_close(
        json["loglik"].as_f64().unwrap(),
        fit.log_likelihood
    ));
    assert_eq!(json["converged"], true);
    assert_eq!(json["iterations"].as_u64(), Some(fit.iterations));

    // The fitted model reads back with the estimates and the input's dt and prior.
    let fitted = mission::TargetSpec::from_file(&dir.join("res/m.toml")).unwrap();
    let c = fitted.continuous.unwrap();
    assert_eq!(
        [c.viscosity, c.accel_psd, c.meas_std],
        fit.parameters().to_array()
    );
    assert_eq!(c.dt, 1.0);
    assert_eq!(fitted.prior, prior);
}

#[test]
fn fit_json_check_rejects_the_starting_values() {
    // The negative control: the estimates are not the model file's values echoed back
    // (each moves by more than 1.5 standard errors from the start).
    let dir = temp_dir("fit-start");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), mission::fixes_to_csv(&log(3))).unwrap();
    assert!(run_fit(&dir).status.success());
    let json = read_json(&dir.join("res/fit.json"));
    for (name, start) in ["viscosity", "accel_psd", "meas_std"]
        .iter()
        .zip(START.to_array())
    {
        let est = json[name]["estimate"].as_f64().unwrap();
        let se = json[name]["std_error"].as_f64().unwrap();
        assert!(
            !json_close(est, start) && (est - start).abs() > 1.5 * se,
            "{name}: {est} ± {se} vs {start}"
        );
    }
    assert!(json["loglik"].as_f64().unwrap() > json["start_loglik"].as_f64().unwrap());
}

#[test]
fn timestamped_log_is_fitted_per_interval() {
    let dir = temp_dir("fit-t");
    let fixes = log(4);
    let mut csv = String::from("t,y1,y2\n");
    let mut times = vec![];
    for (k, f) in fixes.iter().enumerate() {
        let t = k as f64 + 1.0 + 0.3 * ((k * 7 % 5) as f64 / 4.0);
        times.push(t);
        let c = |j: usize| f.get(j).map(|v| v.to_string()).unwrap_or_default();
        csv.push_str(&format!("{t},{},{}\n", c(0), c(1)));
    }
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), &csv).unwrap();
    let out = run_fit(&dir);
    assert!(out.status.success(), "{}", texts(&out).1);
    let meas = mission::Measurements::parse(std::path::Path::new("y.csv"), &csv).unwrap();
    let prior = prior();
    // The prior one nominal interval before the first fix, as `track` does.
    let ml = MaximumLikelihood::<4, 2>::new(
        &meas.fixes,
        &prior,
        FixTimes::Timestamped {
            t0: times[0] - 1.0,
            times: &times,
        },
    )
    .unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    let json = read_json(&dir.join("res/fit.json"));
    assert!(json_close(
        json["viscosity"]["estimate"].as_f64().unwrap(),
        fit.viscosity.estimate
    ));
    assert!(json_close(
        json["loglik"].as_f64().unwrap(),
        fit.log_likelihood
    ));
    assert_eq!(json["timestamped"], true);
}

/// Runs `fit` on the given texts; returns the one error line (exit 2, nothing written).
fn fit_error(model: &str, log: &str) -> String {
    let dir = temp_dir("fit-bad");
    std::fs::write(dir.join("m.toml"), model).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    let out = run_fit(&dir);
    assert_eq!(out.status.code(), Some(2), "exit code: {}", texts(&out).1);
    assert!(!dir.join("res").exists(), "the output folder was created");
    let (stdout, stderr) = texts(&out);
    assert!(stdout.is_empty());
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    lines[0].to_owned()
}

#[test]
fn discrete_model_exits_2_naming_the_model_file() {
    let model = "[target]
prior_mean = [0.0, 0.0, 0.0, 0.0]
prior_cov = [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
[target.discrete]
transition = [[1.0, 0, 1.0, 0], [0, 1.0, 0, 1.0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
process_cov = [[0.1, 0, 0, 0], [0, 0.1, 0, 0], [0, 0, 0.1, 0], [0, 0, 0, 0.1]]
observation = [[1.0, 0, 0, 0], [0, 1.0, 0, 0]]
obs_cov = [[1.0, 0], [0, 1.0]]
";
    let e = fit_error(model, FIXES_CSV);
    assert!(
        e.starts_with("error: m.toml: field `target.discrete`"),
        "{e}"
    );
}

#[test]
fn uniform_motion_start_exits_2_naming_the_viscosity() {
    let model = MODEL_TOML.replace("viscosity = 0.1", "viscosity = 0.0");
    let e = fit_error(&model, FIXES_CSV);
    assert!(
        e.starts_with("error: m.toml: field `target.viscosity`"),
        "{e}"
    );
}

/// Starting values the fit cannot leave (a viscosity of 1e-300: its log-likelihood has no
/// finite maximum from there) are an input error naming the model file, exit 2, not a
/// numerical failure (exit 1).
#[test]
fn a_vanishing_starting_viscosity_exits_2_naming_the_model() {
    let model = MODEL_TOML.replace("viscosity = 0.1", "viscosity = 1e-300");
    let e = fit_error(&model, FIXES_CSV);
    assert!(e.starts_with("error: m.toml: cannot fit from"), "{e}");
}

#[test]
fn too_few_fixes_exit_2_naming_the_log() {
    let e = fit_error(
        MODEL_TOML,
        "k,y1,y2\n1,1.0,2.0\n2,1.5,\n3,2.0,2.5\n4,,\n5,3.0,3.1\n",
    );
    assert!(e.starts_with("error: y.csv: cannot fit"), "{e}");
    assert!(
        e.contains("7 observed components, at least 9 needed"),
        "{e}"
    );
}

/// A target in uniform motion without acceleration noise (`g = 0`, `q = 0`, `σ = 4`,
/// 60 fixes): `ln L` grows as `g -> 0` and as `q -> 0`, so there is no maximum with
/// `q > 0`; before issue 14's boundary `q = 0` this log exited 2 ("cannot fit"). The
/// library fit (the oracle) is at the boundary `q = 0` (and `g = 0`); the CLI exits 0 and
/// `fit.json` names the boundary with the library's estimates and standard errors.
#[test]
fn log_without_acceleration_noise_is_fitted_at_the_boundary_q_zero() {
    let m = LinearGaussian::position_radar(&ContinuousModel::viscous(0.0, 0.0).unwrap(), 1.0, 4.0)
        .unwrap();
    let prior = prior();
    let fixes = simulate(&&m, &prior, 60, &mut ChaCha8Rng::seed_from_u64(9))
        .unwrap()
        .fixes;
    let csv = mission::fixes_to_csv(&fixes);
    let meas = mission::Measurements::parse(std::path::Path::new("y.csv"), &csv).unwrap();
    let ml =
        MaximumLikelihood::<4, 2>::new(&meas.fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    assert!(fit.accel_psd_at_boundary, "{fit:?}");
    let dir = temp_dir("fit-q-boundary");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), &csv).unwrap();
    let out = run_fit(&dir);
    assert_eq!(out.status.code(), Some(0), "{}", texts(&out).1);
    let json = read_json(&dir.join("res/fit.json"));
    assert_eq!(json["accel_psd_at_boundary"], true, "{json}");
    assert_eq!(json["accel_psd"]["estimate"], 0.0);
    assert!(json["accel_psd"]["log_std_error"].is_null(), "{json}");
    let se = json["accel_psd"]["std_error"].as_f64().unwrap();
    assert!(
        (se - fit.accel_psd.std_error).abs() <= 1e-9 * se,
        "{se} vs {:?}",
        fit.accel_psd
    );
    assert_eq!(json["viscosity_at_boundary"], fit.viscosity_at_boundary);
    let s = json["meas_std"]["estimate"].as_f64().unwrap();
    assert!((s - fit.meas_std.estimate).abs() <= 1e-9 * s);
    let toml = std::fs::read_to_string(dir.join("res/m.toml")).unwrap();
    assert!(toml.contains("accel_psd = 0.0  # std error"), "{toml}");
    assert!(toml.contains("at the boundary q = 0"), "{toml}");
}

/// The control: a log with real acceleration noise (`fit_json_matches_track_core_fit`'s)
/// is fitted in the interior, and `fit.json` says so.
#[test]
fn log_with_acceleration_noise_is_not_at_the_boundary_q_zero() {
    let dir = temp_dir("fit-q-interior");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), mission::fixes_to_csv(&log(3))).unwrap();
    let out = run_fit(&dir);
    assert!(out.status.success(), "{}", texts(&out).1);
    let json = read_json(&dir.join("res/fit.json"));
    assert_eq!(json["accel_psd_at_boundary"], false, "{json}");
    assert!(json["accel_psd"]["estimate"].as_f64().unwrap() > 0.5);
}

#[test]
fn uniform_motion_log_is_fitted_at_the_boundary() {
    // A target in uniform motion (g = 0, q = 1.5, σ = 2): the first seed whose library
    // fit (the oracle) is at the boundary g = 0; the CLI reports the same (before
    // issue 14 such logs exited 2, "not identified").
    let m =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(1.5).unwrap(), 1.0, 2.0)
            .unwrap();
    let prior = prior();
    let (fixes, fit) = (0..20u64)
        .find_map(|seed| {
            let fixes = simulate(&&m, &prior, 300, &mut ChaCha8Rng::seed_from_u64(seed))
                .unwrap()
                .fixes;
            let csv = mission::fixes_to_csv(&fixes);
            let meas = mission::Measurements::parse(std::path::Path::new("y.csv"), &csv).unwrap();
            let ml =
                MaximumLikelihood::<4, 2>::new(&meas.fixes, &prior, FixTimes::Regular { dt: 1.0 })
                    .unwrap();
            let fit = ml.fit(&START, &FitSettings::default()).ok()?;
            fit.viscosity_at_boundary.then_some((fixes, fit))
        })
        .expect("a boundary fit among 20 seeds (each is one with probability about 1/2)");
    let dir = temp_dir("fit-boundary");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), mission::fixes_to_csv(&fixes)).unwrap();
    let out = run_fit(&dir);
    assert_eq!(out.status.code(), Some(0), "{}", texts(&out).1);
    let json = read_json(&dir.join("res/fit.json"));
    assert_eq!(json["viscosity_at_boundary"], true, "{json}");
    assert_eq!(json["viscosity_natural_scale"], true, "{json}");
    assert_eq!(json["viscosity"]["estimate"], 0.0);
    let se = json["viscosity"]["std_error"].as_f64().unwrap();
    assert!(
        (se - fit.viscosity.std_error).abs() <= 1e-9 * se,
        "{se} vs {:?}",
        fit.viscosity
    );
    let q = json["accel_psd"]["estimate"].as_f64().unwrap();
    assert!((q - fit.accel_psd.estimate).abs() <= 1e-9 * q);
    let toml = std::fs::read_to_string(dir.join("res/m.toml")).unwrap();
    assert!(toml.contains("viscosity = 0.0  # std error"), "{toml}");
    assert!(toml.contains("one-sided 95% upper bound"), "{toml}");
}

#[test]
fn fit_beyond_max_work_exits_2_naming_the_log() {
    // 8 fixes x 300 passes x 2000 operations = 4.8e6 > 1e6.
    let dir = temp_dir("fit-work");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), FIXES_CSV).unwrap();
    let out = bin(&dir)
        .args(log_args(
            "fit",
            "m.toml",
            "y.csv",
            &["--max-work", "1e6", "--out", "res"],
        ))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = texts(&out).1;
    assert!(
        e.starts_with("error: y.csv: field `k`: fitting the model to 8 fixes"),
        "{e}"
    );
    assert!(!dir.join("res").exists());
    // The negative control: a limit above the estimate lets the same fit through the
    // check (whatever the fit of 8 fixes then gives).
    let out = bin(&dir)
        .args(log_args(
            "fit",
            "m.toml",
            "y.csv",
            &["--max-work", "1e7", "--out", "res"],
        ))
        .output()
        .unwrap();
    assert!(
        !texts(&out).1.contains("fitting the model to"),
        "{}",
        texts(&out).1
    );
}

/// `fit` on `log(3)` with `extra` options in a fresh folder.
fn fit_in(dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut args = extra.to_vec();
    args.extend_from_slice(&["--out", "res"]);
    bin(dir)
        .args(log_args("fit", "m.toml", "y.csv", &args))
        .output()
        .unwrap()
}

/// An optimiser stopped by `--max-iterations 3` before it converged (the default fit of
/// this log takes more): exit 2, one line naming the log with the optimiser's last state,
/// nothing written. The oracle is the library's fit of the same log with the same three
/// iterations: the line is exactly its `NotConverged` error, so the values printed are
/// the library's last state (not the start, not a converged estimate). The control:
/// the same command with the default iterations converges (exit 0, `fit.json` with
/// `converged: true`); a CLI that ignored `--max-iterations` would exit 0 in both.
#[test]
fn an_optimiser_stopped_short_exits_2_with_its_last_state() {
    let dir = temp_dir("fit-stopped");
    let fixes = log(3);
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), mission::fixes_to_csv(&fixes)).unwrap();

    let out = fit_in(&dir, &["--max-iterations", "3"]);
    let (stdout, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stdout.is_empty(), "{stdout}");
    assert!(!dir.join("res").exists(), "the output folder was created");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");

    // The oracle: the library, same log as the CSV holds it, same settings.
    let text = std::fs::read_to_string(dir.join("y.csv")).unwrap();
    let meas = mission::Measurements::parse(std::path::Path::new("y.csv"), &text).unwrap();
    let prior = prior();
    let ml =
        MaximumLikelihood::<4, 2>::new(&meas.fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    let stopped = FitSettings {
        max_iterations: 3,
        ..FitSettings::default()
    };
    let e = ml.fit(&START, &stopped).unwrap_err();
    let track_core::Error::NotConverged {
        iterations, last, ..
    } = &e
    else {
        panic!("the library fit converged or failed otherwise: {e:?}")
    };
    assert_eq!(*iterations, 3);
    assert_eq!(
        lines[0],
        format!("error: y.csv: cannot fit the model to this log: {e}")
    );
    // The last state is in the line, and it is neither the start nor the estimate.
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    for (i, name) in ["viscosity", "accel_psd", "meas_std"].iter().enumerate() {
        let shown = format!("{name} {:e}", last[i]);
        assert!(lines[0].contains(&shown), "{shown} in {}", lines[0]);
        assert_ne!(last[i], START.to_array()[i], "{name} never moved");
        let estimate = fit.parameters().to_array()[i];
        assert!(
            (last[i] - estimate).abs() > 1e-6 * estimate,
            "{name}: the stopped fit is already at the estimate"
        );
    }
    assert!(fit.iterations > 3, "{} iterations", fit.iterations);

    // The control: the default iterations converge; --max-iterations at the default is
    // the same fit.
    let out = fit_in(&dir, &[]);
    assert!(out.status.success(), "{}", texts(&out).1);
    let json = read_json(&dir.join("res/fit.json"));
    assert_eq!(json["converged"], true);
    assert_eq!(json["iterations"].as_u64(), Some(fit.iterations));
    let default_json = std::fs::read_to_string(dir.join("res/fit.json")).unwrap();
    std::fs::remove_dir_all(dir.join("res")).unwrap();
    let max = FitSettings::default().max_iterations.to_string();
    let out = fit_in(&dir, &["--max-iterations", &max]);
    assert!(out.status.success(), "{}", texts(&out).1);
    assert_eq!(
        std::fs::read_to_string(dir.join("res/fit.json")).unwrap(),
        default_json
    );
}

/// `--max-iterations 0` is a bad option (exit 2, one line naming it), before any file is
/// read.
#[test]
fn zero_max_iterations_exits_2_naming_the_option() {
    let dir = temp_dir("fit-zero-iterations");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), FIXES_CSV).unwrap();
    let out = fit_in(&dir, &["--max-iterations", "0"]);
    assert_eq!(out.status.code(), Some(2));
    let (_, stderr) = texts(&out);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("error: invalid value for --max-iterations: 0"),
        "{stderr}"
    );
    assert!(!dir.join("res").exists());
}
