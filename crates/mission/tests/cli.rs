//! End-to-end tests: the `swarm-mission` binary on small inputs, checked against the
//! libraries' results (the oracle), not only for the files' existence.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::{COMMAND_BOUND, EXACT, JSON, PATH, Z_BONFERRONI};
use common::{
    MODEL_TOML, SMALL_SCENARIO, bin, check_svg, json_close, log_args, read_csv, read_json,
    temp_dir, texts, write_inputs,
};
use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{
    ContinuousModel, CovarianceUpdate, FilterOutput, Fix, Gaussian, IrregularModel, KalmanFilter,
    LinearGaussian, Smoothed, filter_steps, forecast_steps, position_observation, smooth_steps,
};

/// The model of `MODEL_TOML`, built directly with track-core.
fn oracle_model() -> (
    LinearGaussian<f64, 4, 2>,
    ContinuousModel<f64, 4>,
    Gaussian<f64, 4>,
) {
    let cont = ContinuousModel::viscous(0.1, 0.5).unwrap();
    let model = LinearGaussian::from_continuous(
        &cont,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 4.0, 4.0)),
    )
    .unwrap();
    (model, cont, prior)
}

fn oracle_fixes() -> Vec<Fix<f64, 2>> {
    let f = |a: f64, b: f64| Fix::full(Vector2::new(a, b));
    vec![
        f(2.1, 0.7),
        f(4.5, 2.2),
        f(5.9, 2.8),
        Fix::partial([Some(8.4), None]),
        f(10.2, 5.1),
        Fix::missing(),
        f(14.9, 6.6),
        f(16.1, 8.3),
    ]
}

fn assert_rows_equal(rows: &[Vec<f64>], expected: &[(usize, Gaussian<f64, 4>)], what: &str) {
    assert_eq!(rows.len(), expected.len(), "{what}: row count");
    for (row, (k, g)) in rows.iter().zip(expected) {
        assert_eq!(row[0], *k as f64, "{what}: k");
        for i in 0..4 {
            assert!(
                (row[1 + i] - g.mean[i]).abs() <= EXACT,
                "{what} k={k} m{}",
                i + 1
            );
            for j in 0..4 {
                let v = row[5 + 4 * i + j];
                assert!(
                    (v - g.cov[(i, j)]).abs() <= EXACT,
                    "{what} k={k} P{}{}",
                    i + 1,
                    j + 1
                );
            }
        }
    }
}

#[test]
fn track_csvs_equal_the_kalman_filter_smoother_and_forecast_of_track_core() {
    let dir = temp_dir("track");
    write_inputs(&dir);
    bin(&dir)
        .args(log_args(
            "track",
            "m.toml",
            "y.csv",
            &["--forecast", "3", "--out", "res"],
        ))
        .assert()
        .success();
    let (model, _, prior) = oracle_model();
    let kf = KalmanFilter::new(&model);
    let out = kf.filter(&prior, &oracle_fixes()).unwrap();
    let sm = kf.smooth(&out).unwrap();
    let fc = kf.forecast_after(&out, 3).unwrap();

    let (header, rows) = read_csv(&dir.join("res/filtered.csv"));
    let mut expected_header = vec!["k".to_owned()];
    expected_header.extend((1..=4).map(|i| format!("m{i}")));
    for i in 1..=4 {
        expected_header.extend((1..=4).map(|j| format!("P{i}{j}")));
    }
    assert_eq!(header, expected_header);
    let exp: Vec<_> = out
        .filtered
        .iter()
        .enumerate()
        .map(|(i, g)| (i + 1, *g))
        .collect();
    assert_rows_equal(&rows, &exp, "filtered");
    let (_, rows) = read_csv(&dir.join("res/smoothed.csv"));
    let exp: Vec<_> = sm.states.iter().enumerate().map(|(k, g)| (k, *g)).collect();
    assert_rows_equal(&rows, &exp, "smoothed");
    let (_, rows) = read_csv(&dir.join("res/forecast.csv"));
    let exp: Vec<_> = fc
        .marginals()
        .iter()
        .enumerate()
        .map(|(h, g)| (9 + h, *g))
        .collect();
    assert_rows_equal(&rows, &exp, "forecast");

    let summary: serde_json::Value = read_json(&dir.join("res/summary.json"));
    assert!(json_close(
        summary["loglik"].as_f64().unwrap(),
        out.log_likelihood
    ));
    for i in 0..4 {
        for j in 0..4 {
            assert!(json_close(
                summary["transition"][i][j].as_f64().unwrap(),
                model.transition()[(i, j)]
            ));
            assert!(json_close(
                summary["process_cov"][i][j].as_f64().unwrap(),
                model.process_cov()[(i, j)]
            ));
        }
    }
}

#[test]
fn track_of_a_timestamped_log_discretises_every_interval() {
    let dir = temp_dir("track-t");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(
        dir.join("y.csv"),
        "t,y1,y2\n0.5,1.0,0.4\n1.0,2.3,1.1\n2.7,5.2,\n3.0,6.1,3.0\n",
    )
    .unwrap();
    bin(&dir)
        .args(log_args(
            "track",
            "m.toml",
            "y.csv",
            &["--forecast", "2", "--out", "res"],
        ))
        .assert()
        .success();
    let (model, cont, prior) = oracle_model();
    let irregular = IrregularModel::new(cont, 1.0, *model.observation(), *model.obs_cov()).unwrap();
    // The prior sits one nominal interval before the first fix.
    let models = irregular
        .models_for_times(-0.5, &[0.5, 1.0, 2.7, 3.0])
        .unwrap();
    let fixes = vec![
        Fix::full(Vector2::new(1.0, 0.4)),
        Fix::full(Vector2::new(2.3, 1.1)),
        Fix::partial([Some(5.2), None]),
        Fix::full(Vector2::new(6.1, 3.0)),
    ];
    let mut out = FilterOutput::with_capacity(4);
    let steps = models.as_slice();
    filter_steps(&steps, CovarianceUpdate::Joseph, &prior, &fixes, &mut out).unwrap();
    let mut sm = Smoothed::with_capacity(4);
    smooth_steps(&steps, &out, &mut sm).unwrap();
    let fc = forecast_steps(&&model, 4, out.last().unwrap(), 2).unwrap();

    let (header, rows) = read_csv(&dir.join("res/filtered.csv"));
    assert_eq!(header.last().unwrap(), "t");
    let exp: Vec<_> = out
        .filtered
        .iter()
        .enumerate()
        .map(|(i, g)| (i + 1, *g))
        .collect();
    assert_rows_equal(&rows, &exp, "filtered");
    assert_eq!(
        rows.iter().map(|r| r[21]).collect::<Vec<_>>(),
        vec![0.5, 1.0, 2.7, 3.0]
    );
    let (_, rows) = read_csv(&dir.join("res/smoothed.csv"));
    let exp: Vec<_> = sm.states.iter().enumerate().map(|(k, g)| (k, *g)).collect();
    assert_rows_equal(&rows, &exp, "smoothed");
    let (_, rows) = read_csv(&dir.join("res/forecast.csv"));
    let exp: Vec<_> = fc
        .marginals()
        .iter()
        .enumerate()
        .map(|(h, g)| (5 + h, *g))
        .collect();
    assert_rows_equal(&rows, &exp, "forecast");
    assert_eq!(
        rows.iter().map(|r| r[21]).collect::<Vec<_>>(),
        vec![4.0, 5.0]
    );
}

#[test]
fn sample_agrees_with_track_within_its_monte_carlo_error() {
    let dir = temp_dir("sample");
    write_inputs(&dir);
    bin(&dir)
        .args(log_args(
            "track",
            "m.toml",
            "y.csv",
            &["--forecast", "3", "--out", "kf"],
        ))
        .assert()
        .success();
    bin(&dir)
        .args(log_args(
            "sample",
            "m.toml",
            "y.csv",
            &[
                "--sampler",
                "ffbs",
                "--chains",
                "4",
                "--warmup",
                "20",
                "--draws",
                "1000",
                "--seed",
                "11",
                "--forecast",
                "3",
                "--out",
                "mc",
            ],
        ))
        .assert()
        .success();
    let (header, post) = read_csv(&dir.join("mc/posterior.csv"));
    assert_eq!(header.len(), 17);
    assert_eq!(&header[..2], &["k".to_owned(), "mean1".to_owned()]);
    assert_eq!(header[16], "ess4");
    let (_, smooth) = read_csv(&dir.join("kf/smoothed.csv"));
    let (_, fc) = read_csv(&dir.join("kf/forecast.csv"));
    let exact: Vec<&Vec<f64>> = smooth.iter().chain(fc.iter()).collect();
    assert_eq!(post.len(), 12, "k = 0..n+H = 0..11");
    // The posterior is Gaussian with the RTS smoother's moments (k <= n) and the Kalman
    // forecast's (k > n). The sampler's mean of x_k[i] has Monte Carlo standard error
    // sqrt(P_ii / ESS_i) (ESS = bulk ESS, as written by `sample`); its sd has relative
    // standard error about 1 / sqrt(2 ESS) (normal theory). 12 x 4 x 2 = 96 comparisons,
    // each within Z_BONFERRONI standard errors (family-wise level 1e-3).
    for (row, oracle) in post.iter().zip(exact) {
        assert_eq!(row[0], oracle[0]);
        for i in 0..4 {
            let (mean, sd, rhat, ess) = (row[1 + i], row[5 + i], row[9 + i], row[13 + i]);
            let p = oracle[5 + 5 * i];
            assert!(ess > 1000.0, "k={} ess{}={ess}", row[0], i + 1);
            assert!(rhat < 1.01, "k={} rhat{}={rhat}", row[0], i + 1);
            let mcse = (p / ess).sqrt();
            assert!(
                (mean - oracle[1 + i]).abs() <= Z_BONFERRONI * mcse,
                "k={} mean{}: {mean} vs {} (mcse {mcse})",
                row[0],
                i + 1,
                oracle[1 + i]
            );
            let rel = (sd / p.sqrt() - 1.0).abs();
            assert!(
                rel <= Z_BONFERRONI / (2.0 * ess).sqrt(),
                "k={} sd{}: rel {rel}",
                row[0],
                i + 1
            );
        }
    }
    let summary: serde_json::Value = read_json(&dir.join("mc/summary.json"));
    for key in [
        "loglik",
        "transition",
        "process_cov",
        "seconds",
        "draws",
        "chains",
        "min_ess",
        "max_rhat",
        "ess_per_second",
    ] {
        assert!(!summary[key].is_null(), "summary.json lacks {key}");
    }
    assert_eq!(summary["draws"], 1000);
    assert_eq!(summary["chains"], 4);
    let min_ess = summary["min_ess"].as_f64().unwrap();
    let col_min = post
        .iter()
        .flat_map(|r| r[13..17].to_vec())
        .fold(f64::INFINITY, f64::min);
    assert!((min_ess - col_min).abs() <= JSON * col_min);
    let eps = summary["ess_per_second"].as_f64().unwrap();
    assert!((eps - min_ess / summary["seconds"].as_f64().unwrap()).abs() <= 1e-9 * eps);
}

#[test]
fn sample_with_the_same_seed_is_reproducible_and_single_site_runs() {
    let dir = temp_dir("sample-seed");
    write_inputs(&dir);
    for out in ["a", "b"] {
        bin(&dir)
            .args(log_args(
                "sample",
                "m.toml",
                "y.csv",
                &[
                    "--sampler",
                    "single-site",
                    "--chains",
                    "2",
                    "--warmup",
                    "50",
                    "--draws",
                    "200",
                    "--seed",
                    "3",
                    "--out",
                    out,
                ],
            ))
            .assert()
            .success();
    }
    let a = std::fs::read_to_string(dir.join("a/posterior.csv")).unwrap();
    let b = std::fs::read_to_string(dir.join("b/posterior.csv")).unwrap();
    assert_eq!(a, b);
}

/// A model file with the continuous parameters `accel_psd`, `meas_std` (the rest as
/// `MODEL_TOML`).
fn model_toml(accel_psd: f64, meas_std: f64) -> String {
    MODEL_TOML
        .replace("accel_psd = 0.5", &format!("accel_psd = {accel_psd}"))
        .replace("meas_std = 4.0", &format!("meas_std = {meas_std}"))
}

/// `n` fixes simulated from `oracle_model()` (accel_psd 0.5, meas_std 4) with `seed`, as
/// a `k,y1,y2` log.
fn simulated_log(n: usize, seed: u64) -> Vec<Vector2<f64>> {
    use rand::SeedableRng;
    let (model, _, prior) = oracle_model();
    let sim = track_core::simulate(
        &&model,
        &prior,
        n,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed),
    )
    .unwrap();
    sim.fixes.iter().map(|f| *f.value()).collect()
}

fn log_csv(ys: &[Vector2<f64>]) -> String {
    let mut s = String::from("k,y1,y2\n");
    for (i, y) in ys.iter().enumerate() {
        s.push_str(&format!("{},{},{}\n", i + 1, y[0], y[1]));
    }
    s
}

fn sample_args<'a>(warmup: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = log_args(
        "sample",
        "m.toml",
        "y.csv",
        &[
            "--chains",
            "2",
            "--warmup",
            warmup,
            "--draws",
            "300",
            "--seed",
            "5",
            "--forecast",
            "2",
        ],
    );
    args.extend_from_slice(extra);
    args
}

#[test]
fn learned_noise_covers_the_true_radar_variance_and_reports_every_field() {
    let dir = temp_dir("learn-noise");
    // Truth: accel_psd 0.5 m²/s³, meas_std 4 m (s² = 16 m²); the model file's values,
    // the starting values and the centres of the priors, are off by factors 2 and 1.5.
    std::fs::write(dir.join("m.toml"), model_toml(1.0, 6.0)).unwrap();
    std::fs::write(dir.join("y.csv"), log_csv(&simulated_log(80, 21))).unwrap();
    bin(&dir)
        .args(sample_args("200", &["--learn-noise", "--out", "res"]))
        .assert()
        .success();
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["learn_noise"], true);
    let noise = &summary["noise"];
    for p in ["q", "meas_var"] {
        for f in ["mean", "sd", "q025", "q975", "ess", "rhat"] {
            let v = noise[p][f].as_f64();
            assert!(
                v.is_some_and(f64::is_finite),
                "noise.{p}.{f} = {}",
                noise[p][f]
            );
        }
        let g = |f: &str| noise[p][f].as_f64().unwrap();
        assert!(
            g("q025") > 0.0 && g("q025") < g("mean") && g("mean") < g("q975"),
            "{p}"
        );
        assert!(g("sd") > 0.0 && g("ess") > 1.0, "{p}");
        assert!(g("rhat") < 1.1, "{p}: rhat {}", g("rhat"));
    }
    // The 95 % credible interval of s² covers the truth with probability 0.95 over data
    // sets drawn from the model and its prior (posterior calibration, which track-mcmc's
    // noise SBC checks), and with 80 fixes the likelihood dominates the IG(2, 36) prior,
    // so here too; the 2 x 300 draws give the interval's ends a Monte Carlo error of a few
    // per cent of its width. Data seed and chain seed are fixed, so the test is
    // deterministic; a fresh pair of seeds fails with probability about 1 in 20.
    let (lo, hi) = (
        noise["meas_var"]["q025"].as_f64().unwrap(),
        noise["meas_var"]["q975"].as_f64().unwrap(),
    );
    assert!(lo < 16.0 && 16.0 < hi, "meas_var 95% interval [{lo}, {hi}]");
    // Without Student-t fixes there are no weights to write.
    assert!(!dir.join("res/fix_weights.csv").exists());
    let (_, post) = read_csv(&dir.join("res/posterior.csv"));
    assert_eq!(post.len(), 80 + 1 + 2, "k = 0..n+H");
}

#[test]
fn student_t_weights_flag_a_60_m_outlier() {
    let dir = temp_dir("student-t");
    write_inputs(&dir);
    let mut ys = simulated_log(30, 8);
    ys[14] += Vector2::new(60.0, 0.0);
    std::fs::write(dir.join("y.csv"), log_csv(&ys)).unwrap();
    bin(&dir)
        .args(sample_args("50", &["--student-t", "4", "--out", "res"]))
        .assert()
        .success();
    let (header, rows) = read_csv(&dir.join("res/fix_weights.csv"));
    assert_eq!(header, ["k", "weight"]);
    assert_eq!(rows.len(), 30);
    assert!(rows.iter().enumerate().all(|(i, r)| r[0] == (i + 1) as f64));
    assert!(rows.iter().all(|r| r[1].is_finite() && r[1] > 0.0));
    let outlier = rows[14][1];
    let mut others: Vec<f64> = rows
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != 14)
        .map(|(_, r)| r[1])
        .collect();
    others.sort_by(f64::total_cmp);
    let median = others[others.len() / 2];
    // E[w | e] = (ν + 2) / (ν + e²/s²) per fix: about 0.03 for a 60 m error at s = 4 m,
    // about 1 for an ordinary fix; far apart, so any sampler noise leaves the order.
    assert!(outlier < 0.5 * median, "outlier {outlier}, median {median}");
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["student_t"], 4.0);
    assert!(
        summary["noise"].is_null(),
        "noise is learned only with --learn-noise"
    );
}

#[test]
fn non_positive_student_t_degrees_of_freedom_exit_with_code_2_naming_the_option() {
    let dir = temp_dir("student-t-bad");
    write_inputs(&dir);
    for nu in ["0", "-1", "NaN"] {
        let out = bin(&dir)
            .args(sample_args("200", &["--student-t", nu, "--out", "res"]))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "nu {nu}");
        let (_, err) = texts(&out);
        assert!(
            err.contains("--student-t") && err.lines().count() == 1,
            "{err}"
        );
        assert!(!dir.join("res").exists());
    }
}

#[test]
fn learned_noise_with_a_short_warmup_or_the_single_site_sampler_exits_with_code_2() {
    let dir = temp_dir("learn-noise-bad");
    write_inputs(&dir);
    let cases: [(&str, &[&str], &str); 3] = [
        ("199", &["--learn-noise"], "--warmup"),
        (
            "200",
            &["--learn-noise", "--sampler", "single-site"],
            "--sampler",
        ),
        (
            "200",
            &["--student-t", "4", "--sampler", "single-site"],
            "--sampler",
        ),
    ];
    for (warmup, flags, named) in cases {
        let mut extra = flags.to_vec();
        extra.extend(["--out", "res"]);
        let out = bin(&dir)
            .args(sample_args(warmup, &extra))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{flags:?}");
        let (_, err) = texts(&out);
        assert!(
            err.contains(named) && err.lines().count() == 1,
            "{flags:?}: {err}"
        );
        assert!(!dir.join("res").exists());
    }
}

fn small_scenario(dir: &std::path::Path) {
    std::fs::write(dir.join("s.toml"), SMALL_SCENARIO).unwrap();
}

#[test]
fn plan_respects_every_drones_speed_limit_and_its_paths_follow_the_dynamics() {
    let dir = temp_dir("plan");
    small_scenario(&dir);
    bin(&dir)
        .args([
            "plan",
            "--scenario",
            "s.toml",
            "--all-utilities",
            "--out",
            "res",
        ])
        .assert()
        .success();
    let params = [
        (1.0, 25.0, [40.0, -20.0, 0.0, 0.0]),
        (0.5, 15.0, [-30.0, 60.0, 3.0, 0.0]),
    ];
    for kind in ["closest", "tiers", "area"] {
        let (header, rows) = read_csv(&dir.join(format!("res/plan_{kind}.csv")));
        assert_eq!(
            header[..5],
            ["drone", "name", "step", "u1", "u2"].map(String::from)
        );
        assert_eq!(rows.len(), 2 * 3);
        for (d, (g, vmax, start)) in params.iter().enumerate() {
            let model = PlanarDrone::new(DroneParams {
                interval: 1.0,
                viscosity: *g,
                vmax: *vmax,
                ..DroneParams::default()
            })
            .unwrap();
            let mut x = Vector4::from(*start);
            for r in rows.iter().filter(|r| r[0] == (d + 1) as f64) {
                let u = Vector2::new(r[3], r[4]);
                assert!(
                    u.norm() <= g * vmax + COMMAND_BOUND,
                    "{kind}: |u| = {} > g Vmax",
                    u.norm()
                );
                assert!(
                    model.max_speed_over_interval(&PlanarDrone::velocity(&x), &u) <= vmax + 1e-9
                );
                let c = model.clamped_command(u).unwrap();
                x = model.step_mean(&x, &c).unwrap();
                assert!(
                    (x[0] - r[5]).abs() <= PATH * 100.0 && (x[1] - r[6]).abs() <= PATH * 100.0,
                    "{kind}: path"
                );
                assert!(r[7] > 0.0, "one-sigma radius");
            }
        }
    }
    let svg = std::fs::read_to_string(dir.join("res/fig4_strategies.svg")).unwrap();
    let t = check_svg(&svg).join("\n");
    for label in [
        "closest drone (eq. 10)",
        "radius tiers (eq. 11)",
        "area surveillance",
        "target forecast",
        "a (start ▲): ",
        "b (start ▲): ",
        "1-sigma circle where a drone meets the target (first step within 20 m)",
    ] {
        assert!(t.contains(label), "figure lacks {label}");
    }
}

#[test]
fn run_monte_carlo_reports_the_spread_and_run_i_is_the_mission_with_seed_plus_i() {
    let dir = temp_dir("run");
    small_scenario(&dir);
    let out = bin(&dir)
        .args([
            "run",
            "--scenario",
            "s.toml",
            "--monte-carlo",
            "3",
            "--out",
            "mc",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let (stdout, _) = texts(&out);
    assert!(
        stdout.contains("tracking_rmse") && stdout.contains("mission_utility"),
        "{stdout}"
    );
    let (header, rows) = read_csv(&dir.join("mc/montecarlo.csv"));
    assert_eq!(header[2], "tracking_rmse");
    assert_eq!(rows.len(), 3);
    let summary: serde_json::Value = read_json(&dir.join("mc/summary.json"));
    let mean = rows.iter().map(|r| r[2]).sum::<f64>() / 3.0;
    assert!((summary["tracking_rmse"]["mean"].as_f64().unwrap() - mean).abs() <= 1e-12 * mean);
    let sd = (rows.iter().map(|r| (r[2] - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
    assert!((summary["tracking_rmse"]["sd"].as_f64().unwrap() - sd).abs() <= 1e-9 * sd.max(1.0));
    // Run 1 of the Monte Carlo is the single mission with seed 5 + 1.
    bin(&dir)
        .args(["run", "--scenario", "s.toml", "--seed", "6", "--out", "one"])
        .assert()
        .success();
    let one: serde_json::Value = read_json(&dir.join("one/summary.json"));
    assert!(json_close(
        one["tracking_rmse"].as_f64().unwrap(),
        rows[1][2]
    ));
    assert!(json_close(
        one["mission_utility"].as_f64().unwrap(),
        rows[1][5]
    ));
    let (mh, mrows) = read_csv(&dir.join("one/mission.csv"));
    assert_eq!(mh[..3], ["k", "t", "x1"].map(String::from));
    assert_eq!(mrows.len(), 4);
    // The mission's RMSE is the RMS of the position errors in mission.csv.
    let rmse = (mrows
        .iter()
        .map(|r| (r[2] - r[6]).powi(2) + (r[3] - r[7]).powi(2))
        .sum::<f64>()
        / 4.0)
        .sqrt();
    assert!((rmse - rows[1][2]).abs() <= 1e-9 * rmse);
    let svg = std::fs::read_to_string(dir.join("one/fig_mission_utility.svg")).unwrap();
    let t = check_svg(&svg).join("\n");
    for label in [
        "realised U(true target, true drones)",
        "expected by the plan in force",
        "rendezvous radius",
    ] {
        assert!(t.contains(label), "figure lacks {label}");
    }
}

#[test]
fn the_default_run_is_reproducible_and_writes_well_formed_figures() {
    let dir = temp_dir("default");
    let a = bin(&dir).output().unwrap();
    assert!(a.status.success(), "{}", texts(&a).1);
    let (table, _) = texts(&a);
    for s in [
        "Kalman filter",
        "Gibbs (ffbs)",
        "closest drone",
        "radius tiers",
        "area surveillance",
        "closed loop",
    ] {
        assert!(table.contains(s), "table lacks {s}:\n{table}");
    }
    bin(&dir).args(["--out", "again"]).assert().success();
    for f in [
        "mission.csv",
        "posterior.csv",
        "plan_tiers.csv",
        "filtered.csv",
        "measurements.csv",
    ] {
        assert_eq!(
            std::fs::read_to_string(dir.join("out").join(f)).unwrap(),
            std::fs::read_to_string(dir.join("again").join(f)).unwrap(),
            "{f} differs between two runs"
        );
    }
    let fig2 =
        check_svg(&std::fs::read_to_string(dir.join("out/fig2_tracking.svg")).unwrap()).join("\n");
    for label in [
        "radar fixes",
        "true track",
        "Kalman: RTS smoother",
        "Kalman: forecast",
        "Gibbs (ffbs): posterior mean",
        "Gibbs (ffbs): predictive mean",
    ] {
        assert!(fig2.contains(label), "Fig. 2 analogue lacks {label}");
    }
    let fig4 = check_svg(&std::fs::read_to_string(dir.join("out/fig4_strategies.svg")).unwrap())
        .join("\n");
    for label in [
        "near (start ▲): meets at step 2;",
        "middle (start ▲): meets at step 4;",
        "far (start ▲): never within 20 m;",
        "E[U]",
    ] {
        assert!(fig4.contains(label), "Fig. 4 analogue lacks {label}");
    }
    check_svg(&std::fs::read_to_string(dir.join("out/fig_mission_utility.svg")).unwrap());
    // The radar log it writes is a valid input of `track`.
    std::fs::write(
        dir.join("m.toml"),
        mission::DEFAULT_SCENARIO
            .split("[target]")
            .nth(1)
            .map(|s| format!("[target]{}", s.split("[[drones]]").next().unwrap()))
            .unwrap(),
    )
    .unwrap();
    bin(&dir)
        .args(log_args(
            "track",
            "m.toml",
            "out/measurements.csv",
            &["--out", "tr"],
        ))
        .assert()
        .success();
    assert_eq!(
        std::fs::read_to_string(dir.join("tr/filtered.csv")).unwrap(),
        std::fs::read_to_string(dir.join("out/filtered.csv")).unwrap()
    );
}
