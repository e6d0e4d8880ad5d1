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

/// The largest `|u|` of a first command from the state `x0` that keeps the speed within
/// `Vmax` over the whole first interval, by brute force: 720 directions, each bisected
/// (60 halvings) on the speed at 50 sub-steps of the interval, stepped with the velocity
/// coefficients of the model discretised at `D / 50` (not the closed-form disc of the
/// coarse interval, and no convexity argument: every sub-step is checked).
fn brute_first_command_bound(params: swarm_dyn::DroneParams, x0: &nalgebra::Vector4<f64>) -> f64 {
    let m = 50;
    let fine = swarm_dyn::PlanarDrone::new(swarm_dyn::DroneParams {
        interval: params.interval / m as f64,
        ..params
    })
    .unwrap();
    let (b, fv) = fine.velocity_coefficients();
    let v0 = nalgebra::Vector2::new(x0[2], x0[3]);
    let vmax = params.vmax;
    let keeps = |u: nalgebra::Vector2<f64>| {
        let mut v = v0;
        (0..m).all(|_| {
            v = v * b + u * fv;
            v.norm() <= vmax
        })
    };
    let mut best: f64 = 0.0;
    for k in 0..720 {
        let a = k as f64 * std::f64::consts::PI / 360.0;
        let dir = nalgebra::Vector2::new(a.cos(), a.sin());
        let (mut lo, mut hi) = (0.0, 100.0 * params.viscosity.max(1.0) * vmax);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if keeps(dir * mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        best = best.max(lo);
    }
    best
}

/// `plan.json`'s `command_bound` under the exact limit is the largest admissible first
/// command from the drone's start (the closed form of `swarm_dyn::speed_limit`, against
/// brute force), and under the disc it is `g Vmax` as it always was. Negative control:
/// today's `g Vmax` is not the exact bound (it falls short of the brute force by far
/// more than the tolerance), so the check can fail.
#[test]
fn command_bound_under_the_exact_limit_is_the_largest_admissible_first_command() {
    // Tolerance: 720 directions miss the best one by at most 0.25 degree, a relative
    // shortfall of at most 1 - cos(0.25 deg) < 1e-5 of the radius; the bisection is exact
    // to 2^-60 of its bracket.
    let rel = 1e-5;
    let mut text = with_key("\"exact\"");
    // A moving start too: the disc's centre is then off the origin.
    let anchor = "name = \"near\"";
    assert!(text.contains(anchor));
    let moving = text.replace(anchor, &format!("{anchor}\nvelocity = [6.0, -3.0]"));
    for (label, t) in [("as embedded", text.clone()), ("moving", moving)] {
        let scn = Scenario::from_toml("s.toml", &t).unwrap();
        let tracked = track_history(&scn).unwrap();
        let plan = plan_at_present(&scn, &tracked, UtilityKind::Closest)
            .unwrap()
            .plan;
        let json = mission::plan_json(&scn, UtilityKind::Closest, &plan);
        for (i, d) in scn.drones.iter().enumerate() {
            let bound = scn.first_command_bound(d).unwrap();
            let reported = json["drones"][i]["command_bound"].as_f64().unwrap();
            assert_eq!(reported, bound, "{label} drone {i}");
            let brute = brute_first_command_bound(d.params, &d.start.mean);
            assert!(
                (bound - brute).abs() <= rel * brute,
                "{label} drone {i}: closed form {bound} vs brute force {brute}"
            );
            // The negative control: the paper's disc bound fails the same check.
            let disc = d.params.viscosity * d.params.vmax;
            assert!(
                (disc - brute).abs() > rel * brute,
                "{label} drone {i}: g Vmax {disc} vs {brute}"
            );
            // The plan's first command is within it.
            assert!(plan.commands(i)[0].norm() <= bound * (1.0 + 1e-9));
        }
    }
    // The disc: g Vmax exactly, as today.
    text = DEFAULT_SCENARIO.to_owned();
    let scn = Scenario::from_toml("s.toml", &text).unwrap();
    for d in &scn.drones {
        assert_eq!(
            scn.first_command_bound(d).unwrap(),
            d.params.viscosity * d.params.vmax
        );
    }
}
