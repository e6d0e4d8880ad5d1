//! Every class of bad input gets one line naming the file, the line and the field, exit
//! code 2, and nothing in the output folder.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{FIXES_CSV, MODEL_TOML, SMALL_SCENARIO, bin, log_args, temp_dir, texts, write_inputs};

/// Runs `track` with the given model and log texts; returns the one error line.
fn track_error(model: &str, log: &str) -> String {
    let dir = temp_dir("bad");
    std::fs::write(dir.join("m.toml"), model).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    let out = bin(&dir)
        .args(log_args("track", "m.toml", "y.csv", &["--out", "res"]))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "exit code");
    assert!(!dir.join("res").exists(), "the output folder was created");
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name())
        .collect();
    assert_eq!(leftovers.len(), 2, "stray files: {leftovers:?}");
    let (stdout, stderr) = texts(&out);
    assert!(stdout.is_empty());
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {stderr}");
    lines[0].to_owned()
}

#[test]
fn an_unknown_field_is_named_with_its_line() {
    let model = MODEL_TOML.replace("viscosity = 0.1", "visocity = 0.1");
    let e = track_error(&model, FIXES_CSV);
    assert!(e.contains("m.toml:3:"), "{e}");
    assert!(
        e.contains("target.visocity") && e.contains("unknown field"),
        "{e}"
    );
}

#[test]
fn a_wrong_type_inside_a_multi_line_matrix_names_the_matrix_and_the_line() {
    let model = MODEL_TOML.replace("[0.0, 0.0, 4.0, 0.0]", "[0.0, 0.0, \"four\", 0.0]");
    let e = track_error(&model, FIXES_CSV);
    assert!(
        e.contains("m.toml:10:") && e.contains("target.prior_cov") && e.contains("invalid type"),
        "{e}"
    );
}

#[test]
fn a_matrix_of_the_wrong_size_is_named_with_its_line() {
    let model = MODEL_TOML.replace("  [0.0, 0.0, 0.0, 4.0],\n", "");
    let e = track_error(&model, FIXES_CSV);
    assert!(
        e.contains("m.toml:7:") && e.contains("target.prior_cov"),
        "{e}"
    );
    assert!(e.contains("4x4") && e.contains("found 3 rows"), "{e}");
    let model = MODEL_TOML.replace(
        "prior_mean = [0.0, 0.0, 2.0, 1.0]",
        "prior_mean = [0.0, 0.0, 2.0]",
    );
    let e = track_error(&model, FIXES_CSV);
    assert!(
        e.contains("m.toml:6:")
            && e.contains("target.prior_mean")
            && e.contains("expected 4 numbers, found 3"),
        "{e}"
    );
}

#[test]
fn a_covariance_that_is_not_positive_semi_definite_is_refused() {
    // Eigenvalues of [[10, 20], [20, 10]] are 30 and -10.
    let model = MODEL_TOML.replace(
        "[10.0, 0.0, 0.0, 0.0],\n  [0.0, 10.0",
        "[10.0, 20.0, 0.0, 0.0],\n  [20.0, 10.0",
    );
    let e = track_error(&model, FIXES_CSV);
    assert!(
        e.contains("m.toml:7:") && e.contains("target.prior_cov"),
        "{e}"
    );
    assert!(e.contains("not positive semi-definite"), "{e}");
    let discrete = "[target]\nprior_mean = [0.0, 0.0, 0.0, 0.0]\nprior_cov = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]\n\
        [target.discrete]\ntransition = [[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]\n\
        process_cov = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]\n\
        observation = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]\nobs_cov = [[4.0, 0.0], [0.0, -1.0]]\n";
    let e = track_error(discrete, FIXES_CSV);
    assert!(
        e.contains("m.toml:8:")
            && e.contains("target.discrete.obs_cov")
            && e.contains("not positive semi-definite"),
        "{e}"
    );
}

#[test]
fn a_malformed_csv_line_is_named_with_its_line_and_column() {
    let e = track_error(MODEL_TOML, &FIXES_CSV.replace("3,5.9,2.8", "3,5.9x,2.8"));
    assert!(
        e.contains("y.csv:4:") && e.contains("field `y1`") && e.contains("`5.9x` is not a number"),
        "{e}"
    );
    let e = track_error(MODEL_TOML, &FIXES_CSV.replace("5,10.2,5.1", "5,10.2"));
    assert!(
        e.contains("y.csv:6:") && e.contains("expected 3 comma-separated values"),
        "{e}"
    );
    let e = track_error(MODEL_TOML, &FIXES_CSV.replace("7,14.9", "4,14.9"));
    assert!(
        e.contains("y.csv:8:") && e.contains("field `k`") && e.contains("does not increase"),
        "{e}"
    );
    let e = track_error(MODEL_TOML, &FIXES_CSV.replace("k,y1,y2", "step,x,y"));
    assert!(
        e.contains("y.csv:1:") && e.contains("`k,y1,y2` or `t,y1,y2`"),
        "{e}"
    );
}

#[test]
fn a_missing_file_is_named() {
    let dir = temp_dir("missing");
    std::fs::write(dir.join("y.csv"), FIXES_CSV).unwrap();
    let out = bin(&dir)
        .args(log_args("track", "nope.toml", "y.csv", &["--out", "res"]))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let (_, e) = texts(&out);
    assert!(e.contains("nope.toml: cannot read"), "{e}");
    assert!(!dir.join("res").exists());
    let out = bin(&dir)
        .args(["run", "--scenario", "gone.toml", "--out", "res"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(texts(&out).1.contains("gone.toml: cannot read"));
}

#[test]
fn bad_scenario_fields_are_named_with_their_line() {
    let cases = [
        (
            SMALL_SCENARIO.replace("vmax = 25.0", "vmax = 25.0\nspeed = 3.0"),
            "s.toml:22:",
            "drones[0].speed",
        ),
        (
            SMALL_SCENARIO.replace("vmax = 15.0", "vmax = -15.0"),
            "s.toml:28:",
            "drones[1].vmax",
        ),
        (
            SMALL_SCENARIO.replace("kind = \"tiers\"", "kind = \"nearest\""),
            "s.toml:31:",
            "utility.kind",
        ),
        (
            SMALL_SCENARIO.replace("fix_loss = 0.2", "fix_loss = 1.5"),
            "s.toml:6:",
            "fix_loss",
        ),
        (
            SMALL_SCENARIO.replace("position = [40.0, -20.0]", "position = [40.0]"),
            "s.toml:19:",
            "drones[0].position",
        ),
    ];
    for (text, at, field) in cases {
        let dir = temp_dir("scenario");
        std::fs::write(dir.join("s.toml"), &text).unwrap();
        for cmd in ["plan", "run"] {
            let out = bin(&dir)
                .args([cmd, "--scenario", "s.toml", "--out", "res"])
                .output()
                .unwrap();
            assert_eq!(out.status.code(), Some(2), "{cmd} {field}");
            let (_, e) = texts(&out);
            assert!(
                e.contains(at) && e.contains(field),
                "{cmd}: expected {at} {field}: {e}"
            );
            assert!(!dir.join("res").exists());
        }
    }
}

#[test]
fn bad_options_exit_with_code_2() {
    let dir = temp_dir("options");
    write_inputs(&dir);
    let out = bin(&dir)
        .args(log_args(
            "sample",
            "m.toml",
            "y.csv",
            &["--draws", "2", "--out", "res"],
        ))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(texts(&out).1.contains("--draws"));
    // 5 draws per chain is below what the diagnostics need: refused up front, naming it.
    let out = bin(&dir)
        .args(log_args(
            "sample",
            "m.toml",
            "y.csv",
            &["--draws", "5", "--out", "res"],
        ))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        texts(&out).1.contains("--draws") && texts(&out).1.contains("at least 6"),
        "{}",
        texts(&out).1
    );
    let out = bin(&dir)
        .args(["run", "--monte-carlo", "0", "--out", "res"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = bin(&dir).args(["track", "--bogus"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(!dir.join("res").exists());
}

#[test]
fn a_fix_of_1e200_is_refused_naming_the_line_and_column() {
    let e = track_error(MODEL_TOML, &FIXES_CSV.replace("3,5.9,2.8", "3,1e200,2.8"));
    assert!(
        e.contains("y.csv:4: field `y1`") && e.contains("out of range"),
        "{e}"
    );
}

#[test]
fn a_meas_std_of_1e_minus_200_is_refused_naming_the_line_and_field() {
    let model = MODEL_TOML.replace("meas_std = 4.0", "meas_std = 1e-200");
    let e = track_error(&model, FIXES_CSV);
    assert!(
        e.contains("m.toml:5: field `target.meas_std`") && e.contains("1e-200"),
        "{e}"
    );
}

/// Replaces the value of `key = ...` on its line of `text` by `value`.
fn set(text: &str, key: &str, value: &str) -> String {
    text.lines()
        .map(|l| {
            if l.trim_start().starts_with(&format!("{key} =")) {
                format!("{key} = {value}")
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

/// Every scalar of the model and every value of the log, set to extreme magnitudes
/// (huge, tiny, negative), gives exit code 0 or 2: never 1 (a numerical failure that
/// should have been an input error), never a signal. The control is in the other
/// direction: the same binary does exit with 2 on many of them, so the test sees the
/// codes it classifies.
#[test]
fn extreme_values_in_any_field_exit_with_0_or_2_never_1() {
    let dir = temp_dir("extreme");
    let extremes = [
        "1e300", "1e200", "1e-200", "1e-300", "-1e200", "1e9", "1e-9", "0",
    ];
    let mut twos = 0;
    let mut runs = 0;
    let mut check = |model: &str, log: &str, what: &str| {
        std::fs::write(dir.join("m.toml"), model).unwrap();
        std::fs::write(dir.join("y.csv"), log).unwrap();
        let out = bin(&dir)
            .args(log_args("track", "m.toml", "y.csv", &["--out", "res"]))
            .output()
            .unwrap();
        let code = out.status.code();
        assert!(
            matches!(code, Some(0) | Some(2)),
            "{what}: exit {code:?}: {}",
            texts(&out).1
        );
        runs += 1;
        twos += usize::from(code == Some(2));
        let _ = std::fs::remove_dir_all(dir.join("res"));
    };
    for key in ["dt", "viscosity", "accel_psd", "meas_std"] {
        for v in extremes {
            check(&set(MODEL_TOML, key, v), FIXES_CSV, &format!("{key} = {v}"));
        }
    }
    for v in extremes {
        let mean = format!("[{v}, 0.0, {v}, 1.0]");
        check(
            &set(MODEL_TOML, "prior_mean", &mean),
            FIXES_CSV,
            "prior_mean",
        );
        let cov = MODEL_TOML.replace("[10.0, 0.0, 0.0, 0.0]", &format!("[{v}, 0.0, 0.0, 0.0]"));
        check(&cov, FIXES_CSV, "prior_cov");
        check(
            MODEL_TOML,
            &FIXES_CSV.replace("5,10.2,5.1", &format!("5,{v},{v}")),
            "fix",
        );
        // Tiny radar noise and a huge fix together.
        let sharp = set(MODEL_TOML, "meas_std", "1e-9");
        check(
            &sharp,
            &FIXES_CSV.replace("5,10.2,5.1", &format!("5,{v},0")),
            "sharp fix",
        );
    }
    assert!(twos >= 10 && twos < runs, "{twos} of {runs} exited with 2");
}

#[test]
fn a_tiers_or_area_inconsistency_is_named_with_its_line() {
    let scn = SMALL_SCENARIO.replace(
        "[utility]\nkind = \"tiers\"\nlength_scale = 30.0\n",
        "[utility]\nkind = \"tiers\"\nlength_scale = 30.0\n\n[utility.tiers]\ninner_radius = 50.0\nouter_radius = 20.0\n\n[utility.area]\nclose_radius = 120.0\n",
    );
    let dir = temp_dir("utility-lines");
    std::fs::write(dir.join("s.toml"), &scn).unwrap();
    let line_of = |key: &str| scn.lines().position(|l| l.starts_with(key)).unwrap() + 1;
    let out = bin(&dir)
        .args(["plan", "--scenario", "s.toml", "--out", "res"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = texts(&out).1;
    let at = format!(
        "s.toml:{}: field `utility.tiers.outer_radius`",
        line_of("outer_radius")
    );
    assert!(e.contains(&at), "expected {at}: {e}");
    // With the tiers fixed, the area's band inside its close disc is named.
    std::fs::write(
        dir.join("s.toml"),
        scn.replace("outer_radius = 20.0", "outer_radius = 80.0"),
    )
    .unwrap();
    let out = bin(&dir)
        .args(["plan", "--scenario", "s.toml", "--out", "res"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = texts(&out).1;
    let at = format!(
        "s.toml:{}: field `utility.area.close_radius`",
        line_of("close_radius")
    );
    assert!(e.contains(&at), "expected {at}: {e}");
}

#[test]
fn a_missing_model_field_is_named_with_its_tables_line() {
    let model = MODEL_TOML.replace("accel_psd = 0.5\n", "");
    let e = track_error(&model, FIXES_CSV);
    assert!(e.contains("m.toml:1: field `target.accel_psd`"), "{e}");
}

#[test]
fn a_semicolon_separated_log_gets_a_hint() {
    let e = track_error(MODEL_TOML, "k;y1;y2\n1;2,1;0,7\n");
    assert!(
        e.contains("y.csv:1:") && e.contains("separated by `;`"),
        "{e}"
    );
    let e = track_error(MODEL_TOML, "k,y1,y2\n1;2,1;0,7\n");
    assert!(
        e.contains("y.csv:2:") && e.contains("separated by `;`"),
        "{e}"
    );
}

#[test]
fn a_header_without_y2_or_with_an_unknown_column_is_refused_naming_it() {
    let e = track_error(MODEL_TOML, "k,y1\n1,2.0\n");
    assert!(
        e.contains("y.csv:1:") && e.contains("no column `y2`"),
        "{e}"
    );
    let e = track_error(MODEL_TOML, "k,y1,y2,z\n1,2.0,1.0,3\n");
    assert!(e.contains("unknown column `z`"), "{e}");
    let e = track_error(MODEL_TOML, "k,t,y1,y2\n1,1,2.0,1.0\n");
    assert!(e.contains("not both"), "{e}");
}

/// The scenario's scalars at extreme magnitudes give exit code 0 or 2 for `plan`, never
/// 1 or a signal; the control: some of them do exit with 2 and some with 0.
#[test]
fn extreme_scenario_values_exit_with_0_or_2_never_1() {
    let dir = temp_dir("extreme-scenario");
    let keys = [
        "viscosity",
        "vmax",
        "length_scale",
        "meas_std",
        "accel_psd",
        "fix_loss",
        "rendezvous_radius",
        "dt",
    ];
    let (mut zeros, mut twos) = (0, 0);
    for key in keys {
        for v in ["1e300", "1e9", "1e-9", "0", "-1e9"] {
            std::fs::write(dir.join("s.toml"), set(SMALL_SCENARIO, key, v)).unwrap();
            let out = bin(&dir)
                .args(["plan", "--scenario", "s.toml", "--out", "res"])
                .output()
                .unwrap();
            let code = out.status.code();
            assert!(
                matches!(code, Some(0) | Some(2)),
                "{key} = {v}: exit {code:?}: {}",
                texts(&out).1
            );
            zeros += usize::from(code == Some(0));
            twos += usize::from(code == Some(2));
            let _ = std::fs::remove_dir_all(dir.join("res"));
        }
    }
    assert!(zeros >= 10 && twos >= 10, "{zeros} zeros, {twos} twos");
}
