//! The `[airspace]` section: `separation` parsed into the scenario (absent means open
//! airspace), `[[airspace.no_fly]]` tables in the same section read as zones, and every
//! bad separation a one-line error naming the file, line and field (exit 2); two drones
//! that start closer than the separation are named.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{SMALL_SCENARIO, bin, temp_dir, texts};
use mission::Scenario;

fn with_airspace(extra: &str) -> String {
    format!("{SMALL_SCENARIO}\n[airspace]\n{extra}\n")
}

#[test]
fn airspace_section_is_parsed_and_absent_means_open_airspace() {
    let open = Scenario::from_toml("s.toml", SMALL_SCENARIO).unwrap();
    assert_eq!(open.airspace.separation, None);
    assert!(open.no_fly.is_empty());
    let s = Scenario::from_toml("s.toml", &with_airspace("separation = 12.5")).unwrap();
    assert_eq!(s.airspace.separation, Some(12.5));
    // Both keys of one `[airspace]` section: the separation and the zones (far from the
    // drones, which may not start inside one).
    let zones = with_airspace(
        "separation = 5.0\n\n[[airspace.no_fly]]\nname = \"tower\"\npolygon = [[5000.0, 5000.0], \
         [5010.0, 5000.0], [5000.0, 5010.0]]\n\n[[airspace.no_fly]]\nname = \"field\"\npolygon = \
         [[-5000.0, -5000.0], [-4990.0, -5000.0], [-4990.0, -4990.0], [-5000.0, -4990.0]]",
    );
    let z = Scenario::from_toml("s.toml", &zones).unwrap();
    assert_eq!(z.airspace.separation, Some(5.0));
    let names: Vec<&str> = z.no_fly.zones().iter().map(|z| z.name()).collect();
    assert_eq!(names, ["tower", "field"]);
}

fn plan_error(text: &str) -> String {
    let dir = temp_dir("airspace");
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
fn bad_separation_exits_2_naming_file_line_and_field() {
    let line = SMALL_SCENARIO.lines().count() + 3;
    for (extra, needle) in [
        ("separation = -1.0", ">= 0"),
        ("separation = nan", "finite"),
        ("separation = inf", "finite"),
        // a and b start 106.3 m apart.
        ("separation = 200.0", "drones `a` and `b` start 106.3"),
    ] {
        let e = plan_error(&with_airspace(extra));
        assert!(
            e.contains(&format!("s.toml:{line}:")) && e.contains("airspace.separation"),
            "{extra}: {e}"
        );
        assert!(e.contains(needle), "{extra}: {e}");
    }
    let e = plan_error(&with_airspace("separaton = 3.0"));
    assert!(e.contains("separaton") && e.contains("unknown"), "{e}");
}

#[test]
fn a_plan_with_separation_runs() {
    let dir = temp_dir("airspace-ok");
    std::fs::write(dir.join("s.toml"), with_airspace("separation = 20.0")).unwrap();
    let out = bin(&dir)
        .args(["plan", "--scenario", "s.toml", "--out", "res"])
        .output()
        .unwrap();
    let (_, e) = texts(&out);
    assert_eq!(out.status.code(), Some(0), "{e}");
    assert!(dir.join("res").join("plan.json").exists());
}
