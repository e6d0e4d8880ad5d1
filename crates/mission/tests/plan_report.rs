//! What `plan` reports: "meets" is the first step within the rendezvous radius (checked
//! against the distances recomputed from `plan.csv`), next to the closest approach; a
//! plan that stops on its budget warns on stderr; `plan.json` holds structured values.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{SMALL_SCENARIO, bin, read_csv, read_json, temp_dir, texts};

/// Runs `plan --all-utilities` on `scenario` (the embedded one when `None`); returns the
/// folder, stdout and stderr.
fn plan(scenario: Option<&str>) -> (common::TestDir, String, String) {
    let dir = temp_dir("plan-report");
    let mut args = vec!["plan", "--all-utilities", "--out", "res"];
    if let Some(text) = scenario {
        std::fs::write(dir.join("s.toml"), text).unwrap();
        args.extend(["--scenario", "s.toml"]);
    }
    let out = bin(&dir).args(&args).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", texts(&out).1);
    let (o, e) = texts(&out);
    (dir, o, e)
}

/// Per drone, the distances `|p_h - P_h|`, `h = 1..T`, recomputed from a plan CSV.
fn distances(csv: &std::path::Path) -> Vec<Vec<f64>> {
    let (header, rows) = read_csv(csv);
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let (d, p1, p2, t1, t2) = (
        col("drone"),
        col("p1"),
        col("p2"),
        col("target1"),
        col("target2"),
    );
    let mut out: Vec<Vec<f64>> = Vec::new();
    for r in rows {
        let i = r[d] as usize - 1;
        if out.len() <= i {
            out.resize(i + 1, Vec::new());
        }
        out[i].push((r[p1] - r[t1]).hypot(r[p2] - r[t2]));
    }
    out
}

#[test]
fn meets_is_the_first_step_within_the_radius_and_closest_the_argmin() {
    let (dir, stdout, _) = plan(None);
    let json = read_json(&dir.join("res/plan.json"));
    let mut differs = 0;
    for p in json["plans"].as_array().unwrap() {
        let radius = p["rendezvous_radius"].as_f64().unwrap();
        let name = p["utility"].as_str().unwrap();
        let d = distances(&dir.join(format!("res/plan_{name}.csv")));
        for (i, drone) in p["drones"].as_array().unwrap().iter().enumerate() {
            let first = d[i].iter().position(|&x| x <= radius).map(|h| h as u64 + 1);
            assert_eq!(drone["meets_step"].as_u64(), first, "{name} drone {i}");
            let (h, min) =
                d[i].iter().enumerate().fold(
                    (0, f64::INFINITY),
                    |b, (h, &x)| if x < b.1 { (h, x) } else { b },
                );
            assert_eq!(drone["closest_approach_step"].as_u64(), Some(h as u64 + 1));
            let reported = drone["closest_approach_distance"].as_f64().unwrap();
            assert!(
                (reported - min).abs() <= common::tolerance::RECOMPUTED_DISTANCE * min.max(1.0),
                "{reported} vs {min}"
            );
            differs += usize::from(first != Some(h as u64 + 1));
        }
    }
    // The control: in the embedded scenario "meets" and the closest approach differ for
    // some drones (the near drone is within 20 m at step 2 and closest later; the area's
    // band drones never meet), so the old closest-approach reading would fail above.
    assert!(differs >= 3, "{differs}");
    assert!(stdout.contains("never within 20 m"), "{stdout}");
}

#[test]
fn a_plan_stopped_on_its_budget_warns_and_plan_json_says_so_structurally() {
    let scn = SMALL_SCENARIO.replace("max_evaluations = 40", "max_evaluations = 2");
    let (dir, _, stderr) = plan(Some(&scn));
    assert!(
        stderr.contains("warning: the tiers plan stopped on its budget"),
        "{stderr}"
    );
    let json = read_json(&dir.join("res/plan.json"));
    let t = &json["plans"][1]["termination"];
    assert_eq!(t["reason"], "budget_exhausted", "{t}");
    assert_eq!(t["converged"], false);
    assert!(t["evaluations"].as_u64().unwrap() > 0);
    let text = std::fs::read_to_string(dir.join("res/plan.json")).unwrap();
    assert!(
        !text.contains("BudgetExhausted") && !text.contains("StepBelow"),
        "a debug string"
    );
}

#[test]
fn a_converged_plan_rejects_a_warning() {
    let scn = SMALL_SCENARIO.replace("max_evaluations = 40", "max_evaluations = 5000");
    let (dir, _, stderr) = plan(Some(&scn));
    assert!(!stderr.contains("warning"), "{stderr}");
    let json = read_json(&dir.join("res/plan.json"));
    for p in json["plans"].as_array().unwrap() {
        assert_eq!(p["termination"]["converged"], true, "{}", p["termination"]);
    }
}

/// The default run (`--scenario S`) warns on stderr when its Gibbs reconstruction has
/// not mixed, as `sample` does: a single-site sampler with no warm-up on the small
/// scenario ends far above R-hat 1.01. The control: the same scenario with FFBS (exact
/// independent draws, 2 x 2000 of them) gives no R-hat warning.
#[test]
fn the_default_run_warns_when_its_gibbs_sampler_has_not_mixed() {
    let run = |kind: &str, draws: &str| {
        let dir = temp_dir("gibbs-warn");
        let scenario = SMALL_SCENARIO
            .replace("kind = \"ffbs\"", &format!("kind = \"{kind}\""))
            .replace("warmup = 10", "warmup = 0")
            .replace("draws = 100", draws);
        std::fs::write(dir.join("s.toml"), scenario).unwrap();
        let out = bin(&dir)
            .args(["--scenario", "s.toml", "--out", "res"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", texts(&out).1);
        texts(&out).1
    };
    assert!(SMALL_SCENARIO.contains("kind = \"ffbs\"") && SMALL_SCENARIO.contains("warmup = 10"));
    let single = run("single-site", "draws = 100");
    assert!(
        single.lines().any(|l| l.starts_with("warning: max R-hat")),
        "{single}"
    );
    // 2 x 2000 exact draws: R-hat - 1 is of order 1e-3 over the 40 traces.
    let ffbs = run("ffbs", "draws = 2000");
    assert!(!ffbs.contains("R-hat"), "{ffbs}");
}

/// `plan.json`'s fresh values are the plan's commands re-evaluated, by the planner's
/// `fresh_estimate`, on the scenario count of the plan drawn from the seed's stream
/// `40 + utility index`: recomputed here from the library, they agree to the JSON
/// round trip (a relative 1e-14: the writer's shortest representation);
/// and they differ from the in-sample values (other scenarios).
#[test]
fn plan_json_fresh_values_are_the_commands_on_the_independent_stream() {
    use mission::{Scenario, UtilityKind, plan_at_present, track_history};
    use rand::SeedableRng;
    let (dir, stdout, _) = plan(None);
    assert!(stdout.contains("(fresh "), "{stdout}");
    let json = read_json(&dir.join("res/plan.json"));
    let scn = Scenario::paper().unwrap();
    let tracked = track_history(&scn).unwrap();
    for (index, kind) in UtilityKind::ALL.iter().enumerate() {
        let p = &json["plans"][index];
        assert_eq!(p["utility"], kind.name());
        let present = plan_at_present(&scn, &tracked, *kind).unwrap();
        let models = scn.drone_models().unwrap();
        let starts: Vec<_> = scn.drones.iter().map(|d| d.start).collect();
        let utility = scn.utility.build(*kind).unwrap();
        let problem =
            planner::Problem::new(&models, &starts, &tracked.forecast, scn.horizon, &*utility)
                .unwrap()
                .with_discount(scn.utility.discount)
                .with_evaluation(scn.planner.evaluation)
                .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(scn.seed);
        rng.set_stream(40 + index as u64);
        let want = planner::fresh_estimate(
            &problem,
            present.plan.all_commands(),
            scn.planner.evaluation.scenarios,
            &mut rng,
        )
        .unwrap();
        let close = |v: &serde_json::Value, w: f64| {
            let v = v.as_f64().unwrap();
            assert!((v - w).abs() <= 1e-14 * w.abs(), "{v} vs {w}");
        };
        close(&p["fresh_expected_utility"], want.mean);
        close(&p["fresh_std_error"], want.std_error);
        assert_ne!(p["fresh_expected_utility"], p["expected_utility"]);
    }
}
