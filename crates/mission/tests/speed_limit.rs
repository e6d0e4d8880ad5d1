//! The scenario key `[planner] speed_limit` (issue 15): `"disc"` by default (the paper's
//! numbers unchanged), `"exact"` builds drones with the exact moving disc, anything else
//! is an error naming the file, line and field.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use mission::{DEFAULT_SCENARIO, Scenario, UtilityKind, plan_at_present, track_history};
use swarm_dyn::SpeedLimitKind;

fn with_key(value: &str) -> String {
    let anchor = "warm_start = \"compare\"";
    assert!(DEFAULT_SCENARIO.contains(anchor));
    DEFAULT_SCENARIO.replace(anchor, &format!("{anchor}\nspeed_limit = {value}"))
}

#[test]
fn speed_limit_defaults_to_the_disc_and_parses_exact() {
    let d = Scenario::from_toml("s.toml", DEFAULT_SCENARIO).unwrap();
    assert_eq!(d.planner.speed_limit, SpeedLimitKind::Disc);
    assert!(
        d.drone_models()
            .unwrap()
            .iter()
            .all(|m| m.speed_limit_kind() == SpeedLimitKind::Disc)
    );
    let e = Scenario::from_toml("s.toml", &with_key("\"exact\"")).unwrap();
    assert_eq!(e.planner.speed_limit, SpeedLimitKind::Exact);
    assert!(
        e.drone_models()
            .unwrap()
            .iter()
            .all(|m| m.speed_limit_kind() == SpeedLimitKind::Exact)
    );
    let explicit = Scenario::from_toml("s.toml", &with_key("\"disc\"")).unwrap();
    // The same scenario but for where its fields are (one line more).
    assert_eq!(explicit.planner, d.planner);
    assert_eq!(explicit.drones, d.drones);
}

#[test]
fn an_unknown_speed_limit_is_rejected_naming_the_file_line_and_field() {
    let text = with_key("\"circle\"");
    let line = text
        .lines()
        .position(|l| l.starts_with("speed_limit"))
        .unwrap()
        + 1;
    let e = Scenario::from_toml("s.toml", &text)
        .unwrap_err()
        .to_string();
    assert!(e.contains(&format!("s.toml:{line}:")), "{e}");
    assert!(
        e.contains("planner.speed_limit") && e.contains("\"exact\""),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
}

/// The embedded scenario with the exact limit: every plan at the present keeps each
/// drone's noise-free speed within `Vmax` at every instant, and uses commands beyond the
/// paper's disc `g Vmax`.
#[test]
fn exact_plans_of_the_embedded_scenario_stay_within_vmax() {
    let scn = Scenario::from_toml("s.toml", &with_key("\"exact\"")).unwrap();
    let tracked = track_history(&scn).unwrap();
    let models = scn.drone_models().unwrap();
    let mut beyond = 0;
    for kind in UtilityKind::ALL {
        let plan = plan_at_present(&scn, &tracked, kind).unwrap().plan;
        for (i, d) in scn.drones.iter().enumerate() {
            let (max, first) = models[i]
                .path_max_speed(&d.start.mean, plan.commands(i))
                .unwrap();
            assert!(first.is_none(), "{kind:?} drone {i}: {max}");
            let bound = models[i].speed_limit().command_bound();
            beyond += plan
                .commands(i)
                .iter()
                .filter(|u| u.norm() > bound * (1.0 + 1e-9))
                .count();
        }
    }
    assert!(beyond > 0);
}
