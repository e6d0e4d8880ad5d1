//! `track --commands U.csv` (issue 14, "drones are tracked with their commands"): the
//! files it writes against the library's batch filter, smoother and forecast with the
//! inputs `b_k = F_k u_k`, `F_k` computed here by hand from the model's closed form (not by
//! the code the binary runs); the control that ignores the commands, and one with a wrong
//! `F`, both differ. Bad command files exit 2 with one line naming the file, line and
//! field; so do the documented refusals (`--filter`, `--ukf-*`, `--drone-fixes`, a
//! range-bearing radar). `fit --commands` on regular and timestamped logs, and `sample
//! --commands`: its draws against the commanded RTS smoother and forecast within Monte
//! Carlo bounds, the same draws against the smoother without the commands far outside
//! them.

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
    effect_g(u, d, G)
}

/// [`effect`] at another viscosity `g > 0`.
fn effect_g(u: &Vector2<f64>, d: f64, g: f64) -> Vector4<f64> {
    let a = (1.0 - (-g * d).exp()) / g;
    let p = (d - a) / g;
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
    // The forecast's model: the one model, or `MODEL_TOML`'s nominal one after per-step
    // models.
    let nominal = if models.len() == 1 {
        models[0].clone()
    } else {
        model()
    };
    let last = filtered.last().unwrap();
    let forecast = if horizon == 0 {
        Vec::new()
    } else if inputs.len() > n {
        forecast_steps(&inputs.after(n, &nominal).unwrap(), n, last, horizon)
            .unwrap()
            .marginals()
            .to_vec()
    } else {
        forecast_steps(&&nominal, n, last, horizon)
            .unwrap()
            .marginals()
            .to_vec()
    };
    Oracle {
        filtered,
        smoothed,
        forecast,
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

/// Three fixes of a regular log.
const THREE_FIXES: &str = "k,y1,y2\n1,1.0,2.0\n2,1.5,2.5\n3,2.0,3.0\n";

/// Runs `track --commands u.csv` on `MODEL_TOML` and three fixes with the given command
/// file; returns the one error line (exit 2, nothing written).
fn commands_error(model: &str, commands: &str) -> String {
    exit_2_line(
        "track",
        model,
        THREE_FIXES,
        commands,
        &["--commands", "u.csv", "--forecast", "2"],
    )
}

/// Runs `cmd` with `extra` and `--out res` on the model `model`, the log `log` and the
/// command file `commands` (`m.toml`, `y.csv`, `u.csv` in a fresh folder); returns its
/// one error line, after checking the exit code 2, an empty stdout and that nothing was
/// written.
fn exit_2_line(cmd: &str, model: &str, log: &str, commands: &str, extra: &[&str]) -> String {
    let dir = temp_dir("commands-bad");
    std::fs::write(dir.join("m.toml"), model).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    std::fs::write(dir.join("u.csv"), commands).unwrap();
    let mut args = extra.to_vec();
    args.extend_from_slice(&["--out", "res"]);
    let out = bin(&dir)
        .args(log_args(cmd, "m.toml", "y.csv", &args))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{cmd} {extra:?}: {stdout}{stderr}"
    );
    assert!(stdout.is_empty(), "{stdout}");
    assert!(!dir.join("res").exists(), "the output folder was created");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    lines[0].to_owned()
}

/// Runs `cmd` like [`exit_2_line`] and requires success (the negative control of a
/// refusal: the same files without the refused option).
fn succeeds(cmd: &str, model: &str, log: &str, commands: &str, extra: &[&str]) {
    let dir = temp_dir("commands-good");
    std::fs::write(dir.join("m.toml"), model).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    std::fs::write(dir.join("u.csv"), commands).unwrap();
    let mut args = extra.to_vec();
    args.extend_from_slice(&["--out", "res"]);
    let out = bin(&dir)
        .args(log_args(cmd, "m.toml", "y.csv", &args))
        .output()
        .unwrap();
    assert!(out.status.success(), "{cmd} {extra:?}: {:?}", texts(&out));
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

/// A range-bearing radar model (for the refusals) and three of its fixes.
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
const RADAR_FIXES: &str = "k,range,bearing\n1,1500.0,2.98\n2,1480.0,2.97\n3,1460.0,2.96\n";
const THREE_COMMANDS: &str = "k,u1,u2\n1,0,0\n2,0.5,0\n3,0,0\n";

/// The documented refusals of `track --commands` (docs/cli.md: "The Kalman filter of the
/// Cartesian radar only (not with `--filter`, `--ukf-*` or `--drone-fixes`, exit 2)"),
/// each one line naming `--commands` and what to leave out; a range-bearing radar too.
/// Controls: the same files without the refused option succeed.
#[test]
fn track_commands_refusals_exit_2_naming_the_option() {
    let c = ["--commands", "u.csv"];
    for (extra, names) in [
        (vec!["--filter", "ukf"], "--filter"),
        (vec!["--filter", "ekf"], "--filter"),
        (vec!["--ukf-alpha", "0.5"], "--ukf-*"),
        (vec!["--drone-fixes", "f.csv"], "--drone-fixes"),
    ] {
        let mut args = c.to_vec();
        args.extend_from_slice(&extra);
        let e = exit_2_line("track", MODEL_TOML, THREE_FIXES, THREE_COMMANDS, &args);
        assert!(
            e.starts_with("error: invalid value for --commands: ") && e.contains(names),
            "{extra:?}: {e}"
        );
    }
    let e = exit_2_line("track", RADAR_TOML, RADAR_FIXES, THREE_COMMANDS, &c);
    assert!(
        e.starts_with("error: invalid value for --commands: ") && e.contains("range-bearing"),
        "{e}"
    );
    // The controls: commands alone, and the options alone.
    succeeds("track", MODEL_TOML, THREE_FIXES, THREE_COMMANDS, &c);
    succeeds(
        "track",
        MODEL_TOML,
        THREE_FIXES,
        THREE_COMMANDS,
        &["--filter", "ukf"],
    );
    succeeds("track", RADAR_TOML, RADAR_FIXES, THREE_COMMANDS, &[]);
}

/// The command-file errors docs/cli.md lists that the test above does not cover: a row
/// without three values, a `k` that is not a number, a step out of order, one past
/// `n + H`, a value that is not a number, one beyond ±1e9, a row count between `n` and
/// `n + H`, an extra header column, an empty file. Each: exit 2, one line naming `u.csv`,
/// the line and the field (the file alone when it is empty). Control: `n + H` rows pass.
#[test]
fn more_bad_command_files_exit_2_naming_file_line_and_field() {
    let cases: [(&str, &str); 9] = [
        (
            "k,u1,u2\n1,0,0\n2,0\n3,0,0\n",
            "u.csv:3: field `k`: 2 values: expected 3",
        ),
        (
            "k,u1,u2\nx,0,0\n",
            "u.csv:2: field `k`: `x` is not a step number",
        ),
        (
            "k,u1,u2\n1,0,0\n2,0,0\n1,0,0\n",
            "u.csv:4: field `k`: step 1 is out of order",
        ),
        (
            "k,u1,u2\n1,0,0\n2,0,0\n3,0,0\n4,0,0\n5,0,0\n6,0,0\n",
            "u.csv:7: field `k`: step 6 is past the last one a command applies to: 3 fixes \
             and a forecast of 2 steps (5)",
        ),
        (
            "k,u1,u2\n1,0,abc\n",
            "u.csv:2: field `u2`: `abc` is not a number",
        ),
        (
            "k,u1,u2\n1,0,0\n2,2e9,0\n",
            "u.csv:3: field `u1`: 2e9: a command must be finite and within ±1e9",
        ),
        (
            "k,u1,u2\n1,0,0\n2,0,0\n3,0,0\n4,0,0\n",
            "u.csv:5: field `k`: commands for steps 1..4: expected one per fix (1..3), or for \
             the fixes and the forecast (1..5)",
        ),
        (
            "k,u1,u2,u3\n1,0,0,0\n",
            "u.csv:1: field `header`: the header is `k,u1,u2,u3`",
        ),
        ("# no commands\n\n", "u.csv: empty file"),
    ];
    for (text, want) in cases {
        let e = commands_error(MODEL_TOML, text);
        assert!(e.starts_with(&format!("error: {want}")), "{text:?}: {e}");
    }
    succeeds(
        "track",
        MODEL_TOML,
        THREE_FIXES,
        "k,u1,u2\n1,0,0\n2,0,0\n3,0,0\n4,1e9,-1e9\n5,0,0\n",
        &["--commands", "u.csv", "--forecast", "2"],
    );
}

/// `fit --commands` on a timestamped log (`t,y1,y2`, intervals 0.5 to 2 s): each command
/// is held over its own interval. Oracles: (1) the library's fit of the same problem
/// (`FixTimes::Timestamped` with `with_accelerations`, the same code: equal to JSON's
/// rounding); (2) independent of the fit's code, the log-likelihood recomputed by the
/// batch filter over `IrregularModel::models_for_times` with `F_k` by hand (closed form,
/// each command over its interval `D_k`) equals `fit.json`'s `loglik` at the estimates
/// and at the start, and is lower 1% away from the estimates in each parameter (a
/// maximum). Controls: the commands held over the nominal 1 s give another
/// log-likelihood, and the fit without them other estimates.
#[test]
fn fit_with_commands_on_a_timestamped_log_holds_each_command_over_its_interval() {
    use track_core::{FitSettings, FixTimes, MaximumLikelihood, ViscousParameters};
    let n = 150;
    let (g, q, sigma) = (0.4, 1.5, 2.0);
    let times: Vec<f64> = (1..=n)
        .scan(0.0, |t, k| {
            *t += 0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0);
            Some(*t)
        })
        .collect();
    let intervals: Vec<f64> = times
        .iter()
        .scan(0.0, |prev, &t| {
            let d = t - *prev;
            *prev = t;
            Some(d)
        })
        .collect();
    let u = commands(n, 21);
    // The exact per-interval models under (g, q, σ) and the inputs of the commands, each
    // held over its interval (or over the nominal 1 s).
    let setup = |g: f64, q: f64, s: f64, nominal: bool| {
        let irregular = IrregularModel::new(
            ContinuousModel::viscous(g, q).unwrap(),
            DT,
            track_core::position_observation().unwrap(),
            Matrix2::identity() * s * s,
        )
        .unwrap();
        let models = irregular.models_for_times(0.0, &times).unwrap();
        let effects: Vec<Vector4<f64>> = u
            .iter()
            .zip(&intervals)
            .map(|(u, &d)| effect_g(u, if nominal { DT } else { d }, g))
            .collect();
        (models, ControlInputs::from_effects(effects).unwrap())
    };
    // The log-likelihood of the fixes: the batch filter over them.
    let loglik = |fixes: &[Fix<f64, 2>], g: f64, q: f64, s: f64, nominal: bool| {
        let (models, inputs) = setup(g, q, s, nominal);
        let mut out = FilterOutput::default();
        filter_steps(
            &inputs.over(models.as_slice()),
            CovarianceUpdate::Joseph,
            &prior(),
            fixes,
            &mut out,
        )
        .unwrap();
        out.log_likelihood
    };
    let (models, inputs) = setup(g, q, sigma, false);
    let fixes = simulate(
        &inputs.over(models.as_slice()),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(22),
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
    let dir = temp_dir("commands-fit-timed");
    let toml = MODEL_TOML.replace("dt = 1.0", "dt = 1.0\nprior_time = 0.0");
    std::fs::write(dir.join("m.toml"), &toml).unwrap();
    std::fs::write(dir.join("y.csv"), csv).unwrap();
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
    let json = fit_cli(&["--commands", "u.csv"]);
    assert_eq!(json["timestamped"], true);
    let fixes = read_fixes(&dir);
    // (1) The library's fit.
    let start = ViscousParameters {
        viscosity: G,
        accel_psd: Q,
        meas_std: SIGMA,
    };
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &prior,
        FixTimes::Timestamped {
            t0: 0.0,
            times: &times,
        },
    )
    .unwrap()
    .with_accelerations(&u)
    .unwrap();
    let fit = ml.fit(&start, &FitSettings::default()).unwrap();
    let names = ["viscosity", "accel_psd", "meas_std"];
    let est: Vec<f64> = names
        .iter()
        .map(|name| json[name]["estimate"].as_f64().unwrap())
        .collect();
    for ((name, e), read) in names.iter().zip(fit.estimates()).zip(&est) {
        assert!(
            common::json_close(*read, e.estimate),
            "{name}: {read} vs {e:?}"
        );
    }
    // (2) The independent log-likelihood, at the estimates and at the start.
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    let at_fit = loglik(&fixes, est[0], est[1], est[2], false);
    let read = json["loglik"].as_f64().unwrap();
    assert!(rel(at_fit, read) <= REL, "loglik {read} vs {at_fit}");
    let at_start = loglik(&fixes, G, Q, SIGMA, false);
    let read_start = json["start_loglik"].as_f64().unwrap();
    assert!(
        rel(at_start, read_start) <= REL,
        "start {read_start} vs {at_start}"
    );
    for i in 0..3 {
        for f in [0.99, 1.01] {
            let mut p = est.clone();
            p[i] *= f;
            let moved = loglik(&fixes, p[0], p[1], p[2], false);
            assert!(moved < at_fit, "{} x {f}: {moved} >= {at_fit}", names[i]);
        }
    }
    // The controls: the nominal hold time, and no commands.
    let nominal = loglik(&fixes, est[0], est[1], est[2], true);
    assert!(
        (nominal - read).abs() > 1.0,
        "nominal hold: {nominal} vs {read}"
    );
    let json = fit_cli(&[]);
    let moved = names.iter().zip(&est).any(|(name, e)| {
        let read = json[name]["estimate"].as_f64().unwrap();
        (read - e).abs() > 1e-3 * e
    });
    assert!(moved, "the fit without commands gave the same estimates");
}

/// Bonferroni bound of the sampler-vs-smoother comparisons below: at most 200
/// comparisons per test at a family-wise level of about 1.4e-3 (two-sided 6.8e-6 each).
const Z: f64 = common::tolerance::Z_BONFERRONI;

/// A regular log of `n` fixes of the target with `effects`, simulated by `m` (seeded,
/// every 7th fix lost), in a fresh folder with `model_toml` as `m.toml` and `u` as
/// `u.csv`.
fn commanded_log(
    name: &str,
    model_toml: &str,
    m: &LinearGaussian<f64, 4, 2>,
    effects: &[Vector4<f64>],
    u: &[Vector2<f64>],
    n: usize,
    seed: u64,
) -> common::TestDir {
    let inputs = ControlInputs::from_effects(effects.to_vec()).unwrap();
    let mut fixes = simulate(
        &inputs.over(m),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(seed),
    )
    .unwrap()
    .fixes;
    for f in fixes.iter_mut().skip(3).step_by(7) {
        *f = Fix::missing();
    }
    let dir = temp_dir(name);
    std::fs::write(dir.join("m.toml"), model_toml).unwrap();
    std::fs::write(dir.join("y.csv"), mission::fixes_to_csv(&fixes)).unwrap();
    std::fs::write(dir.join("u.csv"), commands_csv(u)).unwrap();
    dir
}

fn run_sample(dir: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = extra.to_vec();
    args.extend_from_slice(&["--out", "res"]);
    bin(dir)
        .args(log_args("sample", "m.toml", "y.csv", &args))
        .output()
        .unwrap()
}

/// The exact posterior marginals `x_{0..n}` (the RTS smoother) and the exact predictive
/// `x_{n+1..n+H}` (the forecast) with `effects`, and the filter's log-likelihood.
fn exact(
    m: &LinearGaussian<f64, 4, 2>,
    fixes: &[Fix<f64, 2>],
    effects: Vec<Vector4<f64>>,
    h: usize,
) -> (Vec<Gaussian<f64, 4>>, f64) {
    let o = oracle(std::slice::from_ref(m), fixes, effects, h);
    let states = o
        .smoothed
        .states
        .iter()
        .chain(&o.forecast)
        .cloned()
        .collect();
    (states, o.filtered.log_likelihood)
}

/// `sample --commands` (FFBS, commands for the fixes and the forecast): the draws are
/// those of the commanded posterior. FFBS draws each sweep exactly and independently of
/// the last (the forecast propagates each draw with fresh noise), so the effective sample
/// size is the number of draws, 4 x 1000, by theory: every state's mean within
/// `Z sqrt(P_ii / 4000)` of the commanded RTS smoother's (forecast's for `k > n`), its sd
/// within `Z / sqrt(8000)` relative; 24 rows x 4 x 2 = 192 comparisons. `summary.json`'s
/// `loglik` is the commanded filter's. Power: the same draws against the smoother without
/// the commands are off by more than 20 Z standard errors (the commands, about 1 m/s²
/// on each axis, move the velocities by metres per second), and against a wrong `F`
/// (`[0; D I]`) by more than Z.
#[test]
fn sample_with_commands_draws_from_the_commanded_smoother_and_forecast() {
    let (n, h) = (20, 3);
    let u: Vec<Vector2<f64>> = commands(n + h, 11)
        .iter()
        .map(|v| v * 0.5 + Vector2::new(1.0, -0.8))
        .collect();
    let effects: Vec<Vector4<f64>> = u.iter().map(|u| effect(u, DT)).collect();
    let m = model();
    let dir = commanded_log("sample-commands", MODEL_TOML, &m, &effects, &u, n, 12);
    let out = run_sample(
        &dir,
        &[
            "--commands",
            "u.csv",
            "--sampler",
            "ffbs",
            "--chains",
            "4",
            "--warmup",
            "10",
            "--draws",
            "1000",
            "--seed",
            "3",
            "--forecast",
            "3",
        ],
    );
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.starts_with("sample (ffbs)"), "{stdout}");
    let fixes = read_fixes(&dir);
    let (_, rows) = read_csv(&dir.join("res/posterior.csv"));
    assert_eq!(rows.len(), n + 1 + h);
    let draws = Some(4000.0);
    let (expected, loglik) = exact(&m, &fixes, effects, h);
    let (zm, zs) = common::posterior_z_scores(&rows, &expected, draws);
    assert!(zm <= Z && zs <= Z, "mean z {zm}, sd z {zs}");
    let summary = common::read_json(&dir.join("res/summary.json"));
    let read = summary["loglik"].as_f64().unwrap();
    assert!(
        (read - loglik).abs() <= REL * loglik.abs(),
        "{read} vs {loglik}"
    );
    // The controls: the commands ignored, and a wrong F.
    let (ignored, loglik0) = exact(&m, &fixes, vec![Vector4::zeros(); n + h], h);
    let (zm0, _) = common::posterior_z_scores(&rows, &ignored, draws);
    assert!(zm0 > 20.0 * Z, "ignored commands: mean z {zm0}");
    assert!((read - loglik0).abs() > 1.0, "{read} vs {loglik0}");
    let euler: Vec<Vector4<f64>> = u.iter().map(|u| euler_effect(u, DT)).collect();
    let (zm1, _) = common::posterior_z_scores(&rows, &exact(&m, &fixes, euler, h).0, draws);
    assert!(zm1 > Z, "wrong F: mean z {zm1}");
    eprintln!("mean z {zm:.2}, sd z {zs:.2}; controls: ignored {zm0:.0}, wrong F {zm1:.1}");
}

/// `sample --sampler single-site --commands` with commands for the fixes only: the
/// posterior is the commanded smoother's and the predictive carries no command (as `track
/// --commands`'s forecast). The single-site chain is autocorrelated: the bounds use each
/// component's bulk ESS as `sample` writes it (Vehtari et al. 2021; at least 100).
/// Controls: the smoother without the commands, and a predictive with commands, are more
/// than 5 Z outside the bounds.
#[test]
fn sample_single_site_with_commands_for_the_fixes_only_has_an_uncommanded_predictive() {
    let (n, h) = (15, 2);
    let u: Vec<Vector2<f64>> = commands(n, 13)
        .iter()
        .map(|v| v * 0.5 + Vector2::new(-1.0, 1.0))
        .collect();
    let effects: Vec<Vector4<f64>> = u.iter().map(|u| effect(u, DT)).collect();
    // More process noise and a sharper radar than `MODEL_TOML`'s: neighbouring states
    // are then less correlated, which the single-site sampler needs to mix.
    let m = LinearGaussian::position_radar(&ContinuousModel::viscous(G, 5.0).unwrap(), DT, 1.0)
        .unwrap();
    let toml = MODEL_TOML
        .replace("accel_psd = 0.5", "accel_psd = 5.0")
        .replace("meas_std = 4.0", "meas_std = 1.0");
    let dir = commanded_log("sample-commands-ss", &toml, &m, &effects, &u, n, 14);
    let out = run_sample(
        &dir,
        &[
            "--commands",
            "u.csv",
            "--sampler",
            "single-site",
            "--chains",
            "4",
            "--warmup",
            "200",
            "--draws",
            "2000",
            "--thin",
            "5",
            "--seed",
            "4",
            "--forecast",
            "2",
        ],
    );
    assert!(out.status.success(), "{}", texts(&out).1);
    let fixes = read_fixes(&dir);
    let (_, rows) = read_csv(&dir.join("res/posterior.csv"));
    let (expected, _) = exact(&m, &fixes, effects.clone(), h);
    let (zm, zs) = common::posterior_z_scores(&rows, &expected, None);
    assert!(zm <= Z && zs <= Z, "mean z {zm}, sd z {zs}");
    let (ignored, _) = exact(&m, &fixes, vec![Vector4::zeros(); n], h);
    let (zm0, _) = common::posterior_z_scores(&rows, &ignored, None);
    assert!(zm0 > 5.0 * Z, "ignored commands: mean z {zm0}");
    let mut more = effects;
    more.extend((0..h).map(|_| effect(&Vector2::new(3.0, -3.0), DT)));
    let (with_forecast, _) = exact(&m, &fixes, more, h);
    let (zm1, _) = common::posterior_z_scores(&rows[n + 1..], &with_forecast[n + 1..], None);
    assert!(zm1 > 10.0 * Z, "forecast with commands: mean z {zm1}");
    eprintln!("mean z {zm:.2}, sd z {zs:.2}; controls: ignored {zm0:.0}, forecast {zm1:.0}");
}

/// `sample --learn-noise --commands`: the noise sampler learns `q` of the commanded
/// target. The commands (uniform in ±2 m/s² per axis and step) are a velocity variance
/// of about 1.2 m²/s² per step, more than twice the process noise's `q dt = 0.5`: with
/// them the 95% interval of `q` covers the truth 0.5; without them the commands are
/// taken for process noise and the interval lies above it (the control).
#[test]
fn sample_learn_noise_with_commands_learns_q_of_the_commanded_target() {
    let n = 80;
    let u = commands(n, 15);
    let effects: Vec<Vector4<f64>> = u.iter().map(|u| effect(u, DT)).collect();
    let m =
        LinearGaussian::position_radar(&ContinuousModel::viscous(G, Q).unwrap(), DT, 0.5).unwrap();
    let toml = MODEL_TOML.replace("meas_std = 4.0", "meas_std = 0.5");
    let dir = commanded_log("sample-commands-noise", &toml, &m, &effects, &u, n, 16);
    let q_interval = |extra: &[&str]| {
        let _ = std::fs::remove_dir_all(dir.join("res"));
        let mut args = vec![
            "--learn-noise",
            "--chains",
            "2",
            "--warmup",
            "200",
            "--draws",
            "500",
            "--seed",
            "6",
            "--forecast",
            "0",
        ];
        args.extend_from_slice(extra);
        let out = run_sample(&dir, &args);
        assert!(out.status.success(), "{}", texts(&out).1);
        let s = common::read_json(&dir.join("res/summary.json"));
        let q = &s["noise"]["q"];
        (q["q025"].as_f64().unwrap(), q["q975"].as_f64().unwrap())
    };
    let (lo, hi) = q_interval(&["--commands", "u.csv"]);
    assert!(lo <= Q && Q <= hi, "with commands: [{lo}, {hi}]");
    let (lo0, hi0) = q_interval(&[]);
    assert!(lo0 > Q, "without commands: [{lo0}, {hi0}]");
    eprintln!("q with commands [{lo:.3}, {hi:.3}], without [{lo0:.3}, {hi0:.3}]");
}

/// `sample --commands` reads `U.csv` as `track --commands` does (the same parser): a
/// missing column, a non-finite command and a wrong row count exit 2 with one line
/// naming `u.csv`, the line and the field; a `[target.discrete]` model names `m.toml`'s
/// `target.discrete`. The refusals: particle Gibbs, a range-bearing radar (its only
/// sampler is pgas) and `--drone-fixes`, each one line naming `--commands`. Control: the
/// good file passes with both linear samplers.
#[test]
fn sample_commands_bad_input_and_refusals_exit_2() {
    let quick = [
        "--commands",
        "u.csv",
        "--chains",
        "1",
        "--warmup",
        "5",
        "--draws",
        "100",
        "--forecast",
        "2",
    ];
    let cases: [(&str, &str); 5] = [
        ("k,u1\n1,0\n2,0\n3,0\n", "u.csv:1: field `u2`"),
        ("k,u1,u2\n1,0,0\n2,NaN,0\n3,0,0\n", "u.csv:3: field `u1`"),
        ("k,u1,u2\n1,0,0\n2,0,-inf\n3,0,0\n", "u.csv:3: field `u2`"),
        (
            "k,u1,u2\n1,0,0\n2,0,0\n",
            "u.csv:3: field `k`: commands for steps 1..2: expected one per fix (1..3)",
        ),
        (
            "k,u1,u2\n1,0,0\n2,0,0\n3,0,0\n4,0,0\n",
            "u.csv:5: field `k`: commands for steps 1..4",
        ),
    ];
    for (text, want) in cases {
        let e = exit_2_line("sample", MODEL_TOML, THREE_FIXES, text, &quick);
        assert!(e.starts_with(&format!("error: {want}")), "{text:?}: {e}");
    }
    let discrete = "[target]
prior_mean = [0.0, 0.0, 0.0, 0.0]
prior_cov = [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
[target.discrete]
transition = [[1.0, 0, 1.0, 0], [0, 1.0, 0, 1.0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
process_cov = [[0.1, 0, 0, 0], [0, 0.1, 0, 0], [0, 0, 0.1, 0], [0, 0, 0, 0.1]]
observation = [[1.0, 0, 0, 0], [0, 1.0, 0, 0]]
obs_cov = [[1.0, 0], [0, 1.0]]
";
    let e = exit_2_line("sample", discrete, THREE_FIXES, THREE_COMMANDS, &quick);
    assert!(
        e.starts_with("error: m.toml: field `target.discrete`"),
        "{e}"
    );
    let refused = |model: &str, log: &str, extra: &[&str], names: &[&str]| {
        let mut args = quick.to_vec();
        args.extend_from_slice(extra);
        let e = exit_2_line("sample", model, log, THREE_COMMANDS, &args);
        assert!(
            e.starts_with("error: invalid value for --commands: ")
                && names.iter().all(|w| e.contains(w)),
            "{extra:?}: {e}"
        );
    };
    refused(
        MODEL_TOML,
        THREE_FIXES,
        &["--sampler", "pgas"],
        &["pgas", "ffbs"],
    );
    refused(RADAR_TOML, RADAR_FIXES, &[], &["range-bearing"]);
    refused(
        RADAR_TOML,
        RADAR_FIXES,
        &["--sampler", "pgas"],
        &["range-bearing"],
    );
    refused(
        MODEL_TOML,
        THREE_FIXES,
        &["--drone-fixes", "f.csv"],
        &["--drone-fixes"],
    );
    for sampler in ["ffbs", "single-site"] {
        let mut args = quick.to_vec();
        args.extend_from_slice(&["--sampler", sampler]);
        succeeds("sample", MODEL_TOML, THREE_FIXES, THREE_COMMANDS, &args);
    }
}

/// `sample --commands` on a timestamped log (`t,y1,y2`, intervals 0.5 to 2 s): each
/// command is held over its own interval in the sampler's network too. FFBS, 4 x 500
/// independent draws (ESS 2000 by theory): every state within the bounds of the
/// commanded per-interval smoother; 13 x 4 x 2 = 104 comparisons. Control: each command
/// held over the nominal 1 s instead is more than 5 Z outside them.
#[test]
fn sample_with_commands_on_a_timestamped_log_holds_each_command_over_its_interval() {
    let n = 12;
    let times: Vec<f64> = (1..=n)
        .scan(0.0, |t, k| {
            *t += 0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0);
            Some(*t)
        })
        .collect();
    let u: Vec<Vector2<f64>> = commands(n, 17)
        .iter()
        .map(|v| v * 0.5 + Vector2::new(1.5, -1.0))
        .collect();
    let mut prev = 0.0;
    let (mut held, mut nominal) = (Vec::new(), Vec::new());
    for (t, u) in times.iter().zip(&u) {
        held.push(effect(u, t - prev));
        nominal.push(effect(u, DT));
        prev = *t;
    }
    let irregular = IrregularModel::new(
        ContinuousModel::viscous(G, Q).unwrap(),
        DT,
        track_core::position_observation().unwrap(),
        Matrix2::identity() * SIGMA * SIGMA,
    )
    .unwrap();
    let models = irregular.models_for_times(0.0, &times).unwrap();
    let inputs = ControlInputs::from_effects(held.clone()).unwrap();
    let fixes = simulate(
        &inputs.over(models.as_slice()),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(18),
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
    let dir = temp_dir("sample-commands-timed");
    let toml = MODEL_TOML.replace("dt = 1.0", "dt = 1.0\nprior_time = 0.0");
    std::fs::write(dir.join("m.toml"), toml).unwrap();
    std::fs::write(dir.join("y.csv"), csv).unwrap();
    std::fs::write(dir.join("u.csv"), commands_csv(&u)).unwrap();
    let out = run_sample(
        &dir,
        &[
            "--commands",
            "u.csv",
            "--chains",
            "4",
            "--warmup",
            "10",
            "--draws",
            "500",
            "--seed",
            "8",
            "--forecast",
            "0",
        ],
    );
    assert!(out.status.success(), "{}", texts(&out).1);
    let fixes = read_fixes(&dir);
    let (_, rows) = read_csv(&dir.join("res/posterior.csv"));
    let smoothed = |effects: Vec<Vector4<f64>>| oracle(&models, &fixes, effects, 0).smoothed.states;
    let draws = Some(2000.0);
    let (zm, zs) = common::posterior_z_scores(&rows, &smoothed(held), draws);
    assert!(zm <= Z && zs <= Z, "mean z {zm}, sd z {zs}");
    let (zm0, _) = common::posterior_z_scores(&rows, &smoothed(nominal), draws);
    assert!(zm0 > 5.0 * Z, "nominal hold: mean z {zm0}");
    eprintln!("mean z {zm:.2}, sd z {zs:.2}; control {zm0:.0}");
}
