//! `sample` at scale: the diagnosed subset of states, streamed summaries that do not
//! depend on it, parallel diagnostics, convergence warnings and the cost limits.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use common::{MODEL_TOML, bin, read_csv, read_json, temp_dir};
use mission::{Measurements, SampleSettings, SamplerKind, TargetSpec, diagnosed_states};
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, LinearGaussian, simulate};

/// `n` fixes of the model of `MODEL_TOML` (viscosity 0.1 1/s, 0.5 m²/s³, 4 m), seeded,
/// written with `MODEL_TOML` as `m.toml` and `y.csv` into `dir`.
fn write_log(dir: &Path, n: usize, seed: u64) {
    let model = LinearGaussian::<f64, 4, 2>::position_radar(
        &ContinuousModel::viscous(0.1, 0.5).unwrap(),
        1.0,
        4.0,
    )
    .unwrap();
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 1.0, 1.0)),
    )
    .unwrap();
    let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
    let mut csv = String::from("k,y1,y2\n");
    for (i, f) in sim.fixes.iter().enumerate() {
        writeln!(csv, "{},{},{}", i + 1, f.value()[0], f.value()[1]).unwrap();
    }
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), csv).unwrap();
}

fn sample_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["sample", "--model", "m.toml", "--measurements", "y.csv"];
    v.extend_from_slice(extra);
    v
}

/// The cells of `posterior.csv` as text (empty cells stay empty).
fn cells(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

#[test]
fn diagnosed_states_are_all_when_they_fit_else_every_mth_and_the_present() {
    // 2 chains x 100 draws x 4 components = 800 values per state.
    assert_eq!(
        diagnosed_states(30, 2, 100, 800 * 31),
        ((0..=30).collect(), 1)
    );
    assert_eq!(
        diagnosed_states(30, 2, 100, 800 * 6),
        (vec![0, 6, 12, 18, 24, 30], 6)
    );
    assert_eq!(
        diagnosed_states(31, 2, 100, 800 * 6),
        (vec![0, 7, 14, 21, 28, 31], 7)
    );
    assert_eq!(diagnosed_states(30, 2, 100, 10), (vec![30], 30));
    // Never more states than the budget allows (when it allows at least one).
    for n in [1, 2, 9, 10, 11, 99, 1000, 10_000] {
        for cap in 1..40 {
            let (ks, _) = diagnosed_states(n, 2, 100, 800 * cap);
            assert!(ks.len() <= cap.min(n + 1), "n {n} cap {cap}: {}", ks.len());
            assert_eq!(ks.last(), Some(&n));
            assert!(ks.windows(2).all(|w| w[0] < w[1]));
        }
    }
}

/// With a diagnostic budget of 6 states on a 30-fix log, R-hat and ESS are written for
/// `k = 0, 6, .., 30` and the predictive, and their cells are empty elsewhere; the means
/// and sds of every state (streamed) and the diagnosed cells are bit-identical to the
/// run that diagnoses every state (the draws are the same: storage does not touch the
/// streams).
#[test]
fn a_small_diagnostic_budget_leaves_the_means_unchanged_and_other_cells_empty() {
    let dir = temp_dir("budget");
    write_log(&dir, 30, 1);
    let common = [
        "--chains",
        "2",
        "--warmup",
        "20",
        "--draws",
        "100",
        "--seed",
        "4",
        "--forecast",
        "2",
    ];
    for (out, budget) in [("all", "1000000"), ("some", "4800")] {
        let mut extra = common.to_vec();
        extra.extend(["--diagnostic-budget", budget, "--out", out]);
        bin(&dir).args(sample_args(&extra)).assert().success();
    }
    let (all, some) = (
        cells(&dir.join("all/posterior.csv")),
        cells(&dir.join("some/posterior.csv")),
    );
    assert_eq!(all.len(), 33);
    assert_eq!(some.len(), 33);
    for (k, (a, s)) in all.iter().zip(&some).enumerate() {
        assert_eq!(a[..9], s[..9], "k = {k}: means and sds");
        let diagnosed = k % 6 == 0 || k > 30;
        if diagnosed {
            assert_eq!(a[9..], s[9..], "k = {k}: R-hat and ESS");
        } else {
            assert!(
                s[9..].iter().all(String::is_empty),
                "k = {k}: {:?}",
                &s[9..]
            );
            assert!(a[9..].iter().all(|c| !c.is_empty()));
        }
    }
    let summary = read_json(&dir.join("some/summary.json"));
    assert_eq!(summary["diagnostics"]["states"], 6);
    assert_eq!(summary["diagnostics"]["stride"], 6);
    assert_eq!(summary["diagnostics"]["all_states"], false);
    assert_eq!(
        read_json(&dir.join("all/summary.json"))["diagnostics"]["all_states"],
        true
    );
}

/// `sample` (the library) on 1 and on 2 threads gives bit-identical rows (the parallel
/// diagnostics collect in trace order; the chains' streams do not depend on the thread).
#[test]
fn sample_on_one_and_two_threads_is_bit_identical() {
    let dir = temp_dir("threads");
    write_log(&dir, 25, 2);
    let spec = TargetSpec::from_file(&dir.join("m.toml")).unwrap();
    let meas = Measurements::from_file(&dir.join("y.csv")).unwrap();
    let settings = SampleSettings {
        sampler: SamplerKind::SingleSite,
        chains: 3,
        warmup: 10,
        draws: 60,
        thin: 2,
        forecast: 2,
        diagnostic_budget: 3 * 60 * 4 * 9,
        ..SampleSettings::default()
    };
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| mission::sample(&spec, &meas, &settings).unwrap())
    };
    let bits = |r: &mission::SampleResult| -> Vec<u64> {
        r.rows
            .iter()
            .flat_map(|row| {
                [row.mean, row.sd, row.rhat, row.ess, row.ess_tail]
                    .into_iter()
                    .flat_map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            })
            .collect()
    };
    let (one, two) = (on(1), on(2));
    assert_eq!(one.diagnosed, (vec![0, 4, 8, 12, 16, 20, 24, 25], 4));
    assert_eq!(bits(&one), bits(&two));
    assert_eq!(one.posterior_csv(), two.posterior_csv());
}

/// A single-site run with no warm-up on a 40-fix log has not mixed (the chains start at
/// independent draws of the prior, and a single-site sweep moves a smooth path slowly):
/// R-hat far above 1.01 and a bulk ESS far below 400. Both are reported on stderr, in
/// `summary.json`'s `warnings` with their values, and the run still exits 0.
#[test]
fn an_unmixed_single_site_run_warns_on_stderr_and_in_the_summary() {
    let dir = temp_dir("warn");
    write_log(&dir, 40, 3);
    let out = bin(&dir)
        .args(sample_args(&[
            "--sampler",
            "single-site",
            "--chains",
            "4",
            "--warmup",
            "0",
            "--draws",
            "100",
            "--forecast",
            "0",
            "--out",
            "res",
        ]))
        .output()
        .unwrap();
    assert!(out.status.success());
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(stderr.contains("warning: max R-hat"), "{stderr}");
    assert!(stderr.contains("warning: min bulk ESS"), "{stderr}");
    let summary = read_json(&dir.join("res/summary.json"));
    let warnings = summary["warnings"].as_array().unwrap();
    let rhat = warnings.iter().find(|w| w["kind"] == "max_rhat").unwrap();
    assert!(rhat["value"].as_f64().unwrap() > 1.01);
    assert_eq!(rhat["value"], summary["max_rhat"]);
    assert_eq!(rhat["threshold"], 1.01);
    assert!(rhat["k"].as_u64().unwrap() <= 40);
    let ess = warnings.iter().find(|w| w["kind"] == "min_ess").unwrap();
    assert!(ess["value"].as_f64().unwrap() < 400.0);
    assert_eq!(ess["value"], summary["min_ess"]);
}

/// Negative control of the warning test: an FFBS run (exact independent draws, 4 x 500
/// of them: ESS about 2000 per component, R-hat within 1.01 of 1 by far) on the same kind
/// of log prints no warning and writes an empty `warnings` array.
#[test]
fn a_well_mixed_ffbs_run_does_not_warn() {
    let dir = temp_dir("nowarn");
    write_log(&dir, 40, 3);
    let out = bin(&dir)
        .args(sample_args(&[
            "--chains",
            "4",
            "--warmup",
            "0",
            "--draws",
            "500",
            "--forecast",
            "2",
            "--out",
            "res",
        ]))
        .output()
        .unwrap();
    assert!(out.status.success());
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(!stderr.contains("warning"), "{stderr}");
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["warnings"].as_array().unwrap().len(), 0);
    assert!(summary["max_rhat"].as_f64().unwrap() <= 1.01);
    assert!(summary["min_ess"].as_f64().unwrap() >= 400.0);
}

/// `--draws 1000000000` would need hundreds of GiB for the predictive ensemble alone:
/// refused with exit 2 naming `--draws` and the override, within a second, before the
/// files are read (they do not exist here) and nothing written.
#[test]
fn a_huge_draws_is_refused_with_exit_2_within_a_second() {
    let dir = temp_dir("huge");
    let clock = Instant::now();
    let out = bin(&dir)
        .args(sample_args(&["--draws", "1000000000", "--out", "res"]))
        .output()
        .unwrap();
    let elapsed = clock.elapsed();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("--draws") && stderr.contains("--max-memory"),
        "{stderr}"
    );
    assert!(elapsed < Duration::from_secs(1), "{elapsed:?}");
    assert!(!dir.join("res").exists());
}

/// When the options fit but the log's length does not, the error names the log's file
/// and field `k`; raising the limit (the override) lets the same run go through.
#[test]
fn a_log_too_long_for_the_limit_is_refused_naming_the_file_and_field_and_the_override_passes() {
    let dir = temp_dir("long");
    write_log(&dir, 30, 5);
    let run = [
        "--chains",
        "2",
        "--warmup",
        "0",
        "--draws",
        "100",
        "--forecast",
        "0",
    ];
    let mut extra = run.to_vec();
    // 2 x 100 x 31 = 6200 state updates; the options alone (one state) need 200. At
    // 100 operations each (Limits::WORK_PER_SAMPLE_STEP), 1e5 allows 1000.
    extra.extend(["--max-work", "1e5", "--out", "res"]);
    let out = bin(&dir).args(sample_args(&extra)).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("y.csv: field `k`")
            && stderr.contains("limit of 1.0e5")
            && stderr.contains("--max-work"),
        "{stderr}"
    );
    assert!(!dir.join("res").exists());
    let mut extra = run.to_vec();
    extra.extend(["--max-work", "620000", "--out", "res"]);
    bin(&dir).args(sample_args(&extra)).assert().success();
    let (_, rows) = read_csv(&dir.join("res/posterior.csv"));
    assert_eq!(rows.len(), 31);
}

/// The defaults on `n = 10^6` fixes fit the default limits (the scaling target of issue
/// 20); the estimate grows linearly in `n` and in the draws.
#[test]
fn the_defaults_on_a_million_fixes_fit_the_default_limits() {
    let s = SampleSettings::default();
    assert!(s.check_limits(1_000_000, None).is_ok());
    let e = s.estimate(1_000_000);
    assert!(e.bytes < 4096.0 * 1024.0 * 1024.0 && e.state_updates == 4.0 * 1500.0 * 1_000_001.0);
    let longer = SampleSettings {
        draws: 2000,
        ..SampleSettings::default()
    };
    assert!(longer.estimate(10).draw_bytes > 1.9 * s.estimate(10).draw_bytes);
    assert!(
        SampleSettings {
            draws: 1_000_000_000,
            ..SampleSettings::default()
        }
        .validate()
        .is_err()
    );
}

/// Each option that alone asks for too much is the one named: `--forecast 100000000`
/// (the input), `--chains 100000000`, `--draws 1000000000`; exit 2 within a
/// second, one line in the common form, nothing written. The control: the same options
/// at sizes that fit run (the small-log tests above).
#[test]
fn the_option_that_asks_for_too_much_is_the_one_named() {
    let dir = temp_dir("blame");
    for (flag, value) in [
        ("--forecast", "100000000"),
        ("--chains", "100000000"),
        ("--draws", "1000000000"),
    ] {
        let clock = Instant::now();
        let out = bin(&dir)
            .args(sample_args(&[flag, value, "--out", "res"]))
            .output()
            .unwrap();
        let elapsed = clock.elapsed();
        assert_eq!(out.status.code(), Some(2), "{flag}");
        let stderr = String::from_utf8(out.stderr).unwrap();
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.starts_with(&format!("error: {flag}: sampling"))
                && stderr.contains("(raise it with --max-"),
            "{flag}: {stderr}"
        );
        assert!(elapsed < Duration::from_secs(1), "{elapsed:?}");
        assert!(!dir.join("res").exists());
    }
}

#[test]
fn thinning_is_reported_with_both_times_and_zero_is_refused() {
    let dir = temp_dir("thin");
    write_log(&dir, 10, 6);
    bin(&dir)
        .args(sample_args(&[
            "--chains", "2", "--warmup", "0", "--draws", "50", "--thin", "3", "--out", "res",
        ]))
        .assert()
        .success();
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["thin"], 3);
    assert_eq!(summary["draws"], 50);
    let total = summary["total_seconds"].as_f64().unwrap();
    // End to end covers the sampling and the diagnostics (the control: a total that
    // reported the sampling time alone, the old bug, fails this whenever the
    // diagnostics took any time).
    let (seconds, diagnostics) = (
        summary["seconds"].as_f64().unwrap(),
        summary["diagnostics_seconds"].as_f64().unwrap(),
    );
    assert!(diagnostics > 0.0);
    assert!(
        total >= seconds + diagnostics,
        "{total} < {seconds} + {diagnostics}"
    );
    assert!(
        summary["ess_per_second_total"].as_f64().unwrap()
            <= summary["ess_per_second"].as_f64().unwrap()
    );
    let out = bin(&dir)
        .args(sample_args(&["--thin", "0", "--out", "res0"]))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr).unwrap().contains("--thin"));
}

/// `thin = 3` with 50 kept draws keeps sweeps 3, 6, .., 150 of the unthinned run of 150
/// draws with the same seed (the chains' streams are the same).
#[test]
fn thinned_draws_are_every_third_sweep_of_the_unthinned_run() {
    let dir = temp_dir("thin-lib");
    write_log(&dir, 8, 7);
    let spec = TargetSpec::from_file(&dir.join("m.toml")).unwrap();
    let meas = Measurements::from_file(&dir.join("y.csv")).unwrap();
    let base = SampleSettings {
        chains: 2,
        warmup: 5,
        forecast: 0,
        ..SampleSettings::default()
    };
    let thinned = mission::sample(
        &spec,
        &meas,
        &SampleSettings {
            draws: 50,
            thin: 3,
            ..base.clone()
        },
    )
    .unwrap();
    let full = mission::sample(
        &spec,
        &meas,
        &SampleSettings {
            draws: 150,
            thin: 1,
            ..base
        },
    )
    .unwrap();
    for (t, f) in thinned
        .posterior
        .traces()
        .iter()
        .zip(full.posterior.traces())
    {
        assert_eq!((t.k, t.component), (f.k, f.component));
        for (tc, fc) in t.chains.iter().zip(&f.chains) {
            let every_third: Vec<f64> = fc.iter().skip(2).step_by(3).copied().collect();
            assert_eq!(tc, &every_third);
        }
    }
}

/// The warning thresholds are the documented ones, tested at their edges: a real run's
/// diagnostics set to R-hat 1.009 and ESS 401 everywhere give no warning; one state at
/// R-hat 1.011, bulk ESS 399 or tail ESS 399 gives exactly that warning, with its value,
/// threshold and place. A threshold of 1.05 or an ESS floor of 100 (the obvious loose
/// variants) would miss the 1.011 / 399 cases.
#[test]
fn warnings_fire_just_past_their_thresholds_and_not_before() {
    use mission::WarningKind;
    let dir = temp_dir("thresholds");
    write_log(&dir, 8, 9);
    let spec = TargetSpec::from_file(&dir.join("m.toml")).unwrap();
    let meas = Measurements::from_file(&dir.join("y.csv")).unwrap();
    let settings = SampleSettings {
        chains: 2,
        warmup: 5,
        draws: 40,
        forecast: 0,
        ..SampleSettings::default()
    };
    let mut base = mission::sample(&spec, &meas, &settings).unwrap();
    for r in &mut base.rows {
        r.rhat.fill(1.009);
        r.ess.fill(401.0);
        r.ess_tail.fill(401.0);
    }
    assert!(base.warnings().is_empty(), "{:?}", base.warnings());
    let cases: [(WarningKind, f64); 3] = [
        (WarningKind::Rhat, 1.011),
        (WarningKind::EssBulk, 399.0),
        (WarningKind::EssTail, 399.0),
    ];
    for (kind, value) in cases {
        let mut r = base.clone();
        let row = &mut r.rows[3];
        match kind {
            WarningKind::Rhat => row.rhat[1] = value,
            WarningKind::EssBulk => row.ess[1] = value,
            WarningKind::EssTail => row.ess_tail[1] = value,
        }
        let w = r.warnings();
        assert_eq!(w.len(), 1, "{kind:?}: {w:?}");
        assert_eq!(w[0].kind, kind);
        assert_eq!(w[0].value, value);
        assert_eq!(w[0].at, Some((r.rows[3].k, 2)));
        let expected = if kind == WarningKind::Rhat {
            1.01
        } else {
            400.0
        };
        assert_eq!(w[0].threshold, expected);
    }
}
