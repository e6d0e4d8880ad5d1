//! `docs/cli.md` lists every scenario key with its default: a scenario with only the
//! required keys is parsed and each documented default is compared with the value the
//! program uses. The negative control edits one documented default and must be caught.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use mission::Scenario;

const CLI_MD: &str = include_str!("../../../docs/cli.md");

/// A scenario with only the required keys.
const MINIMAL: &str = "\
horizon = 4
[target]
dt = 1.0
accel_psd = 0.5
meas_std = 5.0
prior_mean = [0.0, 0.0, 1.0, 0.0]
prior_cov = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
[[drones]]
position = [10.0, 0.0]
";

/// The `(key, default)` cells of the scenario table of `doc`.
fn documented(doc: &str) -> Vec<(String, String)> {
    let start = doc.find("## `S.toml`: scenarios").unwrap();
    let section = &doc[start..];
    let end = section[3..].find("\n## ").map_or(section.len(), |i| i + 3);
    section[..end]
        .lines()
        .filter(|l| l.starts_with("| `"))
        .map(|l| {
            let cells: Vec<&str> = l.split(" | ").collect();
            let key = cells[0].trim_start_matches("| ").replace('`', "");
            (key, cells[1].replace('`', "").trim().to_owned())
        })
        .collect()
}

/// The value the program uses for `key` in `s`, written as the table writes it (`None`
/// for the keys whose default is not a plain value: required keys, derived defaults).
fn actual(s: &Scenario, key: &str) -> Option<String> {
    let d = &s.drones[0];
    let u = &s.utility;
    let climb = &s.planner.planner.climb;
    let f = |x: f64| format!("{x:?}");
    Some(match key {
        "name" => format!("\"{}\"", s.name),
        "seed" => s.seed.to_string(),
        "history" => s.history.to_string(),
        "mission_steps" => s.mission_steps.to_string(),
        "horizon_mode" => match s.horizon_mode {
            planner::HorizonMode::Sliding => "\"sliding\"".into(),
            _ => "\"mission\"".into(),
        },
        "fix_loss" => f(s.fix_loss),
        "drone_fix_loss" => f(s.drone_fix_loss),
        "rendezvous_radius" => f(s.rendezvous_radius),
        "[[drones]] name" => format!("\"{}\"", d.name.replace('1', "i")),
        "[[drones]] velocity" => format!("[{:?}, {:?}]", d.start.mean[2], d.start.mean[3]),
        "[[drones]] velocity_std" => f(d.start.cov[(2, 2)].sqrt()),
        "[[drones]] viscosity" => f(d.params.viscosity),
        "[[drones]] vmax" => f(d.params.vmax),
        "[[drones]] accel_psd" => f(d.params.accel_psd),
        "[[drones]] fix_std" => f(d.params.fix_std),
        "[[drones]] position_std" => {
            assert_eq!(d.start.cov[(0, 0)].sqrt(), d.params.fix_std);
            return None;
        }
        "[utility] kind" => format!("\"{}\"", u.kind.name()),
        "[utility] kernel" => match u.kernel.shape() {
            utility::KernelShape::Gaussian => "\"gaussian\"".into(),
            utility::KernelShape::Cauchy => "\"cauchy\"".into(),
            _ => "\"exponential\"".into(),
        },
        "[utility] length_scale" => f(u.kernel.length_scale()),
        "[utility] discount" => f(u.discount.factor()),
        "[utility] edge_width" => f(u.tiers.edge.width().unwrap_or(0.0)),
        "[utility.tiers] inner_radius" => f(u.tiers.inner_radius),
        "[utility.tiers] outer_radius" => f(u.tiers.outer_radius),
        "[utility.tiers] inner_weight" => f(u.tiers.inner_weight),
        "[utility.tiers] outer_weight" => f(u.tiers.outer_weight),
        "[utility.tiers] inner_cap" => u.tiers.inner_cap.to_string(),
        "[utility.tiers] outer_cap" => u.tiers.outer_cap.to_string(),
        "[utility.area] close_radius" => f(u.area.close_radius),
        "[utility.area] close_weight" => f(u.area.close_weight),
        "[utility.area] standoff_radius" => f(u.area.standoff_radius),
        "[utility.area] band_half_width" => f(u.area.band_half_width),
        "[utility.area] band_weight" => f(u.area.band_weight),
        "[utility.area] band_cap" => u.area.band_cap.to_string(),
        "[planner] scenarios" => s.planner.evaluation.scenarios.to_string(),
        "[planner] drone_noise" => s.planner.evaluation.drone_noise.to_string(),
        "[planner] max_evaluations" => climb.max_evaluations.to_string(),
        "[planner] initial_step" => f(climb.initial_step),
        "[planner] min_step" => f(climb.min_step),
        "[planner] enumeration_limit" => s.planner.planner.seed.enumeration_limit.to_string(),
        "[planner] warm_start" => match s.planner.planner.warm_start {
            planner::WarmStartPolicy::CompareWithSeed => "\"compare\"".into(),
            _ => "\"skip-seed\"".into(),
        },
        "[planner] speed_limit" => match s.planner.speed_limit {
            swarm_dyn::SpeedLimitKind::Disc => "\"disc\"".into(),
            _ => "\"exact\"".into(),
        },
        "[sampler] kind" => format!("\"{}\"", s.sampler.sampler.name()),
        "[sampler] chains" => s.sampler.chains.to_string(),
        "[sampler] warmup" => s.sampler.warmup.to_string(),
        "[sampler] draws" => s.sampler.draws.to_string(),
        _ => return None,
    })
}

/// The documented defaults that differ from the program's, as `key: doc vs program`.
fn mismatches(doc: &str) -> Vec<String> {
    let s = Scenario::from_toml("minimal.toml", MINIMAL).unwrap();
    let rows = documented(doc);
    assert!(rows.len() >= 45, "{} rows", rows.len());
    rows.iter()
        .filter(|(_, default)| default != "required")
        .filter_map(|(key, default)| {
            let program = actual(&s, key)?;
            (program != *default).then(|| format!("{key}: doc {default} vs program {program}"))
        })
        .collect()
}

#[test]
fn docs_defaults_equal_a_minimal_scenarios() {
    let rows = documented(CLI_MD);
    let s = Scenario::from_toml("minimal.toml", MINIMAL).unwrap();
    // Every documented key but the required and derived ones is compared.
    let compared = rows.iter().filter(|(k, _)| actual(&s, k).is_some()).count();
    assert!(compared >= 43, "only {compared} keys compared");
    assert_eq!(mismatches(CLI_MD), Vec::<String>::new());
}

#[test]
fn docs_defaults_check_rejects_an_edited_default() {
    let edited = CLI_MD.replace(
        "| `[planner] max_evaluations` | `1000` |",
        "| `[planner] max_evaluations` | `300` |",
    );
    assert_ne!(edited, CLI_MD);
    assert_eq!(mismatches(&edited).len(), 1);
}
