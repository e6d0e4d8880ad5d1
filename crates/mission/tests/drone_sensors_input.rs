//! Issue 16's scenario keys: `[drones.sensor]` and `[utility] kind = "information"`
//! (with `[utility.information]`). Bad values are one line naming the file, the line and
//! the field, exit code 2 and nothing written; good ones parse to the library's sensor.
//! Negative control: the unedited scenario exits with 0.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{SMALL_SCENARIO, bin, temp_dir, texts};
use mission::{Scenario, UtilityKind};

/// `SMALL_SCENARIO` with a sensor on drone `a` (after its `vmax`, line 19 on).
fn with_sensor(sensor: &str) -> String {
    SMALL_SCENARIO.replace(
        "vmax = 25.0\n",
        &format!("vmax = 25.0\n\n[drones.sensor]\n{sensor}\n"),
    )
}

const GOOD: &str = "range_std0 = 1.0\nrange_scale = 60.0\np_detect = 0.9\nmax_range = 300.0";

#[test]
fn a_sensor_section_parses_to_the_range_sensor() {
    let s = Scenario::from_toml("s.toml", &with_sensor(GOOD)).unwrap();
    let sensor = s.drones[0].sensor.unwrap();
    assert_eq!(
        (
            sensor.range_std0(),
            sensor.range_scale(),
            sensor.p_detect(),
            sensor.max_range()
        ),
        (1.0, 60.0, 0.9, 300.0)
    );
    assert!(s.drones[1].sensor.is_none());
    assert!(s.has_sensors());
    // Optional keys: p_detect 1, max_range unlimited.
    let s = Scenario::from_toml(
        "s.toml",
        &with_sensor("range_std0 = 2.0\nrange_scale = 50.0"),
    )
    .unwrap();
    let sensor = s.drones[0].sensor.unwrap();
    assert_eq!((sensor.p_detect(), sensor.max_range()), (1.0, 1e9));
    // Without the section, no sensor: the paper's case.
    assert!(
        !Scenario::from_toml("s.toml", SMALL_SCENARIO)
            .unwrap()
            .has_sensors()
    );

    let info = with_sensor(GOOD).replace(
        "kind = \"tiers\"\nlength_scale = 30.0\n",
        "kind = \"information\"\nlength_scale = 30.0\n\n[utility.information]\n\
         combine = \"closest\"\nweight = 0.5\n",
    );
    let s = Scenario::from_toml("s.toml", &info).unwrap();
    assert_eq!(s.utility.kind, UtilityKind::Information);
    assert_eq!(
        s.utility.information_plus,
        Some((UtilityKind::Closest, 0.5))
    );
}

/// Runs `cmd` on the scenario text; returns the exit code and the stderr.
fn exit(text: &str, cmd: &str) -> (Option<i32>, String) {
    let dir = temp_dir("sensor-input");
    std::fs::write(dir.join("s.toml"), text).unwrap();
    let out = bin(&dir)
        .args([cmd, "--scenario", "s.toml", "--out", "res"])
        .output()
        .unwrap();
    let (_, e) = texts(&out);
    if out.status.code() == Some(2) {
        assert!(!dir.join("res").exists(), "{cmd}: output written");
        assert_eq!(e.lines().count(), 1, "{cmd}: one line: {e}");
    }
    (out.status.code(), e)
}

#[test]
fn bad_sensor_and_information_keys_are_named_with_their_line() {
    let sensor_at = |key: &str, value: &str| {
        let line = GOOD
            .lines()
            .find(|l| l.starts_with(key))
            .unwrap()
            .to_owned();
        with_sensor(&GOOD.replace(&line, &format!("{key} = {value}")))
    };
    // Each case: the text, the text of the line the error must name, the field.
    let cases = [
        (sensor_at("range_std0", "-1.0"), "range_std0 = -1.0", "drones[0].sensor.range_std0"),
        (sensor_at("range_std0", "nan"), "range_std0 = nan", "drones[0].sensor.range_std0"),
        (sensor_at("range_scale", "inf"), "range_scale = inf", "drones[0].sensor.range_scale"),
        (sensor_at("range_scale", "0.0"), "range_scale = 0.0", "drones[0].sensor.range_scale"),
        (sensor_at("p_detect", "1.5"), "p_detect = 1.5", "drones[0].sensor.p_detect"),
        (sensor_at("p_detect", "-0.1"), "p_detect = -0.1", "drones[0].sensor.p_detect"),
        (sensor_at("p_detect", "nan"), "p_detect = nan", "drones[0].sensor.p_detect"),
        (sensor_at("max_range", "-5.0"), "max_range = -5.0", "drones[0].sensor.max_range"),
        (
            with_sensor(&format!("{GOOD}\nfov = 30.0")),
            "fov = 30.0",
            "drones[0].sensor.fov",
        ),
        (
            with_sensor("range_scale = 60.0"),
            "[drones.sensor]",
            "range_std0",
        ),
        // The information utility without any sensor.
        (
            SMALL_SCENARIO.replace("kind = \"tiers\"", "kind = \"information\""),
            "kind = \"information\"",
            "utility.kind",
        ),
        (
            with_sensor(GOOD).replace(
                "length_scale = 30.0",
                "length_scale = 30.0\n\n[utility.information]\ncombine = \"information\"",
            ),
            "combine = \"information\"",
            "utility.information.combine",
        ),
        (
            with_sensor(GOOD).replace(
                "length_scale = 30.0",
                "length_scale = 30.0\n\n[utility.information]\ncombine = \"closest\"\nweight = -1.0",
            ),
            "weight = -1.0",
            "utility.information.weight",
        ),
    ];
    for (text, needle, field) in &cases {
        let line = text.lines().position(|l| l.trim() == *needle).unwrap() + 1;
        let at = format!("s.toml:{line}:");
        for cmd in ["plan", "run"] {
            let (code, e) = exit(text, cmd);
            assert_eq!(code, Some(2), "{cmd} {field}: {e}");
            assert!(
                e.contains(&at) && e.contains(field),
                "{cmd}: expected {at} {field}: {e}"
            );
        }
    }
    // Negative control: the good sensor (and the information utility with it) runs.
    let good_info = with_sensor(GOOD).replace("kind = \"tiers\"", "kind = \"information\"");
    for text in [with_sensor(GOOD), good_info] {
        let (code, e) = exit(&text, "plan");
        assert_eq!(code, Some(0), "{e}");
    }
}
