//! The `[wind]` section and `[planner] wind_aware`: parsed into the scenario, absent means
//! still air; every bad value is a one-line error naming the file, line and field (exit
//! 2), a wind too strong for a drone names that drone.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{SMALL_SCENARIO, bin, temp_dir, texts};
use mission::Scenario;

fn with_wind(extra: &str) -> String {
    format!("{SMALL_SCENARIO}\n[wind]\n{extra}\n")
}

#[test]
fn wind_section_is_parsed_and_absent_means_still_air() {
    let still = Scenario::from_toml("s.toml", SMALL_SCENARIO).unwrap();
    assert!(still.wind.is_none());
    assert!(still.wind_aware);
    let s = Scenario::from_toml(
        "s.toml",
        &with_wind("velocity = [9.0, 0.0]\ngust_std = 2.0\ngust_time = 5.0"),
    )
    .unwrap();
    let w = s.wind.unwrap();
    assert_eq!(w.wind.mean, nalgebra::Vector2::new(9.0, 0.0));
    assert_eq!((w.wind.gust_std, w.wind.gust_time), (2.0, 5.0));
    assert!(w.grid.is_none());
    let d = Scenario::from_toml("s.toml", &with_wind("velocity = [1.0, 1.0]")).unwrap();
    let w = d.wind.unwrap().wind;
    assert_eq!((w.gust_std, w.gust_time), (0.0, mission::DEFAULT_GUST_TIME));
    let blind = SMALL_SCENARIO.replacen("[planner]\n", "[planner]\nwind_aware = false\n", 1);
    assert!(!Scenario::from_toml("s.toml", &blind).unwrap().wind_aware);
}

#[test]
fn wind_grid_is_parsed() {
    let s = Scenario::from_toml(
        "s.toml",
        &with_wind(
            "velocity = [1.0, 0.0]\n[wind.grid]\norigin = [0.0, 0.0]\nspacing = [100.0, 100.0]\n\
             nx = 2\nny = 2\nvalues = [[1.0, 0.0], [2.0, 0.0], [1.0, 1.0], [2.0, 1.0]]",
        ),
    )
    .unwrap();
    let g = s.wind.unwrap().grid.unwrap();
    assert_eq!(
        g.mean_at(&nalgebra::Vector2::new(50.0, 50.0)),
        nalgebra::Vector2::new(1.5, 0.5)
    );
}

/// Runs `plan` on the text; returns the one error line after checking exit 2.
fn plan_error(text: &str) -> String {
    let dir = temp_dir("wind");
    std::fs::write(dir.join("s.toml"), text).unwrap();
    let out = bin(&dir)
        .args(["plan", "--scenario", "s.toml", "--out", "res"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "exit code");
    assert!(!dir.join("res").exists());
    let (_, e) = texts(&out);
    let lines: Vec<&str> = e.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {e}");
    lines[0].to_owned()
}

#[test]
fn bad_wind_values_exit_2_naming_file_and_field() {
    let grid = |values: &str, spacing: &str| {
        with_wind(&format!(
            "velocity = [1.0, 0.0]\n[wind.grid]\norigin = [0.0, 0.0]\nspacing = {spacing}\n\
             nx = 2\nny = 2\nvalues = {values}"
        ))
    };
    let ok_values = "[[1.0, 0.0], [2.0, 0.0], [1.0, 1.0], [2.0, 1.0]]";
    let cases = [
        (
            with_wind("velocity = [nan, 0.0]"),
            "wind.velocity",
            "finite",
        ),
        (with_wind("velocity = [1.0]"), "wind.velocity", "expected 2"),
        (
            with_wind("velocity = [1.0, 0.0]\ngust_std = -1.0"),
            "wind.gust_std",
            ">= 0",
        ),
        (
            with_wind("velocity = [1.0, 0.0]\ngust_time = -2.0"),
            "wind.gust_time",
            "> 0",
        ),
        (
            with_wind("velocity = [1.0, 0.0]\ngust = 2.0"),
            "gust",
            "unknown",
        ),
        (
            with_wind("velocity = [20.0, 0.0]"),
            "wind.velocity",
            "b cannot hold its position",
        ),
        (
            grid("[[1.0, 0.0], [2.0, 0.0], [1.0, 1.0]]", "[100.0, 100.0]"),
            "wind.grid.values",
            "nx * ny",
        ),
        (
            grid(
                "[[1.0, 0.0], [2.0], [1.0, 1.0], [2.0, 1.0]]",
                "[100.0, 100.0]",
            ),
            "wind.grid.values",
            "node 2",
        ),
        (
            grid(ok_values, "[100.0, -1.0]"),
            "wind.grid.spacing",
            "spacing",
        ),
        (
            grid(
                "[[1.0, 0.0], [30.0, 0.0], [1.0, 1.0], [2.0, 1.0]]",
                "[100.0, 100.0]",
            ),
            "wind.grid.values",
            "cannot hold",
        ),
    ];
    for (text, field, what) in cases {
        let e = plan_error(&text);
        assert!(
            e.contains("s.toml:") && e.contains(field) && e.contains(what),
            "{field}: {e}"
        );
    }
}

/// Negative control of the holding check: a wind just below the slower drone's airspeed
/// limit (15 m/s) is accepted.
#[test]
fn bad_wind_values_reject_nothing_below_the_airspeed_limit() {
    assert!(Scenario::from_toml("s.toml", &with_wind("velocity = [14.9, 0.0]")).is_ok());
    assert!(Scenario::from_toml("s.toml", &with_wind("velocity = [15.0, 0.0]")).is_err());
}

/// `plan` and `run` (one mission and `--monte-carlo`) accept `[wind]` (exit 0): the
/// closed loop flies the drones in it (`wind_closed_loop.rs` checks the numbers).
#[test]
fn plan_and_run_accept_wind() {
    let text = with_wind("velocity = [6.0, 0.0]\ngust_std = 1.0");
    let dir = temp_dir("wind-plan");
    std::fs::write(dir.join("s.toml"), &text).unwrap();
    for args in [
        &["plan", "--scenario", "s.toml", "--out", "res"][..],
        &["run", "--scenario", "s.toml", "--out", "res2"][..],
        &[
            "run",
            "--scenario",
            "s.toml",
            "--monte-carlo",
            "3",
            "--out",
            "res3",
        ][..],
    ] {
        let out = bin(&dir).args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{args:?}: {}", texts(&out).1);
    }
}

/// `run` in wind writes `fig_wind.svg` (a well-formed SVG with the wind's arrows' legend);
/// the same `run` in still air does not (the control: the file is the wind's, not every
/// run's).
#[test]
fn run_in_wind_writes_the_wind_figure_and_still_air_does_not() {
    let dir = temp_dir("wind-figure");
    std::fs::write(
        dir.join("windy.toml"),
        with_wind("velocity = [6.0, 0.0]\ngust_std = 1.0"),
    )
    .unwrap();
    std::fs::write(dir.join("still.toml"), SMALL_SCENARIO).unwrap();
    for (file, out_dir) in [("windy.toml", "w"), ("still.toml", "s")] {
        let out = bin(&dir)
            .args(["run", "--scenario", file, "--out", out_dir])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(0), "{file}: {}", texts(&out).1);
    }
    let svg = std::fs::read_to_string(dir.join("w/fig_wind.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") || svg.starts_with("<?xml"),
        "{}",
        &svg[..60.min(svg.len())]
    );
    assert!(svg.trim_end().ends_with("</svg>"));
    assert!(!dir.join("s/fig_wind.svg").exists());
}
