//! `[[airspace.no_fly]]` in a scenario: parsed into named zones, absent means open
//! airspace; every bad zone (self-intersecting, degenerate, a drone starting inside) is a
//! one-line error naming the file, line and field (exit 2); a plan with a zone keeps out
//! of it and `plan.json` says how each rendezvous was met.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{SMALL_SCENARIO, bin, read_csv, read_json, temp_dir, texts};
use mission::Scenario;

fn with_zones(zones: &str) -> String {
    format!("{SMALL_SCENARIO}\n{zones}\n")
}

/// A wall between drone `a` (at (40, -20)) and the target.
const WALL: &str = "[[airspace.no_fly]]\nname = \"wall\"\n\
                    polygon = [[15.0, -12.0], [65.0, -12.0], [65.0, -6.0], [15.0, -6.0]]\n";

#[test]
fn zones_are_parsed_and_absent_means_open_airspace() {
    assert!(
        Scenario::from_toml("s.toml", SMALL_SCENARIO)
            .unwrap()
            .no_fly
            .is_empty()
    );
    let s = Scenario::from_toml(
        "s.toml",
        &with_zones(&format!(
            "{WALL}[[airspace.no_fly]]\nname = \"L\"\n\
             polygon = [[100.0, 100.0], [100.0, 140.0], [110.0, 140.0], [110.0, 110.0], \
             [140.0, 110.0], [140.0, 100.0], [100.0, 100.0]]\n"
        )),
    )
    .unwrap();
    let names: Vec<&str> = s.no_fly.zones().iter().map(|z| z.name()).collect();
    assert_eq!(names, ["wall", "L"]);
    // The closing vertex is dropped; the clockwise L keeps its area.
    let l = s.no_fly.zones()[1].polygon();
    assert_eq!(l.vertices().len(), 6);
    assert!((l.area() - (10.0 * 40.0 + 30.0 * 10.0)).abs() < 1e-9);
}

/// Runs `plan` on the text; returns the one error line after checking exit 2.
fn plan_error(text: &str) -> String {
    let dir = temp_dir("no-fly");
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
fn bad_zones_exit_2_naming_file_line_and_field() {
    let zone = |name: &str, polygon: &str| {
        format!("[[airspace.no_fly]]\nname = \"{name}\"\npolygon = {polygon}\n")
    };
    let cases = [
        (
            zone(
                "tie",
                "[[0.0, 200.0], [40.0, 240.0], [40.0, 200.0], [0.0, 220.0]]",
            ),
            "airspace.no_fly[0].polygon",
            "'tie' is not a simple polygon: edges 0 and 2 intersect",
        ),
        (
            zone("line", "[[0.0, 200.0], [10.0, 210.0], [20.0, 220.0]]"),
            "airspace.no_fly[0].polygon",
            "no area",
        ),
        (
            zone("two", "[[0.0, 200.0], [10.0, 210.0]]"),
            "airspace.no_fly[0].polygon",
            "2 vertices",
        ),
        (
            zone(
                "dup",
                "[[0.0, 200.0], [10.0, 200.0], [10.0, 200.0], [0.0, 210.0]]",
            ),
            "airspace.no_fly[0].polygon",
            "coincide",
        ),
        (
            zone("xyz", "[[0.0, 200.0, 1.0], [10.0, 200.0], [0.0, 210.0]]"),
            "airspace.no_fly[0].polygon",
            "vertex 0 has 3 coordinates",
        ),
        (
            zone(
                "pad",
                "[[30.0, -30.0], [50.0, -30.0], [50.0, -10.0], [30.0, -10.0]]",
            ),
            "drones[0].position",
            "drone 'a' starts inside no-fly zone 'pad'",
        ),
        (
            format!("{WALL}{WALL}"),
            "airspace.no_fly[1].name",
            "a second no-fly zone named 'wall'",
        ),
        (
            zone("x", "[[0.0, 200.0], [10.0, 200.0], [0.0, 210.0]]").replace("name", "label"),
            "label",
            "unknown",
        ),
        (
            format!("{WALL}\n[wind]\nvelocity = [1.0, 0.0]\n"),
            "wind",
            "not planned for yet",
        ),
    ];
    for (text, field, what) in cases {
        let line = plan_error(&with_zones(&text));
        assert!(line.contains("s.toml"), "{line}");
        assert!(line.contains(field), "{field}: {line}");
        assert!(line.contains(what), "{what}: {line}");
        if field != "wind" {
            // `s.toml:LINE: field ...`
            let after = line.split("s.toml:").nth(1).unwrap();
            assert!(
                after.starts_with(|c: char| c.is_ascii_digit()),
                "a line number: {line}"
            );
        }
    }
}

#[test]
fn a_plan_with_a_zone_keeps_out_and_plan_json_reports_each_rendezvous() {
    let dir = temp_dir("no-fly-plan");
    std::fs::write(dir.join("s.toml"), with_zones(WALL)).unwrap();
    let out = bin(&dir)
        .args([
            "plan",
            "--all-utilities",
            "--scenario",
            "s.toml",
            "--out",
            "res",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", texts(&out).1);
    let json = read_json(&dir.join("res/plan.json"));
    for p in json["plans"].as_array().unwrap() {
        assert_eq!(p["no_fly_zones"], serde_json::json!(["wall"]));
        let name = p["utility"].as_str().unwrap();
        for d in p["drones"].as_array().unwrap() {
            assert!(d["enters_no_fly_zone"].is_null(), "{name}: {d}");
            let s = d["rendezvous_status"].as_str().unwrap();
            assert!(["direct", "go-around", "unreachable"].contains(&s), "{s}");
        }
        // The planned positions (at the samples) are outside the wall; the planner's
        // tests check the continuous paths.
        let (header, rows) = read_csv(&dir.join(format!("res/plan_{name}.csv")));
        let col = |n: &str| header.iter().position(|h| h == n).unwrap();
        for r in rows {
            let (x, y) = (r[col("p1")], r[col("p2")]);
            assert!(
                !((15.0..=65.0).contains(&x) && (-12.0..=-6.0).contains(&y)),
                "{x} {y}"
            );
        }
    }
}
