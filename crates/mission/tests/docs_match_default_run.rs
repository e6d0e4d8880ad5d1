//! The documentation quotes the default run: every number the README gives about the
//! embedded scenario is checked against what the default run prints (its table and
//! `summary.json`), and the committed figures in `docs/figures/` equal the SVGs it
//! writes. Negative controls: the same checks on the run of another seed fail, so they
//! can fail.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use std::sync::OnceLock;

use mission::{Report, Scenario, full_report};

const README: &str = include_str!("../../../README.md");
const SCRIPT: &str = include_str!("../../../docs/figures/regenerate.sh");
const FIGURES: [(&str, &str); 3] = [
    (
        "fig2_tracking.svg",
        include_str!("../../../docs/figures/fig2_tracking.svg"),
    ),
    (
        "fig4_strategies.svg",
        include_str!("../../../docs/figures/fig4_strategies.svg"),
    ),
    (
        "fig_mission_utility.svg",
        include_str!("../../../docs/figures/fig_mission_utility.svg"),
    ),
];

/// The default run of the embedded scenario with `seed` (the binary's run when `seed`
/// is the scenario's own), computed once per seed.
fn report(seed: Option<u64>) -> &'static Report {
    static OWN: OnceLock<Report> = OnceLock::new();
    static OTHER: OnceLock<Report> = OnceLock::new();
    let cell = if seed.is_some() { &OTHER } else { &OWN };
    cell.get_or_init(|| {
        let scn = Scenario::paper().unwrap();
        let scn = match seed {
            Some(s) => scn.with_seed(s),
            None => scn,
        };
        full_report(&scn).unwrap()
    })
}

fn summary(r: &Report) -> serde_json::Value {
    serde_json::from_slice(r.output.get("summary.json").unwrap()).unwrap()
}

/// The sentences of the README that quote the default run, as the run `r` would have
/// them; each must appear in the README word for word (line breaks as spaces).
fn quoted_sentences(r: &Report) -> Vec<String> {
    let s = summary(r);
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let history = f(&s["history"]) * f(&s["dt"]);
    let ahead = f(&s["horizon"]) * f(&s["dt"]);
    let lost = s["tracking"]["lost_fixes"].as_u64().unwrap();
    let n = s["history"].as_u64().unwrap();
    let d: Vec<String> = s["drones_at_present"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| format!("{:.0}", f(&x["distance_to_target"])))
        .collect();
    let plans = s["plans"].as_array().unwrap();
    let plan = |name: &str| plans.iter().find(|p| p["utility"] == name).unwrap();
    let drones = |name: &str| plan(name)["drones"].as_array().unwrap().clone();
    let radius = f(&plan("closest")["rendezvous_radius"]);
    let closest = drones("closest");
    let meets: Vec<String> = closest
        .iter()
        .map(|x| {
            x["meets_step"]
                .as_u64()
                .map_or("never".into(), |h| h.to_string())
        })
        .collect();
    let area = drones("area");
    let lost_text = if lost == 0 {
        format!("none of the {n} is lost")
    } else {
        format!("{lost} of the {n} are lost")
    };
    let mut v = vec![
        format!(
            "a target tracked by radar for {history} s (each fix lost with probability {}; \
             with the embedded seed {lost_text})",
            f(&s["fix_loss"])
        ),
        format!(
            "three drones {}, {} and {} m from the target at the present `t_p` planning {ahead} s ahead",
            d[0], d[1], d[2]
        ),
        format!("within the rendezvous radius ({radius} m)"),
        format!(
            "under the closest-drone utility the near drone meets the target at step {}, the \
             middle one at step {}, the far one at step {}",
            meets[0], meets[1], meets[2]
        ),
    ];
    // The honest (fresh) values of the three plans.
    let fresh = |name: &str| {
        format!(
            "{:.2} ± {:.2}",
            f(&plan(name)["fresh_expected_utility"]),
            f(&plan(name)["fresh_std_error"])
        )
    };
    v.push(format!(
        "the closest-drone plan's is {}, the radius tiers' {}, the area plan's {}",
        fresh("closest"),
        fresh("tiers"),
        fresh("area")
    ));
    // The area utility's middle and far drones never meet the target (the band).
    if area[1]["meets_step"].is_null() && area[2]["meets_step"].is_null() {
        v.push(format!(
            "they never come within {radius} m: closest {:.0} and {:.0} m",
            f(&area[1]["closest_approach_distance"]),
            f(&area[2]["closest_approach_distance"])
        ));
    } else {
        v.push("the area utility's middle and far drones meet the target".to_owned());
    }
    v
}

fn readme_text() -> String {
    README.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[test]
fn every_number_the_readme_quotes_matches_the_default_run() {
    let text = readme_text();
    for sentence in quoted_sentences(report(None)) {
        assert!(text.contains(&sentence), "README lacks: {sentence}");
    }
    // The table prints the same distances and steps the README quotes.
    let table = &report(None).table;
    assert!(
        table.contains("near 54 m, middle 88 m, far 160 m"),
        "{table}"
    );
    assert!(table.contains("0 of 12 fixes lost"), "{table}");
    // The embedded scenario's name quotes them too.
    let name = &Scenario::paper().unwrap().name;
    assert!(name.contains("54 / 88 / 160 m"), "{name}");
}

#[test]
fn the_readme_check_rejects_the_numbers_of_another_seed() {
    let text = readme_text();
    let missing = quoted_sentences(report(Some(7)))
        .into_iter()
        .filter(|s| !text.contains(s))
        .count();
    assert!(missing > 0, "another seed's run matches the README too");
}

#[test]
fn the_committed_figures_equal_what_the_default_run_writes() {
    for (name, committed) in FIGURES {
        let written = std::str::from_utf8(report(None).output.get(name).unwrap()).unwrap();
        assert!(
            written == committed,
            "docs/figures/{name} differs from the default run's: run docs/figures/regenerate.sh"
        );
    }
}

#[test]
fn the_figures_check_rejects_another_seeds_figures() {
    for (name, committed) in FIGURES {
        let written = std::str::from_utf8(report(Some(7)).output.get(name).unwrap()).unwrap();
        assert_ne!(written, committed, "{name}");
    }
}

#[test]
fn the_regeneration_script_runs_the_default_run_and_copies_its_svgs() {
    assert!(SCRIPT.contains("cargo run --release -p mission -- --out \"$out\""));
    let svgs: Vec<&str> = report(None)
        .output
        .names()
        .filter(|n| n.ends_with(".svg"))
        .collect();
    assert_eq!(svgs.len(), FIGURES.len());
    for name in svgs {
        assert!(SCRIPT.contains(&format!("\"$out/{name}\"")), "{name}");
        assert!(FIGURES.iter().any(|(n, _)| *n == name), "{name}");
    }
}
