//! `track --commands U.csv` (issue 14, "drones are tracked with their commands"): the
//! files it writes against the library's batch filter, smoother and forecast with the
//! inputs `b_k = F_k u_k`, `F_k` computed here by hand from the model's closed form (not by
//! the code the binary runs); the control that ignores the commands, and one with a wrong
//! `F`, both differ. Bad command files exit 2 with one line naming the file, line and
//! field.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::path::Path;

use common::{MODEL_TOML, bin, log_args, read_csv, temp_dir, texts};
use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, ControlInputs, CovarianceUpdate, FilterOutput, Fix, Gaussian, IrregularModel,
    LinearGaussian, Smoothed, filter_steps, forecast_steps, simulate, smooth_steps,
};

/// `MODEL_TOML`'s values.
const G: f64 = 0.1;
const Q: f64 = 0.5;
const SIGMA: f64 = 4.0;
const DT: f64 = 1.0;

/// Values read back from the CSVs against the library's: the binary builds the same
/// model through the model file and `F` through `ContinuousModel::input_integral`, the
/// test by hand below, so the two differ by rounding only (means of tens of metres,
/// 1e-9 relative is about 1e6 units in the last place and 1e-5 of the filter's sds).
const REL: f64 = 1e-9;

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 4.0, 4.0)),
    )
    .unwrap()
}

fn model() -> LinearGaussian<f64, 4, 2> {
    LinearGaussian::position_radar(&ContinuousModel::viscous(G, Q).unwrap(), DT, SIGMA).unwrap()
}

/// `F u` over an interval `d` by the closed form of the viscous model, per axis
/// (DESIGN.md: `F = ∫_0^D exp(A s) ds [0; I]`, `A = [[0, I], [0, -g I]]`): the velocity
/// gains `a = (1 - e^{-g D}) / g`, the position `(D - a) / g`.
fn effect(u: &Vector2<f64>, d: f64) -> Vector4<f64> {
    let a = (1.0 - (-G * d).exp()) / G;
    let p = (d - a) / G;
    Vector4::new(p * u[0], p * u[1], a * u[0], a * u[1])
}

/// A wrong `F` (the negative control): the acceleration on the velocity only, `[0; D I]`.
fn euler_effect(u: &Vector2<f64>, d: f64) -> Vector4<f64> {
    Vector4::new(0.0, 0.0, d * u[0], d * u[1])
}

/// `n` commands of up to 2 m/s² per axis, seeded.
fn commands(n: usize, seed: u64) -> Vec<Vector2<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| Vector2::from_fn(|_, _| rng.random_range(-2.0..2.0)))
        .collect()
}

fn commands_csv(u: &[Vector2<f64>]) -> String {
    let mut s = "k,u1,u2\n".to_owned();
    for (i, u) in u.iter().enumerate() {
        s.push_str(&format!("{},{:?},{:?}\n", i + 1, u[0], u[1]));
    }
    s
}

/// The fixes as the binary reads them back from `y.csv`.
fn read_fixes(dir: &Path) -> Vec<Fix<f64, 2>> {
    let text = std::fs::read_to_string(dir.join("y.csv")).unwrap();
    mission::Measurements::parse(Path::new("y.csv"), &text)
        .unwrap()
        .fixes
}

/// The library's filter, smoother and forecast with `effects`, on `models` (one, or
/// one per step) and the nominal model for the forecast.
struct Oracle {
    filtered: FilterOutput<f64, 4>,
    smoothed: Smoothed<f64, 4>,
    forecast: Vec<Gaussian<f64, 4>>,
}

fn oracle(
    models: &[LinearGaussian<f64, 4, 2>],
    fixes: &[Fix<f64, 2>],
    effects: Vec<Vector4<f64>>,
    horizon: usize,
) -> Oracle {
    let n = fixes.len();
    let inputs = ControlInputs::from_effects(effects).unwrap();
    let mut filtered = FilterOutput::default();
    let mut smoothed = Smoothed::default();
    if models.len() == 1 {
        let one = inputs.over(&models[0]);
        filter_steps(
            &one,
            CovarianceUpdate::Joseph,
            &prior(),
            fixes,
            &mut filtered,
        )
        .unwrap();
        smooth_steps(&one, &filtered, &mut smoothed).unwrap();
    } else {
        let steps = inputs.over(models);
        filter_steps(
            &steps,
            CovarianceUpdate::Joseph,
            &prior(),
            fixes,
            &mut filtered,
        )
        .unwrap();
        smooth_steps(&steps, &filtered, &mut smoothed).unwrap();
    }
    let nominal = model();
    let last = filtered.last().unwrap();
    let forecast = if inputs.len() > n {
        forecast_steps(&inputs.after(n, &nominal).unwrap(), n, last, horizon).unwrap()
    } else {
        forecast_steps(&&nominal, n, last, horizon).unwrap()
    };
    Oracle {
        filtered,
        smoothed,
        forecast: forecast.marginals().to_vec(),
    }
}

/// The largest difference of a CSV's means and covariances from `expected` (rows in
/// order), relative to the value's scale (at least 1).
fn worst(rows: &[Vec<f64>], expected: &[Gaussian<f64, 4>]) -> f64 {
    assert_eq!(rows.len(), expected.len(), "rows");
    let mut w = 0.0f64;
    for (row, g) in rows.iter().zip(expected) {
        // P row-major: the transpose's column-major order.
        let p = g.cov.transpose();
        let values = g.mean.iter().chain(p.iter());
        for (read, want) in row[1..17].iter().zip(values) {
            w = w.max((read - want).abs() / want.abs().max(1.0));
        }
    }
    w
}

/// The worst difference of `res/{filtered,smoothed,forecast}.csv` from an oracle.
fn worst_of(dir: &Path, o: &Oracle) -> [f64; 3] {
    let (_, f) = read_csv(&dir.join("res/filtered.csv"));
    let (_, s) = read_csv(&dir.join("res/smoothed.csv"));
    let (_, h) = read_csv(&dir.join("res/forecast.csv"));
    [
        worst(&f, &o.filtered.filtered),
        worst(&s, &o.smoothed.states),
        worst(&h, &o.forecast),
    ]
}

fn run_track(dir: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = extra.to_vec();
    args.extend_from_slice(&["--forecast", "5", "--out", "res"]);
    bin(dir)
        .args(log_args("track", "m.toml", "y.csv", &args))
        .output()
        .unwrap()
}

/// A regular log of a target flown by known commands (40 fixes, every 6th lost), the
/// command file covering the fixes and the forecast (`k = 1..45`): the binary's three
/// files equal the library's filter, smoother and forecast with `b_k = F u_k`. Controls:
/// the oracle without the commands, and with a wrong `F` (`[0; D I]`), are both far from
/// the binary's output (the commands move the target by tens of metres).
#[test]
fn track_with_commands_matches_the_library_filter_with_inputs() {
    let (n, h) = (40, 5);
    let u = commands(n + h, 1);
    let effects: Vec<Vector4<f64>> = u.iter().map(|u| effect(u, DT)).collect();
    let inputs = ControlInputs::from_effects(effects.clone()).unwrap();
    let m = model();
    let mut fixes = simulate(
        &inputs.over(&m),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(2),
    )
    .unwrap()
    .fixes;
    for f in fixes.iter_mut().step_by(6) {
        *f = Fix::missing();
    }
    let dir = temp_dir("commands");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), mission::fixes_to_csv(&fixes)).unwrap();
    std::fs::write(dir.join("u.csv"), commands_csv(&u)).unwrap();
    let out = run_track(&dir, &["--commands", "u.csv"]);
    assert!(out.status.success(), "{}", texts(&out).1);

    let fixes = read_fixes(&dir);
    let o = oracle(std::slice::from_ref(&m), &fixes, effects, h);
    let w = worst_of(&dir, &o);
    assert!(w.iter().all(|w| *w <= REL), "{w:?}");

    // The controls: commands ignored, and a wrong input matrix.
    let ignored = oracle(
        std::slice::from_ref(&m),
        &fixes,
        vec![Vector4::zeros(); n + h],
        h,
    );
    let w = worst_of(&dir, &ignored);
    assert!(w.iter().all(|w| *w > 1e-2), "ignored commands: {w:?}");
    let euler = oracle(
        std::slice::from_ref(&m),
        &fixes,
        u.iter().map(|u| euler_effect(u, DT)).collect(),
        h,
    );
    let w = worst_of(&dir, &euler);
    assert!(w.iter().all(|w| *w > 1e-2), "wrong F: {w:?}");
    // And the binary without --commands is the ignored oracle.
    std::fs::remove_dir_all(dir.join("res")).unwrap();
    let out = run_track(&dir, &[]);
    assert!(out.status.success(), "{}", texts(&out).1);
    let w = worst_of(&dir, &ignored);
    assert!(w.iter().all(|w| *w <= REL), "without --commands: {w:?}");
}

/// Commands for the fixes only (`k = 1..n`): the filter and smoother carry them, the
/// forecast carries none (the library's forecast from the commanded filter's last
/// state); a file for the fixes and the forecast gives another forecast.
#[test]
fn commands_for_the_fixes_only_leave_the_forecast_without_commands() {
    let n = 30;
    let u = commands(n, 3);
    let effects: Vec<Vector4<f64>> = u.iter().map(|u| effect(u, DT)).collect();
    let inputs = ControlInputs::from_effects(effects.clone()).unwrap();
    let m = model();
    let fixes = simulate(
        &inputs.over(&m),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(4),
    )
    .unwrap()
    .fixes;
    let dir = temp_dir("commands-fixes-only");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), mission::fixes_to_csv(&fixes)).unwrap();
    std::fs::write(dir.join("u.csv"), commands_csv(&u)).unwrap();
    let out = run_track(&dir, &["--commands", "u.csv"]);
    assert!(out.status.success(), "{}", texts(&out).1);
    let fixes = read_fixes(&dir);
    let o = oracle(std::slice::from_ref(&m), &fixes, effects.clone(), 5);
    let w = worst_of(&dir, &o);
    assert!(w.iter().all(|w| *w <= REL), "{w:?}");
    // The control: a forecast with (large) commands is not this one.
    let mut more = effects;
    more.extend((0..5).map(|_| effect(&Vector2::new(3.0, -3.0), DT)));
    let w = worst_of(&dir, &oracle(std::slice::from_ref(&m), &fixes, more, 5));
    assert!(w[2] > 1e-2, "forecast with commands: {w:?}");
}

/// A timestamped log (`t,y1,y2`, intervals 0.5 to 2 s): each command is held over its
/// own interval, `b_k = F(D_k) u_k`, the forecast's at the nominal `dt`.
#[test]
fn timestamped_log_holds_each_command_over_its_interval() {
    let (n, h) = (30, 5);
    let times: Vec<f64> = (1..=n)
        .scan(0.0, |t, k| {
            *t += 0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0);
            Some(*t)
        })
        .collect();
    let u = commands(n + h, 5);
    let mut effects = Vec::new();
    let mut prev = 0.0;
    for (k, u) in u.iter().enumerate() {
        let d = if k < n { times[k] - prev } else { DT };
        if k < n {
            prev = times[k];
        }
        effects.push(effect(u, d));
    }
    let irregular = IrregularModel::new(
        ContinuousModel::viscous(G, Q).unwrap(),
        DT,
        track_core::position_observation().unwrap(),
        Matrix2::identity() * SIGMA * SIGMA,
    )
    .unwrap();
    let models = irregular.models_for_times(0.0, &times).unwrap();
    let inputs = ControlInputs::from_effects(effects.clone()).unwrap();
    let fixes = simulate(
        &inputs.over(models.as_slice()),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(6),
    )
    .unwrap()
    .fixes;
    let mut csv = "t,y1,y2\n".to_owned();
    for (t, f) in times.iter().zip(&fixes) {
        csv.push_str(&format!(
            "{t:?},{:?},{:?}\n",
            f.get(0).unwrap(),
            f.get(1).unwrap()
        ));
    }
    let dir = temp_dir("commands-timed");
    let toml = MODEL_TOML.replace("dt = 1.0", "dt = 1.0\nprior_time = 0.0");
    std::fs::write(dir.join("m.toml"), toml).unwrap();
    std::fs::write(dir.join("y.csv"), csv).unwrap();
    std::fs::write(dir.join("u.csv"), commands_csv(&u)).unwrap();
    let out = run_track(&dir, &["--commands", "u.csv"]);
    assert!(out.status.success(), "{}", texts(&out).1);
    let fixes = read_fixes(&dir);
    let o = oracle(&models, &fixes, effects, h);
    let w = worst_of(&dir, &o);
    assert!(w.iter().all(|w| *w <= REL), "{w:?}");
    // The control: each command held over the nominal 1 s instead of its interval.
    let nominal: Vec<Vector4<f64>> = u.iter().map(|u| effect(u, DT)).collect();
    let w = worst_of(&dir, &oracle(&models, &fixes, nominal, h));
    assert!(w[0] > 1e-3 && w[1] > 1e-3, "nominal intervals: {w:?}");
}

/// Runs `track --commands u.csv` on `MODEL_TOML` and three fixes with the given command
/// file; returns the one error line (exit 2, nothing written).
fn commands_error(model: &str, commands: &str) -> String {
    let dir = temp_dir("commands-bad");
    std::fs::write(dir.join("m.toml"), model).unwrap();
    std::fs::write(
        dir.join("y.csv"),
        "k,y1,y2\n1,1.0,2.0\n2,1.5,2.5\n3,2.0,3.0\n",
    )
    .unwrap();
    std::fs::write(dir.join("u.csv"), commands).unwrap();
    let out = bin(&dir)
        .args(log_args(
            "track",
            "m.toml",
            "y.csv",
            &["--commands", "u.csv", "--forecast", "2", "--out", "res"],
        ))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stdout.is_empty(), "{stdout}");
    assert!(!dir.join("res").exists(), "the output folder was created");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    lines[0].to_owned()
}

#[test]
fn bad_command_files_exit_2_naming_file_line_and_field() {
    let cases: [(&str, &str); 8] = [
        ("k,a1,a2\n1,0,0\n", "u.csv:1: field `u1`"),
        ("k,u1\n1,0\n", "u.csv:1: field `u2`"),
        (
            "k,u1,u2\n1,0,0\n3,0,0\n4,0,0\n",
            "u.csv:3: field `k`: no command for step 2",
        ),
        (
            "k,u1,u2\n1,0,0\n1,0,0\n",
            "u.csv:3: field `k`: step 1 repeats line 2",
        ),
        ("k,u1,u2\n1,0,0\n2,NaN,0\n3,0,0\n", "u.csv:3: field `u1`"),
        ("k,u1,u2\n1,0,0\n2,0,inf\n3,0,0\n", "u.csv:3: field `u2`"),
        (
            "k,u1,u2\n1,0,0\n2,0,0\n",
            "u.csv:3: field `k`: commands for steps 1..2",
        ),
        ("k,u1,u2\n0,0,0\n", "u.csv:2: field `k`: step 0"),
    ];
    for (text, want) in cases {
        let e = commands_error(MODEL_TOML, text);
        assert!(e.starts_with(&format!("error: {want}")), "{text:?}: {e}");
    }
    // The control: a good file of the same shape passes (exit 0).
    let dir = temp_dir("commands-good");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(
        dir.join("y.csv"),
        "k,y1,y2\n1,1.0,2.0\n2,1.5,2.5\n3,2.0,3.0\n",
    )
    .unwrap();
    std::fs::write(dir.join("u.csv"), "k,u1,u2\n1,0,0\n2,0.5,0\n3,0,0\n").unwrap();
    let out = bin(&dir)
        .args(log_args(
            "track",
            "m.toml",
            "y.csv",
            &["--commands", "u.csv", "--forecast", "2", "--out", "res"],
        ))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", texts(&out).1);
}

#[test]
fn commands_on_a_discrete_model_exit_2_naming_the_model_file() {
    let model = "[target]
prior_mean = [0.0, 0.0, 0.0, 0.0]
prior_cov = [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
[target.discrete]
transition = [[1.0, 0, 1.0, 0], [0, 1.0, 0, 1.0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
process_cov = [[0.1, 0, 0, 0], [0, 0.1, 0, 0], [0, 0, 0.1, 0], [0, 0, 0, 0.1]]
observation = [[1.0, 0, 0, 0], [0, 1.0, 0, 0]]
obs_cov = [[1.0, 0], [0, 1.0]]
";
    let e = commands_error(model, "k,u1,u2\n1,0,0\n2,0,0\n3,0,0\n");
    assert!(
        e.starts_with("error: m.toml: field `target.discrete`"),
        "{e}"
    );
}

/// `fit --commands`: the estimates are the library's fit with the same commands
/// (`MaximumLikelihood::with_accelerations`, the same code on the same numbers: equal to
/// JSON's rounding); the control, the fit without the commands, is another estimate.
#[test]
fn fit_with_commands_is_the_library_fit_with_accelerations() {
    use track_core::{FitSettings, FixTimes, MaximumLikelihood, ViscousParameters};
    let n = 200;
    let u = commands(n, 7);
    let truth =
        LinearGaussian::position_radar(&ContinuousModel::viscous(0.4, 1.5).unwrap(), DT, 2.0)
            .unwrap();
    let a = (1.0 - (-0.4f64 * DT).exp()) / 0.4;
    let p = (DT - a) / 0.4;
    let effects: Vec<Vector4<f64>> = u
        .iter()
        .map(|u| Vector4::new(p * u[0], p * u[1], a * u[0], a * u[1]))
        .collect();
    let inputs = ControlInputs::from_effects(effects).unwrap();
    let fixes = simulate(
        &inputs.over(&truth),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(8),
    )
    .unwrap()
    .fixes;
    let dir = temp_dir("commands-fit");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), mission::fixes_to_csv(&fixes)).unwrap();
    std::fs::write(dir.join("u.csv"), commands_csv(&u)).unwrap();
    let fit_cli = |extra: &[&str]| {
        let _ = std::fs::remove_dir_all(dir.join("res"));
        let mut args = extra.to_vec();
        args.extend_from_slice(&["--out", "res"]);
        let out = bin(&dir)
            .args(log_args("fit", "m.toml", "y.csv", &args))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", texts(&out).1);
        common::read_json(&dir.join("res/fit.json"))
    };
    let start = ViscousParameters {
        viscosity: G,
        accel_psd: Q,
        meas_std: SIGMA,
    };
    let fixes = read_fixes(&dir);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: DT })
        .unwrap()
        .with_accelerations(&u)
        .unwrap();
    let fit = ml.fit(&start, &FitSettings::default()).unwrap();
    let json = fit_cli(&["--commands", "u.csv"]);
    let names = ["viscosity", "accel_psd", "meas_std"];
    for (name, e) in names.iter().zip(fit.estimates()) {
        let read = json[name]["estimate"].as_f64().unwrap();
        assert!(
            common::json_close(read, e.estimate),
            "{name}: {read} vs {e:?}"
        );
    }
    // The control: without the commands the log is fitted as an unforced target.
    let json = fit_cli(&[]);
    let moved = names.iter().zip(fit.estimates()).any(|(name, e)| {
        let read = json[name]["estimate"].as_f64().unwrap();
        (read - e.estimate).abs() > 1e-3 * e.estimate
    });
    assert!(moved, "the fit without commands gave the same estimates");
}
