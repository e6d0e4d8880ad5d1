//! `[utility.area] by_bearing` and `bearing_sectors` (issue 15): parsed into the
//! scenario (absent means the paper's band count), the area utility built with the
//! option, and every bad value a one-line error naming the file, line and field (exit 2).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{SMALL_SCENARIO, bin, temp_dir, texts};
use mission::{Scenario, UtilityKind};
use nalgebra::Vector2;
use utility::Utility;

fn with_area(extra: &str) -> String {
    format!(
        "{}\n[utility.area]\n{extra}\n",
        SMALL_SCENARIO.replace("kind = \"tiers\"", "kind = \"area\"")
    )
}

fn plan_error(text: &str) -> String {
    let dir = temp_dir("area-bearing");
    std::fs::write(dir.join("s.toml"), text).unwrap();
    let out = bin(&dir)
        .args(["plan", "--scenario", "s.toml", "--out", "res"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "exit code: {}", texts(&out).1);
    assert!(!dir.join("res").exists());
    let (_, e) = texts(&out);
    let lines: Vec<&str> = e.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {e}");
    lines[0].to_owned()
}

#[test]
fn by_bearing_is_parsed_and_absent_means_the_paper_band_count() {
    let plain = Scenario::from_toml("s.toml", SMALL_SCENARIO).unwrap();
    assert_eq!(plain.utility.area_bearing_sectors, None);
    let off = Scenario::from_toml("s.toml", &with_area("by_bearing = false")).unwrap();
    assert_eq!(off.utility.area_bearing_sectors, None);
    let on = Scenario::from_toml("s.toml", &with_area("by_bearing = true")).unwrap();
    assert_eq!(on.utility.area_bearing_sectors, Some(4));
    let six = Scenario::from_toml(
        "s.toml",
        &with_area("by_bearing = true\nbearing_sectors = 6"),
    )
    .unwrap();
    assert_eq!(six.utility.area_bearing_sectors, Some(6));
    // The built utility counts two drones on one band spot once with the option, twice
    // without (band 100..200 m, w_b = 0.5, cap 2).
    let target = Vector2::new(0.0, 0.0);
    let stacked = [Vector2::new(150.0, 0.0), Vector2::new(150.0, 0.0)];
    let u_on = on.utility.build(UtilityKind::Area).unwrap();
    let u_off = off.utility.build(UtilityKind::Area).unwrap();
    let diff = u_off.instantaneous(&target, &stacked) - u_on.instantaneous(&target, &stacked);
    assert!((diff - 0.5).abs() < 1e-12, "{diff}");
}

#[test]
fn bad_bearing_settings_exit_2_naming_file_line_and_field() {
    // The `[utility.area]` header is the line after the scenario and a blank line.
    let first = SMALL_SCENARIO.lines().count() + 3;
    for (extra, line, field, needle) in [
        (
            "by_bearing = true\nbearing_sectors = 0",
            first + 1,
            "utility.area.bearing_sectors",
            ">= 1",
        ),
        (
            "by_bearing = true\nbearing_sectors = 2.5",
            first + 1,
            "utility.area.bearing_sectors",
            "not an integer",
        ),
        (
            "bearing_sectors = 6",
            first,
            "utility.area.bearing_sectors",
            "only used with `by_bearing = true`",
        ),
        (
            "by_bearing = \"yes\"",
            first,
            "utility.area.by_bearing",
            "invalid type",
        ),
    ] {
        let e = plan_error(&with_area(extra));
        assert!(
            e.contains(&format!("s.toml:{line}:")) && e.contains(field) && e.contains(needle),
            "{extra}: {e}"
        );
    }
    // Logistic edges: the bearing count needs hard ones.
    let soft = with_area("by_bearing = true").replace(
        "length_scale = 30.0",
        "length_scale = 30.0\nedge_width = 2.0",
    );
    let e = plan_error(&soft);
    assert!(
        e.contains("utility.area.by_bearing") && e.contains("hard edges"),
        "{e}"
    );
}
